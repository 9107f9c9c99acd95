//! Synthetic scenes in exactly the Cambridge Landmarks layout, so that every training,
//! evaluation and baseline path can run without the real images: frames
//! `seqN/frameNNNNN.png`, `dataset_train.txt` and `dataset_test.txt` on different
//! sequences, and `reconstruction.nvm` with each camera's focal length and 3D points seen
//! in the frames.
//!
//! The renderer casts one ray per pixel through the pixel's integer coordinates (OpenCV's
//! convention, principal point at the image centre) into a street of box buildings with
//! procedural textures (bricks, window grids that repeat, plain textureless walls, noisy
//! plaster), a textured ground plane and a sky gradient; lighting varies a little between
//! sequences. Camera paths are smooth walks along the street looking at the facades.
//! With `poses`, frames follow the trajectories of a real scene's pose files and the
//! buildings are placed where those cameras look. Everything is a pure function of the
//! seed, so a scene is reproducible.

use super::cambridge::{read_pose_file, Frame};
use super::pairs::Rng;
use crate::error::{input_err, Result};
use crate::geometry::{quat_wxyz, wxyz, Pose};
use glam::{DMat3, DQuat, DVec3};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
pub struct SynthConfig {
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view in degrees (sets the focal length).
    pub fov_deg: f64,
    pub train_sequences: usize,
    pub test_sequences: usize,
    pub frames_per_sequence: usize,
    /// 3D points written to the NVM file.
    pub points: usize,
    /// A scene folder whose pose files give the trajectories instead of generated walks.
    pub poses: Option<PathBuf>,
    /// Tint each street building with a hue that runs along the street, so that where a
    /// view is can be read from its colours (a learnable cue for a small network trained
    /// for minutes); the textures stay for keypoints, and bare walls become brick.
    pub landmark_hues: bool,
    /// Amplitude (radians) of the heading's swing along a generated walk.
    pub yaw_swing: f64,
    /// Mean distance between consecutive frames of a walk (metres; each walk draws its
    /// speed within +-23 % of it).
    pub step_m: f64,
    /// The range a walk's start is drawn from, along the street (metres).
    pub start_x: (f64, f64),
}

impl Default for SynthConfig {
    fn default() -> SynthConfig {
        SynthConfig {
            seed: 1,
            width: 455,
            height: 256,
            fov_deg: 60.0,
            train_sequences: 3,
            test_sequences: 2,
            frames_per_sequence: 60,
            points: 2000,
            poses: None,
            landmark_hues: false,
            yaw_swing: 0.4,
            step_m: 0.65,
            start_x: (-30.0, -10.0),
        }
    }
}

impl SynthConfig {
    /// The scene of the built-in job (`rpnet-gpu train` with no scene): many short walks
    /// than the default, so the training split sees both sides of the street and the test
    /// walks pass where training walks went, turning more (+-46 deg), so relative rotations
    /// are as large as in the Cambridge scenes (identity floors of 11 to 28 deg), with
    /// shorter steps so that paired frames still share most of their view, all walks over
    /// the same stretch of street (as a landmark's sequences cover one place).
    pub fn builtin() -> SynthConfig {
        SynthConfig { train_sequences: 16, test_sequences: 2, frames_per_sequence: 30, landmark_hues: true, yaw_swing: 0.8, step_m: 0.35, start_x: (-22.0, -18.0), ..SynthConfig::default() }
    }

    pub fn focal(&self) -> f64 {
        self.width as f64 / 2.0 / (self.fov_deg.to_radians() / 2.0).tan()
    }
}

/// Integer hash to [0, 1): textures and layouts are functions of it.
fn hash3(a: i64, b: i64, c: u64) -> f64 {
    let mut h = (a as u64).wrapping_mul(0x9E3779B97F4A7C15) ^ (b as u64).wrapping_mul(0xC2B2AE3D27D4EB4F) ^ c.wrapping_mul(0x165667B19E3779F9);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58476D1CE4E5B9);
    h ^= h >> 32;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1) at (u, v) with unit cells.
fn value_noise(u: f64, v: f64, seed: u64) -> f64 {
    let (iu, iv) = (u.floor(), v.floor());
    let (fu, fv) = (u - iu, v - iv);
    let (su, sv) = (fu * fu * (3.0 - 2.0 * fu), fv * fv * (3.0 - 2.0 * fv));
    let (i, j) = (iu as i64, iv as i64);
    let a = hash3(i, j, seed) * (1.0 - su) + hash3(i + 1, j, seed) * su;
    let b = hash3(i, j + 1, seed) * (1.0 - su) + hash3(i + 1, j + 1, seed) * su;
    a * (1.0 - sv) + b * sv
}

#[derive(Debug, Clone, Copy)]
enum Texture {
    Bricks { brick: [f64; 3], mortar: [f64; 3] },
    Windows { wall: [f64; 3], glass: [f64; 3], spacing: f64 },
    Plain([f64; 3]),
    Plaster([f64; 3]),
}

fn mix(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

fn scale(c: [f64; 3], s: f64) -> [f64; 3] {
    [c[0] * s, c[1] * s, c[2] * s]
}

/// A saturated colour of hue `h` in [0, 1) (HSV with S = 0.8, V = 1).
fn hue(h: f64) -> [f64; 3] {
    let k = |n: f64| {
        let k = (n + h * 6.0) % 6.0;
        1.0 - 0.8 * (k.min(4.0 - k).clamp(0.0, 1.0))
    };
    [k(5.0), k(3.0), k(1.0)]
}

impl Texture {
    /// The texture with its colours multiplied by `tint`.
    fn tinted(self, tint: [f64; 3]) -> Texture {
        let m = |c: [f64; 3]| [c[0] * tint[0], c[1] * tint[1], c[2] * tint[2]];
        match self {
            Texture::Bricks { brick, mortar } => Texture::Bricks { brick: m(brick), mortar },
            Texture::Windows { wall, glass, spacing } => Texture::Windows { wall: m(wall), glass, spacing },
            Texture::Plain(c) => Texture::Plain(m(c)),
            Texture::Plaster(c) => Texture::Plaster(m(c)),
        }
    }

    /// Colour at facade coordinates (u along the wall, v up), metres.
    fn colour(&self, u: f64, v: f64, seed: u64) -> [f64; 3] {
        match *self {
            Texture::Bricks { brick, mortar } => {
                let row = (v / 0.25).floor();
                let shift = if row as i64 % 2 == 0 { 0.0 } else { 0.3 };
                let col = ((u + shift) / 0.6).floor();
                let (fu, fv) = ((u + shift) / 0.6 - col, v / 0.25 - row);
                if fu < 0.06 || fv < 0.12 {
                    mortar
                } else {
                    scale(brick, 0.75 + 0.5 * hash3(col as i64, row as i64, seed))
                }
            }
            Texture::Windows { wall, glass, spacing } => {
                let (cu, cv) = ((u / spacing).floor(), (v / spacing).floor());
                let (fu, fv) = (u / spacing - cu, v / spacing - cv);
                if (0.25..0.75).contains(&fu) && (0.3..0.8).contains(&fv) && v > 1.0 {
                    // Window panes with a frame cross.
                    if (fu - 0.5).abs() < 0.03 || (fv - 0.55).abs() < 0.03 {
                        scale(wall, 0.6)
                    } else {
                        glass
                    }
                } else {
                    wall
                }
            }
            Texture::Plain(c) => c,
            Texture::Plaster(c) => scale(c, 0.7 + 0.3 * value_noise(u * 2.0, v * 2.0, seed) + 0.15 * value_noise(u * 9.0, v * 9.0, seed + 1)),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Building {
    min: DVec3,
    max: DVec3,
    texture: Texture,
    seed: u64,
}

/// What a ray hit.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub distance: f64,
    pub point: DVec3,
    pub colour: [u8; 3],
}

/// The scene: buildings, a ground plane and the sky.
#[derive(Debug, Clone)]
pub struct World {
    buildings: Vec<Building>,
    ground_z: f64,
    sun: DVec3,
    seed: u64,
}

fn random_texture(rng: &mut Rng) -> Texture {
    let warm = [0.55 + 0.3 * rng.unit(), 0.3 + 0.2 * rng.unit(), 0.2 + 0.15 * rng.unit()];
    let pale = [0.6 + 0.3 * rng.unit(), 0.6 + 0.25 * rng.unit(), 0.55 + 0.25 * rng.unit()];
    match rng.below(4) {
        0 => Texture::Bricks { brick: warm, mortar: [0.75, 0.73, 0.7] },
        1 => Texture::Windows { wall: pale, glass: [0.15, 0.2, 0.3 + 0.2 * rng.unit()], spacing: 2.5 + rng.unit() },
        2 => Texture::Plain(pale),
        _ => Texture::Plaster(pale),
    }
}

impl World {
    /// A street along x: a row of buildings on each side; with `hues`, tinted by position.
    pub fn street(seed: u64, hues: bool) -> World {
        let mut rng = Rng::new(seed);
        let mut buildings = Vec::new();
        for side in [1.0f64, -1.0] {
            let mut x = -60.0;
            while x < 60.0 {
                let w = 6.0 + 8.0 * rng.unit();
                let depth = 6.0 + 6.0 * rng.unit();
                let near = 7.0 + 3.0 * rng.unit();
                let h = 5.0 + 12.0 * rng.unit();
                let (y0, y1) = if side > 0.0 { (near, near + depth) } else { (-near - depth, -near) };
                let mut texture = random_texture(&mut rng);
                if hues {
                    // The built-in scene has no bare walls: keypoints need texture everywhere.
                    if let Texture::Plain(c) = texture {
                        texture = Texture::Bricks { brick: c, mortar: [0.75, 0.73, 0.7] };
                    }
                    // Opposite sides run through the hues in opposite directions.
                    let t = (x + 60.0) / 120.0 * 0.85;
                    texture = texture.tinted(hue(if side > 0.0 { t } else { 0.85 - t + 0.05 }));
                }
                buildings.push(Building { min: DVec3::new(x, y0, 0.0), max: DVec3::new(x + w - 0.5, y1, h), texture, seed: rng.next_u64() });
                x += w;
            }
        }
        World { buildings, ground_z: 0.0, sun: DVec3::new(0.4, 0.3, 0.85).normalize(), seed }
    }

    /// Buildings where the given cameras look (about 12 m ahead of each), kept clear of
    /// every camera; the ground 1.7 m below the lowest camera.
    pub fn around_cameras(poses: &[Pose], seed: u64) -> World {
        let mut rng = Rng::new(seed);
        let cell = 7.0;
        let mut counts: std::collections::HashMap<(i64, i64), usize> = std::collections::HashMap::new();
        let finite: Vec<&Pose> = poses.iter().filter(|p| p.centre.length() < 1e5).collect();
        for p in &finite {
            let f = p.forward();
            let flat = DVec3::new(f.x, f.y, 0.0).normalize_or_zero();
            let look = p.centre + flat * 12.0;
            *counts.entry(((look.x / cell).floor() as i64, (look.y / cell).floor() as i64)).or_default() += 1;
        }
        let ground_z = finite.iter().map(|p| p.centre.z).fold(f64::INFINITY, f64::min) - 1.7;
        let ground_z = if ground_z.is_finite() { ground_z } else { 0.0 };
        let mut cells: Vec<((i64, i64), usize)> = counts.into_iter().collect();
        cells.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut buildings = Vec::new();
        for ((cx, cy), _) in cells.into_iter().take(48) {
            let (x0, y0) = (cx as f64 * cell + 0.5, cy as f64 * cell + 0.5);
            let (min, max) = (DVec3::new(x0, y0, ground_z), DVec3::new(x0 + cell - 1.0, y0 + cell - 1.0, ground_z + 5.0 + 12.0 * rng.unit()));
            let clear = finite.iter().all(|p| {
                let c = p.centre;
                c.x < min.x - 2.0 || c.x > max.x + 2.0 || c.y < min.y - 2.0 || c.y > max.y + 2.0
            });
            if clear {
                buildings.push(Building { min, max, texture: random_texture(&mut rng), seed: rng.next_u64() });
            }
        }
        World { buildings, ground_z, sun: DVec3::new(0.4, 0.3, 0.85).normalize(), seed }
    }

    /// The nearest surface along a ray, with its shaded colour under `light`.
    pub fn trace(&self, origin: DVec3, dir: DVec3, light: f64) -> Option<Hit> {
        let mut best: Option<(f64, DVec3, usize)> = None; // (t, normal, building or usize::MAX for ground)
        if dir.z < -1e-12 {
            let t = (self.ground_z - origin.z) / dir.z;
            if t > 0.0 {
                best = Some((t, DVec3::Z, usize::MAX));
            }
        }
        for (i, b) in self.buildings.iter().enumerate() {
            if let Some((t, n)) = slab(origin, dir, b.min, b.max) {
                if best.is_none_or(|(bt, _, _)| t < bt) {
                    best = Some((t, n, i));
                }
            }
        }
        let (t, normal, which) = best?;
        let p = origin + dir * t;
        let base = if which == usize::MAX {
            // Asphalt with lane marks every 10 m along x.
            let mark = (p.y.abs() < 0.08) && (p.x.rem_euclid(10.0) < 4.0);
            if mark {
                [0.85, 0.85, 0.8]
            } else {
                scale([0.35, 0.35, 0.37], 0.75 + 0.35 * value_noise(p.x * 3.0, p.y * 3.0, self.seed))
            }
        } else {
            let b = &self.buildings[which];
            // Facade coordinates: along the wall, and up from the ground.
            let u = if normal.x.abs() > 0.5 { p.y } else { p.x };
            b.texture.colour(u, p.z - b.min.z, b.seed)
        };
        let shade = (0.55 + 0.45 * normal.dot(self.sun).max(0.0)) * light;
        let c = scale(base, shade);
        Some(Hit { distance: t, point: p, colour: c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8) })
    }

    fn sky(&self, dir: DVec3, light: f64) -> [u8; 3] {
        let up = dir.z.clamp(0.0, 1.0);
        let c = scale(mix([0.85, 0.9, 0.97], [0.35, 0.55, 0.9], up.sqrt()), light.min(1.1));
        c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
    }
}

/// Ray / axis-aligned box: the entry distance and the face normal, if hit in front.
fn slab(o: DVec3, d: DVec3, min: DVec3, max: DVec3) -> Option<(f64, DVec3)> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    let mut normal = DVec3::ZERO;
    for axis in 0..3 {
        let (oa, da, lo, hi) = (o[axis], d[axis], min[axis], max[axis]);
        if da.abs() < 1e-12 {
            if oa < lo || oa > hi {
                return None;
            }
            continue;
        }
        let (mut near, mut far) = ((lo - oa) / da, (hi - oa) / da);
        let mut n = DVec3::ZERO;
        n[axis] = -da.signum();
        if near > far {
            std::mem::swap(&mut near, &mut far);
        }
        if near > t0 {
            t0 = near;
            normal = n;
        }
        t1 = t1.min(far);
        if t0 > t1 {
            return None;
        }
    }
    (t0 > 0.0 && normal != DVec3::ZERO).then_some((t0, normal))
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

/// A smooth walk along the street: position drifts sideways, heading swings around the
/// facade on the chosen side.
fn walk(seq_seed: u64, frames: usize, cfg: &SynthConfig) -> Vec<Pose> {
    let (swing, step, (x0, x1)) = (cfg.yaw_swing, cfg.step_m, cfg.start_x);
    let mut rng = Rng::new(seq_seed);
    let side = if rng.unit() < 0.5 { 1.0 } else { -1.0 };
    let start = x0 + (x1 - x0) * rng.unit();
    let speed = step * (0.77 + 0.46 * rng.unit());
    let (p1, p2, p3) = (rng.unit() * 6.28, rng.unit() * 6.28, rng.unit() * 6.28);
    (0..frames)
        .map(|i| {
            let s = i as f64;
            let c = DVec3::new(start + speed * s, 1.5 * (0.05 * s + p1).sin(), 1.6 + 0.1 * (0.11 * s + p2).sin());
            // Looking diagonally down the street at one side's facades, swinging by +-swing.
            let yaw = side * (std::f64::consts::FRAC_PI_2 - 0.5) + swing * (0.07 * s + p3).sin();
            look(c, yaw, 0.05 * (0.09 * s + p1).sin())
        })
        .collect()
}

/// Rounds a pose to what the dataset file stores (6 decimals) and parses it back as the
/// reader does, so frames are rendered with exactly the poses their files give.
fn as_written(p: &Pose) -> Pose {
    let q = wxyz(p.rotation);
    let r = |v: f64| format!("{v:.6}").parse::<f64>().expect("formatted number");
    Pose::new(DVec3::new(r(p.centre.x), r(p.centre.y), r(p.centre.z)), quat_wxyz(r(q[0]), r(q[1]), r(q[2]), r(q[3])).normalize())
}

/// Renders one frame: RGB8, row-major, one ray through each pixel's integer coordinates.
pub fn render(world: &World, pose: &Pose, cfg: &SynthConfig, light: f64) -> Vec<u8> {
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let (f, cx, cy) = (cfg.focal(), w as f64 / 2.0, h as f64 / 2.0);
    let camera_to_world = pose.rotation_matrix().transpose();
    let mut rgb = vec![0u8; w * h * 3];
    for v in 0..h {
        for u in 0..w {
            let dir = (camera_to_world * DVec3::new((u as f64 - cx) / f, (v as f64 - cy) / f, 1.0)).normalize();
            let c = world.trace(pose.centre, dir, light).map(|hit| hit.colour).unwrap_or_else(|| world.sky(dir, light));
            rgb[(v * w + u) * 3..(v * w + u) * 3 + 3].copy_from_slice(&c);
        }
    }
    rgb
}

/// What `generate` wrote.
#[derive(Debug, Clone)]
pub struct SynthSummary {
    pub train_frames: usize,
    pub test_frames: usize,
    pub points: usize,
    pub seconds: f64,
}

fn format_pose_line(out: &mut String, image: &str, p: &Pose) {
    let q = wxyz(p.rotation);
    let _ = writeln!(out, "{image} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6}", p.centre.x, p.centre.y, p.centre.z, q[0], q[1], q[2], q[3]);
}

/// The trajectories: (sequence name, split is test, poses).
fn trajectories(cfg: &SynthConfig) -> Result<Vec<(String, bool, Vec<Pose>)>> {
    if let Some(dir) = &cfg.poses {
        let mut out = Vec::new();
        for (file, test) in [("dataset_train.txt", false), ("dataset_test.txt", true)] {
            let frames: Vec<Frame> = read_pose_file(&dir.join(file))?;
            let mut seqs: std::collections::BTreeMap<String, Vec<&Frame>> = Default::default();
            for f in &frames {
                seqs.entry(f.sequence.clone()).or_default().push(f);
            }
            for (name, mut fs) in seqs {
                fs.sort_by(|a, b| a.image.cmp(&b.image));
                out.push((name, test, fs.iter().map(|f| f.pose).collect()));
            }
        }
        return Ok(out);
    }
    let total = cfg.train_sequences + cfg.test_sequences;
    Ok((0..total)
        .map(|s| (format!("seq{}", s + 1), s >= cfg.train_sequences, walk(cfg.seed.wrapping_mul(1000).wrapping_add(s as u64 + 1), cfg.frames_per_sequence, cfg)))
        .collect())
}

/// Writes a whole scene folder. Progress goes to `progress(done, total)`.
pub fn generate(out: &Path, cfg: &SynthConfig, mut progress: impl FnMut(usize, usize) + Send) -> Result<SynthSummary> {
    let started = std::time::Instant::now();
    if cfg.width < 16 || cfg.height < 16 {
        return Err(input_err(out, None, format!("frame size {}x{} is too small (16x16 at least)", cfg.width, cfg.height)));
    }
    let trajectories = trajectories(cfg)?;
    let all_poses: Vec<Pose> = trajectories.iter().flat_map(|(_, _, p)| p.iter().copied()).collect();
    let world = if cfg.poses.is_some() { World::around_cameras(&all_poses, cfg.seed) } else { World::street(cfg.seed, cfg.landmark_hues) };

    // Every frame: (sequence, frame number from 1, test?, pose as written, light).
    let mut jobs = Vec::new();
    for (si, (seq, test, poses)) in trajectories.iter().enumerate() {
        let light = 0.9 + 0.2 * hash3(si as i64, 7, cfg.seed);
        for (i, p) in poses.iter().enumerate() {
            jobs.push((seq.clone(), i + 1, *test, as_written(p), light));
        }
    }
    for (seq, _, _, _, _) in &jobs {
        std::fs::create_dir_all(out.join(seq)).map_err(|e| input_err(&out.join(seq), None, format!("cannot create folder: {e}")))?;
    }
    let total = jobs.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let progress = std::sync::Mutex::new(&mut progress);
    crate::workers::parallel_map(total, crate::workers::default_count().min(8), |i| {
        let (seq, n, _, pose, light) = &jobs[i];
        let rgb = render(&world, pose, cfg, *light);
        let path = out.join(seq).join(format!("frame{n:05}.png"));
        image::save_buffer(&path, &rgb, cfg.width, cfg.height, image::ExtendedColorType::Rgb8)
            .map_err(|e| input_err(&path, None, format!("cannot write: {e}")))?;
        let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        (progress.lock().unwrap())(d, total);
        Ok(())
    })?;

    let header = "Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n";
    let (mut train, mut test) = (String::from(header), String::from(header));
    for (seq, n, is_test, pose, _) in &jobs {
        format_pose_line(if *is_test { &mut test } else { &mut train }, &format!("{seq}/frame{n:05}.png"), pose);
    }
    crate::fsutil::write_atomic(&out.join("dataset_train.txt"), train.as_bytes())?;
    crate::fsutil::write_atomic(&out.join("dataset_test.txt"), test.as_bytes())?;

    // NVM: every camera with the focal, then points seen at pixel centres of random frames.
    let (f, cx, cy) = (cfg.focal(), cfg.width as f64 / 2.0, cfg.height as f64 / 2.0);
    let mut nvm = format!("NVM_V3\n\n{}\n", jobs.len());
    for (seq, n, _, pose, _) in &jobs {
        let q = wxyz(pose.rotation);
        let c = pose.centre;
        let _ = writeln!(nvm, "{seq}/frame{n:05}.jpg\t{f:.6} {:.9} {:.9} {:.9} {:.9} {:.6} {:.6} {:.6} 0 0", q[0], q[1], q[2], q[3], c.x, c.y, c.z);
    }
    let mut rng = Rng::new(cfg.seed ^ 0xA5A5);
    let mut points = String::new();
    let mut n_points = 0;
    for _ in 0..cfg.points * 4 {
        if n_points == cfg.points || jobs.is_empty() {
            break;
        }
        let frame = rng.below(jobs.len());
        let (u, v) = (rng.below(cfg.width as usize), rng.below(cfg.height as usize));
        let (_, _, _, pose, light) = &jobs[frame];
        let dir = (pose.rotation_matrix().transpose() * DVec3::new((u as f64 - cx) / f, (v as f64 - cy) / f, 1.0)).normalize();
        if let Some(hit) = world.trace(pose.centre, dir, *light) {
            let p = hit.point;
            let c = hit.colour;
            // One measurement: image index, feature index, position relative to the centre.
            let _ = writeln!(points, "{:.9} {:.9} {:.9} {} {} {} 1 {frame} {n_points} {:.3} {:.3}", p.x, p.y, p.z, c[0], c[1], c[2], u as f64 - cx, v as f64 - cy);
            n_points += 1;
        }
    }
    let _ = write!(nvm, "\n{n_points}\n{points}\n0\n");
    crate::fsutil::write_atomic(&out.join("reconstruction.nvm"), nvm.as_bytes())?;
    let train_frames = jobs.iter().filter(|j| !j.2).count();
    Ok(SynthSummary { train_frames, test_frames: jobs.len() - train_frames, points: n_points, seconds: started.elapsed().as_secs_f64() })
}

/// A 3D point of an NVM file with its colour and one measurement (frame index, pixel).
#[derive(Debug, Clone, PartialEq)]
pub struct NvmPoint {
    pub position: DVec3,
    pub colour: [u8; 3],
    pub frame: usize,
    /// Measured position relative to the image centre, pixels.
    pub offset: (f64, f64),
}

/// Reads the points section of an NVM file written by `generate` (first measurement only).
pub fn read_nvm_points(path: &Path) -> Result<(Vec<String>, Vec<NvmPoint>)> {
    let text = std::fs::read_to_string(path).map_err(|e| input_err(path, None, format!("cannot read: {e}")))?;
    let lines: Vec<&str> = text.lines().collect();
    let mut i = 1;
    while i < lines.len() && lines[i].trim().is_empty() {
        i += 1;
    }
    let bad = |line: usize, what: &str| input_err(path, Some(line + 1), what.to_string());
    let cameras: usize = lines.get(i).and_then(|l| l.trim().parse().ok()).ok_or_else(|| bad(i, "expected the camera count"))?;
    let names: Vec<String> = lines[i + 1..i + 1 + cameras].iter().map(|l| l.split_whitespace().next().unwrap_or("").to_string()).collect();
    i += 1 + cameras;
    while i < lines.len() && lines[i].trim().is_empty() {
        i += 1;
    }
    let count: usize = lines.get(i).and_then(|l| l.trim().parse().ok()).ok_or_else(|| bad(i, "expected the point count"))?;
    let mut pts = Vec::with_capacity(count);
    for k in 0..count {
        let line = i + 1 + k;
        let f: Vec<&str> = lines.get(line).ok_or_else(|| bad(line, "file ends inside the points"))?.split_whitespace().collect();
        let num = |j: usize| f.get(j).and_then(|s| s.parse::<f64>().ok()).ok_or_else(|| bad(line, "malformed point"));
        pts.push(NvmPoint {
            position: DVec3::new(num(0)?, num(1)?, num(2)?),
            colour: [num(3)? as u8, num(4)? as u8, num(5)? as u8],
            frame: num(7)? as usize,
            offset: (num(9)?, num(10)?),
        });
    }
    Ok((names, pts))
}
