//! Facades: a wall material (brick, stone blocks, rubble stone, render, bare paint, panels)
//! with openings laid out floor by floor (windows, shopfronts, doors, signs, posters), and
//! weathering, grime and ivy over it. Every element differs from its neighbours (sizes,
//! curtains, blinds, flower boxes, sign text, poster shapes, the tone of each brick), so a
//! keypoint descriptor finds one match, not ten. Two kinds of facade are the hard cases on
//! purpose, a known minority of the street: bare painted walls (no keypoints) and curtain
//! walls of identical windows in a regular grid (matches to the wrong copy).
//!
//! Coordinates: u along the wall (metres, to the right as seen from outside), v up from
//! the ground. Colours are linear RGB albedo.

use super::noise::{floor, cells, coverage, detail, fbm, hash3, hash_u64, hsv, lines, mix, rect_coverage, scale, value_noise, Rgb};
use crate::rng::Rng;

/// What a surface is, for sorting pairs by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SurfaceClass {
    /// Detail at every scale, different everywhere.
    Textured,
    /// A bare painted wall.
    Textureless,
    /// A regular grid of identical windows.
    Repetitive,
}

#[derive(Debug, Clone, Copy)]
enum Material {
    Brick { palette: [Rgb; 3], mortar: Rgb, course: f64, length: f64 },
    Ashlar { stone: Rgb, joint: Rgb, course: f64, length: f64 },
    Rubble { stone: Rgb, joint: Rgb, cell: f64 },
    /// Render over brick, peeling where `peel` of a noise field is exceeded.
    Render { paint: Rgb, brick: Rgb, peel: f64 },
    Paint(Rgb),
    Panels { panel: Rgb, joint: Rgb, width: f64, height: f64 },
}

#[derive(Debug, Clone, Copy)]
enum Kind {
    Window { frame: Rgb, curtain: Option<Rgb>, left: f64, right: f64, blind: f64, mullion: bool, flowers: bool, pattern: bool },
    /// The repeated window of a curtain wall: no per-window variation.
    GridWindow { frame: Rgb, glass: Rgb },
    Shop { paint: Rgb, sign: Rgb, text: Rgb },
    Door { paint: Rgb, glass: bool },
    Sign { background: Rgb, text: Rgb },
    Poster { background: Rgb },
}

#[derive(Debug, Clone, Copy)]
struct Opening {
    u: (f64, f64),
    v: (f64, f64),
    kind: Kind,
    seed: u64,
}

#[derive(Debug, Clone)]
struct Floor {
    v: (f64, f64),
    /// Sorted by their left edge.
    openings: Vec<Opening>,
}

/// One wall of a building.
#[derive(Debug, Clone)]
pub struct Facade {
    material: Material,
    pub class: SurfaceClass,
    floors: Vec<Floor>,
    weathering: f64,
    ivy: f64,
    /// Share of the wall's 1.2 m cells holding a decal (graffiti, a plaque, a vent...).
    decals: f64,
    seed: u64,
}

fn natural(rng: &mut Rng, hue: f64, sat: (f64, f64), val: (f64, f64)) -> Rgb {
    let h = hue + 0.06 * (rng.unit() - 0.5);
    hsv(h, sat.0 + (sat.1 - sat.0) * rng.unit(), val.0 + (val.1 - val.0) * rng.unit())
}

/// A paint colour: a muted colour of the street's hue at this place, or a neutral one.
/// A paint colour: a strong colour of the street's hue at this place (streets of painted
/// houses; it also tells a small network where it is).
fn paint(rng: &mut Rng, hue: f64) -> Rgb {
    natural(rng, hue, (0.45, 0.7), (0.35, 0.75))
}

fn saturated(rng: &mut Rng) -> Rgb {
    hsv(rng.unit(), 0.55 + 0.4 * rng.unit(), 0.25 + 0.6 * rng.unit())
}

fn frame_colour(rng: &mut Rng) -> Rgb {
    match rng.below(5) {
        0 => [0.8, 0.8, 0.78],
        1 => [0.04, 0.12, 0.06],
        2 => [0.15, 0.07, 0.03],
        3 => [0.03, 0.03, 0.035],
        _ => saturated(rng),
    }
}

impl Facade {
    /// A facade `width` x `height` metres. `hue` ties its colours to its place on the street
    /// (where a view is can be read from its colours).
    pub fn generate(seed: u64, width: f64, height: f64, class: SurfaceClass, hue: f64) -> Facade {
        let mut rng = Rng::new(seed);
        let seed = rng.next_u64();
        match class {
            SurfaceClass::Textureless => {
                Facade { material: Material::Paint(paint(&mut rng, hue)), class, floors: Vec::new(), weathering: 0.0, ivy: 0.0, decals: 0.0, seed }
            }
            SurfaceClass::Repetitive => {
                let panel = natural(&mut rng, hue, (0.05, 0.3), (0.4, 0.7));
                let (frame, glass) = (scale(panel, 0.55), natural(&mut rng, 0.58, (0.2, 0.4), (0.12, 0.22)));
                let (spacing, window_w, floor_h) = (1.6 + 0.6 * rng.unit(), 1.1, 3.2);
                let mut floors = Vec::new();
                let mut v = 0.5;
                while v + floor_h <= height - 0.3 {
                    let mut openings = Vec::new();
                    let mut u = 0.4;
                    while u + window_w <= width - 0.3 {
                        openings.push(Opening { u: (u, u + window_w), v: (v + 0.8, v + 2.5), kind: Kind::GridWindow { frame, glass }, seed: 0 });
                        u += spacing;
                    }
                    floors.push(Floor { v: (v, v + floor_h), openings });
                    v += floor_h;
                }
                let material = Material::Panels { panel, joint: scale(panel, 0.8), width: spacing, height: floor_h };
                Facade { material, class, floors, weathering: 0.0, ivy: 0.0, decals: 0.0, seed }
            }
            SurfaceClass::Textured => {
                let material = match rng.below(5) {
                    0 | 1 => {
                        let h = 0.03 + 0.04 * rng.unit();
                        let base = mix(natural(&mut rng, h, (0.45, 0.7), (0.3, 0.55)), hsv(hue, 0.7, 0.45), 0.45);
                        let palette = [base, scale(base, 0.75), mix(base, [0.35, 0.3, 0.25], 0.5)];
                        Material::Brick { palette, mortar: natural(&mut rng, 0.1, (0.05, 0.15), (0.55, 0.75)), course: 0.075, length: 0.225 }
                    }
                    2 => {
                        let h = 0.1 + 0.05 * rng.unit();
                        let stone = mix(natural(&mut rng, h, (0.1, 0.3), (0.5, 0.75)), hsv(hue, 0.6, 0.6), 0.45);
                        Material::Ashlar { stone, joint: scale(stone, 0.6), course: 0.3 + 0.2 * rng.unit(), length: 0.5 + 0.4 * rng.unit() }
                    }
                    3 => {
                        let stone = mix(natural(&mut rng, 0.08, (0.1, 0.35), (0.35, 0.6)), hsv(hue, 0.6, 0.5), 0.45);
                        Material::Rubble { stone, joint: natural(&mut rng, 0.1, (0.05, 0.1), (0.55, 0.7)), cell: 0.18 + 0.12 * rng.unit() }
                    }
                    _ => {
                        let brick = natural(&mut rng, 0.04, (0.5, 0.7), (0.3, 0.45));
                        Material::Render { paint: paint(&mut rng, hue), brick, peel: 0.35 + 0.25 * rng.unit() }
                    }
                };
                let floors = layout(&mut rng, width, height, hue);
                let ivy = if rng.unit() < 0.2 { 0.1 + 0.15 * rng.unit() } else { 0.0 };
                Facade { material, class, floors, weathering: 0.1 + 0.15 * rng.unit(), ivy, decals: 0.3 + 0.3 * rng.unit(), seed }
            }
        }
    }

    /// Albedo at (u, v) for a sample covering `fp` metres.
    pub fn colour(&self, u: f64, v: f64, fp: f64) -> Rgb {
        let mut c = self.wall(u, v, fp);
        // An opening covering part of the footprint blends in by its coverage.
        for floor in &self.floors {
            if v + fp < floor.v.0 || v - fp > floor.v.1 {
                continue;
            }
            for o in &floor.openings {
                if o.u.0 > u + fp {
                    break;
                }
                if u - fp > o.u.1 {
                    continue;
                }
                let cov = rect_coverage(u, v, o.u, o.v, fp);
                if cov > 0.0 {
                    let inside = opening_colour(o, u - o.u.0, v - o.v.0, fp);
                    c = mix(c, inside, cov);
                }
            }
        }
        if self.class != SurfaceClass::Textured {
            return c;
        }
        // Ivy climbing from the ground where a coarse noise field allows.
        if self.ivy > 0.0 {
            let reach = 0.5 + 0.5 * fbm(u, 0.0, self.seed ^ 0x1177, 0.3, 2, 0.5, fp);
            let mask = fbm(u, v, self.seed ^ 0x1771, 0.6, 4, 0.55, fp) + self.ivy - 0.25 * v / reach.max(0.2) - 0.3 * fbm(u, 0.0, self.seed ^ 0x7117, 0.1, 1, 0.5, fp).abs();
            let cov = coverage(mask, 0.0, f64::INFINITY, 0.05);
            if cov > 0.0 {
                c = mix(c, foliage(u, v, self.seed, fp), cov);
            }
        }
        if self.decals > 0.0 {
            c = decal(c, u, v, fp, self.decals, self.seed);
        }
        // Weathering: broad stains, dirt at the scale of a hand (what makes one stretch of
        // wall unlike the next to a keypoint descriptor), vertical streaks, grime near the
        // ground.
        let stain = 0.5 + 0.5 * fbm(u, v, self.seed ^ 0x57a1, 0.25, 4, 0.55, fp);
        let dirt = fbm(u, v, self.seed ^ 0xd127, 2.5, 4, 0.6, fp);
        c = scale(c, 1.0 + 0.3 * dirt);
        let streak = value_noise(u * 3.0, v * 0.15, self.seed ^ 0x5eed);
        let grime = if v < 0.9 { 0.25 * (1.0 - v / 0.9) } else { 0.0 };
        scale(c, (1.0 - self.weathering * stain) * (1.0 - 0.5 * self.weathering * streak * detail(0.3, fp)) * (1.0 - grime))
    }

    fn wall(&self, u: f64, v: f64, fp: f64) -> Rgb {
        let seed = self.seed;
        match self.material {
            Material::Paint(p) => scale(p, 1.0 + 0.02 * (value_noise(u * 0.1, v * 0.1, seed) - 0.5)),
            Material::Panels { panel, joint, width, height } => {
                let j = 1.0 - (1.0 - lines(u, width, 0.02, fp)) * (1.0 - lines(v - 0.5, height, 0.02, fp));
                mix(panel, joint, j)
            }
            Material::Brick { palette, mortar, course, length } => brick(u, v, fp, seed, palette, mortar, course, length),
            Material::Ashlar { stone, joint, course, length } => {
                let row = floor(v / course);
                let len = length * (0.75 + 0.5 * hash3(row as i64, 1, seed));
                let uu = u + len * hash3(row as i64, 2, seed);
                let col = floor(uu / len);
                let j = 1.0 - (1.0 - lines(v, course, 0.012, fp)) * (1.0 - lines(uu, len, 0.012, fp) * detail(course, fp));
                let tone = 1.0 + (0.3 * hash3(col as i64, row as i64, seed) - 0.15) * detail(course, fp);
                let grain = 1.0 + 0.22 * fbm(u, v, seed ^ 9, 3.0, 7, 0.62, fp);
                mix(scale(stone, tone * grain), joint, j)
            }
            Material::Rubble { stone, joint, cell } => {
                let ((ci, cj), d1, d2) = cells(u / cell, v / (0.7 * cell), seed);
                let edge = (d2 - d1) * 0.5 * cell;
                let j = coverage(edge, f64::NEG_INFINITY, 0.012, fp) * detail(cell, fp) + 0.12 * (1.0 - detail(cell, fp));
                let k = detail(cell, fp);
                let tone = 1.0 + k * (0.45 * hash3(ci, cj, seed) - 0.22);
                let hue_shift = [1.0 + k * 0.1 * (hash3(ci, cj, seed ^ 1) - 0.5), 1.0, 1.0 - k * 0.1 * (hash3(ci, cj, seed ^ 2) - 0.5)];
                let grain = 1.0 + 0.18 * fbm(u, v, seed ^ 5, 6.0, 5, 0.62, fp);
                let s = scale([stone[0] * hue_shift[0], stone[1] * hue_shift[1], stone[2] * hue_shift[2]], tone * grain);
                mix(s, joint, j)
            }
            Material::Render { paint, brick: b, peel } => {
                let plaster = scale(paint, (1.0 + 0.22 * fbm(u, v, seed ^ 3, 0.8, 9, 0.6, fp)) * (1.0 + 0.08 * fbm(u, v, seed ^ 13, 16.0, 4, 0.6, fp)));
                let field = fbm(u, v, seed ^ 4, 0.5, 5, 0.55, fp);
                let cov = coverage(field, peel, f64::INFINITY, 0.04 + 2.0 * fp);
                if cov <= 0.0 {
                    return plaster;
                }
                let under = brick(u, v, fp, seed ^ 6, [b, scale(b, 0.8), scale(b, 1.15)], [0.5, 0.48, 0.44], 0.075, 0.225);
                mix(plaster, under, cov)
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn brick(u: f64, v: f64, fp: f64, seed: u64, palette: [Rgb; 3], mortar: Rgb, course: f64, length: f64) -> Rgb {
    let row = floor(v / course);
    let shift = if row as i64 % 2 == 0 { 0.0 } else { length / 2.0 };
    let uu = u + shift;
    let col = floor(uu / length);
    let joint = 1.0 - (1.0 - lines(v, course, 0.011, fp)) * (1.0 - lines(uu, length, 0.011, fp) * detail(course, fp));
    let h = hash_u64(col as i64, row as i64, seed);
    let k = detail(course, fp);
    let mean = scale(mix(mix(palette[0], palette[1], 0.5), palette[2], 0.33), 1.0);
    // Bricks differ in tone; one in twelve is burnt dark, one in twenty pale.
    let tone = match (h >> 40) % 60 {
        0..=4 => 0.45,
        5..=7 => 1.45,
        _ => 0.7 + 0.6 * ((h >> 20) & 0xFFFF) as f64 / 65536.0,
    };
    let own = scale(palette[(h % 3) as usize], tone);
    let b = mix(mean, own, k);
    let grain = 1.0 + 0.14 * fbm(u, v, seed ^ 7, 12.0, 4, 0.6, fp);
    mix(scale(b, grain), scale(mortar, 1.0 + 0.15 * fbm(u, v, seed ^ 8, 2.0, 4, 0.5, fp)), joint)
}

/// Leaves: small cells of varied green with dark gaps; far away, their average.
fn foliage(u: f64, v: f64, seed: u64, fp: f64) -> Rgb {
    let size = 0.07;
    let k = detail(size, fp);
    let ((ci, cj), d1, d2) = cells(u / size, v / size, seed ^ 0x1eaf);
    let leaf = hsv(0.22 + 0.1 * hash3(ci, cj, seed), 0.6 + 0.3 * hash3(ci, cj, seed ^ 1), 0.12 + 0.25 * hash3(ci, cj, seed ^ 2));
    let gap = coverage((d2 - d1) * 0.5 * size, f64::NEG_INFINITY, 0.006, fp);
    let near = mix(leaf, [0.01, 0.02, 0.01], gap);
    let far = scale([0.06, 0.13, 0.04], 1.0 + 0.3 * fbm(u, v, seed ^ 3, 1.0, 4, 0.5, fp));
    mix(far, near, k)
}

/// Floors of openings for a rich facade: a ground floor of shops, doors, signs and
/// posters, upper floors of windows that all differ.
fn layout(rng: &mut Rng, width: f64, height: f64, hue: f64) -> Vec<Floor> {
    let mut floors = Vec::new();
    let ground_h = 3.6 + 0.8 * rng.unit();
    let mut openings = Vec::new();
    let mut u = 0.3 + 0.6 * rng.unit();
    while u < width - 0.8 {
        let r = rng.unit();
        let seed = rng.next_u64();
        let (w, v, kind) = if r < 0.35 {
            let w = 2.2 + 2.5 * rng.unit();
            (w, (0.3, ground_h - 0.4), Kind::Shop { paint: saturated(rng), sign: saturated(rng), text: if rng.unit() < 0.5 { [0.9, 0.88, 0.8] } else { [0.02, 0.02, 0.02] } })
        } else if r < 0.6 {
            let w = 0.95 + 0.35 * rng.unit();
            (w, (0.0, 2.1 + 0.3 * rng.unit()), Kind::Door { paint: if rng.unit() < 0.5 { saturated(rng) } else { frame_colour(rng) }, glass: rng.unit() < 0.4 })
        } else if r < 0.75 {
            let w = 0.6 + 0.5 * rng.unit();
            let bottom = 0.9 + 0.5 * rng.unit();
            (w, (bottom, bottom + w * (1.3 + 0.3 * rng.unit())), Kind::Poster { background: saturated(rng) })
        } else if r < 0.85 {
            let w = 1.0 + 1.8 * rng.unit();
            let bottom = 2.4 + 0.6 * rng.unit();
            (w, (bottom, bottom + 0.35 + 0.35 * rng.unit()), Kind::Sign { background: saturated(rng), text: [0.92, 0.9, 0.85] })
        } else {
            let w = 0.9 + 0.6 * rng.unit();
            (w, (1.0, 2.6), window_kind(rng))
        };
        if u + w > width - 0.3 {
            break;
        }
        openings.push(Opening { u: (u, u + w), v, kind, seed });
        u += w + 0.3 + 1.2 * rng.unit();
    }
    floors.push(Floor { v: (0.0, ground_h), openings });
    let floor_h = 2.9 + 0.5 * rng.unit();
    let mut v0 = ground_h;
    let _ = hue;
    while v0 + floor_h <= height - 0.4 {
        let mut openings = Vec::new();
        let mut u = 0.4 + 0.8 * rng.unit();
        let sill = 0.8 + 0.2 * rng.unit();
        while u < width - 0.8 {
            let w = 0.85 + 0.6 * rng.unit();
            if u + w > width - 0.3 {
                break;
            }
            let seed = rng.next_u64();
            // Now and then a sign or a poster instead, or a blank bay.
            let r = rng.unit();
            if r < 0.08 {
                openings.push(Opening { u: (u, u + w), v: (v0 + 0.9, v0 + 1.6), kind: Kind::Sign { background: saturated(rng), text: [0.95, 0.93, 0.9] }, seed });
            } else if r > 0.12 {
                let h = 1.2 + 0.6 * rng.unit();
                openings.push(Opening { u: (u, u + w), v: (v0 + sill, (v0 + sill + h).min(v0 + floor_h - 0.25)), kind: window_kind(rng), seed });
            }
            u += w + 0.5 + 1.0 * rng.unit();
        }
        floors.push(Floor { v: (v0, v0 + floor_h), openings });
        v0 += floor_h;
    }
    floors
}

fn window_kind(rng: &mut Rng) -> Kind {
    let curtain = (rng.unit() < 0.6).then(|| hsv(rng.unit(), 0.2 + 0.6 * rng.unit(), 0.2 + 0.6 * rng.unit()));
    Kind::Window {
        frame: frame_colour(rng),
        curtain,
        left: 0.1 + 0.35 * rng.unit(),
        right: if rng.unit() < 0.7 { 0.1 + 0.35 * rng.unit() } else { 0.0 },
        blind: if rng.unit() < 0.35 { 0.15 + 0.6 * rng.unit() } else { 0.0 },
        mullion: rng.unit() < 0.6,
        flowers: rng.unit() < 0.25,
        pattern: rng.unit() < 0.4,
    }
}

/// Glass: dark, with a soft reflection of the sky and of the street.
fn glass(s: f64, t: f64, h: f64, seed: u64, fp: f64) -> Rgb {
    let reflection = 0.5 + 0.5 * fbm(s, t, seed, 0.6, 4, 0.5, fp);
    mix([0.03, 0.04, 0.06], [0.22, 0.26, 0.3], 0.25 + 0.35 * (t / h) * reflection)
}

/// Glyphs of made-up lettering: each character a random 4x6 bitmap; far away, their mean.
fn text(s: f64, t: f64, char_h: f64, seed: u64, fp: f64) -> f64 {
    let (cw, px) = (char_h * 0.8, char_h / 7.0);
    let (ci, cs) = (floor(s / cw), s / cw - floor(s / cw));
    let (gx, gy) = (floor(cs * cw / px) as i64, floor(t / px) as i64);
    let blank_char = hash3(ci as i64, -1, seed) < 0.15;
    let on = !blank_char && (0..4).contains(&gx) && (0..6).contains(&gy) && hash3(ci as i64 * 8 + gx, gy, seed) < 0.5;
    let near = if on { 1.0 } else { 0.0 };
    0.3 + (near - 0.3) * detail(px, fp)
}

fn opening_colour(o: &Opening, s: f64, t: f64, fp: f64) -> Rgb {
    let (w, h) = (o.u.1 - o.u.0, o.v.1 - o.v.0);
    let seed = o.seed;
    match o.kind {
        Kind::GridWindow { frame, glass: g } => {
            let inner = rect_coverage(s, t, (0.06, w - 0.06), (0.06, h - 0.06), fp);
            let mull = coverage(s, w / 2.0 - 0.025, w / 2.0 + 0.025, fp);
            mix(frame, mix(g, frame, mull), inner)
        }
        Kind::Window { frame, curtain, left, right, blind, mullion, flowers, pattern } => {
            let sill_h = 0.08;
            if t < sill_h {
                return scale([0.62, 0.6, 0.55], 1.0 + 0.15 * fbm(s, t, seed, 6.0, 3, 0.5, fp));
            }
            let fw = 0.06;
            let inner = rect_coverage(s, t, (fw, w - fw), (sill_h + fw, h - fw), fp);
            let mut pane = glass(s, t, h, seed, fp);
            if let Some(cc) = curtain {
                let folds = 0.8 + 0.2 * (1.0 + (s * std::f64::consts::TAU / 0.09).sin()) * 0.5 * detail(0.045, fp) + 0.1 * (1.0 - detail(0.045, fp));
                let mut cloth = scale(cc, folds);
                if pattern {
                    let ((ci, cj), d1, _) = cells(s / 0.08, t / 0.08, seed);
                    let dot = coverage(d1 * 0.08, f64::NEG_INFINITY, 0.02, fp) * detail(0.03, fp);
                    cloth = mix(cloth, hsv(hash3(ci, cj, seed), 0.5, 0.6), dot * 0.8);
                }
                let cover = coverage(s, f64::NEG_INFINITY, left * w, fp) + coverage(s, w - right * w, f64::INFINITY, fp);
                pane = mix(pane, cloth, cover.min(1.0));
            }
            if blind > 0.0 {
                let cov = coverage(t, h - blind * (h - sill_h), f64::INFINITY, fp);
                let slats = mix([0.7, 0.68, 0.62], [0.35, 0.34, 0.3], lines(t, 0.045, 0.01, fp));
                pane = mix(pane, slats, cov);
            }
            if mullion {
                let m = 1.0 - (1.0 - coverage(s, w / 2.0 - 0.02, w / 2.0 + 0.02, fp)) * (1.0 - coverage(t, 0.62 * h - 0.02, 0.62 * h + 0.02, fp));
                pane = mix(pane, frame, m);
            }
            if flowers {
                let cov = rect_coverage(s, t, (0.03, w - 0.03), (sill_h, sill_h + 0.28), fp);
                if cov > 0.0 {
                    let ((ci, cj), d1, _) = cells(s / 0.05, t / 0.05, seed ^ 0xf10);
                    let bloom = if hash3(ci, cj, seed) < 0.35 { hsv(hash3(ci, cj, seed ^ 3) * 0.2 - 0.05, 0.8, 0.7) } else { foliage(s, t, seed, fp) };
                    let b = mix(foliage(s, t, seed, fp), bloom, coverage(d1 * 0.05, f64::NEG_INFINITY, 0.018, fp) * detail(0.03, fp));
                    pane = mix(pane, b, cov);
                    return mix(frame, pane, inner.max(cov));
                }
            }
            mix(frame, pane, inner)
        }
        Kind::Shop { paint, sign, text: ink } => {
            let band = 0.55;
            if t > h - band {
                let lettering = text(s - 0.2, t - (h - band) - 0.12, 0.3, seed, fp) * rect_coverage(s, t, (0.2, w - 0.2), (h - band + 0.12, h - 0.1), fp);
                return mix(sign, ink, lettering);
            }
            if t < 0.35 {
                return scale(paint, 1.0 + 0.1 * fbm(s, t, seed, 4.0, 3, 0.5, fp));
            }
            // The display: goods on shelves behind the glass.
            let frame_cov = 1.0 - rect_coverage(s, t, (0.08, w - 0.08), (0.43, h - band - 0.08), fp);
            let mull = lines(s - 0.08, 1.15, 0.05, fp);
            let (cell, k) = (0.22, detail(0.22, fp));
            let (ci, cj) = (floor(s / cell) as i64, floor(t / cell) as i64);
            let (fs, ft) = (s / cell - ci as f64, t / cell - cj as f64);
            let goods = if hash3(ci, cj, seed) < 0.55 {
                let size = 0.5 + 0.4 * hash3(ci, cj, seed ^ 1);
                let cov = rect_coverage(fs * cell, ft * cell, (0.5 * (1.0 - size) * cell, 0.5 * (1.0 + size) * cell), (0.0, size * cell), fp);
                mix(glass(s, t, h, seed, fp), hsv(hash3(ci, cj, seed ^ 2), 0.7, 0.3 + 0.6 * hash3(ci, cj, seed ^ 3)), cov * k + 0.3 * (1.0 - k))
            } else {
                glass(s, t, h, seed, fp)
            };
            let shelf = lines(t - 0.43, 0.44, 0.02, fp);
            let inside = mix(goods, [0.5, 0.5, 0.5], shelf);
            mix(mix(inside, paint, mull), paint, frame_cov)
        }
        Kind::Door { paint, glass: glazed } => {
            let fw = 0.07;
            let inner = rect_coverage(s, t, (fw, w - fw), (0.0, h - fw), fp);
            let mut leaf = scale(paint, 1.0 + 0.08 * fbm(s, t, seed, 5.0, 4, 0.5, fp));
            // Two columns of panels, or glass in the upper half.
            let (pw, ph) = ((w - 2.0 * fw) / 2.0, (h - fw) / 3.0);
            for i in 0..2 {
                for j in 0..3 {
                    let (x0, y0) = (fw + i as f64 * pw + 0.08, j as f64 * ph + 0.1);
                    let outline = rect_coverage(s, t, (x0, x0 + pw - 0.16), (y0, y0 + ph - 0.2), fp) - rect_coverage(s, t, (x0 + 0.025, x0 + pw - 0.185), (y0 + 0.025, y0 + ph - 0.225), fp);
                    leaf = scale(leaf, 1.0 - 0.35 * outline.max(0.0));
                    if glazed && j == 2 {
                        let g = rect_coverage(s, t, (x0 + 0.025, x0 + pw - 0.185), (y0 + 0.025, y0 + ph - 0.225), fp);
                        leaf = mix(leaf, glass(s, t, h, seed, fp), g);
                    }
                }
            }
            let handle = rect_coverage(s, t, (w - fw - 0.14, w - fw - 0.08), (1.0, 1.12), fp);
            leaf = mix(leaf, [0.7, 0.6, 0.3], handle);
            mix(scale(paint, 0.6), leaf, inner)
        }
        Kind::Sign { background, text: ink } => {
            let border = 1.0 - rect_coverage(s, t, (0.04, w - 0.04), (0.04, h - 0.04), fp);
            let char_h = (h - 0.16).min(0.4);
            let lettering = text(s - 0.1, t - 0.08, char_h, seed, fp) * rect_coverage(s, t, (0.1, w - 0.1), (0.08, 0.08 + char_h), fp);
            mix(mix(background, ink, lettering), scale(background, 0.4), border)
        }
        Kind::Poster { background } => {
            let mut c = background;
            // A few shapes: discs and bars in colours of their own.
            for k in 0..5i64 {
                let (cx, cy) = (w * hash3(k, 1, seed), h * (0.3 + 0.7 * hash3(k, 2, seed)));
                let r = (0.08 + 0.25 * hash3(k, 3, seed)) * w;
                let colour = hsv(hash3(k, 4, seed), 0.7, 0.2 + 0.75 * hash3(k, 5, seed));
                let cov = if k % 2 == 0 {
                    let d = ((s - cx).powi(2) + (t - cy).powi(2)).sqrt();
                    coverage(d, f64::NEG_INFINITY, r, fp)
                } else {
                    rect_coverage(s, t, (cx - r, cx + r), (cy - 0.3 * r, cy + 0.3 * r), fp)
                };
                c = mix(c, colour, cov);
            }
            let lettering = text(s - 0.05, t - 0.05, 0.1, seed, fp) * rect_coverage(s, t, (0.05, w - 0.05), (0.05, 0.15), fp);
            mix(c, [0.95, 0.95, 0.92], lettering)
        }
    }
}

/// The decal of the 1.2 m cell around (u, v), if it has one, over `c`: graffiti, a
/// plaque, a vent, a stain or a sticker, each inside its cell and drawn from the cell's
/// hash, so no two are alike.
fn decal(c: Rgb, u: f64, v: f64, fp: f64, share: f64, seed: u64) -> Rgb {
    const CELL: f64 = 1.2;
    let (ci, cj) = (floor(u / CELL) as i64, floor(v / CELL) as i64);
    let h = |k: u64| hash3(ci, cj, seed ^ (0xdeca1 + k));
    if h(0) >= share {
        return c;
    }
    let (s, t) = (u - ci as f64 * CELL, v - cj as f64 * CELL);
    let size = 0.25 + 0.5 * h(1);
    let (x0, y0) = ((CELL - size) * h(2), (CELL - size) * h(3));
    let (x1, y1) = (x0 + size, y0 + size * (0.4 + 0.6 * h(4)));
    if s < x0 - fp || s > x1 + fp || t < y0 - fp || t > y1 + fp {
        return c;
    }
    let colour = hsv(h(5), 0.5 + 0.5 * h(6), 0.15 + 0.7 * h(7));
    let dseed = hash_u64(ci, cj, seed ^ 0xdeca2);
    match (h(8) * 5.0) as u32 {
        0 => {
            // Graffiti: a noise blob in an ellipse, with a dark outline.
            let (cx, cy, rx, ry) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0, (x1 - x0) / 2.0, (y1 - y0) / 2.0);
            let r = (((s - cx) / rx).powi(2) + ((t - cy) / ry).powi(2)).sqrt();
            let field = fbm(s, t, dseed, 3.0, 4, 0.55, fp) + 0.5 - 0.8 * r;
            let paint = coverage(field, 0.0, f64::INFINITY, 0.02 + 2.0 * fp);
            let outline = coverage(field, -0.06, 0.0, 0.02 + 2.0 * fp);
            mix(mix(c, [0.02, 0.02, 0.02], outline), colour, paint)
        }
        1 => {
            // A plaque with lettering.
            let cov = rect_coverage(s, t, (x0, x1), (y0, y1), fp);
            let lettering = text(s - x0 - 0.03, t - y0 - 0.03, ((y1 - y0) * 0.5).min(0.12), dseed, fp) * rect_coverage(s, t, (x0 + 0.03, x1 - 0.03), (y0 + 0.03, y1 - 0.03), fp);
            mix(c, mix(scale(colour, 0.6), [0.9, 0.85, 0.6], lettering), cov)
        }
        2 => {
            // A vent: a grille of slats in a frame.
            let cov = rect_coverage(s, t, (x0, x1), (y0, y1), fp);
            let slats = lines(t - y0, 0.035, 0.012, fp);
            mix(c, mix([0.5, 0.5, 0.48], [0.08, 0.08, 0.08], slats), cov)
        }
        3 => {
            // A stain: a soft dark blotch.
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            let r = ((s - cx).powi(2) + (t - cy).powi(2)).sqrt() / (size / 2.0);
            let field = 0.6 * fbm(s, t, dseed, 2.0, 4, 0.5, fp) + 1.0 - r;
            scale(c, 1.0 - 0.45 * coverage(field, 0.0, f64::INFINITY, 0.15))
        }
        _ => {
            // A sticker: a coloured card with a disc and a bar.
            let cov = rect_coverage(s, t, (x0, x1), (y0, y1), fp);
            let d = ((s - (x0 + 0.3 * size)).powi(2) + (t - (y0 + y1) / 2.0).powi(2)).sqrt();
            let disc = coverage(d, f64::NEG_INFINITY, 0.18 * size, fp);
            let bar = rect_coverage(s, t, (x0 + 0.55 * size, x1 - 0.05 * size), (y0 + 0.2 * (y1 - y0), y0 + 0.4 * (y1 - y0)), fp);
            let card = mix(mix(colour, [0.95, 0.95, 0.9], disc), hsv(h(9), 0.8, 0.5), bar);
            mix(c, card, cov)
        }
    }
}
