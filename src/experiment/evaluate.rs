//! Evaluation: relative poses predicted for pairs, their errors against the ground truth,
//! and the summary the paper reports (medians, shares under thresholds), beside the floors
//! of predictors that look at no image.

use crate::data::loader::{Loader, LoaderConfig};
use crate::data::pairs::{median, PairRecord};
use crate::data::preprocess::MeanImage;
use crate::error::{Error, Result};
use crate::geometry::{direction_error_deg, relative_pose, rotation_error_deg, translation_error, Pose};
use crate::nn::googlenet::Variant;
use crate::nn::model::Model;
use glam::{DQuat, DVec3};
use std::path::Path;

/// The errors of one pair. A method that produced no estimate for a pair (the classical
/// baseline with too few matches) records `failed` and the worst case: 180 degrees, and
/// the translation error of predicting T = 0 (|T|) plus |T| (pointing backwards).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairErrors {
    pub translation_m: f64,
    pub rotation_deg: f64,
    pub direction_deg: f64,
    pub failed: bool,
}

impl PairErrors {
    pub fn of(t_hat: DVec3, q_hat: DQuat, t: DVec3, q: DQuat) -> PairErrors {
        PairErrors {
            translation_m: translation_error(t_hat, t),
            rotation_deg: rotation_error_deg(q_hat, q),
            direction_deg: direction_error_deg(t_hat, t),
            failed: false,
        }
    }

    pub fn failure(t: DVec3) -> PairErrors {
        PairErrors { translation_m: 2.0 * t.length(), rotation_deg: 180.0, direction_deg: 180.0, failed: true }
    }
}

/// The thresholds of the cumulative shares reported in tables (the plots use many more).
pub const TRANSLATION_THRESHOLDS_M: [f64; 4] = [0.5, 1.0, 2.0, 5.0];
pub const ROTATION_THRESHOLDS_DEG: [f64; 4] = [2.0, 5.0, 10.0, 20.0];

/// One method's results on a set of pairs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    pub method: String,
    pub pairs: usize,
    pub failures: usize,
    pub median_translation_m: f64,
    pub median_rotation_deg: f64,
    pub median_direction_deg: f64,
    /// (threshold m, share of pairs with a translation error at most that).
    pub translation_under: Vec<(f64, f64)>,
    pub rotation_under: Vec<(f64, f64)>,
}

fn share_under(values: &[f64], threshold: f64) -> f64 {
    values.iter().filter(|&&v| v <= threshold).count() as f64 / values.len().max(1) as f64
}

impl Summary {
    pub fn of(method: &str, errors: &[PairErrors]) -> Summary {
        let t: Vec<f64> = errors.iter().map(|e| e.translation_m).collect();
        let r: Vec<f64> = errors.iter().map(|e| e.rotation_deg).collect();
        Summary {
            method: method.to_string(),
            pairs: errors.len(),
            failures: errors.iter().filter(|e| e.failed).count(),
            median_translation_m: median(t.clone()),
            median_rotation_deg: median(r.clone()),
            median_direction_deg: median(errors.iter().map(|e| e.direction_deg).collect()),
            translation_under: TRANSLATION_THRESHOLDS_M.iter().map(|&x| (x, share_under(&t, x))).collect(),
            rotation_under: ROTATION_THRESHOLDS_DEG.iter().map(|&x| (x, share_under(&r, x))).collect(),
        }
    }
}

/// The predictors that use no image, as one row: T = 0 (translation error |T|; it has no
/// direction, so the 90 degrees a random guess gets on average is recorded) and the
/// identity rotation.
pub fn floor_summary(pairs: &[PairRecord]) -> Summary {
    let errors: Vec<PairErrors> = pairs
        .iter()
        .map(|p| {
            let (t, q) = p.relative();
            PairErrors { translation_m: t.length(), rotation_deg: rotation_error_deg(DQuat::IDENTITY, q), direction_deg: 90.0, failed: false }
        })
        .collect();
    Summary::of("floor (T = 0, identity R)", &errors)
}

/// A unit quaternion from a network's w-first output; a zero output stays zero (it then
/// counts as the worst rotation error).
fn quat_of(w: &[f32]) -> DQuat {
    let q = DQuat::from_xyzw(w[1] as f64, w[2] as f64, w[3] as f64, w[0] as f64);
    let l = q.length();
    if l > 0.0 && l.is_finite() {
        q / l
    } else {
        DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0)
    }
}

/// The relative poses (T12, q12) of a batch of images [2B, ...] (first images, then
/// second ones): RPNetFC regresses them; the other variants predict each camera's pose, and
/// the module's formula (here in f64, quaternions normalised) relates the two.
pub fn predict_relative(model: &Model, images: &crate::tensor::Tensor) -> Result<Vec<(DVec3, DQuat)>> {
    let heads = model.predict(images)?;
    let main = if model.config.variant == Variant::RpNetFc { "rpnet_fc" } else { "cls3" };
    let (_, xyz, wpqr) = heads.iter().find(|h| h.0 == main).ok_or_else(|| Error::Tape(format!("the model has no {main} head")))?;
    let v3 = |i: usize| DVec3::new(xyz[3 * i] as f64, xyz[3 * i + 1] as f64, xyz[3 * i + 2] as f64);
    if model.config.variant == Variant::RpNetFc {
        return Ok((0..xyz.len() / 3).map(|i| (v3(i), quat_of(&wpqr[4 * i..4 * i + 4]))).collect());
    }
    let b = xyz.len() / 6;
    Ok((0..b)
        .map(|i| {
            let pa = Pose::new(v3(i), quat_of(&wpqr[4 * i..4 * i + 4]));
            let pb = Pose::new(v3(b + i), quat_of(&wpqr[4 * (b + i)..4 * (b + i) + 4]));
            relative_pose(&pa, &pb)
        })
        .collect())
}

/// How to read the pairs for evaluation (centre crops, the list's order).
pub fn eval_loader_config(model: &Model, short_side: u32, batch: usize) -> LoaderConfig {
    LoaderConfig {
        batch_pairs: batch,
        crop: model.config.input as u32,
        short_side,
        train: false,
        epochs: Some(1),
        ..LoaderConfig::default()
    }
}

/// Predicts every pair and returns its errors, in the list's order. `crops` 1 judges the
/// centre crop; more average the relative poses predicted from that many crops spaced
/// evenly along the frames' long side (PoseNet's dense test-time cropping: a centre crop
/// of a wide frame sees half of it). `progress(done, total)` counts pairs times crops.
pub fn evaluate(
    model: &Model,
    scene_root: &Path,
    pairs: &[PairRecord],
    mean: &MeanImage,
    short_side: u32,
    crops: usize,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<PairErrors>> {
    let crops = crops.max(1);
    let mut predictions: Vec<Vec<(DVec3, DQuat)>> = vec![Vec::with_capacity(crops); pairs.len()];
    for c in 0..crops {
        let at = if crops == 1 { 0.5 } else { c as f64 / (crops - 1) as f64 };
        let mut done = 0;
        predict_at(model, scene_root, pairs, mean, short_side, at, |pose| {
            predictions[done].push(pose);
            done += 1;
            progress(c * pairs.len() + done, crops * pairs.len());
        })?;
    }
    Ok(predictions
        .iter()
        .zip(pairs)
        .map(|(poses, pair)| {
            let (t_hat, q_hat) = average_pose(poses);
            let (t, q) = pair.relative();
            PairErrors::of(t_hat, q_hat, t, q)
        })
        .collect())
}

/// Predicts every pair from crops at `at` along the long side, in the list's order.
fn predict_at(
    model: &Model,
    scene_root: &Path,
    pairs: &[PairRecord],
    mean: &MeanImage,
    short_side: u32,
    at: f64,
    mut each: impl FnMut((DVec3, DQuat)),
) -> Result<()> {
    let gpu = model.params[0].gpu().clone();
    let cfg = LoaderConfig { long_side_at: at, ..eval_loader_config(model, short_side, 8) };
    let loader = Loader::start(scene_root.to_path_buf(), pairs.to_vec(), mean.clone(), cfg)?;
    let crop = model.config.input;
    for batch in loader {
        let batch = batch?;
        let n = 2 * batch.pairs.len();
        let images = crate::tensor::Tensor::from_slice(&gpu, &[n, 3, crop, crop], &batch.images)?;
        predict_relative(model, &images)?.into_iter().for_each(&mut each);
    }
    Ok(())
}

/// The mean of relative poses: translations averaged, quaternions brought to the first
/// one's hemisphere (q and -q are the same rotation) before their sum is normalised. A
/// zero quaternion (a network output of zeros) is left out; if all are, the result is zero.
pub fn average_pose(poses: &[(DVec3, DQuat)]) -> (DVec3, DQuat) {
    if let [one] = poses {
        return *one;
    }
    let t = poses.iter().map(|p| p.0).sum::<DVec3>() / poses.len().max(1) as f64;
    let mut sum = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    let mut first: Option<DQuat> = None;
    for &(_, q) in poses {
        if q.length_squared() == 0.0 {
            continue;
        }
        let reference = *first.get_or_insert(q);
        sum = sum + if q.dot(reference) < 0.0 { -q } else { q };
    }
    let l = sum.length();
    (t, if l > 0.0 && l.is_finite() { sum / l } else { DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0) })
}

/// The column names of `table_row`.
pub fn table_header() -> String {
    format!("{:<34} {:>6} {:>9} {:>10} {:>10} {:>9}", "method", "pairs", "T (m)", "R (deg)", "dir (deg)", "failures")
}

/// A summary as one fixed-width row (medians; NaN shown as -).
pub fn table_row(s: &Summary) -> String {
    let f = |v: f64, p: usize| if v.is_nan() { "-".to_string() } else { format!("{v:.p$}") };
    format!(
        "{:<34} {:>6} {:>9} {:>10} {:>10} {:>9}",
        s.method,
        s.pairs,
        f(s.median_translation_m, 2),
        f(s.median_rotation_deg, 2),
        f(s.median_direction_deg, 1),
        s.failures
    )
}

/// The shares under the thresholds as a table (one row per method).
pub fn thresholds_table(rows: &[&Summary]) -> String {
    let mut out = format!("{:<34}", "share of pairs under");
    for t in TRANSLATION_THRESHOLDS_M {
        out += &format!(" {:>7}", format!("{t}m"));
    }
    for r in ROTATION_THRESHOLDS_DEG {
        out += &format!(" {:>7}", format!("{r}deg"));
    }
    out.push('\n');
    for s in rows {
        out += &format!("{:<34}", s.method);
        for (_, v) in s.translation_under.iter().chain(&s.rotation_under) {
            out += &format!(" {:>6.1}%", 100.0 * v);
        }
        out.push('\n');
    }
    out
}
