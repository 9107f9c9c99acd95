//! Image preprocessing as in the paper and the authors' code: resize so the smaller side is
//! 256 (1920x1080 -> 455x256) with a triangle (bilinear) filter whose support widens with
//! the scale factor, so downscaling averages instead of aliasing; subtract the per-pixel
//! mean image of the training split (computed once and cached beside the scene); crop
//! 224x224 at random for training (the same window for both images of a pair by default)
//! and at the centre for testing.
//!
//! Network input is CHW f32 in BGR order on the 0-255 scale, minus the mean: the layout
//! of Caffe's GoogLeNet, whose ImageNet weights PoseNet and RPNet start from.

use super::cambridge::Frame;
use crate::rng::Rng;
use crate::error::{input_err, Result};
use image::RgbImage;
use std::path::{Path, PathBuf};

pub const SHORT_SIDE: u32 = 256;
pub const CROP: u32 = 224;

/// Decodes an image file (PNG or JPEG), naming the file (and where it was listed) on error.
pub fn decode(path: &Path, listed_at: &str) -> Result<RgbImage> {
    let reader = image::ImageReader::open(path).map_err(|e| input_err(path, None, format!("cannot open image: {e}{listed_at}")))?;
    let reader = reader.with_guessed_format().map_err(|e| input_err(path, None, format!("cannot read image: {e}{listed_at}")))?;
    let img = reader.decode().map_err(|e| input_err(path, None, format!("cannot decode image: {e}{listed_at}")))?;
    Ok(img.to_rgb8())
}

/// The size after resizing the smaller side to `short` (aspect kept, rounded).
pub fn resized_size(width: u32, height: u32, short: u32) -> (u32, u32) {
    if width <= height {
        (short, ((height as f64 * short as f64 / width as f64).round() as u32).max(1))
    } else {
        (((width as f64 * short as f64 / height as f64).round() as u32).max(1), short)
    }
}

pub fn resize_short_side(img: &RgbImage, short: u32) -> RgbImage {
    let (w, h) = resized_size(img.width(), img.height(), short);
    if (w, h) == img.dimensions() {
        return img.clone();
    }
    image::imageops::resize(img, w, h, image::imageops::FilterType::Triangle)
}

/// Decodes one frame of a scene and resizes its smaller side to `short` (SHORT_SIDE for the
/// paper's network; smaller networks read proportionally smaller frames).
pub fn load_resized(scene_root: &Path, frame_image: &str, listed_at: &str, short: u32) -> Result<RgbImage> {
    Ok(load_resized_with_width(scene_root, frame_image, listed_at, short)?.0)
}

/// `load_resized`, and the frame's width on disk (its focal length is in those pixels).
pub fn load_resized_with_width(scene_root: &Path, frame_image: &str, listed_at: &str, short: u32) -> Result<(RgbImage, u32)> {
    let path = scene_root.join(frame_image);
    let img = decode(&path, listed_at)?;
    refuse_tiny(&path, &img, listed_at)?;
    Ok((resize_short_side(&img, short), img.width()))
}

/// Below this many pixels on a side an image holds no view to speak of: resizing it to the
/// network's input would invent the whole picture.
pub const MIN_SIDE: u32 = 8;

/// Refuses an image under `MIN_SIDE` pixels on a side, naming the file. Frames and photos
/// smaller than the crop are otherwise upscaled like any other; only absurd sizes are refused.
pub fn refuse_tiny(path: &Path, img: &RgbImage, listed_at: &str) -> Result<()> {
    if img.width() < MIN_SIDE || img.height() < MIN_SIDE {
        return Err(input_err(path, None, format!("image is {}x{}, too small (under {MIN_SIDE} pixels on a side){listed_at}", img.width(), img.height())));
    }
    Ok(())
}

/// Why a photo of `width` x `height` is unlike the frames a network was trained on, one
/// sentence each; empty when nothing is. `mean` is those frames' mean image, resized to
/// `short` on the short side as the network reads them. The network knows only its training
/// camera: a photo in the other orientation, or of another shape, puts a different field
/// of view in its centre crop, and a photo smaller than `short` is upscaled, so the network
/// sees interpolated detail. Such a pose is less reliable; it is still computed.
pub fn photo_warnings(width: u32, height: u32, mean: &MeanImage, short: u32) -> Vec<String> {
    let mut out = Vec::new();
    let (photo, trained) = (elongation(width, height), elongation(mean.width, mean.height));
    let trained_on = format!("the network was trained on {} frames of {:.2}:1 ({}x{} as it reads them)", orientation(mean.width, mean.height), trained, mean.width, mean.height);
    if orientation(width, height) != orientation(mean.width, mean.height) {
        out.push(format!("the photo is {width}x{height}, {} {photo:.2}:1; {trained_on}", orientation(width, height)));
    } else if !shaped_like(width, height, mean) {
        out.push(format!("the photo's shape {width}x{height} ({photo:.2}:1) is not the training frames' (another camera or a crop): {trained_on}"));
    }
    if width.min(height) < short {
        out.push(format!("the photo's short side is {} pixels, under the {short} the network reads: it is upscaled {:.1}x", width.min(height), short as f64 / width.min(height) as f64));
    }
    out
}

/// How far apart (levels of 255) a pixel's channels may be in a grey image: a grey JPEG's
/// decode rounds its channels apart by a level or so.
const GREY_SPREAD: f32 = 3.0;

/// The gap between a pixel's largest and smallest channel.
fn channel_spread([r, g, b]: [f32; 3]) -> f32 {
    r.max(g).max(b) - r.min(g).min(b)
}

/// Whether every pixel's three channels are equal (within `GREY_SPREAD`): a monochrome
/// camera's photo, or one turned grey, whether stored with one channel or three.
pub fn is_grey(img: &RgbImage) -> bool {
    img.pixels().all(|p| channel_spread(p.0.map(f32::from)) <= GREY_SPREAD)
}

/// Why a photo's colours are unlike the training frames': a grey photo for a network that
/// learned from colour frames (their mean image has colour) reads as a colour view with
/// every hue gone, so the pose is less reliable. None when both are grey or both colour.
pub fn colour_warning(img: &RgbImage, mean: &MeanImage) -> Option<String> {
    let mean_is_grey = mean.data.chunks_exact(3).all(|p| channel_spread([p[0], p[1], p[2]]) <= GREY_SPREAD);
    (!mean_is_grey && is_grey(img)).then(|| "the photo is grey (one channel, or three equal ones); the network was trained on colour frames".to_string())
}

fn orientation(w: u32, h: u32) -> &'static str {
    if w > h {
        "landscape"
    } else if w < h {
        "portrait"
    } else {
        "square"
    }
}

/// Long side over short side.
fn elongation(w: u32, h: u32) -> f64 {
    w.max(h) as f64 / w.min(h).max(1) as f64
}

/// Whether an image of `width` x `height` has the training frames' shape (`mean`'s): the
/// same orientation and a long-to-short ratio within `ASPECT_TOLERANCE` of theirs. One a
/// resize's rounding puts a pixel off the mean's size still has.
pub fn shaped_like(width: u32, height: u32, mean: &MeanImage) -> bool {
    orientation(width, height) == orientation(mean.width, mean.height)
        && (elongation(width, height) / elongation(mean.width, mean.height) - 1.0).abs() <= ASPECT_TOLERANCE
}

/// How far a photo's long-to-short ratio may stray from the training frames' before
/// `photo_warnings` says so: 16:9 against 16:10 (1.78 and 1.60) is past it, the rounding of
/// a resize (130x73 for 1920x1080) is well within.
const ASPECT_TOLERANCE: f64 = 0.08;

/// The per-pixel mean of the resized training frames, HWC f32 on the 0-255 scale.
#[derive(Debug, Clone, PartialEq)]
pub struct MeanImage {
    pub width: u32,
    pub height: u32,
    pub images: usize,
    pub data: Vec<f32>,
}

const MEAN_MAGIC: &[u8; 8] = b"RPNMEAN1";


impl MeanImage {
    /// Its centre `crop` x `crop` window as the network sees images: CHW, BGR.
    pub fn centre_crop_bgr_chw(&self, crop: u32) -> Vec<f32> {
        let m = self.centre_crop(crop);
        let plane = (crop * crop) as usize;
        let mut out = vec![0.0; 3 * plane];
        for (i, px) in m.data.chunks_exact(3).enumerate() {
            for (c, ch) in [2usize, 1, 0].into_iter().enumerate() {
                out[c * plane + i] = px[ch];
            }
        }
        out
    }

    /// The mean's centre `crop` x `crop` window, as a mean image of that size.
    pub fn centre_crop(&self, crop: u32) -> MeanImage {
        let w = centre_window(self.width, self.height, crop);
        let data = (0..crop as usize)
            .flat_map(|y| {
                let row = ((w.y as usize + y) * self.width as usize + w.x as usize) * 3;
                self.data[row..row + crop as usize * 3].iter().copied()
            })
            .collect();
        MeanImage { width: crop, height: crop, images: self.images, data }
    }

    /// Where the cache of a scene's mean image at a short side lives.
    pub fn cache_path(scene_root: &Path, short: u32) -> PathBuf {
        scene_root.join(format!("mean_image_{short}.bin"))
    }

    /// Computes the mean over `frames` (decoding on `workers` threads).
    pub fn compute(scene_root: &Path, frames: &[Frame], workers: usize, short: u32) -> Result<MeanImage> {
        if frames.is_empty() {
            return Err(input_err(scene_root, None, "no training frames to average"));
        }
        // Each worker sums the frames it pulls (one running sum per worker, not one image
        // per frame held), then the partial sums are added.
        let next = std::sync::atomic::AtomicUsize::new(0);
        let workers = workers.clamp(1, frames.len());
        let partials = crate::workers::parallel_map(workers, workers, |_| -> Result<Option<(u32, u32, Vec<f64>)>> {
            let mut acc: Option<(u32, u32, Vec<f64>)> = None;
            loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(frame) = frames.get(i) else { return Ok(acc) };
                let img = load_resized(scene_root, &frame.image, &frame.listed_at(), short)?;
                let sum = acc.get_or_insert_with(|| (img.width(), img.height(), vec![0.0; img.as_raw().len()]));
                if (sum.0, sum.1) != img.dimensions() {
                    return Err(input_err(
                        &scene_root.join(&frame.image),
                        None,
                        format!("resized to {}x{} but other frames are {}x{}{}", img.width(), img.height(), sum.0, sum.1, frame.listed_at()),
                    ));
                }
                for (s, p) in sum.2.iter_mut().zip(img.as_raw()) {
                    *s += *p as f64;
                }
            }
        })?;
        let mut total: Option<(u32, u32, Vec<f64>)> = None;
        for part in partials {
            let Some(part) = part else { continue };
            match &mut total {
                None => total = Some(part),
                Some(t) if (t.0, t.1) == (part.0, part.1) => t.2.iter_mut().zip(&part.2).for_each(|(a, b)| *a += b),
                Some(t) => return Err(input_err(scene_root, None, format!("training frames resize to both {}x{} and {}x{}", t.0, t.1, part.0, part.1))),
            }
        }
        let (width, height, sum) = total.expect("at least one frame");
        let n = frames.len() as f64;
        Ok(MeanImage { width, height, images: frames.len(), data: sum.into_iter().map(|v| (v / n) as f32).collect() })
    }

    /// The cached mean of the scene's training split, computing and caching it when missing
    /// or stale (the cache records a fingerprint of dataset_train.txt and of each frame's
    /// size and time). The cache lives in the scene folder, or in the user's cache folder
    /// when the scene cannot be written (a read-only dataset), or nowhere.
    pub fn for_scene(scene_root: &Path, train: &[Frame], workers: usize, short: u32) -> Result<MeanImage> {
        let fp = crate::data::fingerprint::frames(scene_root, crate::data::cambridge::Split::Train, train)?;
        let places: Vec<PathBuf> = [Some(MeanImage::cache_path(scene_root, short)), MeanImage::user_cache_path(scene_root, short)].into_iter().flatten().collect();
        for cache in &places {
            if let Ok(bytes) = std::fs::read(cache) {
                if let Some(mean) = MeanImage::decode_cache(&bytes, fp) {
                    return Ok(mean);
                }
            }
        }
        let mean = MeanImage::compute(scene_root, train, workers, short)?;
        let bytes = mean.encode_cache(fp);
        let _cached = places.iter().any(|cache| cache.parent().is_some_and(|d| std::fs::create_dir_all(d).is_ok()) && crate::fsutil::write_atomic(cache, &bytes).is_ok());
        Ok(mean)
    }

    /// The cache's place outside the scene: $RPNET_CACHE, else $XDG_CACHE_HOME/rpnet-gpu,
    /// else ~/.cache/rpnet-gpu; one file per scene folder and short side.
    fn user_cache_path(scene_root: &Path, short: u32) -> Option<PathBuf> {
        let xdg = || std::env::var_os("XDG_CACHE_HOME").map(PathBuf::from).or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")));
        let base = std::env::var_os("RPNET_CACHE").map(PathBuf::from).or_else(|| xdg().map(|d| d.join("rpnet-gpu")))?;
        let canonical = std::fs::canonicalize(scene_root).ok()?;
        let key = crate::data::fingerprint::Fnv64::default().bytes(canonical.to_string_lossy().as_bytes()).hex();
        Some(base.join(format!("mean_image_{short}_{key}.bin")))
    }

    fn encode_cache(&self, fingerprint: u64) -> Vec<u8> {
        let mut out = Vec::with_capacity(32 + self.data.len() * 4);
        out.extend_from_slice(MEAN_MAGIC);
        out.extend_from_slice(&fingerprint.to_le_bytes());
        out.extend_from_slice(&self.width.to_le_bytes());
        out.extend_from_slice(&self.height.to_le_bytes());
        out.extend_from_slice(&(self.images as u64).to_le_bytes());
        out.extend_from_slice(bytemuck::cast_slice(&self.data));
        out
    }

    fn decode_cache(bytes: &[u8], fingerprint: u64) -> Option<MeanImage> {
        let rest = bytes.strip_prefix(MEAN_MAGIC)?;
        let word = |at: usize, n: usize| rest.get(at..at + n);
        if u64::from_le_bytes(word(0, 8)?.try_into().ok()?) != fingerprint {
            return None;
        }
        let width = u32::from_le_bytes(word(8, 4)?.try_into().ok()?);
        let height = u32::from_le_bytes(word(12, 4)?.try_into().ok()?);
        let images = u64::from_le_bytes(word(16, 8)?.try_into().ok()?) as usize;
        let data = rest.get(24..)?;
        if data.len() != width as usize * height as usize * 3 * 4 {
            return None;
        }
        Some(MeanImage { width, height, images, data: bytemuck::pod_collect_to_vec(data) })
    }
}

/// The top-left corner of a crop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    pub x: u32,
    pub y: u32,
}

pub fn centre_window(width: u32, height: u32, crop: u32) -> Window {
    Window { x: width.saturating_sub(crop) / 2, y: height.saturating_sub(crop) / 2 }
}

/// A crop at `at` (0 to 1) along the frame's long side, centred on its short side:
/// `at` 0.5 is the centre crop, and evenly spaced values tile the frame's width (the
/// dense crops PoseNet averaged at test time).
pub fn window_along(width: u32, height: u32, crop: u32, at: f64) -> Window {
    let centre = centre_window(width, height, crop);
    // Rounded down as centre_window does, so 0.5 is exactly the centre crop.
    let along = |slack: u32| (at.clamp(0.0, 1.0) * slack as f64 + 1e-9).floor() as u32;
    if width >= height {
        Window { x: along(width.saturating_sub(crop)), ..centre }
    } else {
        Window { y: along(height.saturating_sub(crop)), ..centre }
    }
}

pub fn random_window(width: u32, height: u32, crop: u32, rng: &mut Rng) -> Window {
    Window { x: rng.below((width.saturating_sub(crop) + 1) as usize) as u32, y: rng.below((height.saturating_sub(crop) + 1) as usize) as u32 }
}

/// `to_network_input` for a frame of any shape: one of the mean's shape is cropped at `w`
/// minus the mean's same window; one of another shape (test frames of another camera,
/// another scene) is cropped at `w` minus `mean_centre` (the mean's centre crop), as
/// `centre_input` treats photos.
pub fn to_network_input_any(img: &RgbImage, mean: &MeanImage, mean_centre: &MeanImage, w: Window, crop: u32, out: &mut [f32]) -> Result<()> {
    if img.dimensions() == (mean.width, mean.height) {
        return to_network_input(img, mean, w, crop, out);
    }
    if w.x + crop > img.width() || w.y + crop > img.height() {
        return Err(crate::Error::Shape { op: "preprocess", detail: format!("crop {crop} at {w:?} of {}x{}", img.width(), img.height()) });
    }
    let cropped = image::imageops::crop_imm(img, w.x, w.y, crop, crop).to_image();
    to_network_input(&cropped, mean_centre, Window { x: 0, y: 0 }, crop, out)
}

/// Crops `img` at `w`, subtracts the mean, and writes CHW BGR f32 into `out` (3 * crop^2).
pub fn to_network_input(img: &RgbImage, mean: &MeanImage, w: Window, crop: u32, out: &mut [f32]) -> Result<()> {
    if (img.width(), img.height()) != (mean.width, mean.height) {
        return Err(crate::Error::Shape {
            op: "preprocess",
            detail: format!("image {}x{} but the mean image is {}x{}", img.width(), img.height(), mean.width, mean.height),
        });
    }
    if w.x + crop > img.width() || w.y + crop > img.height() || out.len() != (3 * crop * crop) as usize {
        return Err(crate::Error::Shape { op: "preprocess", detail: format!("crop {crop} at {w:?} of {}x{}", img.width(), img.height()) });
    }
    let plane = (crop * crop) as usize;
    let raw = img.as_raw();
    let row_len = img.width() as usize * 3;
    for y in 0..crop as usize {
        let src_row = (w.y as usize + y) * row_len;
        for x in 0..crop as usize {
            let s = src_row + (w.x as usize + x) * 3;
            let o = y * crop as usize + x;
            // RGB in the file, BGR for the network.
            for (c, ch) in [2usize, 1, 0].into_iter().enumerate() {
                out[c * plane + o] = raw[s + ch] as f32 - mean.data[s + ch];
            }
        }
    }
    Ok(())
}

/// The network input of one photo at test time: resized to `short` on its short side, its
/// centre crop minus the centre crop of the mean image, CHW BGR into `out` (3 * crop^2).
/// The same as training's test-time input when the photo has the training frames' shape;
/// photos of other shapes take the mean's centre.
pub fn centre_input(img: &RgbImage, mean: &MeanImage, short: u32, crop: u32, out: &mut [f32]) -> Result<()> {
    let img = resize_short_side(img, short);
    if img.width() < crop || img.height() < crop {
        return Err(crate::Error::Shape { op: "centre_input", detail: format!("resized to {}x{}, smaller than the {crop} crop", img.width(), img.height()) });
    }
    let iw = centre_window(img.width(), img.height(), crop);
    let cropped = image::imageops::crop_imm(&img, iw.x, iw.y, crop, crop).to_image();
    to_network_input(&cropped, &mean.centre_crop(crop), Window { x: 0, y: 0 }, crop, out)
}
