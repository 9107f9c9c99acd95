//! The classical baseline the paper compares against: keypoints (SURF or SIFT), brute-force
//! matching with cross-check, the 5-point essential matrix in RANSAC and the pose recovered
//! from it, on the paper's two scenarios (`small`: the network's 224 centre crop of the
//! 256-short-side frame; `full`: the frame as stored). The translation comes up to scale.

pub mod evaluate;
pub mod five_point;
pub mod linalg;
pub mod ransac;
pub mod sift;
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

fn l2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt()
}

/// The nearest and second-nearest descriptor of `b` for each of `a`: (index, d1, d2).
fn nearest(a: &[Vec<f32>], b: &[Vec<f32>]) -> Vec<(usize, f32, f32)> {
    a.iter()
        .map(|d| {
            let (mut best, mut d1, mut d2) = (0, f32::INFINITY, f32::INFINITY);
            for (j, e) in b.iter().enumerate() {
                let dist = l2(d, e);
                if dist < d1 {
                    (best, d2, d1) = (j, d1, dist);
                } else if dist < d2 {
                    d2 = dist;
                }
            }
            (best, d1, d2)
        })
        .collect()
}

/// Brute-force L2 matching with cross-check (a's nearest in b has a as its nearest in a),
/// optionally Lowe's ratio test, the `keep` best by distance (0: all).
pub fn match_descriptors(a: &[Vec<f32>], b: &[Vec<f32>], keep: usize, ratio: Option<f32>) -> Vec<Match> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let ab = nearest(a, b);
    let ba = nearest(b, a);
    let mut out: Vec<Match> = ab
        .iter()
        .enumerate()
        .filter(|(i, (j, _, _))| ba[*j].0 == *i)
        .filter(|(_, (_, d1, d2))| ratio.is_none_or(|r| *d1 < r * *d2))
        .map(|(i, &(j, d, _))| Match { a: i, b: j, distance: d })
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

/// The relative pose of two views from their features and intrinsics.
pub fn estimate(fa: &Features, ka: &Intrinsics, fb: &Features, kb: &Intrinsics, cfg: &BaselineConfig) -> Result<Estimate, Failure> {
    let matches = match_descriptors(&fa.descriptors, &fb.descriptors, cfg.keep_matches, cfg.ratio);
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
