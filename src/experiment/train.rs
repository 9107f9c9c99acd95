//! A training run in its folder: `config.json`, `metrics.jsonl` (one line per step: the
//! loss and its terms, the learning rate, pairs/s), `validation.jsonl`, `last.safetensors`
//! (every `checkpoint_every` steps and at the end) and `best.safetensors` (the best on
//! validation). Checkpoints are written atomically, so a run killed at any moment resumes
//! from its last checkpoint and, because batches and dropout depend only on the seed and
//! the step, goes on exactly as the uninterrupted run would have.

use super::config::{TestCheckpoint, TrainConfig};
use super::evaluate::evaluate;
use crate::metrics::{floor_summary, Summary};
use super::progress::Progress;
use crate::checkpoint::{self, Metadata};
use crate::data::loader::{CropView, Loader, LoaderConfig};
use crate::data::pairs::PairRecord;
use crate::data::scene_pairs::ScenePairs;
use crate::data::preprocess::MeanImage;
use crate::error::{input_err, Error, Result};
use crate::geometry::{wxyz, Pose};
use crate::gpu::Gpu;
use crate::nn::googlenet::{self, ModelConfig, Targets};
use crate::nn::average::WeightAverage;
use crate::nn::model::Model;
use crate::nn::optim::Optimizer;
use crate::nn::replicas::{Replica, Replicas};
use crate::tensor::Tensor;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The files of a run folder.
#[derive(Debug, Clone)]
pub struct RunDir(pub PathBuf);

impl RunDir {
    /// The config of the run to resume in this folder, or what is wrong with the folder.
    pub fn config_to_resume(&self) -> Result<TrainConfig> {
        if self.0.is_file() {
            let folder = self.0.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
            return Err(input_err(&self.0, None, format!("is a file: --resume takes the run folder ({} holds this one)", folder.display())));
        }
        if !self.0.exists() {
            return Err(input_err(&self.0, None, "no such run folder to resume"));
        }
        if !self.config().exists() {
            return Err(input_err(&self.0, None, "holds no run to resume (no config.json)"));
        }
        TrainConfig::load(&self.config())
    }

    pub fn config(&self) -> PathBuf {
        self.0.join("config.json")
    }
    pub fn metrics(&self) -> PathBuf {
        self.0.join("metrics.jsonl")
    }
    pub fn validation(&self) -> PathBuf {
        self.0.join("validation.jsonl")
    }
    pub fn last(&self) -> PathBuf {
        self.0.join("last.safetensors")
    }
    pub fn best(&self) -> PathBuf {
        self.0.join("best.safetensors")
    }
    /// The running mean of the weights (`TrainConfig::average`): parameters only, the
    /// snapshot count in its metadata (`averaged_snapshots`).
    pub fn average(&self) -> PathBuf {
        self.0.join("average.safetensors")
    }
    /// The progress log: a line every tenth of the run, validations, the stop.
    pub fn log(&self) -> PathBuf {
        self.0.join("train.log")
    }
    /// The checkpoint to evaluate: the last, or the best on validation when asked and there is one.
    pub fn final_checkpoint(&self, which: TestCheckpoint) -> PathBuf {
        match which {
            TestCheckpoint::Best if self.best().exists() => self.best(),
            TestCheckpoint::Average if self.average().exists() => self.average(),
            TestCheckpoint::Auto => self.kept_weights().0,
            _ => self.last(),
        }
    }

    /// `TestCheckpoint::Auto`'s choice, read from the run's validations: the last weights,
    /// unless the last validation score lies more than `OVERFIT_MARGIN` above the best
    /// (and best.safetensors holds that best), and why, in words.
    pub fn kept_weights(&self) -> (PathBuf, String) {
        let scores: Vec<(u64, f64)> = std::fs::read_to_string(self.validation())
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter_map(|v| Some((v["steps"].as_u64()?, v["score"].as_f64()?)))
            .collect();
        let (Some(&(last_step, last)), Some(&(best_step, best))) = (scores.last(), scores.iter().min_by(|a, b| a.1.total_cmp(&b.1))) else {
            return (self.last(), "the last weights (no validation to judge by)".into());
        };
        if last > best * (1.0 + super::config::OVERFIT_MARGIN) && self.best().exists() {
            let why = format!(
                "the best weights, step {best_step}: the last validation (step {last_step}, score {last:.3}) lies {:.0} % above the best ({best:.3}), over the {:.0} % margin",
                (last / best - 1.0) * 100.0,
                super::config::OVERFIT_MARGIN * 100.0
            );
            return (self.best(), why);
        }
        let why = if best_step == last_step {
            format!("the last weights, step {last_step}: the best validation score ({last:.3})")
        } else {
            format!(
                "the last weights, step {last_step}: its validation score {last:.3} is within {:.0} % of the best ({best:.3} at step {best_step})",
                super::config::OVERFIT_MARGIN * 100.0
            )
        };
        (self.last(), why)
    }
}


/// The focal length of every frame of some pairs, for labelling crops with the camera that
/// looks through them (`TrainConfig::crop_rotation`) and for turning such a model's
/// predictions back to the frames' cameras (`evaluate`).
pub struct CropFocals(std::collections::HashMap<String, f64>);

impl CropFocals {
    /// From the scene's reconstruction.nvm; every frame of `pairs` must be in it.
    pub fn read(scene: &Path, pairs: &[PairRecord]) -> Result<CropFocals> {
        let nvm = scene.join("reconstruction.nvm");
        let all = crate::data::cambridge::read_nvm_focals(&nvm)
            .map_err(|e| Error::Training(format!("crop rotation (--crop-rotation, on in the quick config on a CPU) needs each frame's focal length: {e}")))?;
        let mut focals = std::collections::HashMap::new();
        for image in pairs.iter().flat_map(|p| [&p.image_a, &p.image_b]) {
            if !focals.contains_key(image) {
                focals.insert(image.clone(), crate::data::cambridge::focal_of(&all, &nvm, image)?);
            }
        }
        Ok(CropFocals(focals))
    }

    /// `image`'s focal length in the pixels of `crop`'s resized frame.
    fn focal_in(&self, image: &str, crop: &CropView) -> Result<f64> {
        let focal = self.0.get(image).ok_or_else(|| Error::Training(format!("no focal length read for {image}")))?;
        Ok(focal * crop.scale)
    }

    /// The turn from `image`'s camera to the one that looks through `crop` of it.
    pub fn turn(&self, image: &str, crop: &CropView) -> Result<glam::DQuat> {
        Ok(crate::geometry::crop_turn(crop.dx, crop.dy, self.focal_in(image, crop)?))
    }

    /// The batch's pairs with each pose turned to look through its image's crop (`crops`:
    /// the first images' then the second ones', as the loader lists them).
    pub fn turned(&self, pairs: &[PairRecord], crops: &[CropView]) -> Result<Vec<PairRecord>> {
        let b = pairs.len();
        let turn = |pose: &Pose, image: &str, c: &CropView| Ok::<_, Error>(pose.looking_through_crop(c.dx, c.dy, self.focal_in(image, c)?));
        pairs
            .iter()
            .enumerate()
            .map(|(i, p)| Ok(PairRecord { pose_a: turn(&p.pose_a, &p.image_a, &crops[i])?, pose_b: turn(&p.pose_b, &p.image_b, &crops[b + i])?, ..p.clone() }))
            .collect()
    }
}

/// The loss targets of a batch: absolute poses of the first images then the second ones, and
/// the relative poses. Quaternions are put on the w >= 0 hemisphere (q and -q are the same
/// rotation; the loss compares components).
pub fn targets(gpu: &Gpu, pairs: &[PairRecord], position_unit_m: f64) -> Result<Targets<Tensor>> {
    let hemi = |q: glam::DQuat| -> [f32; 4] { wxyz(crate::geometry::w_positive(q)).map(|x| x as f32) };
    // Positions in the network's unit; the metre leaves the values exactly as they were.
    let unit = |v: f64| if position_unit_m == 1.0 { v as f32 } else { (v / position_unit_m) as f32 };
    let (mut abs_c, mut abs_q, mut rel_t, mut rel_q) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for pose in pairs.iter().map(|p| &p.pose_a).chain(pairs.iter().map(|p| &p.pose_b)) {
        abs_c.extend(pose.centre.to_array().map(unit));
        abs_q.extend(hemi(pose.rotation));
    }
    for p in pairs {
        let (t, q) = p.relative();
        rel_t.extend(t.to_array().map(unit));
        rel_q.extend(hemi(q));
    }
    let (n, b) = (2 * pairs.len(), pairs.len());
    Ok(Targets {
        abs_c: Tensor::from_slice(gpu, &[n, 3], &abs_c)?,
        abs_q: Tensor::from_slice(gpu, &[n, 4], &abs_q)?,
        rel_t: Tensor::from_slice(gpu, &[b, 3], &rel_t)?,
        rel_q: Tensor::from_slice(gpu, &[b, 4], &rel_q)?,
    })
}

/// Fails, with the numbers, when a batch's largest tensor exceeds what the device binds,
/// and names the largest batch that fits.
pub fn check_batch_fits(gpu: &Gpu, model: &ModelConfig, batch: usize) -> Result<()> {
    let limit = gpu.max_binding_bytes();
    let (per_pair, layer) = googlenet::largest_activation(model, 1)?;
    let per_pair_bytes = per_pair as u64 * 4;
    let needed = per_pair_bytes * batch as u64;
    if needed <= limit {
        return Ok(());
    }
    let fits = limit / per_pair_bytes;
    Err(Error::Training(format!(
        "a batch of {batch} pairs needs a {:.1} MiB tensor at {layer} ({:.2} MiB per pair) but {} binds at most {:.1} MiB \
         (max_storage_buffer_binding_size); the largest batch that fits is {fits} pairs (--batch {fits})",
        needed as f64 / 1048576.0,
        per_pair_bytes as f64 / 1048576.0,
        gpu.adapter().name,
        limit as f64 / 1048576.0
    )))
}

/// How a run ended.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// Steps completed in total (a resumed run counts the earlier ones).
    pub steps: u64,
    /// The step this invocation started from (0 unless resumed).
    pub resumed_from: u64,
    pub seconds: f64,
    /// This invocation's first step: on a new machine most of it is the kernels' compile.
    pub first_step_seconds: Option<f64>,
    pub pairs_per_second: f64,
    pub final_loss: f32,
    /// The best validation score and the step it was reached at.
    pub best: Option<(f64, u64)>,
}

/// The validation score a run keeps its best checkpoint by: each median error over the
/// no-image floor's, summed (unitless; 2 is the floor, 0 is perfect).
pub fn validation_score(s: &Summary, floor: &Summary) -> f64 {
    s.median_translation_m / floor.median_translation_m.max(1e-9) + s.median_rotation_deg / floor.median_rotation_deg.max(1e-9)
}

fn append_line(path: &Path, value: &serde_json::Value) -> Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| input_err(path, None, format!("cannot open for appending: {e}")))?;
    writeln!(f, "{value}").map_err(|e| input_err(path, None, format!("cannot write: {e}")))
}

/// Keeps the lines of a JSON-lines log whose "step" is below `step` (the steps a resumed
/// run will redo are dropped, so the log reads as one uninterrupted run).
fn truncate_log(path: &Path, step: u64) -> Result<()> {
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(()) };
    let kept: String = text
        .lines()
        .filter(|l| serde_json::from_str::<serde_json::Value>(l).ok().and_then(|v| v["step"].as_u64()).is_some_and(|s| s < step))
        .map(|l| format!("{l}\n"))
        .collect();
    crate::fsutil::write_atomic(path, kept.as_bytes())
}

/// The training mean image as a checkpoint input tensor [H, W, 3], so a checkpoint alone can
/// preprocess new images exactly as in training.
pub fn mean_tensor(mean: &MeanImage) -> Vec<checkpoint::HostTensor> {
    vec![("mean_image".into(), vec![mean.height as usize, mean.width as usize, 3], mean.data.clone())]
}

/// The mean image stored in a checkpoint.
pub fn mean_from_checkpoint(loaded: &checkpoint::Loaded, path: &Path) -> Result<MeanImage> {
    let (shape, data) = loaded.inputs.get("mean_image").ok_or_else(|| input_err(path, None, "the checkpoint holds no mean image (input/mean_image)"))?;
    if shape.len() != 3 || shape[2] != 3 {
        return Err(input_err(path, None, format!("input/mean_image is {shape:?}, expected [H, W, 3]")));
    }
    Ok(MeanImage { width: shape[1] as u32, height: shape[0] as u32, images: 0, data: data.clone() })
}

/// The short side a checkpoint's network was trained with (the paper's 256 when the
/// checkpoint does not say).
pub fn short_side_from_checkpoint(loaded: &checkpoint::Loaded) -> u32 {
    loaded.metadata.get("short_side").and_then(|s| s.parse().ok()).unwrap_or(crate::data::preprocess::SHORT_SIDE)
}

fn checkpoint_metadata(cfg: &TrainConfig, best: Option<(f64, u64)>) -> Metadata {
    let mut m = Metadata::new();
    m.insert("short_side".into(), cfg.short_side.to_string());
    m.insert("scene".into(), cfg.scene.display().to_string());
    if let Some(fp) = &cfg.scene_fingerprint {
        m.insert("scene_fingerprint".into(), fp.clone());
    }
    m.insert("pair_seed".into(), cfg.pair_seed.to_string());
    if let Some(fp) = &cfg.pairs_fingerprint {
        m.insert("pairs_fingerprint".into(), fp.clone());
    }
    if cfg.crop_rotation {
        // Its predictions are between crop-turned cameras: eval turns them back.
        m.insert("crop_rotation".into(), "true".into());
    }
    if let Some((score, step)) = best {
        m.insert("best_score".into(), score.to_string());
        m.insert("best_step".into(), step.to_string());
    }
    m
}

pub struct TrainOptions {
    /// Continue the run in the folder from its last checkpoint.
    pub resume: bool,
    /// No progress output (tests).
    pub quiet: bool,
    /// Devices the batch is spread over (data-parallel replicas on the adapter; 1: none).
    pub replicas: usize,
    /// Where a resumed run's scene is now, when it moved (checked against the fingerprint
    /// the run recorded).
    pub scene: Option<PathBuf>,
    /// The command line, recorded in config.json's history.
    pub command: Vec<String>,
}

/// The lock a training command holds on its run folder: a second writer fails at once,
/// naming the holder. The OS drops it when the process ends, however it ends, so a killed
/// run never leaves a lock behind.
pub struct RunLock {
    _file: std::fs::File,
}

impl RunDir {
    /// A new run folder `runs/<stem>-<n>` with the first n not taken, created here so that
    /// training starts begun together (seeds side by side) each get their own: a name is
    /// taken by creating its folder, which only one process can do.
    pub fn claim_new(runs: &Path, stem: &str) -> Result<RunDir> {
        std::fs::create_dir_all(runs).map_err(|e| input_err(runs, None, format!("cannot create the runs folder: {e}")))?;
        for n in 1.. {
            let dir = runs.join(format!("{stem}-{n}"));
            match std::fs::create_dir(&dir) {
                Ok(()) => return Ok(RunDir(dir)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(input_err(&dir, None, format!("cannot create the run folder: {e}"))),
            }
        }
        unreachable!("an unused name")
    }

    /// Removes a folder `claim_new` made for a start that failed before writing anything
    /// (it holds the lock file at most), and the runs folder if that leaves it empty: a
    /// failed start leaves no run behind.
    pub fn remove_if_unused(&self) {
        let Ok(entries) = std::fs::read_dir(&self.0) else { return };
        if entries.flatten().all(|e| e.path() == self.lock_path()) {
            let _ = std::fs::remove_file(self.lock_path());
            let _ = std::fs::remove_dir(&self.0);
            if let Some(runs) = self.0.parent().filter(|p| !p.as_os_str().is_empty()) {
                let _ = std::fs::remove_dir(runs);
            }
        }
    }

    pub fn lock_path(&self) -> PathBuf {
        self.0.join("train.lock")
    }

    /// Takes the run folder's lock (creating the folder).
    pub fn lock(&self) -> Result<RunLock> {
        std::fs::create_dir_all(&self.0).map_err(|e| input_err(&self.0, None, format!("cannot create the run folder: {e}")))?;
        let path = self.lock_path();
        let mut file = crate::fsutil::open_lock_file(&path).map_err(|e| input_err(&path, None, format!("cannot open the run's lock file: {e}")))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                let holder = holder.trim();
                return Err(input_err(
                    &self.0,
                    None,
                    format!("another process is training in this run folder ({}); wait for it or choose another --run", if holder.is_empty() { "holder unknown" } else { holder }),
                ));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(input_err(&path, None, format!("cannot lock the run folder: {e}"))),
        }
        use std::io::{Seek, Write};
        let host = std::env::var("HOSTNAME").unwrap_or_default();
        let me = format!("pid {}{}", std::process::id(), if host.is_empty() { String::new() } else { format!(" on {host}") });
        // Who holds it, for the message above; the lock itself is the flock, not this text.
        let _ = file.set_len(0).and_then(|_| file.rewind()).and_then(|_| file.write_all(me.as_bytes()));
        Ok(RunLock { _file: file })
    }
}

/// Starts (or resumes) the run in `run`. A new run writes `cfg` as its config; a resumed
/// run reads its own and takes only `cfg.steps` from the caller (to train longer).
pub fn train(gpu: &Gpu, run: &RunDir, cfg: &TrainConfig, opts: &TrainOptions) -> Result<TrainOutcome> {
    // Where the folder exists someone may be training in it: find out before anything else.
    let early_lock = if run.0.is_dir() { Some(run.lock()?) } else { None };
    let fresh = !opts.resume || !run.last().exists();
    let cfg = if opts.resume {
        let mut saved = run.config_to_resume()?;
        saved.steps = cfg.steps;
        if let Some(scene) = &opts.scene {
            saved.scene = scene.clone();
        }
        if let Some(fp) = &saved.scene_fingerprint {
            crate::data::fingerprint::check_scene(&saved.scene, fp, &format!("the run {}", run.0.display()))?;
        }
        saved.scene = canonical(&saved.scene)?;
        saved
    } else {
        cfg.check().map_err(Error::Training)?;
        // A run is tied to its scene by the absolute path and the pose files' fingerprint,
        // so eval and --resume work from any folder and notice a different scene.
        TrainConfig { scene: canonical(&cfg.scene)?, scene_fingerprint: Some(crate::data::fingerprint::scene(&cfg.scene)?), ..cfg.clone() }
    };
    if !opts.resume && run.config().exists() && run.last().exists() {
        return Err(input_err(&run.0, None, "already holds a run (config.json); resume it with --resume or choose another --run"));
    }
    // Everything that can refuse the run does so before the run folder is written.
    check_batch_fits(gpu, &cfg.model, cfg.batch)?;
    let pairs = ScenePairs::load(&cfg.scene, cfg.pair_seed)?;
    // A run is tied to its pairs as to its scene (a start that failed takes today's).
    let cfg = match &cfg.pairs_fingerprint {
        _ if fresh => TrainConfig { pairs_fingerprint: Some(pairs.fingerprint()), ..cfg },
        Some(fp) if *fp != pairs.fingerprint() => {
            return Err(Error::Training(format!(
                "the run {} started on other pairs than the scene gives now ({}): its pair lists were written again or removed; put back the lists it started with, or start a new run",
                run.0.display(),
                pairs.source
            )))
        }
        // Older runs recorded none.
        _ => cfg,
    };
    if pairs.train.len() < cfg.batch {
        return Err(Error::Training(format!(
            "{} training pairs do not fill one batch of {}: give --batch {} or fewer, or a scene with more frames",
            pairs.train.len(),
            cfg.batch,
            pairs.train.len()
        )));
    }
    let mean = MeanImage::for_scene(&cfg.scene, &pairs.scene.train, LoaderConfig::default().workers, cfg.short_side)?;
    let _lock = match early_lock {
        Some(lock) => lock,
        None => run.lock()?,
    };
    remove_torn_writes(&run.0);
    let mut cfg = cfg;
    // A folder with a config but no checkpoint is a start that failed (a bad frame found by
    // the loader, a kill in the first steps): it holds nothing to keep, so it is started
    // again rather than blocking a retry with the same --run.
    let (model, opt, mut best, mut average) = if !fresh {
        let loaded = checkpoint::load(&run.last(), gpu)?;
        if loaded.model.config != cfg.model {
            return Err(input_err(&run.last(), None, "the checkpoint's model differs from the run's config.json"));
        }
        let best = loaded.metadata.get("best_score").zip(loaded.metadata.get("best_step")).and_then(|(s, t)| Some((s.parse().ok()?, t.parse().ok()?)));
        (loaded.model, loaded.optimizer, best, loaded.average.unwrap_or_default())
    } else {
        let (model, opt) = fresh_model(gpu, &cfg)?;
        (model, opt, None, WeightAverage::default())
    };
    let start = opt.step;
    // A fresh start's history begins again (a stub's is dropped); a resume adds its line.
    if fresh {
        cfg.history.clear();
    }
    let a = gpu.adapter();
    cfg.history.push(crate::experiment::config::Invocation::now(opts.command.clone(), format!("{} ({}, {})", a.name, a.backend, a.device_type), start));
    cfg.save(&run.config())?;
    // Ctrl-C from here to the end of this start's first step ends the process (nothing to
    // keep), from then on it stops between steps with a checkpoint (crate::interrupt).
    let mut training_loop = crate::interrupt::TrainingLoop::start();
    let mut replicas = Replicas::new(Replica { gpu: gpu.clone(), model, opt }, opts.replicas.max(1))?;
    truncate_log(&run.metrics(), start)?;
    truncate_log(&run.validation(), start)?;
    let validation: Vec<PairRecord> = match cfg.validation_pairs {
        0 => pairs.validation.clone(),
        n => pairs.validation.iter().step_by((pairs.validation.len() / n).max(1)).take(n).cloned().collect(),
    };
    let floor = (!validation.is_empty()).then(|| floor_summary(validation.iter().map(|p| p.relative())));
    let loader_cfg = LoaderConfig {
        batch_pairs: cfg.batch,
        crop: cfg.model.input as u32,
        short_side: cfg.short_side,
        train: true,
        random_crops: cfg.random_crops,
        mirror: cfg.mirror,
        seed: cfg.seed,
        epochs: None,
        drop_last: true,
        start_batch: start as usize,
        ..LoaderConfig::default()
    };
    let mut progress = Progress::new("train", start, cfg.steps, opts.quiet).log_to(&run.log())?;
    if start > 0 {
        progress.println(&format!("resuming {} at step {start}", run.0.display()));
    }
    progress.println(&format!("{} training, {} validation and {} test pairs: {}", pairs.train.len(), pairs.validation.len(), pairs.test.len(), pairs.source));
    if validation.is_empty() && cfg.validate_every > 0 {
        let which = match cfg.test_checkpoint {
            TestCheckpoint::Best => "the test takes the last checkpoint, not the best on validation",
            _ => "the test is not affected (it takes the last checkpoint)",
        };
        // A warning, not progress: said even when quiet.
        let warning = format!("warning: no validation: the scene's validation hold-out holds no pair under the pair rule (`pairs --scene` lists the splits); {which}");
        progress.log_only(&warning);
        eprintln!("{warning}");
    }
    if start < cfg.steps && a.device_type == "Cpu" {
        // Else the first step's silence looks like a hang: lavapipe compiles each kernel
        // when it first runs (docs/BENCHMARKS.md, "Compiling the kernels").
        progress.println("the first step compiles the kernels: a minute or two with an empty shader cache (a new machine), seconds after");
    }
    // What every checkpoint stores beside the parameters, built once.
    let inputs = mean_tensor(&mean);
    let crop_focals = cfg.crop_rotation.then(|| CropFocals::read(&cfg.scene, &pairs.train)).transpose()?;
    let validation_focals = cfg.crop_rotation.then(|| CropFocals::read(&cfg.scene, &validation)).transpose()?;
    let mut loader = Loader::start(cfg.scene.clone(), pairs.train.clone(), mean.clone(), loader_cfg)?;
    let started = Instant::now();
    let mut recent = std::collections::VecDeque::new();
    let mut last_loss = f32::NAN;
    let mut last_saved = start;
    let mut first_step_seconds = None;
    let stopped = |step: u64, steps: u64, progress: &mut Progress| {
        progress.finish();
        let stop = Error::Interrupted { run: run.0.clone(), step, steps };
        progress.log_only(&stop.to_string());
        stop
    };
    if let Some(length) = &cfg.length {
        progress.println(&length.describe(cfg.steps, cfg.batch));
    }
    let mut timed_from = None;
    // `cfg.steps` can shrink during the run (`check_budget`).
    for step in start.. {
        if step >= cfg.steps {
            break;
        }
        let t0 = Instant::now();
        let batch = loader.next().ok_or_else(|| Error::Training("the loader stopped early".into()))??;
        let lr = replicas.primary().opt.learning_rate();
        let turned = crop_focals.as_ref().map(|focals| focals.turned(&batch.pairs, &batch.crops)).transpose()?;
        let labelled = turned.as_deref().unwrap_or(&batch.pairs);
        let losses = replicas.train_step(cfg.batch, step as u32, |gpu, range| {
            let images = share_images(&batch.images, cfg.batch, range.clone());
            let side = cfg.model.input;
            Ok((Tensor::from_slice(gpu, &[2 * range.len(), 3, side, side], &images)?, targets(gpu, &labelled[range], cfg.model.position_unit_m)?))
        });
        let losses = losses.map_err(|e| match e {
            Error::TooLarge { .. } => Error::Training(format!("{e}; try a smaller --batch")),
            e => e,
        })?;
        training_loop.first_step_done();
        // Every checkpoint written is verified finite (checkpoint::save refuses others), so
        // the one named here is one a resume or an eval can use.
        let diverged = |what: String, progress: &mut Progress| {
            progress.finish();
            let kept = if last_saved > 0 { format!("{} (step {last_saved})", run.last().display()) } else { "none (no checkpoint was written yet)".into() };
            let msg = format!("{what} at step {step}; the run stopped; the last good checkpoint is {kept}");
            progress.log_only(&msg);
            Error::Training(msg)
        };
        if let Some((term, v)) = losses.terms.iter().cloned().chain(std::iter::once(("total".to_string(), losses.total))).find(|(_, v)| !v.is_finite()) {
            return Err(diverged(format!("the loss term {term} is {v}"), &mut progress));
        }
        last_loss = losses.total;
        let dt = t0.elapsed().as_secs_f64();
        first_step_seconds.get_or_insert(dt);
        recent.push_back(dt);
        if recent.len() > 20 {
            recent.pop_front();
        }
        let pairs_per_s = cfg.batch as f64 * recent.len() as f64 / recent.iter().sum::<f64>();
        let terms: serde_json::Map<String, serde_json::Value> = losses.terms.iter().map(|(n, v)| (n.clone(), serde_json::json!(v))).collect();
        append_line(&run.metrics(), &serde_json::json!({ "step": step, "loss": losses.total, "terms": terms, "lr": lr, "pairs_per_s": pairs_per_s, "seconds": dt }))?;
        let done = step + 1;
        if done == start + 1 {
            timed_from = Some(Instant::now());
        }
        if let Some(t) = timed_from.filter(|_| done == start + 1 + super::config::BUDGET_TIMED_STEPS) {
            if let Some(cut) = check_budget(&mut cfg, done, t.elapsed().as_secs_f64(), started.elapsed().as_secs_f64()) {
                replicas.set_schedule(cfg.optimizer.schedule);
                progress.set_total(cfg.steps);
                progress.println(&cut);
                cfg.save(&run.config())?;
            }
        }
        progress.update(done, &format!("loss {:.3}  {pairs_per_s:.1} pairs/s", losses.total));
        if cfg.average.is_some_and(|a| a.takes(done)) {
            let snapshot = replicas.primary().model.params.iter().map(Tensor::to_vec).collect::<Result<Vec<_>>>()?;
            average.add(&snapshot)?;
        }

        if cfg.validate_every > 0 && done % cfg.validate_every == 0 || done == cfg.steps {
            if let Some(floor) = &floor {
                let errors = evaluate(&replicas.primary().model, &cfg.scene, &validation, &mean, cfg.short_side, 1, validation_focals.as_ref(), |_, _| {})?;
                let s = Summary::of("validation", &errors);
                let score = validation_score(&s, floor);
                let improved = best.is_none_or(|(b, _)| score < b);
                append_line(&run.validation(), &serde_json::json!({ "step": done - 1, "steps": done, "score": score, "summary": s }))?;
                progress.println(&format!(
                    "validation at step {done}: T {:.2} m, R {:.2} deg (floors {:.2} m, {:.2} deg), score {score:.3}{}",
                    s.median_translation_m,
                    s.median_rotation_deg,
                    floor.median_translation_m,
                    floor.median_rotation_deg,
                    if improved { " (best so far)" } else { "" }
                ));
                if improved {
                    best = Some((score, done));
                    checkpoint::save_with_inputs(&run.best(), &replicas.primary().model, &replicas.primary().opt, &checkpoint_metadata(&cfg, best), &inputs)
                        .map_err(|e| match e {
                            Error::NonFinite(what) => diverged(format!("the parameters became non-finite ({what})"), &mut progress),
                            e => e,
                        })?;
                }
            }
        }
        // Ctrl-C (crate::interrupt): a checkpoint at this step, then the stop.
        let stop = crate::interrupt::requested();
        if stop || done % cfg.checkpoint_every.max(1) == 0 || done == cfg.steps {
            let primary = replicas.primary();
            checkpoint::save_run_state(&run.last(), &primary.model, &primary.opt, &checkpoint_metadata(&cfg, best), &inputs, Some(&average))
                .and_then(|()| save_average(run, &cfg, &primary.model, &average, done, &inputs))
                .map_err(|e| match e {
                    Error::NonFinite(what) => diverged(format!("the parameters became non-finite ({what})"), &mut progress),
                    e => e,
                })?;
            last_saved = done;
        }
        if stop {
            return Err(stopped(done, cfg.steps, &mut progress));
        }
    }
    drop(training_loop);
    // A signal between the last step's check and the end of the section: still a stop
    // (the last step's checkpoint is written).
    if crate::interrupt::requested() {
        return Err(stopped(cfg.steps, cfg.steps, &mut progress));
    }
    progress.finish();
    // What the test will take, in the log, on the terminal and in config.json.
    let kept = match cfg.test_checkpoint {
        TestCheckpoint::Auto => run.kept_weights().1,
        TestCheckpoint::Best => match best {
            Some((score, step)) if run.best().exists() => format!("the best weights, step {step} (validation score {score:.3}; --test-checkpoint best)"),
            _ => "the last weights (no validation; --test-checkpoint best)".into(),
        },
        TestCheckpoint::Last => format!("the last weights, step {} (--test-checkpoint last)", cfg.steps),
        TestCheckpoint::Average if run.average().exists() => "the weight average (--test-checkpoint average)".into(),
        TestCheckpoint::Average => "the last weights (no average was taken; --test-checkpoint average)".into(),
    };
    progress.println(&format!("kept for the test: {kept}"));
    cfg.kept_weights = Some(kept);
    cfg.save(&run.config())?;
    write_curves(run)?;
    let seconds = started.elapsed().as_secs_f64();
    let trained = cfg.steps.saturating_sub(start);
    Ok(TrainOutcome {
        steps: cfg.steps.max(start),
        resumed_from: start,
        seconds,
        first_step_seconds,
        pairs_per_second: if seconds > 0.0 { (trained as usize * cfg.batch) as f64 / seconds } else { 0.0 },
        final_loss: last_loss,
        best,
    })
}

/// Once `timed` seconds of the `BUDGET_TIMED_STEPS` steps after the first (the compile)
/// have measured the speed, a run with a time budget (`RunLength::budget_s`) that would
/// overrun it is cut to the steps that fit (never below its `min_steps`), its schedule
/// keeping its share. Records the check in the config; returns the line saying what it
/// decided when it cut the run.
fn check_budget(cfg: &mut TrainConfig, done: u64, timed: f64, elapsed: f64) -> Option<String> {
    let length = cfg.length.as_mut()?;
    let budget = length.budget_s?;
    if length.budget_checked.is_some() {
        return None;
    }
    // Validations and checkpoints add a few percent to the steps' own time.
    let per_step = timed / super::config::BUDGET_TIMED_STEPS as f64 * 1.05;
    let projected = elapsed + per_step * cfg.steps.saturating_sub(done) as f64;
    let speed = cfg.batch as f64 / per_step;
    if projected <= budget {
        length.budget_checked = Some(format!("at step {done}, {speed:.0} pairs/s: {:.0} min, within the budget", projected / 60.0));
        return None;
    }
    let fit = done + ((budget - elapsed).max(0.0) / per_step) as u64;
    let steps = fit.max(length.min_steps).min(cfg.steps);
    length.budget_checked = Some(format!(
        "at step {done}, {speed:.0} pairs/s: {} steps would take {:.0} min, over the {:.0} min budget: cut to {steps}",
        cfg.steps,
        projected / 60.0,
        budget / 60.0
    ));
    if steps == cfg.steps {
        return None;
    }
    let line = format!("{} ({:.1} passes)", length.budget_checked.clone().unwrap_or_default(), length.passes_of(steps, cfg.batch));
    cfg.set_steps(steps);
    Some(line)
}

/// The images of the pairs in `range` out of a batch of `pairs` pairs laid out as every
/// pair's first image, then every pair's second one (the layout a replica's share keeps).
fn share_images(images: &[f32], pairs: usize, range: std::ops::Range<usize>) -> Vec<f32> {
    let per_image = images.len() / (2 * pairs);
    let part = |first: usize| &images[(first + range.start) * per_image..(first + range.end) * per_image];
    [part(0), part(pairs)].concat()
}

/// The run's curves as PNG and CSV: the training loss (averaged over windows of steps, so
/// a long run stays readable) and the validation medians.
pub fn write_curves(run: &RunDir) -> Result<Vec<PathBuf>> {
    use super::plot::{LinePlot, Series};
    let read = |path: PathBuf| -> Vec<serde_json::Value> {
        std::fs::read_to_string(path).unwrap_or_default().lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
    };
    let mut written = Vec::new();
    let steps: Vec<(f64, f64)> = read(run.metrics()).iter().filter_map(|v| Some((v["step"].as_f64()?, v["loss"].as_f64()?))).collect();
    if !steps.is_empty() {
        let window = steps.len().div_ceil(200);
        let points: Vec<(f64, f64)> = steps.chunks(window).map(|c| (c[c.len() - 1].0 + 1.0, c.iter().map(|p| p.1).sum::<f64>() / c.len() as f64)).collect();
        let top = points.iter().map(|p| p.1).fold(0.0f64, f64::max).max(1e-9) * 1.05;
        let last = points.last().map_or(1.0, |p| p.0);
        let plot = LinePlot {
            title: format!("training loss (mean of {window} step{})", if window > 1 { "s" } else { "" }),
            x_label: "step".into(),
            y_label: "loss".into(),
            x_range: (0.0, last.max(1.0)),
            y_range: (0.0, top),
            series: vec![Series { label: "training loss".into(), points: points.clone(), past_axis: None, dots: false }],
        };
        let png = run.0.join("curve_loss.png");
        plot.save(&png)?;
        let csv: String = std::iter::once("step,loss\n".to_string()).chain(points.iter().map(|(x, y)| format!("{x},{y}\n"))).collect();
        crate::fsutil::write_atomic(&run.0.join("curve_loss.csv"), csv.as_bytes())?;
        written.push(png);
    }
    let validation: Vec<(f64, f64, f64)> = read(run.validation())
        .iter()
        .filter_map(|v| Some((v["steps"].as_f64()?, v["summary"]["median_translation_m"].as_f64()?, v["summary"]["median_rotation_deg"].as_f64()?)))
        .collect();
    if !validation.is_empty() {
        let last = validation.last().map_or(1.0, |v| v.0);
        let top = validation.iter().map(|v| v.1.max(v.2)).fold(0.0f64, f64::max).max(1e-9) * 1.05;
        let plot = LinePlot {
            title: "validation medians".into(),
            x_label: "step".into(),
            y_label: "T (m), R (deg)".into(),
            x_range: (0.0, last.max(1.0)),
            y_range: (0.0, top),
            series: vec![
                Series { label: "translation (m)".into(), points: validation.iter().map(|v| (v.0, v.1)).collect(), past_axis: None, dots: false },
                Series { label: "rotation (deg)".into(), points: validation.iter().map(|v| (v.0, v.2)).collect(), past_axis: None, dots: false },
            ],
        };
        let png = run.0.join("curve_validation.png");
        plot.save(&png)?;
        let csv: String = std::iter::once("step,translation_m,rotation_deg\n".to_string()).chain(validation.iter().map(|(x, t, r)| format!("{x},{t},{r}\n"))).collect();
        crate::fsutil::write_atomic(&run.0.join("curve_validation.csv"), csv.as_bytes())?;
        written.push(png);
    }
    Ok(written)
}

/// The weight average as a checkpoint of its own (`RunDir::average`), for `eval` and
/// `predict`: the mean as the parameters, no optimiser state. The run's state, average
/// included, lives in last.safetensors; this file is rewritten from it at every checkpoint.
fn save_average(run: &RunDir, cfg: &TrainConfig, model: &Model, average: &WeightAverage, step: u64, inputs: &[checkpoint::HostTensor]) -> Result<()> {
    if average.count == 0 {
        return Ok(());
    }
    let mut meta = checkpoint_metadata(cfg, None);
    // Not "averaged": that key says a file carries a run's average beside its weights.
    meta.insert("averaged_snapshots".into(), average.count.to_string());
    if let Some(a) = cfg.average {
        meta.insert("averaged_from".into(), a.from.to_string());
        meta.insert("averaged_every".into(), a.every.to_string());
    }
    checkpoint::save_host_weights(&run.average(), model, &average.mean, &cfg.optimizer, step, &meta, inputs)
}

/// Removes the temporary files of atomic writes that a kill interrupted (`.NAME.tmpPID`).
fn remove_torn_writes(dir: &Path) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.contains(".tmp") {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// The absolute path of a scene folder.
fn canonical(scene: &Path) -> Result<PathBuf> {
    std::fs::canonicalize(scene).map_err(|e| input_err(scene, None, format!("not a scene folder: {e}")))
}

fn fresh_model(gpu: &Gpu, cfg: &TrainConfig) -> Result<(Model, Optimizer)> {
    let mut model = Model::new(gpu, cfg.model, cfg.init, cfg.seed)?;
    if let Some(onnx) = &cfg.init_onnx {
        crate::nn::onnx::import(&mut model, gpu, onnx)?;
    }
    let opt = Optimizer::new(cfg.optimizer, model.specs.len());
    Ok((model, opt))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::config::{SceneSize, BUDGET_TIMED_STEPS, QUICK_CPU_BUDGET_S, QUICK_MIN_STEPS};
    use crate::nn::googlenet::Variant;

    fn large_scene() -> TrainConfig {
        TrainConfig::quick_for_scene(Variant::RpNet, Path::new(""), true, SceneSize { train_pairs: 8700, median_baseline_m: 6.5 })
    }

    /// A run that would overrun its budget is cut to what fits at the speed measured, its
    /// schedule keeping its thirds; one that fits is left alone; neither is cut twice nor
    /// below the recipe's minimum; the check is recorded in the config.
    #[test]
    fn the_budget_cuts_a_run_that_would_overrun_it() {
        let mut cfg = large_scene();
        let steps = cfg.steps;
        // 0.2 s a step (x1.05 for validations) from step 21, 30 s gone: (1500 - 30) / 0.21.
        let line = check_budget(&mut cfg, 21, 20.0 * 0.2, 30.0).expect("cut");
        let per_step = 20.0 * 0.2 / BUDGET_TIMED_STEPS as f64 * 1.05;
        let fit = 21 + ((QUICK_CPU_BUDGET_S - 30.0) / per_step) as u64;
        assert_eq!(cfg.steps, fit, "{line}");
        assert!(cfg.steps < steps);
        assert_eq!(cfg.optimizer.schedule.every, fit * (steps / 3) / steps);
        assert!(line.contains(&format!("cut to {fit}")) && line.contains("pairs/s"), "{line}");
        assert!(cfg.length.as_ref().unwrap().budget_checked.is_some());
        assert!(check_budget(&mut cfg, 21, 20.0 * 10.0, 30.0).is_none(), "checked once");
        assert_eq!(cfg.steps, fit);

        // Fast enough: left as it was, the check recorded.
        let mut cfg = large_scene();
        assert!(check_budget(&mut cfg, 21, 20.0 * 0.01, 5.0).is_none());
        assert_eq!(cfg.steps, steps);
        assert!(cfg.length.as_ref().unwrap().budget_checked.as_ref().unwrap().contains("within the budget"));

        // Very slow: never below the minimum.
        let mut cfg = large_scene();
        check_budget(&mut cfg, 21, 20.0 * 50.0, 30.0);
        assert_eq!(cfg.steps, QUICK_MIN_STEPS);

        // No budget (a GPU, or --time-budget 0): nothing to check.
        let mut cfg = TrainConfig::quick_for_scene(Variant::RpNet, Path::new(""), false, SceneSize { train_pairs: 8700, median_baseline_m: 6.5 });
        assert!(check_budget(&mut cfg, 21, 20.0 * 50.0, 30.0).is_none());
        assert!(cfg.length.unwrap().budget_checked.is_none());
    }

    /// `auto` keeps the last weights unless the last validation lies more than the margin
    /// above the best, and says why.
    #[test]
    fn auto_keeps_the_last_weights_unless_validation_says_the_run_overfit() {
        let dir = std::env::temp_dir().join(format!("rpnet-kept-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let run = RunDir(dir.clone());
        let (kept, why) = run.kept_weights();
        assert_eq!(kept, run.last());
        assert!(why.contains("no validation"), "{why}");
        let write = |scores: &[f64]| {
            let text: String = scores.iter().enumerate().map(|(i, s)| format!("{{\"step\":{},\"steps\":{},\"score\":{s}}}\n", i * 100 + 99, i * 100 + 100)).collect();
            std::fs::write(run.validation(), text).unwrap();
        };
        std::fs::write(run.best(), b"x").unwrap();
        write(&[1.5, 1.0, 1.1]);
        let (kept, why) = run.kept_weights();
        assert_eq!(kept, run.last(), "{why}");
        assert!(why.contains("within 15 %") && why.contains("step 300"), "{why}");
        write(&[1.5, 1.0, 1.2]);
        let (kept, why) = run.kept_weights();
        assert_eq!(kept, run.best(), "{why}");
        assert!(why.contains("step 200") && why.contains("20 % above"), "{why}");
        assert_eq!(run.final_checkpoint(TestCheckpoint::Auto), run.best());
        write(&[1.5, 1.0, 0.9]);
        assert!(run.kept_weights().1.contains("the best validation score"));
        // Without best.safetensors the last is all there is.
        std::fs::remove_file(run.best()).unwrap();
        write(&[1.5, 1.0, 1.2]);
        assert_eq!(run.kept_weights().0, run.last());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
