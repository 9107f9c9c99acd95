//! The paper's experiment as one command (`rpnet-gpu experiment`): PoseNet, RPNet, RPNet+
//! and RPNetFC trained on a scene with the paper's settings or the quick config, each
//! evaluated on the test pairs, SURFSmall and SURFFull on the same pairs, and one report
//! (`comparison::write`) in the experiment's folder. Each step leaves its files there and
//! is skipped when they are already present, so an experiment cut short picks up where it
//! stopped (a run cut short resumes from its last checkpoint).

use super::comparison::{self, Comparison};
use super::config::{SceneSize, TrainConfig};
use super::keypoints;
use super::report::{self, Evaluation};
use super::stages::Stages;
use super::train::{self, RunDir, TrainOptions};
use crate::data::scene_pairs::ScenePairs;
use crate::baseline::evaluate::FeatureKind;
use crate::baseline::Mode;
use crate::error::Result;
use crate::gpu::Gpu;
use crate::nn::googlenet::Variant;
use std::path::{Path, PathBuf};

pub struct SuiteOptions {
    pub scene: PathBuf,
    pub out: PathBuf,
    pub variants: Vec<Variant>,
    /// The quick config of the adapter (minutes per variant) instead of the paper's.
    pub quick: bool,
    /// Overrides the configs' step count (a smoke test).
    pub steps: Option<u64>,
    /// Overrides the configs' pairs per step (a scene too small for them).
    pub batch: Option<usize>,
    pub seed: u64,
    pub replicas: usize,
    pub quiet: bool,
}

/// What one step of the experiment did, for the log.
pub enum Event<'a> {
    Training(Variant, &'a Path),
    Trained(Variant, f64),
    Skipped(String),
    Keypoints(&'a str),
}

fn results_of(run: &RunDir) -> PathBuf {
    run.0.join("test_results.json")
}

/// Runs the experiment; `log` hears of each step, `stages` times each variant, keypoint row
/// and the comparison (work found done is left out).
pub fn run(gpu: &Gpu, opts: &SuiteOptions, stages: &mut Stages, mut log: impl FnMut(Event)) -> Result<Comparison> {
    std::fs::create_dir_all(&opts.out).map_err(|e| crate::error::input_err(&opts.out, None, format!("cannot create: {e}")))?;
    let cpu = gpu.adapter().device_type == "Cpu";
    let pairs = ScenePairs::load(&opts.scene, 1)?;
    let mut evals = Vec::new();
    for &variant in &opts.variants {
        let run = RunDir(opts.out.join(variant.file_name()));
        let results = results_of(&run);
        if results.exists() {
            log(Event::Skipped(format!("{}: already evaluated ({})", variant.paper_name(), results.display())));
            evals.push(Evaluation::load(&results)?);
            stages.skip();
            continue;
        }
        let resume = run.config().exists();
        let mut cfg = if opts.quick { TrainConfig::quick_for_scene(variant, &opts.scene, cpu, SceneSize::of(&pairs.train)) } else { TrainConfig::full(variant, &opts.scene, pairs.train.len()) };
        cfg.seed = opts.seed;
        if let Some(batch) = opts.batch {
            cfg.batch = batch;
            if let Some(steps) = cfg.length.as_ref().map(|l| l.steps(batch)) {
                cfg.set_steps(steps);
            }
        }
        if let Some(steps) = opts.steps {
            cfg.length = None;
            cfg.set_steps(steps);
        }
        log(Event::Training(variant, &run.0));
        let outcome = train::train(gpu, &run, &cfg, &TrainOptions { resume, quiet: opts.quiet, replicas: opts.replicas.min(cfg.batch).max(1), scene: None, command: std::env::args().collect() })?;
        log(Event::Trained(variant, outcome.seconds));
        let cfg = TrainConfig::load(&run.config())?;
        let (mut eval, _) = super::assess::evaluate_checkpoint(gpu, &run.final_checkpoint(cfg.test_checkpoint), Some(&opts.scene), "test", 1, opts.quiet)?;
        eval.method = format!("{} ({})", variant.paper_name(), if opts.quick { "quick" } else { "paper" });
        eval.summary.method = eval.method.clone();
        report::write_evaluation(&run.0, "test_", &eval)?;
        evals.push(eval);
        stages.end(&format!("{} (trained, evaluated)", variant.paper_name()));
        stages.part("training", outcome.seconds);
    }
    for mode in [Mode::Small, Mode::Full] {
        let label = keypoints::method_label(FeatureKind::Surf, mode);
        let file = opts.out.join(format!("baseline_surf_{}_test_results.json", if mode == Mode::Small { "small" } else { "full" }));
        if file.exists() {
            log(Event::Skipped(format!("{label}: already evaluated ({})", file.display())));
            evals.push(Evaluation::load(&file)?);
            stages.skip();
            continue;
        }
        log(Event::Keypoints(&label));
        let eval = keypoints::kept_row(&pairs, mode, opts.quiet)?;
        let prefix = file.file_name().and_then(|n| n.to_str()).and_then(|n| n.strip_suffix("results.json")).unwrap_or("baseline_").to_string();
        report::write_evaluation(&opts.out, &prefix, &eval)?;
        evals.push(eval);
        stages.end(&label);
    }
    let comparison = comparison::write(&evals, &opts.scene, &opts.out)?;
    stages.end("comparison");
    stages.save(&opts.out.join("times.json"))?;
    Ok(comparison)
}
