//! SIFT (Lowe 2004) with OpenCV's defaults: the image doubled first (assumed blur 0.5),
//! sigma 1.6, 3 layers per octave, contrast threshold 0.04, edge threshold 10; extrema of
//! the difference of Gaussians refined by a quadratic fit (up to 5 moves), a 36-bin
//! orientation histogram (peaks within 80 % of the highest give extra keypoints), and the
//! 4x4x8 descriptor with trilinear interpolation, clipped at 0.2 and renormalised.
//!
//! Orientations are in radians in image axes (x right, y down), as for SURF.

use super::Keypoint;

const LAYERS: usize = 3;
const SIGMA: f64 = 1.6;
const CONTRAST: f64 = 0.04;
const EDGE: f64 = 10.0;
const BORDER: usize = 5;

#[derive(Clone)]
struct Img {
    w: usize,
    h: usize,
    v: Vec<f32>,
}

impl Img {
    fn at(&self, x: usize, y: usize) -> f32 {
        self.v[y * self.w + x]
    }
}

/// Reflects an index into 0..n (OpenCV's BORDER_REFLECT: ...cba|abc...).
fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    let mut i = i;
    if i < 0 {
        i = -i - 1;
    }
    if i >= n {
        i = 2 * n - i - 1;
    }
    i.clamp(0, n - 1) as usize
}

/// Separable Gaussian blur (kernel to 4 sigma, borders reflected). Each pass adds one
/// symmetric pair of taps over a whole row at a time, so the loops vectorise.
fn blur(img: &Img, sigma: f64, tmp: &mut Vec<f32>) -> Img {
    let r = (sigma * 4.0).ceil().max(1.0) as usize;
    let k: Vec<f64> = (0..=2 * r).map(|i| (-((i as f64 - r as f64).powi(2)) / (2.0 * sigma * sigma)).exp()).collect();
    let sum: f64 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| (v / sum) as f32).collect();
    let (w, h) = (img.w, img.h);
    tmp.resize(w * h, 0.0);
    let mut padded = vec![0.0f32; w + 2 * r];
    for y in 0..h {
        let row = &img.v[y * w..(y + 1) * w];
        padded[r..r + w].copy_from_slice(row);
        for i in (0..r).chain(r + w..w + 2 * r) {
            padded[i] = row[reflect(i as isize - r as isize, w)];
        }
        let out = &mut tmp[y * w..(y + 1) * w];
        super::simd::scaled_into(out, k[r], &padded[r..r + w]);
        for (j, &kj) in k[..r].iter().enumerate() {
            super::simd::add_scaled_pair(out, kj, &padded[j..j + w], &padded[2 * r - j..2 * r - j + w]);
        }
    }
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        let dst = &mut out[y * w..(y + 1) * w];
        let centre = &tmp[y * w..(y + 1) * w];
        super::simd::scaled_into(dst, k[r], centre);
        for (j, &kj) in k[..r].iter().enumerate() {
            let (up, down) = (reflect(y as isize + j as isize - r as isize, h), reflect(y as isize + r as isize - j as isize, h));
            super::simd::add_scaled_pair(dst, kj, &tmp[up * w..(up + 1) * w], &tmp[down * w..(down + 1) * w]);
        }
    }
    Img { w, h, v: out }
}

/// atan2 in [0, 2 pi) to about 1e-4 rad (OpenCV's fastAtan2 polynomial, which its SIFT uses).
fn fast_atan2(y: f32, x: f32) -> f32 {
    const P1: f32 = 0.999_787_8;
    const P3: f32 = -0.325_808_4;
    const P5: f32 = 0.155_578_65;
    const P7: f32 = -0.044_326_556;
    let (ax, ay) = (x.abs(), y.abs());
    let a = if ax >= ay {
        let c = ay / (ax + f32::EPSILON);
        let c2 = c * c;
        (((P7 * c2 + P5) * c2 + P3) * c2 + P1) * c
    } else {
        let c = ax / (ay + f32::EPSILON);
        let c2 = c * c;
        std::f32::consts::FRAC_PI_2 - (((P7 * c2 + P5) * c2 + P3) * c2 + P1) * c
    };
    let a = if x < 0.0 { std::f32::consts::PI - a } else { a };
    if y < 0.0 {
        std::f32::consts::TAU - a
    } else {
        a
    }
}

/// Twice the size, bilinear (OpenCV's INTER_LINEAR for the first octave).
fn upsample(img: &Img) -> Img {
    let (w, h) = (img.w * 2, img.h * 2);
    // Output pixel i samples the input at (i + 0.5) / 2 - 0.5 (clamped at the border).
    let taps = |i: usize, n: usize| {
        let s = ((i as f64 + 0.5) / 2.0 - 0.5).max(0.0);
        let i0 = (s.floor() as usize).min(n - 1);
        (i0, (i0 + 1).min(n - 1), (s - i0 as f64) as f32)
    };
    let columns: Vec<(usize, usize, f32)> = (0..w).map(|x| taps(x, img.w)).collect();
    let mut v = vec![0.0f32; w * h];
    for y in 0..h {
        let (y0, y1, fy) = taps(y, img.h);
        let (r0, r1) = (&img.v[y0 * img.w..(y0 + 1) * img.w], &img.v[y1 * img.w..(y1 + 1) * img.w]);
        for (out, &(x0, x1, fx)) in v[y * w..(y + 1) * w].iter_mut().zip(&columns) {
            let top = r0[x0] * (1.0 - fx) + r0[x1] * fx;
            let bottom = r1[x0] * (1.0 - fx) + r1[x1] * fx;
            *out = top * (1.0 - fy) + bottom * fy;
        }
    }
    Img { w, h, v }
}

fn downsample(img: &Img) -> Img {
    let (w, h) = (img.w / 2, img.h / 2);
    Img { w, h, v: (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).map(|(x, y)| img.at(2 * x, 2 * y)).collect() }
}

/// A keypoint with what its descriptor needs: octave image index, position in the
/// octave, scale in the octave.
#[derive(Clone, Copy)]
struct Found {
    kp: Keypoint,
    octave: usize,
    layer: usize,
    ox: f64,
    oy: f64,
    scale: f64,
}

pub struct Sift {
    gauss: Vec<Vec<Img>>,
    found: Vec<Found>,
}

impl Sift {
    /// Detects keypoints in a grey image (0-255, row-major).
    // The extremum search indexes layers and rows by pixel coordinates it also compares.
    #[allow(clippy::needless_range_loop)]
    pub fn detect(grey: &[f32], w: usize, h: usize) -> Sift {
        let base = Img { w, h, v: grey.to_vec() };
        let mut scratch = Vec::new();
        let base = blur(&upsample(&base), (SIGMA * SIGMA - 4.0 * 0.25).sqrt(), &mut scratch);
        let octaves = ((base.w.min(base.h) as f64).log2() - 2.0).round().max(0.0) as usize + 1;
        let k = 2f64.powf(1.0 / LAYERS as f64);
        let sig: Vec<f64> = (0..LAYERS + 3)
            .map(|i| if i == 0 { SIGMA } else { SIGMA * k.powi(i as i32 - 1) * (k * k - 1.0).sqrt() })
            .collect();
        let mut gauss: Vec<Vec<Img>> = Vec::new();
        for o in 0..octaves {
            let mut level = Vec::with_capacity(LAYERS + 3);
            level.push(if o == 0 { base.clone() } else { downsample(&gauss[o - 1][LAYERS]) });
            for s in sig.iter().skip(1) {
                let next = blur(level.last().expect("one"), *s, &mut scratch);
                level.push(next);
            }
            if level[0].w < 2 * BORDER + 2 || level[0].h < 2 * BORDER + 2 {
                break;
            }
            gauss.push(level);
        }
        let dogs: Vec<Vec<Img>> = gauss
            .iter()
            .map(|level| {
                level.windows(2).map(|p| Img { w: p[0].w, h: p[0].h, v: p[1].v.iter().zip(&p[0].v).map(|(a, b)| a - b).collect() }).collect()
            })
            .collect();
        let threshold = (0.5 * CONTRAST / LAYERS as f64 * 255.0).floor() as f32;
        let mut found = Vec::new();
        for (o, dog) in dogs.iter().enumerate() {
            let (w, h) = (dog[0].w, dog[0].h);
            for l in 1..=LAYERS {
                for y in BORDER..h - BORDER {
                    let row = &dog[l].v[y * w..(y + 1) * w];
                    for x in BORDER..w - BORDER {
                        let v = row[x];
                        if v.abs() <= threshold {
                            continue;
                        }
                        let mut extreme = true;
                        'n: for dl in l - 1..=l + 1 {
                            for yy in y - 1..=y + 1 {
                                for xx in x - 1..=x + 1 {
                                    if dl == l && yy == y && xx == x {
                                        continue;
                                    }
                                    let u = dog[dl].at(xx, yy);
                                    if (v > 0.0 && u >= v) || (v < 0.0 && u <= v) {
                                        extreme = false;
                                        break 'n;
                                    }
                                }
                            }
                        }
                        if extreme {
                            if let Some(f) = refine(dog, o, l, x, y) {
                                found.extend(orientations(&gauss[o][f.layer], f));
                            }
                        }
                    }
                }
            }
        }
        Sift { gauss, found }
    }

    pub fn keypoints(&self) -> Vec<Keypoint> {
        self.found.iter().map(|f| f.kp).collect()
    }

    /// The 128-d descriptors, in keypoint order.
    pub fn descriptors(&self) -> Vec<Vec<f32>> {
        self.found.iter().map(|f| descriptor(&self.gauss[f.octave][f.layer], f)).collect()
    }
}

/// The quadratic fit of an extremum (OpenCV's adjustLocalExtrema); None when it moves out,
/// has too little contrast, or lies on an edge.
fn refine(dog: &[Img], octave: usize, layer: usize, x: usize, y: usize) -> Option<Found> {
    let scale = 1.0 / 255.0;
    let (mut x, mut y, mut l) = (x as isize, y as isize, layer as isize);
    let (w, h) = (dog[0].w as isize, dog[0].h as isize);
    let mut offset = [0.0f64; 3];
    let mut converged = false;
    let d = |l: isize, x: isize, y: isize| dog[l as usize].at(x as usize, y as usize) as f64 * scale;
    // The gradient and Hessian of the DoG in (x, y, scale) at a sample.
    let derivatives = |l: isize, x: isize, y: isize| -> ([f64; 3], [[f64; 3]; 3]) {
        let g = [(d(l, x + 1, y) - d(l, x - 1, y)) * 0.5, (d(l, x, y + 1) - d(l, x, y - 1)) * 0.5, (d(l + 1, x, y) - d(l - 1, x, y)) * 0.5];
        let v2 = 2.0 * d(l, x, y);
        let dxx = d(l, x + 1, y) + d(l, x - 1, y) - v2;
        let dyy = d(l, x, y + 1) + d(l, x, y - 1) - v2;
        let dss = d(l + 1, x, y) + d(l - 1, x, y) - v2;
        let dxy = (d(l, x + 1, y + 1) - d(l, x - 1, y + 1) - d(l, x + 1, y - 1) + d(l, x - 1, y - 1)) * 0.25;
        let dxs = (d(l + 1, x + 1, y) - d(l + 1, x - 1, y) - d(l - 1, x + 1, y) + d(l - 1, x - 1, y)) * 0.25;
        let dys = (d(l + 1, x, y + 1) - d(l + 1, x, y - 1) - d(l - 1, x, y + 1) + d(l - 1, x, y - 1)) * 0.25;
        (g, [[dxx, dxy, dxs], [dxy, dyy, dys], [dxs, dys, dss]])
    };
    for _ in 0..5 {
        let (g, hm) = derivatives(l, x, y);
        let mut aug = [0.0f64; 12];
        for r in 0..3 {
            aug[r * 4..r * 4 + 3].copy_from_slice(&hm[r]);
            aug[r * 4 + 3] = -g[r];
        }
        if !super::linalg::gauss_jordan(&mut aug, 3, 4) {
            return None;
        }
        offset = [aug[3], aug[7], aug[11]];
        if offset.iter().all(|o| o.abs() < 0.5) {
            converged = true;
            break;
        }
        if offset.iter().any(|o| o.abs() > 1e6) {
            return None;
        }
        x += offset[0].round() as isize;
        y += offset[1].round() as isize;
        l += offset[2].round() as isize;
        if l < 1 || l > LAYERS as isize || x < BORDER as isize || x >= w - BORDER as isize || y < BORDER as isize || y >= h - BORDER as isize {
            return None;
        }
    }
    if !converged {
        return None;
    }
    let (g, hm) = derivatives(l, x, y);
    let contrast = d(l, x, y) + 0.5 * (g[0] * offset[0] + g[1] * offset[1] + g[2] * offset[2]);
    if contrast.abs() * (LAYERS as f64) < CONTRAST {
        return None;
    }
    // Edges: the principal curvatures of the spatial Hessian too unequal.
    let (tr, det) = (hm[0][0] + hm[1][1], hm[0][0] * hm[1][1] - hm[0][1] * hm[0][1]);
    if det <= 0.0 || tr * tr * EDGE >= (EDGE + 1.0) * (EDGE + 1.0) * det {
        return None;
    }
    // Octave 0 is the doubled image: positions and sizes halve.
    let to_image = 2f64.powi(octave as i32) * 0.5;
    let (ox, oy) = (x as f64 + offset[0], y as f64 + offset[1]);
    let scale_octave = SIGMA * 2f64.powf((l as f64 + offset[2]) / LAYERS as f64);
    Some(Found {
        kp: Keypoint {
            x: ox * to_image,
            y: oy * to_image,
            size: scale_octave * 2.0 * to_image,
            angle: 0.0,
            response: contrast.abs(),
            octave,
            laplacian: 0,
        },
        octave,
        layer: l as usize,
        ox,
        oy,
        scale: scale_octave,
    })
}

/// The keypoint once per orientation peak (OpenCV's calcOrientationHist and peak rule).
fn orientations(img: &Img, f: Found) -> Vec<Found> {
    const BINS: usize = 36;
    let sigma = 1.5 * f.scale;
    let radius = (3.0 * sigma).round() as isize;
    let mut hist = [0.0f64; BINS];
    let (cx, cy) = (f.ox.round() as isize, f.oy.round() as isize);
    // The Gaussian weight of offset (i, j) is the product of one per axis.
    let weight: Vec<f32> = (-radius..=radius).map(|i| (-((i * i) as f64) / (2.0 * sigma * sigma)).exp() as f32).collect();
    let to_bin = BINS as f32 / std::f32::consts::TAU;
    for i in -radius..=radius {
        let y = cy + i;
        if y <= 0 || y >= img.h as isize - 1 {
            continue;
        }
        let wi = weight[(i + radius) as usize];
        for j in -radius..=radius {
            let x = cx + j;
            if x <= 0 || x >= img.w as isize - 1 {
                continue;
            }
            let (xu, yu) = (x as usize, y as usize);
            let dx = img.at(xu + 1, yu) - img.at(xu - 1, yu);
            let dy = img.at(xu, yu + 1) - img.at(xu, yu - 1);
            let bin = ((fast_atan2(dy, dx) * to_bin).round() as usize) % BINS;
            hist[bin] += (wi * weight[(j + radius) as usize] * (dx * dx + dy * dy).sqrt()) as f64;
        }
    }
    let smooth: Vec<f64> = (0..BINS)
        .map(|i| {
            let at = |d: isize| hist[(i as isize + d).rem_euclid(BINS as isize) as usize];
            (at(-2) + at(2)) / 16.0 + (at(-1) + at(1)) * 4.0 / 16.0 + at(0) * 6.0 / 16.0
        })
        .collect();
    let max = smooth.iter().cloned().fold(0.0, f64::max);
    let mut out = Vec::new();
    for i in 0..BINS {
        let (l, r) = (smooth[(i + BINS - 1) % BINS], smooth[(i + 1) % BINS]);
        let c = smooth[i];
        if c > l && c > r && c >= 0.8 * max {
            let bin = i as f64 + 0.5 * (l - r) / (l - 2.0 * c + r);
            let mut k = f;
            k.kp.angle = (bin / BINS as f64 * 2.0 * std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI);
            out.push(k);
        }
    }
    out
}

/// The 4x4x8 descriptor (OpenCV's calcSIFTDescriptor).
fn descriptor(img: &Img, f: &Found) -> Vec<f32> {
    const D: usize = 4;
    const N: usize = 8;
    let hist_width = 3.0 * f.scale;
    let radius = ((hist_width * std::f64::consts::SQRT_2 * (D as f64 + 1.0) * 0.5).round() as isize).min(((img.w * img.w + img.h * img.h) as f64).sqrt() as isize);
    let (ca, sa) = ((f.kp.angle.cos() / hist_width) as f32, (f.kp.angle.sin() / hist_width) as f32);
    let angle = f.kp.angle as f32;
    let mut hist = [0.0f32; (D + 2) * (D + 2) * (N + 2)];
    let (cx, cy) = (f.ox.round() as isize, f.oy.round() as isize);
    // exp(-(c_rot^2 + r_rot^2) / (D^2 / 2)) with c_rot^2 + r_rot^2 = (i^2 + j^2) / hist_width^2:
    // one factor per axis.
    let exp_scale = -1.0 / (D as f64 * D as f64 * 0.5) / (hist_width * hist_width);
    let weight: Vec<f32> = (-radius..=radius).map(|i| ((i * i) as f64 * exp_scale).exp() as f32).collect();
    let half = D as f32 / 2.0 - 0.5;
    let to_bin = N as f32 / std::f32::consts::TAU;
    for i in -radius..=radius {
        let y = cy + i;
        if y <= 0 || y >= img.h as isize - 1 {
            continue;
        }
        let wi = weight[(i + radius) as usize];
        for j in -radius..=radius {
            let x = cx + j;
            // Into the keypoint's frame (rotated by -angle), in bins.
            let c_rot = j as f32 * ca + i as f32 * sa;
            let r_rot = -j as f32 * sa + i as f32 * ca;
            let (rbin, cbin) = (r_rot + half, c_rot + half);
            if rbin <= -1.0 || rbin >= D as f32 || cbin <= -1.0 || cbin >= D as f32 || x <= 0 || x >= img.w as isize - 1 {
                continue;
            }
            let (xu, yu) = (x as usize, y as usize);
            let dx = img.at(xu + 1, yu) - img.at(xu - 1, yu);
            let dy = img.at(xu, yu + 1) - img.at(xu, yu - 1);
            let mag = (dx * dx + dy * dy).sqrt() * wi * weight[(j + radius) as usize];
            let mut obin = (fast_atan2(dy, dx) - angle) * to_bin;
            if obin < 0.0 {
                obin += N as f32;
            }
            if obin >= N as f32 {
                obin -= N as f32;
            }
            let (r0, c0, o0) = (rbin.floor(), cbin.floor(), obin.floor());
            let (dr, dc, dob) = (rbin - r0, cbin - c0, obin - o0);
            let (r0, c0, o0) = ((r0 + 1.0) as usize, (c0 + 1.0) as usize, o0 as usize % N);
            let o1 = (o0 + 1) % N;
            for (r, wr) in [(r0, mag * (1.0 - dr)), (r0 + 1, mag * dr)] {
                for (c, wc) in [(c0, wr * (1.0 - dc)), (c0 + 1, wr * dc)] {
                    let cell = (r * (D + 2) + c) * (N + 2);
                    hist[cell + o0] += wc * (1.0 - dob);
                    hist[cell + o1] += wc * dob;
                }
            }
        }
    }
    let mut d = Vec::with_capacity(D * D * N);
    for r in 0..D {
        for c in 0..D {
            for o in 0..N {
                d.push(hist[((r + 1) * (D + 2) + c + 1) * (N + 2) + o] as f64);
            }
        }
    }
    let n = d.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
    let clip = 0.2 * n;
    let d: Vec<f64> = d.iter().map(|v| v.min(clip)).collect();
    let n = d.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
    d.iter().map(|v| (v / n) as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_atan2_agrees_with_atan2() {
        for k in 0..3600 {
            let a = k as f64 * std::f64::consts::TAU / 3600.0 + 0.0001;
            for r in [0.01f64, 1.0, 250.0] {
                let (y, x) = ((a.sin() * r) as f32, (a.cos() * r) as f32);
                let exact = (y as f64).atan2(x as f64).rem_euclid(std::f64::consts::TAU);
                let mut diff = (fast_atan2(y, x) as f64 - exact).abs();
                diff = diff.min(std::f64::consts::TAU - diff);
                assert!(diff < 2e-4, "atan2({y}, {x}): {} vs {exact}", fast_atan2(y, x));
            }
        }
    }
}
