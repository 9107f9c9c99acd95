//! `baseline`: the classical pipeline on a scene's pairs, with the same table, JSON and
//! plots as `eval`.

use super::{finite, usage, Outcome};
use clap::{Args, ValueEnum};
use rpnet_gpu::baseline::evaluate::FeatureKind;
use rpnet_gpu::baseline::{BaselineConfig, Mode};
use rpnet_gpu::experiment::keypoints;
use rpnet_gpu::experiment::report;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Features {
    Surf,
    Sift,
}

#[derive(Clone, Copy, Debug, PartialEq, ValueEnum)]
pub enum ModeChoice {
    /// On the network's input: the 224 centre crops of the 256-short-side frames (SURFSmall).
    Small,
    /// On the frames as stored, full size (SURFFull).
    Full,
}

#[derive(Args)]
// Given twice, the last one counts (as in most tools, and in scripts that append options).
#[command(args_override_self = true)]
pub struct BaselineArgs {
    /// The scene folder (Cambridge layout; focal lengths from reconstruction.nvm).
    #[arg(long)]
    scene: PathBuf,
    /// The split: test, validation or train.
    #[arg(long, default_value = "test", value_parser = ["test", "validation", "train"])]
    split: String,
    /// The keypoint detector and descriptor.
    #[arg(long, value_enum, default_value = "surf")]
    features: Features,
    /// Which images the keypoints are found on.
    #[arg(long, value_enum, default_value = "small")]
    mode: ModeChoice,
    /// RANSAC inlier threshold on normalised image coordinates.
    #[arg(long, default_value_t = 1e-3, value_parser = finite::<f64>, allow_negative_numbers = true)]
    threshold: f64,
    /// Cross-checked matches kept, the best first.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(5..))]
    matches: u64,
    /// Lowe's ratio test on top of the cross-check (e.g. 0.8) [default: none].
    #[arg(long, value_parser = finite::<f32>, allow_negative_numbers = true)]
    ratio: Option<f32>,
    /// Refine the pose on the inliers.
    #[arg(long)]
    refine: bool,
    /// Threads [default: one per core].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    workers: Option<u64>,
    /// Where the results and plots go [default: baselines/NAME, NAME the scene folder's].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as JSON (implies --quiet).
    #[arg(long)]
    json: bool,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
}

pub fn baseline(a: BaselineArgs) -> Outcome {
    if !a.scene.is_dir() {
        return Err(usage(format!("--scene {}: no such folder", a.scene.display())));
    }
    if a.threshold.is_nan() || a.threshold <= 0.0 {
        return Err(usage(format!("--threshold {} must be positive", a.threshold)));
    }
    let kind = match a.features {
        Features::Surf => FeatureKind::Surf,
        Features::Sift => FeatureKind::Sift,
    };
    let mode = if a.mode == ModeChoice::Small { Mode::Small } else { Mode::Full };
    let cfg = BaselineConfig { mode, keep_matches: a.matches as usize, ratio: a.ratio, threshold: a.threshold, refine: a.refine };
    let workers = a.workers.map_or_else(rpnet_gpu::workers::default_count, |w| w as usize);
    let quiet = a.quiet || a.json;
    let pairs = rpnet_gpu::data::scene_pairs::ScenePairs::load(&a.scene, 1)?;
    let eval = keypoints::evaluate_split(&pairs, &a.split, kind, &cfg, workers, quiet)?;
    let prefix = format!("baseline_{}_{}_{}_", kind.name().to_ascii_lowercase(), if mode == Mode::Small { "small" } else { "full" }, a.split);
    // A folder of their own, as runs have runs/: eight files would litter the working directory.
    let out = a.out.clone().unwrap_or_else(|| Path::new("baselines").join(a.scene.canonicalize().ok().and_then(|p| p.file_name().map(|n| n.to_owned())).unwrap_or_else(|| "scene".into())));
    std::fs::create_dir_all(&out).map_err(|e| rpnet_gpu::error::input_err(&out, None, format!("cannot create: {e}")))?;
    let written = report::write_evaluation(&out, &prefix, &eval)?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "summary": eval.summary, "floor": eval.floor, "seconds_per_pair": eval.seconds_per_pair, "results": written.results, "pairs_csv": written.pairs, "plots": written.plots }))
                .expect("serialises")
        );
    } else {
        print!("{}", eval.table());
        println!("{:.3} s per pair; results: {}", eval.seconds_per_pair.unwrap_or(0.0), written.results.display());
        println!("pairs: {}", written.pairs.display());
        for p in &written.plots {
            println!("plot: {}", p.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
