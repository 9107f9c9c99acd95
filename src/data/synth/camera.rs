//! Cameras: rays through pixels, the render (one filtered sample per pixel, supersampled
//! where neighbouring pixels see different objects), and the sensor that turns radiance
//! into an 8-bit frame (exposure, lens blur, vignetting, a tone curve, noise).

use super::noise::{hash_u64, round, Rgb};
use super::world::{Object, World};
use crate::geometry::Pose;
use glam::{DMat3, DQuat, DVec3};

/// A pinhole camera with the principal point at the image centre and rays through pixel
/// integer coordinates (OpenCV's convention).
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    pub pose: Pose,
    pub width: u32,
    pub height: u32,
    pub focal: f64,
}

impl Camera {
    /// The world direction of the ray through pixel (x, y).
    pub fn ray(&self, camera_to_world: &DMat3, x: f64, y: f64) -> DVec3 {
        (*camera_to_world * DVec3::new((x - self.width as f64 / 2.0) / self.focal, (y - self.height as f64 / 2.0) / self.focal, 1.0)).normalize()
    }

    /// Where a world point lands in the image, if in front of the camera.
    pub fn project(&self, p: DVec3) -> Option<(f64, f64)> {
        let x = self.pose.to_camera(p);
        (x.z > 1e-6).then(|| (self.focal * x.x / x.z + self.width as f64 / 2.0, self.focal * x.y / x.z + self.height as f64 / 2.0))
    }
}

/// A camera looking along heading `yaw` (radians from +x, in the ground plane) and `pitch`
/// (up positive), as a world-to-camera pose in OpenCV axes (x right, y down, z forward).
pub fn look(centre: DVec3, yaw: f64, pitch: f64) -> Pose {
    let f = DVec3::new(pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin());
    let r = f.cross(DVec3::Z).normalize();
    let d = f.cross(r);
    let world_to_camera = DMat3::from_cols(r, d, f).transpose();
    Pose::new(centre, DQuat::from_mat3(&world_to_camera).normalize())
}

/// Samples per axis where a pixel straddles two objects.
pub const EDGE_SAMPLES: usize = 4;

/// Radiance (linear RGB, row-major) of every pixel. Textures are filtered to the pixel's
/// footprint, so one sample is enough inside a surface; pixels whose neighbours see another
/// object (a roofline against the sky, a wall's corner, a post) are averaged over
/// `EDGE_SAMPLES`^2 samples. With `supersampling` off, one sample everywhere and no
/// texture filtering (what aliasing looks like; tests compare against it).
pub fn render_radiance(world: &World, cam: &Camera, light: f64, supersampling: bool) -> Vec<Rgb> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let to_world = cam.pose.rotation_matrix().transpose();
    let pixel_angle = if supersampling { 1.0 / cam.focal } else { 0.0 };
    let sample = |x: f64, y: f64, angle: f64| -> (Rgb, Option<Object>) {
        let dir = cam.ray(&to_world, x, y);
        match world.trace(cam.pose.centre, dir, light, angle) {
            Some(hit) => (hit.radiance, Some(hit.object)),
            None => (world.sky(dir, light, angle), None),
        }
    };
    let mut radiance = vec![[0.0; 3]; w * h];
    let mut objects = vec![None; w * h];
    for y in 0..h {
        for x in 0..w {
            let (c, o) = sample(x as f64, y as f64, pixel_angle);
            radiance[y * w + x] = c;
            objects[y * w + x] = o;
        }
    }
    if !supersampling {
        return radiance;
    }
    let n = EDGE_SAMPLES;
    let sub_angle = pixel_angle / n as f64;
    for y in 0..h {
        for x in 0..w {
            let o = objects[y * w + x];
            let edge = (x > 0 && objects[y * w + x - 1] != o)
                || (x + 1 < w && objects[y * w + x + 1] != o)
                || (y > 0 && objects[(y - 1) * w + x] != o)
                || (y + 1 < h && objects[(y + 1) * w + x] != o);
            if !edge {
                continue;
            }
            let mut sum = [0.0; 3];
            for j in 0..n {
                for i in 0..n {
                    let (dx, dy) = ((i as f64 + 0.5) / n as f64 - 0.5, (j as f64 + 0.5) / n as f64 - 0.5);
                    let (c, _) = sample(x as f64 + dx, y as f64 + dy, sub_angle);
                    for k in 0..3 {
                        sum[k] += c[k];
                    }
                }
            }
            radiance[y * w + x] = sum.map(|s| s / (n * n) as f64);
        }
    }
    radiance
}

/// How the sensor develops a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// Exposure gain (a sequence's, times a slow drift between its frames).
    pub exposure: f64,
    /// White balance: per-channel gains.
    pub white: [f64; 3],
    /// Lens blur, Gaussian sigma in pixels (none under 0.2).
    pub blur_px: f64,
    /// Darkening at the corners (share of brightness lost at the far corner).
    pub vignetting: f64,
    /// Sensor noise, standard deviation in 8-bit levels.
    pub noise: f64,
    /// Seeds the noise.
    pub seed: u64,
}

/// A Gaussian blur, separable, edges clamped.
fn blur(values: &mut [Rgb], w: usize, h: usize, sigma: f64) {
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f64> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let sum: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|v| v / sum).collect();
    let mut tmp = vec![[0.0; 3]; w * h];
    blur_pass(values, &mut tmp, w, h, &k, (1, 0));
    blur_pass(&tmp, values, w, h, &k, (0, 1));
}

/// One pass of the separable blur along `step` ((1, 0): rows, (0, 1): columns).
fn blur_pass(src: &[Rgb], dst: &mut [Rgb], w: usize, h: usize, k: &[f64], step: (isize, isize)) {
    let r = (k.len() / 2) as isize;
    for y in 0..h {
        for x in 0..w {
            let mut s = [0.0; 3];
            for (j, kv) in k.iter().enumerate() {
                let o = j as isize - r;
                let xx = (x as isize + o * step.0).clamp(0, w as isize - 1) as usize;
                let yy = (y as isize + o * step.1).clamp(0, h as isize - 1) as usize;
                let c = src[yy * w + xx];
                for c_ in 0..3 {
                    s[c_] += kv * c[c_];
                }
            }
            dst[y * w + x] = s;
        }
    }
}

/// A number of zero mean and unit variance, close to normal: the sum of four uniforms
/// from one hash's four 16-bit fields (Irwin-Hall), cheaper than Box-Muller per channel.
fn gaussian(h: u64) -> f64 {
    let sum: f64 = (0..4).map(|k| ((h >> (16 * k)) & 0xFFFF) as f64 / 65536.0).sum();
    (sum - 2.0) * 3.0f64.sqrt()
}

/// The tone curve (a soft shoulder, then a camera's gamma) of a linear value, from a table.
struct ToneCurve(Vec<f64>);

const TONE_MAX: f64 = 8.0;
const TONE_STEPS: usize = 8192;

impl ToneCurve {
    fn new() -> ToneCurve {
        ToneCurve((0..=TONE_STEPS).map(|i| {
            let linear = i as f64 / TONE_STEPS as f64 * TONE_MAX;
            (linear / (1.0 + 0.25 * linear)).powf(1.0 / 2.2) * 1.1
        }).collect())
    }

    fn apply(&self, linear: f64) -> f64 {
        let x = (linear.max(0.0) / TONE_MAX * TONE_STEPS as f64).min(TONE_STEPS as f64 - 1e-9);
        let i = x as usize;
        let f = x - i as f64;
        self.0[i] * (1.0 - f) + self.0[i + 1] * f
    }
}

/// Radiance to an 8-bit RGB frame through the sensor.
pub fn develop(mut radiance: Vec<Rgb>, w: usize, h: usize, sensor: &Sensor) -> Vec<u8> {
    if sensor.blur_px >= 0.2 {
        blur(&mut radiance, w, h, sensor.blur_px);
    }
    let tone = ToneCurve::new();
    let mut out = vec![0u8; w * h * 3];
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
    let r2max = cx * cx + cy * cy;
    for y in 0..h {
        for x in 0..w {
            let r2 = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)) / r2max;
            let gain = sensor.exposure * (1.0 - sensor.vignetting * r2);
            for c in 0..3 {
                let linear = radiance[y * w + x][c] * gain * sensor.white[c];
                let noise = if sensor.noise > 0.0 { sensor.noise * gaussian(hash_u64((y * w + x) as i64, c as i64, sensor.seed)) } else { 0.0 };
                out[(y * w + x) * 3 + c] = round(tone.apply(linear) * 255.0 + noise).clamp(0.0, 255.0) as u8;
            }
        }
    }
    out
}
