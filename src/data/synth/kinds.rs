//! The kind of each pair of frames a synthetic scene holds, from its geometry: how much the
//! two views overlap, how far the camera turned, and what the shared part of the view is
//! made of (bare walls, repeated window grids). Written beside the scene as
//! `pair_kinds.txt`, one line per candidate pair of the pair rule (both orders), so results
//! can be split by kind whichever pairs a list draws.

use super::camera::Camera;
use super::facade::SurfaceClass;
use super::world::World;
use crate::data::pairs::{MAX_OFFSET, MIN_OFFSET};
use crate::error::{input_err, Result};
use crate::geometry::{relative_pose, rotation_angle_deg};
use glam::DVec3;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

pub const FILE: &str = "pair_kinds.txt";

/// What makes a pair hard for keypoints, if anything.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PairKind {
    Easy,
    /// Most of what both views share is bare wall.
    Textureless,
    /// Most of what both views share is a grid of identical windows.
    Repetitive,
    /// The camera turned by more than `STRONG_TURN_DEG`.
    StrongTurn,
    /// Less than `LOW_OVERLAP` of either view is seen by the other.
    LowOverlap,
}

pub const ALL_KINDS: [PairKind; 5] = [PairKind::Easy, PairKind::Textureless, PairKind::Repetitive, PairKind::StrongTurn, PairKind::LowOverlap];
pub const STRONG_TURN_DEG: f64 = 30.0;
pub const LOW_OVERLAP: f64 = 0.35;
/// Share of the shared view above which a pair is textureless or repetitive.
pub const HARD_SURFACE: f64 = 0.4;

impl PairKind {
    pub fn name(self) -> &'static str {
        match self {
            PairKind::Easy => "easy",
            PairKind::Textureless => "textureless",
            PairKind::Repetitive => "repetitive",
            PairKind::StrongTurn => "strong-turn",
            PairKind::LowOverlap => "low-overlap",
        }
    }

    pub fn parse(s: &str) -> Option<PairKind> {
        ALL_KINDS.into_iter().find(|k| k.name() == s)
    }
}

/// One pair's measurements and its kind.
#[derive(Debug, Clone, PartialEq)]
pub struct PairKindRecord {
    pub image_a: String,
    pub image_b: String,
    pub kind: PairKind,
    /// The smaller of the two shares of a view's surface points seen by the other camera.
    pub overlap: f64,
    /// Shares of the shared surface points on bare walls and on window grids.
    pub textureless: f64,
    pub repetitive: f64,
    pub rotation_deg: f64,
}

/// The kind from the measurements, the cause before its effects: a strong turn also
/// leaves little overlap.
pub fn kind_of(overlap: f64, rotation_deg: f64, textureless: f64, repetitive: f64) -> PairKind {
    if rotation_deg > STRONG_TURN_DEG {
        PairKind::StrongTurn
    } else if overlap < LOW_OVERLAP {
        PairKind::LowOverlap
    } else if textureless >= HARD_SURFACE {
        PairKind::Textureless
    } else if repetitive >= HARD_SURFACE {
        PairKind::Repetitive
    } else {
        PairKind::Easy
    }
}

/// Surface points seen through a grid of a frame's pixels.
pub struct Footprint {
    points: Vec<(DVec3, SurfaceClass)>,
}

const GRID: (usize, usize) = (40, 24);

/// What a camera sees at a grid of its pixels.
pub fn footprint(world: &World, cam: &Camera) -> Footprint {
    let to_world = cam.pose.rotation_matrix().transpose();
    let mut points = Vec::with_capacity(GRID.0 * GRID.1);
    for j in 0..GRID.1 {
        for i in 0..GRID.0 {
            let (x, y) = ((i as f64 + 0.5) / GRID.0 as f64 * cam.width as f64, (j as f64 + 0.5) / GRID.1 as f64 * cam.height as f64);
            let dir = cam.ray(&to_world, x, y);
            if let Some((t, _, object)) = world.intersect(cam.pose.centre, dir) {
                points.push((cam.pose.centre + dir * t, world.class_of(object)));
            }
        }
    }
    Footprint { points }
}

/// Is a world point seen by the camera: inside its image and not hidden?
fn visible(world: &World, cam: &Camera, p: DVec3) -> bool {
    let Some((x, y)) = cam.project(p) else { return false };
    if !(0.0..cam.width as f64).contains(&x) || !(0.0..cam.height as f64).contains(&y) {
        return false;
    }
    let d = p - cam.pose.centre;
    let dist = d.length();
    match world.intersect(cam.pose.centre, d / dist) {
        Some((t, _, _)) => t > dist * 0.99 - 0.05,
        None => true,
    }
}

/// Measures one pair (a seen from camera a, b from camera b).
pub fn measure(world: &World, a: (&Camera, &Footprint), b: (&Camera, &Footprint)) -> (f64, f64, f64) {
    let mut shared = Vec::new();
    let mut share = |from: &Footprint, to: &Camera| {
        let seen: Vec<SurfaceClass> = from.points.iter().filter(|(p, _)| visible(world, to, *p)).map(|(_, c)| *c).collect();
        let s = seen.len() as f64 / from.points.len().max(1) as f64;
        shared.extend(seen);
        s
    };
    let overlap = share(a.1, b.0).min(share(b.1, a.0));
    let n = shared.len().max(1) as f64;
    let of = |c: SurfaceClass| shared.iter().filter(|s| **s == c).count() as f64 / n;
    (overlap, of(SurfaceClass::Textureless), of(SurfaceClass::Repetitive))
}

/// Every candidate pair of the pair rule in each sequence (frames in name order), both
/// orders, with its kind. `frames`: (image name, sequence, camera).
pub fn classify(world: &World, frames: &[(String, String, Camera)], workers: usize) -> Result<Vec<PairKindRecord>> {
    let prints = crate::workers::parallel_map(frames.len(), workers, |i| Ok(footprint(world, &frames[i].2)))?;
    let mut by_seq: std::collections::BTreeMap<&str, Vec<usize>> = Default::default();
    for (i, f) in frames.iter().enumerate() {
        by_seq.entry(f.1.as_str()).or_default().push(i);
    }
    let mut candidates = Vec::new();
    for group in by_seq.values_mut() {
        group.sort_by(|&a, &b| frames[a].0.cmp(&frames[b].0));
        for (ia, &a) in group.iter().enumerate() {
            for off in MIN_OFFSET..=MAX_OFFSET {
                if let Some(&b) = group.get(ia + off) {
                    candidates.push((a, b));
                }
            }
        }
    }
    let measured = crate::workers::parallel_map(candidates.len(), workers, |k| {
        let (a, b) = candidates[k];
        let (ca, cb) = (&frames[a].2, &frames[b].2);
        Ok((measure(world, (ca, &prints[a]), (cb, &prints[b])), rotation_angle_deg(relative_pose(&ca.pose, &cb.pose).1)))
    })?;
    let mut out = Vec::with_capacity(2 * candidates.len());
    for (&(a, b), &((overlap, textureless, repetitive), rotation_deg)) in candidates.iter().zip(&measured) {
        let kind = kind_of(overlap, rotation_deg, textureless, repetitive);
        for (x, y) in [(a, b), (b, a)] {
            out.push(PairKindRecord { image_a: frames[x].0.clone(), image_b: frames[y].0.clone(), kind, overlap, textureless, repetitive, rotation_deg });
        }
    }
    Ok(out)
}

const HEADER: &str = "# rpnet-gpu pair kinds: image_a image_b kind overlap textureless repetitive rotation_deg";

pub fn write(path: &Path, records: &[PairKindRecord]) -> Result<()> {
    let mut text = format!("{HEADER}\n");
    for r in records {
        let _ = writeln!(text, "{} {} {} {:.3} {:.3} {:.3} {:.2}", r.image_a, r.image_b, r.kind.name(), r.overlap, r.textureless, r.repetitive, r.rotation_deg);
    }
    crate::fsutil::write_atomic(path, text.as_bytes())
}

/// The kinds of a scene's pairs, keyed by (image a, image b); None when the scene has no
/// kinds file (a real scene).
pub fn read(scene: &Path) -> Result<Option<HashMap<(String, String), PairKind>>> {
    let path = scene.join(FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(input_err(&path, None, format!("cannot read: {e}"))),
    };
    let mut out = HashMap::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 3 {
            return Err(input_err(&path, Some(i + 1), "expected `image_a image_b kind ...`"));
        }
        let kind = PairKind::parse(f[2]).ok_or_else(|| input_err(&path, Some(i + 1), format!("unknown pair kind {:?} (easy, textureless, repetitive, strong-turn, low-overlap)", f[2])))?;
        out.insert((f[0].to_string(), f[1].to_string()), kind);
    }
    Ok(Some(out))
}
