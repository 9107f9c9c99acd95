//! Synthetic scenes in exactly the Cambridge Landmarks layout, so that every training,
//! evaluation and baseline path can run without the real images: frames
//! `seqN/frameNNNNN.png`, `dataset_train.txt` and `dataset_test.txt` on different
//! sequences, `reconstruction.nvm` with each camera's focal length and 3D points seen in
//! the frames, and `pair_kinds.txt`, what makes each candidate pair hard (kinds.rs).
//!
//! The scene is a street of box buildings whose walls carry photo-like facades (facade.rs:
//! brick, stone, render, shopfronts, windows that all differ, signs, posters, ivy,
//! weathering), with a known minority of hard cases (bare walls, curtain walls of
//! identical windows), lamp posts, asphalt, kerbs and paving, and a sky with clouds
//! (world.rs). Frames are rendered without aliasing (textures filtered to each pixel's
//! footprint, edges supersampled) and developed through a sensor model: exposure and white
//! balance per sequence, lens blur, vignetting, noise (camera.rs). Walks keep the facades
//! in view, and some glance aside (strong turns). With `poses`, frames follow the
//! trajectories of a real scene's pose files and the buildings are placed where those
//! cameras look. Test frames can be rendered at the real frame size (`test_size`) while
//! training frames stay at the 256-short-side size the network reads. Everything is a pure
//! function of the seed, so a scene is reproducible.

pub mod camera;
pub mod facade;
pub mod kinds;
pub mod noise;
pub mod upright;
pub mod world;

pub use camera::look;
pub use world::{HardCases, World};

use super::cambridge::{read_pose_file, Frame};
use crate::rng::Rng;
use crate::error::{input_err, Result};
use crate::geometry::{quat_wxyz, wxyz, Pose};
use camera::{Camera, Sensor};
use glam::DVec3;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq)]
pub struct SynthConfig {
    pub seed: u64,
    /// Frame size of the training (and validation) frames.
    pub width: u32,
    pub height: u32,
    /// The test frames' size, when it differs (the real frames' 1920x1080, so the
    /// classical baseline's full mode sees what the paper's SURFFull saw).
    pub test_size: Option<(u32, u32)>,
    /// Horizontal field of view in degrees (sets the focal length at each size).
    pub fov_deg: f64,
    pub train_sequences: usize,
    pub test_sequences: usize,
    pub frames_per_sequence: usize,
    /// 3D points written to the NVM file.
    pub points: usize,
    /// A scene folder whose pose files give the trajectories instead of generated walks.
    pub poses: Option<PathBuf>,
    /// Colour each street building by its place along the street, so where a view is can
    /// be read from its colours (a cue a small network trained for minutes can learn).
    pub landmark_hues: bool,
    /// Shares of buildings that are bare walls and curtain walls (the hard cases).
    pub hard: HardCases,
    /// Amplitude (radians) of the heading's swing along a generated walk, and how fast it
    /// swings (radians of its phase per frame): the rate sets how far paired frames turn,
    /// the amplitude how many headings a place is seen from.
    pub yaw_swing: f64,
    pub yaw_rate: f64,
    /// Amplitude (metres) of a walk's sideways drift.
    pub lateral_m: f64,
    /// Share of walks that glance aside once (a turn of 32-42 degrees and back).
    pub glances: f64,
    /// Mean distance between consecutive frames of a walk (metres; each walk draws its
    /// speed within +-23 % of it).
    pub step_m: f64,
    /// The range a walk's start is drawn from, along the street (metres).
    pub start_x: (f64, f64),
    /// Walks through the stretch of street that holds the hard cases (a bare wall, then a
    /// curtain wall, on the +y side): the last `.0` training walks and the last `.1` test
    /// walks start in `hard_start_x` instead, on that side, the test ones with a glance.
    /// With any, the street places its hard cases there and nowhere else (`World::street`).
    pub hard_walks: (usize, usize),
    pub hard_start_x: (f64, f64),
    /// Frames of a test walk, when it differs from `frames_per_sequence`.
    pub test_frames_per_sequence: Option<usize>,
    /// Develop frames through the sensor model (exposure, blur, vignetting, noise); off,
    /// the frame is the rendered radiance through the tone curve.
    pub sensor: bool,
}

impl Default for SynthConfig {
    fn default() -> SynthConfig {
        SynthConfig {
            seed: 1,
            width: 455,
            height: 256,
            test_size: None,
            fov_deg: 60.0,
            train_sequences: 3,
            test_sequences: 2,
            frames_per_sequence: 60,
            points: 2000,
            poses: None,
            landmark_hues: false,
            hard: HardCases { textureless: 0.12, repetitive: 0.12 },
            yaw_swing: 0.4,
            yaw_rate: 0.07,
            lateral_m: 1.5,
            glances: 0.0,
            step_m: 0.65,
            start_x: (-30.0, -10.0),
            hard_walks: (0, 0),
            hard_start_x: (14.0, 18.0),
            test_frames_per_sequence: None,
            sensor: true,
        }
    }
}

impl SynthConfig {
    /// The scene of the built-in job (`rpnet-gpu train` with no scene): many short walks
    /// over one stretch of street (as a landmark's sequences cover one place), so the
    /// training split sees both sides and the test walks pass where training walks went;
    /// headings swing by up to +-20 degrees, so paired frames turn by up to about 10
    /// degrees; frames 0.6 m apart, so the pair rule's partners (6-20 frames on) are 3.6-12 m
    /// apart, as far as in the Cambridge scenes (ShopFacade's median test pair: 7.1 m);
    /// a fourth test walk (and three training walks) pass the hard cases further along,
    /// one glancing aside; test frames at 1920x1080. How this was chosen (walks, swing,
    /// step against the test medians): docs/EXPERIMENTS.md.
    pub fn builtin() -> SynthConfig {
        SynthConfig {
            train_sequences: 32,
            test_sequences: 4,
            frames_per_sequence: 30,
            test_frames_per_sequence: Some(24),
            test_size: Some((1920, 1080)),
            landmark_hues: true,
            hard: HardCases { textureless: 0.0, repetitive: 0.0 },
            yaw_swing: 0.35,
            yaw_rate: 0.14,
            lateral_m: 0.75,
            glances: 0.0,
            step_m: 0.6,
            start_x: (-22.0, -18.0),
            hard_walks: (3, 1),
            hard_start_x: (12.0, 14.0),
            ..SynthConfig::default()
        }
    }

    /// Rejects settings that cannot be rendered, naming the option where there is one.
    pub fn check(&self) -> std::result::Result<(), String> {
        for (what, (w, h)) in [("frame", (self.width, self.height)), ("test frame", self.size(true))] {
            if w < 16 || h < 16 {
                return Err(format!("{what} size {w}x{h} is too small (16x16 at least)"));
            }
            if w > MAX_SIDE || h > MAX_SIDE {
                return Err(format!("{what} size {w}x{h} is too large ({MAX_SIDE} pixels a side at most)"));
            }
        }
        if !(self.fov_deg > 1.0 && self.fov_deg < 170.0) {
            return Err(format!("field of view {} deg must lie in (1, 170)", self.fov_deg));
        }
        for (option, value, range) in [
            ("--step", self.step_m, (1e-3, 10.0)),
            ("--yaw-swing", self.yaw_swing, (0.0, 1.5)),
            ("--yaw-rate", self.yaw_rate, (0.0, 3.2)),
            ("--lateral", self.lateral_m, (0.0, 5.0)),
        ] {
            if !(value >= range.0 && value <= range.1) {
                return Err(format!("{option} {value} must lie in [{}, {}]", range.0, range.1));
            }
        }
        Ok(())
    }

    /// The focal length (pixels) at a frame width.
    pub fn focal_at(&self, width: u32) -> f64 {
        width as f64 / 2.0 / (self.fov_deg.to_radians() / 2.0).tan()
    }

    pub fn focal(&self) -> f64 {
        self.focal_at(self.width)
    }

    /// The frame size of a split.
    pub fn size(&self, test: bool) -> (u32, u32) {
        match (test, self.test_size) {
            (true, Some(s)) => s,
            _ => (self.width, self.height),
        }
    }
}

/// The largest frame side `generate` accepts (a frame is rendered in memory at f64).
pub const MAX_SIDE: u32 = 8192;

/// The range random phases are drawn from. Not TAU: every scene rendered so far (and every
/// result measured on one) drew its walks' and exposures' phases with this value.
#[allow(clippy::approx_constant)]
const PHASE_RANGE: f64 = 6.28;

/// What kind of walk a sequence is.
#[derive(Debug, Clone, Copy)]
struct WalkPlan {
    frames: usize,
    /// Looking at the +y (1) or -y (-1) side.
    side: f64,
    start_x: (f64, f64),
    /// Turn aside once, whatever the draw.
    glance: bool,
    /// Of the configured heading swing (the hard walks keep a steadier heading, so their
    /// strong turns are the glance's).
    swing: f64,
}

/// The plan of every generated walk: training walks then test walks; the normal ones
/// alternate sides, the hard ones look at the hard cases' side.
fn walk_plans(cfg: &SynthConfig) -> Vec<(bool, WalkPlan)> {
    let (hard_train, hard_test) = (cfg.hard_walks.0.min(cfg.train_sequences), cfg.hard_walks.1.min(cfg.test_sequences));
    let mut plans = Vec::new();
    for (test, count, hard, frames) in [
        (false, cfg.train_sequences, hard_train, cfg.frames_per_sequence),
        (true, cfg.test_sequences, hard_test, cfg.test_frames_per_sequence.unwrap_or(cfg.frames_per_sequence)),
    ] {
        for i in 0..count {
            let plan = if i >= count - hard {
                WalkPlan { frames, side: 1.0, start_x: cfg.hard_start_x, glance: test, swing: 0.4 }
            } else {
                WalkPlan { frames, side: if i % 2 == 0 { 1.0 } else { -1.0 }, start_x: cfg.start_x, glance: false, swing: 1.0 }
            };
            plans.push((test, plan));
        }
    }
    plans
}

/// A smooth walk along the street looking at the facades of one side: position drifts
/// sideways, heading swings, and a glance (drawn, or planned) turns it aside and back.
fn walk(seq_seed: u64, plan: WalkPlan, cfg: &SynthConfig) -> Vec<Pose> {
    let (swing, step, (x0, x1), frames, side) = (cfg.yaw_swing * plan.swing, cfg.step_m, plan.start_x, plan.frames, plan.side);
    let mut rng = Rng::new(seq_seed);
    let _ = rng.unit();
    let glance = plan.glance;
    let start = x0 + (x1 - x0) * rng.unit();
    let speed = step * (0.77 + 0.46 * rng.unit());
    let (p1, p2, p3) = (rng.unit() * PHASE_RANGE, rng.unit() * PHASE_RANGE, rng.unit() * PHASE_RANGE);
    // A glance: a bump of the heading centred on one frame, about 12 frames wide.
    let glance = (rng.unit() < cfg.glances || glance).then(|| {
        let at = frames as f64 * (0.25 + 0.5 * rng.unit());
        let amount = (32.0 + 10.0 * rng.unit()).to_radians() * if rng.unit() < 0.5 { 1.0 } else { -1.0 };
        (at, amount)
    });
    (0..frames)
        .map(|i| {
            let s = i as f64;
            let c = DVec3::new(start + speed * s, cfg.lateral_m * (0.05 * s + p1).sin(), 1.6 + 0.1 * (0.11 * s + p2).sin());
            // Looking diagonally down the street at one side's facades, swinging by +-swing.
            let bump = glance.map_or(0.0, |(at, amount)| amount * (-((s - at) / 3.0).powi(2)).exp());
            let yaw = side * (std::f64::consts::FRAC_PI_2 - 0.5) + swing * (cfg.yaw_rate * s + p3).sin() + bump;
            look(c, yaw, 0.07 + 0.05 * (0.09 * s + p1).sin())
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

/// Renders one frame: RGB8, row-major, `supersampling` as in `camera::render_radiance`.
pub fn render(world: &World, cam: &Camera, sensor: Option<&Sensor>, supersampling: bool) -> Vec<u8> {
    let radiance = camera::render_radiance(world, cam, 1.0, supersampling);
    let plain = Sensor { exposure: 1.0, white: [1.0; 3], blur_px: 0.0, vignetting: 0.0, noise: 0.0, seed: 0 };
    camera::develop(radiance, cam.width as usize, cam.height as usize, sensor.unwrap_or(&plain))
}

/// What `generate` wrote.
#[derive(Debug, Clone)]
pub struct SynthSummary {
    pub train_frames: usize,
    pub test_frames: usize,
    pub points: usize,
    /// Test pairs of each kind among the pair rule's candidates (one order).
    pub test_kinds: Vec<(kinds::PairKind, usize)>,
    /// Files derived from an earlier scene in the folder, removed (pair lists, mean images).
    pub removed_stale: Vec<PathBuf>,
    pub seconds: f64,
    /// For a pose file's trajectories, the world frame found from its cameras.
    pub world_frame: Option<upright::WorldFrame>,
    /// How much facade the test frames show.
    pub facades: FacadeView,
}

/// How much of the test frames' views falls on facades (not sky, ground or posts): a
/// render in which some test frame sees none is no scene to test on (an upside-down or
/// turned world, a trajectory off the street).
#[derive(Debug, Clone, Default)]
pub struct FacadeView {
    /// The test frames, and those under `FACADE_MIN_SHARE`.
    pub frames: usize,
    pub bare: Vec<String>,
    /// The smallest share and its frame.
    pub least: Option<(f64, String)>,
}

/// A test frame showing less facade than this is reported (`FacadeView::bare`).
pub const FACADE_MIN_SHARE: f64 = 0.05;

/// The share of a 32x18 grid of a camera's rays that meet a wall.
fn facade_share(world: &World, cam: &Camera) -> f64 {
    let to_world = cam.pose.rotation_matrix().transpose();
    let (nx, ny) = (32, 18);
    let mut walls = 0;
    for j in 0..ny {
        for i in 0..nx {
            let (u, v) = ((i as f64 + 0.5) * cam.width as f64 / nx as f64, (j as f64 + 0.5) * cam.height as f64 / ny as f64);
            if let Some((_, _, world::Object::Wall(..))) = world.intersect(cam.pose.centre, cam.ray(&to_world, u, v)) {
                walls += 1;
            }
        }
    }
    walls as f64 / (nx * ny) as f64
}

fn format_pose_line(out: &mut String, image: &str, p: &Pose) {
    let q = wxyz(p.rotation);
    let _ = writeln!(out, "{image} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6} {:.6}", p.centre.x, p.centre.y, p.centre.z, q[0], q[1], q[2], q[3]);
}

/// One sequence to render: its name, whether it is a test sequence, and its frames' names
/// (relative to the scene) and poses.
struct Trajectory {
    sequence: String,
    test: bool,
    frames: Vec<(String, Pose)>,
}

/// A pose file's frame name as a rendered frame's: the same path, as a PNG.
fn rendered_name(image: &str) -> String {
    match image.rsplit_once('.') {
        Some((stem, ext)) if !ext.contains('/') && !ext.eq_ignore_ascii_case("png") => format!("{stem}.png"),
        Some(_) => image.to_string(),
        None => format!("{image}.png"),
    }
}

/// The trajectories to render: a pose file's sequences, each frame keeping its name (so
/// the authors' split, which names frames, points at the poses they had), or generated walks.
fn trajectories(cfg: &SynthConfig) -> Result<Vec<Trajectory>> {
    if let Some(dir) = &cfg.poses {
        let mut out = Vec::new();
        let mut listed: std::collections::HashMap<String, (PathBuf, usize)> = Default::default();
        for (file, test) in [("dataset_train.txt", false), ("dataset_test.txt", true)] {
            let path = dir.join(file);
            let frames: Vec<Frame> = read_pose_file(&path)?;
            let mut seqs: std::collections::BTreeMap<String, Vec<&Frame>> = Default::default();
            for (i, f) in frames.iter().enumerate() {
                let name = rendered_name(&f.image);
                let (source, line) = f.source.clone().unwrap_or((path.clone(), i + 1));
                if let Some((first, first_line)) = listed.insert(name.clone(), (source.clone(), line)) {
                    return Err(input_err(&source, Some(line), format!("{} is listed again (first at {}:{first_line}): a frame has one pose", f.image, first.display())));
                }
                seqs.entry(f.sequence.clone()).or_default().push(f);
            }
            for (name, mut fs) in seqs {
                fs.sort_by(|a, b| a.image.cmp(&b.image));
                out.push(Trajectory { sequence: name, test, frames: fs.iter().map(|f| (rendered_name(&f.image), f.pose)).collect() });
            }
        }
        return Ok(out);
    }
    // Each walk's seed comes from its place in its own split, so more training walks leave
    // the test walks as they were.
    Ok(walk_plans(cfg)
        .into_iter()
        .enumerate()
        .map(|(s, (test, plan))| {
            let index = if test { 500 + s - cfg.train_sequences } else { s };
            let sequence = format!("seq{}", s + 1);
            let poses = walk(cfg.seed.wrapping_mul(1000).wrapping_add(index as u64 + 1), plan, cfg);
            let frames = poses.into_iter().enumerate().map(|(i, p)| (format!("{sequence}/frame{:05}.png", i + 1), p)).collect();
            Trajectory { sequence, test, frames }
        })
        .collect())
}

/// One frame to render.
struct Job {
    sequence: String,
    /// Its path in the scene.
    image: String,
    test: bool,
    /// The camera in the world that is rendered (`upright::WorldFrame`'s canonical one
    /// for a pose file's trajectories).
    camera: Camera,
    /// Its pose as the scene's pose files give it (the pose file's own world).
    written: Pose,
    sensor: Sensor,
}

impl Job {
    fn image(&self) -> String {
        self.image.clone()
    }
}

/// The sensor of each frame: a sequence's exposure and white balance (drawn once), a slow
/// drift of the exposure along it, and blur and noise at the scale of the frame (a frame
/// of 455x256 is what a 1920x1080 one looks like resized: sharper, less noisy).
fn sensor_for(cfg: &SynthConfig, sequence: usize, frame: usize, width: u32) -> Sensor {
    let mut rng = Rng::new(cfg.seed ^ 0x5e05 ^ (sequence as u64).wrapping_mul(0x9E37));
    let exposure = (0.15 * (rng.unit() - 0.5) * 2.0).exp();
    let white = [1.0 + 0.08 * (rng.unit() - 0.5), 1.0, 1.0 + 0.08 * (rng.unit() - 0.5)];
    let phase = rng.unit() * PHASE_RANGE;
    let drift = 1.0 + 0.04 * (0.15 * frame as f64 + phase).sin();
    let scale = width as f64 / 1920.0;
    if !cfg.sensor {
        return Sensor { exposure: 1.0, white: [1.0; 3], blur_px: 0.0, vignetting: 0.0, noise: 0.0, seed: 0 };
    }
    Sensor {
        exposure: exposure * drift,
        white,
        blur_px: 0.7 * scale,
        vignetting: 0.18,
        noise: (2.0 * scale).max(0.6),
        seed: cfg.seed.wrapping_mul(31).wrapping_add((sequence * 100_000 + frame) as u64),
    }
}

/// Files derived from a scene's frames and poses; a new render makes them stale.
fn stale_files(out: &Path) -> Vec<PathBuf> {
    // The authors' split files count only in an earlier render (copied there by `synth
    // --authors-split`); in a scene of photos written over with --force they are the user's.
    let mut lists = crate::data::scene_pairs::PAIR_LISTS[0].1.to_vec();
    if out.join(kinds::FILE).exists() {
        lists.extend(crate::data::scene_pairs::AUTHORS_SPLIT);
    }
    let mut stale: Vec<PathBuf> = lists.iter().map(|f| out.join(f)).filter(|p| p.exists()).collect();
    if let Ok(entries) = std::fs::read_dir(out) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with("mean_image_") && name.ends_with(".bin") {
                stale.push(e.path());
            }
        }
    }
    stale.sort();
    stale
}

/// Writes a whole scene folder. Progress goes to `progress(done, total)` (frames).
pub fn generate(out: &Path, cfg: &SynthConfig, mut progress: impl FnMut(usize, usize) + Send) -> Result<SynthSummary> {
    let started = std::time::Instant::now();
    cfg.check().map_err(|e| input_err(out, None, e))?;
    let trajectories = trajectories(cfg)?;
    // A pose file's world is turned upright from its cameras (its up axis may be any);
    // generated walks are built upright.
    let written: Vec<Pose> = trajectories.iter().flat_map(|t| t.frames.iter().map(|(_, p)| as_written(p))).collect();
    let world_frame = match &cfg.poses {
        Some(dir) => Some(upright::WorldFrame::of_cameras(&written).map_err(|e| input_err(&dir.join("dataset_train.txt"), None, e))?),
        None => None,
    };
    let rendered = |p: &Pose| world_frame.map_or(*p, |f| f.to_canonical(p));
    let world = if cfg.poses.is_some() {
        World::around_cameras(&written.iter().map(rendered).collect::<Vec<_>>(), cfg.seed, cfg.hard)
    } else {
        World::street(cfg.seed, cfg.landmark_hues, cfg.hard, cfg.hard_walks.0 + cfg.hard_walks.1 > 0)
    };

    let mut jobs = Vec::new();
    for (si, t) in trajectories.iter().enumerate() {
        let (width, height) = cfg.size(t.test);
        for (i, (image, p)) in t.frames.iter().enumerate() {
            let written = as_written(p);
            let camera = Camera { pose: rendered(&written), width, height, focal: cfg.focal_at(width) };
            jobs.push(Job { sequence: t.sequence.clone(), image: image.clone(), test: t.test, camera, written, sensor: sensor_for(cfg, si, i, width) });
        }
    }
    for job in &jobs {
        let dir = out.join(&job.sequence);
        std::fs::create_dir_all(&dir).map_err(|e| input_err(&dir, None, format!("cannot create folder: {e}")))?;
    }
    let removed_stale = stale_files(out);
    for f in &removed_stale {
        std::fs::remove_file(f).map_err(|e| input_err(f, None, format!("cannot remove a file of the earlier scene: {e}")))?;
    }
    let total = jobs.len();
    let per_frame = cfg.points.div_ceil(total.max(1));
    let done = std::sync::atomic::AtomicUsize::new(0);
    let progress = std::sync::Mutex::new(&mut progress);
    // Each frame: render, develop, save, and pick the NVM points seen in it.
    let points = crate::workers::parallel_map(total, crate::workers::default_count().min(8), |i| {
        let job = &jobs[i];
        let cam = &job.camera;
        let rgb = render(&world, cam, Some(&job.sensor), true);
        let path = out.join(job.image());
        save_png(&path, &rgb, cam.width, cam.height)?;
        let mut rng = Rng::new(cfg.seed ^ 0xA5A5 ^ (i as u64).wrapping_mul(0x2545F491));
        let to_world = cam.pose.rotation_matrix().transpose();
        let mut seen = Vec::new();
        for _ in 0..per_frame * 4 {
            if seen.len() == per_frame {
                break;
            }
            let (u, v) = (rng.below(cam.width as usize), rng.below(cam.height as usize));
            if let Some((t, _, _)) = world.intersect(cam.pose.centre, cam.ray(&to_world, u as f64, v as f64)) {
                let p = cam.pose.centre + cam.ray(&to_world, u as f64, v as f64) * t;
                let k = (v * cam.width as usize + u) * 3;
                seen.push((p, [rgb[k], rgb[k + 1], rgb[k + 2]], u, v));
            }
        }
        let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        (progress.lock().unwrap())(d, total);
        Ok(seen)
    })?;

    let header = "Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n";
    let (mut train, mut test) = (String::from(header), String::from(header));
    for job in &jobs {
        format_pose_line(if job.test { &mut test } else { &mut train }, &job.image(), &job.written);
    }
    crate::fsutil::write_atomic(&out.join("dataset_train.txt"), train.as_bytes())?;
    crate::fsutil::write_atomic(&out.join("dataset_test.txt"), test.as_bytes())?;

    // NVM: every camera with its focal, then points seen at pixel centres of the frames.
    let mut nvm = format!("NVM_V3\n\n{}\n", jobs.len());
    for job in &jobs {
        crate::data::cambridge::nvm_camera_line(&mut nvm, &job.image(), job.camera.focal, &job.written);
    }
    let mut lines = String::new();
    let mut n_points = 0;
    'frames: for (frame, seen) in points.iter().enumerate() {
        let cam = &jobs[frame].camera;
        let (cx, cy) = (cam.width as f64 / 2.0, cam.height as f64 / 2.0);
        for (p, c, u, v) in seen {
            if n_points == cfg.points {
                break 'frames;
            }
            // In the pose file's world, as the cameras are.
            let p = world_frame.map_or(*p, |f| f.point_from_canonical(*p));
            // One measurement: image index, feature index, position relative to the centre.
            let _ = writeln!(lines, "{:.9} {:.9} {:.9} {} {} {} 1 {frame} {n_points} {:.3} {:.3}", p.x, p.y, p.z, c[0], c[1], c[2], *u as f64 - cx, *v as f64 - cy);
            n_points += 1;
        }
    }
    let _ = write!(nvm, "\n{n_points}\n{lines}\n0\n");
    crate::fsutil::write_atomic(&out.join("reconstruction.nvm"), nvm.as_bytes())?;

    let frames: Vec<(String, String, Camera)> = jobs.iter().map(|j| (j.image(), j.sequence.clone(), j.camera)).collect();
    let records = kinds::classify(&world, &frames, crate::workers::default_count())?;
    kinds::write(&out.join(kinds::FILE), &records)?;
    let test_images: std::collections::HashSet<String> = jobs.iter().filter(|j| j.test).map(|j| j.image()).collect();
    let test_kinds = kinds::ALL_KINDS
        .iter()
        .map(|&k| (k, records.iter().filter(|r| r.kind == k && r.image_a < r.image_b && test_images.contains(&r.image_a)).count()))
        .collect();
    let train_frames = jobs.iter().filter(|j| !j.test).count();
    let mut facades = FacadeView::default();
    for job in jobs.iter().filter(|j| j.test) {
        let share = facade_share(&world, &job.camera);
        facades.frames += 1;
        if share < FACADE_MIN_SHARE {
            facades.bare.push(job.image());
        }
        if facades.least.as_ref().is_none_or(|(s, _)| share < *s) {
            facades.least = Some((share, job.image()));
        }
    }
    Ok(SynthSummary {
        train_frames,
        test_frames: jobs.len() - train_frames,
        points: n_points,
        test_kinds,
        removed_stale,
        seconds: started.elapsed().as_secs_f64(),
        world_frame,
        facades,
    })
}

/// PNG with fast compression: frames of photo-like detail compress poorly whatever the
/// level, and the default level takes longer than rendering a full-size frame.
fn save_png(path: &Path, rgb: &[u8], width: u32, height: u32) -> Result<()> {
    use image::ImageEncoder;
    let file = std::fs::File::create(path).map_err(|e| input_err(path, None, format!("cannot write: {e}")))?;
    let encoder = image::codecs::png::PngEncoder::new_with_quality(std::io::BufWriter::new(file), image::codecs::png::CompressionType::Fast, image::codecs::png::FilterType::Adaptive);
    encoder.write_image(rgb, width, height, image::ExtendedColorType::Rgb8).map_err(|e| input_err(path, None, format!("cannot write: {e}")))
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

