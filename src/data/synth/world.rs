//! The scene's geometry and shading: box buildings with a facade on each wall, lamp posts,
//! a ground of asphalt, kerbs and paving, and a sky with clouds; rays traced against it.

use super::facade::{Facade, SurfaceClass};
use super::noise::{floor, round, cells, coverage, detail, fbm, hash3, lines, mix, rect_coverage, scale, Rgb};
use crate::geometry::Pose;
use crate::rng::Rng;
use glam::DVec3;

#[derive(Debug, Clone)]
struct Building {
    min: DVec3,
    max: DVec3,
    /// Walls facing -x, +x, -y, +y.
    walls: [Facade; 4],
}

#[derive(Debug, Clone, Copy)]
struct Post {
    min: DVec3,
    max: DVec3,
    colour: Rgb,
}

/// What the ground is made of.
#[derive(Debug, Clone, Copy)]
enum Ground {
    /// A road along x of this half width, kerbs, then paving.
    Street { half_width: f64 },
    /// Paving everywhere, with patches of asphalt.
    Plaza,
}

/// What a ray hit first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Object {
    /// Building index and wall (0..4: facing -x, +x, -y, +y).
    Wall(u32, u8),
    Post(u32),
    Ground,
}

/// A hit: where, on what, and its shaded colour (linear, before exposure).
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub distance: f64,
    pub point: DVec3,
    pub object: Object,
    pub class: SurfaceClass,
    pub radiance: Rgb,
}

/// The scene: buildings, posts, the ground and the sky.
#[derive(Debug, Clone)]
pub struct World {
    buildings: Vec<Building>,
    posts: Vec<Post>,
    ground: Ground,
    ground_z: f64,
    sun: DVec3,
    seed: u64,
    grid: Grid,
}

/// A uniform grid over the ground plane listing the boxes (buildings, then posts) that
/// overlap each cell, so a ray tests only the boxes of the cells it crosses.
#[derive(Debug, Clone, Default)]
struct Grid {
    origin: (f64, f64),
    cell: f64,
    size: (usize, usize),
    cells: Vec<Vec<u32>>,
}

impl Grid {
    fn build(boxes: &[(DVec3, DVec3)], cell: f64) -> Grid {
        if boxes.is_empty() {
            return Grid { cell, ..Grid::default() };
        }
        let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
        for (min, max) in boxes {
            lo = (lo.0.min(min.x), lo.1.min(min.y));
            hi = (hi.0.max(max.x), hi.1.max(max.y));
        }
        let size = (((hi.0 - lo.0) / cell).ceil().max(1.0) as usize, ((hi.1 - lo.1) / cell).ceil().max(1.0) as usize);
        let mut cells = vec![Vec::new(); size.0 * size.1];
        for (k, (min, max)) in boxes.iter().enumerate() {
            let i0 = (((min.x - lo.0) / cell).floor() as usize).min(size.0 - 1);
            let i1 = (((max.x - lo.0) / cell).floor() as usize).min(size.0 - 1);
            let j0 = (((min.y - lo.1) / cell).floor() as usize).min(size.1 - 1);
            let j1 = (((max.y - lo.1) / cell).floor() as usize).min(size.1 - 1);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    cells[j * size.0 + i].push(k as u32);
                }
            }
        }
        Grid { origin: lo, cell, size, cells }
    }

    /// Calls `visit(box)` for the boxes of each cell the ray's ground track crosses, in
    /// order, until `visit` returns a distance no farther than the cell's far side.
    fn walk(&self, o: DVec3, d: DVec3, mut visit: impl FnMut(&[u32]) -> f64) {
        if self.cells.is_empty() {
            return;
        }
        let (nx, ny) = (self.size.0 as f64 * self.cell, self.size.1 as f64 * self.cell);
        let (px, py) = (o.x - self.origin.0, o.y - self.origin.1);
        // Where the ray enters the grid's rectangle (0 if it starts inside).
        let mut t_enter = 0.0f64;
        let mut t_leave = f64::INFINITY;
        for (p, dv, n) in [(px, d.x, nx), (py, d.y, ny)] {
            if dv.abs() < 1e-12 {
                if p < 0.0 || p > n {
                    return;
                }
            } else {
                let (a, b) = ((0.0 - p) / dv, (n - p) / dv);
                t_enter = t_enter.max(a.min(b));
                t_leave = t_leave.min(a.max(b));
            }
        }
        if t_enter > t_leave {
            return;
        }
        let (sx, sy) = (px + d.x * t_enter, py + d.y * t_enter);
        let mut i = (floor(sx / self.cell) as isize).clamp(0, self.size.0 as isize - 1);
        let mut j = (floor(sy / self.cell) as isize).clamp(0, self.size.1 as isize - 1);
        let step = |dv: f64| if dv > 0.0 { 1 } else { -1 };
        let (si, sj) = (step(d.x), step(d.y));
        let next = |k: isize, s: isize, p: f64, dv: f64| {
            if dv.abs() < 1e-12 {
                f64::INFINITY
            } else {
                let edge = (k + if s > 0 { 1 } else { 0 }) as f64 * self.cell;
                (edge - p) / dv
            }
        };
        let (mut tx, mut ty) = (next(i, si, px, d.x), next(j, sj, py, d.y));
        let (dtx, dty) = (if d.x.abs() < 1e-12 { f64::INFINITY } else { self.cell / d.x.abs() }, if d.y.abs() < 1e-12 { f64::INFINITY } else { self.cell / d.y.abs() });
        loop {
            let far = tx.min(ty);
            if visit(&self.cells[j as usize * self.size.0 + i as usize]) <= far {
                return;
            }
            if tx < ty {
                i += si;
                tx += dtx;
            } else {
                j += sj;
                ty += dty;
            }
            if i < 0 || j < 0 || i as usize >= self.size.0 || j as usize >= self.size.1 {
                return;
            }
        }
    }
}

/// The face of building `k` a slab hit at normal `n` on `axis`: its roof counts as ground,
/// its walls are numbered -x, +x, -y, +y.
fn building_face(k: u32, n: DVec3, axis: usize) -> Object {
    match axis {
        2 => Object::Ground,
        0 => Object::Wall(k, (n.x > 0.0) as u8),
        _ => Object::Wall(k, 2 + (n.y > 0.0) as u8),
    }
}

/// Distance from the street's centre line to the nearest facades (plus up to 3 m per
/// building): close enough that a walk's frames are mostly facade, as on King's Parade.
const STREET_NEAR_M: f64 = 10.0;

/// Where a street with a hard stretch puts its hard cases: (x, side, class), the buildings
/// standing there. The hard walks (`SynthConfig::hard_walks`) pass them.
const HARD_SLOTS: [(f64, f64, SurfaceClass); 2] = [(20.0, 1.0, SurfaceClass::Textureless), (31.0, 1.0, SurfaceClass::Repetitive)];

/// The share of street buildings that are each hard case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HardCases {
    pub textureless: f64,
    pub repetitive: f64,
}

fn class_for(rng: &mut Rng, hard: HardCases) -> SurfaceClass {
    let r = rng.unit();
    if r < hard.textureless {
        SurfaceClass::Textureless
    } else if r < hard.textureless + hard.repetitive {
        SurfaceClass::Repetitive
    } else {
        SurfaceClass::Textured
    }
}

fn building(rng: &mut Rng, min: DVec3, max: DVec3, class: SurfaceClass, hue: f64) -> Building {
    let size = max - min;
    let walls = [
        Facade::generate(rng.next_u64(), size.y, size.z, class, hue),
        Facade::generate(rng.next_u64(), size.y, size.z, class, hue),
        Facade::generate(rng.next_u64(), size.x, size.z, class, hue),
        Facade::generate(rng.next_u64(), size.x, size.z, class, hue),
    ];
    Building { min, max, walls }
}

impl World {
    fn new(buildings: Vec<Building>, posts: Vec<Post>, ground: Ground, ground_z: f64, seed: u64) -> World {
        let boxes: Vec<(DVec3, DVec3)> = buildings.iter().map(|b| (b.min, b.max)).chain(posts.iter().map(|p| (p.min, p.max))).collect();
        let grid = Grid::build(&boxes, 4.0);
        World { buildings, posts, ground, ground_z, sun: DVec3::new(0.4, 0.3, 0.85).normalize(), seed, grid }
    }

    /// A street along x: a row of buildings on each side, lamp posts on the pavements. With
    /// `hues`, each building's colours follow its place along the street (opposite sides
    /// through the hues in opposite directions); otherwise they are drawn at random. Hard
    /// cases are drawn with their shares; with `hard_stretch`, one of each also stands at
    /// its place in `HARD_SLOTS`.
    pub fn street(seed: u64, hues: bool, hard: HardCases, hard_stretch: bool) -> World {
        let mut rng = Rng::new(seed);
        let mut buildings = Vec::new();
        for side in [1.0f64, -1.0] {
            let mut x = -60.0;
            while x < 60.0 {
                let w = 6.0 + 8.0 * rng.unit();
                let depth = 6.0 + 6.0 * rng.unit();
                let near = STREET_NEAR_M + 3.0 * rng.unit();
                let h = 6.0 + 12.0 * rng.unit();
                let (y0, y1) = if side > 0.0 { (near, near + depth) } else { (-near - depth, -near) };
                // A full turn of the hues over the walked stretch (x = -30 .. 60).
                let t = ((x + 30.0f64) / 90.0).clamp(0.0, 1.0) * 0.9;
                let hue = if !hues { rng.unit() } else if side > 0.0 { t } else { 0.9 - t };
                let drawn = class_for(&mut rng, hard);
                let slot = HARD_SLOTS.iter().find(|(sx, sside, _)| *sside == side && (x..x + w).contains(sx));
                let class = match slot {
                    Some((_, _, class)) if hard_stretch => *class,
                    _ => drawn,
                };
                buildings.push(building(&mut rng, DVec3::new(x, y0, 0.0), DVec3::new(x + w - 0.5, y1, h), class, hue));
                x += w;
            }
        }
        let mut posts = Vec::new();
        for side in [1.0f64, -1.0] {
            let mut x = -60.0 + 10.0 * rng.unit();
            while x < 60.0 {
                let y = side * (STREET_NEAR_M - 1.9);
                posts.push(Post { min: DVec3::new(x - 0.07, y - 0.07, 0.0), max: DVec3::new(x + 0.07, y + 0.07, 4.5), colour: [0.03, 0.06, 0.04] });
                x += 12.0 + 8.0 * rng.unit();
            }
        }
        World::new(buildings, posts, Ground::Street { half_width: STREET_NEAR_M - 2.5 }, 0.0, seed)
    }

    /// Buildings where the given cameras look (about 12 m ahead of each), kept clear of
    /// every camera; the ground 1.7 m below the lowest camera.
    pub fn around_cameras(poses: &[Pose], seed: u64, hard: HardCases) -> World {
        let mut rng = Rng::new(seed);
        let cell = 7.0;
        let mut counts: std::collections::HashMap<(i64, i64), usize> = std::collections::HashMap::new();
        let finite: Vec<&Pose> = poses.iter().filter(|p| p.centre.length() < 1e5).collect();
        for p in &finite {
            let f = p.forward();
            let flat = DVec3::new(f.x, f.y, 0.0).normalize_or_zero();
            let look = p.centre + flat * 12.0;
            *counts.entry((floor(look.x / cell) as i64, floor(look.y / cell) as i64)).or_default() += 1;
        }
        let ground_z = finite.iter().map(|p| p.centre.z).fold(f64::INFINITY, f64::min) - 1.7;
        let ground_z = if ground_z.is_finite() { ground_z } else { 0.0 };
        let mut cells: Vec<((i64, i64), usize)> = counts.into_iter().collect();
        cells.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        // The 48 most looked-at cells hold buildings (ShopFacade's 334 frames); a larger
        // scene's cameras look at more places, so a building for every 7 frames beyond.
        let buildings_wanted = 48.max(finite.len() / 7);
        let (lo, hi) = cells.iter().take(buildings_wanted).fold((i64::MAX, i64::MIN), |(lo, hi), ((cx, _), _)| (lo.min(*cx), hi.max(*cx)));
        let mut buildings = Vec::new();
        for (rank, ((cx, cy), _)) in cells.into_iter().take(buildings_wanted).enumerate() {
            let (x0, y0) = (cx as f64 * cell + 0.5, cy as f64 * cell + 0.5);
            let (min, max) = (DVec3::new(x0, y0, ground_z), DVec3::new(x0 + cell - 1.0, y0 + cell - 1.0, ground_z + 6.0 + 12.0 * rng.unit()));
            let clear = finite.iter().all(|p| {
                let c = p.centre;
                c.x < min.x - 2.0 || c.x > max.x + 2.0 || c.y < min.y - 2.0 || c.y > max.y + 2.0
            });
            // Hues run along x over the buildings' extent.
            let hue = 0.85 * (cx - lo) as f64 / (hi - lo).max(1) as f64 + 0.05 * rng.unit();
            // The facades most cameras look at are never a hard case.
            let drawn = class_for(&mut rng, hard);
            let class = if rank < 4 { SurfaceClass::Textured } else { drawn };
            let b = building(&mut rng, min, max, class, hue);
            if clear {
                buildings.push(b);
            }
        }
        World::new(buildings, Vec::new(), Ground::Plaza, ground_z, seed)
    }

    /// Where a ray meets the ground plane, if it does.
    fn ground_hit(&self, origin: DVec3, dir: DVec3) -> Option<(f64, DVec3, Object)> {
        if dir.z < -1e-12 {
            let t = (self.ground_z - origin.z) / dir.z;
            if t > 0.0 {
                return Some((t, DVec3::Z, Object::Ground));
            }
        }
        None
    }

    /// The nearest surface along a ray (no shading).
    pub fn intersect(&self, origin: DVec3, dir: DVec3) -> Option<(f64, DVec3, Object)> {
        let mut best = self.ground_hit(origin, dir);
        let buildings = self.buildings.len() as u32;
        // A box spanning several cells is listed in each: the last few tested are skipped
        // (a second test gives the same distance, which cannot beat the best so far).
        let mut tested = [u32::MAX; 8];
        let mut next = 0;
        self.grid.walk(origin, dir, |boxes| {
            for &k in boxes {
                if tested.contains(&k) {
                    continue;
                }
                tested[next % tested.len()] = k;
                next += 1;
                let (min, max) = if k < buildings { (self.buildings[k as usize].min, self.buildings[k as usize].max) } else { (self.posts[(k - buildings) as usize].min, self.posts[(k - buildings) as usize].max) };
                if let Some((t, n, axis)) = slab(origin, dir, min, max) {
                    if best.is_none_or(|(bt, _, _)| t < bt) {
                        let object = if k >= buildings { Object::Post(k - buildings) } else { building_face(k, n, axis) };
                        best = Some((t, n, object));
                    }
                }
            }
            best.map_or(f64::INFINITY, |b| b.0)
        });
        best
    }

    /// The nearest surface by testing every box: the grid's oracle in tests.
    #[doc(hidden)]
    pub fn intersect_brute_force(&self, origin: DVec3, dir: DVec3) -> Option<(f64, DVec3, Object)> {
        let mut best = self.ground_hit(origin, dir);
        for (i, b) in self.buildings.iter().enumerate() {
            if let Some((t, n, axis)) = slab(origin, dir, b.min, b.max) {
                if best.is_none_or(|(bt, _, _)| t < bt) {
                    best = Some((t, n, building_face(i as u32, n, axis)));
                }
            }
        }
        for (i, p) in self.posts.iter().enumerate() {
            if let Some((t, n, _)) = slab(origin, dir, p.min, p.max) {
                if best.is_none_or(|(bt, _, _)| t < bt) {
                    best = Some((t, n, Object::Post(i as u32)));
                }
            }
        }
        best
    }

    /// What a surface is made of, for the pair kinds.
    pub fn class_of(&self, object: Object) -> SurfaceClass {
        match object {
            Object::Wall(i, wall) => self.buildings[i as usize].walls[wall as usize].class,
            _ => SurfaceClass::Textured,
        }
    }

    /// The nearest surface along a ray with its colour under `light`. `pixel_angle` is the
    /// angle one sample spans (radians): it sets the texture's footprint.
    pub fn trace(&self, origin: DVec3, dir: DVec3, light: f64, pixel_angle: f64) -> Option<Hit> {
        let (t, normal, object) = self.intersect(origin, dir)?;
        let p = origin + dir * t;
        // A sample's footprint on the surface: `minor` across, stretched to minor / cos along
        // the ray's direction on the surface. Seen at a grazing angle, it is averaged from
        // up to MAX_TAPS samples along that axis, each filtered by its share of it (as
        // anisotropic texture filtering does), so detail across the axis survives.
        const MAX_TAPS: usize = 4;
        let minor = t * pixel_angle;
        let cos = normal.dot(dir).abs().max(1e-3);
        let major = minor / cos;
        // A stretch under 1.5 is filtered by the long axis alone (walls seen at an angle).
        let taps = if pixel_angle > 0.0 { (round(major / minor) as usize).clamp(1, MAX_TAPS) } else { 1 };
        let albedo = if taps == 1 {
            self.albedo(object, p, major)
        } else {
            let axis = (dir - normal * dir.dot(normal)).normalize_or_zero();
            let fp = (major / taps as f64).max(minor);
            let mut sum = [0.0; 3];
            for k in 0..taps {
                let c = self.albedo(object, p + axis * (((k as f64 + 0.5) / taps as f64 - 0.5) * major), fp);
                for ch in 0..3 {
                    sum[ch] += c[ch] / taps as f64;
                }
            }
            sum
        };
        let shade = (0.5 + 0.5 * normal.dot(self.sun).max(0.0)) * light;
        Some(Hit { distance: t, point: p, object, class: self.class_of(object), radiance: scale(albedo, shade) })
    }

    /// The surface colour of an object at a point, filtered to a footprint of `fp` metres.
    fn albedo(&self, object: Object, p: DVec3, fp: f64) -> Rgb {
        match object {
            Object::Ground => self.ground_colour(p.x, p.y, fp),
            Object::Post(i) => scale(self.posts[i as usize].colour, 1.0 + 0.3 * fbm(p.x + p.y, p.z, self.seed, 3.0, 3, 0.5, fp)),
            Object::Wall(i, wall) => {
                let b = &self.buildings[i as usize];
                let u = match wall {
                    0 => b.max.y - p.y,
                    1 => p.y - b.min.y,
                    2 => p.x - b.min.x,
                    _ => b.max.x - p.x,
                };
                b.walls[wall as usize].colour(u, p.z - b.min.z, fp)
            }
        }
    }

    /// Asphalt with lane marks, kerbs and paving slabs (a street), or paving with patches
    /// of asphalt (a plaza); stains and cracks over both.
    fn ground_colour(&self, x: f64, y: f64, fp: f64) -> Rgb {
        let seed = self.seed ^ 0x6a0d;
        let asphalt = |x: f64, y: f64| {
            let grain = fbm(x, y, seed, 1.5, 9, 0.62, fp);
            let patch = coverage(fbm(x, y, seed ^ 1, 0.12, 3, 0.5, fp), 0.25, f64::INFINITY, 0.03 + fp);
            let ((ci, cj), d1, d2) = cells(x / 1.3, y / 1.3, seed ^ 2);
            let crack = if hash3(ci, cj, seed) < 0.3 { coverage((d2 - d1) * 0.65, f64::NEG_INFINITY, 0.006, fp) * detail(0.02, fp) } else { 0.0 };
            let base = scale([0.1, 0.1, 0.105], (1.0 + 0.35 * grain) * (1.0 - 0.3 * patch));
            mix(base, [0.03, 0.03, 0.03], crack)
        };
        let paving = |x: f64, y: f64| {
            let (sx, sy) = (0.6, 0.45);
            let row = floor(y / sy);
            let xx = x + 0.3 * hash3(row as i64, 7, seed);
            let col = floor(xx / sx);
            let joint = 1.0 - (1.0 - lines(y, sy, 0.01, fp)) * (1.0 - lines(xx, sx, 0.01, fp) * detail(sy, fp));
            let tone = 1.0 + (0.4 * hash3(col as i64, row as i64, seed ^ 3) - 0.2) * detail(sy, fp);
            let stone = scale([0.3, 0.28, 0.25], tone * (1.0 + 0.2 * fbm(x, y, seed ^ 4, 4.0, 5, 0.6, fp)));
            mix(stone, [0.12, 0.11, 0.1], joint)
        };
        let stain = 1.0 - 0.25 * (0.5 + 0.5 * fbm(x, y, seed ^ 5, 0.2, 4, 0.5, fp));
        let c = match self.ground {
            Ground::Street { half_width } => {
                let ay = y.abs();
                if ay < half_width {
                    let dash = rect_coverage(x.rem_euclid(9.0), y, (0.0, 4.0), (-0.06, 0.06), fp);
                    let edge = coverage(ay, half_width - 0.45, half_width - 0.33, fp);
                    mix(asphalt(x, y), [0.7, 0.7, 0.62], (dash + edge).min(1.0) * (0.85 + 0.15 * fbm(x, y, seed ^ 6, 2.0, 3, 0.5, fp)))
                } else if ay < half_width + 0.25 {
                    // Kerb stones of uneven length and tone (a regular joint every metre
                    // would match its neighbour as well as itself).
                    let stone = floor(x / 0.9);
                    let start = stone * 0.9 + 0.3 * hash3(stone as i64, y.signum() as i64, seed ^ 10);
                    let (id, edge) = if x < start { (stone as i64 - 1, start) } else { (stone as i64, start) };
                    let joint = coverage(x, edge - 0.006, edge + 0.006, fp) * detail(0.05, fp);
                    let tone = 1.0 + (0.5 * hash3(id, y.signum() as i64, seed ^ 11) - 0.25) * detail(0.3, fp);
                    scale([0.45, 0.44, 0.42], tone * (1.0 + 0.2 * fbm(x, y, seed ^ 8, 3.0, 5, 0.55, fp)) - 0.4 * joint)
                } else {
                    paving(x, y)
                }
            }
            Ground::Plaza => {
                let patch = coverage(fbm(x, y, seed ^ 9, 0.08, 3, 0.5, fp), 0.3, f64::INFINITY, 0.03 + fp);
                mix(paving(x, y), asphalt(x, y), patch)
            }
        };
        scale(c, stain)
    }

    /// The sky: a gradient with soft clouds; `pixel_angle` filters the clouds.
    pub fn sky(&self, dir: DVec3, light: f64, pixel_angle: f64) -> Rgb {
        let up = dir.z.clamp(0.0, 1.0);
        let base = mix([0.62, 0.72, 0.85], [0.16, 0.3, 0.7], up.sqrt());
        // Clouds on a plane far above, seen through the ray's slope: a sample there spans
        // pixel_angle / h across and pixel_angle / h^2 away from the camera, averaged from
        // taps along the long axis. The cover is linear in the noise, so a filtered sample
        // has the mean of the samples it stands for.
        let h = dir.z.max(0.02);
        let (minor, major) = (pixel_angle / h, pixel_angle / (h * h));
        let taps = if pixel_angle > 0.0 { (round(major / minor) as usize).clamp(1, 8) } else { 1 };
        let away = DVec3::new(dir.x, dir.y, 0.0).normalize_or_zero();
        let (cx, cy) = (dir.x / h, dir.y / h);
        let fp = if taps == 1 { major } else { (major / taps as f64).max(minor) };
        let mut cover = 0.0;
        for k in 0..taps {
            let off = if taps == 1 { 0.0 } else { ((k as f64 + 0.5) / taps as f64 - 0.5) * major };
            cover += (0.35 + 1.1 * fbm(cx + away.x * off, cy + away.y * off, self.seed ^ 0xc10d, 0.35, 6, 0.55, fp)).clamp(0.0, 1.0) / taps as f64;
        }
        let c = mix(base, [0.85, 0.86, 0.88], 0.8 * cover);
        scale(c, light.min(1.1))
    }
}

/// Ray / axis-aligned box: the entry distance, the face normal and its axis, if hit in front.
fn slab(o: DVec3, d: DVec3, min: DVec3, max: DVec3) -> Option<(f64, DVec3, usize)> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    let (mut normal, mut face) = (DVec3::ZERO, 0);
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
            face = axis;
        }
        t1 = t1.min(far);
        if t0 > t1 {
            return None;
        }
    }
    (t0 > 0.0 && normal != DVec3::ZERO).then_some((t0, normal, face))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The grid finds exactly what testing every box finds.
    #[test]
    fn grid_traversal_matches_brute_force() {
        let world = World::street(3, true, HardCases { textureless: 0.1, repetitive: 0.1 }, true);
        let mut rng = Rng::new(9);
        for _ in 0..20000 {
            let o = DVec3::new(-70.0 + 140.0 * rng.unit(), -6.0 + 12.0 * rng.unit(), 0.5 + 3.0 * rng.unit());
            let d = DVec3::new(rng.unit() - 0.5, rng.unit() - 0.5, 0.6 * (rng.unit() - 0.5)).normalize();
            let (a, b) = (world.intersect(o, d), world.intersect_brute_force(o, d));
            match (a, b) {
                (None, None) => {}
                (Some(a), Some(b)) => assert!((a.0 - b.0).abs() < 1e-9 && a.2 == b.2, "{a:?} vs {b:?}"),
                _ => panic!("{a:?} vs {b:?} from {o} along {d}"),
            }
        }
    }
}
