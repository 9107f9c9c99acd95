//! The command line: listing devices, the self-check, and one-line errors with a non-zero
//! exit for bad arguments.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rpnet-gpu")).args(args).output().expect("run rpnet-gpu");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

#[test]
fn devices_lists_at_least_one_adapter_with_its_limits() {
    let (code, out, _) = run(&["devices"]);
    assert_eq!(code, 0);
    assert!(out.starts_with("[0] "), "{out}");
    assert!(out.contains("storage binding"), "{out}");
}

#[test]
fn check_reports_every_kernel_and_passes() {
    let (code, out, err) = run(&["check", "--device", "0"]);
    assert_eq!(code, 0, "{out}{err}");
    for name in ["gemm", "conv2d weight gradient", "max pool gradient", "lrn gradient"] {
        assert!(out.contains(name), "{name} missing from {out}");
    }
    assert!(out.contains(" 0 failed"), "{out}");
}

#[test]
fn bad_arguments_give_one_line_and_exit_2() {
    let (code, _, err) = run(&["frobnicate"]);
    assert_eq!(code, 2);
    assert!(err.starts_with("error: unknown command \"frobnicate\""), "{err}");
    let (code, _, err) = run(&["check", "--device", "no-such-adapter"]);
    assert_eq!(code, 2);
    assert!(err.contains("no adapter name contains \"no-such-adapter\""), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let (code, _, err) = run(&["check", "--device"]);
    assert_eq!(code, 2);
    assert!(err.contains("--device needs a value"), "{err}");
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("rpnet-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn synth_then_pairs_on_the_rendered_scene() {
    let dir = scratch("synth");
    let d = dir.to_str().unwrap();
    let (code, out, err) = run(&["synth", "--out", d, "--frames", "25", "--train-seqs", "2", "--test-seqs", "1", "--width", "64", "--height", "48", "--points", "50"]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("50 train frames (64x48) and 25 test frames (64x48)"), "{out}");
    assert!(out.contains("test pairs of the pair rule by kind (pair_kinds.txt): "), "{out}");
    assert!(dir.join("pair_kinds.txt").exists());
    assert!(err.contains("rendering 75/75 ["), "progress is shown: {err}");
    // Not a terminal: one line per tenth of the work, not one per frame.
    let lines = err.lines().filter(|l| l.starts_with("rendering")).count();
    assert!((2..=11).contains(&lines), "{lines} progress lines: {err}");
    assert!(dir.join("seq3/frame00025.png").exists() && dir.join("reconstruction.nvm").exists());

    let (code, out, err) = run(&["pairs", "--scene", d]);
    assert_eq!(code, 0, "{out}{err}");
    for want in ["train", "validation", "test", "median |T|", "pairs_test.txt"] {
        assert!(out.contains(want), "{want} missing from {out}");
    }
    let (code, out, _) = run(&["pairs", "--scene", d, "--json", "--seed", "3"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).expect("valid JSON");
    assert_eq!(v["seed"], 3);
    assert_eq!(v["splits"].as_array().unwrap().len(), 3);
    assert!(v["splits"][2]["stats"]["pairs"].as_u64().unwrap() > 0);
    assert!(v["splits"][0]["stats"]["x"]["std"].as_f64().unwrap() > 0.0);
}

#[test]
fn pairs_works_on_a_scene_with_only_pose_files() {
    let shop = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/cambridge/ShopFacade");
    let out = scratch("shop");
    let (code, stdout, err) = run(&["pairs", "--scene", shop.to_str().unwrap(), "--out", out.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["scene"], "ShopFacade");
    assert_eq!(v["splits"][0]["images"], 185);
    assert!(out.join("pairs_train.txt").exists());
}

#[test]
fn data_commands_fail_in_one_line() {
    let (code, _, err) = run(&["pairs", "--scene", "/no/such/scene"]);
    assert_eq!(code, 2);
    assert!(err.starts_with("error: /no/such/scene: not a scene folder"), "{err}");
    let (code, _, err) = run(&["pairs"]);
    assert_eq!(code, 2);
    assert!(err.contains("pairs needs --scene"), "{err}");
    let (code, _, err) = run(&["synth", "--out", "/tmp/x", "--frames", "many"]);
    assert_eq!(code, 2);
    assert!(err.contains("--frames expects a number, got \"many\""), "{err}");
    for (option, value) in [("--step", "nan"), ("--yaw-swing", "-1"), ("--lateral", "inf")] {
        let (code, _, err) = run(&["synth", "--out", "/tmp/rpnet-never-written", option, value]);
        assert_eq!(code, 2);
        assert!(err.contains(option) && err.contains("must lie in"), "{err}");
    }
    assert!(!std::path::Path::new("/tmp/rpnet-never-written").exists(), "a refused option still rendered");
    for size in ["1920", "0x0", "wide"] {
        let (code, _, err) = run(&["synth", "--out", "/tmp/rpnet-never-written", "--test-size", size]);
        assert_eq!(code, 2);
        assert!(err.contains("--test-size") || err.contains("too small"), "{size}: {err}");
    }
    let (code, _, err) = run(&["synth", "--out", "/tmp/x", "--colour", "red"]);
    assert_eq!(code, 2);
    assert!(err.contains("unexpected argument \"--colour\""), "{err}");
    assert!(err.lines().next().unwrap().starts_with("error: "));
}

#[test]
fn params_lists_caffe_names_and_shapes() {
    let (code, out, err) = run(&["params", "--variant", "rpnetfc"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("conv1/7x7_s2.weight") && out.contains("[64, 3, 7, 7]"), "{out}");
    assert!(out.contains("rpnet_fc2.weight") && out.contains("[128, 128]"), "{out}");
    assert!(out.trim_end().ends_with("124 tensors, 6319031 parameters"), "{out}");
    let (code, _, err) = run(&["params", "--variant", "resnet"]);
    assert_eq!(code, 2);
    assert!(err.contains("unknown variant \"resnet\""), "{err}");
}
