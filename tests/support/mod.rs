//! What the command-line tests share: running the binary, scratch folders, one tiny
//! synthetic scene per test binary, the tiny network's training arguments.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The program as the tests run it: on one replica unless a test asks for more with
/// `--replicas`. Most of a tiny run's time is creating its pipelines (0.1-0.9 s each for
/// the large GEMM and convolution kernels on lavapipe), and a second replica is a second
/// device that creates them all again: twice the CPU, for nothing the test looks at.
pub fn command() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rpnet-gpu"));
    c.env("RPNET_REPLICAS", "1");
    c
}

pub fn run(args: &[&str]) -> (i32, String, String) {
    outcome(command().args(args))
}

/// A prepared command's exit code (-1 when killed), stdout and stderr.
pub fn outcome(command: &mut Command) -> (i32, String, String) {
    let out = command.output().expect("run rpnet-gpu");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

/// A fresh folder under cargo's temporary folder for tests (target/tmp): what a test leaves
/// there, such as the shared scene, goes with `cargo clean` instead of piling up in /tmp.
pub fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("rpnet-{}-{name}-{}", env!("CARGO_CRATE_NAME"), std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// One tiny scene for every test (96x64 frames, 3 training and 1 test walks).
pub fn scene() -> &'static Path {
    static SCENE: OnceLock<PathBuf> = OnceLock::new();
    SCENE.get_or_init(|| {
        let dir = scratch("scene");
        let (code, out, err) =
            run(&["synth", "--out", dir.to_str().unwrap(), "--width", "96", "--height", "64", "--frames", "24", "--train-seqs", "3", "--test-seqs", "1", "--points", "50"]);
        assert_eq!(code, 0, "{out}{err}");
        dir
    })
}

/// Copies a scene folder (frames, pose files, caches). Hidden files are left out: they are
/// another process's atomic writes in flight (`.NAME.tmpPID`), which may be gone by the time
/// they would be copied.
pub fn copy_scene(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(e.file_name());
        if e.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        if e.path().is_dir() {
            copy_scene(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// A tiny network: 48-pixel input at 1/16 of GoogLeNet's width, on the shared scene.
pub fn train_args<'a>(run_dir: &'a str, steps: &'a str) -> Vec<&'a str> {
    train_args_on(scene().to_str().unwrap(), run_dir, steps)
}

/// The tiny network on another scene.
pub fn train_args_on<'a>(s: &'a str, run_dir: &'a str, steps: &'a str) -> Vec<&'a str> {
    vec![
        "train", "--scene", s, "--quick", "--input", "48", "--width", "0.0625", "--batch", "2", "--steps", steps, "--run", run_dir, "--checkpoint-every", "2",
        "--validate-every", "3", "--validation-pairs", "4", "--quiet",
    ]
}

pub fn metrics_steps(run_dir: &Path) -> Vec<u64> {
    std::fs::read_to_string(run_dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["step"].as_u64().unwrap())
        .collect()
}

/// The images tests/fixtures/colmap's model names, as plain 64x48 PNGs under `dir` (the
/// importer checks they exist and reads their size).
pub fn colmap_fixture_images(dir: &Path) {
    for name in ["walk1/img0.png", "walk2/img1.png", "walk1/img2.png", "walk2/img3.png", "walk3/img4.png", "walk3/img5.png"] {
        let p = dir.join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        image::RgbImage::from_pixel(64, 48, image::Rgb([90, 120, 150])).save(&p).unwrap();
    }
}
