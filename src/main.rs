//! The `rpnet-gpu` command line: parses arguments and calls the library.

mod baseline_commands;
mod commands;
mod experiment_commands;
mod options;

use options::Options;

use rpnet_gpu::data::synth::SynthConfig;
use rpnet_gpu::experiment::progress::Progress;
use rpnet_gpu::nn::googlenet::{ModelConfig, Variant};
use rpnet_gpu::gpu::{list_adapters, Gpu};
use std::process::ExitCode;

const USAGE: &str = "\
rpnet-gpu: RPNet relative camera pose on a hand-written WGSL engine

USAGE:
    rpnet-gpu devices              list the GPU adapters this build can drive
    rpnet-gpu check [--device D]   run every kernel on a device against the CPU reference
    rpnet-gpu pairs --scene DIR [--out DIR] [--seed N] [--json]
                                   write the train / validation / test pair lists of a
                                   scene (pairs_*.txt) and print relative-pose statistics
    rpnet-gpu params [--variant V] [--input N] [--width W]
                                   list the network's parameters (Caffe names, shapes)
    rpnet-gpu synth --out DIR [--seed N] [--frames N] [--train-seqs N] [--test-seqs N]
                    [--width W] [--height H] [--test-size WxH|same] [--points N]
                    [--step M] [--yaw-swing RAD] [--yaw-rate RAD] [--lateral M]
                    [--poses SCENE_DIR] [--builtin]
                                   render a synthetic scene in the Cambridge layout
                                   (--builtin: the built-in job's street as the base)
    rpnet-gpu train [--scene DIR] [--variant V] [--quick] [--run DIR] [--resume RUN]
                    [--steps N | --epochs N] [--batch N] [--lr X] [--lr-gamma X]
                    [--lr-every N] [--optimizer sgd|nesterov|adam] [--momentum X]
                    [--weight-decay X] [--beta X] [--rel-t X] [--rel-q X] [--abs-t X]
                    [--abs-q X] [--aux-weight X] [--seed N] [--pair-seed N] [--input N]
                    [--width W] [--short-side N] [--random-crops on|off] [--dropout on|off]
                    [--mirror on|off] [--init FILE.onnx] [--init-scheme xavier|he]
                    [--validate-every N] [--validation-pairs N] [--checkpoint-every N]
                    [--test-checkpoint best|last] [--replicas N|auto] [--no-eval] [--quiet]
                                   train a network (no --scene: the built-in job on a
                                   synthetic scene), then evaluate it on the test pairs
    rpnet-gpu eval --checkpoint FILE [--scene DIR] [--split test] [--out DIR] [--json]
                                   medians, shares under thresholds, cumulative plots
    rpnet-gpu predict --checkpoint FILE A.png B.png [--json]
                                   the relative pose of two photos
    rpnet-gpu report RUN|RESULTS.json... [--baseline RESULTS.json] [--out DIR]
                                   runs and baselines in one table and plots
    rpnet-gpu baseline --scene DIR [--split test] [--features surf|sift] [--mode small|full]
                       [--threshold X] [--matches N] [--ratio X] [--refine] [--workers N]
                       [--out DIR] [--json]
                                   the classical keypoint + 5-point RANSAC baseline
    rpnet-gpu experiment --scene DIR [--quick] [--out DIR] [--variants posenet,rpnet,...]
                         [--steps N] [--seed N] [--replicas N|auto] [--device D] [--quiet]
                                   the paper's experiment: every variant trained and
                                   tested, SURFSmall and SURFFull, one report (resumable)

The device is picked by --device (an index from `devices`, or part of the name), else by
the RPNET_DEVICE environment variable, else the most capable adapter. RPNET_KERNELS=
registers|tiled forces a GEMM schedule.";

/// `WIDTHxHEIGHT`.
fn parse_size(v: &str) -> Option<(u32, u32)> {
    let (w, h) = v.split_once('x')?;
    Some((w.parse().ok()?, h.parse().ok()?))
}

fn main() -> ExitCode {
    // Mesa's Vulkan drivers print an error on every start when XDG_RUNTIME_DIR is unset
    // (containers, CI); compute needs no display, so point it at the temp folder.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(code) => code,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}

fn run(args: &[String]) -> Result<ExitCode, String> {
    match args.first().map(String::as_str) {
        None | Some("-h") | Some("--help") | Some("help") => {
            println!("{USAGE}");
            Ok(ExitCode::SUCCESS)
        }
        Some("devices") => {
            let adapters = list_adapters();
            if adapters.is_empty() {
                return Err("no GPU adapter found; on Debian: apt-get install mesa-vulkan-drivers".into());
            }
            for a in adapters {
                println!("{a}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Some("check") => {
            let opts = Options::new("check", &args[1..], &["--device"], &[])?;
            let gpu = Gpu::new(opts.value("--device")).map_err(|e| e.to_string())?;
            let a = gpu.adapter();
            println!("device: {} ({}, {}), GEMM schedule {:?}", a.name, a.backend, a.device_type, gpu.profile());
            let results = rpnet_gpu::selfcheck::run(&gpu).map_err(|e| e.to_string())?;
            println!("{:<24} {:>12} {:>12}  result", "kernel", "error", "tolerance");
            for r in &results {
                println!("{:<24} {:>12.2e} {:>12.0e}  {}", r.name, r.error, r.tolerance, if r.passed() { "ok" } else { "FAILED" });
            }
            let failed = results.iter().filter(|r| !r.passed()).count();
            println!("{} passed, {} failed", results.len() - failed, failed);
            Ok(if failed == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
        }
        Some("pairs") => {
            let opts = Options::new("pairs", &args[1..], &["--scene", "--out", "--seed"], &["--json"])?;
            let scene = std::path::PathBuf::from(opts.required("--scene")?);
            let out = opts.value("--out").map(std::path::PathBuf::from).unwrap_or_else(|| scene.clone());
            let report = commands::pairs(&scene, &out, opts.number("--seed", 1u64)?).map_err(|e| e.to_string())?;
            if opts.flag("--json") {
                println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
            } else {
                print!("{}", commands::pairs_table(&report));
            }
            Ok(ExitCode::SUCCESS)
        }
        Some("params") => {
            let opts = Options::new("params", &args[1..], &["--variant", "--input", "--width"], &[])?;
            let name = opts.value("--variant").unwrap_or("rpnet");
            let variant = Variant::parse(name).ok_or_else(|| format!("--variant: unknown variant {name:?} (posenet, rpnet, rpnet+, rpnetfc)"))?;
            let cfg = ModelConfig::quick(variant, opts.number("--input", 224usize)?, opts.number("--width", 1.0f64)?);
            let specs = rpnet_gpu::nn::googlenet::parameter_specs(&cfg).map_err(|e| e.to_string())?;
            let mut total = 0;
            for s in &specs {
                let n: usize = s.shape.iter().product();
                total += n;
                println!("{:<36} {:<20} {:>10}", s.name, format!("{:?}", s.shape), n);
            }
            println!("{} tensors, {total} parameters", specs.len());
            Ok(ExitCode::SUCCESS)
        }
        Some("synth") => {
            let opts = Options::new(
                "synth",
                &args[1..],
                &["--out", "--seed", "--frames", "--train-seqs", "--test-seqs", "--width", "--height", "--test-size", "--points", "--poses", "--yaw-swing", "--yaw-rate", "--lateral", "--step"],
                &["--builtin"],
            )?;
            // --builtin: the built-in job's street (landmark colours, wider turns) as the base.
            let d = if opts.flag("--builtin") { SynthConfig::builtin() } else { SynthConfig::default() };
            let cfg = SynthConfig {
                seed: opts.number("--seed", d.seed)?,
                width: opts.number("--width", d.width)?,
                height: opts.number("--height", d.height)?,
                train_sequences: opts.number("--train-seqs", d.train_sequences)?,
                test_sequences: opts.number("--test-seqs", d.test_sequences)?,
                frames_per_sequence: opts.number("--frames", d.frames_per_sequence)?,
                points: opts.number("--points", d.points)?,
                poses: opts.value("--poses").map(Into::into),
                yaw_swing: opts.number("--yaw-swing", d.yaw_swing)?,
                yaw_rate: opts.number("--yaw-rate", d.yaw_rate)?,
                lateral_m: opts.number("--lateral", d.lateral_m)?,
                step_m: opts.number("--step", d.step_m)?,
                test_size: match opts.value("--test-size") {
                    None => d.test_size,
                    Some("same") => None,
                    Some(v) => Some(parse_size(v).ok_or_else(|| format!("--test-size expects WIDTHxHEIGHT (e.g. 1920x1080) or same, got {v:?}"))?),
                },
                ..d
            };
            let out = std::path::PathBuf::from(opts.required("--out")?);
            // The shared progress line: redrawn on a terminal, one line per tenth in a log.
            let mut bar: Option<Progress> = None;
            let summary = rpnet_gpu::data::synth::generate(&out, &cfg, |done, total| {
                let bar = bar.get_or_insert_with(|| Progress::new("rendering", 0, total as u64, false));
                bar.update(done as u64, "frames");
                if done == total {
                    bar.finish();
                }
            })
            .map_err(|e| e.to_string())?;
            println!(
                "wrote {}: {} train frames ({}x{}) and {} test frames ({}x{}), {} points, in {:.1} s ({:.1} frames/s)",
                out.display(),
                summary.train_frames,
                cfg.width,
                cfg.height,
                summary.test_frames,
                cfg.size(true).0,
                cfg.size(true).1,
                summary.points,
                summary.seconds,
                (summary.train_frames + summary.test_frames) as f64 / summary.seconds.max(1e-9)
            );
            let kinds: Vec<String> = summary.test_kinds.iter().map(|(k, n)| format!("{n} {}", k.name())).collect();
            println!("test pairs of the pair rule by kind ({}): {}", rpnet_gpu::data::synth::kinds::FILE, kinds.join(", "));
            for f in &summary.removed_stale {
                println!("removed {} (derived from the scene rendered there before)", f.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Some("train") => experiment_commands::train(&args[1..]),
        Some("eval") => experiment_commands::eval(&args[1..]),
        Some("predict") => experiment_commands::predict(&args[1..]),
        Some("baseline") => baseline_commands::baseline(&args[1..]),
        Some("report") => experiment_commands::report_command(&args[1..]),
        Some("experiment") => experiment_commands::experiment(&args[1..]),
        Some(other) => Err(format!("unknown command {other:?}\n\n{USAGE}")),
    }
}
