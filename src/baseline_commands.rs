//! `rpnet-gpu baseline`: the classical pipeline on a scene's pairs, with the same table,
//! JSON and plots as `eval`.

use crate::options::Options;
use rpnet_gpu::baseline::evaluate::{evaluate_pairs, FeatureKind};
use rpnet_gpu::baseline::{BaselineConfig, Mode};
use rpnet_gpu::experiment::evaluate::Summary;
use rpnet_gpu::experiment::progress::Progress;
use rpnet_gpu::experiment::report::{self, Evaluation};
use rpnet_gpu::experiment::train::ScenePairs;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;

fn mode_of(s: &str) -> Result<Mode, String> {
    match s {
        "small" => Ok(Mode::Small),
        "full" => Ok(Mode::Full),
        _ => Err(format!("--mode expects small or full, got {s:?}")),
    }
}

pub fn method_label(kind: FeatureKind, mode: Mode) -> String {
    format!("{}{} (classical)", kind.name(), if mode == Mode::Small { "Small" } else { "Full" })
}

/// Runs the baseline and returns its evaluation (seconds per pair measured).
pub fn run_baseline(scene: &Path, split: &str, kind: FeatureKind, cfg: &BaselineConfig, workers: usize, quiet: bool) -> Result<Evaluation, String> {
    let pairs = ScenePairs::load(scene, 1).map_err(|e| e.to_string())?;
    let list = pairs.split(split).ok_or_else(|| format!("--split expects train, validation or test, got {split:?}"))?;
    if list.is_empty() {
        return Err(format!("{}: the {split} split has no pairs", scene.display()));
    }
    let label = method_label(kind, cfg.mode);
    let bar: Mutex<Option<(String, Progress)>> = Mutex::new(None);
    let started = std::time::Instant::now();
    let outcomes = evaluate_pairs(scene, list, kind, cfg, workers, &|stage, done, total| {
        let mut b = bar.lock().unwrap();
        if b.as_ref().is_none_or(|(s, _)| s != stage) {
            if let Some((_, p)) = b.as_mut() {
                p.finish();
            }
            *b = Some((stage.to_string(), Progress::new(&format!("{label}: {stage}"), 0, total as u64, quiet)));
        }
        b.as_mut().expect("set").1.update(done as u64, "");
    })
    .map_err(|e| e.to_string())?;
    if let Some((_, p)) = bar.lock().unwrap().as_mut() {
        p.finish();
    }
    let errors: Vec<_> = outcomes.iter().map(|o| o.errors).collect();
    let source = format!(
        "{} keypoints, {} best matches, RANSAC threshold {} (normalised){}",
        kind.name(),
        cfg.keep_matches,
        cfg.threshold,
        if cfg.refine { ", refined on the inliers" } else { "" }
    );
    let mut eval = Evaluation::new(&label, &pairs.scene.name(), split, &source, list, &errors);
    for (p, o) in eval.pairs.iter_mut().zip(&outcomes) {
        p.failure = o.failure.clone();
    }
    eval.seconds_per_pair = Some(started.elapsed().as_secs_f64() / list.len() as f64);
    Ok(eval)
}

/// The baseline beside the built-in job's network: SURFSmall on the test pairs.
pub fn builtin_baseline(scene: &Path, quiet: bool) -> Result<Vec<Summary>, String> {
    let workers = rpnet_gpu::workers::default_count();
    let eval = run_baseline(scene, "test", FeatureKind::Surf, &BaselineConfig::default(), workers, quiet)?;
    Ok(vec![eval.summary])
}

pub fn baseline(args: &[String]) -> Result<ExitCode, String> {
    let valued = ["--scene", "--split", "--features", "--mode", "--threshold", "--matches", "--ratio", "--workers", "--out"];
    let opts = Options::new("baseline", args, &valued, &["--refine", "--json", "--quiet"])?;
    let scene = PathBuf::from(opts.required("--scene")?);
    if !scene.is_dir() {
        return Err(format!("--scene {}: no such folder", scene.display()));
    }
    let split = opts.value("--split").unwrap_or("test");
    let name = opts.value("--features").unwrap_or("surf");
    let kind = FeatureKind::parse(name).ok_or_else(|| format!("--features: unknown method {name:?} (surf, sift)"))?;
    let mode = mode_of(opts.value("--mode").unwrap_or("small"))?;
    let d = BaselineConfig::default();
    let cfg = BaselineConfig {
        mode,
        keep_matches: opts.number("--matches", d.keep_matches)?,
        ratio: opts.maybe("--ratio")?,
        threshold: opts.number("--threshold", d.threshold)?,
        refine: opts.flag("--refine"),
    };
    if !(cfg.threshold > 0.0) {
        return Err(format!("--threshold {} must be positive", cfg.threshold));
    }
    let workers = opts.number("--workers", rpnet_gpu::workers::default_count())?;
    let quiet = opts.flag("--quiet") || opts.flag("--json");
    let eval = run_baseline(&scene, split, kind, &cfg, workers, quiet)?;
    let out = PathBuf::from(opts.value("--out").unwrap_or("."));
    let prefix = format!("baseline_{}_{}_{split}_", kind.name().to_ascii_lowercase(), if mode == Mode::Small { "small" } else { "full" });
    let (json, plots) = report::write_evaluation(&out, &prefix, &eval).map_err(|e| e.to_string())?;
    if opts.flag("--json") {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "summary": eval.summary, "floor": eval.floor, "seconds_per_pair": eval.seconds_per_pair, "results": json, "plots": plots })).expect("serialises"));
    } else {
        print!("{}", eval.table());
        println!("{:.3} s per pair; results: {}", eval.seconds_per_pair.unwrap_or(0.0), json.display());
        for p in plots {
            println!("plot: {}", p.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
