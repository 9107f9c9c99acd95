//! The work behind the CLI commands that is more than a call: kept out of main.rs so that
//! main only parses and dispatches.

use rpnet_gpu::data::cambridge::Scene;
use rpnet_gpu::data::pairs::{pair_stats, scene_splits, write_pair_list, PairStats};
use rpnet_gpu::Result;
use std::fmt::Write as _;
use std::path::Path;

#[derive(serde::Serialize)]
pub struct SplitReport {
    pub split: &'static str,
    pub file: String,
    pub images: usize,
    pub stats: Option<PairStats>,
}

#[derive(serde::Serialize)]
pub struct PairsReport {
    pub scene: String,
    pub seed: u64,
    pub splits: Vec<SplitReport>,
}

/// Generates and writes the pair lists of a scene: the validation hold-out of the training
/// images, then the authors' pair rule inside each split.
pub fn pairs(scene_dir: &Path, out: &Path, seed: u64) -> Result<PairsReport> {
    let scene = Scene::open(scene_dir)?;
    let mut splits = Vec::new();
    for (name, split) in ["train", "validation", "test"].into_iter().zip(scene_splits(&scene, seed)) {
        let file = out.join(format!("pairs_{name}.txt"));
        write_pair_list(&file, &split.pairs)?;
        splits.push(SplitReport { split: name, file: file.display().to_string(), images: split.images, stats: pair_stats(&split.pairs) });
    }
    Ok(PairsReport { scene: scene.name(), seed, splits })
}

pub fn pairs_table(r: &PairsReport) -> String {
    let mut s = format!("scene {} (seed {})\n\n", r.scene, r.seed);
    let _ = writeln!(s, "{:<11} {:>7} {:>7}   {}", "split", "images", "pairs", "file");
    for sp in &r.splits {
        let _ = writeln!(s, "{:<11} {:>7} {:>7}   {}", sp.split, sp.images, sp.stats.as_ref().map_or(0, |st| st.pairs), sp.file);
    }
    let _ = writeln!(s, "\nrelative translation T12 (m, camera 2 frame) and rotation (deg):");
    let _ = writeln!(s, "{:<11} {:<6} {:>9} {:>9} {:>9} {:>9}", "split", "axis", "min", "max", "mean", "std");
    for sp in &r.splits {
        let Some(st) = &sp.stats else {
            let _ = writeln!(s, "{:<11} (no pairs)", sp.split);
            continue;
        };
        for (axis, v) in [("X", st.x), ("Y", st.y), ("Z", st.z), ("|T|", st.length), ("angle", st.rotation_deg)] {
            let _ = writeln!(s, "{:<11} {:<6} {:>9.2} {:>9.2} {:>9.2} {:>9.2}", sp.split, axis, v.min, v.max, v.mean, v.std);
        }
        let _ = writeln!(s, "{:<11} median |T| {:.2} m, median angle {:.1} deg", sp.split, st.median_length, st.median_rotation_deg);
    }
    s
}
