//! Results on disk and the plots made from them. An evaluation (of a checkpoint or of the
//! classical baseline) is one JSON file: the method, scene and split, the summary, and
//! every pair's errors; `write_evaluation` also writes the cumulative histograms (the
//! paper's Fig. 3) as PNG and CSV. `compare` puts several evaluations in one table and one
//! plot per metric (the paper's Fig. 2 and 3).

use crate::metrics::{floor_summary, table_header, table_row, thresholds_table, PairErrors, Summary};
use super::plot::{cumulative, BarPlot, LinePlot, Series};
use crate::data::pairs::PairRecord;
use crate::error::{input_err, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PairResult {
    pub image_a: String,
    pub image_b: String,
    pub errors: PairErrors,
    /// Why a method gave no estimate (the baseline's failures).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
    /// The keypoint baseline: the share of its cross-checked matches consistent with the
    /// true geometry, and of the best ones it fitted the pose to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correct_share: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correct_share_kept: Option<f64>,
    /// The true relative pose's size: |T| (m) and rotation angle (deg), what the no-image
    /// floor's errors are. Older results lack them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_distance_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_rotation_deg: Option<f64>,
    /// The true relative pose, and the one the method gave (none for a failure). Older
    /// results lack them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<RelativePose>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimate: Option<RelativePose>,
}

/// A relative pose as results hold it: camera B from camera A, x_B = R x_A + T, T in metres
/// in B's frame, R as a unit quaternion (w, x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RelativePose {
    pub translation_m: [f64; 3],
    pub rotation_wxyz: [f64; 4],
}

impl RelativePose {
    pub fn of(t: glam::DVec3, q: glam::DQuat) -> RelativePose {
        RelativePose { translation_m: t.to_array(), rotation_wxyz: crate::geometry::wxyz(q) }
    }
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Evaluation {
    pub method: String,
    pub scene: String,
    pub split: String,
    /// What was evaluated (a checkpoint, a baseline's settings).
    pub source: String,
    pub summary: Summary,
    /// The no-image predictors on the same pairs.
    pub floor: Summary,
    pub pairs: Vec<PairResult>,
    /// Wall-clock seconds per pair, when measured.
    pub seconds_per_pair: Option<f64>,
}

impl Evaluation {
    pub fn new(method: &str, scene: &str, split: &str, source: &str, pairs: &[PairRecord], errors: &[PairErrors]) -> Evaluation {
        Evaluation {
            method: method.to_string(),
            scene: scene.to_string(),
            split: split.to_string(),
            source: source.to_string(),
            summary: Summary::of(method, errors),
            floor: floor_summary(pairs.iter().map(|p| p.relative())),
            pairs: pairs
                .iter()
                .zip(errors)
                .map(|(p, e)| {
                    let (t, q) = p.relative();
                    PairResult {
                        image_a: p.image_a.clone(),
                        image_b: p.image_b.clone(),
                        errors: *e,
                        failure: None,
                        correct_share: None,
                        correct_share_kept: None,
                        true_distance_m: Some(t.length()),
                        true_rotation_deg: Some(crate::geometry::rotation_angle_deg(q)),
                        truth: Some(RelativePose::of(t, q)),
                        estimate: None,
                    }
                })
                .collect(),
            seconds_per_pair: None,
        }
    }

    /// Each pair's estimated relative pose (none where the method gave none), in order.
    pub fn with_estimates(mut self, estimates: impl IntoIterator<Item = Option<(glam::DVec3, glam::DQuat)>>) -> Evaluation {
        for (p, e) in self.pairs.iter_mut().zip(estimates) {
            p.estimate = e.map(|(t, q)| RelativePose::of(t, q));
        }
        self
    }

    /// One line per pair, for a spreadsheet or a plot: the frames, the true and estimated
    /// relative poses (blank where there is none) and the errors.
    pub fn pairs_csv(&self) -> String {
        let mut out = String::from(
            "image_a,image_b,true_tx_m,true_ty_m,true_tz_m,true_qw,true_qx,true_qy,true_qz,tx_m,ty_m,tz_m,qw,qx,qy,qz,translation_error_m,rotation_error_deg,direction_error_deg,failed,failure\n",
        );
        let pose = |p: &Option<RelativePose>| match p {
            Some(p) => p.translation_m.iter().chain(&p.rotation_wxyz).map(|v| format!("{v:.6}")).collect::<Vec<_>>().join(","),
            None => ",,,,,,".into(),
        };
        for p in &self.pairs {
            let e = &p.errors;
            // A failure's reason may hold commas: quoted, quotes doubled (RFC 4180).
            let failure = p.failure.as_deref().map_or(String::new(), |f| format!("\"{}\"", f.replace('"', "\"\"")));
            let _ = writeln!(
                out,
                "{},{},{},{},{:.6},{:.6},{:.6},{},{failure}",
                p.image_a,
                p.image_b,
                pose(&p.truth),
                pose(&p.estimate),
                e.translation_m,
                e.rotation_deg,
                e.direction_deg,
                e.failed
            );
        }
        out
    }

    pub fn errors(&self) -> Vec<PairErrors> {
        self.pairs.iter().map(|p| p.errors).collect()
    }

    /// The no-image floor's errors pair by pair (NaN where the results predate them).
    pub fn floor_errors(&self) -> Vec<PairErrors> {
        self.pairs
            .iter()
            .map(|p| PairErrors { translation_m: p.true_distance_m.unwrap_or(f64::NAN), rotation_deg: p.true_rotation_deg.unwrap_or(f64::NAN), direction_deg: 90.0, failed: false })
            .collect()
    }

    pub fn load(path: &Path) -> Result<Evaluation> {
        let text = std::fs::read_to_string(path).map_err(|e| input_err(path, None, format!("cannot read results: {e}")))?;
        serde_json::from_str(&text).map_err(|e| input_err(path, Some(e.line()), format!("not an rpnet-gpu results file: {e}")))
    }

    /// The medians over pairs of the keypoint baseline's shares of matches consistent with
    /// the true geometry (all cross-checked, and the ones kept for the pose), when recorded.
    pub fn correct_share_medians(&self) -> Option<(f64, f64)> {
        let all: Vec<f64> = self.pairs.iter().filter_map(|p| p.correct_share).collect();
        let kept: Vec<f64> = self.pairs.iter().filter_map(|p| p.correct_share_kept).collect();
        (!all.is_empty()).then(|| (crate::metrics::median(all), crate::metrics::median(kept)))
    }

    /// The table of this evaluation beside its floor, and the shares under thresholds.
    pub fn table(&self) -> String {
        let mut out = format!("{} {} pairs of {} ({})\n{}\n", self.summary.pairs, self.split, self.scene, self.source, table_header());
        let _ = writeln!(out, "{}", table_row(&self.summary));
        let _ = writeln!(out, "{}", table_row(&self.floor));
        if let Some((all, kept)) = self.correct_share_medians() {
            let _ = writeln!(out, "matches consistent with the true geometry (Sampson error within the threshold), median over pairs: {:.0}% of all cross-checked matches, {:.0}% of those kept for the pose", 100.0 * all, 100.0 * kept);
        }
        out.push('\n');
        out += &thresholds_table(&[&self.summary]);
        out
    }
}

/// The range a cumulative plot of `values` spans: to the 95th percentile, rounded up, so a
/// few huge errors do not squash the curve.
pub(super) fn plot_max(values: impl Iterator<Item = f64>, floor: f64) -> f64 {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let p95 = v.get(((v.len() as f64 * 0.95) as usize).min(v.len().saturating_sub(1))).copied().unwrap_or(1.0);
    let m = p95.max(floor);
    let mag = 10f64.powf(m.log10().floor());
    (m / mag).ceil() * mag
}

/// The metrics plotted: (file stem, axis label, value of a pair, smallest range).
type Metric = (&'static str, &'static str, fn(&PairErrors) -> f64, f64);
const METRICS: [Metric; 3] = [
    ("rotation", "rotation error (deg)", |e| e.rotation_deg, 5.0),
    ("translation", "translation error (m)", |e| e.translation_m, 1.0),
    ("direction", "translation direction error (deg)", |e| e.direction_deg, 10.0),
];

/// Cumulative histograms of several evaluations, one PNG (and CSV) per metric, in `dir`
/// with names `<prefix>cdf_<metric>.png`. Returns the files written.
pub fn cumulative_plots(dir: &Path, prefix: &str, evals: &[&Evaluation]) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    for (stem, label, value, min_range) in METRICS {
        let max = plot_max(evals.iter().flat_map(|e| e.pairs.iter().map(|p| value(&p.errors))), min_range);
        // Angles end at 180 degrees.
        let max = if stem == "translation" { max } else { max.min(180.0) };
        let series: Vec<Series> = evals
            .iter()
            .map(|e| {
                let points = cumulative(&e.pairs.iter().map(|p| value(&p.errors)).collect::<Vec<_>>(), max, 200);
                let past_axis = points.last().map(|p| 1.0 - p.1);
                Series { label: e.method.clone(), points, past_axis, dots: false }
            })
            .collect();
        let mut csv = String::from("threshold");
        for s in &series {
            let _ = write!(csv, ",{}", s.label.replace(',', " "));
        }
        csv.push('\n');
        for i in 0..=200 {
            let _ = write!(csv, "{}", series[0].points[i].0);
            for s in &series {
                let _ = write!(csv, ",{:.6}", s.points[i].1);
            }
            csv.push('\n');
        }
        let title = format!("cumulative {stem} error, {} {} pairs", evals[0].scene, evals[0].split);
        let plot = LinePlot { title, x_label: label.into(), y_label: "share of pairs".into(), x_range: (0.0, max), y_range: (0.0, 1.0), series };
        let png = dir.join(format!("{prefix}cdf_{stem}.png"));
        plot.save(&png)?;
        crate::fsutil::write_atomic(&dir.join(format!("{prefix}cdf_{stem}.csv")), csv.as_bytes())?;
        written.push(png);
    }
    Ok(written)
}

/// The files `write_evaluation` wrote.
pub struct Written {
    /// `<prefix>results.json`: everything, pair by pair.
    pub results: PathBuf,
    /// `<prefix>pairs.csv`: a line per pair.
    pub pairs: PathBuf,
    /// The cumulative plots (PNG; their CSVs beside them).
    pub plots: Vec<PathBuf>,
}

impl Written {
    /// "results: R, pairs: P (plots: ...)" for a command's last lines.
    pub fn describe(&self) -> String {
        let plots: Vec<String> = self.plots.iter().map(|p| p.display().to_string()).collect();
        format!("results: {}, pairs: {} (plots: {})", self.results.display(), self.pairs.display(), plots.join(", "))
    }
}

/// Writes `<prefix>results.json`, `<prefix>results.txt`, `<prefix>pairs.csv` and the
/// cumulative plots of one evaluation into `dir`.
pub fn write_evaluation(dir: &Path, prefix: &str, eval: &Evaluation) -> Result<Written> {
    let results = dir.join(format!("{prefix}results.json"));
    crate::fsutil::write_atomic(&results, serde_json::to_string_pretty(eval).expect("results serialise").as_bytes())?;
    crate::fsutil::write_atomic(&dir.join(format!("{prefix}results.txt")), eval.table().as_bytes())?;
    let pairs = dir.join(format!("{prefix}pairs.csv"));
    crate::fsutil::write_atomic(&pairs, eval.pairs_csv().as_bytes())?;
    let plots = cumulative_plots(dir, prefix, &[eval])?;
    Ok(Written { results, pairs, plots })
}

/// Several evaluations side by side: the table (medians, then shares under thresholds) and,
/// in `out`, a bar plot of the medians per metric (Fig. 2) and the cumulative plots (Fig. 3).
pub fn compare(evals: &[Evaluation], out: &Path) -> Result<(String, Vec<PathBuf>)> {
    let mut table = format!("{}\n", table_header());
    for e in evals {
        let _ = writeln!(table, "{}", table_row(&e.summary));
    }
    if let Some(e) = evals.first() {
        let _ = writeln!(table, "{}", table_row(&e.floor));
    }
    table.push('\n');
    table += &thresholds_table(&evals.iter().map(|e| &e.summary).collect::<Vec<_>>());
    let mut files = Vec::new();
    // A bar chart per median: its file stem, its axis label and the value it reads.
    type Median = (&'static str, &'static str, fn(&Summary) -> f64);
    let medians: [Median; 3] = [
        ("rotation", "median rotation error (deg)", |s| s.median_rotation_deg),
        ("translation", "median translation error (m)", |s| s.median_translation_m),
        ("direction", "median direction error (deg)", |s| s.median_direction_deg),
    ];
    for (stem, label, value) in medians {
        let mut bars: Vec<(String, f64)> = evals.iter().map(|e| (e.method.clone(), value(&e.summary))).collect();
        if let Some(e) = evals.first() {
            bars.push(("floor (no image)".into(), value(&e.floor)));
        }
        let png = out.join(format!("median_{stem}.png"));
        BarPlot { title: label.into(), bars }.save(&png)?;
        files.push(png);
    }
    if !evals.is_empty() {
        files.extend(cumulative_plots(out, "", &evals.iter().collect::<Vec<_>>())?);
    }
    crate::fsutil::write_atomic(&out.join("report.txt"), table.as_bytes())?;
    Ok((table, files))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use glam::{DQuat, DVec3};

    /// A pair with an estimate gives both poses; a failure blanks its estimate and quotes
    /// its reason (commas and quotes in it kept by RFC 4180's doubling).
    #[test]
    fn the_pairs_csv_holds_both_poses_and_quotes_a_failures_reason() {
        let frame = |x: f64| Pose::new(DVec3::new(x, 0.0, 0.0), DQuat::IDENTITY);
        let pairs = vec![
            PairRecord { image_a: "seq1/frame00001.png".into(), pose_a: frame(0.0), image_b: "seq1/frame00007.png".into(), pose_b: frame(2.0), source: None },
            PairRecord { image_a: "seq1/frame00002.png".into(), pose_a: frame(0.0), image_b: "seq1/frame00009.png".into(), pose_b: frame(3.0), source: None },
        ];
        let (t, q) = pairs[0].relative();
        let t_hat = t + DVec3::new(0.0, 0.5, 0.0);
        let errors = [PairErrors::of(t_hat, q, t, q), PairErrors::failure(pairs[1].relative().0)];
        let mut eval = Evaluation::new("m", "scene", "test", "src", &pairs, &errors).with_estimates([Some((t_hat, q)), None]);
        eval.pairs[1].failure = Some("too few matches, \"2\" of 5".into());
        let csv = eval.pairs_csv();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 3, "{csv}");
        let first: Vec<&str> = lines[1].split(',').collect();
        assert_eq!(first.len(), 21, "{csv}");
        assert_eq!(first[..2], ["seq1/frame00001.png", "seq1/frame00007.png"]);
        let true_t: Vec<f64> = first[2..5].iter().map(|v| v.parse().unwrap()).collect();
        assert_eq!(true_t, t.to_array());
        assert_eq!(first[10].parse::<f64>().unwrap(), t_hat.y);
        assert_eq!(first[16], "0.500000");
        assert_eq!((first[19], first[20]), ("false", ""));
        assert!(lines[2].ends_with(",,,,,,,6.000000,180.000000,180.000000,true,\"too few matches, \"\"2\"\" of 5\""), "{}", lines[2]);
    }
}
