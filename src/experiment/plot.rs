//! Line plots as PNG, drawn by hand (axes, ticks, grid, legend, a bitmap font): the
//! cumulative error histograms of the paper's Fig. 3 and the per-metric comparisons of
//! `report`. Each plot's numbers are also written as CSV beside it by the callers, so a
//! person can re-plot them with any tool.

use super::font;
use crate::error::Result;
use image::{Rgb, RgbImage};
use std::path::Path;

pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// The share of the values past the x axis's end (a cumulative histogram that has not
    /// reached 1 there): marked at the right edge, so clipped errors are not hidden.
    pub past_axis: Option<f64>,
    /// A dot per point (a scatter plot; points past an axis sit on its edge) instead of a
    /// line through them.
    pub dots: bool,
}

pub struct LinePlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    pub series: Vec<Series>,
}

const WIDTH: u32 = 720;
const HEIGHT: u32 = 480;
const LEFT: i64 = 64;
const RIGHT: i64 = 20;
const TOP: i64 = 40;
const BOTTOM: i64 = 50;

const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [23, 190, 207],
];

fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

/// The ASCII the bitmap font can draw for a character: itself, a transliteration of the
/// Latin letters and signs that scene and method names use (é -> e, ß -> ss, ° -> deg), or
/// '?' for the rest.
pub fn ascii_of(ch: char) -> std::borrow::Cow<'static, str> {
    if ch.is_ascii() && !ch.is_ascii_control() {
        return ch.to_string().into();
    }
    const TABLE: [(&str, &str); 24] = [
        ("àáâãäåā", "a"), ("ÀÁÂÃÄÅĀ", "A"), ("çćč", "c"), ("ÇĆČ", "C"), ("èéêëēę", "e"), ("ÈÉÊËĒĘ", "E"),
        ("ìíîïī", "i"), ("ÌÍÎÏĪ", "I"), ("ñń", "n"), ("ÑŃ", "N"), ("òóôõöøō", "o"), ("ÒÓÔÕÖØŌ", "O"),
        ("ùúûüū", "u"), ("ÙÚÛÜŪ", "U"), ("ýÿ", "y"), ("Ý", "Y"), ("šś", "s"), ("ŠŚ", "S"), ("žźż", "z"),
        ("ŽŹŻ", "Z"), ("‐‑–—−", "-"), ("‘’′", "'"), ("“”″", "\""), ("×", "x"),
    ];
    const WORDS: [(char, &str); 7] = [('ß', "ss"), ('æ', "ae"), ('Æ', "AE"), ('°', "deg"), ('µ', "u"), ('≤', "<="), ('≥', ">=")];
    if let Some((_, a)) = TABLE.iter().find(|(from, _)| from.contains(ch)) {
        return (*a).into();
    }
    WORDS.iter().find(|(c, _)| *c == ch).map_or("?".into(), |(_, w)| (*w).into())
}

/// Text with its top-left corner at (x, y).
fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, c: [u8; 3]) {
    let ascii: String = s.chars().map(ascii_of).collect();
    for (i, ch) in ascii.chars().enumerate() {
        let code = ch as usize;
        let glyph = if (32..127).contains(&code) { &font::GLYPHS[code - 32] } else { &font::GLYPHS['?' as usize - 32] };
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..font::WIDTH {
                if bits >> col & 1 == 1 {
                    put(img, x + (i * font::WIDTH + col) as i64, y + row as i64, c);
                }
            }
        }
    }
}

fn text_width(s: &str) -> i64 {
    (s.chars().map(|c| ascii_of(c).len()).sum::<usize>() * font::WIDTH) as i64
}

/// A line of `thickness` pixels from (x0, y0) to (x1, y1) (Bresenham, thickened square).
fn line(img: &mut RgbImage, (x0, y0): (i64, i64), (x1, y1): (i64, i64), c: [u8; 3], thickness: i64) {
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let (mut x, mut y, mut err) = (x0, y0, dx + dy);
    loop {
        for oy in 0..thickness {
            for ox in 0..thickness {
                put(img, x + ox - thickness / 2, y + oy - thickness / 2, c);
            }
        }
        if x == x1 && y == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

const GRID: [u8; 3] = [225, 225, 225];
const AXIS: [u8; 3] = [60, 60, 60];
const INK: [u8; 3] = [20, 20, 20];

/// The horizontal grid lines and labels at `ticks` (`to_py` places a value), both axes'
/// lines and the title: what every plot shares.
fn y_axis_and_title(img: &mut RgbImage, title: &str, ticks: Vec<f64>, to_py: impl Fn(f64) -> i64) {
    let (pw, ph) = (WIDTH as i64 - LEFT - RIGHT, HEIGHT as i64 - TOP - BOTTOM);
    for t in ticks {
        let py = to_py(t);
        line(img, (LEFT, py), (LEFT + pw, py), GRID, 1);
        let l = tick_label(t);
        text(img, LEFT - 6 - text_width(&l), py - font::HEIGHT as i64 / 2, &l, INK);
    }
    line(img, (LEFT, TOP + ph), (LEFT + pw, TOP + ph), AXIS, 1);
    line(img, (LEFT, TOP), (LEFT, TOP + ph), AXIS, 1);
    text(img, (WIDTH as i64 - text_width(title)) / 2, 10, title, INK);
}

/// About five round tick values covering [lo, hi].
pub fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

fn tick_label(v: f64) -> String {
    if v == v.round() && v.abs() < 1e6 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

impl LinePlot {
    pub fn render(&self) -> RgbImage {
        let mut img = RgbImage::from_pixel(WIDTH, HEIGHT, Rgb([255, 255, 255]));
        let (pw, ph) = (WIDTH as i64 - LEFT - RIGHT, HEIGHT as i64 - TOP - BOTTOM);
        let (x0, x1) = self.x_range;
        let (y0, y1) = self.y_range;
        let to_px = |x: f64, y: f64| -> (i64, i64) {
            let fx = ((x - x0) / (x1 - x0)).clamp(0.0, 1.0);
            let fy = ((y - y0) / (y1 - y0)).clamp(0.0, 1.0);
            (LEFT + (fx * pw as f64).round() as i64, TOP + ph - (fy * ph as f64).round() as i64)
        };
        let (grid, ink) = (GRID, INK);
        for t in ticks(x0, x1) {
            let (px, _) = to_px(t, y0);
            line(&mut img, (px, TOP), (px, TOP + ph), grid, 1);
            let l = tick_label(t);
            text(&mut img, px - text_width(&l) / 2, TOP + ph + 6, &l, ink);
        }
        y_axis_and_title(&mut img, &self.title, ticks(y0, y1), |t| to_px(x0, t).1);
        text(&mut img, LEFT + (pw - text_width(&self.x_label)) / 2, TOP + ph + 26, &self.x_label, ink);
        text(&mut img, 8, TOP - 16, &self.y_label, ink);
        for (i, s) in self.series.iter().enumerate() {
            let c = PALETTE[i % PALETTE.len()];
            if s.dots {
                for &(x, y) in s.points.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
                    let at = to_px(x, y);
                    line(&mut img, at, at, c, 4);
                }
            } else {
                for w in s.points.windows(2) {
                    if w.iter().all(|p| p.0.is_finite() && p.1.is_finite()) {
                        line(&mut img, to_px(w[0].0, w[0].1), to_px(w[1].0, w[1].1), c, 2);
                    }
                }
            }
            if let (Some(share), Some(&(_, last_y))) = (s.past_axis.filter(|p| *p > 0.0), s.points.last()) {
                let note = format!("{:.0}% past >", share * 100.0);
                let (_, py) = to_px(x1, last_y);
                text(&mut img, LEFT + pw - text_width(&note) - 2, py - font::HEIGHT as i64 - 3 - 12 * i as i64, &note, c);
            }
            // Legend, bottom right inside the plot area.
            let ly = TOP + ph - 16 - 16 * (self.series.len() - 1 - i) as i64;
            let lx = LEFT + pw - 12 - text_width(&s.label) - 28;
            line(&mut img, (lx, ly + 5), (lx + 20, ly + 5), c, 3);
            text(&mut img, lx + 26, ly, &s.label, ink);
        }
        img
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        save_png(&self.render(), path)
    }
}

/// One bar per method (a median error each), coloured as in the line plots, the values
/// written above the bars and the names under them.
pub struct BarPlot {
    pub title: String,
    pub bars: Vec<(String, f64)>,
}

impl BarPlot {
    pub fn render(&self) -> RgbImage {
        let mut img = RgbImage::from_pixel(WIDTH, HEIGHT, Rgb([255, 255, 255]));
        let (pw, ph) = (WIDTH as i64 - LEFT - RIGHT, HEIGHT as i64 - TOP - BOTTOM);
        let finite = self.bars.iter().map(|b| b.1).filter(|v| v.is_finite());
        let top = finite.fold(0.0f64, f64::max).max(1e-9) * 1.15;
        let ink = INK;
        let y_px = |v: f64| TOP + ph - ((v / top).clamp(0.0, 1.0) * ph as f64).round() as i64;
        y_axis_and_title(&mut img, &self.title, ticks(0.0, top), y_px);
        let n = self.bars.len().max(1) as i64;
        let slot = pw / n;
        for (i, (label, v)) in self.bars.iter().enumerate() {
            let c = PALETTE[i % PALETTE.len()];
            let x0 = LEFT + i as i64 * slot + slot / 6;
            let x1 = LEFT + (i as i64 + 1) * slot - slot / 6;
            if v.is_finite() {
                for y in y_px(*v)..TOP + ph {
                    line(&mut img, (x0, y), (x1, y), c, 1);
                }
                let value = tick_label((v * 100.0).round() / 100.0);
                text(&mut img, (x0 + x1) / 2 - text_width(&value) / 2, y_px(*v) - font::HEIGHT as i64 - 2, &value, ink);
            }
            // The bar's name under it, on as many lines as its slot needs (three at most).
            let per_line = ((slot - 4) / font::WIDTH as i64).max(3) as usize;
            let ascii: String = label.chars().map(ascii_of).collect();
            let chars: Vec<char> = ascii.chars().collect();
            for (row, part) in chars.chunks(per_line).take(3).enumerate() {
                let part: String = part.iter().collect();
                text(&mut img, (x0 + x1) / 2 - text_width(&part) / 2, TOP + ph + 6 + row as i64 * 13, &part, ink);
            }
        }
        img
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        save_png(&self.render(), path)
    }
}

fn save_png(img: &RgbImage, path: &Path) -> Result<()> {
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|e| crate::error::input_err(path, None, format!("cannot encode PNG: {e}")))?;
    crate::fsutil::write_atomic(path, &bytes)
}

/// The cumulative histogram of `errors` at `steps` + 1 evenly spaced thresholds in [0, max]:
/// (threshold, share of errors at most it).
pub fn cumulative(errors: &[f64], max: f64, steps: usize) -> Vec<(f64, f64)> {
    let mut sorted: Vec<f64> = errors.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len().max(1) as f64;
    (0..=steps)
        .map(|i| {
            let x = max * i as f64 / steps as f64;
            (x, sorted.partition_point(|&e| e <= x) as f64 / n)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inked(img: &RgbImage, x: std::ops::Range<u32>, y: std::ops::Range<u32>) -> usize {
        x.flat_map(|px| y.clone().map(move |py| (px, py))).filter(|&(px, py)| img.get_pixel(px, py).0 != [255, 255, 255]).count()
    }

    #[test]
    fn accented_letters_are_drawn_as_their_ascii_base() {
        let draw = |s: &str| {
            let mut img = RgbImage::from_pixel(200, 20, Rgb([255, 255, 255]));
            text(&mut img, 0, 0, s, INK);
            img
        };
        assert_eq!(draw("Église Saint-Étienne"), draw("Eglise Saint-Etienne"));
        assert_eq!(draw("30°"), draw("30deg"));
        assert_ne!(draw("é"), draw("?"));
        assert_eq!(ascii_of('☃'), "?");
    }

    #[test]
    fn bars_carry_their_names_under_them() {
        let plot = BarPlot { title: "t".into(), bars: vec![("RPNet".into(), 2.0), ("SURFFull".into(), 1.0)] };
        let img = plot.render();
        let below_axis = (HEIGHT as i64 - BOTTOM + 6) as u32..(HEIGHT as i64 - BOTTOM + 19) as u32;
        let slot = (WIDTH as i64 - LEFT - RIGHT) / 2;
        for i in 0..2 {
            let x = (LEFT + i * slot) as u32..(LEFT + (i + 1) * slot) as u32;
            assert!(inked(&img, x, below_axis.clone()) > 20, "bar {i} has no name under it");
        }
    }

    /// A dotted series draws each point where it lies, one past the axes on their edge; a
    /// line through the same points draws the segment between them instead.
    #[test]
    fn dots_sit_at_their_points_and_past_the_axes_on_the_edge() {
        let points = vec![(1.0, 1.0), (5.0, 0.5)];
        let plot = |dots| LinePlot {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            x_range: (0.0, 2.0),
            y_range: (0.0, 2.0),
            series: vec![Series { label: String::new(), points: points.clone(), past_axis: None, dots }],
        };
        let (dots, lines) = (plot(true).render(), plot(false).render());
        let (pw, ph) = (WIDTH as i64 - LEFT - RIGHT, HEIGHT as i64 - TOP - BOTTOM);
        let at = |img: &RgbImage, x: i64, y: i64| img.get_pixel(x as u32, y as u32).0;
        let (centre, edge) = ((LEFT + pw / 2, TOP + ph / 2), (LEFT + pw, TOP + ph - ph / 4));
        assert_eq!(at(&dots, centre.0, centre.1), PALETTE[0]);
        assert_eq!(at(&dots, edge.0 - 1, edge.1), PALETTE[0], "the point past the x axis sits on its edge");
        // Halfway between them: the line passes, the dots leave it blank.
        let between = ((centre.0 + edge.0) / 2, (centre.1 + edge.1) / 2);
        assert_eq!(at(&lines, between.0, between.1), PALETTE[0]);
        assert_ne!(at(&dots, between.0, between.1), PALETTE[0]);
    }

    #[test]
    fn values_past_the_axis_are_marked() {
        let series = |past| Series { label: "m".into(), points: vec![(0.0, 0.0), (10.0, 0.6)], past_axis: past, dots: false };
        let plot = |past| LinePlot { title: "t".into(), x_label: "x".into(), y_label: "y".into(), x_range: (0.0, 10.0), y_range: (0.0, 1.0), series: vec![series(past)] };
        let (marked, plain) = (plot(Some(0.4)).render(), plot(None).render());
        let near_end = (WIDTH as i64 - RIGHT - 80) as u32..(WIDTH as i64 - RIGHT) as u32;
        let rows = TOP as u32..(HEIGHT as i64 - BOTTOM - 40) as u32;
        assert!(inked(&marked, near_end.clone(), rows.clone()) > inked(&plain, near_end, rows) + 30, "no mark for the 40 % past the axis");
    }
}
