//! The batch loader: background threads decode, resize, crop and normalise the pairs of the
//! next batches into a bounded queue, so the trainer never waits on decoding when the
//! queue keeps up. Batches come out in a fixed order that depends only on the seed (workers
//! finish out of order; the loader puts them back in order).

use super::pairs::PairRecord;
use crate::rng::Rng;
use super::preprocess::{load_resized_with_width, window_along, random_window, to_network_input_any, MeanImage, Window, CROP, SHORT_SIDE};
use crate::error::{input_err, Error, Result};
use image::RgbImage;
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::{Arc, Mutex};

#[derive(Debug, Clone)]
pub struct LoaderConfig {
    pub batch_pairs: usize,
    pub workers: usize,
    /// Batches prepared ahead of the consumer.
    pub queue_depth: usize,
    pub crop: u32,
    /// Frames are resized so their smaller side is this (the mean image must match).
    pub short_side: u32,
    /// Training: shuffled pairs and random crops; otherwise the list's order and centre crops.
    pub train: bool,
    /// Random crop windows when training (else centre crops, shuffled all the same).
    pub random_crops: bool,
    /// The same crop window for both images of a pair (the authors' choice).
    pub same_window: bool,
    /// Where the crop sits along a frame's long side when not training at random: 0 at
    /// its start, 0.5 centred, 1 at its end (the short side is always centred).
    pub long_side_at: f64,
    /// When training, flip each pair left to right with probability 1/2, its poses mirrored
    /// to match (`PairRecord::mirrored`): twice the distinct pairs, labels still exact.
    pub mirror: bool,
    pub seed: u64,
    /// Passes over the pairs; None repeats forever.
    pub epochs: Option<usize>,
    /// Keep decoded, resized frames in memory up to this many bytes (0: decode every time).
    pub cache_bytes: usize,
    /// Drop the last batch when it would be short (training wants equal batches).
    pub drop_last: bool,
    /// The first batch to produce: a resumed run skips the batches it already trained on
    /// and then sees exactly the batches an uninterrupted run would have.
    pub start_batch: usize,
}

impl Default for LoaderConfig {
    fn default() -> LoaderConfig {
        LoaderConfig {
            batch_pairs: 4,
            workers: crate::workers::default_count(),
            queue_depth: 4,
            crop: CROP,
            short_side: SHORT_SIDE,
            train: true,
            random_crops: true,
            same_window: true,
            long_side_at: 0.5,
            mirror: false,
            seed: 1,
            epochs: Some(1),
            cache_bytes: 2 << 30,
            drop_last: false,
            start_batch: 0,
        }
    }
}

/// One batch: images [2B, 3, crop, crop] (the B first images of the pairs, then the B
/// second ones), the pairs they came from, and where each image's crop sits (same order).
#[derive(Debug, Clone)]
pub struct Batch {
    pub index: usize,
    pub epoch: usize,
    pub images: Vec<f32>,
    pub pairs: Vec<PairRecord>,
    pub crops: Vec<CropView>,
}

/// Where a crop sits in its frame: its centre `dx` pixels right of and `dy` below the
/// frame's centre, in the resized frame's pixels (as the network sees it: mirrored with the
/// image), and `scale`, the resized frame's width over the width on disk (the frame's focal
/// length times `scale` is the focal length in those pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropView {
    pub dx: f64,
    pub dy: f64,
    pub scale: f64,
}

/// Resized frames (with their width on disk) kept after their first decode, keyed by short
/// side and name. Loaders given one cache share it: `eval --crops N` runs a loader per crop
/// position and decodes each frame once.
#[derive(Clone, Default)]
pub struct FrameCache(Arc<Mutex<FrameStore>>);

#[derive(Default)]
struct FrameStore {
    frames: HashMap<(u32, String), (Arc<RgbImage>, u32)>,
    bytes: usize,
    decodes: usize,
}

impl FrameCache {
    pub fn new() -> FrameCache {
        FrameCache::default()
    }

    /// Frames decoded through this cache so far (each at most once while it has room).
    pub fn decodes(&self) -> usize {
        self.0.lock().unwrap().decodes
    }
}

/// A batch to build: which pairs, and the crop windows decided up front from the seed.
struct Job {
    index: usize,
    epoch: usize,
    pairs: Vec<usize>,
    seed: u64,
}

struct Shared {
    root: PathBuf,
    pairs: Vec<PairRecord>,
    mean: MeanImage,
    /// The mean's centre crop: what frames of another shape than the mean's subtract.
    mean_centre: MeanImage,
    cfg: LoaderConfig,
    cache: FrameCache,
    stop: AtomicBool,
}

impl Shared {
    /// The resized frame and its width on disk.
    fn frame(&self, image: &str, listed_at: &str) -> Result<(Arc<RgbImage>, u32)> {
        let key = (self.cfg.short_side, image.to_string());
        if let Some(entry) = self.cache.0.lock().unwrap().frames.get(&key) {
            return Ok(entry.clone());
        }
        let (img, width) = load_resized_with_width(&self.root, image, listed_at, self.cfg.short_side)?;
        let img = Arc::new(img);
        let mut store = self.cache.0.lock().unwrap();
        store.decodes += 1;
        let bytes = img.as_raw().len();
        if store.bytes + bytes <= self.cfg.cache_bytes {
            store.bytes += bytes;
            store.frames.insert(key, (img.clone(), width));
        }
        Ok((img, width))
    }

    fn build(&self, job: &Job) -> Result<Batch> {
        let crop = self.cfg.crop;
        let per_image = (3 * crop * crop) as usize;
        let b = job.pairs.len();
        let mut images = vec![0.0f32; 2 * b * per_image];
        let mut rng = Rng::new(job.seed);
        // The flips draw from their own stream, so turning mirroring on leaves the crops as they were.
        let mut flips = Rng::new(job.seed ^ 0x6D69_7272_6F72);
        let mut records = Vec::with_capacity(b);
        let (mut views_a, mut views_b) = (Vec::with_capacity(b), Vec::with_capacity(b));
        for (slot, &pi) in job.pairs.iter().enumerate() {
            let pair = &self.pairs[pi];
            let listed_at = pair.listed_at();
            let ((ia, width_a), (ib, width_b)) = (self.frame(&pair.image_a, &listed_at)?, self.frame(&pair.image_b, &listed_at)?);
            let window = |img: &RgbImage, rng: &mut Rng| -> Window {
                if self.cfg.train && self.cfg.random_crops {
                    random_window(img.width(), img.height(), crop, rng)
                } else {
                    window_along(img.width(), img.height(), crop, self.cfg.long_side_at)
                }
            };
            let wa = window(&ia, &mut rng);
            let wb = if self.cfg.same_window { wa } else { window(&ib, &mut rng) };
            let check = |img: &RgbImage, name: &str| {
                if img.width() < crop || img.height() < crop {
                    Err(input_err(&self.root.join(name), None, format!("resized to {}x{}, smaller than the {crop} crop{listed_at}", img.width(), img.height())))
                } else {
                    Ok(())
                }
            };
            check(&ia, &pair.image_a)?;
            check(&ib, &pair.image_b)?;
            let (out_a, out_b) = (slot * per_image..(slot + 1) * per_image, (b + slot) * per_image..(b + slot + 1) * per_image);
            to_network_input_any(&ia, &self.mean, &self.mean_centre, wa, crop, &mut images[out_a.clone()])?;
            to_network_input_any(&ib, &self.mean, &self.mean_centre, wb, crop, &mut images[out_b.clone()])?;
            let view = |img: &RgbImage, w: Window, width: u32| CropView {
                dx: w.x as f64 + crop as f64 / 2.0 - img.width() as f64 / 2.0,
                dy: w.y as f64 + crop as f64 / 2.0 - img.height() as f64 / 2.0,
                scale: img.width() as f64 / width as f64,
            };
            let (mut va, mut vb) = (view(&ia, wa, width_a), view(&ib, wb, width_b));
            if self.cfg.train && self.cfg.mirror && flips.next_u64() >> 63 == 1 {
                flip_left_right(&mut images[out_a], crop as usize);
                flip_left_right(&mut images[out_b], crop as usize);
                records.push(pair.mirrored());
                (va.dx, vb.dx) = (-va.dx, -vb.dx);
            } else {
                records.push(pair.clone());
            }
            views_a.push(va);
            views_b.push(vb);
        }
        views_a.extend(views_b);
        Ok(Batch { index: job.index, epoch: job.epoch, images, pairs: records, crops: views_a })
    }
}

/// Reverses every row of a [channels, crop, crop] image.
fn flip_left_right(image: &mut [f32], crop: usize) {
    for row in image.chunks_exact_mut(crop) {
        row.reverse();
    }
}

/// Iterates over batches, prepared in the background.
pub struct Loader {
    rx: Option<Receiver<(usize, Result<Batch>)>>,
    pending: BTreeMap<usize, Result<Batch>>,
    next: usize,
    total: Option<usize>,
    batches_per_epoch: usize,
    shared: Arc<Shared>,
    workers: Vec<std::thread::JoinHandle<()>>,
}

impl Loader {
    /// Starts the workers. `root` is the scene folder the pairs' image paths are relative to.
    pub fn start(root: PathBuf, pairs: Vec<PairRecord>, mean: MeanImage, cfg: LoaderConfig) -> Result<Loader> {
        Loader::start_with_cache(root, pairs, mean, cfg, FrameCache::new())
    }

    /// `start`, keeping decoded frames in `cache` (which other loaders may share).
    pub fn start_with_cache(root: PathBuf, pairs: Vec<PairRecord>, mean: MeanImage, cfg: LoaderConfig, cache: FrameCache) -> Result<Loader> {
        if pairs.is_empty() {
            return Err(input_err(&root, None, "no pairs to load"));
        }
        if cfg.batch_pairs == 0 {
            return Err(Error::Shape { op: "loader", detail: "batch of 0 pairs".into() });
        }
        let n = pairs.len();
        let batches_per_epoch = if cfg.drop_last { n / cfg.batch_pairs } else { n.div_ceil(cfg.batch_pairs) };
        if batches_per_epoch == 0 {
            return Err(Error::Shape { op: "loader", detail: format!("{n} pairs do not fill one batch of {}", cfg.batch_pairs) });
        }
        let total = cfg.epochs.map(|e| e * batches_per_epoch);
        if mean.width < cfg.crop || mean.height < cfg.crop {
            return Err(Error::Shape { op: "loader", detail: format!("the mean image is {}x{}, smaller than the {} crop", mean.width, mean.height, cfg.crop) });
        }
        let mean_centre = mean.centre_crop(cfg.crop);
        let shared = Arc::new(Shared { root, pairs, mean, mean_centre, cfg: cfg.clone(), cache, stop: AtomicBool::new(false) });
        // Workers claim batch numbers in order; the bounded channel holds them back when the
        // consumer is slow.
        let (tx, rx) = sync_channel(cfg.queue_depth.max(1));
        let counter = Arc::new(AtomicUsize::new(cfg.start_batch));
        let order_cache: Arc<Mutex<HashMap<usize, Vec<usize>>>> = Arc::new(Mutex::new(HashMap::new()));
        let workers = (0..cfg.workers.max(1))
            .map(|_| {
                let (shared, tx, counter, order_cache) = (shared.clone(), tx.clone(), counter.clone(), order_cache.clone());
                std::thread::spawn(move || loop {
                    if shared.stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let index = counter.fetch_add(1, Ordering::Relaxed);
                    if total.is_some_and(|t| index >= t) {
                        return;
                    }
                    let epoch = index / batches_per_epoch;
                    let within = index % batches_per_epoch;
                    let order = order_cache
                        .lock()
                        .unwrap()
                        .entry(epoch)
                        .or_insert_with(|| {
                            let mut order: Vec<usize> = (0..shared.pairs.len()).collect();
                            if shared.cfg.train {
                                Rng::new(shared.cfg.seed.wrapping_add(epoch as u64 * 0x1000193)).shuffle(&mut order);
                            }
                            order
                        })
                        .clone();
                    let start = within * shared.cfg.batch_pairs;
                    let end = (start + shared.cfg.batch_pairs).min(order.len());
                    let job = Job { index, epoch, pairs: order[start..end].to_vec(), seed: shared.cfg.seed ^ (index as u64).wrapping_mul(0x9E3779B97F4A7C15) };
                    let result = shared.build(&job);
                    if tx.send((index, result)).is_err() {
                        return;
                    }
                })
            })
            .collect();
        Ok(Loader { rx: Some(rx), pending: BTreeMap::new(), next: cfg.start_batch, total, batches_per_epoch, shared, workers })
    }

    /// Batches per pass over the pairs.
    pub fn batches_per_epoch(&self) -> usize {
        self.batches_per_epoch
    }
}

impl Iterator for Loader {
    type Item = Result<Batch>;

    fn next(&mut self) -> Option<Result<Batch>> {
        if self.total.is_some_and(|t| self.next >= t) {
            return None;
        }
        loop {
            if let Some(b) = self.pending.remove(&self.next) {
                self.next += 1;
                return Some(b);
            }
            match self.rx.as_ref()?.recv() {
                Ok((i, b)) => {
                    self.pending.insert(i, b);
                }
                Err(_) => return None,
            }
        }
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        // Closing the queue makes a worker's next send fail, so none stays blocked on it.
        drop(self.rx.take());
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}
