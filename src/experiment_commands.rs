//! `train`, `eval`, `predict` and `report`: option parsing and output around
//! `rpnet_gpu::experiment`.

use crate::options::Options;
use rpnet_gpu::checkpoint;
use rpnet_gpu::data::preprocess::{self, MeanImage};
use rpnet_gpu::experiment::config::{short_side_for, TestCheckpoint, TrainConfig};
use rpnet_gpu::experiment::evaluate::{predict_relative, table_header, table_row};
use rpnet_gpu::experiment::suite::{self, Event as SuiteEvent, SuiteOptions};
use rpnet_gpu::experiment::{assess, builtin, comparison, keypoints};
use rpnet_gpu::experiment::progress::duration;
use rpnet_gpu::experiment::report::{self, Evaluation};
use rpnet_gpu::experiment::train::{self, mean_from_checkpoint, short_side_from_checkpoint, RunDir, ScenePairs, TrainOptions};
use rpnet_gpu::geometry::{rotation_angle_deg, wxyz};
use rpnet_gpu::gpu::Gpu;
use rpnet_gpu::nn::googlenet::{Variant, ALL_VARIANTS};
use rpnet_gpu::nn::model::Init;
use rpnet_gpu::nn::optim::OptimizerKind;
use rpnet_gpu::tensor::Tensor;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

/// Where runs go (relative to the working directory).
pub const RUNS: &str = "runs";

const TRAIN_VALUED: &[&str] = &[
    "--scene", "--variant", "--run", "--resume", "--device", "--steps", "--epochs", "--batch", "--lr", "--lr-gamma", "--lr-every",
    "--optimizer", "--momentum", "--weight-decay", "--beta", "--rel-t", "--rel-q", "--abs-t", "--abs-q", "--aux-weight", "--seed",
    "--pair-seed", "--input", "--width", "--short-side", "--init", "--init-scheme", "--validate-every", "--validation-pairs",
    "--checkpoint-every", "--dropout", "--random-crops", "--mirror", "--test-checkpoint", "--replicas",
];
const TRAIN_FLAGS: &[&str] = &["--quick", "--quiet", "--no-eval"];
/// What may be given with --resume (the rest is the run's own config).
const RESUME_OPTIONS: &[&str] = &["--resume", "--device", "--steps", "--replicas", "--quiet", "--no-eval"];

fn variant_of(name: &str) -> Result<Variant, String> {
    Variant::parse(name).ok_or_else(|| format!("--variant: unknown variant {name:?} (posenet, rpnet, rpnet+, rpnetfc)"))
}

pub fn method_name(v: Variant) -> &'static str {
    v.paper_name()
}

/// `runs/<variant>-<n>` with the first n not taken.
fn next_run_dir(variant: Variant) -> PathBuf {
    let stem = variant.file_name();
    (1..).map(|n| Path::new(RUNS).join(format!("{stem}-{n}"))).find(|p| !p.exists()).expect("an unused name")
}

/// The options that change a config, applied on top of the defaults.
fn apply_overrides(cfg: &mut TrainConfig, opts: &Options, train_pairs: usize) -> Result<(), String> {
    let m = &mut cfg.model;
    if let Some(v) = opts.maybe("--input")? {
        m.input = v;
        cfg.short_side = short_side_for(v);
    }
    if let Some(v) = opts.maybe("--width")? {
        m.width = v;
    }
    if let Some(v) = opts.maybe("--short-side")? {
        cfg.short_side = v;
    }
    if let Some(v) = opts.value("--test-checkpoint") {
        cfg.test_checkpoint = TestCheckpoint::from_name(v).ok_or_else(|| format!("--test-checkpoint expects best or last, got {v:?}"))?;
    }
    for (name, slot) in [("--dropout", &mut m.dropout), ("--random-crops", &mut cfg.random_crops), ("--mirror", &mut cfg.mirror)] {
        if let Some(v) = opts.value(name) {
            *slot = match v {
                "on" => true,
                "off" => false,
                _ => return Err(format!("{name} expects on or off, got {v:?}")),
            };
        }
    }
    if let Some(beta) = opts.maybe::<f32>("--beta")? {
        if m.variant == Variant::PoseNet {
            m.weights.abs_q = beta * m.weights.abs_t;
        } else {
            m.weights.rel_q = beta * m.weights.rel_t;
        }
    }
    for (name, slot) in [
        ("--rel-t", &mut m.weights.rel_t),
        ("--rel-q", &mut m.weights.rel_q),
        ("--abs-t", &mut m.weights.abs_t),
        ("--abs-q", &mut m.weights.abs_q),
        ("--aux-weight", &mut m.weights.aux),
    ] {
        if let Some(v) = opts.maybe(name)? {
            *slot = v;
        }
    }
    if let Some(v) = opts.maybe("--batch")? {
        cfg.batch = v;
    }
    let default_steps = cfg.steps;
    if let Some(v) = opts.maybe("--steps")? {
        cfg.steps = v;
    }
    if let Some(e) = opts.maybe::<u64>("--epochs")? {
        if opts.value("--steps").is_some() {
            return Err("give --steps or --epochs, not both".into());
        }
        cfg.steps = e * (train_pairs / cfg.batch.max(1)).max(1) as u64;
    }
    // The schedule, validation and checkpoints keep their place in a longer or shorter run.
    let rescale = |v: u64| if v == 0 { 0 } else { (v * cfg.steps / default_steps.max(1)).max(1) };
    cfg.optimizer.schedule.every = rescale(cfg.optimizer.schedule.every);
    cfg.validate_every = rescale(cfg.validate_every);
    let o = &mut cfg.optimizer;
    match opts.value("--optimizer") {
        None => {}
        Some("sgd") => o.kind = OptimizerKind::Sgd { momentum: 0.9, nesterov: false },
        Some("nesterov") => o.kind = OptimizerKind::Sgd { momentum: 0.9, nesterov: true },
        Some("adam") => o.kind = OptimizerKind::Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8 },
        Some(v) => return Err(format!("--optimizer expects sgd, nesterov or adam, got {v:?}")),
    }
    if let Some(mom) = opts.maybe::<f32>("--momentum")? {
        match &mut o.kind {
            OptimizerKind::Sgd { momentum, .. } => *momentum = mom,
            OptimizerKind::Adam { .. } => return Err("--momentum applies to sgd and nesterov, not adam".into()),
        }
    }
    if let Some(v) = opts.maybe("--lr")? {
        o.schedule.base = v;
    }
    if let Some(v) = opts.maybe("--lr-gamma")? {
        o.schedule.gamma = v;
    }
    if let Some(v) = opts.maybe("--lr-every")? {
        o.schedule.every = v;
    }
    if let Some(v) = opts.maybe("--weight-decay")? {
        o.weight_decay = v;
    }
    if let Some(v) = opts.maybe("--seed")? {
        cfg.seed = v;
    }
    if let Some(v) = opts.maybe("--pair-seed")? {
        cfg.pair_seed = v;
    }
    if let Some(v) = opts.value("--init") {
        let p = PathBuf::from(v);
        if !p.is_file() {
            return Err(format!("--init {v}: no such file"));
        }
        cfg.init_onnx = Some(p);
    }
    match opts.value("--init-scheme") {
        None => {}
        Some("xavier") => cfg.init = Init::Xavier,
        Some("he") => cfg.init = Init::He,
        Some(v) => return Err(format!("--init-scheme expects xavier or he, got {v:?}")),
    }
    for (name, slot) in [("--validate-every", &mut cfg.validate_every), ("--checkpoint-every", &mut cfg.checkpoint_every)] {
        if let Some(v) = opts.maybe(name)? {
            *slot = v;
        }
    }
    if let Some(v) = opts.maybe("--validation-pairs")? {
        cfg.validation_pairs = v;
    }
    cfg.check()
}

fn describe(cfg: &TrainConfig) -> String {
    let m = &cfg.model;
    let opt = match cfg.optimizer.kind {
        OptimizerKind::Sgd { momentum, nesterov } => format!("{} momentum {momentum}", if nesterov { "nesterov" } else { "sgd" }),
        OptimizerKind::Adam { .. } => "adam".into(),
    };
    format!(
        "{} on {}: input {} (frames resized to {}), width {}, batch {} pairs, {} steps, {opt} lr {} (x{} every {}), weight decay {}, tested at the {} checkpoint",
        method_name(m.variant),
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
        cfg.test_checkpoint.name()
    )
}

/// `--replicas N|auto`: None for auto (one per core on a CPU adapter, else one).
fn replicas_option(opts: &Options) -> Result<Option<usize>, String> {
    match opts.value("--replicas") {
        None | Some("auto") => Ok(None),
        Some(v) => match v.parse::<usize>() {
            Ok(n) if n >= 1 => Ok(Some(n)),
            _ => Err(format!("--replicas expects a count of at least 1 or auto, got {v:?}")),
        },
    }
}

pub fn train(args: &[String]) -> Result<ExitCode, String> {
    let opts = Options::new("train", args, TRAIN_VALUED, TRAIN_FLAGS)?;
    let quiet = opts.flag("--quiet");
    // Every option is checked before anything is rendered, trained or written.
    let variant = variant_of(opts.value("--variant").unwrap_or("rpnet"))?;
    if opts.value("--resume").is_none() {
        apply_overrides(&mut TrainConfig::quick(variant, Path::new("."), true), &opts, 1)?;
    }
    let replicas = replicas_option(&opts)?;
    if replicas != Some(1) {
        // Before any device exists and any thread starts (docs/DETAILS.md, "The engine").
        rpnet_gpu::gpu::one_cpu_thread_per_device();
    }
    let gpu = Gpu::new(opts.value("--device")).map_err(|e| e.to_string())?;
    let adapter = gpu.adapter();
    let cpu = adapter.device_type == "Cpu";
    let started = std::time::Instant::now();
    let builtin = opts.value("--scene").is_none() && opts.value("--resume").is_none();

    let (run, cfg, resume) = if let Some(dir) = opts.value("--resume") {
        if let Some(bad) = args.iter().find(|a| a.starts_with("--") && !RESUME_OPTIONS.contains(&a.as_str())) {
            return Err(format!("{bad} cannot be given with --resume: a resumed run keeps its config.json (only --steps may extend it)"));
        }
        let run = RunDir(PathBuf::from(dir));
        let mut cfg = TrainConfig::load(&run.config()).map_err(|e| e.to_string())?;
        if let Some(s) = opts.maybe("--steps")? {
            cfg.steps = s;
        }
        (run, cfg, true)
    } else {
        let scene = PathBuf::from(opts.value("--scene").unwrap_or(builtin::DEFAULT_SCENE));
        if builtin {
            if !quiet {
                eprintln!(
                    "no --scene: the built-in job (render a synthetic street into {} once, train RPNet's quick config on it, \
                     compare it with SURF keypoints on the test pairs); about 10 minutes on 2 CPU cores",
                    builtin::DEFAULT_SCENE
                );
            }
            builtin::ensure_scene(&scene, quiet).map_err(|e| e.to_string())?;
        } else if !scene.is_dir() {
            return Err(format!("--scene {}: no such folder", scene.display()));
        }
        let pairs = ScenePairs::load(&scene, opts.maybe("--pair-seed")?.unwrap_or(1)).map_err(|e| e.to_string())?;
        let mut cfg = if builtin || opts.flag("--quick") { TrainConfig::quick(variant, &scene, cpu) } else { TrainConfig::full(variant, &scene, pairs.train.len()) };
        apply_overrides(&mut cfg, &opts, pairs.train.len())?;
        let run = RunDir(opts.value("--run").map(PathBuf::from).unwrap_or_else(|| next_run_dir(variant)));
        (run, cfg, false)
    };
    let cores = rpnet_gpu::workers::default_count();
    let replicas = replicas.unwrap_or(if cpu { cores } else { 1 }).min(cfg.batch);
    if !quiet {
        let spread = if replicas > 1 { format!(", {replicas} data-parallel replicas") } else { String::new() };
        eprintln!("device: {} ({}, {}){spread}", adapter.name, adapter.backend, adapter.device_type);
        eprintln!("{}", describe(&cfg));
        eprintln!("run folder: {}", run.0.display());
    }
    let outcome = train::train(&gpu, &run, &cfg, &TrainOptions { resume, quiet, replicas }).map_err(|e| e.to_string())?;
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
    if opts.flag("--no-eval") {
        return Ok(ExitCode::SUCCESS);
    }
    let checkpoint = run.final_checkpoint(cfg.test_checkpoint);
    let eval = evaluate_checkpoint(&gpu, &checkpoint, Some(&cfg.scene), "test", quiet)?;
    let (json, plots) = report::write_evaluation(&run.0, "test_", &eval).map_err(|e| e.to_string())?;
    if builtin {
        return builtin_comparison(eval, &cfg, &run, &json, quiet, started);
    }
    println!("{} test pairs of {} ({})", eval.summary.pairs, eval.scene, eval.source);
    println!("{}", table_header());
    println!("{}", table_row(&eval.summary));
    println!("{}", table_row(&eval.floor));
    println!("results: {} (plots: {})", json.display(), plots.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "));
    Ok(ExitCode::SUCCESS)
}

/// The built-in job's end: the paper's comparison on the same test pairs (SURFSmall and
/// SURFFull beside the network), its split by pair kind and keypoint success, the
/// figures in the run folder, and the verdict.
fn builtin_comparison(eval: Evaluation, cfg: &TrainConfig, run: &RunDir, json: &Path, quiet: bool, started: std::time::Instant) -> Result<ExitCode, String> {
    let mut evals = vec![eval];
    evals.extend(keypoints::paper_rows(&cfg.scene, cfg.pair_seed, quiet).map_err(|e| e.to_string())?);
    let dir = run.0.join("comparison");
    let comparison = comparison::write(&evals, &cfg.scene, &dir).map_err(|e| e.to_string())?;
    print!("{}", comparison.text);
    println!("comparison: {} (Fig. 2: median_*.png, Fig. 3: cdf_*.png, report.txt, comparison.json); RPNet's results: {}", dir.display(), json.display());
    println!("{}", builtin::Verdict::of(&evals[0]).line(method_name(cfg.model.variant), cfg.seed));
    println!("total time {}", duration(started.elapsed()));
    Ok(ExitCode::SUCCESS)
}

fn evaluate_checkpoint(gpu: &Gpu, path: &Path, scene: Option<&Path>, split: &str, quiet: bool) -> Result<Evaluation, String> {
    assess::evaluate_checkpoint(gpu, path, scene, split, quiet).map_err(|e| e.to_string())
}

pub fn eval(args: &[String]) -> Result<ExitCode, String> {
    let opts = Options::new("eval", args, &["--checkpoint", "--scene", "--split", "--out", "--device"], &["--json", "--quiet"])?;
    let checkpoint = PathBuf::from(opts.required("--checkpoint")?);
    let split = opts.value("--split").unwrap_or("test");
    let gpu = Gpu::new(opts.value("--device")).map_err(|e| e.to_string())?;
    let eval = evaluate_checkpoint(&gpu, &checkpoint, opts.value("--scene").map(Path::new), split, opts.flag("--quiet") || opts.flag("--json"))?;
    let out = opts.value("--out").map(PathBuf::from).unwrap_or_else(|| checkpoint.parent().map(Path::to_path_buf).unwrap_or_default());
    let stem = checkpoint.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let (json, plots) = report::write_evaluation(&out, &format!("eval_{stem}_{split}_"), &eval).map_err(|e| e.to_string())?;
    if opts.flag("--json") {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "summary": eval.summary, "floor": eval.floor, "results": json, "plots": plots })).expect("serialises"));
    } else {
        print!("{}", eval.table());
        println!("results: {}", json.display());
        for p in plots {
            println!("plot: {}", p.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub fn predict(args: &[String]) -> Result<ExitCode, String> {
    let valued = ["--checkpoint", "--device"];
    let opts = Options::with_positional("predict", args, &valued, &["--json"])?;
    let checkpoint = PathBuf::from(opts.required("--checkpoint")?);
    let images = opts.positional(&valued);
    let [a, b] = images.as_slice() else {
        return Err(format!("predict needs two images (A.png B.png), got {}", images.len()));
    };
    let gpu = Gpu::new(opts.value("--device")).map_err(|e| e.to_string())?;
    let loaded = checkpoint::load(&checkpoint, &gpu).map_err(|e| e.to_string())?;
    let mean = mean_from_checkpoint(&loaded, &checkpoint).map_err(|e| e.to_string())?;
    let short = short_side_from_checkpoint(&loaded);
    let crop = loaded.model.config.input;
    let mut input = vec![0.0f32; 2 * 3 * crop * crop];
    for (i, path) in [a, b].iter().enumerate() {
        let img = preprocess::decode(Path::new(path), "").map_err(|e| e.to_string())?;
        let img = preprocess::resize_short_side(&img, short);
        let chunk = &mut input[i * 3 * crop * crop..(i + 1) * 3 * crop * crop];
        centre_input(&img, &mean, crop as u32, chunk).map_err(|e| format!("{path}: {e}"))?;
    }
    let tensor = Tensor::from_slice(&gpu, &[2, 3, crop, crop], &input).map_err(|e| e.to_string())?;
    let (t, q) = predict_relative(&loaded.model, &tensor).map_err(|e| e.to_string())?[0];
    let q = if q.w < 0.0 { -q } else { q };
    let dir = if t.length() > 0.0 { t / t.length() } else { t };
    if opts.flag("--json") {
        let v = serde_json::json!({
            "image_a": a, "image_b": b, "checkpoint": checkpoint,
            "rotation_wxyz": wxyz(q), "rotation_deg": rotation_angle_deg(q),
            "translation_m": t.to_array(), "distance_m": t.length(), "direction": dir.to_array(),
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("serialises"));
    } else {
        let w = wxyz(q);
        println!("camera B relative to camera A (in B's frame, x_B = R x_A + T):");
        println!("  rotation      q = [{:.5}, {:.5}, {:.5}, {:.5}] (w x y z), {:.2} deg", w[0], w[1], w[2], w[3], rotation_angle_deg(q));
        println!("  translation   T = [{:.3}, {:.3}, {:.3}] m, |T| = {:.3} m", t.x, t.y, t.z, t.length());
        println!("  direction     [{:.4}, {:.4}, {:.4}]", dir.x, dir.y, dir.z);
    }
    Ok(ExitCode::SUCCESS)
}

/// The centre crop of a resized image minus the centre crop of the mean image, as network
/// input: the same as training's test-time input when the image has the training frames'
/// shape; other shapes take the mean's centre.
fn centre_input(img: &image::RgbImage, mean: &MeanImage, crop: u32, out: &mut [f32]) -> Result<(), String> {
    if img.width() < crop || img.height() < crop {
        return Err(format!("resized to {}x{}, smaller than the {crop} crop", img.width(), img.height()));
    }
    let mw = preprocess::centre_window(mean.width, mean.height, crop);
    let iw = preprocess::centre_window(img.width(), img.height(), crop);
    let cropped_mean = MeanImage {
        width: crop,
        height: crop,
        images: mean.images,
        data: (0..crop as usize)
            .flat_map(|y| {
                let row = (mw.y as usize + y) * mean.width as usize * 3 + mw.x as usize * 3;
                mean.data[row..row + crop as usize * 3].to_vec()
            })
            .collect(),
    };
    let cropped = image::imageops::crop_imm(img, iw.x, iw.y, crop, crop).to_image();
    preprocess::to_network_input(&cropped, &cropped_mean, preprocess::Window { x: 0, y: 0 }, crop, out).map_err(|e| e.to_string())
}

pub fn report_command(args: &[String]) -> Result<ExitCode, String> {
    let valued = ["--baseline", "--out"];
    let opts = Options::with_positional("report", args, &valued, &[])?;
    let mut evals = Vec::new();
    for run in opts.positional(&valued) {
        let p = Path::new(run);
        let file = if p.is_dir() { p.join("test_results.json") } else { p.to_path_buf() };
        if !file.exists() {
            return Err(format!(
                "{run}: no results ({} is missing: train writes it when a run ends; for a run stopped early or trained with --no-eval, give the file `rpnet-gpu eval --checkpoint RUN/last.safetensors` writes, eval_last_test_results.json)",
                file.display()
            ));
        }
        let mut eval = Evaluation::load(&file).map_err(|e| e.to_string())?;
        if p.is_dir() {
            // Runs of one variant would share a name: label each by its folder.
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            eval.method = format!("{} ({name})", eval.method);
            eval.summary.method = eval.method.clone();
        }
        evals.push(eval);
    }
    for (i, a) in args.iter().enumerate() {
        if a == "--baseline" {
            let file = PathBuf::from(&args[i + 1]);
            evals.push(Evaluation::load(&file).map_err(|e| e.to_string())?);
        }
    }
    if evals.is_empty() {
        return Err("report needs at least one run folder or results file".into());
    }
    let out = PathBuf::from(opts.value("--out").unwrap_or("report"));
    let (table, files) = report::compare(&evals, &out).map_err(|e| e.to_string())?;
    print!("{table}");
    println!("written to {}: {}", out.display(), files.iter().filter_map(|f| f.file_name()).map(|f| f.to_string_lossy()).collect::<Vec<_>>().join(", "));
    Ok(ExitCode::SUCCESS)
}

pub fn experiment(args: &[String]) -> Result<ExitCode, String> {
    let valued = ["--scene", "--out", "--variants", "--steps", "--seed", "--device", "--replicas"];
    let opts = Options::new("experiment", args, &valued, &["--quick", "--quiet"])?;
    let scene = PathBuf::from(opts.required("--scene")?);
    if !scene.is_dir() {
        return Err(format!("--scene {}: no such folder", scene.display()));
    }
    let variants = match opts.value("--variants") {
        None => ALL_VARIANTS.to_vec(),
        Some(list) => list.split(',').map(|v| variant_of(v.trim())).collect::<Result<Vec<_>, _>>()?,
    };
    if variants.is_empty() {
        return Err("--variants names no variant".into());
    }
    let steps: Option<u64> = opts.maybe("--steps")?;
    if steps == Some(0) {
        return Err("--steps must be at least 1".into());
    }
    let quick = opts.flag("--quick");
    let quiet = opts.flag("--quiet");
    let replicas = replicas_option(&opts)?;
    if replicas != Some(1) {
        rpnet_gpu::gpu::one_cpu_thread_per_device();
    }
    let gpu = Gpu::new(opts.value("--device")).map_err(|e| e.to_string())?;
    let cpu = gpu.adapter().device_type == "Cpu";
    let replicas = replicas.unwrap_or(if cpu { rpnet_gpu::workers::default_count() } else { 1 });
    let name = scene.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into());
    let out = opts.value("--out").map(PathBuf::from).unwrap_or_else(|| Path::new("experiments").join(format!("{name}-{}", if quick { "quick" } else { "paper" })));
    let started = std::time::Instant::now();
    let suite = SuiteOptions { scene, out: out.clone(), variants, quick, steps, seed: opts.maybe("--seed")?.unwrap_or(1), replicas, quiet };
    let comparison = suite::run(&gpu, &suite, |event| {
        if quiet {
            return;
        }
        match event {
            SuiteEvent::Training(v, dir) => eprintln!("training {} in {}", v.paper_name(), dir.display()),
            SuiteEvent::Trained(v, s) => eprintln!("{} trained in {}", v.paper_name(), duration(Duration::from_secs_f64(s))),
            SuiteEvent::Skipped(what) => eprintln!("{what}"),
            SuiteEvent::Keypoints(label) => eprintln!("running {label}"),
        }
    })
    .map_err(|e| e.to_string())?;
    print!("{}", comparison.text);
    println!("report: {} (Fig. 2: median_*.png, Fig. 3: cdf_*.png, report.txt, comparison.json; each run's folder beside them)", out.display());
    println!("total time {}", duration(started.elapsed()));
    Ok(ExitCode::SUCCESS)
}
