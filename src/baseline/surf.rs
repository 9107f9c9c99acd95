//! SURF (Bay et al. 2008) with OpenCV's defaults: Hessian threshold 100, 4 octaves, 3
//! layers per octave (5 filter sizes each: 9, 15, 21, 27, 33 doubling per octave, sampled
//! every 1, 2, 4, 8 pixels), 64-d descriptor, not upright.
//!
//! - The determinant of the Hessian from box filters on an integral image, each box
//!   weighted by its area (OpenCV's normalisation, so the threshold reads on the 0-255
//!   scale): det = Dxx Dyy - 0.81 Dxy^2.
//! - Maxima over 3x3x3 neighbours in the middle layers, interpolated by a quadratic fit.
//! - Orientation: Haar responses (size 4s) at the samples within radius 6s, Gaussian
//!   weighted (sigma 2.5s), the longest summed vector in a sliding 60-degree window.
//! - Descriptor: a 20s square patch sampled along the orientation (OpenCV's way, which
//!   holds up under rotation better than axis-aligned Haar boxes at rotated points), its
//!   gradients Gaussian weighted (sigma 3.3s): sum dx, sum dy, sum |dx|, sum |dy| in 4x4
//!   cells, normalised to unit length.

use super::Keypoint;

pub struct SurfConfig {
    pub hessian_threshold: f32,
    pub octaves: usize,
    pub layers: usize,
}

impl Default for SurfConfig {
    fn default() -> SurfConfig {
        SurfConfig { hessian_threshold: 100.0, octaves: 4, layers: 3 }
    }
}

/// A summed-area table one pixel larger than the image: s[y][x] = sum of img[<y][<x].
pub struct Integral {
    w: usize,
    h: usize,
    s: Vec<f64>,
}

impl Integral {
    pub fn new(img: &[f32], w: usize, h: usize) -> Integral {
        let mut s = vec![0.0f64; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = 0.0;
            for x in 0..w {
                row += img[y * w + x] as f64;
                s[(y + 1) * (w + 1) + x + 1] = s[y * (w + 1) + x + 1] + row;
            }
        }
        Integral { w, h, s }
    }

    /// The sum over [x0, x1) x [y0, y1), clipped to the image.
    pub fn sum(&self, x0: i64, y0: i64, x1: i64, y1: i64) -> f64 {
        let cx = |v: i64| v.clamp(0, self.w as i64) as usize;
        let cy = |v: i64| v.clamp(0, self.h as i64) as usize;
        let (x0, x1, y0, y1) = (cx(x0), cx(x1), cy(y0), cy(y1));
        if x1 <= x0 || y1 <= y0 {
            return 0.0;
        }
        let at = |x: usize, y: usize| self.s[y * (self.w + 1) + x];
        at(x1, y1) - at(x0, y1) - at(x1, y0) + at(x0, y0)
    }

    /// Haar wavelet responses (dx, dy) of side `size` centred at (x, y).
    fn haar(&self, x: f64, y: f64, size: i64) -> (f64, f64) {
        let half = size / 2;
        let (x0, y0) = (x.round() as i64 - half, y.round() as i64 - half);
        let (x1, y1) = (x0 + size, y0 + size);
        let (xm, ym) = (x0 + half, y0 + half);
        let dx = self.sum(xm, y0, x1, y1) - self.sum(x0, y0, xm, y1);
        let dy = self.sum(x0, ym, x1, y1) - self.sum(x0, y0, x1, ym);
        (dx, dy)
    }
}

const DXX: [[i64; 5]; 3] = [[0, 2, 3, 7, 1], [3, 2, 6, 7, -2], [6, 2, 9, 7, 1]];
const DYY: [[i64; 5]; 3] = [[2, 0, 7, 3, 1], [2, 3, 7, 6, -2], [2, 6, 7, 9, 1]];
const DXY: [[i64; 5]; 4] = [[1, 1, 4, 4, 1], [5, 1, 8, 4, -1], [1, 5, 4, 8, -1], [5, 5, 8, 8, 1]];

/// A 9x9 box pattern scaled to `size`: (x0, y0, x1, y1, weight / area).
fn scaled(pattern: &[[i64; 5]], size: i64) -> Vec<(i64, i64, i64, i64, f64)> {
    let r = size as f64 / 9.0;
    pattern
        .iter()
        .map(|p| {
            let [x0, y0, x1, y1] = [p[0], p[1], p[2], p[3]].map(|v| (v as f64 * r).round() as i64);
            (x0, y0, x1, y1, p[4] as f64 / ((x1 - x0) * (y1 - y0)) as f64)
        })
        .collect()
}

struct Layer {
    det: Vec<f32>,
    trace_sign: Vec<i8>,
}

/// A box pattern scaled to `size` as offsets into an integral image of rows `stride` long:
/// each box's corners (x1, y1), (x0, y1), (x1, y0), (x0, y0) from the filter's top-left
/// corner, and its weight.
fn corner_offsets<const N: usize>(pattern: &[[i64; 5]; N], size: i64, stride: usize) -> [([usize; 4], f64); N] {
    let boxes = scaled(pattern, size);
    std::array::from_fn(|k| {
        let (x0, y0, x1, y1, weight) = boxes[k];
        let at = |x: i64, y: i64| y as usize * stride + x as usize;
        ([at(x1, y1), at(x0, y1), at(x1, y0), at(x0, y0)], weight)
    })
}

/// det and trace of the Hessian of one filter size on the sampling grid of `step`; entry
/// (i, j) is the filter whose top-left corner is at (j, i) * step, stored shifted by the
/// margin as OpenCV does, so (i, j) of every layer of an octave is the same point.
fn layer(int: &Integral, size: i64, step: i64, rows: usize, cols: usize) -> Layer {
    let margin = (size / 2) / step;
    let mut l = Layer { det: vec![0.0; rows * cols], trace_sign: vec![0; rows * cols] };
    let mut responses = HessianRows::new(int, size, step);
    for i in 0..responses.rows {
        let (a, b, c) = responses.row(i);
        let r = i + margin as usize;
        for j in 0..a.len() {
            let cc = j + margin as usize;
            if r < rows && cc < cols {
                l.det[r * cols + cc] = (a[j] * b[j] - 0.81 * c[j] * c[j]) as f32;
                l.trace_sign[r * cols + cc] = (a[j] + b[j]).signum() as i8;
            }
        }
    }
    l
}

/// The box-filter responses Dxx, Dyy, Dxy of one filter size, a row of samples at a time.
/// Every sample's filter lies inside the image (the grid stops at h - size and w - size),
/// so its boxes are read at fixed offsets from the sample's corner in the integral image,
/// without `Integral::sum`'s clamping. One box at a time over the row, so that at step 1
/// each box's four corners are four contiguous runs (vectorised); each sample still sums
/// its boxes in the pattern's order from 0.0, so the responses are the same bits as one
/// sample at a time.
struct HessianRows<'a> {
    int: &'a Integral,
    step: i64,
    rows: usize,
    boxes: [Vec<([usize; 4], f64)>; 3],
    totals: [Vec<f64>; 3],
}

impl<'a> HessianRows<'a> {
    fn new(int: &'a Integral, size: i64, step: i64) -> HessianRows<'a> {
        let stride = int.w + 1;
        let samples = |extent: usize| (1 + (extent as i64 - size) / step).max(0) as usize;
        let boxes = [corner_offsets(&DXX, size, stride).to_vec(), corner_offsets(&DYY, size, stride).to_vec(), corner_offsets(&DXY, size, stride).to_vec()];
        HessianRows { int, step, rows: samples(int.h), boxes, totals: std::array::from_fn(|_| vec![0.0; samples(int.w)]) }
    }

    /// Dxx, Dyy and Dxy of the samples of row `i`.
    fn row(&mut self, i: usize) -> (&[f64], &[f64], &[f64]) {
        let start = i * self.step as usize * (self.int.w + 1);
        for (total, boxes) in self.totals.iter_mut().zip(&self.boxes) {
            total.fill(0.0);
            for &(corners, weight) in boxes {
                super::simd::add_box_row(total, &self.int.s, start, self.step as usize, corners, weight);
            }
        }
        (&self.totals[0], &self.totals[1], &self.totals[2])
    }
}

/// Keypoints of a grey image (0-255, row-major).
// The extremum search indexes layers and rows by coordinates it also compares.
#[allow(clippy::needless_range_loop)]
pub fn detect(img: &[f32], w: usize, h: usize, cfg: &SurfConfig) -> Vec<Keypoint> {
    let int = Integral::new(img, w, h);
    let mut out = Vec::new();
    let per_octave = cfg.layers + 2;
    for octave in 0..cfg.octaves {
        let step = 1i64 << octave;
        let sizes: Vec<i64> = (0..per_octave).map(|l| (9 + 6 * l as i64) << octave).collect();
        if sizes[per_octave - 1] as usize >= w.min(h) {
            break;
        }
        let (rows, cols) = ((h as i64 / step) as usize, (w as i64 / step) as usize);
        let layers: Vec<Layer> = sizes.iter().map(|&s| layer(&int, s, step, rows, cols)).collect();
        for li in 1..=cfg.layers {
            let size = sizes[li];
            let margin = ((sizes[li + 1] / 2) / step + 1) as usize;
            let at = |l: usize, r: usize, c: usize| layers[l].det[r * cols + c] as f64;
            let threshold = cfg.hessian_threshold as f64;
            for r in margin..rows.saturating_sub(margin) {
                let row = &layers[li].det[r * cols..(r + 1) * cols];
                for c in margin..cols.saturating_sub(margin) {
                    let v = row[c] as f64;
                    if v <= threshold {
                        continue;
                    }
                    let is_max = (li - 1..=li + 1).all(|l| {
                        (r - 1..=r + 1).all(|rr| (c - 1..=c + 1).all(|cc| (l == li && rr == r && cc == c) || at(l, rr, cc) < v))
                    });
                    if !is_max {
                        continue;
                    }
                    // Quadratic interpolation in (x, y, scale).
                    let d = [
                        (at(li, r, c + 1) - at(li, r, c - 1)) / 2.0,
                        (at(li, r + 1, c) - at(li, r - 1, c)) / 2.0,
                        (at(li + 1, r, c) - at(li - 1, r, c)) / 2.0,
                    ];
                    let hxx = at(li, r, c + 1) + at(li, r, c - 1) - 2.0 * v;
                    let hyy = at(li, r + 1, c) + at(li, r - 1, c) - 2.0 * v;
                    let hss = at(li + 1, r, c) + at(li - 1, r, c) - 2.0 * v;
                    let hxy = (at(li, r + 1, c + 1) - at(li, r + 1, c - 1) - at(li, r - 1, c + 1) + at(li, r - 1, c - 1)) / 4.0;
                    let hxs = (at(li + 1, r, c + 1) - at(li + 1, r, c - 1) - at(li - 1, r, c + 1) + at(li - 1, r, c - 1)) / 4.0;
                    let hys = (at(li + 1, r + 1, c) - at(li + 1, r - 1, c) - at(li - 1, r + 1, c) + at(li - 1, r - 1, c)) / 4.0;
                    let mut aug = [hxx, hxy, hxs, -d[0], hxy, hyy, hys, -d[1], hxs, hys, hss, -d[2]];
                    if !super::linalg::gauss_jordan(&mut aug, 3, 4) {
                        continue;
                    }
                    let x = [aug[3], aug[7], aug[11]];
                    if x.iter().any(|v| v.abs() > 1.0) {
                        continue;
                    }
                    // The filter's top-left corner on the grid, then its centre.
                    let m = (size / 2) / step;
                    let y0 = step * (r as i64 - m);
                    let x0 = step * (c as i64 - m);
                    let cx = x0 as f64 + (size - 1) as f64 * 0.5 + x[0] * step as f64;
                    let cy = y0 as f64 + (size - 1) as f64 * 0.5 + x[1] * step as f64;
                    let ds = (size - sizes[li - 1]) as f64;
                    let filter = size as f64 + x[2] * ds;
                    out.push(Keypoint {
                        x: cx,
                        y: cy,
                        size: filter.round(),
                        angle: 0.0,
                        response: v,
                        octave,
                        laplacian: layers[li].trace_sign[r * cols + c],
                    });
                }
            }
        }
    }
    for k in out.iter_mut() {
        k.angle = orientation(&int, k);
    }
    out
}

fn gaussian(x: f64, y: f64, sigma: f64) -> f64 {
    (-(x * x + y * y) / (2.0 * sigma * sigma)).exp()
}

/// The dominant orientation (radians) of a keypoint.
fn orientation(int: &Integral, k: &Keypoint) -> f64 {
    let s = k.size * 1.2 / 9.0;
    let wav = 2 * (2.0 * s).round().max(1.0) as i64;
    let mut samples = Vec::new();
    for i in -6i64..=6 {
        for j in -6i64..=6 {
            if i * i + j * j < 36 {
                let (dx, dy) = int.haar(k.x + j as f64 * s, k.y + i as f64 * s, wav);
                let g = gaussian(i as f64, j as f64, 2.5);
                samples.push((dy.atan2(dx), dx * g, dy * g));
            }
        }
    }
    dominant_direction(&samples)
}

/// The angle of the largest summed response in a sliding window of 60 degrees, stepped by 5
/// degrees round the circle, over samples (angle in [-pi, pi], dx, dy).
///
/// Eight windows at a time: each window still sums its samples in their order (the same
/// bits as one window at a time), but the eight sums are independent, so they run side by
/// side instead of each add waiting on the one before (it was a tenth of a full-size
/// frame's SURF features).
fn dominant_direction(samples: &[(f64, f64, f64)]) -> f64 {
    const STEPS: usize = 72;
    const WINDOWS: usize = 8;
    const _: () = assert!(STEPS.is_multiple_of(WINDOWS), "every group of windows is whole");
    let window = std::f64::consts::PI / 3.0;
    let (mut best, mut best_angle) = (-1.0f64, 0.0f64);
    for first in (0..STEPS).step_by(WINDOWS) {
        let start: [f64; WINDOWS] = std::array::from_fn(|w| ((first + w) as f64 * 5.0).to_radians() - std::f64::consts::PI);
        let (mut sx, mut sy) = ([0.0f64; WINDOWS], [0.0f64; WINDOWS]);
        for &(a, dx, dy) in samples {
            for w in 0..WINDOWS {
                // a - start > -2 pi (a >= -pi, start <= 175 degrees): one turn brings it to
                // [0, 2 pi), as the loop of the one-window form did.
                let mut d = a - start[w];
                if d < 0.0 {
                    d += 2.0 * std::f64::consts::PI;
                }
                if d < window {
                    sx[w] += dx;
                    sy[w] += dy;
                }
            }
        }
        for w in 0..WINDOWS {
            let m = sx[w] * sx[w] + sy[w] * sy[w];
            if m > best {
                best = m;
                best_angle = sy[w].atan2(sx[w]);
            }
        }
    }
    best_angle
}

/// The grey level at a real position: bilinear below a 1.5-pixel footprint, else the mean
/// of the box of side `footprint` (the area average OpenCV's patch resize gives).
fn sample(img: &[f32], w: usize, h: usize, int: &Integral, x: f64, y: f64, footprint: f64) -> f64 {
    if footprint >= 1.5 {
        let r = (footprint / 2.0).round() as i64;
        let (cx, cy) = (x.round() as i64, y.round() as i64);
        let (x0, y0, x1, y1) = ((cx - r).max(0), (cy - r).max(0), (cx + r).min(w as i64), (cy + r).min(h as i64));
        let area = ((x1 - x0) * (y1 - y0)) as f64;
        return if area > 0.0 { int.sum(x0, y0, x1, y1) / area } else { 0.0 };
    }
    let (xc, yc) = (x.clamp(0.0, w as f64 - 1.001), y.clamp(0.0, h as f64 - 1.001));
    let (x0, y0) = (xc.floor() as usize, yc.floor() as usize);
    let (fx, fy) = (xc - x0 as f64, yc - y0 as f64);
    let p = |xx: usize, yy: usize| img[yy * w + xx] as f64;
    p(x0, y0) * (1.0 - fx) * (1.0 - fy) + p(x0 + 1, y0) * fx * (1.0 - fy) + p(x0, y0 + 1) * (1.0 - fx) * fy + p(x0 + 1, y0 + 1) * fx * fy
}

/// The 64-d descriptors of keypoints (in their order), as OpenCV computes them: a 21x21
/// patch sampled along the keypoint's orientation at spacing s, its 20x20 gradients
/// (2x2 differences) Gaussian weighted, summed in 4x4 cells of 5x5.
pub fn describe(img: &[f32], w: usize, h: usize, keypoints: &[Keypoint]) -> Vec<Vec<f32>> {
    const PATCH: usize = 21;
    let int = Integral::new(img, w, h);
    keypoints
        .iter()
        .map(|k| {
            let s = k.size * 1.2 / 9.0;
            let (ca, sa) = (k.angle.cos(), k.angle.sin());
            let mut patch = [[0.0f64; PATCH]; PATCH];
            for (iv, row) in patch.iter_mut().enumerate() {
                for (iu, px) in row.iter_mut().enumerate() {
                    let (u, v) = (iu as f64 - 10.0, iv as f64 - 10.0);
                    let x = k.x + s * (u * ca - v * sa);
                    let y = k.y + s * (u * sa + v * ca);
                    *px = sample(img, w, h, &int, x, y, s);
                }
            }
            let mut d = vec![0.0f64; 64];
            for iv in 0..20 {
                for iu in 0..20 {
                    let dx = patch[iv][iu + 1] - patch[iv][iu] + patch[iv + 1][iu + 1] - patch[iv + 1][iu];
                    let dy = patch[iv + 1][iu] - patch[iv][iu] + patch[iv + 1][iu + 1] - patch[iv][iu + 1];
                    let g = gaussian(iu as f64 - 9.5, iv as f64 - 9.5, 3.3);
                    let (dx, dy) = (dx * g, dy * g);
                    let cell = (iv / 5) * 4 + iu / 5;
                    d[cell * 4] += dx;
                    d[cell * 4 + 1] += dy;
                    d[cell * 4 + 2] += dx.abs();
                    d[cell * 4 + 3] += dy.abs();
                }
            }
            let n = d.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
            d.iter().map(|v| (v / n) as f32).collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `dominant_direction` as it was written first, one window at a time.
    fn dominant_direction_one_window_at_a_time(samples: &[(f64, f64, f64)]) -> f64 {
        let (mut best, mut best_angle) = (-1.0f64, 0.0f64);
        let window = std::f64::consts::PI / 3.0;
        for step in 0..72 {
            let start = (step as f64 * 5.0).to_radians() - std::f64::consts::PI;
            let (mut sx, mut sy) = (0.0, 0.0);
            for &(a, dx, dy) in samples {
                let mut d = a - start;
                while d < 0.0 {
                    d += 2.0 * std::f64::consts::PI;
                }
                if d < window {
                    sx += dx;
                    sy += dy;
                }
            }
            let m = sx * sx + sy * sy;
            if m > best {
                best = m;
                best_angle = sy.atan2(sx);
            }
        }
        best_angle
    }

    /// The eight-window search finds the one-window search's angle bit for bit: random
    /// responses, angles on the window edges and at +-pi, zero responses, ties.
    #[test]
    fn windows_side_by_side_give_the_same_direction_bit_for_bit() {
        let mut rng = crate::rng::Rng::new(3);
        let pi = std::f64::consts::PI;
        for case in 0..3000 {
            let n = [0, 1, 5, 109, 109, 40][case % 6];
            let samples: Vec<(f64, f64, f64)> = (0..n)
                .map(|i| {
                    let (dx, dy) = match case % 5 {
                        0 => (0.0, 0.0),
                        1 => (((rng.unit() * 4.0).floor() - 2.0), ((rng.unit() * 4.0).floor() - 2.0)),
                        _ => (rng.unit() * 2.0 - 1.0, rng.unit() * 2.0 - 1.0),
                    };
                    let a = match (case + i) % 7 {
                        0 => pi,
                        1 => -pi,
                        2 => ((rng.unit() * 72.0).floor() * 5.0).to_radians() - pi,
                        _ => dy.atan2(dx),
                    };
                    (a, dx, dy)
                })
                .collect();
            let (got, want) = (dominant_direction(&samples), dominant_direction_one_window_at_a_time(&samples));
            assert_eq!(got.to_bits(), want.to_bits(), "case {case}: {got} against {want}");
        }
    }

    /// The row-wise responses are those of one sample at a time, each sample's boxes summed
    /// in the pattern's order (the form before), bit for bit in f64.
    #[test]
    fn row_wise_box_filters_give_the_per_sample_responses_bit_for_bit() {
        let mut rng = crate::rng::Rng::new(7);
        let (w, h) = (83, 61);
        let img: Vec<f32> = (0..w * h).map(|_| (rng.unit() * 255.0) as f32).collect();
        let int = Integral::new(&img, w, h);
        let stride = w + 1;
        for (size, step) in [(9, 1), (15, 1), (27, 2), (51, 4)] {
            let mut rows = HessianRows::new(&int, size, step);
            // The boxes' offsets are `corner_offsets`', unchanged; the summation is tested.
            let patterns = rows.boxes.clone();
            assert!(rows.rows > 0);
            for i in 0..rows.rows {
                let (a, b, c) = rows.row(i);
                for (k, got) in [a, b, c].into_iter().enumerate() {
                    assert_eq!(got.len(), 1 + (w - size as usize) / step as usize);
                    for (j, g) in got.iter().enumerate() {
                        let base = i * step as usize * stride + j * step as usize;
                        let mut want = 0.0;
                        for &([p, q, r, t], weight) in &patterns[k] {
                            want += weight * (int.s[base + p] - int.s[base + q] - int.s[base + r] + int.s[base + t]);
                        }
                        assert_eq!(g.to_bits(), f64::to_bits(want), "size {size}, step {step}, filter {k}, sample ({i}, {j})");
                    }
                }
            }
        }
    }
}
