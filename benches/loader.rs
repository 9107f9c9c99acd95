//! The batch loader on full-size frames: renders a few 1920x1080 PNG frames (the size of
//! the real Cambridge frames), then times decode + resize + crop + normalise through the
//! loader with the in-memory cache off, for 1 worker and for every core.
//!
//!     cargo bench --bench loader
//!
//! Prints: loader frames=1920x1080 workers=<n> images_per_s=<value> pairs_per_s=<value>

use rpnet_gpu::data::cambridge::Scene;
use rpnet_gpu::data::loader::{Loader, LoaderConfig};
use rpnet_gpu::data::pairs::{generate_pairs, PairRecord};
use rpnet_gpu::rng::Rng;
use rpnet_gpu::data::preprocess::{self, MeanImage};
use rpnet_gpu::data::synth::{self, SynthConfig};
use std::time::Instant;

fn main() {
    let dir = std::env::temp_dir().join("rpnet-bench-loader-1080p");
    if !dir.join("dataset_train.txt").exists() {
        let cfg = SynthConfig { width: 1920, height: 1080, train_sequences: 1, test_sequences: 1, frames_per_sequence: 28, points: 10, ..Default::default() };
        let t = Instant::now();
        synth::generate(&dir, &cfg, |_, _| {}).unwrap();
        eprintln!("rendered 56 frames of 1920x1080 in {:.1} s", t.elapsed().as_secs_f64());
    }
    let scene = Scene::open(&dir).unwrap();
    let mean = MeanImage::for_scene(&dir, &scene.train, 2, preprocess::SHORT_SIDE).unwrap();
    let all: Vec<usize> = (0..scene.train.len()).collect();
    let pairs: Vec<PairRecord> =
        generate_pairs(&scene.train, &all, &mut Rng::new(1)).into_iter().map(|(a, b)| PairRecord::from_frames(&scene.train[a], &scene.train[b])).collect();
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(2);
    let mut counts = vec![1, cores];
    counts.dedup();
    for workers in counts {
        let cfg = LoaderConfig { batch_pairs: 4, workers, cache_bytes: 0, epochs: Some(1), ..Default::default() };
        let n_batches = 6;
        let t = Instant::now();
        let loader = Loader::start(dir.clone(), pairs.clone(), mean.clone(), cfg).unwrap();
        let got: usize = loader.take(n_batches).map(|b| b.unwrap().pairs.len()).sum();
        let s = t.elapsed().as_secs_f64();
        println!("loader frames=1920x1080 workers={workers} images_per_s={:.1} pairs_per_s={:.1}", 2.0 * got as f64 / s, got as f64 / s);
    }
}
