//! The classical baseline the paper compares against: keypoints (SURF or SIFT), brute-force
//! matching with cross-check, the 5-point essential matrix in RANSAC and the pose recovered
//! from it, on the paper's two scenarios (`small`: the network's 224 centre crop of the
//! 256-short-side frame; `full`: the frame as stored). The translation comes up to scale.

pub mod evaluate;
pub mod five_point;
pub mod linalg;
pub mod ransac;
pub mod sift;
mod simd;
pub mod surf;

use crate::data::preprocess::{resize_short_side, SHORT_SIDE};
use glam::{DMat3, DQuat, DVec3};
use image::RgbImage;
use ransac::{find_essential, recover_pose, RansacConfig};

/// A detected keypoint: position (pixels, x right, y down), filter size, orientation
/// (radians), detector response, octave, sign of the Laplacian.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    pub x: f64,
    pub y: f64,
    pub size: f64,
    pub angle: f64,
    pub response: f64,
    pub octave: usize,
    pub laplacian: i8,
}

/// Grey levels 0-255 (ITU-R 601 luma, as OpenCV's RGB2GRAY).
pub fn grey(img: &RgbImage) -> Vec<f32> {
    img.pixels().map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).collect()
}

/// A match: indices into the two keypoint lists and the descriptor distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    pub a: usize,
    pub b: usize,
    pub distance: f32,
}

/// Descriptors as one row-major matrix, rows padded with zeros to a multiple of 8
/// values (the lanes of the dot products), with their squared norms.
struct DescriptorMatrix {
    stride: usize,
    data: Vec<f32>,
    norms: Vec<f32>,
}

use simd::LANES;

impl DescriptorMatrix {
    /// Rows of up to `dim` values (both sides of a match share it, so their rows line up).
    fn new(rows: &[Vec<f32>], dim: usize) -> DescriptorMatrix {
        let stride = dim.div_ceil(LANES).max(1) * LANES;
        let mut data = vec![0.0f32; stride * rows.len()];
        for (r, row) in rows.iter().enumerate() {
            data[r * stride..r * stride + row.len()].copy_from_slice(row);
        }
        let norms = rows.iter().map(|r| r.iter().map(|v| v * v).sum()).collect();
        DescriptorMatrix { stride, data, norms }
    }

    fn len(&self) -> usize {
        self.norms.len()
    }

    /// The rows in blocks of LANES, each block stored dimension by dimension (one row per
    /// lane), the last block padded with zero rows whose norms are infinite (never nearest).
    fn transposed(&self) -> (Vec<f32>, Vec<f32>) {
        let blocks = self.len().div_ceil(LANES);
        let mut data = vec![0.0f32; blocks * LANES * self.stride];
        for (r, row) in self.data.chunks_exact(self.stride).enumerate() {
            let block = &mut data[(r / LANES) * LANES * self.stride..][..LANES * self.stride];
            for (d, v) in row.iter().enumerate() {
                block[d * LANES + r % LANES] = *v;
            }
        }
        let mut norms = self.norms.clone();
        norms.resize(blocks * LANES, f32::INFINITY);
        (data, norms)
    }
}

/// The nearest and second-nearest row: (index, squared distance, second squared distance).
#[derive(Debug, Clone, Copy)]
struct Nearest {
    index: usize,
    d1: f32,
    d2: f32,
}

/// The sequential search the blocked kernel replaces, kept as the tests' oracle.
#[cfg(test)]
impl Nearest {
    const NONE: Nearest = Nearest { index: 0, d1: f32::INFINITY, d2: f32::INFINITY };

    /// Takes a candidate; on a tie the first index seen stays.
    #[inline(always)]
    fn offer(&mut self, index: usize, d: f32) {
        if d < self.d1 {
            self.d2 = self.d1;
            self.d1 = d;
            self.index = index;
        } else if d < self.d2 {
            self.d2 = d;
        }
    }
}

impl Nearest {
    /// The nearest over all lanes: the smallest distance, the first index that gave it,
    /// and the second smallest of everything offered (a tie in another lane included), as
    /// one sequential search over the same candidates would find.
    fn merge(lanes: &simd::LaneBest) -> Nearest {
        let mut best = 0;
        for l in 1..LANES {
            let (d, i) = (lanes.d1[l], lanes.index[l]);
            if d < lanes.d1[best] || (d == lanes.d1[best] && i < lanes.index[best]) {
                best = l;
            }
        }
        let d2 = (0..LANES).filter(|&l| l != best).map(|l| lanes.d1[l]).fold(lanes.d2[best], f32::min);
        Nearest { index: lanes.index[best] as usize, d1: lanes.d1[best], d2 }
    }
}

/// Each row's nearest rows in the other matrix, both ways, from one pass over the squared
/// distances |a|^2 + |b|^2 - 2 a.b (`simd::nearest_blocks`).
fn nearest_both(a: &DescriptorMatrix, b: &DescriptorMatrix) -> (Vec<Nearest>, Vec<Nearest>) {
    nearest_both_with(a, b, simd::nearest_blocks)
}

type BlockKernel = fn(&[f32], &[f32], &[f32], &[f32], usize, &mut [simd::LaneBest], &mut [simd::LaneBest]);

fn nearest_both_with(a: &DescriptorMatrix, b: &DescriptorMatrix, kernel: BlockKernel) -> (Vec<Nearest>, Vec<Nearest>) {
    let (bt, b_norms) = b.transposed();
    let mut for_a = vec![simd::LaneBest::NONE; a.len()];
    let mut for_b = vec![simd::LaneBest::NONE; b_norms.len() / LANES];
    kernel(&a.data, &a.norms, &bt, &b_norms, a.stride, &mut for_a, &mut for_b);
    let for_b = for_b.iter().flat_map(|blk| (0..LANES).map(|l| Nearest { index: blk.index[l] as usize, d1: blk.d1[l], d2: blk.d2[l] }));
    (for_a.iter().map(Nearest::merge).collect(), for_b.take(b.len()).collect())
}

/// Brute-force L2 matching with cross-check (a's nearest in b has a as its nearest in a),
/// optionally Lowe's ratio test, the `keep` best by distance (0: all).
pub fn match_descriptors(a: &[Vec<f32>], b: &[Vec<f32>], keep: usize, ratio: Option<f32>) -> Vec<Match> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let dim = a.iter().chain(b).map(Vec::len).max().unwrap_or(0);
    let (ab, ba) = nearest_both(&DescriptorMatrix::new(a, dim), &DescriptorMatrix::new(b, dim));
    let mut out: Vec<Match> = ab
        .iter()
        .enumerate()
        .filter(|(i, n)| ba[n.index].index == *i)
        .filter(|(_, n)| ratio.is_none_or(|r| n.d1 < r * r * n.d2))
        .map(|(i, n)| Match { a: i, b: n.index, distance: n.d1.sqrt() })
        .collect();
    out.sort_by(|x, y| x.distance.total_cmp(&y.distance).then(x.a.cmp(&y.a)));
    if keep > 0 {
        out.truncate(keep);
    }
    out
}

/// The paper's two scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Mode {
    /// The 224x224 centre crop of the frame resized to a 256 short side (what the network sees).
    Small,
    /// The frame as stored.
    Full,
}

/// Pinhole intrinsics: focal (pixels) and principal point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub focal: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    pub fn normalise(&self, x: f64, y: f64) -> DVec3 {
        DVec3::new((x - self.cx) / self.focal, (y - self.cy) / self.focal, 1.0)
    }
}

/// The image a scenario works on and its intrinsics, from the stored frame and its focal
/// (principal point at the frame's centre, pixel-centre convention).
pub fn scenario_image(frame: &RgbImage, focal: f64, mode: Mode) -> (RgbImage, Intrinsics) {
    let (w, h) = (frame.width() as f64, frame.height() as f64);
    match mode {
        Mode::Full => (frame.clone(), Intrinsics { focal, cx: w / 2.0, cy: h / 2.0 }),
        Mode::Small => {
            let resized = resize_short_side(frame, SHORT_SIDE);
            let crop = crate::data::preprocess::CROP.min(resized.width()).min(resized.height());
            let s = resized.height().min(resized.width()) as f64 / h.min(w);
            let window = crate::data::preprocess::centre_window(resized.width(), resized.height(), crop);
            let img = image::imageops::crop_imm(&resized, window.x, window.y, crop, crop).to_image();
            let k = Intrinsics {
                focal: focal * s,
                cx: (w / 2.0 + 0.5) * s - 0.5 - window.x as f64,
                cy: (h / 2.0 + 0.5) * s - 0.5 - window.y as f64,
            };
            (img, k)
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselineConfig {
    pub mode: Mode,
    /// Matches kept (the authors keep the 100 best).
    pub keep_matches: usize,
    pub ratio: Option<f32>,
    /// RANSAC threshold on normalised coordinates (the authors: 1e-3).
    pub threshold: f64,
    pub refine: bool,
}

impl Default for BaselineConfig {
    fn default() -> BaselineConfig {
        BaselineConfig { mode: Mode::Small, keep_matches: 100, ratio: None, threshold: 1e-3, refine: false }
    }
}

/// A relative pose estimate: rotation and unit translation (x2 = R x1 + t), with the
/// counts behind it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub rotation: DQuat,
    pub direction: DVec3,
    pub matches: usize,
    pub inliers: usize,
}

/// Why a pair has no estimate.
#[derive(Debug, Clone, PartialEq)]
pub enum Failure {
    TooFewMatches(usize),
    NoModel,
    NoPointInFront,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::TooFewMatches(n) => write!(f, "{n} matches, 5 needed"),
            Failure::NoModel => write!(f, "no essential matrix"),
            Failure::NoPointInFront => write!(f, "no decomposition puts a point in front of both cameras"),
        }
    }
}

/// Keypoints and descriptors of one image.
pub struct Features {
    pub keypoints: Vec<Keypoint>,
    pub descriptors: Vec<Vec<f32>>,
}

pub fn surf_features(img: &RgbImage) -> Features {
    let g = grey(img);
    let (w, h) = (img.width() as usize, img.height() as usize);
    let keypoints = surf::detect(&g, w, h, &surf::SurfConfig::default());
    let descriptors = surf::describe(&g, w, h, &keypoints);
    Features { keypoints, descriptors }
}

pub fn sift_features(img: &RgbImage) -> Features {
    let g = grey(img);
    let sift = sift::Sift::detect(&g, img.width() as usize, img.height() as usize);
    Features { keypoints: sift.keypoints(), descriptors: sift.descriptors() }
}

/// The matches the pipeline uses: cross-checked, ratio-tested if asked, best first; all
/// of them (the pose takes the `keep_matches` best).
pub fn matches(fa: &Features, fb: &Features, cfg: &BaselineConfig) -> Vec<Match> {
    match_descriptors(&fa.descriptors, &fb.descriptors, 0, cfg.ratio)
}

/// The relative pose of two views from their features and intrinsics.
pub fn estimate(fa: &Features, ka: &Intrinsics, fb: &Features, kb: &Intrinsics, cfg: &BaselineConfig) -> Result<Estimate, Failure> {
    estimate_from(&matches(fa, fb, cfg), fa, ka, fb, kb, cfg)
}

/// The relative pose from matches (best first; the `keep_matches` best are used).
pub fn estimate_from(all: &[Match], fa: &Features, ka: &Intrinsics, fb: &Features, kb: &Intrinsics, cfg: &BaselineConfig) -> Result<Estimate, Failure> {
    let matches = if cfg.keep_matches > 0 { &all[..all.len().min(cfg.keep_matches)] } else { all };
    if matches.len() < 5 {
        return Err(Failure::TooFewMatches(matches.len()));
    }
    let x1: Vec<DVec3> = matches.iter().map(|m| ka.normalise(fa.keypoints[m.a].x, fa.keypoints[m.a].y)).collect();
    let x2: Vec<DVec3> = matches.iter().map(|m| kb.normalise(fb.keypoints[m.b].x, fb.keypoints[m.b].y)).collect();
    let rc = RansacConfig { prob: 0.999, threshold: cfg.threshold, max_iterations: 1000, refine: cfg.refine };
    let fit = find_essential(&x1, &x2, &rc).ok_or(Failure::NoModel)?;
    let (r, t, good) = recover_pose(&fit.e, &x1, &x2, &fit.inliers, 50.0);
    if good == 0 {
        return Err(Failure::NoPointInFront);
    }
    Ok(Estimate {
        rotation: DQuat::from_mat3(&orthonormal(r)).normalize(),
        direction: t,
        matches: matches.len(),
        inliers: fit.inliers.iter().filter(|m| **m).count(),
    })
}

/// The share of matches (best first) consistent with the true relative pose (x2 = R x1 + t):
/// squared Sampson error under the true essential matrix within the RANSAC threshold's
/// square, over all matches and over the `keep` best. None without matches or without a
/// translation (no epipolar geometry).
pub fn correct_share(all: &[Match], a: &(Features, Intrinsics), b: &(Features, Intrinsics), truth: (DVec3, DQuat), threshold: f64, keep: usize) -> Option<(f64, f64)> {
    let ((fa, ka), (fb, kb), (t, q)) = (a, b, truth);
    if all.is_empty() || t.length() < 1e-12 {
        return None;
    }
    let e = five_point::essential_from_pose(DMat3::from_quat(q), t.normalize());
    let good: Vec<bool> = all
        .iter()
        .map(|m| ransac::sampson_sq(&e, ka.normalise(fa.keypoints[m.a].x, fa.keypoints[m.a].y), kb.normalise(fb.keypoints[m.b].x, fb.keypoints[m.b].y)) <= threshold * threshold)
        .collect();
    let share = |g: &[bool]| g.iter().filter(|x| **x).count() as f64 / g.len() as f64;
    let kept = if keep > 0 { &good[..good.len().min(keep)] } else { &good[..] };
    Some((share(&good), share(kept)))
}

/// The nearest rotation (rounding in the SVD leaves R a hair off orthonormal).
fn orthonormal(r: DMat3) -> DMat3 {
    let (u, _, v) = linalg::svd3(r);
    let m = u * v.transpose();
    if m.determinant() < 0.0 {
        u * DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0)) * v.transpose()
    } else {
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// The matcher before its blocked kernel: each distance from a dot product summed in
    /// LANES-wide chunks, offered one candidate at a time in index order. The oracle the
    /// blocked kernel must match bit for bit (so results do not move with the kernel).
    // The plain double loop over both sides' indices is the point of an oracle.
    #[allow(clippy::needless_range_loop)]
    fn nearest_both_sequential(a: &DescriptorMatrix, b: &DescriptorMatrix) -> (Vec<Nearest>, Vec<Nearest>) {
        let (mut for_a, mut for_b) = (vec![Nearest::NONE; a.len()], vec![Nearest::NONE; b.len()]);
        for i in 0..a.len() {
            for j in 0..b.len() {
                let (x, y) = (&a.data[i * a.stride..][..a.stride], &b.data[j * b.stride..][..b.stride]);
                let mut acc = [0.0f32; LANES];
                for (cx, cy) in x.chunks_exact(LANES).zip(y.chunks_exact(LANES)) {
                    for l in 0..LANES {
                        acc[l] += cx[l] * cy[l];
                    }
                }
                let dot: f32 = acc.iter().sum();
                let d = (a.norms[i] + b.norms[j] - 2.0 * dot).max(0.0);
                for_a[i].offer(j, d);
                for_b[j].offer(i, d);
            }
        }
        (for_a, for_b)
    }

    /// The blocked kernel finds the same nearest, second-nearest distance and index, bit
    /// for bit, as the sequential search, ties included: descriptors on a coarse grid with
    /// repeated rows make many distances equal.
    #[test]
    fn blocked_nearest_search_is_the_sequential_one_bit_for_bit() {
        let mut rng = Rng::new(11);
        for (na, nb, dim, grid) in [(37, 53, 64, 0.0), (40, 300, 64, 4.0), (7, 270, 128, 0.0), (64, 30, 128, 0.0), (5, 1, 12, 0.0), (1, 9, 7, 0.0), (29, 41, 64, 4.0), (16, 8, 64, 2.0), (3, 17, 16, 1.0)] {
            let mut random = |n: usize| -> Vec<Vec<f32>> {
                (0..n)
                    .map(|_| (0..dim).map(|_| if grid > 0.0 { (rng.unit() * grid).floor() as f32 / grid as f32 } else { rng.unit() as f32 - 0.5 }).collect())
                    .collect()
            };
            let (mut a, mut b) = (random(na), random(nb));
            if na > 3 && nb > 3 {
                a[na - 1] = a[0].clone();
                b[nb - 1] = b[1].clone();
                b[2] = a[1].clone();
                // A tie for a[1] with b[2], in the last block (another chunk where b has over 256 rows).
                b[nb - 2] = a[1].clone();
            }
            let (ma, mb) = (DescriptorMatrix::new(&a, dim), DescriptorMatrix::new(&b, dim));
            let (want_a, want_b) = nearest_both_sequential(&ma, &mb);
            // The dispatched kernel (AVX2 where the CPU has it) and the portable one.
            for (kernel, name) in [(simd::nearest_blocks as BlockKernel, "dispatched"), (|a, an, bt, bn, s, fa, fb| simd::nearest_blocks_generic(a, an, bt, bn, s, fa, fb), "portable")] {
                let (got_a, got_b) = nearest_both_with(&ma, &mb, kernel);
                for (side, got, want) in [("a", &got_a, &want_a), ("b", &got_b, &want_b)] {
                    assert_eq!(got.len(), want.len());
                    for (r, (g, w)) in got.iter().zip(want).enumerate() {
                        assert_eq!((g.index, g.d1.to_bits(), g.d2.to_bits()), (w.index, w.d1.to_bits(), w.d2.to_bits()), "{name}, {na}x{nb}, {dim}-d, grid {grid}: {side} row {r}: {g:?} against {w:?}");
                    }
                }
            }
        }
    }

    /// The one-pass matcher finds what comparing every pair of descriptors directly finds.
    #[test]
    fn matching_agrees_with_direct_distances() {
        let mut rng = Rng::new(5);
        let mut random = |n: usize, dim: usize| -> Vec<Vec<f32>> { (0..n).map(|_| (0..dim).map(|_| rng.unit() as f32).collect()).collect() };
        for (na, nb, dim) in [(37, 53, 64), (64, 30, 128), (5, 1, 12), (1, 9, 7)] {
            let (a, b) = (random(na, dim), random(nb, dim));
            let dist = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| ((p - q) * (p - q)) as f64).sum::<f64>().sqrt();
            let nearest = |x: &[f32], set: &[Vec<f32>]| (0..set.len()).min_by(|&i, &j| dist(x, &set[i]).total_cmp(&dist(x, &set[j]))).unwrap();
            let expected: Vec<(usize, usize)> = (0..na).filter_map(|i| {
                let j = nearest(&a[i], &b);
                (nearest(&b[j], &a) == i).then_some((i, j))
            }).collect();
            let mut got: Vec<(usize, usize)> = match_descriptors(&a, &b, 0, None).iter().map(|m| (m.a, m.b)).collect();
            got.sort();
            assert_eq!(got, expected, "{na}x{nb}, {dim}-d");
            for m in match_descriptors(&a, &b, 0, None) {
                assert!((m.distance as f64 - dist(&a[m.a], &b[m.b])).abs() < 1e-4);
            }
        }
    }
}
