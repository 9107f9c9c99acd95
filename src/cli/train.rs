//! `train`: a run in its folder from the options, or the built-in job with none; the
//! paper's comparison at its end.

use super::data::parse_variant;
use super::{finite, open_gpu, usage, Failure, Outcome, Switch};
use clap::{Args, ValueEnum};
use rpnet_gpu::experiment::config::{short_side_for, RunLength, SceneSize, TestCheckpoint, TrainConfig, WeightAveraging, REFERENCE_BASELINE_M};
use rpnet_gpu::metrics::{table_header, table_row};
use rpnet_gpu::experiment::progress::duration;
use rpnet_gpu::experiment::report::{self, Evaluation};
use rpnet_gpu::experiment::stages::Stages;
use rpnet_gpu::data::scene_pairs::ScenePairs;
use rpnet_gpu::experiment::train::{self, RunDir, TrainOptions};
use rpnet_gpu::experiment::{assess, builtin};
use rpnet_gpu::nn::googlenet::Variant;
use rpnet_gpu::nn::model::Init;
use rpnet_gpu::nn::optim::OptimizerKind;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

/// Where runs go (relative to the working directory).
pub const RUNS: &str = "runs";

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum OptimizerChoice {
    /// SGD with momentum.
    Sgd,
    /// SGD with Nesterov momentum (the authors').
    Nesterov,
    /// Adam (the quick config's).
    Adam,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum InitScheme {
    Xavier,
    He,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum WhichCheckpoint {
    /// The best on validation.
    Best,
    /// The end of the training budget.
    Last,
    /// The mean of the weights from --average-from on.
    Average,
    /// The last, unless its validation score lies 15 % or more above the best (overfit):
    /// then the best.
    Auto,
}

/// Options of `train`. Those that change a new run's config.json
/// conflict with --resume (a resumed run keeps its own).
#[derive(Args)]
// Given twice, the last one counts (as in most tools, and in scripts that append options).
#[command(args_override_self = true)]
#[command(after_help = after_help(false), after_long_help = after_help(true))]
pub struct TrainArgs {
    /// The scene folder (Cambridge layout). Given with --resume: where the run's scene is now.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// The network: posenet, rpnet, rpnet+ or rpnetfc.
    #[arg(long, default_value = "rpnet", value_parser = parse_variant, conflicts_with = "resume")]
    variant: Variant,
    /// The small network of the built-in job instead of the authors' settings.
    #[arg(long, conflicts_with = "resume")]
    quick: bool,
    /// The run folder [default: runs/VARIANT-N, the first N free].
    #[arg(long, visible_alias = "out", conflicts_with = "resume")]
    run: Option<PathBuf>,
    /// Continue the run in this folder from its last checkpoint, bit for bit.
    #[arg(long, value_name = "RUN")]
    resume: Option<PathBuf>,
    /// The adapter: an index from `devices`, or part of its name
    /// [default: $RPNET_DEVICE, else the most capable adapter].
    #[arg(long)]
    device: Option<String>,
    /// Training steps (batches); with --resume, the run's new total.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    steps: Option<u64>,
    /// Training epochs, converted to steps over the scene's training pairs.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..), conflicts_with = "steps", conflicts_with = "resume")]
    epochs: Option<u64>,
    /// Passes over the scene's training pairs (the quick recipe's default: 32, at least
    /// 1500 steps; given, exactly this many passes).
    #[arg(long, value_parser = positive_passes, conflicts_with = "steps", conflicts_with = "epochs", conflicts_with = "resume")]
    passes: Option<f64>,
    /// Minutes the training loop may take: after its first 20 timed steps a run that
    /// would take longer is cut to fit (never below the quick recipe's 1500 steps); 0:
    /// no budget [default: 25 for --quick on a CPU adapter, else none].
    #[arg(long = "time-budget", value_parser = finite::<f64>, conflicts_with = "resume")]
    time_budget: Option<f64>,
    /// Metres in one unit of the network's positions (the loss compares positions
    /// divided by it; predictions are multiplied back) [default: with --quick on a scene,
    /// its median training baseline over the built-in street's 6.5 m; else 1].
    #[arg(long = "position-unit", value_parser = finite::<f64>, conflicts_with = "resume")]
    position_unit: Option<f64>,
    /// Pairs per step.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..), conflicts_with = "resume")]
    batch: Option<u64>,
    /// Base learning rate.
    #[arg(long, value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    lr: Option<f32>,
    /// Factor the learning rate is multiplied by every --lr-every steps, in (0, 1].
    #[arg(long = "lr-gamma", value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    lr_gamma: Option<f32>,
    /// Steps between learning-rate decays (0: constant).
    #[arg(long = "lr-every", conflicts_with = "resume")]
    lr_every: Option<u64>,
    /// The optimiser.
    #[arg(long, value_enum, conflicts_with = "resume")]
    optimizer: Option<OptimizerChoice>,
    /// SGD momentum, in [0, 1) [default: 0.9].
    #[arg(long, value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    momentum: Option<f32>,
    /// Weight decay (L2 on the weights, not the biases).
    #[arg(long = "weight-decay", value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    weight_decay: Option<f32>,
    /// Weight decay also on the layers that output positions (`*_fc_xyz`); off, they are
    /// exempt, so the decay does not pull the predicted positions towards the origin.
    #[arg(long = "xyz-decay", value_enum, conflicts_with = "resume")]
    xyz_decay: Option<Switch>,
    /// Rotation weight over translation weight in the pose loss (the paper's beta).
    #[arg(long, value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    beta: Option<f32>,
    /// Weight of the relative translation loss.
    #[arg(long = "rel-t", value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    rel_t: Option<f32>,
    /// Weight of the relative rotation (quaternion) loss.
    #[arg(long = "rel-q", value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    rel_q: Option<f32>,
    /// Weight of the absolute position loss (PoseNet, RPNet+).
    #[arg(long = "abs-t", value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    abs_t: Option<f32>,
    /// Weight of the absolute rotation loss (PoseNet, RPNet+).
    #[arg(long = "abs-q", value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    abs_q: Option<f32>,
    /// Weight of GoogLeNet's two auxiliary heads.
    #[arg(long = "aux-weight", value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    aux_weight: Option<f32>,
    /// Seed of the initialisation, the batches and dropout [default: 1].
    #[arg(long, conflicts_with = "resume")]
    seed: Option<u64>,
    /// Seed of the pairs generated when the scene holds no pair lists (pairs_*.txt, or the
    /// authors' train_set.txt, validation_set.txt, test_set.txt) [default: 1].
    #[arg(long = "pair-seed", conflicts_with = "resume")]
    pair_seed: Option<u64>,
    /// The input crop's side (pixels); frames are resized in proportion (256 for 224).
    #[arg(long, conflicts_with = "resume")]
    input: Option<usize>,
    /// Channel width as a share of GoogLeNet's, in (0, 4].
    #[arg(long, value_parser = finite::<f32>, allow_negative_numbers = true, conflicts_with = "resume")]
    width: Option<f32>,
    /// The short side frames are resized to before cropping (pixels).
    #[arg(long = "short-side", conflicts_with = "resume")]
    short_side: Option<u32>,
    /// Random crops in training (the paper's augmentation); else centre crops.
    #[arg(long = "random-crops", value_enum, conflicts_with = "resume")]
    random_crops: Option<Switch>,
    /// Dropout before the pose heads.
    #[arg(long, value_enum, conflicts_with = "resume")]
    dropout: Option<Switch>,
    /// Flip half the training pairs left to right, poses mirrored to match.
    #[arg(long, value_enum, conflicts_with = "resume")]
    mirror: Option<Switch>,
    /// Label a random crop with the pose of the camera turned to look through its centre
    /// (focal lengths from the scene's reconstruction.nvm), so a crop's offset is a rotation
    /// rather than label noise.
    #[arg(long = "crop-rotation", value_enum, conflicts_with = "resume")]
    crop_rotation: Option<Switch>,
    /// An ONNX GoogLeNet (bvlc_googlenet.onnx) whose ImageNet weights the trunk starts from.
    #[arg(long, value_name = "FILE.onnx", conflicts_with = "resume")]
    init: Option<PathBuf>,
    /// Initialisation of the weights not taken from --init.
    #[arg(long = "init-scheme", value_enum, conflicts_with = "resume")]
    init_scheme: Option<InitScheme>,
    /// Steps between validations (0: none).
    #[arg(long = "validate-every", conflicts_with = "resume")]
    validate_every: Option<u64>,
    /// Validation pairs used each time (0: all).
    #[arg(long = "validation-pairs", conflicts_with = "resume")]
    validation_pairs: Option<usize>,
    /// Steps between checkpoints (the last step always writes one).
    #[arg(long = "checkpoint-every", value_parser = clap::value_parser!(u64).range(1..), conflicts_with = "resume")]
    checkpoint_every: Option<u64>,
    /// The checkpoint evaluated on the test pairs at the end.
    #[arg(long = "test-checkpoint", value_enum, conflicts_with = "resume")]
    test_checkpoint: Option<WhichCheckpoint>,
    /// Average the weights from this step on (written as average.safetensors; test it with
    /// --test-checkpoint average); `off` for none.
    #[arg(long = "average-from", value_name = "STEP|off", value_parser = parse_average_from, conflicts_with = "resume")]
    average_from: Option<AverageFrom>,
    /// Steps between the snapshots averaged [default: 10].
    #[arg(long = "average-every", value_parser = clap::value_parser!(u64).range(1..), conflicts_with = "resume")]
    average_every: Option<u64>,
    /// Data-parallel replicas on the adapter, or auto (one per core on a CPU adapter).
    #[arg(long, default_value = "auto", value_parser = parse_replicas, env = "RPNET_REPLICAS")]
    replicas: Replicas,
    /// Train only: no evaluation on the test pairs at the end.
    #[arg(long = "no-eval")]
    no_eval: bool,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
}

/// What `train -h` and `train --help` end with: the built-in job, then where the defaults
/// not shown come from (`--help`: the tables of every config's values).
fn after_help(long: bool) -> String {
    let job = "Without --scene (and without --resume) this is the built-in job: it renders a synthetic street into \
        rpnet-data/synthetic once, trains RPNet's quick config on it and prints the paper's comparison; about 10 minutes on \
        2 CPU cores. Run again after being cut short, it goes on from its run's last checkpoint (without --run).";
    let configs = "Defaults not shown are the config's: the authors' settings for the variant with --scene, the quick \
        config with --quick or without a scene";
    if long {
        format!("{job}\n\n{configs}.\n\n{}", rpnet_gpu::experiment::defaults::defaults_table())
    } else {
        format!("{job} {configs} (input 64, width 1/8, 1500 steps of 32 pairs, Adam 1e-3, random crops labelled with their turn on a CPU adapter; `--help` lists every value).")
    }
}

/// `--average-from`: a step, or none (`off`).
#[derive(Clone, Copy, Debug)]
pub struct AverageFrom(Option<u64>);

fn parse_average_from(v: &str) -> Result<AverageFrom, String> {
    match v {
        "off" => Ok(AverageFrom(None)),
        _ => v.parse().map(|s| AverageFrom(Some(s))).map_err(|_| "expects a step or off".into()),
    }
}

#[derive(Clone, Copy, Debug)]
pub enum Replicas {
    Auto,
    Count(usize),
}

pub fn parse_replicas(v: &str) -> Result<Replicas, String> {
    match v {
        "auto" => Ok(Replicas::Auto),
        _ => match v.parse::<usize>() {
            Ok(n) if n >= 1 => Ok(Replicas::Count(n)),
            _ => Err("expects a count of at least 1 or auto".into()),
        },
    }
}

impl Replicas {
    /// Before any device exists and any thread starts (docs/DETAILS.md, "The engine").
    pub fn prepare(self) {
        if !matches!(self, Replicas::Count(1)) {
            rpnet_gpu::gpu::one_cpu_thread_per_device();
        }
    }

    pub fn resolve(self, cpu_adapter: bool) -> usize {
        match self {
            Replicas::Count(n) => n,
            Replicas::Auto => rpnet_gpu::nn::replicas::default_count(cpu_adapter),
        }
    }
}

impl TrainArgs {
    /// The options that change a config, applied on top of the defaults; then the config's
    /// own checks (ranges that depend on each other), as usage errors.
    fn apply(&self, cfg: &mut TrainConfig, train_pairs: usize) -> Result<(), Failure> {
        let m = &mut cfg.model;
        if let Some(v) = self.input {
            m.input = v;
            cfg.short_side = short_side_for(v);
        }
        if let Some(v) = self.width {
            m.width = v as f64;
        }
        if let Some(v) = self.short_side {
            cfg.short_side = v;
        }
        if let Some(v) = self.test_checkpoint {
            cfg.test_checkpoint = match v {
                WhichCheckpoint::Best => TestCheckpoint::Best,
                WhichCheckpoint::Last => TestCheckpoint::Last,
                WhichCheckpoint::Average => TestCheckpoint::Average,
                WhichCheckpoint::Auto => TestCheckpoint::Auto,
            };
        }
        if let Some(AverageFrom(from)) = self.average_from {
            cfg.average = from.map(|from| WeightAveraging { from, every: cfg.average.map_or(10, |a| a.every) });
        }
        if let Some(every) = self.average_every {
            match cfg.average.as_mut() {
                Some(a) => a.every = every,
                None => return Err(usage("--average-every needs --average-from (the step the averaging starts at)")),
            }
        }
        for (switch, slot) in [(self.dropout, &mut m.dropout), (self.random_crops, &mut cfg.random_crops), (self.mirror, &mut cfg.mirror), (self.crop_rotation, &mut cfg.crop_rotation)] {
            if let Some(s) = switch {
                *slot = s.on();
            }
        }
        if let Some(beta) = self.beta {
            if m.variant == Variant::PoseNet {
                m.weights.abs_q = beta * m.weights.abs_t;
            } else {
                m.weights.rel_q = beta * m.weights.rel_t;
            }
        }
        for (value, slot) in [
            (self.rel_t, &mut m.weights.rel_t),
            (self.rel_q, &mut m.weights.rel_q),
            (self.abs_t, &mut m.weights.abs_t),
            (self.abs_q, &mut m.weights.abs_q),
            (self.aux_weight, &mut m.weights.aux),
        ] {
            if let Some(v) = value {
                *slot = v;
            }
        }
        if let Some(v) = self.batch {
            cfg.batch = v as usize;
        }
        if let Some(v) = self.position_unit {
            cfg.model.position_unit_m = v;
        }
        let default_steps = cfg.steps;
        let mut steps = cfg.steps;
        if let Some(v) = self.steps {
            steps = v;
        }
        if let Some(e) = self.epochs {
            steps = e * (train_pairs / cfg.batch.max(1)).max(1) as u64;
        }
        if self.steps.is_some() || self.epochs.is_some() {
            // The user's length: no passes, no budget.
            cfg.length = None;
        }
        if let Some(passes) = self.passes {
            let length = cfg.length.get_or_insert(length_for(train_pairs));
            (length.passes, length.min_steps, length.train_pairs) = (passes, 1, train_pairs);
        }
        if let Some(minutes) = self.time_budget {
            if minutes < 0.0 {
                return Err(usage(format!("--time-budget {minutes} must be 0 (none) or a number of minutes")));
            }
            let length = cfg.length.get_or_insert(length_for(train_pairs));
            length.budget_s = (minutes > 0.0).then_some(minutes * 60.0);
        }
        if let Some(length) = &cfg.length {
            if self.steps.is_none() && self.epochs.is_none() {
                // A changed --batch or --passes changes the steps the passes take.
                steps = length.steps(cfg.batch);
            }
        }
        // The schedule, validation and checkpoints keep their place in a longer or shorter
        // run; a step given with --average-from is the user's.
        let users_average = self.average_from.is_some().then_some(cfg.average).flatten();
        cfg.steps = default_steps;
        cfg.set_steps(steps);
        if users_average.is_some() {
            cfg.average = users_average;
        }
        let o = &mut cfg.optimizer;
        match self.optimizer {
            None => {}
            Some(OptimizerChoice::Sgd) => o.kind = OptimizerKind::Sgd { momentum: 0.9, nesterov: false },
            Some(OptimizerChoice::Nesterov) => o.kind = OptimizerKind::Sgd { momentum: 0.9, nesterov: true },
            Some(OptimizerChoice::Adam) => o.kind = OptimizerKind::Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8 },
        }
        if let Some(mom) = self.momentum {
            match &mut o.kind {
                OptimizerKind::Sgd { momentum, .. } => *momentum = mom,
                OptimizerKind::Adam { .. } => return Err(usage("--momentum applies to sgd and nesterov, not adam")),
            }
        }
        if let Some(v) = self.lr {
            o.schedule.base = v;
        }
        if let Some(v) = self.lr_gamma {
            o.schedule.gamma = v;
        }
        if let Some(v) = self.lr_every {
            o.schedule.every = v;
        }
        if let Some(v) = self.weight_decay {
            o.weight_decay = v;
        }
        if let Some(s) = self.xyz_decay {
            o.xyz_decay = s.on();
        }
        if let Some(v) = self.seed {
            cfg.seed = v;
        }
        if let Some(v) = self.pair_seed {
            cfg.pair_seed = v;
        }
        if let Some(p) = &self.init {
            if !p.is_file() {
                return Err(usage(format!("--init {}: no such file", p.display())));
            }
            cfg.init_onnx = Some(p.clone());
        }
        match self.init_scheme {
            None => {}
            Some(InitScheme::Xavier) => cfg.init = Init::Xavier,
            Some(InitScheme::He) => cfg.init = Init::He,
        }
        if let Some(v) = self.validate_every {
            cfg.validate_every = v;
        }
        if let Some(v) = self.checkpoint_every {
            cfg.checkpoint_every = v;
        }
        if let Some(v) = self.validation_pairs {
            cfg.validation_pairs = v;
        }
        cfg.check().map_err(usage)
    }
}

fn describe(cfg: &TrainConfig) -> String {
    let m = &cfg.model;
    let opt = match cfg.optimizer.kind {
        OptimizerKind::Sgd { momentum, nesterov } => format!("{} momentum {momentum}", if nesterov { "nesterov" } else { "sgd" }),
        OptimizerKind::Adam { .. } => "adam".into(),
    };
    format!(
        "{} on {}: input {} (frames resized to {}), width {}, batch {} pairs, {} steps, {opt} lr {} (x{} every {}), weight decay {}{}, {}{}{}tested at the {} checkpoint",
        m.variant.paper_name(),
        cfg.scene.display(),
        m.input,
        cfg.short_side,
        m.width,
        cfg.batch,
        cfg.steps,
        cfg.optimizer.schedule.base,
        cfg.optimizer.schedule.gamma,
        cfg.optimizer.schedule.every,
        cfg.optimizer.weight_decay,
        if cfg.optimizer.weight_decay > 0.0 && !cfg.optimizer.xyz_decay { " (not on the xyz outputs)" } else { "" },
        match (cfg.random_crops, cfg.crop_rotation) {
            (false, _) => "",
            (true, false) => "random crops, ",
            (true, true) => "random crops labelled with their turn, ",
        },
        cfg.average.map_or(String::new(), |a| format!("weights averaged from step {} every {}, ", a.from, a.every)),
        if m.position_unit_m == 1.0 { String::new() } else { format!("positions in units of {} m (the scene's median training baseline over the built-in street's {REFERENCE_BASELINE_M} m), ", m.position_unit_m) },
        cfg.test_checkpoint.name()
    )
}

pub fn train(a: TrainArgs) -> Outcome {
    let quiet = a.quiet;
    // Every option is checked before anything is rendered, trained or written.
    if a.resume.is_none() {
        a.apply(&mut TrainConfig::quick_for_scene(a.variant, Path::new("."), true, SceneSize { train_pairs: 1, median_baseline_m: REFERENCE_BASELINE_M }), 1)?;
    }
    a.replicas.prepare();
    let gpu = open_gpu(a.device.as_deref())?;
    let adapter = gpu.adapter();
    let cpu = adapter.device_type == "Cpu";
    let mut stages = Stages::start();
    let mut builtin = a.scene.is_none() && a.resume.is_none();

    let (run, cfg, resume) = if let Some(dir) = &a.resume {
        let run = RunDir(dir.clone());
        let mut cfg = run.config_to_resume()?;
        if let Some(s) = a.steps {
            cfg.steps = s;
        }
        if let Some(s) = &a.scene {
            cfg.scene = s.clone();
        }
        // A built-in job resumed by hand ends as the job does.
        builtin = cfg.builtin_job;
        (run, cfg, true)
    } else {
        let scene = a.scene.clone().unwrap_or_else(|| PathBuf::from(builtin::DEFAULT_SCENE));
        if builtin {
            if !quiet {
                eprintln!(
                    "no --scene: the built-in job (render a synthetic street into {} once, train RPNet's quick config on it, \
                     compare it with SURF keypoints on the test pairs); about 10 minutes on 2 fast CPU cores, 25 on a slower 2-core VM \
                     (the progress lines say what is left; the last line where the time went)",
                    builtin::DEFAULT_SCENE
                );
            }
            if builtin::ensure_scene(&scene, quiet)? {
                stages.end("render");
            }
        } else if !scene.is_dir() {
            return Err(usage(format!("--scene {}: no such folder", scene.display())));
        }
        let pairs = ScenePairs::load(&scene, a.pair_seed.unwrap_or(1))?;
        // The built-in job keeps its fixed length (its ten minutes are part of what it
        // promises); a scene given with --quick gets the recipe sized to it.
        let mut cfg = match (builtin, a.quick) {
            (true, _) => TrainConfig::quick(a.variant, &scene, cpu),
            (false, true) => TrainConfig::quick_for_scene(a.variant, &scene, cpu, SceneSize::of(&pairs.train)),
            (false, false) => TrainConfig::full(a.variant, &scene, pairs.train.len()),
        };
        a.apply(&mut cfg, pairs.train.len())?;
        cfg.builtin_job = builtin;
        // The built-in job cut short earlier goes on where it stopped (with --run, the
        // folder given is the run).
        match (builtin && a.run.is_none()).then(|| builtin::unfinished_run(Path::new(RUNS), &a.variant.file_name(), &cfg)).flatten() {
            Some((run, step)) => {
                if !quiet {
                    eprintln!(
                        "{} is this job cut short at step {step} of {}: resuming it (--run DIR starts a new run)",
                        run.0.display(),
                        cfg.steps
                    );
                }
                (run, cfg, true)
            }
            None => match &a.run {
                Some(dir) => (RunDir(dir.clone()), cfg, false),
                None => (RunDir::claim_new(Path::new(RUNS), &a.variant.file_name())?, cfg, false),
            },
        }
    };
    let replicas = a.replicas.resolve(cpu).min(cfg.batch);
    if !quiet {
        let spread = if replicas > 1 { format!(", {replicas} data-parallel replicas") } else { String::new() };
        eprintln!("device: {} ({}, {}){spread}", adapter.name, adapter.backend, adapter.device_type);
        eprintln!("{}", describe(&cfg));
        let go_on = if builtin { "the job run again goes on from it" } else { "--resume goes on from it" };
        eprintln!("run folder: {} (Ctrl-C stops after the step under way with a checkpoint; {go_on})", run.0.display());
    }
    let moved_scene = a.scene.clone().filter(|_| resume);
    stages.skip();
    let claimed = !resume && a.run.is_none();
    let outcome = train::train(&gpu, &run, &cfg, &TrainOptions { resume, quiet, replicas, scene: moved_scene, command: std::env::args().collect() }).map_err(|e| {
        if claimed {
            run.remove_if_unused();
        }
        if builtin {
            super::go_on_with(e, "`rpnet-gpu train` again (with the same options)")
        } else {
            e.into()
        }
    })?;
    if !quiet {
        eprintln!(
            "trained steps {}..{} in {} ({:.2} pairs/s), final loss {:.3}{}",
            outcome.resumed_from,
            outcome.steps,
            duration(Duration::from_secs_f64(outcome.seconds)),
            outcome.pairs_per_second,
            outcome.final_loss,
            outcome.best.map(|(s, at)| format!(", best validation score {s:.3} at step {at}")).unwrap_or_default()
        );
    }
    stages.end("training");
    if let Some(s) = outcome.first_step_seconds {
        stages.part("first step", s);
    }
    if a.no_eval {
        return Ok(ExitCode::SUCCESS);
    }
    let checkpoint = run.final_checkpoint(cfg.test_checkpoint);
    let (eval, _) = assess::evaluate_checkpoint(&gpu, &checkpoint, Some(&cfg.scene), "test", 1, quiet)?;
    let written = report::write_evaluation(&run.0, "test_", &eval)?;
    stages.end("evaluation");
    if builtin {
        return builtin_comparison(eval, &cfg, &run, &written.results, quiet, stages);
    }
    println!("{} test pairs of {} ({})", eval.summary.pairs, eval.scene, eval.source);
    println!("{}", table_header());
    println!("{}", table_row(&eval.summary));
    println!("{}", table_row(&eval.floor));
    println!("{}", written.describe());
    Ok(ExitCode::SUCCESS)
}

/// The built-in job's end: the comparison (experiment::builtin::compare), its files, the
/// verdict, and where the job's time went (also in the run's times.json).
fn builtin_comparison(eval: Evaluation, cfg: &TrainConfig, run: &RunDir, json: &Path, quiet: bool, mut stages: Stages) -> Outcome {
    let dir = run.0.join("comparison");
    let (comparison, verdict) = builtin::compare(eval, &cfg.scene, cfg.pair_seed, &dir, quiet)?;
    stages.end("keypoint rows and comparison");
    stages.save(&run.0.join("times.json"))?;
    print!("{}", comparison.text);
    println!("comparison: {} (Fig. 2: median_*.png, Fig. 3: cdf_*.png, pair by pair: pairs.csv, pairs_*.png; report.txt, comparison.json); RPNet's results: {}", dir.display(), json.display());
    println!("{}", verdict.line(cfg.model.variant.paper_name(), cfg.seed));
    println!("{}", stages.line());
    Ok(ExitCode::SUCCESS)
}

/// A length of `train_pairs` pairs for a config that had none (the authors' settings
/// given --passes or --time-budget): the steps its epochs give, no minimum.
fn length_for(train_pairs: usize) -> RunLength {
    RunLength { passes: 1.0, train_pairs, min_steps: 1, budget_s: None, budget_checked: None }
}

fn positive_passes(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("{s} is not a number"))?;
    if v.is_finite() && v > 0.0 && v <= 1e6 {
        Ok(v)
    } else {
        Err(format!("{s} must be a number of passes in (0, 1e6]"))
    }
}
