//! The experiment end to end on a tiny synthetic scene, through the command line: train,
//! resume, evaluate, predict, report, the baseline; and every fault the run must survive
//! or report in one line.

mod support;

use std::path::Path;
use support::{copy_scene, metrics_steps, run, scene, scratch, train_args, train_args_on};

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
    // The default replicas (one per core on lavapipe, with their warm-up), as the job runs;
    // the other tests train on one (support::command).
    let (code, out, err) = run(&[train_args(r, "6"), vec!["--replicas", "auto"]].concat());
    assert_eq!(code, 0, "{out}{err}");
    assert!(!err.contains("no validation"), "the tiny scene has validation pairs: {err}");
    for f in ["config.json", "metrics.jsonl", "validation.jsonl", "last.safetensors", "best.safetensors", "test_results.json", "test_results.txt", "train.log", "curve_loss.csv", "curve_validation.csv"] {
        assert!(run_dir.join(f).exists(), "{f} missing");
    }
    assert_png(&run_dir.join("curve_loss.png"));
    assert_png(&run_dir.join("curve_validation.png"));
    // The run's story: what was typed, by which build, when, on which device.
    let config: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run_dir.join("config.json")).unwrap()).unwrap();
    let first = &config["history"][0];
    assert!(first["command"].as_array().unwrap().iter().any(|a| a == "--steps"), "{config}");
    assert!(first["version"].as_str().unwrap().contains("(commit "), "{config}");
    assert!(first["started"].as_str().unwrap().ends_with('Z') && first["started"].as_str().unwrap().starts_with("20"), "{config}");
    assert!(!first["device"].as_str().unwrap().is_empty(), "{config}");
    let log = std::fs::read_to_string(run_dir.join("train.log")).unwrap();
    assert!(log.contains("train 6/6") && log.contains("validation at step 3"), "{log}");
    assert_eq!(metrics_steps(&run_dir), (0..6).collect::<Vec<_>>());
    for m in ["rotation", "translation", "direction"] {
        assert_png(&run_dir.join(format!("test_cdf_{m}.png")));
    }
    assert!(out.contains("RPNet") && out.contains("floor (T = 0, identity R)"), "{out}");
    // The quick config keeps its last weights unless validation says the run overfit,
    // and the log says which it kept and why: the test takes that one.
    let kept = log.lines().find_map(|l| l.split_once("kept for the test: ").map(|(_, why)| why.to_string())).expect("the kept weights in train.log");
    let file = if kept.starts_with("the last weights") { "last.safetensors, step 6)" } else { "best.safetensors" };
    assert!(kept.starts_with("the last weights") || kept.starts_with("the best weights"), "{kept}");
    assert!(out.contains(file), "kept {kept}, but the test took another:\n{out}");

    // Resume for two more steps: the log reads as one run.
    let (code, out, err) = run(&["train", "--resume", r, "--steps", "8", "--quiet", "--no-eval", "--replicas", "auto"]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(metrics_steps(&run_dir), (0..8).collect::<Vec<_>>());
    let config: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run_dir.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["history"].as_array().unwrap().len(), 2, "{config}");
    assert_eq!(config["history"][1]["from_step"], 6, "{config}");

    let ckpt = run_dir.join("last.safetensors");
    let (code, out, err) = run(&["eval", "--checkpoint", ckpt.to_str().unwrap(), "--scene", scene().to_str().unwrap(), "--split", "test", "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["summary"]["pairs"].as_u64().unwrap() > 10, "{out}");
    assert!(v["summary"]["median_rotation_deg"].as_f64().unwrap().is_finite());
    for p in v["plots"].as_array().unwrap() {
        assert_png(Path::new(p.as_str().unwrap()));
    }
    // Each pair's true and estimated relative poses beside its errors, one CSV line each:
    // the errors follow from the two poses, and `predict` on the pair gives the estimate.
    assert_eq!(v["pairs_csv"].as_str().map(Path::new), Some(run_dir.join("eval_last_test_pairs.csv").as_path()), "{out}");
    let pairs_csv = std::fs::read_to_string(run_dir.join("eval_last_test_pairs.csv")).unwrap();
    let rows: Vec<Vec<&str>> = pairs_csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len() as u64, v["summary"]["pairs"].as_u64().unwrap() + 1, "{pairs_csv}");
    assert_eq!(rows[0][..4], ["image_a", "image_b", "true_tx_m", "true_ty_m"]);
    let numbers = |row: &[&str], from: usize, n: usize| row[from..from + n].iter().map(|x| x.parse::<f64>().unwrap()).collect::<Vec<f64>>();
    for row in &rows[1..] {
        let (t, q, t_hat, q_hat) = (numbers(row, 2, 3), numbers(row, 5, 4), numbers(row, 9, 3), numbers(row, 12, 4));
        let distance = t.iter().zip(&t_hat).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        assert!((distance - row[16].parse::<f64>().unwrap()).abs() < 1e-4, "{row:?}");
        let dot = q.iter().zip(&q_hat).map(|(a, b)| a * b).sum::<f64>().abs().min(1.0);
        assert!((2.0 * dot.acos().to_degrees() - row[17].parse::<f64>().unwrap()).abs() < 0.05, "{row:?}");
        assert_eq!(row[19], "false", "{row:?}");
    }
    let pair = (scene().join(rows[1][0]), scene().join(rows[1][1]));
    let (code, out, err) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), pair.0.to_str().unwrap(), pair.1.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    let predicted: serde_json::Value = serde_json::from_str(&out).unwrap();
    let as_f64 = |key: &str| predicted[key].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<f64>>();
    for (got, want) in as_f64("translation_m").iter().chain(&as_f64("rotation_wxyz")).zip(numbers(&rows[1], 9, 7)) {
        assert!((got - want).abs() < 1e-3, "predict {got} against eval's {want}: {out}");
    }
    // A list in the authors' format carries the cameras' poses: `predict` then judges each
    // pair as eval did, and gives the medians beside the floors.
    let poses: std::collections::HashMap<String, String> = std::fs::read_to_string(scene().join("dataset_test.txt"))
        .unwrap()
        .lines()
        .skip(3)
        .filter_map(|l| l.split_once(' ').map(|(name, pose)| (name.to_string(), pose.to_string())))
        .collect();
    let authors_list = dir.join("authors_pairs.txt");
    let mut text = String::from("Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R] ImageFile, Camera Position [X Y Z W P Q R]\n\n");
    for row in &rows[1..3] {
        text += &format!("{} {} {} {}\n", scene().join(row[0]).display(), poses[row[0]], scene().join(row[1]).display(), poses[row[1]]);
    }
    std::fs::write(&authors_list, text).unwrap();
    let judged = dir.join("judged.json");
    let (code, out, err) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), "--pairs", authors_list.to_str().unwrap(), "--out", judged.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(err.contains("against the list's poses (2 of 2 pairs):") && err.contains("floor (T = 0, identity R)"), "{err}");
    let judged: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&judged).unwrap()).unwrap();
    assert_eq!(judged["summary"]["pairs"], 2, "{judged}");
    for (k, row) in rows[1..3].iter().enumerate() {
        let e = &judged["pairs"][k]["errors"];
        assert!((e["translation_m"].as_f64().unwrap() - row[16].parse::<f64>().unwrap()).abs() < 1e-3, "{e} against {row:?}");
        assert!((e["rotation_deg"].as_f64().unwrap() - row[17].parse::<f64>().unwrap()).abs() < 0.01, "{e} against {row:?}");
    }
    let (code, out, _) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), "--pairs", authors_list.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(out.lines().next().unwrap().ends_with(",translation_error_m,rotation_error_deg,direction_error_deg") && out.lines().nth(1).unwrap().split(',').count() == 14, "{out}");
    // Another scene, its frames of another shape and grey (a monochrome camera's): judged
    // all the same (each crop minus the mean's centre, as `predict` does), and said to be
    // unlike the training frames on both counts.
    let other = dir.join("other_scene");
    let (code, out, err) = run(&["synth", "--out", other.to_str().unwrap(), "--width", "80", "--height", "64", "--frames", "12", "--train-seqs", "1", "--test-seqs", "1", "--points", "50"]);
    assert_eq!(code, 0, "{out}{err}");
    for frame in std::fs::read_dir(other.join("seq2")).unwrap().flatten().map(|e| e.path()) {
        image::open(&frame).unwrap().to_luma8().save(&frame).unwrap();
    }
    let (code, out, err) = run(&["eval", "--checkpoint", ckpt.to_str().unwrap(), "--scene", other.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(err.contains("warning: ") && err.contains("test frames of") && err.contains("are 80x64") && err.contains("unlike the training frames"), "{err}");
    assert!(err.contains("test frames of") && err.contains("are grey (seq2/frame00001.png, the first, has three equal channels)"), "{err}");
    let other_v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(other_v["summary"]["median_rotation_deg"].as_f64().unwrap().is_finite(), "{out}");
    let (_, out, err) = run(&["eval", "--checkpoint", ckpt.to_str().unwrap(), "--scene", scene().to_str().unwrap(), "--quiet"]);
    assert!(!err.contains("warning"), "the training scene's own frames: {err}");
    // A rendered scene's pair kinds split the medians.
    assert!(out.contains("medians by pair kind (T m / R deg)") && out.contains("\neasy "), "{out}");
    // Its one training walk leaves the validation hold-out without a pair: said, even quiet.
    let (code, out, err) = run(&train_args_on(other.to_str().unwrap(), dir.join("other_run").to_str().unwrap(), "1"));
    assert_eq!(code, 0, "{out}{err}");
    assert!(err.contains("warning: no validation: the scene's validation hold-out holds no pair"), "{err}");
    // Dense test-time crops judge the same pairs; `--crops 1` is the centre crop's result.
    let eval_json = |extra: &[&str]| {
        let mut args = vec!["eval", "--checkpoint", ckpt.to_str().unwrap(), "--scene", scene().to_str().unwrap(), "--json"];
        args.extend_from_slice(extra);
        let (code, out, err) = run(&args);
        assert_eq!(code, 0, "{out}{err}");
        serde_json::from_str::<serde_json::Value>(&out).unwrap()["summary"].clone()
    };
    assert_eq!(eval_json(&["--crops", "1"]), v["summary"]);
    let dense = eval_json(&["--crops", "3"]);
    assert_eq!(dense["pairs"], v["summary"]["pairs"]);
    assert!(dense["median_rotation_deg"].as_f64().unwrap().is_finite());

    // The network as ONNX: both graphs, read back by our own reader with every parameter
    // of the prediction path exact, the mean image inside, the preprocessing in the metadata.
    let checkpoint = rpnet_gpu::checkpoint::read_safetensors(&ckpt).unwrap();
    for (graph, inputs, outputs) in [("siamese", vec!["image_a", "image_b"], vec!["translation", "rotation"]), ("branch", vec!["image"], vec!["position", "rotation"])] {
        let onnx = dir.join(format!("{graph}.onnx"));
        let (code, out, err) = run(&["export", "--checkpoint", ckpt.to_str().unwrap(), "--out", onnx.to_str().unwrap(), "--graph", graph]);
        assert_eq!(code, 0, "{out}{err}");
        let outline = rpnet_gpu::nn::onnx::read_outline(&onnx).unwrap();
        assert_eq!((outline.opset, outline.inputs, outline.outputs), (17, inputs.iter().map(|s| s.to_string()).collect(), outputs.iter().map(|s| s.to_string()).collect()));
        let allowed = ["Sub", "Concat", "Conv", "Relu", "MaxPool", "LRN", "AveragePool", "Flatten", "Gemm", "LpNormalization", "Slice", "Mul", "Add", "Neg", "Identity"];
        assert!(outline.ops.iter().all(|op| allowed.contains(&op.as_str())), "{:?}", outline.ops);
        for op in ["Conv", "MaxPool", "LRN", "AveragePool", "Gemm", "Concat"] {
            assert!(outline.ops.iter().any(|o| o == op), "no {op}");
        }
        let meta: std::collections::HashMap<_, _> = outline.metadata.into_iter().collect();
        assert!(meta["preprocessing"].contains("BGR") && meta["short_side"].parse::<u32>().is_ok() && meta["variant"] == "RPNet", "{meta:?}");
        let mut exported = 0;
        for (name, (shape, values)) in checkpoint.tensors.iter().filter_map(|(n, t)| Some((n.strip_prefix("param/")?, t))) {
            let found = outline.initializers.iter().find(|i| i.name == name);
            // The auxiliary heads train the branch; the exported graph predicts without them.
            if name.starts_with("cls1_") || name.starts_with("cls2_") {
                assert!(found.is_none(), "{name} is training-only");
                continue;
            }
            let t = found.unwrap_or_else(|| panic!("{graph}: {name} missing"));
            assert_eq!((&t.shape, &t.data), (shape, values), "{name} changed in the export");
            exported += 1;
        }
        assert!(exported > 50, "{exported}");
        let crop: usize = meta["crop"].parse().unwrap();
        assert!(outline.initializers.iter().any(|i| i.shape == [1, 3, crop, crop]), "the mean image's crop is in the graph");
        // The quick recipe's positions are in units of the scene's scale: the graph turns
        // them back into metres.
        let unit = config["model"]["position_unit_m"].as_f64().expect("the tiny scene's unit is not the metre");
        assert!(outline.initializers.iter().any(|i| i.shape == [1] && i.data == [unit as f32]), "{graph}: no factor {unit} back to metres");
    }
    let (code, _, err) = run(&["export", "--checkpoint", ckpt.to_str().unwrap(), "--out", dir.join("x.txt").to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");

    let (a, b) = (scene().join("seq4/frame00001.png"), scene().join("seq4/frame00009.png"));
    let (code, out, err) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), a.to_str().unwrap(), b.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let q: Vec<f64> = v["rotation_wxyz"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-6, "{q:?}");
    assert!(v["distance_m"].as_f64().unwrap().is_finite());
    // Two of the scene's own frames are what the network was trained on: nothing to say.
    assert_eq!(v["warnings"], serde_json::json!([]), "{out}");
    assert!(!err.contains("warning"), "{err}");
    let (code, out, _) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), a.to_str().unwrap(), b.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(out.contains("rotation") && out.contains("translation"), "{out}");
    // A photo turned on its side, and grey (one channel), is predicted, and said to be
    // unlike the colour training frames on both counts; a speck of a photo is refused,
    // naming it.
    std::fs::create_dir_all(&dir).unwrap();
    let turned = dir.join("turned.png");
    image::imageops::rotate90(&image::open(&b).unwrap().to_luma8()).save(&turned).unwrap();
    let (code, out, err) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), a.to_str().unwrap(), turned.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(err.contains("warning: ") && err.contains("turned.png: the photo is") && err.contains("portrait"), "{err}");
    assert!(err.contains("turned.png: the photo is grey") && err.contains("trained on colour frames"), "{err}");
    assert!(err.contains("1 of 1 pair(s) unlike the training pairs"), "{err}");
    let turned_v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(turned_v["warnings"].as_array().unwrap().len(), 2, "{out}");
    let speck = dir.join("speck.png");
    image::RgbImage::new(4, 4).save(&speck).unwrap();
    let (code, out, err) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), a.to_str().unwrap(), speck.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(err.contains("speck.png") && err.contains("4x4, too small"), "{err}");
    // A list of pairs in one call gives the single calls' answers.
    let single_t: Vec<f64> = v["translation_m"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let list = dir.join("pairs.txt");
    let c = scene().join("seq4/frame00005.png");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(&list, format!("# a, b\n{} {}\n{} {}\n", a.display(), b.display(), b.display(), c.display())).unwrap();
    let csv = dir.join("predictions.csv");
    let (code, out, err) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), "--pairs", list.to_str().unwrap(), "--out", csv.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(err.contains("2 pairs in ") && err.contains("pairs/s"), "{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3, "{text}");
    assert_eq!(rows[0][..3], ["image_a", "image_b", "qw"]);
    for (i, want) in single_t.iter().enumerate() {
        let got: f64 = rows[1][7 + i].parse().unwrap();
        assert!((got - want).abs() < 1e-3, "T[{i}]: list {got} against single {want}");
    }
    for (i, want) in q.iter().enumerate() {
        let got: f64 = rows[1][2 + i].parse().unwrap();
        assert!((got - want).abs() < 1e-5, "q[{i}]: list {got} against single {want}");
    }
    let json_out = dir.join("predictions.json");
    let (code, out, err) = run(&["predict", "--checkpoint", ckpt.to_str().unwrap(), "--pairs", list.to_str().unwrap(), "--out", json_out.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json_out).unwrap()).unwrap();
    assert_eq!(v["pairs"].as_array().unwrap().len(), 2);

    let bl = dir.join("baseline");
    let (code, out, err) = run(&["baseline", "--scene", scene().to_str().unwrap(), "--split", "test", "--mode", "full", "--out", bl.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{out}{err}");
    let bl_json = bl.join("baseline_surf_full_test_results.json");
    // The baseline's lines too: a failure has no estimate and says why.
    let bl_csv = std::fs::read_to_string(bl.join("baseline_surf_full_test_pairs.csv")).unwrap();
    for line in bl_csv.lines().skip(1) {
        let row: Vec<&str> = line.splitn(21, ',').collect();
        assert_eq!(row[19] == "true", row[9].is_empty(), "{line}");
        assert_eq!(row[19] == "true", row[20].starts_with('"'), "{line}");
    }
    let report_dir = dir.join("report");
    let (code, out, err) = run(&["report", r, "--baseline", bl_json.to_str().unwrap(), "--out", report_dir.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("RPNet (run)") && out.contains("SURFFull (classical)"), "{out}");
    // Of the same test pairs: their errors side by side.
    let side_by_side = std::fs::read_to_string(report_dir.join("pairs.csv")).unwrap();
    assert!(side_by_side.lines().next().unwrap().contains(",rpnet_translation_error_m,") && side_by_side.contains(",surffull_rotation_error_deg,"), "{side_by_side}");
    for f in ["median_rotation.png", "median_translation.png", "median_direction.png", "cdf_rotation.png", "cdf_translation.png"] {
        assert_png(&report_dir.join(f));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The parameters of a checkpoint under `prefix` ("param/" or "average/"), by name.
fn checkpoint_tensors(path: &Path, prefix: &str) -> std::collections::BTreeMap<String, Vec<f32>> {
    let st = rpnet_gpu::checkpoint::read_safetensors(path).unwrap();
    st.tensors.into_iter().filter_map(|(n, (_, v))| Some((n.strip_prefix(prefix)?.to_string(), v))).collect()
}

#[test]
fn the_weight_average_is_the_mean_of_its_snapshots_and_survives_a_resume() {
    let dir = scratch("average");
    let (whole, parts) = (dir.join("whole"), dir.join("parts"));
    let averaging = ["--average-from", "2", "--average-every", "1", "--no-eval"];
    let mut args = train_args(whole.to_str().unwrap(), "4");
    args.extend_from_slice(&averaging);
    let (code, out, err) = run(&args);
    assert_eq!(code, 0, "{out}{err}");

    // The same run in three invocations, the weights after steps 2 and 3 kept on the way.
    let p = parts.to_str().unwrap();
    let mut args = train_args(p, "2");
    args.extend_from_slice(&averaging);
    let (code, out, err) = run(&args);
    assert_eq!(code, 0, "{out}{err}");
    let mut snapshots = vec![checkpoint_tensors(&parts.join("last.safetensors"), "param/")];
    for steps in ["3", "4"] {
        let (code, out, err) = run(&["train", "--resume", p, "--steps", steps, "--quiet", "--no-eval"]);
        assert_eq!(code, 0, "{out}{err}");
        snapshots.push(checkpoint_tensors(&parts.join("last.safetensors"), "param/"));
    }
    let average = checkpoint_tensors(&whole.join("average.safetensors"), "param/");
    assert_eq!(checkpoint_tensors(&parts.join("average.safetensors"), "param/"), average, "a resumed run averages as one never stopped");
    assert_eq!(checkpoint_tensors(&whole.join("last.safetensors"), "average/"), average, "the run's state carries the average");
    assert_eq!(snapshots[2], checkpoint_tensors(&whole.join("last.safetensors"), "param/"));
    // The running mean of the weights after steps 2, 3 and 4, in the same f32 arithmetic.
    let mut changed = 0;
    for (name, got) in &average {
        let mut mean = snapshots[0][name].clone();
        for (n, snap) in snapshots[1..].iter().enumerate() {
            let w = 1.0 / (n + 2) as f32;
            for (m, x) in mean.iter_mut().zip(&snap[name]) {
                *m += (x - *m) * w;
            }
        }
        assert_eq!(got, &mean, "{name}");
        changed += usize::from(got != &snapshots[2][name]);
    }
    assert!(changed > 50, "the average differs from the last weights in only {changed} tensors");

    // It is a checkpoint eval reads, and the one a run tests when asked.
    let avg = whole.join("average.safetensors");
    let (code, out, err) = run(&["eval", "--checkpoint", avg.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    let tested = dir.join("tested");
    let mut args = train_args(tested.to_str().unwrap(), "3");
    args.extend_from_slice(&["--average-from", "2", "--test-checkpoint", "average"]);
    let (code, out, err) = run(&args);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("average.safetensors, step 3)"), "{out}");
    let config = std::fs::read_to_string(tested.join("config.json")).unwrap();
    // --average-from is the user's step, not rescaled with --steps as the config's own steps are.
    assert!(config.contains("\"average\"") && config.contains("\"from\": 2") && config.contains("\"every\": 10"), "{config}");
    let (code, _, err) = run(&["train", "--scene", scene().to_str().unwrap(), "--average-every", "5", "--run", dir.join("x").to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--average-from"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run or experiment folder's times.json.
fn read_times(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("times.json")).unwrap()).unwrap()
}

/// The stages times.json lists, in order.
fn stage_names(dir: &Path) -> Vec<String> {
    read_times(dir)["stages"].as_array().unwrap().iter().map(|s| s["stage"].as_str().unwrap().to_string()).collect()
}

/// A working folder where `train` without a scene (the built-in job) finds the tiny scene
/// as its render, stamped so that it is not rendered again; and that scene's path.
fn builtin_job_folder(name: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    use rpnet_gpu::experiment::builtin;
    let dir = scratch(name);
    let s = dir.join(builtin::DEFAULT_SCENE);
    copy_scene(scene(), &s);
    builtin::write_stamp(&s).unwrap();
    (dir, s)
}

/// The program run with `args` in `dir`: its exit code, stdout and stderr.
fn run_in(dir: &Path, args: &[&str]) -> (i32, String, String) {
    support::outcome(support::command().args(args).current_dir(dir))
}

/// `train` with no scene, the built-in job, on the tiny scene put where the job keeps its
/// own and stamped as the built-in render (so it is not rendered again), on the tiny
/// network: the paper's table, the split by pair kind and by keypoint success, the verdict
/// naming the seed, and where the time went, on the last line and in times.json.
#[test]
fn the_built_in_job_prints_the_comparison_the_verdict_and_its_stages() {
    let (dir, _) = builtin_job_folder("builtin-job");
    let args = ["train", "--input", "48", "--width", "0.0625", "--batch", "2", "--steps", "2", "--validate-every", "2", "--validation-pairs", "4", "--run", "job"];
    let (code, stdout, stderr) = run_in(&dir, &args);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(stderr.contains("no --scene: the built-in job"), "{stderr}");
    assert!(!stderr.contains("rendering the built-in synthetic scene"), "the stamped scene was rendered again: {stderr}");
    for row in ["RPNet ", "SURFSmall (classical)", "SURFFull (classical)", "floor (T = 0, identity R)", "medians by pair kind", "medians by whether the keypoint baseline worked", "RPNet (seed 1): translation"] {
        assert!(stdout.contains(row), "{row:?} missing from {stdout}");
    }
    let last = stdout.lines().last().unwrap();
    assert!(last.starts_with("time: training ") && last.contains(" (first step ") && last.contains(", evaluation ") && last.contains(", keypoint rows and comparison ") && last.contains("; total "), "{last}");
    let run_dir = dir.join("job");
    assert_eq!(stage_names(&run_dir), ["training", "evaluation", "keypoint rows and comparison"]);
    let times = read_times(&run_dir);
    let seconds: Vec<f64> = times["stages"].as_array().unwrap().iter().map(|s| s["seconds"].as_f64().unwrap()).collect();
    let first_step = times["stages"][0]["parts"]["first step"].as_f64().unwrap();
    assert!(first_step > 0.0 && first_step <= seconds[0], "{times}");
    assert!(seconds.iter().all(|&s| s > 0.0) && seconds.iter().sum::<f64>() <= times["total_seconds"].as_f64().unwrap(), "{times}");
    assert!(run_dir.join("comparison/comparison.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A job finding another rendering the built-in scene (its lock held here) waits, then
/// takes that render instead of rendering over it.
#[test]
fn a_job_waits_for_the_built_in_scene_another_is_rendering() {
    use rpnet_gpu::experiment::builtin;
    let dir = scratch("render-lock");
    std::fs::create_dir_all(&dir).unwrap();
    let held = rpnet_gpu::fsutil::wait_for_lock(&dir.join(builtin::RENDER_LOCK), || panic!("nobody holds it")).expect("a writable folder");
    let waiter = std::thread::spawn({
        let dir = dir.clone();
        move || builtin::ensure_scene(&dir, true).unwrap()
    });
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(!waiter.is_finished(), "it waits for the lock");
    builtin::write_stamp(&dir).unwrap();
    drop(held);
    assert!(!waiter.join().unwrap(), "the other's render is taken, not rendered again");
    assert!(!dir.join("seq1").exists(), "nothing rendered");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The built-in job cut short goes on where it stopped when it is run again, and only a
/// job with the same settings takes it up (the steps may grow, as with --resume).
#[test]
fn the_built_in_job_cut_short_resumes_when_run_again() {
    use rpnet_gpu::experiment::builtin;
    use rpnet_gpu::experiment::config::TrainConfig;
    let (dir, s) = builtin_job_folder("builtin-resume");
    let job = |steps: &'static str, extra: &[&'static str]| {
        let mut args = vec!["train", "--input", "48", "--width", "0.0625", "--batch", "2", "--steps", steps, "--lr-every", "100", "--validate-every", "2", "--validation-pairs", "4", "--checkpoint-every", "2"];
        args.extend_from_slice(extra);
        run_in(&dir, &args)
    };
    // A job that stopped after its step-2 checkpoint, before evaluating (what Ctrl-C leaves).
    let (code, stdout, stderr) = job("2", &["--no-eval"]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(stderr.contains("(Ctrl-C stops after the step under way with a checkpoint; the job run again goes on from it)"), "{stderr}");
    let runs = dir.join("runs");
    let first = runs.join("rpnet-1");
    let cfg = TrainConfig::load(&first.join("config.json")).unwrap();
    let wanted = |steps: u64, seed: u64| TrainConfig { scene: s.clone(), steps, seed, history: Vec::new(), scene_fingerprint: None, ..cfg.clone() };
    let found = builtin::unfinished_run(&runs, "rpnet", &wanted(4, 1)).map(|(r, step)| (r.0, step));
    assert_eq!(found, Some((first.clone(), 2)));
    assert!(builtin::unfinished_run(&runs, "rpnet", &wanted(4, 2)).is_none(), "another seed is another job");
    assert!(builtin::unfinished_run(&runs, "rpnet", &wanted(1, 1)).is_none(), "fewer steps than it has trained");
    assert!(builtin::unfinished_run(&runs, "posenet", &wanted(4, 1)).is_none(), "another variant's folders");
    // A run that started on other pairs would refuse to resume: not taken.
    let other_pairs = TrainConfig { pairs_fingerprint: Some("0123456789abcdef".into()), ..cfg.clone() };
    other_pairs.save(&first.join("config.json")).unwrap();
    assert!(builtin::unfinished_run(&runs, "rpnet", &wanted(4, 1)).is_none(), "a run on other pairs");
    cfg.save(&first.join("config.json")).unwrap();
    assert!(cfg.pairs_fingerprint.is_some(), "a run records its pairs");

    let (code, stdout, stderr) = job("4", &[]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(stderr.contains("runs/rpnet-1 is this job cut short at step 2 of 4: resuming it"), "{stderr}");
    assert!(!runs.join("rpnet-2").exists(), "a new run was started");
    assert_eq!(metrics_steps(&first), (0..4).collect::<Vec<_>>());
    assert!(stdout.contains("RPNet (seed 1): translation"), "{stdout}");
    // Done (its comparison written), it is nobody's to resume.
    assert!(first.join("comparison/comparison.json").exists());
    assert!(builtin::unfinished_run(&runs, "rpnet", &wanted(4, 1)).is_none());
    // Stopped in its first step (Ctrl-C then ends it at once, before any checkpoint), a
    // job's run is taken up at step 0.
    let stub = runs.join("rpnet-7");
    std::fs::create_dir_all(&stub).unwrap();
    std::fs::copy(first.join("config.json"), stub.join("config.json")).unwrap();
    assert_eq!(builtin::unfinished_run(&runs, "rpnet", &wanted(4, 1)).map(|(r, step)| (r.0, step)), Some((stub.clone(), 0)));
    std::fs::remove_dir_all(&stub).unwrap();
    // Resumed by hand, a job's run ends with the job's comparison too, here one stopped
    // after training (cut short in its evaluation or keypoint rows): nothing to train.
    let (code, stdout, stderr) = job("2", &["--no-eval", "--seed", "3"]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(!stderr.contains("cut short"), "another seed's job took up a run: {stderr}");
    let second = runs.join("rpnet-2");
    let (code, stdout, stderr) = run_in(&dir, &["train", "--resume", second.to_str().unwrap()]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(stdout.contains("RPNet (seed 3): translation") && second.join("comparison/comparison.json").exists(), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_jobs_keypoint_rows_are_kept_with_the_scene_and_redone_when_a_frame_changes() {
    use rpnet_gpu::baseline::evaluate::FeatureKind;
    use rpnet_gpu::baseline::{BaselineConfig, Mode};
    use rpnet_gpu::data::scene_pairs::ScenePairs;
    use rpnet_gpu::experiment::keypoints::{cached_row, paper_rows};
    use rpnet_gpu::experiment::report::Evaluation;
    let dir = scratch("keypoint-rows");
    let s = dir.join("scene");
    copy_scene(scene(), &s);
    let first = paper_rows(&s, 1, true).unwrap();
    let pairs = ScenePairs::load(&s, 1).unwrap();
    let full = BaselineConfig { mode: Mode::Full, ..BaselineConfig::default() };
    let kept = cached_row(&pairs, FeatureKind::Surf, &full).unwrap();
    assert!(kept.exists() && cached_row(&pairs, FeatureKind::Surf, &BaselineConfig::default()).unwrap().exists());
    // Marked, so that reading it back shows: the second job reads, it does not recompute.
    let mut marked = Evaluation::load(&kept).unwrap();
    marked.source = "kept by the first job".into();
    std::fs::write(&kept, serde_json::to_string(&marked).unwrap()).unwrap();
    let again = paper_rows(&s, 1, true).unwrap();
    assert_eq!(again[1].source, "kept by the first job");
    // The same rows, bit for bit (results files are written shortest-round-trip and read
    // back exactly).
    assert_eq!(again[0].pairs.len(), first[0].pairs.len());
    for (a, b) in again[0].pairs.iter().zip(&first[0].pairs) {
        assert_eq!((&a.image_a, &a.image_b, &a.failure, a.errors.failed), (&b.image_a, &b.image_b, &b.failure, b.errors.failed));
        for (x, y) in [(a.errors.translation_m, b.errors.translation_m), (a.errors.rotation_deg, b.errors.rotation_deg), (a.errors.direction_deg, b.errors.direction_deg)] {
            assert_eq!(x.to_bits(), y.to_bits(), "{}-{}: read back {x}, computed {y}", a.image_a, a.image_b);
        }
    }
    // A frame written again (a new modification time) is another input: computed again,
    // and the row kept for the old frame removed.
    let frame = s.join(&first[1].pairs[0].image_a);
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&frame, std::fs::read(&frame).unwrap()).unwrap();
    let moved = cached_row(&pairs, FeatureKind::Surf, &full).unwrap();
    assert_ne!(moved, kept);
    let redone = paper_rows(&s, 1, true).unwrap();
    assert_ne!(redone[1].source, "kept by the first job");
    assert!(moved.exists() && !kept.exists());
    // Another process computing the rows (its lock held here, the frame changed again):
    // this one waits, then reads what that one kept instead of computing it beside it.
    let held = rpnet_gpu::fsutil::wait_for_lock(&s.join(rpnet_gpu::experiment::keypoints::ROWS_LOCK), || panic!("nobody holds it")).expect("a writable scene");
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&frame, std::fs::read(&frame).unwrap()).unwrap();
    let small_row = cached_row(&pairs, FeatureKind::Surf, &BaselineConfig::default()).unwrap();
    assert!(!small_row.exists());
    let waiter = std::thread::spawn({
        let s = s.clone();
        move || paper_rows(&s, 1, true).unwrap()
    });
    std::thread::sleep(std::time::Duration::from_millis(500));
    let mut theirs = redone[0].clone();
    theirs.source = "kept by the other process".into();
    std::fs::write(&small_row, serde_json::to_string(&theirs).unwrap()).unwrap();
    drop(held);
    let rows = waiter.join().unwrap();
    assert_eq!(rows[0].source, "kept by the other process");
    assert_ne!(rows[1].source, "kept by the other process", "the full row, not kept by anyone, is computed");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn averaged_poses_respect_the_quaternion_double_cover() {
    use glam::{DQuat, DVec3};
    use rpnet_gpu::experiment::evaluate::average_pose;
    let (a, b) = (DQuat::from_rotation_y(0.2), DQuat::from_rotation_y(0.4));
    // b given as -b (the same rotation): the mean is still the rotation halfway.
    let (t, q) = average_pose(&[(DVec3::X, a), (DVec3::new(3.0, 2.0, 0.0), -b)]);
    assert!((t - DVec3::new(2.0, 1.0, 0.0)).length() < 1e-12, "{t}");
    assert!(q.angle_between(DQuat::from_rotation_y(0.3)) < 1e-9, "{q}");
    // A zero output (no rotation predicted) is left out of the mean, and one pose is itself.
    let zero = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    assert!(average_pose(&[(DVec3::X, zero), (DVec3::X, a)]).1.angle_between(a) < 1e-12);
    assert_eq!(average_pose(&[(DVec3::Y, zero)]), (DVec3::Y, zero));
}

/// `--crop-rotation on` labels each random crop with the camera turned to look through it:
/// the first step's loss differs from the same run without it, and a scene without its
/// reconstruction.nvm is refused naming the file. Its checkpoint says so, and `eval` turns
/// its predictions back to the frames' cameras, which needs the test frames' focal
/// lengths: on a scene without the NVM eval refuses it and still judges the plain model.
#[test]
fn crop_rotation_relabels_crops_from_the_scenes_focal_lengths() {
    let dir = scratch("croprot");
    let first_loss = |run_dir: &Path, extra: &[&str]| -> (i32, String, f64) {
        let mut args = train_args(run_dir.to_str().unwrap(), "1");
        args.extend(["--no-eval", "--random-crops", "on"]);
        args.extend(extra);
        let (code, out, err) = run(&args);
        let loss = std::fs::read_to_string(run_dir.join("metrics.jsonl")).ok().and_then(|t| {
            let v: serde_json::Value = serde_json::from_str(t.lines().next()?).ok()?;
            v["loss"].as_f64()
        });
        (code, format!("{out}{err}"), loss.unwrap_or(f64::NAN))
    };
    let (code, out, plain) = first_loss(&dir.join("plain"), &["--crop-rotation", "off"]);
    assert_eq!(code, 0, "{out}");
    let (code, out, turned) = first_loss(&dir.join("turned"), &["--crop-rotation", "on"]);
    assert_eq!(code, 0, "{out}");
    assert!(plain.is_finite() && turned.is_finite() && plain != turned, "{plain} {turned}");
    let config: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("turned/config.json")).unwrap()).unwrap();
    assert_eq!(config["crop_rotation"], true);
    // The same scene without its NVM: refused before training, naming what is missing.
    let bare = dir.join("scene");
    copy_scene(scene(), &bare);
    std::fs::remove_file(bare.join("reconstruction.nvm")).unwrap();
    let r = dir.join("bare_run");
    let mut args = train_args_on(bare.to_str().unwrap(), r.to_str().unwrap(), "1");
    args.extend(["--crop-rotation", "on"]);
    let (code, _, err) = run(&args);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("crop rotation (--crop-rotation, on in the quick config on a CPU) needs each frame's focal length") && err.contains("reconstruction.nvm"), "{err}");
    let eval_on_bare = |run_dir: &str| {
        let ckpt = dir.join(run_dir).join("last.safetensors");
        run(&["eval", "--checkpoint", ckpt.to_str().unwrap(), "--scene", bare.to_str().unwrap(), "--crops", "3", "--json"])
    };
    let (code, out, err) = eval_on_bare("plain");
    assert_eq!(code, 0, "{out}{err}");
    let (code, _, err) = eval_on_bare("turned");
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("crop rotation (--crop-rotation, on in the quick config on a CPU) needs each frame's focal length") && err.contains("reconstruction.nvm"), "{err}");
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
    // In the default run folder (runs/rpnet-N, claimed by creating it): the failed start
    // leaves no folder behind.
    let mut default_folder = args.clone();
    let at = default_folder.iter().position(|a| *a == "--run").unwrap();
    default_folder.drain(at..at + 2);
    std::fs::create_dir_all(&dir).unwrap();
    let (code, _, err) = support::outcome(support::command().args(&default_folder).current_dir(&dir));
    assert_ne!(code, 0);
    assert!(err.contains("the largest batch that fits"), "{err}");
    assert!(!dir.join("runs").exists(), "a failed start left {:?}", std::fs::read_dir(dir.join("runs")).map(|d| d.flatten().map(|e| e.path()).collect::<Vec<_>>()));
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
    let big_batch_run = dir.join("big-batch");
    let no_focals = dir.join("no-focals");
    copy_scene(scene(), &no_focals);
    std::fs::remove_file(no_focals.join("reconstruction.nvm")).unwrap();
    let bad_pose_list = dir.join("bad_poses.txt");
    std::fs::write(&bad_pose_list, "Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\nseq1/frame00001.png 1 2 x 1 0 0 0 seq1/frame00002.png 1 2 3 1 0 0 0\n").unwrap();
    let bad_pose = format!("{}:4: field Z is not a number: \"x\"", bad_pose_list.display());
    let junk_is_a_file = format!("junk.safetensors: is a file: --resume takes the run folder ({} holds this one)", dir.display());
    // Wrong arguments exit with 2, failures while running (a file, the device) with 1.
    let cases: Vec<(Vec<&str>, i32, &str)> = vec![
        (vec!["train", "--bogus"], 2, "unexpected argument '--bogus'"),
        (vec!["train", "--stpes", "3"], 2, "a similar argument exists: '--steps'"),
        (vec!["train", "--scene", missing.to_str().unwrap()], 2, "no such folder"),
        (vec!["train", "--variant", "resnet"], 2, "unknown variant"),
        (vec!["train", "--steps", "many"], 2, "invalid value 'many' for '--steps"),
        (vec!["train", "--steps", "0"], 2, "invalid value '0' for '--steps"),
        (vec!["train", "--steps", "3", "--epochs", "2"], 2, "cannot be used with"),
        (vec!["train", "--resume", missing.to_str().unwrap(), "--lr", "0.1"], 2, "cannot be used with"),
        (vec!["train", "--input", "24"], 2, "too small for GoogLeNet"),
        (
            vec!["train", "--scene", scene().to_str().unwrap(), "--quick", "--input", "48", "--width", "0.0625", "--batch", "500", "--steps", "1", "--quiet", "--run", big_batch_run.to_str().unwrap()],
            1,
            "do not fill one batch of 500: give --batch ",
        ),
        (vec!["eval", "--checkpoint", junk.to_str().unwrap(), "--scene", scene().to_str().unwrap()], 1, "not a valid checkpoint"),
        (vec!["eval", "--scene", scene().to_str().unwrap()], 2, "required arguments were not provided: --checkpoint"),
        (vec!["predict", "--checkpoint", junk.to_str().unwrap(), "a.png"], 2, "predict needs two images"),
        (vec!["train", "--resume", missing.to_str().unwrap()], 1, "no-such-scene: no such run folder to resume"),
        (vec!["train", "--resume", junk.to_str().unwrap()], 1, &junk_is_a_file),
        (vec!["train", "--resume", dir.to_str().unwrap()], 1, "holds no run to resume (no config.json)"),
        (vec!["eval", "--checkpoint", dir.to_str().unwrap()], 1, "is a folder, not a checkpoint file (it holds junk.safetensors)"),
        (vec!["predict", "--checkpoint", junk.to_str().unwrap(), "--pairs", bad_pose_list.to_str().unwrap()], 1, &bad_pose),
        (vec!["report", missing.to_str().unwrap()], 1, "train writes it when a run ends"),
        (vec!["baseline", "--scene", scene().to_str().unwrap(), "--features", "orb"], 2, "invalid value 'orb' for '--features"),
        (vec!["baseline", "--scene", no_focals.to_str().unwrap(), "--out", dir.to_str().unwrap()], 1, "reconstruction.nvm: cannot read: No such file or directory (os error 2) (the keypoint baseline takes each frame's focal length from it"),
        (vec!["train", "--test-checkpoint", "worst"], 2, "invalid value 'worst' for '--test-checkpoint"),
        (vec!["train", "--mirror", "maybe"], 2, "invalid value 'maybe' for '--mirror"),
        (vec!["train", "--replicas", "0"], 2, "expects a count of at least 1 or auto"),
        (vec!["train", "--rel-t", "-1"], 2, "--rel-t -1 must be a non-negative number"),
        (vec!["train", "--variant", "posenet", "--abs-q", "nan"], 2, "invalid value 'nan' for '--abs-q <ABS_Q>': expects a finite number"),
        (vec!["train", "--beta", "-2"], 2, "--rel-q (or --beta) -2 must be a non-negative number"),
        (vec!["trian"], 2, "a similar subcommand exists: 'train'"),
    ];
    for (args, want_code, want) in cases {
        let (code, _, err) = run(&args);
        assert_eq!(code, want_code, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: not one line: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `experiment` on the tiny scene, two steps a variant: every variant's run and results,
/// both keypoint rows (kept with the scene for the next experiment), one report with Fig. 2
/// and 3 and the split by pair kind; run again, it finds everything done and rewrites
/// nothing but the report.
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
    // The networks' errors against the keypoints', a dot per pair.
    assert_png(&out.join("pairs_rotation.png"));
    assert_png(&out.join("pairs_translation.png"));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("comparison.json")).unwrap()).unwrap();
    assert_eq!(json["summaries"].as_array().unwrap().len(), 6);
    assert!(!json["by_kind"].as_array().unwrap().is_empty(), "the tiny scene's pairs have kinds");
    // Pair by pair, every method's errors side by side with the pair's kind: the columns
    // are each method's own results.
    let csv = std::fs::read_to_string(out.join("pairs.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    let header = &rows[0];
    assert_eq!(header[..5], ["image_a", "image_b", "kind", "true_distance_m", "true_rotation_deg"]);
    for m in ["posenet", "rpnet", "rpnetp", "rpnetfc", "surfsmall", "surffull"] {
        assert!(header.contains(&format!("{m}_rotation_error_deg").as_str()), "{m}: {:?}", header);
    }
    assert_eq!(rows.len() as u64, json["pairs"].as_u64().unwrap() + 1);
    let rpnet: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("rpnet/test_results.json")).unwrap()).unwrap();
    let column = header.iter().position(|h| *h == "rpnet_translation_error_m").unwrap();
    for (row, pair) in rows[1..].iter().zip(rpnet["pairs"].as_array().unwrap()) {
        assert_eq!((row[0], row[1]), (pair["image_a"].as_str().unwrap(), pair["image_b"].as_str().unwrap()));
        assert!((row[column].parse::<f64>().unwrap() - pair["errors"]["translation_m"].as_f64().unwrap()).abs() < 1e-6, "{row:?}");
        assert!(!row[2].is_empty(), "a pair without its kind: {row:?}");
    }
    // Where the time went: each variant, each keypoint row, the comparison.
    let names = ["PoseNet (trained, evaluated)", "RPNet (trained, evaluated)", "RPNet+ (trained, evaluated)", "RPNetFC (trained, evaluated)", "SURFSmall (classical)", "SURFFull (classical)", "comparison"];
    assert_eq!(stage_names(&out), names);
    let last = stdout.trim_end().lines().last().unwrap();
    assert!(last.starts_with("time: PoseNet (trained, evaluated) ") && last.contains(" (training ") && last.contains(", comparison ") && last.contains("; total "), "{last}");

    // The keypoint rows are kept with the scene, as the built-in job keeps them, so an
    // experiment elsewhere on the same scene reads them back instead of redoing them.
    let kept = |mode: &str| std::fs::read_dir(scene()).unwrap().flatten().any(|e| e.file_name().to_string_lossy().starts_with(&format!("keypoint_row_surf_{mode}_")));
    assert!(kept("small") && kept("full"), "no keypoint rows kept in {}", scene().display());
    let elsewhere = scratch("suite-elsewhere");
    let (code, stdout, err) = run(&["experiment", "--scene", scene().to_str().unwrap(), "--quick", "--steps", "2", "--variants", "rpnet", "--batch", "4", "--out", elsewhere.to_str().unwrap()]);
    assert_eq!(code, 0, "{stdout}{err}");
    let rpnet_cfg: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(elsewhere.join("rpnet/config.json")).unwrap()).unwrap();
    assert_eq!(rpnet_cfg["batch"], 4, "--batch sets every variant's");
    assert!(err.contains("SURFSmall (classical): the results of an earlier run") && err.contains("SURFFull (classical): the results of an earlier run"), "{err}");
    let pairs = |dir: &std::path::Path| -> serde_json::Value {
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(dir.join("baseline_surf_full_test_results.json")).unwrap()).unwrap()["pairs"].clone()
    };
    assert_eq!(pairs(&elsewhere), pairs(&out));

    let stamp = |f: &str| std::fs::metadata(out.join(f)).unwrap().modified().unwrap();
    let before = (stamp("rpnet/test_results.json"), stamp("baseline_surf_full_test_results.json"));
    let (code, stdout, err) = run(&args);
    assert_eq!(code, 0, "{stdout}{err}");
    assert!(err.contains("RPNet: already evaluated") && err.contains("SURFFull (classical): already evaluated"), "{err}");
    assert_eq!((stamp("rpnet/test_results.json"), stamp("baseline_surf_full_test_results.json")), before);
    // Work found done is no stage of this run's.
    assert_eq!(stage_names(&out), ["comparison"]);
}

/// `train --scene S --quick` sizes its length to the scene: `--passes` passes over the
/// training pairs, cut by `--time-budget` once 20 steps past the first have been timed,
/// the schedule keeping its thirds; the length, the cut and the weights kept are in the
/// log and config.json; positions are in units of the scene's median training baseline
/// over the built-in street's.
#[test]
fn the_quick_recipe_sizes_itself_to_the_scene_and_its_budget() {
    let dir = scratch("sized");
    let run_dir = dir.join("run");
    let r = run_dir.to_str().unwrap();
    let pairs = rpnet_gpu::data::scene_pairs::ScenePairs::load(scene(), 1).unwrap();
    let args = |passes: &str, budget: &str| -> Vec<String> {
        ["train", "--scene", scene().to_str().unwrap(), "--quick", "--input", "48", "--width", "0.0625", "--batch", "2", "--passes", passes, "--time-budget", budget, "--run", r, "--quiet", "--no-eval", "--replicas", "1"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    };
    // A multiple of 1/4, so the steps it makes are exact.
    let passes = (50.0 / pairs.train.len() as f64 * 4.0).ceil() / 4.0;
    let asked = (passes * pairs.train.len() as f64 / 2.0).ceil() as u64;
    assert!(asked > 22, "the test needs more than 21 steps ({asked})");
    // A budget no run can keep (0.6 s): cut to the 21 steps already timed.
    let a = args(&format!("{passes}"), "0.01");
    let (code, out, err) = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{out}{err}");
    let config: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run_dir.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["steps"], 21, "{config}");
    assert_eq!(config["length"]["train_pairs"], pairs.train.len(), "{config}");
    let checked = config["length"]["budget_checked"].as_str().unwrap();
    assert!(checked.contains(&format!("{asked} steps would take")) && checked.contains("cut to 21"), "{checked}");
    assert_eq!(config["optimizer"]["schedule"]["every"], 21 * (asked / 3) / asked, "{config}");
    assert_eq!(metrics_steps(&run_dir), (0..21).collect::<Vec<_>>());
    let log = std::fs::read_to_string(run_dir.join("train.log")).unwrap();
    assert!(log.contains(&format!("length: {asked} steps of 2 pairs")), "{log}");
    assert!(log.contains("cut to 21") && log.contains("kept for the test: "), "{log}");
    assert!(config["kept_weights"].as_str().unwrap().starts_with("the "), "{config}");
    let median = rpnet_gpu::data::pairs::pair_stats(&pairs.train).unwrap().median_length;
    let unit = config["model"]["position_unit_m"].as_f64().unwrap();
    assert_eq!(unit, rpnet_gpu::experiment::config::scene_position_unit(median), "{config}");
    assert!((unit - median / rpnet_gpu::experiment::config::REFERENCE_BASELINE_M).abs() < 1e-3);
    // No budget (0): the passes asked for, and the rule's schedule.
    std::fs::remove_dir_all(&run_dir).unwrap();
    let a = args(&format!("{passes}"), "0");
    let (code, out, err) = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{out}{err}");
    let config: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run_dir.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["steps"], asked, "{config}");
    assert!(config["length"]["budget_s"].is_null(), "{config}");
    // --steps is a length of the user's: no passes, no budget; --passes with it is refused.
    let (code, _, err) = run(&["train", "--scene", scene().to_str().unwrap(), "--quick", "--steps", "3", "--passes", "2", "--run", dir.join("x").to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
}
