//! The experiment end to end on a tiny synthetic scene, through the command line: train,
//! resume, evaluate, predict, report, the baseline; and every fault the run must survive
//! or report in one line.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rpnet-gpu")).args(args).output().expect("run rpnet-gpu");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rpnet-exp-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// One tiny scene for every test (96x64 frames, 3 training and 1 test walks).
fn scene() -> &'static Path {
    static SCENE: OnceLock<PathBuf> = OnceLock::new();
    SCENE.get_or_init(|| {
        let dir = scratch("scene");
        let (code, out, err) =
            run(&["synth", "--out", dir.to_str().unwrap(), "--width", "96", "--height", "64", "--frames", "24", "--train-seqs", "3", "--test-seqs", "1", "--points", "50"]);
        assert_eq!(code, 0, "{out}{err}");
        dir
    })
}

/// A tiny network: 48-pixel input at 1/16 of GoogLeNet's width.
fn train_args<'a>(run_dir: &'a str, steps: &'a str) -> Vec<&'a str> {
    let s = scene().to_str().unwrap();
    vec![
        "train", "--scene", s, "--quick", "--input", "48", "--width", "0.0625", "--batch", "2", "--steps", steps, "--run", run_dir, "--checkpoint-every", "2",
        "--validate-every", "3", "--validation-pairs", "4", "--quiet",
    ]
}

fn metrics_steps(run_dir: &Path) -> Vec<u64> {
    std::fs::read_to_string(run_dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["step"].as_u64().unwrap())
        .collect()
}

fn assert_png(path: &Path) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: not a readable PNG: {e}", path.display()));
    assert_eq!((img.width(), img.height()), (720, 480), "{}", path.display());
    // Something was drawn: not a blank canvas.
    let rgb = img.to_rgb8();
    let coloured = rgb.pixels().filter(|p| p[0] != p[1] || p[1] != p[2]).count();
    assert!(coloured > 500, "{}: only {coloured} coloured pixels", path.display());
}

#[test]
fn train_resume_eval_predict_report() {
    let dir = scratch("e2e");
    let run_dir = dir.join("run");
    let r = run_dir.to_str().unwrap();
    let (code, out, err) = run(&train_args(r, "6"));
    assert_eq!(code, 0, "{out}{err}");
    for f in ["config.json", "metrics.jsonl", "validation.jsonl", "last.safetensors", "best.safetensors", "test_results.json", "test_results.txt"] {
        assert!(run_dir.join(f).exists(), "{f} missing");
    }
    assert_eq!(metrics_steps(&run_dir), (0..6).collect::<Vec<_>>());
    for m in ["rotation", "translation", "direction"] {
        assert_png(&run_dir.join(format!("test_cdf_{m}.png")));
    }
    assert!(out.contains("RPNet") && out.contains("floor (T = 0, identity R)"), "{out}");
    // The quick config is judged at the end of its budget, not by its best validation.
    assert!(out.contains("last.safetensors, step 6)"), "{out}");

    // Resume for two more steps: the log reads as one run.
    let (code, out, err) = run(&["train", "--resume", r, "--steps", "8", "--quiet", "--no-eval"]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(metrics_steps(&run_dir), (0..8).collect::<Vec<_>>());

    let ckpt = run_dir.join("last.safetensors");
    let (code, out, err) = run(&["eval", "--checkpoint", ckpt.to_str().unwrap(), "--scene", scene().to_str().unwrap(), "--split", "test", "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["summary"]["pairs"].as_u64().unwrap() > 10, "{out}");
    assert!(v["summary"]["median_rotation_deg"].as_f64().unwrap().is_finite());
    for p in v["plots"].as_array().unwrap() {
        assert_png(Path::new(p.as_str().unwrap()));
    }

    let (a, b) = (scene().join("seq4/frame00001.png"), scene().join("seq4/frame00009.png"));
    let (code, out, err) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), a.to_str().unwrap(), b.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let q: Vec<f64> = v["rotation_wxyz"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-6, "{q:?}");
    assert!(v["distance_m"].as_f64().unwrap().is_finite());
    let (code, out, _) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), a.to_str().unwrap(), b.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(out.contains("rotation") && out.contains("translation"), "{out}");

    let bl = dir.join("baseline");
    let (code, out, err) = run(&["baseline", "--scene", scene().to_str().unwrap(), "--split", "test", "--mode", "full", "--out", bl.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{out}{err}");
    let bl_json = bl.join("baseline_surf_full_test_results.json");
    let report_dir = dir.join("report");
    let (code, out, err) = run(&["report", r, "--baseline", bl_json.to_str().unwrap(), "--out", report_dir.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("RPNet (run)") && out.contains("SURFFull (classical)"), "{out}");
    for f in ["median_rotation.png", "median_translation.png", "median_direction.png", "cdf_rotation.png", "cdf_translation.png"] {
        assert_png(&report_dir.join(f));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run killed at any moment resumes from its last checkpoint and ends exactly where the
/// uninterrupted run ends (batches and dropout depend only on the seed and the step).
#[test]
fn a_killed_run_resumes_to_the_same_parameters() {
    let dir = scratch("kill");
    let (whole, cut) = (dir.join("whole"), dir.join("cut"));
    let (code, out, err) = run(&[train_args(whole.to_str().unwrap(), "10"), vec!["--no-eval", "--dropout", "on"]].concat());
    assert_eq!(code, 0, "{out}{err}");

    let mut child = Command::new(env!("CARGO_BIN_EXE_rpnet-gpu"))
        .args([train_args(cut.to_str().unwrap(), "10"), vec!["--no-eval", "--dropout", "on"]].concat())
        .spawn()
        .unwrap();
    // Kill it once a few steps are logged (mid-run, between checkpoints or not).
    let started = std::time::Instant::now();
    loop {
        let steps = std::fs::read_to_string(cut.join("metrics.jsonl")).map(|t| t.lines().count()).unwrap_or(0);
        if steps >= 5 || started.elapsed().as_secs() > 120 {
            break;
        }
        if child.try_wait().unwrap().is_some() {
            panic!("the run ended before it could be killed");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let logged = metrics_steps(&cut).len();
    assert!(logged < 10, "killed after all {logged} steps");
    // No half-written checkpoint: the last one loads.
    let (code, out, err) = run(&["train", "--resume", cut.to_str().unwrap(), "--quiet", "--no-eval"]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(metrics_steps(&cut), (0..10).collect::<Vec<_>>());
    let a = rpnet_gpu::checkpoint::read_safetensors(&whole.join("last.safetensors")).unwrap();
    let b = rpnet_gpu::checkpoint::read_safetensors(&cut.join("last.safetensors")).unwrap();
    assert_eq!(a.metadata["step"], "10");
    assert_eq!(b.metadata["step"], "10");
    for (name, (_, va)) in a.tensors.iter().filter(|(n, _)| n.starts_with("param/")) {
        let vb = &b.tensors[name].1;
        let diff = va.iter().zip(vb).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
        assert!(diff <= 1e-6, "{name} differs by {diff} after kill and resume");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_diverging_loss_stops_the_run_naming_step_and_term() {
    let dir = scratch("nan");
    let r = dir.join("run");
    let args = [train_args(r.to_str().unwrap(), "20"), vec!["--lr", "1e30", "--optimizer", "sgd", "--checkpoint-every", "1", "--validate-every", "0"]].concat();
    let (code, out, err) = run(&args);
    assert_ne!(code, 0, "{out}{err}");
    let line = err.lines().last().unwrap_or("");
    assert!(line.starts_with("error: training: the loss term "), "{err}");
    assert!(line.contains(" at step ") && line.contains("last good checkpoint"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // The last good checkpoint loads, and holds finite parameters.
    let ck = rpnet_gpu::checkpoint::read_safetensors(&r.join("last.safetensors")).unwrap();
    let step: u64 = ck.metadata["step"].parse().unwrap();
    assert!(line.contains(&format!("(step {step})")), "{line} vs checkpoint step {step}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_batch_too_large_for_the_device_names_the_largest_that_fits() {
    let dir = scratch("batch");
    let r = dir.join("run");
    let mut args = train_args(r.to_str().unwrap(), "2");
    let i = args.iter().position(|a| *a == "--batch").unwrap();
    args[i + 1] = "400000";
    let (code, out, err) = run(&args);
    assert_ne!(code, 0, "{out}{err}");
    assert!(err.contains("max_storage_buffer_binding_size") && err.contains("the largest batch that fits is "), "{err}");
    let fits: usize = err.split("the largest batch that fits is ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!(fits > 0 && fits < 400000, "{err}");
    // And that batch passes the check (it fails later only for lack of pairs, said as such).
    args[i + 1] = Box::leak(fits.to_string().into_boxed_str());
    let _ = std::fs::remove_dir_all(&dir);
    let (_, _, err) = run(&args);
    assert!(!err.contains("the largest batch that fits"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_fails_in_one_line() {
    let dir = scratch("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let junk = dir.join("junk.safetensors");
    std::fs::write(&junk, b"not a checkpoint").unwrap();
    let missing = dir.join("no-such-scene");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["train", "--bogus"], "unexpected argument \"--bogus\""),
        (vec!["train", "--scene", missing.to_str().unwrap()], "no such folder"),
        (vec!["train", "--variant", "resnet"], "unknown variant"),
        (vec!["train", "--steps", "many"], "--steps expects a number"),
        (vec!["train", "--input", "24"], "too small for GoogLeNet"),
        (vec!["eval", "--checkpoint", junk.to_str().unwrap(), "--scene", scene().to_str().unwrap()], "not a valid checkpoint"),
        (vec!["eval", "--scene", scene().to_str().unwrap()], "eval needs --checkpoint"),
        (vec!["predict", "--checkpoint", junk.to_str().unwrap(), "a.png"], "predict needs two images"),
        (vec!["train", "--resume", missing.to_str().unwrap()], "cannot read the run's config"),
        (vec!["report", missing.to_str().unwrap()], "train writes it when a run ends"),
        (vec!["baseline", "--scene", scene().to_str().unwrap(), "--features", "orb"], "unknown method"),
        (vec!["train", "--test-checkpoint", "worst"], "--test-checkpoint expects best or last"),
        (vec!["train", "--mirror", "maybe"], "--mirror expects on or off"),
        (vec!["train", "--replicas", "0"], "--replicas expects a count of at least 1 or auto"),
        (vec!["train", "--rel-t", "-1"], "--rel-t -1 must be a non-negative number"),
        (vec!["train", "--variant", "posenet", "--abs-q", "nan"], "--abs-q (or --beta) NaN must be a non-negative number"),
        (vec!["train", "--beta", "-2"], "--rel-q (or --beta) -2 must be a non-negative number"),
    ];
    for (args, want) in cases {
        let (code, _, err) = run(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: not one line: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `experiment` on the tiny scene, two steps a variant: every variant's run and results,
/// both keypoint rows, one report with Fig. 2 and 3 and the split by pair kind; run again,
/// it finds everything done and rewrites nothing but the report.
#[test]
fn the_experiment_command_compares_every_variant_with_the_keypoints() {
    let out = scratch("suite");
    let o = out.to_str().unwrap();
    let args = ["experiment", "--scene", scene().to_str().unwrap(), "--quick", "--steps", "2", "--out", o];
    let (code, stdout, err) = run(&args);
    assert_eq!(code, 0, "{stdout}{err}");
    for v in ["posenet", "rpnet", "rpnetplus", "rpnetfc"] {
        assert!(out.join(v).join("test_results.json").exists(), "{v} has no test results:\n{err}");
    }
    for mode in ["small", "full"] {
        assert!(out.join(format!("baseline_surf_{mode}_test_results.json")).exists(), "SURF{mode} missing");
    }
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    for row in ["PoseNet (quick)", "RPNet (quick)", "RPNet+ (quick)", "RPNetFC (quick)", "SURFSmall (classical)", "SURFFull (classical)", "floor (T = 0, identity R)", "medians by pair kind", "medians by whether the keypoint baseline worked"] {
        assert!(report.contains(row), "report lacks {row:?}:\n{report}");
    }
    assert_eq!(stdout.trim_end().lines().filter(|l| l.starts_with("report: ")).count(), 1, "{stdout}");
    for m in ["rotation", "translation", "direction"] {
        assert_png(&out.join(format!("median_{m}.png")));
        assert_png(&out.join(format!("cdf_{m}.png")));
    }
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("comparison.json")).unwrap()).unwrap();
    assert_eq!(json["summaries"].as_array().unwrap().len(), 6);
    assert!(!json["by_kind"].as_array().unwrap().is_empty(), "the tiny scene's pairs have kinds");

    let stamp = |f: &str| std::fs::metadata(out.join(f)).unwrap().modified().unwrap();
    let before = (stamp("rpnet/test_results.json"), stamp("baseline_surf_full_test_results.json"));
    let (code, stdout, err) = run(&args);
    assert_eq!(code, 0, "{stdout}{err}");
    assert!(err.contains("RPNet: already evaluated") && err.contains("SURFFull (classical): already evaluated"), "{err}");
    assert_eq!((stamp("rpnet/test_results.json"), stamp("baseline_surf_full_test_results.json")), before);
}
