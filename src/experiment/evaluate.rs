//! The network's evaluation: relative poses predicted for pairs (centre or dense crops)
//! and their errors against the ground truth (the measures themselves are in metrics.rs).

use crate::data::loader::{FrameCache, Loader, LoaderConfig};
use crate::data::pairs::PairRecord;
use crate::data::preprocess::MeanImage;
use crate::error::{Error, Result};
use crate::geometry::{relative_pose, relative_pose_of_frames, Pose};
use crate::metrics::PairErrors;
use crate::nn::googlenet::Variant;
use crate::nn::model::Model;
use super::train::CropFocals;
use glam::{DQuat, DVec3};
use std::path::Path;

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
    let head = heads.iter().find(|h| h.name == main).ok_or_else(|| Error::Tape(format!("the model has no {main} head")))?;
    let (xyz, wpqr) = (&head.xyz, &head.wpqr);
    // Positions come out in the network's unit (`ModelConfig::position_unit_m`).
    let unit = model.config.position_unit_m;
    let v3 = |i: usize| DVec3::new(xyz[3 * i] as f64, xyz[3 * i + 1] as f64, xyz[3 * i + 2] as f64) * unit;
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

/// Predicts every pair and returns its errors, in the list's order (`estimate`, then each
/// estimate against the pair's true relative pose).
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    model: &Model,
    scene_root: &Path,
    pairs: &[PairRecord],
    mean: &MeanImage,
    short_side: u32,
    crops: usize,
    crop_focals: Option<&CropFocals>,
    progress: impl FnMut(usize, usize),
) -> Result<Vec<PairErrors>> {
    let estimates = estimate(model, scene_root, pairs, mean, short_side, crops, crop_focals, progress)?;
    Ok(errors_of(&estimates, pairs))
}

/// Each estimate's errors against its pair's true relative pose.
pub fn errors_of(estimates: &[(DVec3, DQuat)], pairs: &[PairRecord]) -> Vec<PairErrors> {
    estimates
        .iter()
        .zip(pairs)
        .map(|(&(t_hat, q_hat), pair)| {
            let (t, q) = pair.relative();
            PairErrors::of(t_hat, q_hat, t, q)
        })
        .collect()
}

/// Predicts every pair's relative pose (T in camera B's frame, q), in the list's order.
/// `crops` 1 reads the centre crop; more average the relative poses predicted from that
/// many crops spaced evenly along the frames' long side (PoseNet's dense test-time
/// cropping: a centre crop of a wide frame sees half of it). A model trained with
/// crop-turned labels (`--crop-rotation`) predicts the pose between the cameras that look
/// through the crops: given `crop_focals`, each prediction is turned back to the frames'
/// cameras before the average. `progress(done, total)` counts pairs times crops.
#[allow(clippy::too_many_arguments)]
pub fn estimate(
    model: &Model,
    scene_root: &Path,
    pairs: &[PairRecord],
    mean: &MeanImage,
    short_side: u32,
    crops: usize,
    crop_focals: Option<&CropFocals>,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<(DVec3, DQuat)>> {
    let crops = crops.max(1);
    let mut predictions: Vec<Vec<(DVec3, DQuat)>> = vec![Vec::with_capacity(crops); pairs.len()];
    // One decode per frame for all crop positions.
    let frames = FrameCache::new();
    for c in 0..crops {
        let at = if crops == 1 { 0.5 } else { c as f64 / (crops - 1) as f64 };
        let mut done = 0;
        predict_at(model, scene_root, pairs, mean, short_side, at, &frames, crop_focals, |pose| {
            predictions[done].push(pose);
            done += 1;
            progress(c * pairs.len() + done, crops * pairs.len());
        })?;
    }
    Ok(predictions.iter().map(|poses| average_pose(poses)).collect())
}

/// Predicts every pair from crops at `at` along the long side, in the list's order.
#[allow(clippy::too_many_arguments)]
fn predict_at(
    model: &Model,
    scene_root: &Path,
    pairs: &[PairRecord],
    mean: &MeanImage,
    short_side: u32,
    at: f64,
    frames: &FrameCache,
    crop_focals: Option<&CropFocals>,
    mut each: impl FnMut((DVec3, DQuat)),
) -> Result<()> {
    let gpu = model.params[0].gpu().clone();
    let cfg = LoaderConfig { long_side_at: at, ..eval_loader_config(model, short_side, 8) };
    let loader = Loader::start_with_cache(scene_root.to_path_buf(), pairs.to_vec(), mean.clone(), cfg, frames.clone())?;
    let crop = model.config.input;
    for batch in loader {
        let batch = batch?;
        let b = batch.pairs.len();
        let images = crate::tensor::Tensor::from_slice(&gpu, &[2 * b, 3, crop, crop], &batch.images)?;
        for (i, (t, q)) in predict_relative(model, &images)?.into_iter().enumerate() {
            each(match crop_focals {
                Some(focals) => {
                    let p = &batch.pairs[i];
                    relative_pose_of_frames(t, q, focals.turn(&p.image_a, &batch.crops[i])?, focals.turn(&p.image_b, &batch.crops[b + i])?)
                }
                None => (t, q),
            });
        }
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
        sum += if q.dot(reference) < 0.0 { -q } else { q };
    }
    let l = sum.length();
    (t, if l > 0.0 && l.is_finite() { sum / l } else { DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0) })
}
