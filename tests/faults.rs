//! Faults a run must survive or refuse, through the command line: kills at any moment,
//! diverged numbers, two writers on one run folder, a scene that moved or changed, stale or
//! partial derived files, a read-only cache place, a closed output pipe.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use support::{command, copy_scene, metrics_steps, run, scene, scratch, train_args, train_args_on};

/// The parameters of a checkpoint, by name.
fn params(path: &Path) -> Vec<(String, Vec<f32>)> {
    let st = rpnet_gpu::checkpoint::read_safetensors(path).unwrap();
    st.tensors.into_iter().filter(|(n, _)| n.starts_with("param/")).map(|(n, (_, v))| (n, v)).collect()
}

fn assert_same_params(a: &Path, b: &Path) {
    for ((name, va), (_, vb)) in params(a).iter().zip(params(b)) {
        let diff = va.iter().zip(&vb).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
        assert!(diff <= 1e-6, "{name} differs by {diff}");
    }
}

/// Replaces the first value of the checkpoint's tensor `name` by NaN, in place.
fn poison(path: &Path, name: &str) {
    let mut bytes = std::fs::read(path).unwrap();
    let head_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + head_len]).unwrap();
    let start = header[name]["data_offsets"][0].as_u64().unwrap_or_else(|| panic!("no tensor {name}")) as usize;
    bytes[8 + head_len + start..8 + head_len + start + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(path, bytes).unwrap();
}

/// SIGKILL at ten moments drawn at random (before the first step, mid-step, during a
/// checkpoint write: a checkpoint is written after every step here), each followed by a
/// resume: the run ends with the uninterrupted run's parameters and a log that has every
/// step once.
#[test]
fn a_run_killed_at_ten_moments_resumes_to_the_uninterrupted_parameters() {
    let dir = scratch("kill");
    let (whole, cut) = (dir.join("whole"), dir.join("cut"));
    let fresh = |r: &Path| [train_args(Box::leak(r.to_str().unwrap().to_string().into_boxed_str()), "16"), vec!["--no-eval", "--dropout", "on", "--checkpoint-every", "1"]].concat();
    let (code, out, err) = run(&fresh(&whole));
    assert_eq!(code, 0, "{out}{err}");

    let mut state = (std::process::id() as u64).wrapping_mul(0x9E3779B97F4A7C15) | 1;
    let mut moments = Vec::new();
    for _ in 0..10 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let ms = 300 + state % 3000;
        let args = if cut.join("config.json").exists() { vec!["train", "--resume", cut.to_str().unwrap(), "--quiet", "--no-eval"] } else { fresh(&cut) };
        let mut child = command().args(&args).stderr(Stdio::null()).spawn().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(ms));
        let done = child.try_wait().unwrap().is_some();
        let _ = child.kill();
        child.wait().unwrap();
        moments.push(format!("{ms} ms{}", if done { " (had ended)" } else { "" }));
    }
    let (code, out, err) = run(&["train", "--resume", cut.to_str().unwrap(), "--quiet", "--no-eval"]);
    assert_eq!(code, 0, "after kills at {moments:?}: {out}{err}");
    assert_eq!(metrics_steps(&cut), (0..16).collect::<Vec<_>>(), "after kills at {moments:?}");
    assert_same_params(&whole.join("last.safetensors"), &cut.join("last.safetensors"));
    // Killed writes leave no temporary files behind once the run has been resumed.
    let leftovers: Vec<_> = std::fs::read_dir(&cut).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.contains(".tmp")).collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs the program with `args`, sends it SIGINT as soon as `ready` holds (within 300 s,
/// else the test fails saying `not_ready`), and returns how it ended and its stderr.
fn interrupted_when(args: &[&str], not_ready: &str, ready: impl Fn() -> bool) -> (std::process::Output, String) {
    let child = command().args(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let waited = std::time::Instant::now();
    while !ready() {
        assert!(waited.elapsed().as_secs() < 300, "{not_ready} after 300 s");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) }, 0);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out, err)
}

/// Ctrl-C (SIGINT) while training stops the run between steps with a checkpoint at the
/// step it reached, far from the last periodic one, says how to go on and exits 130; the
/// resumed run takes up the next step.
#[test]
fn ctrl_c_stops_a_run_with_a_checkpoint_at_its_step() {
    let dir = scratch("ctrl-c");
    let r = dir.join("run");
    let args = [train_args(r.to_str().unwrap(), "5000"), vec!["--no-eval", "--checkpoint-every", "4000", "--validate-every", "0"]].concat();
    let lines = || std::fs::read_to_string(r.join("metrics.jsonl")).map(|t| t.lines().count()).unwrap_or(0);
    let (out, err) = interrupted_when(&args, "no training steps", || lines() >= 3);
    assert_eq!(out.status.code(), Some(130), "{err}");
    let steps = metrics_steps(&r);
    let reached = steps.len() as u64;
    assert!((3..4000).contains(&reached), "{reached}");
    assert_eq!(steps, (0..reached).collect::<Vec<_>>());
    assert!(err.contains("stopping after this step with a checkpoint") && err.contains(&format!("interrupted after step {reached} of 5000: ")) && err.contains(&format!("train --resume {}", r.display())), "{err}");
    let st = rpnet_gpu::checkpoint::read_safetensors(&r.join("last.safetensors")).unwrap();
    assert_eq!(st.metadata["step"], reached.to_string(), "the checkpoint is at the step reached");
    let next = (reached + 1).to_string();
    let (code, out, err) = run(&["train", "--resume", r.to_str().unwrap(), "--steps", &next, "--quiet", "--no-eval"]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(metrics_steps(&r), (0..reached + 1).collect::<Vec<_>>());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Ctrl-C in a start's first step (its kernels set up: seconds here, a minute on a new
/// machine) ends the process at once, saying that nothing is lost; the run then starts
/// again in its folder.
#[test]
fn ctrl_c_in_the_first_step_ends_at_once_losing_nothing() {
    use std::os::unix::process::ExitStatusExt;
    let dir = scratch("ctrl-c-first");
    let r = dir.join("run");
    let args = [train_args(r.to_str().unwrap(), "5000"), vec!["--no-eval", "--validate-every", "0"]].concat();
    let log = || std::fs::read_to_string(r.join("train.log")).unwrap_or_default();
    let (out, err) = interrupted_when(&args, "the run did not start", || log().contains("the first step compiles the kernels"));
    assert_eq!(out.status.signal(), Some(libc::SIGINT), "ended by the signal: {err}");
    assert!(err.contains("stopped in this start's first step: no step is lost"), "{err}");
    assert!(!r.join("last.safetensors").exists() && std::fs::read_to_string(r.join("metrics.jsonl")).unwrap_or_default().is_empty(), "no step was taken");
    let (code, out, err) = run(&["train", "--resume", r.to_str().unwrap(), "--steps", "2", "--quiet", "--no-eval"]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(metrics_steps(&r), [0, 1]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A stop asked for during a run's last step (here before it, taken when that step ends)
/// still stops it, after the step's checkpoint, instead of going on to what follows
/// training; a request outside training is no stop request at all.
#[test]
fn a_stop_asked_during_the_last_step_is_still_a_stop() {
    use rpnet_gpu::experiment::config::TrainConfig;
    use rpnet_gpu::experiment::train::{self, RunDir, TrainOptions};
    use rpnet_gpu::interrupt;
    assert_eq!(interrupt::take_signal(), interrupt::Signal::Default, "no training: the signal keeps its default");
    let dir = scratch("stop-last");
    let run = RunDir(dir.join("run"));
    let mut cfg = TrainConfig::quick(rpnet_gpu::nn::googlenet::Variant::RpNet, scene(), true);
    (cfg.model.input, cfg.model.width, cfg.short_side, cfg.batch, cfg.steps, cfg.validate_every) = (48, 0.0625, 55, 2, 1, 0);
    let gpu = rpnet_gpu::gpu::shared().unwrap();
    let opts = TrainOptions { resume: false, quiet: true, replicas: 1, scene: None, command: vec!["test".into()] };
    interrupt::request();
    match train::train(&gpu, &run, &cfg, &opts) {
        Err(rpnet_gpu::Error::Interrupted { step: 1, steps: 1, .. }) => {}
        other => panic!("not stopped after its one step: {:?}", other.map(|o| o.steps)),
    }
    assert!(!interrupt::requested(), "the request was taken");
    let st = rpnet_gpu::checkpoint::read_safetensors(&run.last()).unwrap();
    assert_eq!(st.metadata["step"], "1");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run stopped with its folder made but no checkpoint written (killed in its first
/// steps) does not block the same command from starting it again.
#[test]
fn a_run_stopped_before_its_first_checkpoint_can_be_started_again() {
    let dir = scratch("stub");
    let r = dir.join("run");
    let args = [train_args(r.to_str().unwrap(), "4"), vec!["--no-eval", "--checkpoint-every", "100"]].concat();
    std::fs::create_dir_all(&r).unwrap();
    // What a start that died leaves: a config and a log, no checkpoint.
    let (code, out, err) = run(&[args.clone(), vec!["--steps", "1"]].concat());
    assert_eq!(code, 0, "{out}{err}");
    std::fs::remove_file(r.join("last.safetensors")).unwrap();
    let (code, out, err) = run(&args);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(metrics_steps(&r), (0..4).collect::<Vec<_>>());
    // With a checkpoint, the folder holds a run and the same command refuses to overwrite it.
    let (code, _, err) = run(&args);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("already holds a run"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A diverging run stops naming the step and a checkpoint that is verified finite; the run
/// folder stays readable.
#[test]
fn a_diverging_run_names_a_finite_checkpoint() {
    let dir = scratch("nan");
    let r = dir.join("run");
    let args = [train_args(r.to_str().unwrap(), "20"), vec!["--lr", "1e30", "--optimizer", "sgd", "--checkpoint-every", "1", "--validate-every", "0"]].concat();
    let (code, out, err) = run(&args);
    assert_ne!(code, 0, "{out}{err}");
    let line = err.lines().last().unwrap_or("");
    assert!(line.starts_with("error: training: ") && line.contains(" at step ") && line.contains("the last good checkpoint is "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    if !line.contains("none (no checkpoint") {
        let ck = r.join("last.safetensors");
        let step = rpnet_gpu::checkpoint::read_safetensors(&ck).unwrap().metadata["step"].clone();
        assert!(line.contains(&format!("(step {step})")), "{line} vs checkpoint step {step}");
        for (name, v) in params(&ck) {
            assert!(v.iter().all(|x| x.is_finite()), "{name} of the named checkpoint is not finite");
        }
        let (code, out, err) = run(&["eval", "--checkpoint", ck.to_str().unwrap(), "--quiet"]);
        assert_eq!(code, 0, "{out}{err}");
    }
    rpnet_gpu::experiment::config::TrainConfig::load(&r.join("config.json")).expect("the diverged run's config reads back");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A checkpoint holding a NaN is refused by eval, predict and resume, naming the tensor.
#[test]
fn a_checkpoint_with_a_nan_is_refused_naming_the_tensor() {
    let dir = scratch("poison");
    let r = dir.join("run");
    let (code, out, err) = run(&[train_args(r.to_str().unwrap(), "2"), vec!["--no-eval"]].concat());
    assert_eq!(code, 0, "{out}{err}");
    let ck = r.join("last.safetensors");
    let tensor = params(&ck).iter().map(|(n, _)| n.clone()).find(|n| n.contains("xyz")).unwrap();
    poison(&ck, &tensor);
    let (a, b) = (scene().join("seq4/frame00001.png"), scene().join("seq4/frame00009.png"));
    for args in [
        vec!["eval", "--checkpoint", ck.to_str().unwrap(), "--quiet"],
        vec!["predict", "--checkpoint", ck.to_str().unwrap(), a.to_str().unwrap(), b.to_str().unwrap()],
        vec!["train", "--resume", r.to_str().unwrap(), "--steps", "4", "--quiet", "--no-eval"],
    ] {
        let (code, out, err) = run(&args);
        assert_eq!(code, 1, "{args:?}: {out}{err}");
        assert!(err.contains(&format!("tensor {tensor} holds NaN")), "{args:?}: {err}");
        assert!(out.is_empty(), "{args:?} printed a result: {out}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn non_finite_and_out_of_range_options_are_refused_before_any_work() {
    let dir = scratch("opts");
    let r = dir.join("run");
    let rs = r.to_str().unwrap();
    for (extra, want) in [
        (vec!["--lr-gamma", "nan"], "invalid value 'nan' for '--lr-gamma <LR_GAMMA>': expects a finite number"),
        (vec!["--lr", "inf"], "invalid value 'inf' for '--lr <LR>': expects a finite number"),
        (vec!["--weight-decay", "1e999"], "invalid value '1e999' for '--weight-decay <WEIGHT_DECAY>': expects a finite number"),
        (vec!["--lr-gamma", "1.5"], "--lr-gamma 1.5 must lie in (0, 1]"),
        (vec!["--optimizer", "sgd", "--momentum", "1"], "--momentum 1 must lie in [0, 1)"),
        (vec!["--weight-decay", "-0.1"], "--weight-decay -0.1 must be a non-negative number"),
        (vec!["--abs-q", "NaN", "--variant", "posenet"], "'--abs-q <ABS_Q>': expects a finite number"),
    ] {
        let args = [train_args(rs, "2"), extra.clone()].concat();
        let (code, _, err) = run(&args);
        assert_eq!(code, 2, "{extra:?}: {err}");
        assert!(err.contains(want), "{extra:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{extra:?}: {err}");
        assert!(!r.exists(), "{extra:?} made the run folder");
    }
}

/// Training starts begun together (seeds side by side) each get a run folder of their
/// own: a name is taken by creating its folder. Before, every start found the same first
/// free name, and all but one failed on its lock.
#[test]
fn starts_begun_together_get_run_folders_of_their_own() {
    use rpnet_gpu::experiment::train::RunDir;
    let runs = scratch("claim").join("runs");
    std::fs::create_dir_all(runs.join("rpnet-2")).unwrap();
    let starts = 8;
    let together = std::sync::Arc::new(std::sync::Barrier::new(starts));
    let handles: Vec<_> = (0..starts)
        .map(|_| {
            let (runs, together) = (runs.clone(), together.clone());
            std::thread::spawn(move || {
                together.wait();
                RunDir::claim_new(&runs, "rpnet").unwrap().0
            })
        })
        .collect();
    let mut names: Vec<String> = handles.into_iter().map(|h| h.join().unwrap().file_name().unwrap().to_string_lossy().into_owned()).collect();
    names.sort_by_key(|n| n["rpnet-".len()..].parse::<u32>().unwrap());
    let want: Vec<String> = [1, 3, 4, 5, 6, 7, 8, 9].iter().map(|n| format!("rpnet-{n}")).collect();
    assert_eq!(names, want, "each start its own folder, the one taken before skipped");
    assert!(runs.join("rpnet-9").is_dir());
    let _ = std::fs::remove_dir_all(runs.parent().unwrap());
}

/// Two trainers on one run folder: the second fails at once naming the first's process;
/// once the first is gone (killed), its lock is gone too.
#[test]
fn a_second_trainer_on_a_run_folder_fails_naming_the_first() {
    let dir = scratch("lock");
    let r = dir.join("run");
    let mut first = command().args([train_args(r.to_str().unwrap(), "100000"), vec!["--no-eval"]].concat()).stderr(Stdio::null()).spawn().unwrap();
    let started = std::time::Instant::now();
    while metrics_lines(&r) < 1 {
        assert!(first.try_wait().unwrap().is_none(), "the first trainer ended");
        assert!(started.elapsed().as_secs() < 120, "the first trainer logged no step");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    for args in [train_args(r.to_str().unwrap(), "4"), vec!["train", "--resume", r.to_str().unwrap(), "--quiet"]] {
        let (code, _, err) = run(&args);
        assert_eq!(code, 1, "{err}");
        assert!(err.contains(&format!("another process is training in this run folder (pid {}", first.id())), "{err}");
    }
    first.kill().unwrap();
    first.wait().unwrap();
    let (code, out, err) = run(&["train", "--resume", r.to_str().unwrap(), "--steps", "4", "--quiet", "--no-eval"]);
    assert_eq!(code, 0, "{out}{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn metrics_lines(run_dir: &Path) -> usize {
    std::fs::read_to_string(run_dir.join("metrics.jsonl")).map(|t| t.lines().count()).unwrap_or(0)
}

/// A run records its scene by absolute path and fingerprint: eval and resume work from
/// another folder; a moved scene is found again with --scene; a changed one is refused.
#[test]
fn a_run_finds_its_scene_from_anywhere_and_refuses_a_changed_one() {
    let dir = scratch("scenepath");
    let work = dir.join("work");
    copy_scene(scene(), &work.join("street"));
    let args = train_args_on("street", "run", "2"); // both relative to the working folder
    let out = command().args(&args).arg("--no-eval").current_dir(&work).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let run_dir = work.join("run");
    let config: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run_dir.join("config.json")).unwrap()).unwrap();
    let recorded = PathBuf::from(config["scene"].as_str().unwrap());
    assert!(recorded.is_absolute(), "{recorded:?}");
    assert_eq!(recorded, std::fs::canonicalize(work.join("street")).unwrap());

    // From another working folder, with a different scene at the same relative path there.
    // (an empty folder: were the relative path used, nothing would be read).
    let elsewhere = dir.join("elsewhere");
    std::fs::create_dir_all(elsewhere.join("street")).unwrap();
    let ck = run_dir.join("last.safetensors");
    let out = command().args(["eval", "--checkpoint", ck.to_str().unwrap(), "--quiet"]).current_dir(&elsewhere).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    // Moved: eval and resume say where to point; --scene finds it.
    let moved = dir.join("moved-street");
    std::fs::rename(work.join("street"), &moved).unwrap();
    let (code, _, err) = run(&["eval", "--checkpoint", ck.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("is not there") && err.contains("--scene"), "{err}");
    let (code, _, err) = run(&["train", "--resume", run_dir.to_str().unwrap(), "--steps", "3", "--quiet", "--no-eval"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("is not there") && err.contains("--scene"), "{err}");
    let (code, out, err) = run(&["train", "--resume", run_dir.to_str().unwrap(), "--scene", moved.to_str().unwrap(), "--steps", "3", "--quiet", "--no-eval"]);
    assert_eq!(code, 0, "{out}{err}");
    let (code, out, err) = run(&["eval", "--checkpoint", ck.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "the resumed run records where its scene is now: {out}{err}");

    // Changed: one pose in the pose file moved by a centimetre.
    let poses = moved.join("dataset_train.txt");
    let text = std::fs::read_to_string(&poses).unwrap();
    let line = text.lines().nth(3).unwrap().to_string();
    let mut fields: Vec<String> = line.split_whitespace().map(String::from).collect();
    fields[1] = format!("{:.6}", fields[1].parse::<f64>().unwrap() + 0.01);
    std::fs::write(&poses, text.replacen(&line, &fields.join(" "), 1)).unwrap();
    let (code, _, err) = run(&["eval", "--checkpoint", ck.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("not the scene") && err.contains("pose files differ"), "{err}");
    let (code, _, err) = run(&["train", "--resume", run_dir.to_str().unwrap(), "--steps", "4", "--quiet", "--no-eval"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("not the scene"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Pair lists are used all three or not at all, and only while they match the pose files.
#[test]
fn stale_or_partial_pair_lists_are_errors() {
    let dir = scratch("pairs");
    let street = dir.join("street");
    copy_scene(scene(), &street);
    let s = street.to_str().unwrap();
    let (code, out, err) = run(&["pairs", "--scene", s]);
    assert_eq!(code, 0, "{out}{err}");
    let r = dir.join("run");
    let with_scene = |steps| [train_args_on(s, r.to_str().unwrap(), steps), vec!["--no-eval"]].concat();
    let validation = street.join("pairs_validation.txt");
    let kept = std::fs::read(&validation).unwrap();
    std::fs::remove_file(&validation).unwrap();
    let (code, _, err) = run(&with_scene("2"));
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("pairs_validation.txt: missing beside pairs_train.txt, pairs_test.txt"), "{err}");
    std::fs::write(&validation, kept).unwrap();

    // A run is tied to the pairs it started on: lists written again with another seed make
    // its resume fail (it would train and test on other pairs), the old ones let it go on.
    let (code, _, err) = run(&with_scene("2"));
    assert_eq!(code, 0, "{err}");
    let lists: Vec<(PathBuf, Vec<u8>)> =
        ["pairs_train.txt", "pairs_validation.txt", "pairs_test.txt"].iter().map(|f| (street.join(f), std::fs::read(street.join(f)).unwrap())).collect();
    let (code, _, err) = run(&["pairs", "--scene", s, "--seed", "9", "--force"]);
    assert_eq!(code, 0, "{err}");
    let resume = ["train", "--resume", r.to_str().unwrap(), "--steps", "4", "--quiet", "--no-eval"];
    let (code, _, err) = run(&resume);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("started on other pairs than the scene gives now (pair lists pairs_train.txt"), "{err}");
    let checkpoint = r.join("last.safetensors");
    let eval = ["eval", "--checkpoint", checkpoint.to_str().unwrap(), "--quiet", "--out", dir.to_str().unwrap()];
    let (code, _, err) = run(&eval);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning: the scene's pairs (pair lists") && err.contains("its test split is judged as it is now"), "{err}");
    for (file, bytes) in &lists {
        std::fs::write(file, bytes).unwrap();
    }
    let (code, _, err) = run(&eval);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("warning"), "{err}");
    let (code, _, err) = run(&resume);
    assert_eq!(code, 0, "{err}");
    assert_eq!(metrics_steps(&r), [0, 1, 2, 3]);
    std::fs::remove_dir_all(&r).unwrap();

    // The poses change under the lists (a scene edited or rendered again by another tool).
    let poses = street.join("dataset_train.txt");
    let text = std::fs::read_to_string(&poses).unwrap();
    let edited: String = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i < 3 {
                return format!("{l}\n");
            }
            let mut f: Vec<String> = l.split_whitespace().map(String::from).collect();
            f[2] = format!("{:.6}", f[2].parse::<f64>().unwrap() + 0.5);
            format!("{}\n", f.join(" "))
        })
        .collect();
    std::fs::write(&poses, edited).unwrap();
    let (code, _, err) = run(&with_scene("2"));
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("its pose differs from dataset_train.txt") && err.contains("rpnet-gpu pairs --scene"), "{err}");
    assert!(!r.exists(), "the refused run made its folder");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The mean-image cache follows the frames (a replaced frame makes it stale), and a scene
/// whose cache cannot be written still trains, caching in the user's cache folder.
#[test]
fn the_mean_image_cache_follows_the_frames_and_falls_back_when_unwritable() {
    use rpnet_gpu::data::cambridge::Scene;
    use rpnet_gpu::data::preprocess::MeanImage;
    let dir = scratch("mean");
    let street = dir.join("street");
    copy_scene(scene(), &street);
    let s = Scene::open(&street).unwrap();
    let before = MeanImage::for_scene(&street, &s.train, 1, 64).unwrap();
    assert!(MeanImage::cache_path(&street, 64).exists());
    // Replace one training frame by a white one of the same size.
    let frame = street.join(&s.train[0].image);
    let img = image::open(&frame).unwrap().to_rgb8();
    std::thread::sleep(std::time::Duration::from_millis(20));
    image::RgbImage::from_pixel(img.width(), img.height(), image::Rgb([255, 255, 255])).save(&frame).unwrap();
    let after = MeanImage::for_scene(&street, &s.train, 1, 64).unwrap();
    assert_ne!(before.data, after.data, "the cached mean was reused after a frame changed");

    // The scene's cache place cannot be written (a folder squats its name, as a read-only
    // dataset would refuse the file): training still runs, and caches in RPNET_CACHE (not
    // XDG_CACHE_HOME here: Mesa keeps its shader cache there, and a cold one costs minutes).
    let short = 55; // the 48 input's short side
    let squat = MeanImage::cache_path(&street, short);
    let _ = std::fs::remove_file(&squat);
    std::fs::create_dir_all(squat.join("x")).unwrap();
    let cache_home = dir.join("cache");
    let r = dir.join("run");
    let a = train_args_on(street.to_str().unwrap(), r.to_str().unwrap(), "1");
    let out = command().args(&a).arg("--no-eval").env("RPNET_CACHE", &cache_home).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let cached: Vec<_> = std::fs::read_dir(&cache_home).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    assert!(cached.iter().any(|n| n.starts_with(&format!("mean_image_{short}_"))), "{cached:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Output into a pipe its reader closed ends the program quietly, without a panic.
#[test]
fn a_closed_output_pipe_is_not_a_panic() {
    let mut child = command().args(["params", "--variant", "rpnet"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    drop(child.stdout.take()); // the reader goes away before anything is written
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_ne!(out.status.code(), Some(101), "{err}");
}

/// Unmounts a tmpfs when dropped, also when the test fails.
struct Mounted(PathBuf);

impl Drop for Mounted {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// The disk fills up mid-run: the run stops with a clear error, the last checkpoint stays
/// intact, and once there is room again the run resumes. Needs a small tmpfs (root, or a
/// container allowed to mount); skipped with a message elsewhere.
#[test]
fn a_full_disk_stops_the_run_and_keeps_its_last_checkpoint() {
    let dir = scratch("full");
    std::fs::create_dir_all(&dir).unwrap();
    let mounted = Command::new("mount").args(["-t", "tmpfs", "-o", "size=16m", "tmpfs"]).arg(&dir).stderr(Stdio::null()).status();
    if !mounted.is_ok_and(|s| s.success()) {
        eprintln!("skipped: cannot mount a tmpfs here (needs root or CAP_SYS_ADMIN)");
        return;
    }
    let _guard = Mounted(dir.clone());
    let r = dir.join("run");
    let mut child = command()
        .args([train_args(r.to_str().unwrap(), "100000"), vec!["--no-eval", "--checkpoint-every", "1", "--validate-every", "0"]].concat())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !r.join("last.safetensors").exists() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        assert!(started.elapsed().as_secs() < 120, "no checkpoint written");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // Fill what is left of the disk.
    let filler = dir.join("filler");
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&filler).unwrap();
        let block = vec![0u8; 1 << 16];
        while f.write_all(&block).is_ok() {}
        let _ = f.sync_all();
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // The last checkpoint loads (the failed write left it as it was).
    let ck = rpnet_gpu::checkpoint::read_safetensors(&r.join("last.safetensors")).unwrap();
    let step: usize = ck.metadata["step"].parse().unwrap();
    std::fs::remove_file(&filler).unwrap();
    let (code, out, err) = run(&["train", "--resume", r.to_str().unwrap(), "--steps", &(step + 2).to_string(), "--quiet", "--no-eval"]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(metrics_steps(&r), (0..step as u64 + 2).collect::<Vec<_>>());
}
