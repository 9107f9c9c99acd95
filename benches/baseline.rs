//! The classical baseline's stages on frames of the built-in scene at the real frame size
//! (1920x1080) and at the small mode's 224 crop, one thread: SURF and SIFT extraction per
//! frame, brute-force cross-checked matching per pair, RANSAC and pose recovery per pair.
//! `scripts/compare_opencv.py` times OpenCV's pipeline on the same kind of frames.
//!
//!     cargo bench --bench baseline [-- FILTER]
//!
//! Prints: baseline stage=<name> size=<WxH> ms=<median> keypoints=<mean>

use rpnet_gpu::baseline::{estimate, match_descriptors, scenario_image, sift_features, surf_features, BaselineConfig, Features, Mode};
use rpnet_gpu::data::synth::{self, SynthConfig};
use rpnet_gpu::metrics::median;
use std::time::Instant;

fn main() {
    let filter = std::env::args().skip(1).find(|a| !a.starts_with("--")).unwrap_or_default();
    let dir = std::env::temp_dir().join("rpnet-bench-baseline-frames");
    let cfg = SynthConfig { train_sequences: 0, test_sequences: 1, frames_per_sequence: 14, points: 10, ..SynthConfig::builtin() };
    let stamp = dir.join("config.txt");
    if std::fs::read_to_string(&stamp).ok() != Some(format!("{cfg:?}")) {
        let t = Instant::now();
        synth::generate(&dir, &cfg, |_, _| {}).unwrap();
        std::fs::write(&stamp, format!("{cfg:?}")).unwrap();
        eprintln!("rendered {} frames of 1920x1080 in {:.1} s", cfg.frames_per_sequence, t.elapsed().as_secs_f64());
    }
    let frames: Vec<image::RgbImage> = (1..=cfg.frames_per_sequence).map(|i| image::open(dir.join(format!("seq1/frame{i:05}.png"))).unwrap().to_rgb8()).collect();
    for mode in [Mode::Full, Mode::Small] {
        let scenario: Vec<_> = frames.iter().map(|f| scenario_image(f, cfg.focal_at(f.width()), mode)).collect();
        let size = format!("{}x{}", scenario[0].0.width(), scenario[0].0.height());
        for (name, extract) in [("surf", surf_features as fn(&image::RgbImage) -> Features), ("sift", sift_features)] {
            if !format!("{name}_{size}").contains(&filter) {
                continue;
            }
            let mut times = Vec::new();
            let mut features = Vec::new();
            for (img, _) in &scenario {
                let t = Instant::now();
                features.push(extract(img));
                times.push(t.elapsed().as_secs_f64() * 1e3);
            }
            let kp = features.iter().map(|f| f.keypoints.len()).sum::<usize>() as f64 / features.len() as f64;
            println!("baseline stage={name}_features size={size} ms={:.1} keypoints={kp:.0}", median(times));
            // Pairs 6 frames apart (the pair rule's nearest offset).
            let (mut match_ms, mut ransac_ms) = (Vec::new(), Vec::new());
            let bc = BaselineConfig { mode, ..BaselineConfig::default() };
            for i in 0..features.len().saturating_sub(6) {
                let (a, b) = (&features[i], &features[i + 6]);
                let t = Instant::now();
                let m = match_descriptors(&a.descriptors, &b.descriptors, bc.keep_matches, bc.ratio);
                match_ms.push(t.elapsed().as_secs_f64() * 1e3);
                std::hint::black_box(m);
                let t = Instant::now();
                let _ = std::hint::black_box(estimate(a, &scenario[i].1, b, &scenario[i + 6].1, &bc));
                ransac_ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
            if !match_ms.is_empty() {
                println!("baseline stage={name}_match size={size} ms={:.1} keypoints={kp:.0}", median(match_ms.clone()));
                let est = median(ransac_ms.clone()) - median(match_ms);
                println!("baseline stage={name}_ransac_and_pose size={size} ms={:.1} keypoints={kp:.0}", est.max(0.0));
            }
        }
    }
}
