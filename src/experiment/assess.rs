//! A checkpoint evaluated on a split of a scene: loaded, its pairs preprocessed with the
//! checkpoint's own mean image and frame size, predicted, and their errors gathered as an
//! `Evaluation` (the same results files, tables and plots as every method's).

use super::evaluate::evaluate;
use super::progress::Progress;
use super::report::Evaluation;
use super::train::{mean_from_checkpoint, short_side_from_checkpoint, CropFocals};
use crate::data::scene_pairs::ScenePairs;
use crate::checkpoint;
use crate::error::{input_err, Error, Result};
use crate::gpu::Gpu;
use std::path::{Path, PathBuf};

/// Evaluates the checkpoint at `path` on `split` of `scene` (the scene its run trained on
/// when None), from `crops` crops per frame (see `evaluate`), with a progress bar unless `quiet`.
pub fn evaluate_checkpoint(gpu: &Gpu, path: &Path, scene: Option<&Path>, split: &str, crops: usize, quiet: bool) -> Result<Evaluation> {
    let loaded = checkpoint::load(path, gpu)?;
    let scene: PathBuf = match scene {
        Some(s) => s.to_path_buf(),
        None => {
            let scene = loaded.metadata.get("scene").map(PathBuf::from).ok_or_else(|| input_err(path, None, "the checkpoint names no scene; give --scene"))?;
            // The scene the checkpoint names must still be the one it trained on (a
            // re-rendered scene or another one at the same relative path would give
            // plausible but wrong numbers).
            if let Some(fp) = loaded.metadata.get("scene_fingerprint") {
                crate::data::fingerprint::check_scene(&scene, fp, &format!("the checkpoint {}", path.display()))?;
            }
            scene
        }
    };
    let pair_seed = loaded.metadata.get("pair_seed").and_then(|s| s.parse().ok()).unwrap_or(1);
    let pairs = ScenePairs::load(&scene, pair_seed)?;
    let list = pairs.split(split).ok_or_else(|| Error::Training(format!("--split expects train, validation or test, got {split:?}")))?;
    if list.is_empty() {
        return Err(Error::Training(format!("{}: the {split} split has no pairs", scene.display())));
    }
    let mean = mean_from_checkpoint(&loaded, path)?;
    let short_side = short_side_from_checkpoint(&loaded);
    let mut progress = Progress::new(&format!("evaluating {split} pairs"), 0, (crops.max(1) * list.len()) as u64, quiet);
    let started = std::time::Instant::now();
    // A model trained on crop-turned labels predicts between the crops' cameras.
    let crop_focals = (loaded.metadata.get("crop_rotation").map(String::as_str) == Some("true")).then(|| CropFocals::read(&scene, list)).transpose()?;
    let errors = evaluate(&loaded.model, &scene, list, &mean, short_side, crops, crop_focals.as_ref(), |done, _| progress.update(done as u64, ""))?;
    progress.finish();
    let step = loaded.optimizer.step;
    let mut eval = Evaluation::new(loaded.model.config.variant.paper_name(), &pairs.scene.name(), split, &format!("{}, step {step}", path.display()), list, &errors);
    eval.seconds_per_pair = Some(started.elapsed().as_secs_f64() / list.len() as f64);
    Ok(eval)
}
