//! The command line: listing devices, the self-check, and one-line errors with a non-zero
//! exit for bad arguments.

mod support;

use std::path::Path;
use support::{run, scratch};

#[test]
fn devices_lists_at_least_one_adapter_with_its_limits() {
    let (code, out, _) = run(&["devices"]);
    assert_eq!(code, 0);
    assert!(out.starts_with("[0] "), "{out}");
    assert!(out.contains("storage binding"), "{out}");
}

/// Also with RPNET_COMPILE_TIMES, which times each pipeline's first dispatch per device:
/// the check's warm-up compiles on two devices, so a kernel shows once or twice.
#[test]
fn check_reports_every_kernel_and_passes() {
    let (code, out, err) = support::outcome(support::command().args(["check", "--device", "0"]).env("RPNET_COMPILE_TIMES", "1"));
    assert_eq!(code, 0, "{out}{err}");
    for name in ["gemm", "conv2d weight gradient", "max pool gradient", "lrn gradient"] {
        assert!(out.contains(name), "{name} missing from {out}");
    }
    assert!(out.contains(" 0 failed"), "{out}");
    let mut times: std::collections::HashMap<&str, usize> = std::collections::HashMap::new();
    for line in err.lines().filter_map(|l| l.strip_prefix("first dispatch of ")) {
        let (kernel, rest) = line.rsplit_once(": ").unwrap_or_else(|| panic!("no time in {line:?}"));
        let seconds: f64 = rest.split(' ').next().and_then(|s| s.parse().ok()).unwrap_or_else(|| panic!("no seconds in {line:?}"));
        assert!(seconds >= 0.0 && rest.contains(" s creating the pipeline)"), "{line:?}");
        *times.entry(kernel).or_default() += 1;
    }
    assert!(times.keys().any(|k| k.starts_with("gemm")) && times.len() >= 20, "{} kernels timed: {err}", times.len());
    assert!(times.values().all(|&n| n <= 2), "a kernel timed more than once per device: {times:?}");
}

#[test]
fn bad_arguments_give_one_line_and_exit_2() {
    let (code, _, err) = run(&["frobnicate"]);
    assert_eq!(code, 2);
    assert!(err.starts_with("error: unrecognized subcommand 'frobnicate'"), "{err}");
    let (code, _, err) = run(&["check", "--device", "no-such-adapter"]);
    assert_eq!(code, 2);
    assert!(err.contains("no adapter name contains \"no-such-adapter\""), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let (code, _, err) = run(&["check", "--device"]);
    assert_eq!(code, 2);
    assert!(err.contains("a value is required for '--device"), "{err}");
    // `train --out` is `--run` (every other command names its output folder --out).
    let (code, _, err) = run(&["train", "--out", "some-run", "--resume", "other-run"]);
    assert_eq!(code, 2);
    assert!(err.contains("'--run <RUN>' cannot be used with '--resume <RUN>'"), "{err}");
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
    // A scene synth did not render (the ShopFacade pose files here) is not written over
    // without --force; its own render is.
    let photos = scratch("synth-photos");
    std::fs::create_dir_all(&photos).unwrap();
    for f in ["dataset_train.txt", "dataset_test.txt"] {
        std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("data/cambridge/ShopFacade").join(f), photos.join(f)).unwrap();
    }
    let small = ["--frames", "4", "--train-seqs", "1", "--test-seqs", "1", "--width", "32", "--height", "24", "--points", "10"];
    let (code, _, err) = run(&[&["synth", "--out", photos.to_str().unwrap()][..], &small].concat());
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("holds a scene that synth did not render (no pair_kinds.txt)") && err.contains("--force"), "{err}");
    let kept = std::fs::read(photos.join("dataset_train.txt")).unwrap();
    assert_eq!(kept, std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("data/cambridge/ShopFacade/dataset_train.txt")).unwrap());
    let (code, _, err) = run(&[&["synth", "--out", photos.to_str().unwrap(), "--force"][..], &small].concat());
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = run(&[&["synth", "--out", photos.to_str().unwrap()][..], &small].concat());
    assert_eq!(code, 0, "a render is written over: {err}");
    let _ = std::fs::remove_dir_all(&photos);

    let (code, out, err) = run(&["pairs", "--scene", d]);
    assert_eq!(code, 0, "{out}{err}");
    for want in ["train", "validation", "test", "median |T|", "pairs_test.txt"] {
        assert!(out.contains(want), "{want} missing from {out}");
    }
    // The same lists again are written over; other pairs only with --force.
    let (code, _, err) = run(&["pairs", "--scene", d, "--seed", "1"]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = run(&["pairs", "--scene", d, "--json", "--seed", "3"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("pairs_train.txt: holds other pairs than seed 3 gives") && err.contains("--force"), "{err}");
    let (code, out, _) = run(&["pairs", "--scene", d, "--json", "--seed", "3", "--force"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).expect("valid JSON");
    assert_eq!(v["seed"], 3);
    assert_eq!(v["splits"].as_array().unwrap().len(), 3);
    assert!(v["splits"][2]["stats"]["pairs"].as_u64().unwrap() > 0);
    assert!(v["splits"][0]["stats"]["x"]["std"].as_f64().unwrap() > 0.0);
}

/// A render along ShopFacade's trajectories keeps the real frame names, so the authors'
/// split applies to it: copied with --authors-split (train then takes it), named without,
/// and removed by the next render; a source without the split is refused before rendering.
#[test]
fn synth_along_real_trajectories_takes_the_authors_split_on_request() {
    let shop = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/cambridge/ShopFacade");
    let dir = scratch("synth-split");
    let d = dir.to_str().unwrap();
    let tiny = ["synth", "--poses", shop.to_str().unwrap(), "--out", d, "--width", "32", "--height", "24", "--test-size", "same", "--points", "10"];
    let (code, out, err) = run(&[&tiny[..], &["--authors-split"]].concat());
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("copied the authors' split (train_set.txt, validation_set.txt, test_set.txt)"), "{out}");
    for f in ["train_set.txt", "validation_set.txt", "test_set.txt"] {
        assert_eq!(std::fs::read(dir.join(f)).unwrap(), std::fs::read(shop.join(f)).unwrap(), "{f}");
    }
    let (code, shown, err) = run(&["pairs", "--scene", d, "--show", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&shown).unwrap();
    let counts: Vec<u64> = (0..3).map(|i| v["splits"][i]["stats"]["pairs"].as_u64().unwrap()).collect();
    assert_eq!(counts, [1385, 258, 607], "every listed frame is in the render: {v}");
    // Rendered again without it: the copied split is the earlier render's, removed.
    let (code, out, err) = run(&tiny);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("removed") && out.contains("train_set.txt"), "{out}");
    assert!(out.contains("holds the authors' split; this render uses the pair rule's pairs (--authors-split copies theirs)"), "{out}");
    assert!(!dir.join("test_set.txt").exists());
    // Asked of pose files without the split, or without --poses.
    let bare = scratch("synth-split-source");
    std::fs::create_dir_all(&bare).unwrap();
    for f in ["dataset_train.txt", "dataset_test.txt"] {
        std::fs::copy(shop.join(f), bare.join(f)).unwrap();
    }
    let other = scratch("synth-split-none");
    let (code, _, err) = run(&["synth", "--poses", bare.to_str().unwrap(), "--out", other.to_str().unwrap(), "--authors-split"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("--authors-split: the scene does not hold the authors' split"), "{err}");
    assert!(!other.exists(), "refused before rendering");
    let (code, _, err) = run(&["synth", "--out", other.to_str().unwrap(), "--authors-split"]);
    assert_eq!(code, 2, "{err}");
    for p in [&dir, &bare] {
        let _ = std::fs::remove_dir_all(p);
    }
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
    // What train would take there: the authors' split, shown, nothing written.
    let (code, stdout, err) = run(&["pairs", "--scene", shop.to_str().unwrap(), "--show", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let counts: Vec<u64> = (0..3).map(|i| v["splits"][i]["stats"]["pairs"].as_u64().unwrap()).collect();
    assert_eq!(counts, [1385, 258, 607]);
    assert!(v["splits"][2]["file"].as_str().unwrap().ends_with("test_set.txt") && v["source"].as_str().unwrap().starts_with("the authors' pair lists"), "{v}");
    assert!(!shop.join("pairs_train.txt").exists(), "--show wrote into the scene");
    let (code, _, err) = run(&["pairs", "--scene", shop.to_str().unwrap(), "--show", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    // Lists of ours written into a scene with the authors' split would take its place.
    let copy = scratch("shop-copy");
    std::fs::create_dir_all(&copy).unwrap();
    for f in ["dataset_train.txt", "dataset_test.txt", "train_set.txt", "validation_set.txt", "test_set.txt"] {
        std::fs::copy(shop.join(f), copy.join(f)).unwrap();
    }
    let (code, _, err) = run(&["pairs", "--scene", copy.to_str().unwrap()]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("holds the authors' split (train_set.txt, validation_set.txt, test_set.txt), which train uses") && err.contains("--show"), "{err}");
    assert!(!copy.join("pairs_train.txt").exists());
    let (code, _, err) = run(&["pairs", "--scene", copy.to_str().unwrap(), "--force"]);
    assert_eq!(code, 0, "{err}");
    assert!(copy.join("pairs_train.txt").exists());
    let _ = std::fs::remove_dir_all(&copy);
}

#[test]
fn data_commands_fail_in_one_line() {
    let (code, _, err) = run(&["pairs", "--scene", "/no/such/scene"]);
    assert_eq!(code, 1, "a failure while running: {err}");
    assert!(err.starts_with("error: /no/such/scene: not a scene folder"), "{err}");
    let (code, _, err) = run(&["pairs"]);
    assert_eq!(code, 2);
    assert!(err.contains("the following required arguments were not provided: --scene"), "{err}");
    let (code, _, err) = run(&["synth", "--out", "/tmp/x", "--frames", "many"]);
    assert_eq!(code, 2);
    assert!(err.contains("invalid value 'many' for '--frames"), "{err}");
    for (option, value, want) in [
        ("--step", "nan", "expects a finite number"),
        ("--yaw-swing", "-1", "must lie in"),
        ("--lateral", "inf", "expects a finite number"),
        ("--width", "100000", "too large (8192 pixels a side at most)"),
    ] {
        let (code, _, err) = run(&["synth", "--out", "/tmp/rpnet-never-written", option, value]);
        assert_eq!(code, 2);
        assert!(err.contains(want), "{option} {value}: {err}");
    }
    assert!(!std::path::Path::new("/tmp/rpnet-never-written").exists(), "a refused option still rendered");
    for size in ["1920", "0x0", "wide"] {
        let (code, _, err) = run(&["synth", "--out", "/tmp/rpnet-never-written", "--test-size", size]);
        assert_eq!(code, 2);
        assert!(err.contains("--test-size") || err.contains("too small"), "{size}: {err}");
    }
    let (code, _, err) = run(&["synth", "--out", "/tmp/x", "--colour", "red"]);
    assert_eq!(code, 2);
    assert!(err.contains("unexpected argument '--colour'"), "{err}");
    assert!(err.lines().next().unwrap().starts_with("error: "));
}

#[test]
fn import_writes_a_scene_or_fails_in_one_line() {
    let dir = scratch("import");
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/colmap/txt");
    let images = dir.join("images");
    support::colmap_fixture_images(&images);
    let (m, i) = (fixture.to_str().unwrap(), images.to_str().unwrap());
    let out = dir.join("scene");
    let o = out.to_str().unwrap();
    // Arguments wrong on their face: exit 2, one line.
    for args in [vec!["--test-fraction", "1.5"], vec!["--scale", "-2"], vec!["--scale-from", "a", "b", "nan"], vec!["--scale", "1", "--scale-from", "a", "b", "3"]] {
        let mut all = vec!["import", "--colmap", m, "--images", i, "--out", o];
        all.extend(args.iter());
        let (code, _, err) = run(&all);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_eq!(err.trim().lines().filter(|l| !l.trim().is_empty() && !l.starts_with("Usage") && !l.starts_with("For more")).count(), 1, "{args:?}: {err}");
    }
    // A failure while running (an image name not in the model): exit 1, one line, nothing written.
    let (code, _, err) = run(&["import", "--colmap", m, "--images", i, "--out", o, "--scale-from", "walk1/img0.png", "nowhere.png", "3"]);
    assert_eq!((code, err.trim().lines().count()), (1, 1), "{err}");
    assert!(err.contains("image nowhere.png is not in the model"), "{err}");
    assert!(!out.join("dataset_train.txt").exists());

    let (code, stdout, err) = run(&["import", "--colmap", m, "--images", i, "--out", o, "--scale-from", "walk1/img0.png", "walk2/img1.png", "3", "--test-sequences", "walk2"]);
    assert_eq!(code, 0, "{stdout}{err}");
    assert!(stdout.contains("4 training frames, 2 test frames") && stdout.contains("next: rpnet-gpu train --scene"), "{stdout}");
    assert!(err.contains("warning: camera 3 (SIMPLE_RADIAL) has radial distortion"), "{err}");
    assert!(err.contains("copying 6/6 ["), "progress is shown: {err}");
    // The written scene is one every command reads: its pair lists.
    let (code, stdout, err) = run(&["pairs", "--scene", o]);
    assert_eq!(code, 0, "{stdout}{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every `crate::NAME` path a source file (or the files under a folder) names.
fn crate_paths(path: &Path) -> Vec<(String, String)> {
    let mut files = vec![path.to_path_buf()];
    let mut found = Vec::new();
    while let Some(p) = files.pop() {
        if p.is_dir() {
            files.extend(std::fs::read_dir(&p).unwrap().map(|e| e.unwrap().path()));
        } else if p.extension().is_some_and(|e| e == "rs") {
            let text = std::fs::read_to_string(&p).unwrap();
            for (i, _) in text.match_indices("crate::") {
                let name: String = text[i + 7..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                found.push((format!("{}", p.display()), name));
            }
        }
    }
    found
}

#[test]
fn the_module_walls_hold() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    // (folder or file, the crate modules it may not name; None: it names nothing of the crate)
    let engine = ["gpu", "ops", "nn", "autograd", "tensor", "checkpoint", "selfcheck", "experiment", "cli"];
    // Every op folder has its f64 reference, which stands alone: no crate path, no reach
    // into the launcher beside it through super::.
    let mut references = Vec::new();
    for entry in std::fs::read_dir(src.join("ops")).unwrap() {
        let op = entry.unwrap().path();
        if op.is_dir() {
            let reference = op.join("reference.rs");
            let text = std::fs::read_to_string(&reference).unwrap_or_else(|e| panic!("{}: {e} (every op folder holds its reference)", reference.display()));
            assert!(!text.contains("super::"), "{} reaches outside itself through super::", reference.display());
            references.push(format!("ops/{}/reference.rs", op.file_name().unwrap().to_str().unwrap()));
        }
    }
    assert!(references.len() >= 9, "{references:?}");
    let layers: [(&str, Option<&[&str]>); 5] = [
        ("geometry.rs", None),
        ("metrics.rs", Some(&["data", "baseline", "gpu", "ops", "nn", "autograd", "tensor", "checkpoint", "experiment", "cli"])),
        ("data", Some(&engine)),
        ("baseline", Some(&engine)),
        ("ops", Some(&["nn", "autograd", "checkpoint", "selfcheck", "experiment", "cli"])),
    ];
    let walls = references.iter().map(|r| (r.as_str(), None)).chain(layers);
    for (place, forbidden) in walls {
        let paths = crate_paths(&src.join(place));
        for (file, name) in &paths {
            match forbidden {
                None => panic!("{file} names crate::{name}: {place} stands alone"),
                Some(list) => assert!(!list.contains(&name.as_str()), "{file} names crate::{name}, which {place} must not depend on"),
            }
        }
    }
    // The check sees what it checks: data does name the crate's error and geometry.
    assert!(crate_paths(&src.join("data")).iter().any(|(_, n)| n == "geometry"));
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

#[test]
fn every_command_answers_help_and_the_program_its_version() {
    let (code, out, err) = run(&["--version"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.starts_with("rpnet-gpu 0.1.0 (commit "), "{out}");
    for command in ["devices", "check", "pairs", "params", "synth", "import", "train", "eval", "predict", "export", "report", "baseline", "experiment"] {
        for flag in ["--help", "-h"] {
            let (code, out, err) = run(&[command, flag]);
            assert_eq!(code, 0, "{command} {flag}: {err}");
            assert!(out.contains(&format!("Usage: rpnet-gpu {command}")), "{command} {flag}: {out}");
        }
    }
    // Each option with its meaning and default.
    let (_, out, _) = run(&["train", "--help"]);
    for want in ["--lr-gamma <LR_GAMMA>", "Factor the learning rate is multiplied by", "--variant <VARIANT>", "[default: rpnet]", "[possible values: on, off]", "built-in job", "[env: RPNET_REPLICAS"] {
        assert!(out.contains(want), "train --help lacks {want:?}:\n{out}");
    }
    // The defaults a config gives, in --help's tables (not in -h's summary).
    let tables = out.split("Defaults by config").nth(1).unwrap_or_else(|| panic!("no defaults table:\n{out}"));
    let lr_row = tables.lines().find(|l| l.trim_start().starts_with("--lr ")).unwrap_or_else(|| panic!("no --lr row:\n{tables}"));
    assert!(lr_row.contains("1e-5 (RPNetFC 0.001)") && lr_row.trim_end().ends_with("0.001"), "{lr_row}");
    assert!(out.contains("RPNet, --quick"), "{out}");
    let (_, short, _) = run(&["train", "-h"]);
    assert!(!short.contains("Defaults by config") && short.contains("`--help` lists every value"), "{short}");
    // synth's two starting points side by side.
    let (_, out, _) = run(&["synth", "--help"]);
    let (small, builtin) = (rpnet_gpu::data::synth::SynthConfig::default(), rpnet_gpu::data::synth::SynthConfig::builtin());
    let table = out.split("Defaults, without and with --builtin").nth(1).unwrap_or_else(|| panic!("no defaults table:\n{out}"));
    let row = table.lines().find(|l| l.trim_start().starts_with("--train-seqs ")).map(|l| l.split_whitespace().collect::<Vec<_>>());
    assert_eq!(row, Some(vec!["--train-seqs", &small.train_sequences.to_string(), &builtin.train_sequences.to_string()]), "{table}");
    assert!(table.contains("1920x1080") && table.contains("(test walks 24)"), "{table}");
    let (code, out, _) = run(&["help", "train"]);
    assert_eq!(code, 0);
    assert!(out.contains("--lr-gamma"), "{out}");
}

#[test]
fn options_take_the_equals_form() {
    let (code, out, err) = run(&["params", "--input=64", "--width=0.125", "--variant=rpnetfc"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("rpnet_fc_xyz") && out.trim_end().ends_with("parameters"), "{out}");
}

/// README.md is for users: at most 200 lines, and nothing it links to or names lies
/// outside the repository (a clone has no ../shared).
#[test]
fn the_readme_is_short_and_points_inside_the_repository() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    assert!(readme.lines().count() <= 200, "README.md has {} lines", readme.lines().count());
    assert!(!readme.contains("../"), "README.md points outside the repository");
    for link in readme.split("](").skip(1).filter_map(|rest| rest.split(')').next()) {
        if link.starts_with("http") || link.starts_with('#') {
            continue;
        }
        let target = link.split('#').next().unwrap();
        assert!(root.join(target).exists(), "README.md links to {target}, which is not in the repository");
    }
    // Paths it names in code spans (`scripts/compare_opencv.py ...`).
    for span in readme.split('`').skip(1).step_by(2) {
        for word in span.split_whitespace() {
            let word = word.trim_end_matches([',', '.', ';', ')']);
            if ["docs/", "scripts/", "data/", "tests/", "src/", "benches/"].iter().any(|d| word.starts_with(d)) && !word.contains('*') {
                assert!(root.join(word).exists(), "README.md names {word}, which is not in the repository");
            }
        }
    }
}
