//! The paper's comparison in one folder: several methods evaluated on the same pairs (the
//! networks, SURFSmall, SURFFull), as one table beside the no-image floors, the medians
//! split by pair kind and by whether the keypoints worked, the median bars of the paper's
//! Fig. 2 and the cumulative histograms of its Fig. 3, and all of it as JSON.

use super::report::{compare, Evaluation};
use super::split::{split, Split};
use crate::data::synth::kinds;
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// What `write` produced.
pub struct Comparison {
    /// The medians table, the shares under thresholds, and the split tables.
    pub text: String,
    pub split: Split,
    pub files: Vec<PathBuf>,
}

/// The keypoint evaluation the split by success is taken from: the last "Full" row (the
/// strongest keypoint setting), else the last classical row.
fn keypoint_reference(evals: &[Evaluation]) -> Option<&Evaluation> {
    let classical = |e: &&Evaluation| e.method.contains("(classical)");
    evals.iter().filter(classical).rfind(|e| e.method.contains("Full")).or_else(|| evals.iter().rfind(classical))
}

/// Writes the comparison of `evals` (same pairs, same order) into `dir`: report.txt (the
/// text), comparison.json, pairs.csv (every method's errors pair by pair) and
/// pairs_{rotation,translation}.png (the networks' against the keypoints', pair by pair),
/// median_{rotation,translation,direction}.png (Fig. 2) and cdf_*.png with CSVs (Fig. 3). Pair kinds come from the scene's pair_kinds.txt, if any.
pub fn write(evals: &[Evaluation], scene: &Path, dir: &Path) -> Result<Comparison> {
    let first = evals.first().ok_or_else(|| Error::Training("nothing to compare".into()))?;
    if let Some(e) = evals.iter().find(|e| !same_pairs(first, e)) {
        return Err(Error::Training(format!("{} and {} were evaluated on different pairs; compare them on the same split", first.method, e.method)));
    }
    std::fs::create_dir_all(dir).map_err(|e| crate::error::input_err(dir, None, format!("cannot create: {e}")))?;
    let (table, mut files) = compare(evals, dir)?;
    let kinds = kinds::read(scene)?;
    let refs: Vec<&Evaluation> = evals.iter().collect();
    let split = split(&refs, kinds.as_ref(), keypoint_reference(evals));
    let text = format!("{} {} pairs of {}\n{table}\n{}", first.summary.pairs, first.split, first.scene, split.tables());
    let report = dir.join("report.txt");
    crate::fsutil::write_atomic(&report, text.as_bytes())?;
    let json = dir.join("comparison.json");
    let value = serde_json::json!({
        "scene": first.scene,
        "split": first.split,
        "pairs": first.summary.pairs,
        "summaries": evals.iter().map(|e| &e.summary).collect::<Vec<_>>(),
        "floor": first.floor,
        "by_kind": split.by_kind,
        "by_keypoints": split.by_keypoints,
        "keypoint_reference": split.reference,
    });
    crate::fsutil::write_atomic(&json, serde_json::to_string_pretty(&value).expect("serialises").as_bytes())?;
    let csv = dir.join("pairs.csv");
    crate::fsutil::write_atomic(&csv, pairs_csv(evals, kinds.as_ref()).as_bytes())?;
    if let Some(reference) = keypoint_reference(evals) {
        files.extend(pair_scatter_plots(evals, reference, dir)?);
    }
    files.push(report);
    files.push(json);
    files.push(csv);
    Ok(Comparison { text, split, files })
}

/// `pairs_{rotation,translation}.png`: a dot per pair, each network's error (up) against
/// the keypoint reference's (across), with the diagonal where they are equal: the pairs
/// left of it are where keypoints did better, those below it where the network did, and
/// the keypoints' failures line the right edge (values past the axes sit on them).
fn pair_scatter_plots(evals: &[Evaluation], reference: &Evaluation, dir: &Path) -> Result<Vec<PathBuf>> {
    use super::plot::{LinePlot, Series};
    type Value = fn(&crate::metrics::PairErrors) -> f64;
    let networks: Vec<&Evaluation> = evals.iter().filter(|e| !e.method.contains("(classical)")).collect();
    if networks.is_empty() {
        return Ok(Vec::new());
    }
    let mut written = Vec::new();
    let metrics: [(&str, &str, Value, f64); 2] = [("rotation", "deg", |e| e.rotation_deg, 5.0), ("translation", "m", |e| e.translation_m, 1.0)];
    for (stem, unit, value, min_range) in metrics {
        let all = networks.iter().chain(std::iter::once(&reference)).flat_map(|e| e.pairs.iter().map(|p| value(&p.errors)));
        let max = super::report::plot_max(all, min_range);
        let max = if stem == "rotation" { max.min(180.0) } else { max };
        let mut series: Vec<Series> = networks
            .iter()
            .map(|n| Series {
                label: n.method.clone(),
                points: reference.pairs.iter().zip(&n.pairs).map(|(k, p)| (value(&k.errors), value(&p.errors))).collect(),
                past_axis: None,
                dots: true,
            })
            .collect();
        series.push(Series { label: "equal errors".into(), points: vec![(0.0, 0.0), (max, max)], past_axis: None, dots: false });
        let plot = LinePlot {
            title: format!("{stem} error per pair, {} {} pairs", reference.scene, reference.split),
            x_label: format!("{} ({unit})", reference.method),
            y_label: format!("network ({unit})"),
            x_range: (0.0, max),
            y_range: (0.0, max),
            series,
        };
        let png = dir.join(format!("pairs_{stem}.png"));
        plot.save(&png)?;
        written.push(png);
    }
    Ok(written)
}

/// Whether two evaluations are of the same pairs in the same order.
pub fn same_pairs(a: &Evaluation, b: &Evaluation) -> bool {
    a.pairs.len() == b.pairs.len() && a.pairs.iter().zip(&b.pairs).all(|(x, y)| x.image_a == y.image_a && x.image_b == y.image_b)
}

/// The methods' names as column prefixes: "SURFFull (classical)" -> "surffull", "RPNet+"
/// -> "rpnetp"; where two would share one (runs of one variant), their whole names.
fn column_prefixes(evals: &[Evaluation]) -> Vec<String> {
    let clean = |name: &str| -> String {
        let s: String = name.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else if c == '+' { 'p' } else { '_' }).collect();
        s.split('_').filter(|w| !w.is_empty()).collect::<Vec<_>>().join("_")
    };
    let short: Vec<String> = evals.iter().map(|e| clean(e.method.split(" (").next().unwrap_or(&e.method))).collect();
    short.iter().zip(evals).map(|(s, e)| if short.iter().filter(|o| *o == s).count() > 1 { clean(&e.method) } else { s.clone() }).collect()
}

/// One line per pair with every method's errors side by side, its kind (when known) and
/// the size of its true pose (the floor's errors): where one method fails and another
/// holds, pair by pair. The evaluations must be of the same pairs in the same order.
pub fn pairs_csv(evals: &[Evaluation], kinds: Option<&std::collections::HashMap<(String, String), kinds::PairKind>>) -> String {
    use std::fmt::Write as _;
    let mut out = String::from("image_a,image_b,kind,true_distance_m,true_rotation_deg");
    for m in column_prefixes(evals) {
        let _ = write!(out, ",{m}_translation_error_m,{m}_rotation_error_deg,{m}_direction_error_deg,{m}_failed");
    }
    out.push('\n');
    let number = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
    for (i, p) in evals[0].pairs.iter().enumerate() {
        let kind = kinds.and_then(|k| k.get(&(p.image_a.clone(), p.image_b.clone()))).map_or("", |k| k.name());
        let _ = write!(out, "{},{},{kind},{},{}", p.image_a, p.image_b, number(p.true_distance_m), number(p.true_rotation_deg));
        for e in evals {
            let x = &e.pairs[i].errors;
            let _ = write!(out, ",{:.6},{:.6},{:.6},{}", x.translation_m, x.rotation_deg, x.direction_deg, x.failed);
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Names become column prefixes; two runs of one variant keep their whole names apart.
    #[test]
    fn column_prefixes_are_short_and_distinct() {
        let eval = |method: &str| Evaluation::new(method, "scene", "test", "src", &[], &[]);
        let evals: Vec<Evaluation> = ["RPNet (rpnet-1)", "RPNet (rpnet-2)", "RPNet+ (quick)", "SURFFull (classical)"].iter().map(|m| eval(m)).collect();
        assert_eq!(column_prefixes(&evals), ["rpnet_rpnet_1", "rpnet_rpnet_2", "rpnetp", "surffull"]);
    }
}
