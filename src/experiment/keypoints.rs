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

/// Runs the baseline on a split of the scene's pairs (generated with `pair_seed` unless
/// the scene has pair lists) on `workers` threads, with progress bars unless `quiet`.
pub fn evaluate_split(scene: &Path, split: &str, pair_seed: u64, kind: FeatureKind, cfg: &BaselineConfig, workers: usize, quiet: bool) -> Result<Evaluation> {
    let pairs = ScenePairs::load(scene, pair_seed)?;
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
    let mut eval = Evaluation::new(&label, &pairs.scene.name(), split, &source, list, &errors);
    for (p, o) in eval.pairs.iter_mut().zip(&outcomes) {
        p.failure = o.failure.clone();
        p.correct_share = o.correct_share.map(|s| s.0);
        p.correct_share_kept = o.correct_share.map(|s| s.1);
    }
    eval.seconds_per_pair = Some(started.elapsed().as_secs_f64() / list.len() as f64);
    Ok(eval)
}

/// The paper's two keypoint rows on a scene's test pairs: SURFSmall and SURFFull, with the
/// authors' settings, on every core.
pub fn paper_rows(scene: &Path, pair_seed: u64, quiet: bool) -> Result<Vec<Evaluation>> {
    let workers = crate::workers::default_count();
    [Mode::Small, Mode::Full]
        .into_iter()
        .map(|mode| evaluate_split(scene, "test", pair_seed, FeatureKind::Surf, &BaselineConfig { mode, ..BaselineConfig::default() }, workers, quiet))
        .collect()
}
