//! A checkpoint evaluated on a split of a scene: loaded, its pairs preprocessed with the
//! checkpoint's own mean image and frame size, predicted, and their errors gathered as an
//! `Evaluation` (the same results files, tables and plots as every method's).

use super::evaluate::{errors_of, estimate};
use super::progress::Progress;
use super::report::Evaluation;
use super::train::{mean_from_checkpoint, short_side_from_checkpoint, CropFocals};
use crate::data::scene_pairs::ScenePairs;
use crate::checkpoint;
use crate::error::{input_err, Error, Result};
use crate::gpu::Gpu;
use std::path::{Path, PathBuf};

/// Evaluates the checkpoint at `path` on `split` of `scene` (the scene its run trained on
/// when None), from `crops` crops per frame (see `evaluate`), with a progress bar unless
/// `quiet`; also returns the scene's folder.
pub fn evaluate_checkpoint(gpu: &Gpu, path: &Path, scene: Option<&Path>, split: &str, crops: usize, quiet: bool) -> Result<(Evaluation, PathBuf)> {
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
    // The run's own scene, whose pair lists have changed since: the numbers are not the
    // run's (the split is judged as it is now, which may be what is wanted).
    let same_scene = loaded.metadata.get("scene_fingerprint").is_some_and(|fp| crate::data::fingerprint::scene(&scene).is_ok_and(|now| now == *fp));
    if same_scene && loaded.metadata.get("pairs_fingerprint").is_some_and(|fp| *fp != pairs.fingerprint()) {
        eprintln!("warning: the scene's pairs ({}) are not those the checkpoint's run was trained and tested on: its {split} split is judged as it is now", pairs.source);
    }
    let list = pairs.split(split).ok_or_else(|| Error::Training(format!("--split expects train, validation or test, got {split:?}")))?;
    if list.is_empty() {
        return Err(Error::Training(format!("{}: the {split} split has no pairs", scene.display())));
    }
    let mean = mean_from_checkpoint(&loaded, path)?;
    let short_side = short_side_from_checkpoint(&loaded);
    for warning in frames_unlike_training(&scene, split, list, &mean, short_side) {
        eprintln!("warning: {warning}");
    }
    let mut progress = Progress::new(&format!("evaluating {split} pairs"), 0, (crops.max(1) * list.len()) as u64, quiet);
    let started = std::time::Instant::now();
    // A model trained on crop-turned labels predicts between the crops' cameras.
    let crop_focals = (loaded.metadata.get("crop_rotation").map(String::as_str) == Some("true")).then(|| CropFocals::read(&scene, list)).transpose()?;
    let estimates = estimate(&loaded.model, &scene, list, &mean, short_side, crops, crop_focals.as_ref(), |done, _| progress.update(done as u64, ""))?;
    progress.finish();
    let step = loaded.optimizer.step;
    let errors = errors_of(&estimates, list);
    let mut eval = Evaluation::new(loaded.model.config.variant.paper_name(), &pairs.scene.name(), split, &format!("{}, step {step}", path.display()), list, &errors)
        .with_estimates(estimates.into_iter().map(Some));
    eval.seconds_per_pair = Some(started.elapsed().as_secs_f64() / list.len() as f64);
    Ok((eval, scene))
}

/// The split's frames of another shape than the training frames (`mean`: their mean at the
/// network's short side; `preprocess::shaped_like`), one sentence per size found: another
/// camera or another scene. Every frame that reads at another size than the mean (these,
/// and a resize's rounding a pixel off) is cropped minus the mean's centre crop, as
/// `predict` treats photos, and judged all the same; the network knows only its training
/// camera. A frame whose header cannot be read is left to the loader, which names it. Grey
/// frames for a network trained on colour ones are said too (`preprocess::colour_warning`).
pub fn frames_unlike_training(scene: &Path, split: &str, pairs: &[crate::data::pairs::PairRecord], mean: &crate::data::preprocess::MeanImage, short: u32) -> Vec<String> {
    let frames: std::collections::BTreeSet<&str> = pairs.iter().flat_map(|p| [p.image_a.as_str(), p.image_b.as_str()]).collect();
    let mut by_size: std::collections::BTreeMap<(u32, u32), (usize, &str)> = std::collections::BTreeMap::new();
    for frame in &frames {
        let Ok((w, h)) = image::image_dimensions(scene.join(frame)) else { continue };
        if !crate::data::preprocess::shaped_like(w, h, mean) {
            by_size.entry((w, h)).or_insert((0, frame)).0 += 1;
        }
    }
    // Colour against grey is a property of the camera: the first frame tells.
    let grey = frames.first().and_then(|f| image::open(scene.join(f)).ok().map(|img| (*f, img.to_rgb8())));
    let grey = grey.and_then(|(f, img)| crate::data::preprocess::colour_warning(&img, mean).map(|_| f));
    let colour = grey.map(|first| {
        format!("the {split} frames of {} are grey ({first}, the first, has three equal channels); the network was trained on colour frames: its poses are less reliable", scene.display())
    });
    by_size
        .into_iter()
        .map(|((w, h), (count, first))| {
            let (rw, rh) = crate::data::preprocess::resized_size(w, h, short);
            format!(
                "{count} of the {} {split} frames of {} are {w}x{h} (read at {rw}x{rh}; {first} among them), unlike the training frames ({}x{} as the network reads them): \
                 each is judged on its crop minus the training mean's centre, and the network knows only its training camera",
                frames.len(),
                scene.display(),
                mean.width,
                mean.height
            )
        })
        .chain(colour)
        .collect()
}
