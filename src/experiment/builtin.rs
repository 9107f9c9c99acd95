//! The built-in job, `rpnet-gpu train` with no scene: the paper's comparison on a laptop.
//! A synthetic street (`SynthConfig::builtin`) rendered once into `rpnet-data/synthetic`,
//! RPNet trained on it with the quick config of the adapter, then its test medians beside
//! SURFSmall, SURFFull and the floors of predictors that see no image, split by pair kind
//! and by whether the keypoints worked, with the paper's Fig. 2 and 3, and a verdict.

use super::comparison::Comparison;
use super::progress::Progress;
use super::config::TrainConfig;
use super::report::Evaluation;
use super::train::RunDir;
use crate::data::synth::{self, SynthConfig};
use crate::error::Result;
use std::path::Path;

/// Where the built-in job keeps its scene (relative to the working directory).
pub const DEFAULT_SCENE: &str = "rpnet-data/synthetic";

/// The job's target: RPNet's test medians at most this share of both no-image floors
/// (the paper's RPNetFC reaches 0.27 of KingsCollege's translation floor).
pub const TARGET_RATIO: f64 = 0.35;

/// The built-in scene: rendered once, then found again by a stamp of the config it was
/// rendered with. The stamp is written last, so a render cut short, or one from another
/// version's config, is rendered again. Jobs started together render it once: the others
/// wait for it (`render.lock`) instead of writing the same frames over the ones a finished
/// render's job is reading. Returns whether it rendered.
pub fn ensure_scene(dir: &Path, quiet: bool) -> Result<bool> {
    let cfg = SynthConfig::builtin();
    let rendered = || std::fs::read_to_string(stamp_path(dir)).is_ok_and(|s| s == stamp()).then_some(false);
    let waiting = || {
        if !quiet {
            eprintln!("waiting for another job rendering {} (its lock: {})", dir.display(), dir.join(RENDER_LOCK).display());
        }
    };
    crate::fsutil::once_across_processes(&dir.join(RENDER_LOCK), rendered, waiting, || {
        let frames = cfg.train_sequences * cfg.frames_per_sequence + cfg.test_sequences * cfg.test_frames_per_sequence.unwrap_or(cfg.frames_per_sequence);
        let mut progress = Progress::new("rendering the built-in synthetic scene", 0, frames as u64, quiet);
        let summary = synth::generate(dir, &cfg, |done, _| progress.update(done as u64, "frames"))?;
        progress.finish();
        write_stamp(dir)?;
        if !quiet {
            eprintln!("rendered {} ({} frames in {:.1} s)", dir.display(), summary.train_frames + summary.test_frames, summary.seconds);
        }
        Ok(true)
    })
}

/// The lock a job holds on the built-in scene's folder while it renders it.
pub const RENDER_LOCK: &str = "render.lock";

fn stamp_path(dir: &Path) -> std::path::PathBuf {
    dir.join("builtin_scene.txt")
}

/// The config the built-in scene is rendered with, as its stamp holds it.
fn stamp() -> String {
    format!("{:?}\n", SynthConfig::builtin())
}

/// Marks `dir` as holding the built-in render (what `ensure_scene` does once it has
/// rendered; a test marks a tiny scene so, to run the job without its render).
pub fn write_stamp(dir: &Path) -> Result<()> {
    crate::fsutil::write_atomic(&stamp_path(dir), stamp().as_bytes())
}

/// An earlier built-in job cut short (Ctrl-C, a crash, a closed laptop) that a job with
/// `cfg` would repeat: the newest run folder in `runs` named `stem-N` whose config is
/// `cfg` in every setting but the steps (its scene the same folder, its pose files and
/// pairs unchanged), whose checkpoint is at most `cfg.steps` in, which has no comparison yet
/// (the job's last file) and which no trainer holds. The job then resumes it instead of
/// starting over: a resumed run ends bit for bit where an uninterrupted one does. Returns
/// the folder and its checkpoint's step.
pub fn unfinished_run(runs: &Path, stem: &str, cfg: &TrainConfig) -> Option<(RunDir, u64)> {
    let scene = std::fs::canonicalize(&cfg.scene).ok()?;
    let fingerprint = crate::data::fingerprint::scene(&scene).ok()?;
    let pairs = crate::data::scene_pairs::ScenePairs::load(&scene, cfg.pair_seed).ok()?.fingerprint();
    // What a run records as it goes (its history, the weights it kept) is not a setting.
    let wanted = TrainConfig { scene, scene_fingerprint: Some(fingerprint), pairs_fingerprint: None, history: Vec::new(), steps: 0, kept_weights: None, ..cfg.clone() };
    let mut candidates: Vec<(u64, RunDir)> = std::fs::read_dir(runs)
        .ok()?
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let n: u64 = name.strip_prefix(stem)?.strip_prefix('-')?.parse().ok()?;
            Some((n, RunDir(e.path())))
        })
        .collect();
    candidates.sort_by_key(|(n, _)| std::cmp::Reverse(*n));
    candidates.into_iter().find_map(|(_, run)| {
        let saved = TrainConfig::load(&run.config()).ok()?;
        // Trained on other pairs (older runs recorded none): a resume would refuse it.
        if saved.pairs_fingerprint.as_ref().is_some_and(|fp| *fp != pairs) {
            return None;
        }
        if (TrainConfig { history: Vec::new(), steps: 0, pairs_fingerprint: None, kept_weights: None, ..saved } != wanted) || run.0.join("comparison").join("comparison.json").exists() {
            return None;
        }
        // No checkpoint: stopped in its first step (it starts again in its folder).
        let step: u64 = if run.last().exists() { crate::checkpoint::read_safetensors(&run.last()).ok()?.metadata.get("step")?.parse().ok()? } else { 0 };
        // Held by a trainer that is still running: not this job's to take.
        let free = run.lock().is_ok();
        (free && step <= cfg.steps).then_some((run, step))
    })
}

/// A network's test medians over the no-image floors'.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    pub translation: f64,
    pub rotation: f64,
}

impl Verdict {
    pub fn of(eval: &Evaluation) -> Verdict {
        Verdict {
            translation: eval.summary.median_translation_m / eval.floor.median_translation_m,
            rotation: eval.summary.median_rotation_deg / eval.floor.median_rotation_deg,
        }
    }

    /// Both medians within TARGET_RATIO of their floors.
    pub fn holds(&self) -> bool {
        self.translation <= TARGET_RATIO && self.rotation <= TARGET_RATIO
    }

    pub fn line(&self, method: &str, seed: u64) -> String {
        format!(
            "{method} (seed {seed}): translation {:.2} of the T = 0 floor, rotation {:.2} of the identity floor: {}",
            self.translation,
            self.rotation,
            if self.holds() { format!("within {TARGET_RATIO} of both floors (the job's target)") } else { format!("NOT within {TARGET_RATIO} of both floors (the job's target)") }
        )
    }
}

/// The paper's comparison on the network's test pairs: SURFSmall and SURFFull on the same
/// pairs, the table split by pair kind and keypoint success, Figs. 2-3 and comparison.json
/// written to `dir`; and the network's verdict.
pub fn compare(network: Evaluation, scene: &Path, pair_seed: u64, dir: &Path, quiet: bool) -> Result<(Comparison, Verdict)> {
    let verdict = Verdict::of(&network);
    let mut evals = vec![network];
    evals.extend(super::keypoints::paper_rows(scene, pair_seed, quiet)?);
    Ok((super::comparison::write(&evals, scene, dir)?, verdict))
}
