//! The classical keypoint baseline as an experiment: its evaluation on a split of a scene,
//! as an `Evaluation` with the same results files, tables and plots as the network's, and
//! the share of its matches consistent with the true geometry pair by pair.

use super::progress::Progress;
use super::report::Evaluation;
use crate::data::scene_pairs::ScenePairs;
use crate::baseline::evaluate::{evaluate_pairs, FeatureKind};
use crate::baseline::{BaselineConfig, Mode};
use crate::error::{Error, Result};
use std::path::Path;
use std::sync::Mutex;

/// The paper's names: SURFSmall, SURFFull (and SIFT...).
pub fn method_label(kind: FeatureKind, mode: Mode) -> String {
    format!("{}{} (classical)", kind.name(), if mode == Mode::Small { "Small" } else { "Full" })
}

/// Runs the baseline on a split of a scene's pairs on `workers` threads, with progress
/// bars unless `quiet`.
pub fn evaluate_split(pairs: &ScenePairs, split: &str, kind: FeatureKind, cfg: &BaselineConfig, workers: usize, quiet: bool) -> Result<Evaluation> {
    let scene = pairs.scene.root.as_path();
    let list = pairs.split(split).ok_or_else(|| Error::Training(format!("--split expects train, validation or test, got {split:?}")))?;
    if list.is_empty() {
        return Err(Error::Training(format!("{}: the {split} split has no pairs", scene.display())));
    }
    let label = method_label(kind, cfg.mode);
    let bar: Mutex<Option<(String, Progress)>> = Mutex::new(None);
    let started = std::time::Instant::now();
    let outcomes = evaluate_pairs(scene, list, kind, cfg, workers, &|stage, done, total| {
        let mut b = bar.lock().unwrap();
        if b.as_ref().is_none_or(|(s, _)| s != stage) {
            if let Some((_, p)) = b.as_mut() {
                p.finish();
            }
            *b = Some((stage.to_string(), Progress::new(&format!("{label}: {stage}"), 0, total as u64, quiet)));
        }
        b.as_mut().expect("set").1.update(done as u64, "");
    })?;
    if let Some((_, p)) = bar.lock().unwrap().as_mut() {
        p.finish();
    }
    let errors: Vec<_> = outcomes.iter().map(|o| o.errors).collect();
    let source = format!(
        "{} keypoints, {} best matches, RANSAC threshold {} (normalised){}",
        kind.name(),
        cfg.keep_matches,
        cfg.threshold,
        if cfg.refine { ", refined on the inliers" } else { "" }
    );
    let mut eval = Evaluation::new(&label, &pairs.scene.name(), split, &source, list, &errors).with_estimates(outcomes.iter().map(|o| o.estimate));
    for (p, o) in eval.pairs.iter_mut().zip(&outcomes) {
        p.failure = o.failure.clone();
        p.correct_share = o.correct_share.map(|s| s.0);
        p.correct_share_kept = o.correct_share.map(|s| s.1);
    }
    eval.seconds_per_pair = Some(started.elapsed().as_secs_f64() / list.len() as f64);
    Ok(eval)
}

/// The paper's two keypoint rows on a scene's test pairs (generated with `pair_seed` unless
/// the scene has pair lists): SURFSmall and SURFFull, with the authors' settings, on every
/// core (`kept_row`).
pub fn paper_rows(scene: &Path, pair_seed: u64, quiet: bool) -> Result<Vec<Evaluation>> {
    let pairs = ScenePairs::load(scene, pair_seed)?;
    [Mode::Small, Mode::Full].into_iter().map(|mode| kept_row(&pairs, mode, quiet)).collect()
}

/// One of the paper's keypoint rows (SURF, the authors' settings, `mode`) on a scene's test
/// pairs. It depends on no network, so it is kept in the scene's folder (`cached_row`) and
/// a later job or experiment on the same frames reads it back.
///
/// Jobs on one scene finishing together compute it once (`keypoint_rows.lock`): the others
/// wait and read it. A scene folder that cannot be written (read-only data) keeps nothing:
/// the row is computed and used, with a warning.
pub fn kept_row(pairs: &ScenePairs, mode: Mode, quiet: bool) -> Result<Evaluation> {
    let cfg = BaselineConfig { mode, ..BaselineConfig::default() };
    let cache = cached_row(pairs, FeatureKind::Surf, &cfg)?;
    let kept = || {
        let eval = Evaluation::load(&cache).ok()?;
        if !quiet {
            eprintln!("{}: the results of an earlier run on the same frames, pairs and settings ({})", eval.method, cache.display());
        }
        Some(eval)
    };
    let lock = pairs.scene.root.join(ROWS_LOCK);
    let waiting = || {
        if !quiet {
            eprintln!("{}: waiting for another process computing it on this scene (its lock: {})", method_label(FeatureKind::Surf, mode), lock.display());
        }
    };
    crate::fsutil::once_across_processes(&lock, kept, waiting, || {
        let eval = evaluate_split(pairs, "test", FeatureKind::Surf, &cfg, crate::workers::default_count(), quiet)?;
        forget_other_rows(&cache);
        if let Err(e) = crate::fsutil::write_atomic(&cache, serde_json::to_string(&eval).expect("results serialise").as_bytes()) {
            eprintln!("warning: {}: not kept for later runs ({e})", eval.method);
        }
        Ok(eval)
    })
}

/// The lock a process holds on a scene's folder while it computes a kept keypoint row.
pub const ROWS_LOCK: &str = "keypoint_rows.lock";

/// Where a keypoint row is kept: `keypoint_row_<feature>_<mode>_<key>.json` in the scene,
/// the key a fingerprint of all it was computed from: this build, the pose files and the
/// focal lengths, the test pairs, each frame's size and modification time, the settings.
/// A change to any of them names another file.
pub fn cached_row(pairs: &ScenePairs, kind: FeatureKind, cfg: &BaselineConfig) -> Result<std::path::PathBuf> {
    use crate::data::fingerprint::Fnv64;
    let scene = pairs.scene.root.as_path();
    let mut h = Fnv64::default();
    h.bytes(crate::VERSION.as_bytes()).bytes(crate::data::fingerprint::scene(scene)?.as_bytes());
    h.bytes(&std::fs::read(scene.join("reconstruction.nvm")).unwrap_or_default());
    h.bytes(format!("{kind:?} {cfg:?}").as_bytes());
    for p in &pairs.test {
        for image in [&p.image_a, &p.image_b] {
            h.bytes(image.as_bytes()).bytes(&[0]).file_stamp(&scene.join(image));
        }
    }
    Ok(scene.join(format!("{}{}.json", row_stem(kind, cfg.mode), h.hex())))
}

fn row_stem(kind: FeatureKind, mode: Mode) -> String {
    format!("keypoint_row_{}_{}_", kind.name().to_lowercase(), if mode == Mode::Small { "small" } else { "full" })
}

/// Removes the rows of the same method kept for earlier frames or settings beside `keep`.
fn forget_other_rows(keep: &Path) {
    let (Some(dir), Some(name)) = (keep.parent(), keep.file_name().and_then(|n| n.to_str())) else { return };
    let Some(stem) = name.rfind('_').map(|i| &name[..=i]) else { return };
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let other = e.file_name().to_string_lossy().into_owned();
        if other != name && other.starts_with(stem) && other.ends_with(".json") {
            let _ = std::fs::remove_file(e.path());
        }
    }
}
