//! A scene's pairs for training and testing: its pair lists when it has them, checked
//! against its pose files, else the pair rule's.

use super::cambridge::{Scene, Split};
use super::pairs::{read_pair_list, scene_splits, PairRecord};
use crate::error::{input_err, Error, Result};
use std::path::{Path, PathBuf};

/// A scene's train / validation / test pairs: the lists in the scene folder when it holds
/// all three (`pairs_<split>.txt`, written by `rpnet-gpu pairs`; else the authors' own
/// split, `train_set.txt`, `validation_set.txt`, `test_set.txt` from their code), else
/// generated with `seed` by the same rule.
pub struct ScenePairs {
    pub scene: Scene,
    pub train: Vec<PairRecord>,
    pub validation: Vec<PairRecord>,
    pub test: Vec<PairRecord>,
    /// Where the pairs came from, for the log.
    pub source: String,
}

/// The pair lists a scene folder can hold, in the order they are looked for: ours
/// (`rpnet-gpu pairs`), then the authors'.
pub const PAIR_LISTS: [(&str, [&str; 3]); 2] = [
    ("pair lists", ["pairs_train.txt", "pairs_validation.txt", "pairs_test.txt"]),
    ("the authors' pair lists", ["train_set.txt", "validation_set.txt", "test_set.txt"]),
];

/// The authors' three split files (`PAIR_LISTS[1]`: ShopFacade's `train_set.txt`, ...).
pub const AUTHORS_SPLIT: [&str; 3] = PAIR_LISTS[1].1;

/// Whether `dir` holds all three of the authors' split files.
pub fn holds_authors_split(dir: &Path) -> bool {
    AUTHORS_SPLIT.iter().all(|f| dir.join(f).exists())
}

impl ScenePairs {
    pub fn load(scene_root: &Path, seed: u64) -> Result<ScenePairs> {
        let scene = Scene::open(scene_root)?;
        for (what, names) in PAIR_LISTS {
            let files: Vec<PathBuf> = names.iter().map(|n| scene_root.join(n)).collect();
            let (present, missing): (Vec<&PathBuf>, Vec<&PathBuf>) = files.iter().partition(|f| f.exists());
            if present.is_empty() {
                continue;
            }
            if !missing.is_empty() {
                let names = |v: &[&PathBuf]| v.iter().map(|f| f.file_name().unwrap_or_default().to_string_lossy().into_owned()).collect::<Vec<_>>().join(", ");
                return Err(input_err(
                    missing[0],
                    None,
                    format!("missing beside {}: a scene's pair lists are used all three or not at all; write them with `rpnet-gpu pairs --scene {}` or remove the others", names(&present), scene_root.display()),
                ));
            }
            let (train, validation, test) = (read_pair_list(&files[0])?, read_pair_list(&files[1])?, read_pair_list(&files[2])?);
            for (list, split) in [(&train, Split::Train), (&validation, Split::Train), (&test, Split::Test)] {
                check_pairs_against_poses(list, &scene, split)?;
            }
            let mut source = format!("{what} {} in {}", names.join(", "), scene_root.display());
            // Ours in front of the authors' split: say so, in case they were not meant to be.
            if names != AUTHORS_SPLIT && holds_authors_split(scene_root) {
                source += &format!("; the authors' split beside them ({}) is not used", AUTHORS_SPLIT.join(", "));
            }
            return Ok(ScenePairs { train, validation, test, scene, source });
        }
        let [train, validation, test] = scene_splits(&scene, seed).map(|s| s.pairs);
        Ok(ScenePairs { scene, train, validation, test, source: format!("pairs generated with seed {seed}") })
    }

    /// What the pairs are, whatever they came from: the three splits' image names in order
    /// (16 hex digits). A run records it, so a resume on other pairs (lists written again,
    /// another rule) is refused rather than training and testing on something else.
    pub fn fingerprint(&self) -> String {
        let mut h = crate::data::fingerprint::Fnv64::default();
        for split in [&self.train, &self.validation, &self.test] {
            for p in split {
                h.bytes(p.image_a.as_bytes()).bytes(&[0]).bytes(p.image_b.as_bytes()).bytes(&[0]);
            }
            h.bytes(&[1]);
        }
        h.hex()
    }

    pub fn split(&self, name: &str) -> Option<&[PairRecord]> {
        match name {
            "train" => Some(&self.train),
            "validation" | "val" => Some(&self.validation),
            "test" => Some(&self.test),
            _ => None,
        }
    }
}

/// Every pair of a list names frames of `split`'s pose file with the poses listed there: a
/// list left from other poses (a re-rendered scene, another scene's lists) is an error
/// rather than wrong labels.
fn check_pairs_against_poses(pairs: &[PairRecord], scene: &Scene, split: Split) -> Result<()> {
    let file = split.file_name();
    let frames: std::collections::HashMap<&str, &crate::data::cambridge::Frame> = scene.frames(split).iter().map(|f| (f.image.as_str(), f)).collect();
    let rebuild = format!("the pair lists were made from other poses; rebuild them with `rpnet-gpu pairs --scene {}`", scene.root.display());
    for p in pairs {
        for (image, pose) in [(&p.image_a, &p.pose_a), (&p.image_b, &p.pose_b)] {
            let Some(frame) = frames.get(image.as_str()) else {
                return Err(Error::Training(format!("{image}{} is not in {file}: {rebuild}", p.listed_at())));
            };
            // Both files hold 6 decimals; a quaternion and its negation are one rotation.
            let moved = (frame.pose.centre - pose.centre).length();
            let turned = 1.0 - frame.pose.rotation.dot(pose.rotation).abs();
            if moved > 1e-4 || turned > 1e-6 {
                return Err(Error::Training(format!(
                    "{image}{}: its pose differs from {file}{} ({moved:.4} m apart): {rebuild}",
                    p.listed_at(),
                    frame.listed_at()
                )));
            }
        }
    }
    Ok(())
}
