//! The small dense linear algebra the two-view geometry needs, in f64: Householder null
//! spaces, Gauss-Jordan elimination, a 3x3 SVD by one-sided Jacobi, the smallest
//! eigenvector of a small symmetric matrix, and the real roots of a polynomial.

use glam::{DMat3, DVec3};

/// An orthonormal basis of the null space of the `rows` x `cols` matrix `a` (row-major),
/// rows < cols: the last cols - rows columns of the full Q of a Householder QR of a^T.
pub fn null_space(a: &[f64], rows: usize, cols: usize) -> Vec<Vec<f64>> {
    // m = a^T, cols x rows, column-major as a Vec of columns.
    let mut m: Vec<Vec<f64>> = (0..rows).map(|r| a[r * cols..(r + 1) * cols].to_vec()).collect();
    let mut reflectors: Vec<Vec<f64>> = Vec::new();
    for k in 0..rows {
        let x: Vec<f64> = m[k][k..].to_vec();
        let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut v = x;
        let alpha = if v[0] >= 0.0 { -norm } else { norm };
        v[0] -= alpha;
        let vn = v.iter().map(|t| t * t).sum::<f64>().sqrt();
        if vn > 0.0 {
            v.iter_mut().for_each(|t| *t /= vn);
        }
        for col in m.iter_mut().skip(k) {
            let d: f64 = v.iter().zip(&col[k..]).map(|(a, b)| a * b).sum();
            for (i, vi) in v.iter().enumerate() {
                col[k + i] -= 2.0 * d * vi;
            }
        }
        reflectors.push(v);
    }
    // Q e_j for the trailing unit vectors: apply the reflectors in reverse.
    (rows..cols)
        .map(|j| {
            let mut e = vec![0.0; cols];
            e[j] = 1.0;
            for (k, v) in reflectors.iter().enumerate().rev() {
                let d: f64 = v.iter().zip(&e[k..]).map(|(a, b)| a * b).sum();
                for (i, vi) in v.iter().enumerate() {
                    e[k + i] -= 2.0 * d * vi;
                }
            }
            e
        })
        .collect()
}

/// Reduces the first `rows` columns of `a` (rows x cols, row-major) to the identity by
/// Gauss-Jordan elimination with partial pivoting. False when they are singular.
pub fn gauss_jordan(a: &mut [f64], rows: usize, cols: usize) -> bool {
    for c in 0..rows {
        let p = (c..rows).max_by(|&i, &j| a[i * cols + c].abs().total_cmp(&a[j * cols + c].abs())).expect("rows");
        if a[p * cols + c].abs() < 1e-300 {
            return false;
        }
        if p != c {
            for k in 0..cols {
                a.swap(p * cols + k, c * cols + k);
            }
        }
        let inv = 1.0 / a[c * cols + c];
        for k in 0..cols {
            a[c * cols + k] *= inv;
        }
        for r in 0..rows {
            if r != c {
                let f = a[r * cols + c];
                if f != 0.0 {
                    for k in 0..cols {
                        a[r * cols + k] -= f * a[c * cols + k];
                    }
                }
            }
        }
    }
    true
}

/// A = U diag(s) V^T with s descending, U and V rotations or reflections (callers fix signs).
pub fn svd3(a: DMat3) -> (DMat3, DVec3, DMat3) {
    let mut u = [a.x_axis, a.y_axis, a.z_axis];
    let mut v = [DVec3::X, DVec3::Y, DVec3::Z];
    for _sweep in 0..60 {
        let mut off = 0.0f64;
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            let (alpha, beta, gamma) = (u[i].length_squared(), u[j].length_squared(), u[i].dot(u[j]));
            off = off.max(gamma.abs() / (alpha * beta).sqrt().max(1e-300));
            if gamma.abs() < 1e-300 {
                continue;
            }
            let zeta = (beta - alpha) / (2.0 * gamma);
            let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
            let t = if zeta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (1.0 + t * t).sqrt();
            let s = c * t;
            let (ui, uj) = (u[i], u[j]);
            u[i] = ui * c - uj * s;
            u[j] = ui * s + uj * c;
            let (vi, vj) = (v[i], v[j]);
            v[i] = vi * c - vj * s;
            v[j] = vi * s + vj * c;
        }
        if off < 1e-15 {
            break;
        }
    }
    let mut order = [0usize, 1, 2];
    let norms = [u[0].length(), u[1].length(), u[2].length()];
    order.sort_by(|&a, &b| norms[b].total_cmp(&norms[a]));
    let s = DVec3::new(norms[order[0]], norms[order[1]], norms[order[2]]);
    let mut cols_u = [DVec3::ZERO; 3];
    let mut cols_v = [DVec3::ZERO; 3];
    for (k, &o) in order.iter().enumerate() {
        cols_v[k] = v[o];
        cols_u[k] = if norms[o] > 1e-300 { u[o] / norms[o] } else { DVec3::ZERO };
    }
    // A rank-deficient A leaves U's last columns undefined: complete an orthonormal basis.
    if s.z <= 1e-14 * s.x.max(1e-300) {
        if s.y <= 1e-14 * s.x.max(1e-300) {
            cols_u[1] = cols_u[0].any_orthonormal_vector();
        }
        cols_u[2] = cols_u[0].cross(cols_u[1]).normalize();
        // The null direction is only known to about sqrt(eps) from the vanishing column;
        // the other two are accurate, so take their cross product (same side as before).
        let v3 = cols_v[0].cross(cols_v[1]).normalize();
        cols_v[2] = if v3.dot(cols_v[2]) < 0.0 { -v3 } else { v3 };
    }
    (DMat3::from_cols(cols_u[0], cols_u[1], cols_u[2]), s, DMat3::from_cols(cols_v[0], cols_v[1], cols_v[2]))
}

/// The unit eigenvector of the smallest eigenvalue of a symmetric n x n matrix (Jacobi).
pub fn smallest_eigenvector(a: &[f64], n: usize) -> Vec<f64> {
    let mut m = a.to_vec();
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _ in 0..100 {
        let off: f64 = (0..n).flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j))).map(|(i, j)| m[i * n + j].powi(2)).sum();
        let diag: f64 = (0..n).map(|i| m[i * n + i].powi(2)).sum();
        if off <= 1e-30 * diag.max(1e-300) {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = m[p * n + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (m[q * n + q] - m[p * n + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (mkp, mkq) = (m[k * n + p], m[k * n + q]);
                    m[k * n + p] = c * mkp - s * mkq;
                    m[k * n + q] = s * mkp + c * mkq;
                }
                for k in 0..n {
                    let (mpk, mqk) = (m[p * n + k], m[q * n + k]);
                    m[p * n + k] = c * mpk - s * mqk;
                    m[q * n + k] = s * mpk + c * mqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let i = (0..n).min_by(|&a, &b| m[a * n + a].total_cmp(&m[b * n + b])).expect("n > 0");
    (0..n).map(|k| v[k * n + i]).collect()
}

/// Evaluates a polynomial given by ascending coefficients.
pub fn poly_eval(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &a| acc * x + a)
}

fn derivative(c: &[f64]) -> Vec<f64> {
    c.iter().enumerate().skip(1).map(|(i, &a)| a * i as f64).collect()
}

/// The real roots of a polynomial (ascending coefficients), sorted: the roots of the
/// derivative split the line into monotonic pieces, each bisected where it changes sign
/// and polished by Newton steps.
pub fn real_roots(c: &[f64]) -> Vec<f64> {
    let mut c = c.to_vec();
    let scale = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    while c.len() > 1 && c.last().is_some_and(|v| v.abs() <= 1e-14 * scale) {
        c.pop();
    }
    if c.len() <= 1 {
        return Vec::new();
    }
    if c.len() == 2 {
        return vec![-c[0] / c[1]];
    }
    let lead = *c.last().expect("len > 1");
    let bound = 1.0 + c[..c.len() - 1].iter().fold(0.0f64, |m, v| m.max((v / lead).abs()));
    let mut points = vec![-bound];
    points.extend(real_roots(&derivative(&c)).into_iter().filter(|r| r.abs() < bound));
    points.push(bound);
    let mut roots = Vec::new();
    for w in points.windows(2) {
        let (mut lo, mut hi) = (w[0], w[1]);
        let (flo, fhi) = (poly_eval(&c, lo), poly_eval(&c, hi));
        if flo == 0.0 {
            roots.push(lo);
            continue;
        }
        if flo.signum() == fhi.signum() {
            continue;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            let fm = poly_eval(&c, mid);
            if fm == 0.0 {
                lo = mid;
                hi = mid;
                break;
            }
            if fm.signum() == flo.signum() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let mut x = 0.5 * (lo + hi);
        let d = derivative(&c);
        for _ in 0..3 {
            let dx = poly_eval(&c, x) / poly_eval(&d, x);
            if dx.is_finite() && (x - dx) >= w[0] && (x - dx) <= w[1] {
                x -= dx;
            }
        }
        roots.push(x);
    }
    if poly_eval(&c, *points.last().expect("bound")) == 0.0 {
        roots.push(bound);
    }
    roots.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * (1.0 + b.abs()));
    roots
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_of_a_known_polynomial() {
        // (x - 1)(x + 2)(x - 0.5)(x^2 + 1) = real roots -2, 0.5, 1.
        let mut c = vec![1.0];
        for f in [[-1.0, 1.0], [2.0, 1.0], [-0.5, 1.0]] {
            let mut n = vec![0.0; c.len() + 1];
            for (i, a) in c.iter().enumerate() {
                n[i] += a * f[0];
                n[i + 1] += a * f[1];
            }
            c = n;
        }
        let mut n = vec![0.0; c.len() + 2];
        for (i, a) in c.iter().enumerate() {
            n[i] += a;
            n[i + 2] += a;
        }
        let r = real_roots(&n);
        assert_eq!(r.len(), 3, "{r:?}");
        for (got, want) in r.iter().zip([-2.0, 0.5, 1.0]) {
            assert!((got - want).abs() < 1e-12, "{r:?}");
        }
    }

    #[test]
    fn svd_reconstructs() {
        let a = DMat3::from_cols_array(&[0.3, -1.2, 2.0, 0.7, 0.1, -0.4, 1.5, 0.9, 0.2]);
        let (u, s, v) = svd3(a);
        let back = u * DMat3::from_diagonal(s) * v.transpose();
        assert!((back - a).to_cols_array().iter().all(|d| d.abs() < 1e-12));
        assert!(s.x >= s.y && s.y >= s.z);
    }

    #[test]
    fn null_space_is_orthogonal_to_rows() {
        let a: Vec<f64> = (0..15).map(|i| ((i * 7 % 11) as f64 - 5.0) / 3.0).collect();
        let ns = null_space(&a, 3, 5);
        assert_eq!(ns.len(), 2);
        for v in &ns {
            for r in 0..3 {
                let d: f64 = (0..5).map(|k| a[r * 5 + k] * v[k]).sum();
                assert!(d.abs() < 1e-12);
            }
        }
    }
}
