//! The baseline on a scene's pairs: features of every frame once (frames recur in many
//! pairs), then every pair's estimate, both in parallel. The translation comes up to
//! scale: the metre figure scales the unit vector by the true |T|; the direction error
//! stands on its own. A pair without an estimate counts as a failure with the worst-case
//! errors (`PairErrors::failure`), never dropped.

use super::{correct_share, estimate_from, matches, scenario_image, surf_features, BaselineConfig, Features, Intrinsics};
use crate::data::cambridge::{focal_of, read_nvm_focals};
use crate::data::pairs::PairRecord;
use crate::data::preprocess::decode;
use crate::error::Result;
use crate::workers::parallel_map;
use crate::metrics::PairErrors;
use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The keypoint method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum FeatureKind {
    Surf,
    Sift,
}

impl FeatureKind {
    pub fn parse(s: &str) -> Option<FeatureKind> {
        match s.to_ascii_lowercase().as_str() {
            "surf" => Some(FeatureKind::Surf),
            "sift" => Some(FeatureKind::Sift),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            FeatureKind::Surf => "SURF",
            FeatureKind::Sift => "SIFT",
        }
    }
}

/// One pair's outcome: its errors and, for a failure, why; the share of its matches
/// consistent with the true geometry (all of them, and the ones the pose was fitted to).
pub struct PairOutcome {
    pub errors: PairErrors,
    /// The pose found (its translation the direction found times the true |T|: keypoints
    /// give no scale); none for a failure.
    pub estimate: Option<(glam::DVec3, glam::DQuat)>,
    pub failure: Option<String>,
    pub inliers: usize,
    pub correct_share: Option<(f64, f64)>,
}

/// Evaluates the baseline on `pairs` of the scene at `root` (focals from its
/// reconstruction.nvm). `progress(done, total)` counts frames, then pairs.
pub fn evaluate_pairs(
    root: &Path,
    pairs: &[PairRecord],
    kind: FeatureKind,
    cfg: &BaselineConfig,
    workers: usize,
    progress: &(dyn Fn(&str, usize, usize) + Sync),
) -> Result<Vec<PairOutcome>> {
    let nvm = root.join("reconstruction.nvm");
    let focals = read_nvm_focals(&nvm).map_err(|e| match e {
        crate::Error::Input { file, line, detail } => {
            crate::Error::Input { file, line, detail: format!("{detail} (the keypoint baseline takes each frame's focal length from it; `synth` and `import` write it)") }
        }
        other => other,
    })?;
    let mut frames: Vec<(&str, String)> = Vec::new();
    let mut index: HashMap<&str, usize> = HashMap::new();
    for p in pairs {
        for image in [&p.image_a, &p.image_b] {
            if !index.contains_key(image.as_str()) {
                index.insert(image, frames.len());
                frames.push((image, p.listed_at()));
            }
        }
    }
    let done = AtomicUsize::new(0);
    let features: Vec<(Features, Intrinsics)> = parallel_map(frames.len(), workers, |i| {
        let (image, listed_at) = &frames[i];
        let frame = decode(&root.join(image), listed_at)?;
        let focal = focal_of(&focals, &nvm, image)?;
        let (img, k) = scenario_image(&frame, focal, cfg.mode);
        let f = match kind {
            FeatureKind::Surf => surf_features(&img),
            FeatureKind::Sift => super::sift_features(&img),
        };
        progress("features", done.fetch_add(1, Ordering::Relaxed) + 1, frames.len());
        Ok((f, k))
    })?;
    let done = AtomicUsize::new(0);
    parallel_map(pairs.len(), workers, |i| {
        let p = &pairs[i];
        let (t, q) = p.relative();
        let (a, b) = (&features[index[p.image_a.as_str()]], &features[index[p.image_b.as_str()]]);
        let ((fa, ka), (fb, kb)) = (a, b);
        let all = matches(fa, fb, cfg);
        let correct_share = correct_share(&all, a, b, (t, q), cfg.threshold, cfg.keep_matches);
        let out = match estimate_from(&all, fa, ka, fb, kb, cfg) {
            Ok(e) => {
                let found = (e.direction * t.length(), e.rotation);
                PairOutcome { errors: PairErrors::of(found.0, found.1, t, q), estimate: Some(found), failure: None, inliers: e.inliers, correct_share }
            }
            Err(why) => PairOutcome { errors: PairErrors::failure(t), estimate: None, failure: Some(why.to_string()), inliers: 0, correct_share },
        };
        progress("pairs", done.fetch_add(1, Ordering::Relaxed) + 1, pairs.len());
        Ok(out)
    })
}
