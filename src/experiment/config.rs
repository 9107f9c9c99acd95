//! What a training run is: the scene, the network, the loss weights, the optimiser and the
//! schedule of validation and checkpoints. Saved as `config.json` in the run folder so a
//! run can be resumed and reported exactly as it was started.

use crate::data::preprocess::SHORT_SIDE;
use crate::error::{input_err, Result};
use crate::nn::googlenet::{ModelConfig, Variant};
use crate::nn::model::Init;
use crate::nn::optim::{OptimizerConfig, OptimizerKind, StepSchedule};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainConfig {
    /// The scene folder (Cambridge layout); absolute once a run has started.
    pub scene: PathBuf,
    /// The fingerprint of the scene's pose files (`data::fingerprint::scene`), recorded
    /// when the run starts. Older configs lack it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_fingerprint: Option<String>,
    /// The fingerprint of the pairs the run trains, validates and tests on
    /// (`ScenePairs::fingerprint`), recorded when it starts. Older configs lack it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pairs_fingerprint: Option<String>,
    pub model: ModelConfig,
    /// Frames are resized so their smaller side is this before cropping `model.input`.
    pub short_side: u32,
    pub optimizer: OptimizerConfig,
    /// Pairs per step.
    pub batch: usize,
    pub steps: u64,
    pub seed: u64,
    /// Parameter initialisation when no ONNX file is given.
    pub init: Init,
    /// An ONNX GoogLeNet (bvlc_googlenet) whose weights the trunk starts from.
    pub init_onnx: Option<PathBuf>,
    /// Random crops for training (the paper's augmentation); else centre crops.
    pub random_crops: bool,
    /// Flip half the training pairs left to right, poses mirrored to match (not in the
    /// paper; off in the full config). Older configs lack it: off.
    #[serde(default)]
    pub mirror: bool,
    /// A random crop's labels are those of the camera turned to look through it
    /// (`Pose::looking_through_crop`, focal lengths from the scene's reconstruction.nvm):
    /// the crop's offset is a rotation, not label noise (not in the paper). Older configs
    /// lack it: off.
    #[serde(default)]
    pub crop_rotation: bool,
    /// Steps between validations (0: none).
    pub validate_every: u64,
    /// Validation pairs used each time (0: all).
    pub validation_pairs: usize,
    /// Steps between checkpoints (the last step always gets one).
    pub checkpoint_every: u64,
    /// Seed of the train / validation / test pair lists.
    pub pair_seed: u64,
    /// The checkpoint `train` evaluates on the test pairs at the end. Older configs lack
    /// it: the best on validation.
    #[serde(default)]
    pub test_checkpoint: TestCheckpoint,
    /// The running mean of the weights over the end of the run (`average.safetensors`).
    /// Older configs lack it: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub average: Option<WeightAveraging>,
    /// The run is the built-in job's (`train` without a scene): resumed, it ends with the
    /// job's comparison as it would have. Older configs lack it: not.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub builtin_job: bool,
    /// How the run's length was chosen, for a recipe sized to its scene (the quick
    /// recipe: passes over the training pairs, a time budget on a CPU adapter). Older
    /// configs and runs given --steps lack it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length: Option<RunLength>,
    /// Which weights the test takes and why (written when training ends).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kept_weights: Option<String>,
    /// Every command that trained in the run folder: the start, then each resume.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub history: Vec<Invocation>,
}

/// One command that trained a run: what was typed, by which build, when, on what.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Invocation {
    pub command: Vec<String>,
    pub version: String,
    /// UTC, ISO 8601.
    pub started: String,
    pub device: String,
    /// The step it started at (0 for the run's start).
    pub from_step: u64,
}

impl Invocation {
    pub fn now(command: Vec<String>, device: String, from_step: u64) -> Invocation {
        Invocation { command, version: crate::VERSION.to_string(), started: utc_now(), device, from_step }
    }
}

/// The current time as `YYYY-MM-DDTHH:MM:SSZ` (days to civil date: Howard Hinnant's algorithm).
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86400), secs.rem_euclid(86400));
    let z = days + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

/// Snapshots of the weights from step `from` on, one every `every` steps, averaged
/// (`nn::average`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct WeightAveraging {
    pub from: u64,
    pub every: u64,
}

impl WeightAveraging {
    /// Whether the weights after `done` steps are one of the snapshots.
    pub fn takes(&self, done: u64) -> bool {
        done >= self.from && (done - self.from).is_multiple_of(self.every.max(1))
    }
}

/// The quick recipe's length: this many passes over the scene's training pairs, never
/// fewer than `QUICK_MIN_STEPS` steps. Both scenes it was tuned on have about 1,400
/// training pairs, and 1500 steps of 32 were 35 passes over ShopFacade's; a scene of 8,700
/// pairs given the same 1500 steps (5.5 passes) did not learn, and did at 22 passes
/// (docs/EXPERIMENTS.md, issue 49).
pub const QUICK_PASSES: f64 = 32.0;
/// The CPU quick config's own length, the fewest steps its sized recipe takes (on a GPU
/// its 3000).
pub const QUICK_MIN_STEPS: u64 = 1500;
/// On a CPU adapter the quick recipe's training loop is cut to this many seconds (a run
/// of a large scene ends, test included, within half an hour); never below
/// `QUICK_MIN_STEPS`, so the built-in job is never cut.
pub const QUICK_CPU_BUDGET_S: f64 = 25.0 * 60.0;
/// The steps a run times before it decides whether its budget cuts it.
pub const BUDGET_TIMED_STEPS: u64 = 20;

/// What the quick recipe sizes itself by: the training pairs and their median baseline
/// (the length of the relative translation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneSize {
    pub train_pairs: usize,
    pub median_baseline_m: f64,
}

impl SceneSize {
    pub fn of(train: &[crate::data::pairs::PairRecord]) -> SceneSize {
        let median_baseline_m = crate::data::pairs::pair_stats(train).map_or(REFERENCE_BASELINE_M, |s| s.median_length);
        SceneSize { train_pairs: train.len(), median_baseline_m }
    }
}

/// The median training baseline of the scene the quick recipe's beta and learning rate
/// were tuned on (the built-in street: `pairs --scene rpnet-data/synthetic --show`).
pub const REFERENCE_BASELINE_M: f64 = 6.50;

/// The quick recipe's position unit for a scene of median training baseline
/// `median_baseline_m`: that baseline over the built-in street's, so the translation and
/// rotation terms of the loss keep the balance beta was tuned for (in metres, a scene
/// with baselines twice as long weighs the translation twice as much, as if beta were
/// halved). Rounded to 3 digits, so it reads as a number; at least a millimetre.
pub fn scene_position_unit(median_baseline_m: f64) -> f64 {
    if !(median_baseline_m.is_finite() && median_baseline_m > 0.0) {
        return 1.0;
    }
    ((median_baseline_m / REFERENCE_BASELINE_M * 1000.0).round() / 1000.0).max(1e-3)
}

/// How a run sized to its scene got its step count.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunLength {
    /// Passes over the training pairs asked for.
    pub passes: f64,
    pub train_pairs: usize,
    /// The fewest steps the recipe takes.
    pub min_steps: u64,
    /// The training loop's budget in seconds (None: no budget).
    pub budget_s: Option<f64>,
    /// Where the budget was checked, once timed, and what it decided (None: not yet).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub budget_checked: Option<String>,
}

impl RunLength {
    /// The steps `passes` over the pairs take in batches of `batch`, at least `min_steps`.
    pub fn steps(&self, batch: usize) -> u64 {
        ((self.passes * self.train_pairs as f64 / batch.max(1) as f64).ceil() as u64).max(self.min_steps)
    }

    /// The passes over the training pairs that `steps` steps of `batch` make.
    pub fn passes_of(&self, steps: u64, batch: usize) -> f64 {
        steps as f64 * batch as f64 / self.train_pairs.max(1) as f64
    }

    /// The line a run prints and logs about its length.
    pub fn describe(&self, steps: u64, batch: usize) -> String {
        let asked = self.steps(batch);
        let mut line = format!(
            "length: {steps} steps of {batch} pairs, {:.1} passes over the {} training pairs (the recipe: {} passes, at least {} steps",
            self.passes_of(steps, batch),
            self.train_pairs,
            self.passes,
            self.min_steps
        );
        if let Some(b) = self.budget_s {
            line += &format!(", the training loop within {:.0} min on a CPU adapter", b / 60.0);
        }
        line += ")";
        if steps < asked {
            line += &format!("; cut from {asked} steps");
        }
        if let Some(c) = &self.budget_checked {
            line += &format!("; {c}");
        }
        line
    }
}

/// Which checkpoint a run is judged by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TestCheckpoint {
    /// The best on validation (the last when the run has none).
    #[default]
    Best,
    /// The end of the fixed training budget.
    Last,
    /// The running mean of the weights (`TrainConfig::average`; the last when the run
    /// averages none).
    Average,
    /// The last, unless validation says the run overfit: its last validation score more
    /// than `OVERFIT_MARGIN` above its best, then the best (`RunDir::kept_weights`).
    Auto,
}

/// How far (as a share) the last validation score may lie above the best before `Auto`
/// keeps the best weights. Validation is a few dozen pairs of one held-out walk: its
/// score wanders by about a tenth between validations where the test error falls (the
/// large held-out scene of issue 49: last 1.01, best 0.90 at step 4800, and the last
/// weights tested better, 0.35 / 0.57 of the floors against 0.40 / 0.57).
pub const OVERFIT_MARGIN: f64 = 0.15;

impl TestCheckpoint {
    /// Its name on the command line and in config.json.
    pub fn name(self) -> &'static str {
        match self {
            TestCheckpoint::Best => "best",
            TestCheckpoint::Last => "last",
            TestCheckpoint::Average => "average",
            TestCheckpoint::Auto => "auto",
        }
    }

    pub fn from_name(name: &str) -> Option<TestCheckpoint> {
        [TestCheckpoint::Best, TestCheckpoint::Last, TestCheckpoint::Average, TestCheckpoint::Auto].into_iter().find(|c| c.name() == name)
    }
}

/// The short side the frames are resized to for an input crop: 256 for 224, in proportion
/// otherwise, so a small network sees the same field of view.
pub fn short_side_for(input: usize) -> u32 {
    ((input as f64 * SHORT_SIDE as f64 / 224.0).round() as u32).max(input as u32)
}

impl TrainConfig {
    /// The authors' settings for a variant (docs/REFERENCE.md): Nesterov momentum 0.9, weight
    /// decay 1e-2, lr x0.9 every 80 epochs; lr and batch per variant. `pairs` (the number of
    /// training pairs) turns epochs into steps; 400 epochs is our choice, the paper gives none.
    pub fn full(variant: Variant, scene: &Path, pairs: usize) -> TrainConfig {
        let (lr, batch) = match variant {
            Variant::RpNetFc => (1e-3, 32),
            _ => (1e-5, 64),
        };
        let steps_per_epoch = (pairs / batch).max(1) as u64;
        TrainConfig {
            scene: scene.to_path_buf(),
            scene_fingerprint: None,
            pairs_fingerprint: None,
            model: ModelConfig::full(variant),
            short_side: SHORT_SIDE,
            optimizer: OptimizerConfig {
                kind: OptimizerKind::Sgd { momentum: 0.9, nesterov: true },
                schedule: StepSchedule { base: lr, gamma: 0.9, every: 80 * steps_per_epoch },
                weight_decay: 1e-2,
                xyz_decay: true,
            },
            batch,
            steps: 400 * steps_per_epoch,
            seed: 1,
            init: Init::Xavier,
            init_onnx: None,
            random_crops: true,
            mirror: false,
            crop_rotation: false,
            validate_every: 5 * steps_per_epoch,
            validation_pairs: 0,
            checkpoint_every: 5 * steps_per_epoch,
            pair_seed: 1,
            test_checkpoint: TestCheckpoint::Best,
            average: None,
            builtin_job: false,
            length: None,
            kept_weights: None,
            history: Vec::new(),
        }
    }

    /// The quick recipe sized to a scene (`QUICK_PASSES` over its training pairs, at least
    /// `QUICK_MIN_STEPS`, on a CPU adapter within `QUICK_CPU_BUDGET_S`; the schedule's cuts
    /// and the validations keep their share of the longer run), its positions in units of
    /// the scene's scale (`scene_position_unit`).
    pub fn quick_for_scene(variant: Variant, scene: &Path, cpu_adapter: bool, size: SceneSize) -> TrainConfig {
        let mut cfg = TrainConfig::quick(variant, scene, cpu_adapter);
        // At least the config's own length (1500 steps on a CPU adapter, 3000 on a GPU).
        let length = RunLength { passes: QUICK_PASSES, train_pairs: size.train_pairs, min_steps: cfg.steps, budget_s: cpu_adapter.then_some(QUICK_CPU_BUDGET_S), budget_checked: None };
        cfg.set_steps(length.steps(cfg.batch));
        cfg.length = Some(length);
        cfg.model.position_unit_m = scene_position_unit(size.median_baseline_m);
        cfg
    }

    /// A new step count, the learning-rate cuts, validations and averaging start keeping
    /// their share of the run.
    pub fn set_steps(&mut self, steps: u64) {
        let old = self.steps.max(1);
        let rescale = |v: u64| if v == 0 { 0 } else { (v * steps / old).max(1) };
        self.optimizer.schedule.every = rescale(self.optimizer.schedule.every);
        self.validate_every = rescale(self.validate_every);
        if let Some(a) = self.average.as_mut() {
            a.from = rescale(a.from);
        }
        self.steps = steps;
    }

    /// The built-in demo: a network small enough to train in minutes on the adapter found.
    /// On a CPU adapter (lavapipe) a 64-pixel input at an eighth of GoogLeNet's width; on a
    /// GPU the full width at 224. Adam from Xavier's init, since the small net starts from
    /// scratch; judged at its last step unless it overfit (see `test_checkpoint`); its
    /// length fixed here (the built-in job's), sized to a scene by `quick_for_scene`;
    /// rotation weighted 30x
    /// (beta) for RPNet and 5x for RPNetFC, because at beta 1 a net this small learns the
    /// translation and leaves the rotation at the identity floor.
    pub fn quick(variant: Variant, scene: &Path, cpu_adapter: bool) -> TrainConfig {
        // On a CPU adapter 1500 steps of 32 pairs (about 145 pairs/s on two cores, 6
        // minutes): the built-in job takes about 8 minutes with the keypoint baselines,
        // 10m21s on a first run that also renders the scene (docs/BENCHMARKS.md). Batches
        // of 32 see more pairs per second than batches of 8, and the test errors fell
        // (docs/EXPERIMENTS.md); 1500 steps rather than 1000 lower the translation error,
        // and the crops' turns as labels (below) keep the rotation from overfitting then.
        let (input, width, steps, batch) = if cpu_adapter { (64, 0.125, 1500, 32) } else { (224, 1.0, 3000, 16) };
        let mut model = ModelConfig::quick(variant, input, width);
        model.dropout = false;
        // RPNetFC's FC head trades translation for rotation more steeply than RPNet's
        // pose module: on the built-in job (seed 1) beta 30 left its translation at the
        // floor (6.11 m, direction 91 deg), beta 1 its rotation (19.4 deg), beta 5 gave
        // 4.49 m / 7.67 deg (docs/EXPERIMENTS.md).
        match variant {
            Variant::RpNet => model.weights.rel_q = 30.0 * model.weights.rel_t,
            Variant::RpNetFc => model.weights.rel_q = 5.0 * model.weights.rel_t,
            _ => {}
        }
        TrainConfig {
            scene: scene.to_path_buf(),
            scene_fingerprint: None,
            pairs_fingerprint: None,
            model,
            short_side: short_side_for(input),
            optimizer: OptimizerConfig {
                kind: OptimizerKind::Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8 },
                // Cut every third of the run. On a CPU adapter halved (last third at
                // 2.5e-4): over the built-in job's seeds 0-4 its worst test medians were
                // 0.344 / 0.326 of the floors against 0.372 / 0.349 when quartered, and its
                // translation lower on every seed (docs/EXPERIMENTS.md, seventh session; an
                // earlier, smaller job had favoured quartering). The GPU config keeps the
                // quartering, which was not measured against halving there.
                schedule: StepSchedule { base: 1e-3, gamma: if cpu_adapter { 0.5 } else { 0.25 }, every: steps / 3 },
                // Without it the rotation error rises after ~500 steps (the net learns the
                // training walks' headings: 1.4 deg on them against 7.9 deg on the test
                // walks at step 1000, on the earlier built-in job). At 1500 steps 0.03
                // gave the lowest rotation errors of 0.01-0.03 (docs/EXPERIMENTS.md).
                weight_decay: if cpu_adapter { 0.03 } else { 0.0 },
                // Decaying the position outputs shortened the predicted translations (the
                // built-in job, seed 2: 2.44 m with it, 2.14 m without; docs/EXPERIMENTS.md).
                xyz_decay: false,
            },
            batch,
            steps,
            seed: 1,
            init: Init::Xavier,
            init_onnx: None,
            // On the built-in job random crops (the paper's augmentation) lowered the test
            // medians over seeds 0-4 (docs/EXPERIMENTS.md: the worst seed's ratios to the
            // floors from 0.53 / 0.56 to 0.51 / 0.39); not measured on a GPU's config, so
            // off there.
            random_crops: cpu_adapter,
            mirror: false,
            // A random crop of the built-in job's 130x73 frames looks up to 16 degrees aside;
            // labelling it with that turn lowered the worst seed's rotation error at 1000
            // steps and kept 1500 steps from overfitting it (docs/EXPERIMENTS.md). Needs the
            // scene's focal lengths (reconstruction.nvm).
            crop_rotation: cpu_adapter,
            validate_every: steps / 5,
            validation_pairs: 48,
            checkpoint_every: 50,
            pair_seed: 1,
            // The scene's validation hold-out is one walk, and on the built-in scene its
            // score does not follow the test error (measured in docs/EXPERIMENTS.md: test errors fall
            // steadily to the last step while the best validation score can come at step
            // 100), so a run keeps its last weights unless validation says it overfit
            // (`TestCheckpoint::Auto`, `OVERFIT_MARGIN`).
            test_checkpoint: TestCheckpoint::Auto,
            average: None,
            builtin_job: false,
            length: None,
            kept_weights: None,
            history: Vec::new(),
        }
    }

    /// Rejects settings that cannot run, naming the option.
    pub fn check(&self) -> std::result::Result<(), String> {
        let m = &self.model;
        if self.batch == 0 {
            return Err("--batch must be at least 1".into());
        }
        if self.steps == 0 {
            return Err("--steps must be at least 1".into());
        }
        if let Some(a) = self.average {
            if a.every == 0 {
                return Err("--average-every must be at least 1".into());
            }
            if a.from > self.steps {
                return Err(format!("--average-from {} lies past the run's {} steps", a.from, self.steps));
            }
        }
        if crate::nn::googlenet::parameter_specs(m).is_err() {
            return Err(format!("--input {} is too small for GoogLeNet's five poolings (48 works)", m.input));
        }
        if !(m.position_unit_m.is_finite() && m.position_unit_m > 0.0) {
            return Err(format!("--position-unit {} must be a positive number of metres", m.position_unit_m));
        }
        if !(m.width > 0.0 && m.width <= 4.0) {
            return Err(format!("--width {} must lie in (0, 4]", m.width));
        }
        if (self.short_side as usize) < m.input {
            return Err(format!("--short-side {} is smaller than the {} crop", self.short_side, m.input));
        }
        let o = &self.optimizer;
        let lr = o.schedule.base;
        if !(lr.is_finite() && lr > 0.0) {
            return Err(format!("--lr {lr} must be a positive number"));
        }
        let gamma = o.schedule.gamma;
        if !(gamma.is_finite() && gamma > 0.0 && gamma <= 1.0) {
            return Err(format!("--lr-gamma {gamma} must lie in (0, 1] (the factor the learning rate is multiplied by every --lr-every steps)"));
        }
        if !(o.weight_decay.is_finite() && o.weight_decay >= 0.0) {
            return Err(format!("--weight-decay {} must be a non-negative number", o.weight_decay));
        }
        match o.kind {
            OptimizerKind::Sgd { momentum, .. } if !(momentum.is_finite() && (0.0..1.0).contains(&momentum)) => {
                return Err(format!("--momentum {momentum} must lie in [0, 1)"));
            }
            OptimizerKind::Adam { beta1, beta2, eps } if !([beta1, beta2].iter().all(|b| (0.0..1.0).contains(b)) && eps.is_finite() && eps > 0.0) => {
                return Err(format!("Adam's beta1 {beta1} and beta2 {beta2} must lie in [0, 1) and eps {eps} be positive"));
            }
            _ => {}
        }
        for (name, w) in [
            ("--rel-t", m.weights.rel_t),
            ("--rel-q (or --beta)", m.weights.rel_q),
            ("--abs-t", m.weights.abs_t),
            ("--abs-q (or --beta)", m.weights.abs_q),
            ("--aux-weight", m.weights.aux),
        ] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(format!("{name} {w} must be a non-negative number"));
            }
        }
        Ok(())
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).expect("config serialises");
        crate::fsutil::write_atomic(path, text.as_bytes())
    }

    pub fn load(path: &Path) -> Result<TrainConfig> {
        let text = std::fs::read_to_string(path).map_err(|e| input_err(path, None, format!("cannot read the run's config: {e}")))?;
        serde_json::from_str(&text).map_err(|e| input_err(path, Some(e.line()), format!("not a run config: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The quick recipe's length follows the scene: a scene of ShopFacade's size keeps the
    /// 1500 steps it was tuned with, a scene six times larger gets its 32 passes, and the
    /// learning-rate cuts and validations keep their thirds and fifths.
    #[test]
    fn the_quick_recipe_is_sized_by_passes_over_the_scene() {
        let fixed = TrainConfig::quick(Variant::RpNet, Path::new(""), true);
        let size = |train_pairs| SceneSize { train_pairs, median_baseline_m: REFERENCE_BASELINE_M };
        let small = TrainConfig::quick_for_scene(Variant::RpNet, Path::new(""), true, size(1385));
        assert_eq!((small.steps, small.optimizer.schedule.every, small.validate_every), (fixed.steps, fixed.optimizer.schedule.every, fixed.validate_every));
        assert_eq!(small.steps, QUICK_MIN_STEPS);
        let large = TrainConfig::quick_for_scene(Variant::RpNet, Path::new(""), true, size(8700));
        assert_eq!(large.steps, (QUICK_PASSES * 8700.0 / 32.0).ceil() as u64);
        assert_eq!(large.optimizer.schedule.every, large.steps / 3);
        assert_eq!(large.validate_every, large.steps / 5);
        let length = large.length.as_ref().unwrap();
        assert_eq!(length.budget_s, Some(QUICK_CPU_BUDGET_S));
        assert!((length.passes_of(large.steps, large.batch) - QUICK_PASSES).abs() < 0.01);
        assert!(length.describe(large.steps, large.batch).contains("32.0 passes over the 8700 training pairs"), "{}", length.describe(large.steps, large.batch));
        // No budget on a GPU; the same passes.
        let gpu = TrainConfig::quick_for_scene(Variant::RpNet, Path::new(""), false, size(8700));
        assert_eq!(gpu.length.unwrap().budget_s, None);
        // Positions in units of the scene's scale: the built-in street's in metres, a scene
        // twice its size in units of two metres.
        assert_eq!(small.model.position_unit_m, 1.0);
        let twice = TrainConfig::quick_for_scene(Variant::RpNet, Path::new(""), true, SceneSize { train_pairs: 1385, median_baseline_m: 13.0 });
        assert_eq!(twice.model.position_unit_m, 2.0);
        assert_eq!(scene_position_unit(9.54), 1.468);
        assert_eq!(scene_position_unit(f64::NAN), 1.0);
        // Old configs read without a length.
        let mut value = serde_json::to_value(&fixed).unwrap();
        value.as_object_mut().unwrap().remove("length");
        assert_eq!(serde_json::from_value::<TrainConfig>(value).unwrap().length, None);
    }
}
