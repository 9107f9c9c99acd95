//! The paper's comparison in one folder: several methods evaluated on the same pairs (the
//! networks, SURFSmall, SURFFull), as one table beside the no-image floors, the medians
//! split by pair kind and by whether the keypoints worked, the median bars of the paper's
//! Fig. 2 and the cumulative histograms of its Fig. 3, and all of it as JSON.

use super::report::{compare, Evaluation};
use super::split::{split, Split};
use crate::data::synth::kinds;
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// What `write` produced.
pub struct Comparison {
    /// The medians table, the shares under thresholds, and the split tables.
    pub text: String,
    pub split: Split,
    pub files: Vec<PathBuf>,
}

/// The keypoint evaluation the split by success is taken from: the last "Full" row (the
/// strongest keypoint setting), else the last classical row.
fn keypoint_reference(evals: &[Evaluation]) -> Option<&Evaluation> {
    let classical = |e: &&Evaluation| e.method.contains("(classical)");
    evals.iter().filter(classical).rfind(|e| e.method.contains("Full")).or_else(|| evals.iter().rfind(classical))
}

/// Writes the comparison of `evals` (same pairs, same order) into `dir`: report.txt (the
/// text), comparison.json, median_{rotation,translation,direction}.png (Fig. 2) and
/// cdf_*.png with CSVs (Fig. 3). Pair kinds come from the scene's pair_kinds.txt, if any.
pub fn write(evals: &[Evaluation], scene: &Path, dir: &Path) -> Result<Comparison> {
    let first = evals.first().ok_or_else(|| Error::Training("nothing to compare".into()))?;
    for e in evals {
        let same = e.pairs.len() == first.pairs.len() && e.pairs.iter().zip(&first.pairs).all(|(a, b)| a.image_a == b.image_a && a.image_b == b.image_b);
        if !same {
            return Err(Error::Training(format!("{} and {} were evaluated on different pairs; compare them on the same split", first.method, e.method)));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| crate::error::input_err(dir, None, format!("cannot create: {e}")))?;
    let (table, mut files) = compare(evals, dir)?;
    let kinds = kinds::read(scene)?;
    let refs: Vec<&Evaluation> = evals.iter().collect();
    let split = split(&refs, kinds.as_ref(), keypoint_reference(evals));
    let text = format!("{} {} pairs of {}\n{table}\n{}", first.summary.pairs, first.split, first.scene, split.tables());
    let report = dir.join("report.txt");
    crate::fsutil::write_atomic(&report, text.as_bytes())?;
    let json = dir.join("comparison.json");
    let value = serde_json::json!({
        "scene": first.scene,
        "split": first.split,
        "pairs": first.summary.pairs,
        "summaries": evals.iter().map(|e| &e.summary).collect::<Vec<_>>(),
        "floor": first.floor,
        "by_kind": split.by_kind,
        "by_keypoints": split.by_keypoints,
        "keypoint_reference": split.reference,
    });
    crate::fsutil::write_atomic(&json, serde_json::to_string_pretty(&value).expect("serialises").as_bytes())?;
    files.push(report);
    files.push(json);
    Ok(Comparison { text, split, files })
}
