//! `experiment`: the paper's experiment on one scene, one report.

use super::data::parse_variant;
use super::train::{parse_replicas, Replicas};
use super::{open_gpu, usage, Outcome};
use clap::Args;
use rpnet_gpu::experiment::progress::duration;
use rpnet_gpu::experiment::stages::Stages;
use rpnet_gpu::experiment::suite::{self, Event, SuiteOptions};
use rpnet_gpu::nn::googlenet::{Variant, ALL_VARIANTS};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

#[derive(Args)]
pub struct ExperimentArgs {
    /// The scene folder (Cambridge layout).
    #[arg(long)]
    scene: PathBuf,
    /// Each variant's quick config (minutes on a CPU) instead of the authors' settings (`train
    /// --help` lists both configs' values).
    #[arg(long)]
    quick: bool,
    /// The report's folder, with each run's [default: experiments/SCENE-quick or -paper].
    #[arg(long)]
    out: Option<PathBuf>,
    /// The variants, comma-separated [default: posenet,rpnet,rpnet+,rpnetfc].
    #[arg(long, value_delimiter = ',', value_parser = parse_variant)]
    variants: Vec<Variant>,
    /// Training steps of every variant [default: each config's].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    steps: Option<u64>,
    /// Pairs per step of every variant [default: each config's; a small scene needs fewer].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    batch: Option<u64>,
    /// Seed of every run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Data-parallel replicas on the adapter, or auto (one per core on a CPU adapter).
    #[arg(long, default_value = "auto", value_parser = parse_replicas, env = "RPNET_REPLICAS")]
    replicas: Replicas,
    /// The adapter: an index from `devices`, or part of its name
    /// [default: $RPNET_DEVICE, else the most capable adapter].
    #[arg(long)]
    device: Option<String>,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
}

pub fn experiment(a: ExperimentArgs) -> Outcome {
    if !a.scene.is_dir() {
        return Err(usage(format!("--scene {}: no such folder", a.scene.display())));
    }
    let variants = if a.variants.is_empty() { ALL_VARIANTS.to_vec() } else { a.variants.clone() };
    a.replicas.prepare();
    let gpu = open_gpu(a.device.as_deref())?;
    let cpu = gpu.adapter().device_type == "Cpu";
    let name = a.scene.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into());
    let out = a.out.clone().unwrap_or_else(|| Path::new("experiments").join(format!("{name}-{}", if a.quick { "quick" } else { "paper" })));
    let mut stages = Stages::start();
    let quiet = a.quiet;
    let options = SuiteOptions { scene: a.scene, out: out.clone(), variants, quick: a.quick, steps: a.steps, batch: a.batch.map(|b| b as usize), seed: a.seed, replicas: a.replicas.resolve(cpu), quiet };
    let comparison = suite::run(&gpu, &options, &mut stages, |event| {
        if quiet {
            return;
        }
        match event {
            Event::Training(v, dir) => eprintln!("training {} in {}", v.paper_name(), dir.display()),
            Event::Trained(v, s) => eprintln!("{} trained in {}", v.paper_name(), duration(Duration::from_secs_f64(s))),
            Event::Skipped(what) => eprintln!("{what}"),
            Event::Keypoints(label) => eprintln!("running {label}"),
        }
    })
    .map_err(|e| super::go_on_with(e, "the same `rpnet-gpu experiment` command again"))?;
    print!("{}", comparison.text);
    println!("report: {} (Fig. 2: median_*.png, Fig. 3: cdf_*.png, pair by pair: pairs.csv, pairs_*.png; report.txt, comparison.json; each run's folder beside them)", out.display());
    println!("{}", stages.line());
    Ok(ExitCode::SUCCESS)
}
