//! The synthetic scene's renderer: a small scene of the built-in street (two training walks
//! of 12 frames at 455x256, one test walk of 6 frames at 1920x1080, the built-in job's
//! sizes) written by `synth::generate` with every worker, and the fractal noise that most of
//! a render's time goes to, one thread. The checksum covers every frame's bytes, so a
//! speed-up that must not change the scene can be checked in the same run.
//!
//!     cargo bench --bench render [-- FILTER]
//!
//! Prints: render stage=scene frames=<n> s=<median> checksum=<hex>
//!         render stage=fbm octaves=<n> ns_per_call=<fastest> median=<median>

use rpnet_gpu::data::synth::{self, noise, SynthConfig};
use rpnet_gpu::metrics::median;
use std::time::Instant;

/// FNV-1a over the frames' bytes in name order.
fn checksum(dir: &std::path::Path) -> u64 {
    let mut files: Vec<_> = walk(dir).into_iter().filter(|p| p.extension().is_some_and(|e| e == "png")).collect();
    files.sort();
    let mut h = 0xcbf29ce484222325u64;
    for f in files {
        for b in std::fs::read(&f).unwrap() {
            h = (h ^ b as u64).wrapping_mul(0x100000001b3);
        }
    }
    h
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

fn main() {
    let filter = std::env::args().skip(1).find(|a| !a.starts_with("--")).unwrap_or_default();
    if "scene".contains(&filter) || filter.is_empty() {
        let dir = std::env::temp_dir().join("rpnet-bench-render");
        let cfg = SynthConfig { train_sequences: 2, test_sequences: 1, frames_per_sequence: 12, test_frames_per_sequence: Some(6), hard_walks: (0, 0), ..SynthConfig::builtin() };
        let mut times = Vec::new();
        let mut sums = Vec::new();
        for _ in 0..3 {
            let t = Instant::now();
            let summary = synth::generate(&dir, &cfg, |_, _| {}).unwrap();
            times.push(t.elapsed().as_secs_f64());
            sums.push(checksum(&dir));
            assert_eq!(summary.train_frames + summary.test_frames, 30);
        }
        // The render is a pure function of the config: three runs, one scene.
        assert!(sums.windows(2).all(|w| w[0] == w[1]), "the scene changed between runs: {sums:x?}");
        println!("render stage=scene frames=30 s={:.2} checksum={:016x}", median(times), sums[0]);
    }
    if "fbm".contains(&filter) || filter.is_empty() {
        // Footprints from a near wall's to a far one's, as the facades' textures see them.
        for octaves in [4u32, 9] {
            let mut times = Vec::new();
            let mut acc = 0.0;
            for _ in 0..31 {
                let t = Instant::now();
                let n = 100_000;
                for i in 0..n {
                    let (u, v) = (i as f64 * 0.0137 - 2000.0, (i % 977) as f64 * 0.011);
                    let fp = 0.002 * (1.0 + (i % 61) as f64);
                    acc += noise::fbm(u, v, i as u64 & 0xff, 2.5, octaves, 0.6, fp);
                }
                times.push(t.elapsed().as_secs_f64() * 1e9 / n as f64);
            }
            std::hint::black_box(acc);
            // The fastest of many short runs: this VM's neighbours take whole slices of a run.
            let fastest = times.iter().copied().fold(f64::INFINITY, f64::min);
            println!("render stage=fbm octaves={octaves} ns_per_call={:.1} median={:.1}", fastest, median(times));
        }
    }
}
