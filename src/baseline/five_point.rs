//! The 5-point essential matrix solver (Nister 2004, in Stewenius' formulation of the
//! constraints). With x2^T E x1 = 0 for five normalised correspondences, E lies in a 4-d
//! null space: E = x X + y Y + z Z + W. The cubic constraints det(E) = 0 and
//! 2 E E^T E - tr(E E^T) E = 0 give 10 equations in the 20 monomials of degree <= 3;
//! Gauss-Jordan elimination and three differences leave a 3x3 matrix B(z) whose
//! determinant is a degree-10 polynomial in z. Each real root gives x and y from B(z)'s
//! null vector, and one essential matrix.

use super::linalg::{gauss_jordan, null_space, real_roots};
use glam::{DMat3, DVec3};

/// A polynomial of degree <= 3 in (x, y, z): coefficient [a][b][c] of x^a y^b z^c.
#[derive(Clone, Copy)]
struct P3([[[f64; 4]; 4]; 4]);

impl P3 {
    fn zero() -> P3 {
        P3([[[0.0; 4]; 4]; 4])
    }

    /// x*cx + y*cy + z*cz + c1.
    fn linear(cx: f64, cy: f64, cz: f64, c1: f64) -> P3 {
        let mut p = P3::zero();
        p.0[1][0][0] = cx;
        p.0[0][1][0] = cy;
        p.0[0][0][1] = cz;
        p.0[0][0][0] = c1;
        p
    }

    fn add(&self, o: &P3, s: f64) -> P3 {
        let mut r = *self;
        for &(a, b, c) in &LEX {
            r.0[a][b][c] += s * o.0[a][b][c];
        }
        r
    }

    /// The product, truncated to degree 3 (every product here stays within it).
    fn mul(&self, o: &P3) -> P3 {
        let mut r = P3::zero();
        for &(a, b, c) in &LEX {
            let v = self.0[a][b][c];
            if v == 0.0 {
                continue;
            }
            for &(d, e, f) in LEX.iter().filter(|(d, e, f)| a + b + c + d + e + f <= 3) {
                r.0[a + d][b + e][c + f] += v * o.0[d][e][f];
            }
        }
        r
    }

    fn eval(&self, x: f64, y: f64, z: f64) -> f64 {
        let (px, py, pz) = (powers(x), powers(y), powers(z));
        LEX.iter().map(|&(a, b, c)| self.0[a][b][c] * px[a] * py[b] * pz[c]).sum()
    }

    /// The gradient in (x, y, z).
    fn grad(&self, x: f64, y: f64, z: f64) -> [f64; 3] {
        let mut g = [0.0; 3];
        let (px, py, pz) = (powers(x), powers(y), powers(z));
        let pw = |p: &[f64; 4], e: usize| if e == 0 { 0.0 } else { e as f64 * p[e - 1] };
        for &(a, b, c) in &LEX {
            let k = self.0[a][b][c];
            if k == 0.0 {
                continue;
            }
            g[0] += k * pw(&px, a) * py[b] * pz[c];
            g[1] += k * px[a] * pw(&py, b) * pz[c];
            g[2] += k * px[a] * py[b] * pw(&pz, c);
        }
        g
    }
}

/// v^0 .. v^3 as `powi` computes them (binary powering: v^3 = v * (v * v)), without the
/// library call a runtime exponent costs (a sixth of the small mode's RANSAC time).
#[inline(always)]
fn powers(v: f64) -> [f64; 4] {
    let square = v * v;
    [1.0, v, square, v * square]
}

/// The 20 monomials of degree <= 3 as (x, y, z) exponents, in Nister's order: the ten
/// eliminated first, then x z^2 .. 1.
const MONOMIALS: [(usize, usize, usize); 20] = [
    (3, 0, 0), (0, 3, 0), (2, 1, 0), (1, 2, 0), (2, 0, 1), (2, 0, 0), (0, 2, 1), (0, 2, 0), (1, 1, 1), (1, 1, 0),
    (1, 0, 2), (1, 0, 1), (1, 0, 0), (0, 1, 2), (0, 1, 1), (0, 1, 0), (0, 0, 3), (0, 0, 2), (0, 0, 1), (0, 0, 0),
];

/// The same monomials in lexicographic order of (a, b, c): how `P3` walks its
/// coefficients (the order its sums add their terms in).
const LEX: [(usize, usize, usize); 20] = lex_monomials();

const fn lex_monomials() -> [(usize, usize, usize); 20] {
    let mut out = [(0, 0, 0); 20];
    let (mut i, mut a) = (0, 0);
    while a < 4 {
        let mut b = 0;
        while b < 4 - a {
            let mut c = 0;
            while c < 4 - a - b {
                out[i] = (a, b, c);
                i += 1;
                c += 1;
            }
            b += 1;
        }
        a += 1;
    }
    out
}

fn pmul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut r = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            r[i + j] += x * y;
        }
    }
    r
}

fn padd(a: &[f64], b: &[f64], s: f64) -> Vec<f64> {
    let mut r = vec![0.0; a.len().max(b.len())];
    for (i, x) in a.iter().enumerate() {
        r[i] += x;
    }
    for (i, y) in b.iter().enumerate() {
        r[i] += s * y;
    }
    r
}

/// The essential matrices (up to scale, Frobenius-normalised) consistent with five
/// correspondences of normalised image points, x2^T E x1 = 0. Up to 10; none when the
/// configuration is degenerate.
pub fn five_point(x1: &[DVec3; 5], x2: &[DVec3; 5]) -> Vec<DMat3> {
    // Row i: coefficients of E's entries (row-major) in x2_i^T E x1_i.
    let mut q = [0.0f64; 45];
    for i in 0..5 {
        for r in 0..3 {
            for c in 0..3 {
                q[i * 9 + r * 3 + c] = x2[i][r] * x1[i][c];
            }
        }
    }
    let basis = null_space(&q, 5, 9);
    // E as a matrix of linear polynomials: E[r][c] = x X + y Y + z Z + W.
    let e: Vec<P3> = (0..9).map(|k| P3::linear(basis[0][k], basis[1][k], basis[2][k], basis[3][k])).collect();
    let at = |r: usize, c: usize| &e[r * 3 + c];
    let mut eqs: Vec<P3> = Vec::with_capacity(10);
    // det(E).
    let det = at(0, 0)
        .mul(&at(1, 1).mul(at(2, 2)).add(&at(1, 2).mul(at(2, 1)), -1.0))
        .add(&at(0, 1).mul(&at(1, 0).mul(at(2, 2)).add(&at(1, 2).mul(at(2, 0)), -1.0)), -1.0)
        .add(&at(0, 2).mul(&at(1, 0).mul(at(2, 1)).add(&at(1, 1).mul(at(2, 0)), -1.0)), 1.0);
    eqs.push(det);
    // E E^T, its trace, then 2 (E E^T) E - tr(E E^T) E.
    let mut eet = vec![P3::zero(); 9];
    for r in 0..3 {
        for c in 0..3 {
            let mut s = P3::zero();
            for k in 0..3 {
                s = s.add(&at(r, k).mul(at(c, k)), 1.0);
            }
            eet[r * 3 + c] = s;
        }
    }
    let trace = eet[0].add(&eet[4], 1.0).add(&eet[8], 1.0);
    for r in 0..3 {
        for c in 0..3 {
            let mut s = P3::zero();
            for k in 0..3 {
                s = s.add(&eet[r * 3 + k].mul(at(k, c)), 2.0);
            }
            eqs.push(s.add(&trace.mul(at(r, c)), -1.0));
        }
    }
    let mut m = [0.0f64; 200];
    for (i, p) in eqs.iter().enumerate() {
        for (j, &(a, b, c)) in MONOMIALS.iter().enumerate() {
            m[i * 20 + j] = p.0[a][b][c];
        }
    }
    if !gauss_jordan(&mut m, 10, 20) {
        return Vec::new();
    }
    // Row r reads: lead_r + x px(z) + y py(z) + p1(z) = 0 (ascending coefficients in z).
    let parts = |r: usize| -> [Vec<f64>; 3] {
        let g = |c: usize| m[r * 20 + c];
        [vec![g(12), g(11), g(10)], vec![g(15), g(14), g(13)], vec![g(19), g(18), g(17), g(16)]]
    };
    // (x^2 z row) - z (x^2 row), (y^2 z) - z (y^2), (xyz) - z (xy): the leads cancel.
    let z = [0.0, 1.0];
    let b: Vec<[Vec<f64>; 3]> = [(4, 5), (6, 7), (8, 9)]
        .iter()
        .map(|&(hi, lo)| {
            let (ph, pl) = (parts(hi), parts(lo));
            [0, 1, 2].map(|k| padd(&ph[k], &pmul(&z, &pl[k]), -1.0))
        })
        .collect();
    let minor = |r1: usize, r2: usize, c1: usize, c2: usize| padd(&pmul(&b[r1][c1], &b[r2][c2]), &pmul(&b[r1][c2], &b[r2][c1]), -1.0);
    let poly = padd(
        &padd(&pmul(&b[0][0], &minor(1, 2, 1, 2)), &pmul(&b[0][1], &minor(1, 2, 0, 2)), -1.0),
        &pmul(&b[0][2], &minor(1, 2, 0, 1)),
        1.0,
    );
    let eval = |p: &[f64], x: f64| super::linalg::poly_eval(p, x);
    let mut out = Vec::new();
    for zr in real_roots(&poly) {
        let rows: Vec<DVec3> = b.iter().map(|row| DVec3::new(eval(&row[0], zr), eval(&row[1], zr), eval(&row[2], zr))).collect();
        // (x, y, 1) is orthogonal to every row: the largest cross product of two rows.
        let v = [rows[0].cross(rows[1]), rows[0].cross(rows[2]), rows[1].cross(rows[2])]
            .into_iter()
            .max_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))
            .expect("three");
        if v.z.abs() < 1e-300 {
            continue;
        }
        let (xr, yr, zr) = polish(&eqs, v.x / v.z, v.y / v.z, zr);
        let ev: Vec<f64> = (0..9).map(|k| xr * basis[0][k] + yr * basis[1][k] + zr * basis[2][k] + basis[3][k]).collect();
        let n = ev.iter().map(|a| a * a).sum::<f64>().sqrt();
        if !(n > 0.0 && n.is_finite()) {
            continue;
        }
        // Row-major entries into glam's column-major matrix.
        out.push(DMat3::from_cols_array(&[ev[0], ev[3], ev[6], ev[1], ev[4], ev[7], ev[2], ev[5], ev[8]]) / n);
    }
    out
}

/// Gauss-Newton steps on the ten cubic constraints from a root found through the
/// elimination, which loses a few digits on ill-conditioned samples; kept only if the
/// residual shrinks.
fn polish(eqs: &[P3], mut x: f64, mut y: f64, mut z: f64) -> (f64, f64, f64) {
    let norm = |x: f64, y: f64, z: f64| eqs.iter().map(|p| p.eval(x, y, z).powi(2)).sum::<f64>();
    let mut current = norm(x, y, z);
    for _ in 0..4 {
        let mut jtj = [[0.0f64; 3]; 3];
        let mut jtr = [0.0f64; 3];
        for p in eqs {
            let (r, g) = (p.eval(x, y, z), p.grad(x, y, z));
            for i in 0..3 {
                jtr[i] += g[i] * r;
                for j in 0..3 {
                    jtj[i][j] += g[i] * g[j];
                }
            }
        }
        let mut aug = [0.0f64; 12];
        for i in 0..3 {
            aug[i * 4..i * 4 + 3].copy_from_slice(&jtj[i]);
            aug[i * 4 + 3] = -jtr[i];
        }
        if !gauss_jordan(&mut aug, 3, 4) {
            break;
        }
        let (nx, ny, nz) = (x + aug[3], y + aug[7], z + aug[11]);
        let n = norm(nx, ny, nz);
        if n.is_nan() || n >= current {
            break;
        }
        (x, y, z, current) = (nx, ny, nz, n);
    }
    (x, y, z)
}

/// The essential matrix of a relative pose x2 = R x1 + t: [t]x R.
pub fn essential_from_pose(r: DMat3, t: DVec3) -> DMat3 {
    let tx = DMat3::from_cols(DVec3::new(0.0, t.z, -t.y), DVec3::new(-t.z, 0.0, t.x), DVec3::new(t.y, -t.x, 0.0));
    tx * r
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The powers table is `powi`, bit for bit (so polishing finds the same roots as
    /// before), on values of every size and sign.
    #[test]
    fn powers_are_powi_bit_for_bit() {
        let mut rng = crate::rng::Rng::new(3);
        for k in 0..100_000 {
            let v = (rng.unit() - 0.5) * 10f64.powi(k % 40 - 20);
            for (e, p) in powers(v).iter().enumerate() {
                assert_eq!(p.to_bits(), v.powi(std::hint::black_box(e as i32)).to_bits(), "{v}^{e}");
            }
        }
        for v in [0.0, -0.0, f64::MIN_POSITIVE, 1e200, -1e-200] {
            for (e, p) in powers(v).iter().enumerate() {
                assert_eq!(p.to_bits(), v.powi(std::hint::black_box(e as i32)).to_bits(), "{v}^{e}");
            }
        }
    }
}
