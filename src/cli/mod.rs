//! The `rpnet-gpu` command line: every command and option declared once, with clap's
//! derive; the help text of each option is its doc comment here. Each command module
//! turns its arguments into library calls and prints the results.

mod baseline;
mod data;
mod evaluate;
mod experiment;
mod train;

use clap::{Parser, Subcommand, ValueEnum};
use rpnet_gpu::gpu::{list_adapters, Gpu};
use std::process::ExitCode;

use rpnet_gpu::VERSION;

#[derive(Parser)]
#[command(
    name = "rpnet-gpu",
    version = VERSION,
    about = "RPNet relative camera pose on a hand-written WGSL engine",
    long_about = "RPNet relative camera pose on a hand-written WGSL engine.\n\n\
        `rpnet-gpu train` with no scene runs the built-in job: it renders a synthetic street, trains RPNet's quick \
        config on it and compares it with the keypoint baseline (about 10 minutes on 2 fast CPU cores).",
    after_help = "The device is picked by --device (an index from `devices`, or part of the adapter name), else by the \
        RPNET_DEVICE environment variable, else the most capable adapter. RPNET_KERNELS=registers|tiled forces a GEMM schedule.\n\
        Exit codes: 0 done, 1 failed while running (a file, the device, training), 2 wrong arguments, 130 stopped by Ctrl-C \
        or SIGTERM (a training run keeps its step)."
)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// List the GPU adapters this build can drive, with their limits.
    Devices,
    /// Run every kernel family on a device against the CPU reference.
    Check {
        /// The adapter: an index from `devices`, or part of its name
        /// [default: $RPNET_DEVICE, else the most capable adapter].
        #[arg(long)]
        device: Option<String>,
    },
    /// Write a scene's train / validation / test pair lists (pairs_*.txt, by the authors'
    /// rule; train then uses them) and print relative-pose statistics.
    Pairs(data::PairsArgs),
    /// List the network's parameters (Caffe names, shapes, counts).
    Params(data::ParamsArgs),
    /// Render a synthetic scene in the Cambridge Landmarks layout.
    Synth(data::SynthArgs),
    /// Turn a COLMAP sparse model and its images into a scene in the Cambridge layout.
    Import(data::ImportArgs),
    /// Train a network, then evaluate it on the test pairs. Without --scene: the built-in
    /// job (a synthetic street, RPNet's quick config, the keypoint baseline beside it).
    Train(Box<train::TrainArgs>),
    /// Evaluate a checkpoint: medians, shares under thresholds, cumulative plots.
    Eval(evaluate::EvalArgs),
    /// The relative pose of two photos, or of every pair of a list.
    Predict(evaluate::PredictArgs),
    /// Write a checkpoint's network as an ONNX graph (Siamese or one branch).
    Export(evaluate::ExportArgs),
    /// Runs and baselines in one table, with the paper's Figs. 2 and 3.
    Report(evaluate::ReportArgs),
    /// The classical keypoint + 5-point RANSAC baseline on a scene's pairs.
    Baseline(baseline::BaselineArgs),
    /// The paper's experiment: every variant trained and tested, SURFSmall and SURFFull, one
    /// report (resumable).
    Experiment(experiment::ExperimentArgs),
}

/// Why a command failed, and the exit code it ends with: 2 when the arguments alone are
/// wrong (as for clap's own usage errors), 1 for a failure while running.
#[derive(Debug)]
pub enum Failure {
    Usage(String),
    Runtime(String),
    /// Stopped on request (Ctrl-C): what was kept and how to go on.
    Interrupted(String),
}

impl From<rpnet_gpu::Error> for Failure {
    fn from(e: rpnet_gpu::Error) -> Failure {
        match &e {
            rpnet_gpu::Error::Interrupted { run, .. } => {
                let again = format!("`rpnet-gpu train --resume {}`", run.display());
                go_on_with(e, &again)
            }
            _ => Failure::Runtime(e.to_string()),
        }
    }
}

/// A stopped run's error with how to go on in words of the command that stopped (`again`:
/// "the same `experiment` command again"); other errors as they are.
pub fn go_on_with(e: rpnet_gpu::Error, again: &str) -> Failure {
    match e {
        rpnet_gpu::Error::Interrupted { .. } => Failure::Interrupted(format!("{e}; {again} goes on from there")),
        e => e.into(),
    }
}

/// A usage error.
pub fn usage(msg: impl Into<String>) -> Failure {
    Failure::Usage(msg.into())
}

pub type Outcome = Result<ExitCode, Failure>;

/// `on` or `off`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Switch {
    On,
    Off,
}

impl Switch {
    pub fn on(self) -> bool {
        self == Switch::On
    }
}

/// A number that must be finite: Rust's parser takes "nan", "inf" and "1e999", none of
/// which is a setting.
pub fn finite<T: std::str::FromStr + Copy + Into<f64>>(s: &str) -> Result<T, String> {
    match s.parse::<T>() {
        Ok(v) if v.into().is_finite() => Ok(v),
        Ok(_) => Err("expects a finite number".into()),
        Err(_) => Err("expects a number".into()),
    }
}

/// Parses the command line and runs the command; returns the process's exit code.
pub fn main() -> ExitCode {
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let cli = match Cli::try_parse_from(&args) {
        Ok(cli) => cli,
        Err(e) => return clap_error(e, &args),
    };
    let outcome = match cli.command {
        None => {
            use clap::CommandFactory;
            let _ = Cli::command().print_help();
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Devices) => devices(),
        Some(Command::Check { device }) => check(device.as_deref()),
        Some(Command::Pairs(a)) => data::pairs(a),
        Some(Command::Params(a)) => data::params(a),
        Some(Command::Synth(a)) => data::synth(a),
        Some(Command::Import(a)) => data::import(a),
        Some(Command::Train(a)) => train::train(*a),
        Some(Command::Eval(a)) => evaluate::eval(a),
        Some(Command::Predict(a)) => evaluate::predict(a),
        Some(Command::Export(a)) => evaluate::export(a),
        Some(Command::Report(a)) => evaluate::report(a),
        Some(Command::Baseline(a)) => baseline::baseline(a),
        Some(Command::Experiment(a)) => experiment::experiment(a),
    };
    match outcome {
        Ok(code) => code,
        Err(Failure::Usage(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Runtime(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(1)
        }
        // 128 + SIGINT, as a shell reports a process Ctrl-C ended.
        Err(Failure::Interrupted(msg)) => {
            eprintln!("{msg}");
            ExitCode::from(130)
        }
    }
}

/// clap's help and version go to stdout with code 0; its usage errors become one line
/// (the message and clap's tip, the suggestion for a misspelt name) with code 2, so a
/// script's log keeps one line per failure.
fn clap_error(e: clap::Error, args: &[std::ffi::OsString]) -> ExitCode {
    use clap::error::ErrorKind;
    if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand) {
        let _ = e.print();
        return ExitCode::SUCCESS;
    }
    let text = e.render().to_string();
    let mut parts: Vec<String> = Vec::new();
    for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if line.starts_with("Usage:") || line.starts_with("For more information") {
            break;
        }
        parts.push(line.trim_start_matches("error: ").to_string());
    }
    let command = args.get(1).and_then(|a| a.to_str()).filter(|a| !a.starts_with('-'));
    let help = match command {
        Some(c) if Cli::has_command(c) => format!("rpnet-gpu {c} --help"),
        _ => "rpnet-gpu --help".into(),
    };
    // The message's own continuation lines (the missing arguments) join it; tips go last.
    let (tips, message): (Vec<String>, Vec<String>) = parts.into_iter().partition(|l| l.starts_with("tip:"));
    let first = message.join(" ");
    let tips = if tips.is_empty() { String::new() } else { format!(" ({})", tips.join("; ")) };
    eprintln!("error: {first}{tips}; see {help}");
    ExitCode::from(2)
}

impl Cli {
    fn has_command(name: &str) -> bool {
        use clap::CommandFactory;
        Cli::command().get_subcommands().any(|c| c.get_name() == name)
    }
}

fn devices() -> Outcome {
    let adapters = list_adapters();
    if adapters.is_empty() {
        return Err(Failure::Runtime("no GPU adapter found; on Debian: apt-get install mesa-vulkan-drivers".into()));
    }
    for a in adapters {
        println!("{a}");
    }
    Ok(ExitCode::SUCCESS)
}

/// The device of `--device`, or the default one. Picking a device that is not there is a
/// usage error (the argument names no adapter), failing to start one a run-time failure.
pub fn open_gpu(device: Option<&str>) -> Result<Gpu, Failure> {
    Gpu::new(device).map_err(|e| match e {
        rpnet_gpu::Error::NoSuchAdapter(_) => Failure::Usage(e.to_string()),
        e => Failure::Runtime(e.to_string()),
    })
}

fn check(device: Option<&str>) -> Outcome {
    let gpu = open_gpu(device)?;
    let a = gpu.adapter();
    println!("device: {} ({}, {}), GEMM schedule {:?}", a.name, a.backend, a.device_type, gpu.profile());
    let results = rpnet_gpu::selfcheck::run(&gpu)?;
    println!("{:<31} {:>5} {:>12} {:>12}  result", "kernel", "cases", "worst error", "tolerance");
    for r in &results {
        let tolerance = if r.tolerance == 0.0 { "exact".to_string() } else { format!("{:.0e}", r.tolerance) };
        println!("{:<31} {:>5} {:>12.2e} {:>12}  {}", r.name, r.cases, r.error, tolerance, if r.passed() { "ok" } else { "FAILED" });
    }
    let failed = results.iter().filter(|r| !r.passed()).count();
    println!("{} passed, {} failed", results.len() - failed, failed);
    Ok(if failed == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
