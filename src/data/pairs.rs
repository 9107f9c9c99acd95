//! Image pairs: the authors' generation rule, the validation hold-out, the 16-column pair
//! list files, and statistics of the relative translations.

use super::cambridge::{parse_pose, sequence_of, Frame};
use crate::error::{input_err, Result};
use crate::geometry::{relative_pose, wxyz, Pose};
use crate::metrics::median;
use crate::rng::Rng;
use glam::DVec3;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// Partners are drawn from index offsets +-MIN_OFFSET ..= +-MAX_OFFSET inside a sequence.
pub const MIN_OFFSET: usize = 6;
pub const MAX_OFFSET: usize = 20;
pub const PARTNERS: usize = 8;

/// Indices of `frames` grouped by sequence, each group sorted by image name.
fn by_sequence(frames: &[Frame], subset: &[usize]) -> BTreeMap<String, Vec<usize>> {
    let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for &i in subset {
        groups.entry(frames[i].sequence.clone()).or_default().push(i);
    }
    for g in groups.values_mut() {
        g.sort_by(|&a, &b| frames[a].image.cmp(&frames[b].image));
    }
    groups
}

/// The authors' rule, over the frames listed in `subset`: within each sequence, sorted by
/// file name, image i's candidates are the images at offsets +-6 ..= +-20; shuffle them,
/// keep the first 8, drop those out of range. Pairs are ordered (a, b), as indices into
/// `frames`.
pub fn generate_pairs(frames: &[Frame], subset: &[usize], rng: &mut Rng) -> Vec<(usize, usize)> {
    let mut pairs = Vec::new();
    for group in by_sequence(frames, subset).values() {
        for i in 0..group.len() {
            let mut offsets: Vec<isize> =
                (MIN_OFFSET..=MAX_OFFSET).flat_map(|o| [o as isize, -(o as isize)]).collect();
            rng.shuffle(&mut offsets);
            for &o in offsets.iter().take(PARTNERS) {
                let j = i as isize + o;
                if j >= 0 && (j as usize) < group.len() {
                    pairs.push((group[i], group[j as usize]));
                }
            }
        }
    }
    pairs
}

/// The validation hold-out over training frames: (train, validation) index lists. With 3 or
/// more sequences the smallest one is held out (ties: the last by name); otherwise a random
/// 20 % of the images.
pub fn split_validation(frames: &[Frame], rng: &mut Rng) -> (Vec<usize>, Vec<usize>) {
    let all: Vec<usize> = (0..frames.len()).collect();
    let groups = by_sequence(frames, &all);
    if groups.len() >= 3 {
        let smallest = groups.iter().min_by_key(|(name, g)| (g.len(), std::cmp::Reverse((*name).clone()))).map(|(n, _)| n.clone());
        let (val, train): (Vec<usize>, Vec<usize>) = all.into_iter().partition(|&i| Some(&frames[i].sequence) == smallest.as_ref());
        return (train, val);
    }
    let mut shuffled = all;
    rng.shuffle(&mut shuffled);
    let n_val = (frames.len() as f64 * 0.2).round() as usize;
    let mut val = shuffled[..n_val].to_vec();
    let mut train = shuffled[n_val..].to_vec();
    val.sort_unstable();
    train.sort_unstable();
    (train, val)
}

/// One split of a scene: how many images it draws from, and its pairs.
pub struct SplitPairs {
    pub images: usize,
    pub pairs: Vec<PairRecord>,
}

/// A scene's splits, [train, validation, test]: the validation hold-out of the training
/// images, then the authors' pair rule inside each split, all from one seeded generator.
pub fn scene_splits(scene: &super::cambridge::Scene, seed: u64) -> [SplitPairs; 3] {
    let mut rng = Rng::new(seed);
    let (train_idx, val_idx) = split_validation(&scene.train, &mut rng);
    let test_idx: Vec<usize> = (0..scene.test.len()).collect();
    [(&scene.train, train_idx), (&scene.train, val_idx), (&scene.test, test_idx)].map(|(frames, subset)| SplitPairs {
        images: subset.len(),
        pairs: generate_pairs(frames, &subset, &mut rng).into_iter().map(|(a, b)| PairRecord::from_frames(&frames[a], &frames[b])).collect(),
    })
}

/// One line of a pair list: two images with their absolute poses.
#[derive(Debug, Clone, PartialEq)]
pub struct PairRecord {
    pub image_a: String,
    pub pose_a: Pose,
    pub image_b: String,
    pub pose_b: Pose,
    /// Where the pair was listed (pair list and 1-based line), for error messages.
    pub source: Option<(std::path::PathBuf, usize)>,
}

impl PairRecord {
    pub fn from_frames(a: &Frame, b: &Frame) -> PairRecord {
        PairRecord { image_a: a.image.clone(), pose_a: a.pose, image_b: b.image.clone(), pose_b: b.pose, source: None }
    }

    /// " (listed at FILE:LINE)" when known, to append to an error about this pair.
    pub fn listed_at(&self) -> String {
        super::cambridge::listed_at(&self.source)
    }

    /// (T12, q12): camera b's pose relative to camera a, in b's frame.
    pub fn relative(&self) -> (DVec3, glam::DQuat) {
        relative_pose(&self.pose_a, &self.pose_b)
    }

    /// The pair as seen with both images flipped left to right (see `Pose::mirrored`).
    pub fn mirrored(&self) -> PairRecord {
        PairRecord { pose_a: self.pose_a.mirrored(), pose_b: self.pose_b.mirrored(), ..self.clone() }
    }
}

/// The trailing `seqN/frameNNNNN.png` of a path from any machine.
pub fn scene_relative(path: &str) -> Option<String> {
    let path = path.replace('\\', "/");
    let mut parts = path.rsplit('/');
    let file = parts.next()?;
    let seq = parts.next()?;
    (!file.is_empty() && !seq.is_empty()).then(|| format!("{seq}/{file}"))
}

const PAIR_HEADER: &str = "Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R] ImageFile, Camera Position [X Y Z W P Q R]\n\n";

fn format_pose(out: &mut String, p: &Pose) {
    let q = wxyz(p.rotation);
    let _ = write!(out, "{:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6}", p.centre.x, p.centre.y, p.centre.z, q[0], q[1], q[2], q[3]);
}

/// Writes a pair list in the authors' 16-column format, atomically (temporary file, then
/// rename), with poses at 6 decimals as in the dataset files.
pub fn write_pair_list(path: &Path, pairs: &[PairRecord]) -> Result<()> {
    let mut out = String::from(PAIR_HEADER);
    for p in pairs {
        out.push_str(&p.image_a);
        out.push(' ');
        format_pose(&mut out, &p.pose_a);
        out.push(' ');
        out.push_str(&p.image_b);
        out.push(' ');
        format_pose(&mut out, &p.pose_b);
        out.push('\n');
    }
    crate::fsutil::write_atomic(path, out.as_bytes())
}

/// Reads a 16-column pair list; paths are reduced to their trailing `seqN/frameNNNNN.png`.
pub fn read_pair_list(path: &Path) -> Result<Vec<PairRecord>> {
    let text = std::fs::read_to_string(path).map_err(|e| input_err(path, None, format!("cannot read: {e}")))?;
    let mut pairs = Vec::new();
    let mut lines = 0;
    for (i, raw) in text.lines().enumerate() {
        lines += 1;
        let line = i + 1;
        if line <= 3 || raw.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = raw.split_whitespace().collect();
        if f.len() != 16 {
            return Err(input_err(path, Some(line), format!("expected 16 fields (path and 7 numbers, twice), found {}", f.len())));
        }
        let image = |s: &str| {
            scene_relative(s)
                .filter(|r| sequence_of(r).is_some())
                .ok_or_else(|| input_err(path, Some(line), format!("image path {s:?} does not end in seqN/frameNNNNN.png")))
        };
        pairs.push(PairRecord {
            image_a: image(f[0])?,
            pose_a: parse_pose(&f[1..8], path, line)?,
            image_b: image(f[8])?,
            pose_b: parse_pose(&f[9..16], path, line)?,
            source: Some((path.to_path_buf(), line)),
        });
    }
    if lines < 3 {
        return Err(input_err(path, None, "empty or truncated: expected three header lines"));
    }
    Ok(pairs)
}

/// Min, max, mean and standard deviation of one quantity.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Summary {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub std: f64,
}

impl Summary {
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Summary> {
        let v: Vec<f64> = values.into_iter().collect();
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        Some(Summary { min: v.iter().copied().fold(f64::INFINITY, f64::min), max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max), mean, std: var.sqrt() })
    }
}

/// The statistics of a set of pairs' relative translations, per axis and in length (the
/// paper's Fig. 4), and of the relative rotation angles.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PairStats {
    pub pairs: usize,
    pub x: Summary,
    pub y: Summary,
    pub z: Summary,
    pub length: Summary,
    pub median_length: f64,
    pub rotation_deg: Summary,
    pub median_rotation_deg: f64,
}

pub fn pair_stats(pairs: &[PairRecord]) -> Option<PairStats> {
    let rel: Vec<(DVec3, glam::DQuat)> = pairs.iter().map(PairRecord::relative).collect();
    let angles: Vec<f64> = rel.iter().map(|(_, q)| crate::geometry::rotation_angle_deg(*q)).collect();
    let lengths: Vec<f64> = rel.iter().map(|(t, _)| t.length()).collect();
    Some(PairStats {
        pairs: pairs.len(),
        x: Summary::of(rel.iter().map(|(t, _)| t.x))?,
        y: Summary::of(rel.iter().map(|(t, _)| t.y))?,
        z: Summary::of(rel.iter().map(|(t, _)| t.z))?,
        length: Summary::of(lengths.iter().copied())?,
        median_length: median(lengths),
        rotation_deg: Summary::of(angles.iter().copied())?,
        median_rotation_deg: median(angles),
    })
}
