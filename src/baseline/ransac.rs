//! The essential matrix in RANSAC and the pose recovered from it, with OpenCV's semantics
//! (`findEssentialMat(..., RANSAC, prob, threshold)` then `recoverPose`):
//!
//! - points are normalised with K, and the pixel threshold is divided by the mean focal;
//! - a point is an inlier when its squared Sampson error is at most threshold^2;
//! - the iteration count adapts to the best inlier share (confidence `prob`), at most 1000;
//! - the random generator is OpenCV's multiply-with-carry with its fixed seed, so a run is
//!   reproducible;
//! - the best model is not refitted on its inliers (an optional refinement does that);
//! - `recover_pose` scores the four decompositions of E by the triangulated inliers in
//!   front of both cameras and closer than 50 units.

use super::five_point::five_point;
use super::linalg::{smallest_eigenvector, svd3};
use glam::{DMat3, DVec3};

/// OpenCV's `cv::RNG`: state = low32 * 4164903690 + high32, seeded with all ones.
pub struct CvRng(u64);

impl Default for CvRng {
    fn default() -> CvRng {
        CvRng(u64::MAX)
    }
}

impl CvRng {
    pub fn next_u32(&mut self) -> u32 {
        self.0 = (self.0 & 0xffff_ffff).wrapping_mul(4164903690).wrapping_add(self.0 >> 32);
        self.0 as u32
    }

    /// Uniform in [a, b).
    pub fn uniform(&mut self, a: usize, b: usize) -> usize {
        a + (self.next_u32() as usize) % (b - a)
    }
}

#[derive(Debug, Clone, Copy)]
pub struct RansacConfig {
    /// Confidence that the best sample is all inliers.
    pub prob: f64,
    /// Inlier threshold on normalised coordinates (OpenCV: pixels / mean focal).
    pub threshold: f64,
    pub max_iterations: usize,
    /// Refit E on the inliers (least squares on the Sampson error) after RANSAC.
    pub refine: bool,
}

impl RansacConfig {
    /// OpenCV's defaults for a threshold in pixels and a focal length in pixels.
    pub fn opencv(threshold_px: f64, focal: f64) -> RansacConfig {
        RansacConfig { prob: 0.999, threshold: threshold_px / focal, max_iterations: 1000, refine: false }
    }
}

/// The squared Sampson error of a correspondence under E (x2^T E x1 = 0).
pub fn sampson_sq(e: &DMat3, x1: DVec3, x2: DVec3) -> f64 {
    let ex1 = *e * x1;
    let etx2 = e.transpose() * x2;
    let d = x2.dot(ex1);
    d * d / (ex1.x * ex1.x + ex1.y * ex1.y + etx2.x * etx2.x + etx2.y * etx2.y)
}

fn update_iterations(prob: f64, outlier_share: f64, model_points: i32, max: usize) -> usize {
    let num = (1.0 - prob).max(f64::MIN_POSITIVE).ln();
    let denom = 1.0 - (1.0 - outlier_share).powi(model_points);
    if denom < f64::MIN_POSITIVE {
        return 0;
    }
    let denom = denom.ln();
    if denom >= 0.0 || -num >= max as f64 * -denom {
        max
    } else {
        (num / denom).round() as usize
    }
}

/// The outcome of a robust estimate.
#[derive(Debug, Clone)]
pub struct EssentialFit {
    pub e: DMat3,
    pub inliers: Vec<bool>,
    pub iterations: usize,
}

fn count_inliers(e: &DMat3, x1: &[DVec3], x2: &[DVec3], thr_sq: f64) -> (usize, Vec<bool>) {
    let mask: Vec<bool> = x1.iter().zip(x2).map(|(a, b)| sampson_sq(e, *a, *b) <= thr_sq).collect();
    (mask.iter().filter(|m| **m).count(), mask)
}

/// The essential matrix of normalised correspondences (z = 1) by 5-point RANSAC. None when
/// there are fewer than 5 points or no sample gives a model.
pub fn find_essential(x1: &[DVec3], x2: &[DVec3], cfg: &RansacConfig) -> Option<EssentialFit> {
    let n = x1.len();
    if n < 5 || x2.len() != n {
        return None;
    }
    let thr_sq = cfg.threshold * cfg.threshold;
    let mut rng = CvRng::default();
    let mut best: Option<(usize, DMat3, Vec<bool>)> = None;
    let mut iterations = cfg.max_iterations;
    let mut iter = 0;
    while iter < iterations {
        iter += 1;
        // Five distinct indices (OpenCV redraws a repeated index).
        let mut idx = [0usize; 5];
        let mut k = 0;
        while k < 5 {
            let i = rng.uniform(0, n);
            if !idx[..k].contains(&i) {
                idx[k] = i;
                k += 1;
            }
        }
        let s1 = idx.map(|i| x1[i]);
        let s2 = idx.map(|i| x2[i]);
        for e in five_point(&s1, &s2) {
            let (count, mask) = count_inliers(&e, x1, x2, thr_sq);
            if best.as_ref().is_none_or(|b| count > b.0) {
                iterations = update_iterations(cfg.prob, (n - count) as f64 / n as f64, 5, iterations);
                best = Some((count, e, mask));
            }
        }
    }
    let (_, mut e, mut inliers) = best?;
    if cfg.refine {
        let (r0, t0, _) = recover_pose(&e, x1, x2, &inliers, 50.0);
        if let Some(r) = refine(r0, t0, x1, x2, &inliers) {
            let (count_r, mask_r) = count_inliers(&r, x1, x2, thr_sq);
            if count_r >= inliers.iter().filter(|m| **m).count() {
                e = r;
                inliers = mask_r;
            }
        }
    }
    Some(EssentialFit { e, inliers, iterations: iter })
}

/// Gauss-Newton on the Sampson errors of the inliers over E = [t]x R (5 degrees of
/// freedom: a rotation update and t on the sphere).
pub fn refine(r0: DMat3, t0: DVec3, x1: &[DVec3], x2: &[DVec3], inliers: &[bool]) -> Option<DMat3> {
    let pts: Vec<(DVec3, DVec3)> = x1.iter().zip(x2).zip(inliers).filter(|(_, m)| **m).map(|((a, b), _)| (*a, *b)).collect();
    if pts.len() < 6 || t0.length() == 0.0 {
        return None;
    }
    let (mut r, mut t) = (r0, t0.normalize());
    let residuals = |r: DMat3, t: DVec3| -> Vec<f64> {
        let e = super::five_point::essential_from_pose(r, t);
        pts.iter().map(|(a, b)| sampson_residual(&e, *a, *b)).collect()
    };
    let cost = |r: DMat3, t: DVec3| -> f64 { residuals(r, t).iter().map(|v| v * v).sum() };
    let mut current = cost(r, t);
    let mut lambda = 1e-3;
    for _ in 0..20 {
        let res = residuals(r, t);
        // Numeric Jacobian over (rotation vector, two tangent directions of t).
        let (b1, b2) = t.any_orthonormal_pair();
        let h = 1e-7;
        let apply = |d: &[f64; 5]| -> (DMat3, DVec3) {
            let w = DVec3::new(d[0], d[1], d[2]);
            let dr = if w.length() > 0.0 { DMat3::from_axis_angle(w.normalize(), w.length()) } else { DMat3::IDENTITY };
            (dr * r, (t + b1 * d[3] + b2 * d[4]).normalize())
        };
        let mut jac = vec![[0.0f64; 5]; res.len()];
        for k in 0..5 {
            let mut d = [0.0; 5];
            d[k] = h;
            let (rk, tk) = apply(&d);
            for (i, v) in residuals(rk, tk).into_iter().enumerate() {
                jac[i][k] = (v - res[i]) / h;
            }
        }
        let mut jtj = [0.0f64; 25];
        let mut jtr = [0.0f64; 5];
        for (row, ri) in jac.iter().zip(&res) {
            for a in 0..5 {
                jtr[a] += row[a] * ri;
                for b in 0..5 {
                    jtj[a * 5 + b] += row[a] * row[b];
                }
            }
        }
        let mut improved = false;
        for _ in 0..8 {
            let mut aug = [0.0f64; 30];
            for a in 0..5 {
                for b in 0..5 {
                    aug[a * 6 + b] = jtj[a * 5 + b] + if a == b { lambda * (1.0 + jtj[a * 5 + a]) } else { 0.0 };
                }
                aug[a * 6 + 5] = -jtr[a];
            }
            if !super::linalg::gauss_jordan(&mut aug, 5, 6) {
                lambda *= 10.0;
                continue;
            }
            let d = [aug[5], aug[11], aug[17], aug[23], aug[29]];
            let (rn, tn) = apply(&d);
            let c = cost(rn, tn);
            if c < current {
                (r, t, current) = (rn, tn, c);
                lambda = (lambda * 0.3).max(1e-9);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    Some(super::five_point::essential_from_pose(r, t))
}

/// The signed Sampson residual (its square is `sampson_sq`), smooth for least squares.
fn sampson_residual(e: &DMat3, x1: DVec3, x2: DVec3) -> f64 {
    let ex1 = *e * x1;
    let etx2 = e.transpose() * x2;
    x2.dot(ex1) / (ex1.x * ex1.x + ex1.y * ex1.y + etx2.x * etx2.x + etx2.y * etx2.y).sqrt()
}

/// The four (R, t) of an essential matrix, as OpenCV's decomposeEssentialMat orders them:
/// (R1, t), (R2, t), (R1, -t), (R2, -t), t a unit vector.
pub fn pose_candidates(e: &DMat3) -> [(DMat3, DVec3); 4] {
    let (mut u, _, mut v) = svd3(*e);
    if u.determinant() < 0.0 {
        u = -u;
    }
    if v.determinant() < 0.0 {
        v = -v;
    }
    let w = DMat3::from_cols(DVec3::new(0.0, -1.0, 0.0), DVec3::new(1.0, 0.0, 0.0), DVec3::Z);
    let r1 = u * w * v.transpose();
    let r2 = u * w.transpose() * v.transpose();
    let t = u.z_axis;
    [(r1, t), (r2, t), (r1, -t), (r2, -t)]
}

/// Linear (DLT) triangulation of one correspondence for cameras [I|0] and [R|t]: the
/// homogeneous point.
fn triangulate(r: &DMat3, t: DVec3, x1: DVec3, x2: DVec3) -> [f64; 4] {
    let p2 = [
        [r.x_axis.x, r.y_axis.x, r.z_axis.x, t.x],
        [r.x_axis.y, r.y_axis.y, r.z_axis.y, t.y],
        [r.x_axis.z, r.y_axis.z, r.z_axis.z, t.z],
    ];
    let p1 = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]];
    let rows = [
        (0..4).map(|k| x1.x * p1[2][k] - p1[0][k]).collect::<Vec<f64>>(),
        (0..4).map(|k| x1.y * p1[2][k] - p1[1][k]).collect(),
        (0..4).map(|k| x2.x * p2[2][k] - p2[0][k]).collect(),
        (0..4).map(|k| x2.y * p2[2][k] - p2[1][k]).collect(),
    ];
    let mut ata = [0.0f64; 16];
    for row in &rows {
        for a in 0..4 {
            for b in 0..4 {
                ata[a * 4 + b] += row[a] * row[b];
            }
        }
    }
    let v = smallest_eigenvector(&ata, 4);
    [v[0], v[1], v[2], v[3]]
}

/// The relative pose (R, unit t) of the four decompositions with the most inliers in front
/// of both cameras and closer than `distance`, and that count.
pub fn recover_pose(e: &DMat3, x1: &[DVec3], x2: &[DVec3], inliers: &[bool], distance: f64) -> (DMat3, DVec3, usize) {
    let mut best = (DMat3::IDENTITY, DVec3::ZERO, 0usize);
    for (r, t) in pose_candidates(e) {
        let good = x1
            .iter()
            .zip(x2)
            .zip(inliers)
            .filter(|(_, m)| **m)
            .filter(|((a, b), _)| {
                let q = triangulate(&r, t, **a, **b);
                if q[2] * q[3] <= 0.0 {
                    return false;
                }
                let p = DVec3::new(q[0] / q[3], q[1] / q[3], q[2] / q[3]);
                let p2 = r * p + t;
                p.z < distance && p2.z > 0.0 && p2.z < distance
            })
            .count();
        if good > best.2 {
            best = (r, t, good);
        }
    }
    best
}
