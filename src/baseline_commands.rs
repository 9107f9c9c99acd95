//! `rpnet-gpu baseline`: the classical pipeline on a scene's pairs, with the same table,
//! JSON and plots as `eval`.

use crate::options::Options;
use rpnet_gpu::baseline::evaluate::FeatureKind;
use rpnet_gpu::baseline::{BaselineConfig, Mode};
use rpnet_gpu::experiment::keypoints;
use rpnet_gpu::experiment::report;
use std::path::PathBuf;
use std::process::ExitCode;

fn mode_of(s: &str) -> Result<Mode, String> {
    match s {
        "small" => Ok(Mode::Small),
        "full" => Ok(Mode::Full),
        _ => Err(format!("--mode expects small or full, got {s:?}")),
    }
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
    let eval = keypoints::evaluate_split(&scene, split, 1, kind, &cfg, workers, quiet).map_err(|e| e.to_string())?;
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
