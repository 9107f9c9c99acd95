//! Hashes, noise and filtered patterns: the building blocks of the procedural textures.
//!
//! Every pattern takes the *footprint* of the sample it is evaluated for (metres of surface
//! one sample covers) and returns what a box filter of that width would see: a line narrower
//! than the footprint contributes its coverage, a noise octave finer than about two
//! footprints fades to its mean. So a texture can be sampled once per pixel at any distance
//! without aliasing (the renderer supersamples only geometric edges).

/// Integer hash of three keys.
pub fn hash_u64(a: i64, b: i64, c: u64) -> u64 {
    let mut h = (a as u64).wrapping_mul(0x9E3779B97F4A7C15) ^ (b as u64).wrapping_mul(0xC2B2AE3D27D4EB4F) ^ c.wrapping_mul(0x165667B19E3779F9);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58476D1CE4E5B9);
    h ^= h >> 32;
    h = h.wrapping_mul(0x94D049BB133111EB);
    h ^ (h >> 29)
}

/// Integer hash to [0, 1).
pub fn hash3(a: i64, b: i64, c: u64) -> f64 {
    (hash_u64(a, b, c) >> 11) as f64 / (1u64 << 53) as f64
}

/// floor() without the library call (the baseline x86-64 target has no rounding
/// instruction, and texture lookups take the floor of everything).
#[inline]
pub fn floor(x: f64) -> f64 {
    let i = x as i64 as f64;
    if i > x {
        i - 1.0
    } else {
        i
    }
}

/// `f64::round` (halves away from zero) without the library call (the baseline x86-64
/// target has none inline): every channel of every developed pixel is rounded, and libm's
/// round was 1.4 % of a render.
#[inline]
pub fn round(x: f64) -> f64 {
    // From 2^52 up every double is an integer (NaN and the infinities stay as they are).
    if x.is_nan() || x.abs() >= 4_503_599_627_370_496.0 {
        return x;
    }
    let t = x as i64 as f64;
    // The fraction of a double is exact.
    let d = x - t;
    let r = if d >= 0.5 { t + 1.0 } else if d <= -0.5 { t - 1.0 } else { t };
    r.copysign(x)
}

/// `floor(x)` and the same value as an integer (`floor(x) as i64`, saturating as that cast
/// does) from one conversion: the noise takes both for every coordinate of every octave.
#[inline(always)]
pub fn floor_int(x: f64) -> (f64, i64) {
    let i = x as i64;
    let fi = i as f64;
    if fi > x {
        // Below -2^63 `fi - 1.0` rounds back to -2^63, which the cast saturates to i64::MIN.
        (fi - 1.0, i.saturating_sub(1))
    } else {
        (fi, i)
    }
}

/// A lattice value in [0, 1): one multiply-xorshift round, enough for texture noise (the
/// noise is most of a render's time, and it takes four per lookup).
#[inline(always)]
fn lattice(i: i64, j: i64, seed: u64) -> f64 {
    let mut h = (i as u64).wrapping_mul(0x9E3779B97F4A7C15) ^ (j as u64).wrapping_mul(0xC2B2AE3D27D4EB4F) ^ seed;
    h ^= h >> 31;
    h = h.wrapping_mul(0xD6E8FEB86659FD93);
    h ^= h >> 32;
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Smooth value noise in [0, 1) at (u, v) with unit cells.
#[inline(always)]
pub fn value_noise(u: f64, v: f64, seed: u64) -> f64 {
    let ((iu, i), (iv, j)) = (floor_int(u), floor_int(v));
    let (fu, fv) = (u - iu, v - iv);
    let (su, sv) = (fu * fu * (3.0 - 2.0 * fu), fv * fv * (3.0 - 2.0 * fv));
    let seed = seed.wrapping_mul(0x165667B19E3779F9);
    let a = lattice(i, j, seed) * (1.0 - su) + lattice(i + 1, j, seed) * su;
    let b = lattice(i, j + 1, seed) * (1.0 - su) + lattice(i + 1, j + 1, seed) * su;
    a * (1.0 - sv) + b * sv
}

/// How much of a detail of `size` metres survives a footprint of `footprint` metres: all of
/// it from four footprints up, none below one and a half (it is averaged away).
pub fn detail(size: f64, footprint: f64) -> f64 {
    ((size / footprint.max(1e-9) - 1.5) / 2.5).clamp(0.0, 1.0)
}

/// Fractal noise, zero mean, in about [-1, 1]: `octaves` octaves of value noise from
/// `frequency` cycles per metre up, each twice the frequency and `gain` times the amplitude
/// of the one before. Octaves the footprint cannot resolve fade out (and are not computed).
pub fn fbm(u: f64, v: f64, seed: u64, frequency: f64, octaves: u32, gain: f64, footprint: f64) -> f64 {
    let (mut f, mut amp, mut sum, mut norm) = (frequency, 1.0, 0.0, 0.0);
    // An octave's detail size over the footprint, halved each octave: the same value as
    // `detail`'s ratio, since halving is exact, without its two divisions per octave
    // (the noise is most of a render's time and the divisions were a fifth of it).
    let mut ratio = (0.5 / f) / footprint.max(1e-9);
    for k in 0..octaves {
        norm += amp;
        // `detail`, with its clamp's ends known without dividing.
        let keep = if ratio >= 4.0 {
            1.0
        } else if ratio <= 1.5 {
            0.0
        } else {
            ((ratio - 1.5) / 2.5).clamp(0.0, 1.0)
        };
        ratio *= 0.5;
        if keep <= 0.0 {
            // Finer octaves are finer still.
            let rest: f64 = (k + 1..octaves).map(|j| gain.powi((j - k) as i32)).sum();
            norm += amp * rest;
            break;
        }
        // Each octave is shifted so the lattices do not line up.
        sum += amp * keep * (2.0 * value_noise(u * f + 17.3 * k as f64, v * f - 31.7 * k as f64, seed.wrapping_add(k as u64)) - 1.0);
        f *= 2.0;
        amp *= gain;
    }
    sum / norm
}

/// Share of the box [x - fp/2, x + fp/2] inside [lo, hi].
pub fn coverage(x: f64, lo: f64, hi: f64, footprint: f64) -> f64 {
    let fp = footprint.max(1e-9);
    ((hi.min(x + fp / 2.0) - lo.max(x - fp / 2.0)) / fp).clamp(0.0, 1.0)
}

/// Share of the footprint's box around (x, y) inside a rectangle.
pub fn rect_coverage(x: f64, y: f64, (x0, x1): (f64, f64), (y0, y1): (f64, f64), footprint: f64) -> f64 {
    coverage(x, x0, x1, footprint) * coverage(y, y0, y1, footprint)
}

/// Share of the footprint's box around x covered by lines of `width` that start every
/// `period` (at 0, period, 2 period, ...): the box-filtered pulse train, exact at any width.
pub fn lines(x: f64, period: f64, width: f64, footprint: f64) -> f64 {
    let integral = |x: f64| {
        let n = floor(x / period);
        n * width + (x - n * period).min(width)
    };
    let fp = footprint.max(1e-9);
    if fp > 8.0 * period {
        return width / period;
    }
    ((integral(x + fp / 2.0) - integral(x - fp / 2.0)) / fp).clamp(0.0, 1.0)
}

/// Jittered-grid cells (Worley): the cell whose point is nearest to (u, v) (its lattice
/// coordinates) and the distances to the nearest and second-nearest points, in cell units.
pub fn cells(u: f64, v: f64, seed: u64) -> ((i64, i64), f64, f64) {
    let (iu, iv) = (floor_int(u).1, floor_int(v).1);
    let (mut best, mut d1, mut d2) = ((iu, iv), f64::INFINITY, f64::INFINITY);
    for dj in -1..=1 {
        for di in -1..=1 {
            let (ci, cj) = (iu + di, iv + dj);
            let h = hash_u64(ci, cj, seed);
            let (px, py) = (ci as f64 + 0.1 + 0.8 * ((h >> 11) & 0xFFFF) as f64 / 65536.0, cj as f64 + 0.1 + 0.8 * ((h >> 40) & 0xFFFF) as f64 / 65536.0);
            let d = ((px - u) * (px - u) + (py - v) * (py - v)).sqrt();
            if d < d1 {
                d2 = d1;
                d1 = d;
                best = (ci, cj);
            } else if d < d2 {
                d2 = d;
            }
        }
    }
    (best, d1, d2)
}

/// Linear RGB helpers.
pub type Rgb = [f64; 3];

pub fn mix(a: Rgb, b: Rgb, t: f64) -> Rgb {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

pub fn scale(c: Rgb, s: f64) -> Rgb {
    [c[0] * s, c[1] * s, c[2] * s]
}

/// A colour of hue `h` in [0, 1) with saturation `s` and value `v` (HSV).
pub fn hsv(h: f64, s: f64, v: f64) -> Rgb {
    let k = |n: f64| {
        let k = (n + h.rem_euclid(1.0) * 6.0) % 6.0;
        v * (1.0 - s * (k.min(4.0 - k).clamp(0.0, 1.0)))
    };
    [k(5.0), k(3.0), k(1.0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The filtered patterns equal the average of many point samples over the footprint.
    #[test]
    fn filtered_patterns_average_what_they_cover() {
        let fp = 0.37;
        for x in [0.0, 0.13, 1.9, -2.71] {
            let n = 20000;
            let brute_lines = (0..n).filter(|i| (x - fp / 2.0 + fp * (*i as f64 + 0.5) / n as f64).rem_euclid(0.25) < 0.03).count() as f64 / n as f64;
            assert!((lines(x, 0.25, 0.03, fp) - brute_lines).abs() < 1e-3, "lines at {x}");
            let brute_cov = (0..n).filter(|i| (0.1..0.5).contains(&(x - fp / 2.0 + fp * (*i as f64 + 0.5) / n as f64))).count() as f64 / n as f64;
            assert!((coverage(x, 0.1, 0.5, fp) - brute_cov).abs() < 1e-3, "coverage at {x}");
        }
    }

    /// The hand-written floor, floor-as-integer and round agree bit for bit with the
    /// library's (or the forms they replaced), specials and halves included.
    #[test]
    fn rounding_helpers_match_the_library() {
        let mut rng = crate::rng::Rng::new(11);
        let mut xs: Vec<f64> = vec![0.0, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, -2.5, 0.49999999999999994, -0.49999999999999994, 4503599627370495.5, -4503599627370495.5, 4503599627370496.0, 9.3e18, -9.3e18, 1e300, -1e300, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MIN_POSITIVE, -f64::MIN_POSITIVE];
        for i in 0..200_000 {
            let scale = [1.0, 10.0, 255.0, 1e6, 1e17][i % 5];
            xs.push((rng.unit() - 0.5) * 2.0 * scale);
            xs.push(((rng.unit() * 2000.0).trunc() - 1000.0) / 2.0);
        }
        for x in xs {
            assert_eq!(round(x).to_bits(), x.round().to_bits(), "round({x})");
            let (f, i) = floor_int(x);
            assert_eq!((f.to_bits(), i), (floor(x).to_bits(), floor(x) as i64), "floor_int({x})");
        }
    }

    #[test]
    fn fine_octaves_fade_with_the_footprint() {
        // Far away (large footprint) the noise flattens to its mean.
        let far: f64 = (0..200).map(|i| fbm(i as f64 * 0.37, 0.5, 3, 8.0, 6, 0.6, 10.0).abs()).sum::<f64>() / 200.0;
        let near: f64 = (0..200).map(|i| fbm(i as f64 * 0.37, 0.5, 3, 8.0, 6, 0.6, 0.001).abs()).sum::<f64>() / 200.0;
        assert!(far < 1e-9 && near > 0.05, "far {far}, near {near}");
    }

    /// `fbm` as it was written first, with `detail` per octave: the renders must not change.
    fn fbm_by_detail(u: f64, v: f64, seed: u64, frequency: f64, octaves: u32, gain: f64, footprint: f64) -> f64 {
        let (mut f, mut amp, mut sum, mut norm) = (frequency, 1.0, 0.0, 0.0);
        for k in 0..octaves {
            norm += amp;
            let keep = detail(0.5 / f, footprint);
            if keep <= 0.0 {
                let rest: f64 = (k + 1..octaves).map(|j| gain.powi((j - k) as i32)).sum();
                norm += amp * rest;
                break;
            }
            sum += amp * keep * (2.0 * value_noise(u * f + 17.3 * k as f64, v * f - 31.7 * k as f64, seed.wrapping_add(k as u64)) - 1.0);
            f *= 2.0;
            amp *= gain;
        }
        sum / norm
    }

    #[test]
    fn fbm_is_bit_identical_to_its_per_octave_detail_form() {
        let mut rng = crate::rng::Rng::new(7);
        for i in 0..200_000 {
            let (u, v) = (rng.unit() * 200.0 - 100.0, rng.unit() * 50.0);
            let frequency = [0.05, 0.3, 1.0, 2.7, 11.0][i % 5] * (0.5 + rng.unit());
            // Footprints from far finer than the finest octave to coarser than the first,
            // and exactly on the clamp's ends.
            let footprint = match i % 7 {
                0 => 0.5 / frequency / 4.0,
                1 => 0.5 / frequency / 1.5,
                2 => 0.0,
                _ => (rng.unit() * 12.0 - 9.0).exp(),
            };
            let (octaves, gain) = (1 + (i % 7) as u32, 0.35 + 0.3 * rng.unit());
            let (a, b) = (fbm(u, v, i as u64, frequency, octaves, gain, footprint), fbm_by_detail(u, v, i as u64, frequency, octaves, gain, footprint));
            assert_eq!(a.to_bits(), b.to_bits(), "u {u} v {v} f {frequency} octaves {octaves} gain {gain} footprint {footprint}");
        }
    }
}
