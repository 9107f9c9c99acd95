//! `eval`, `predict` and `report`: a checkpoint on a scene's split, on photos, and results
//! side by side.

use super::{open_gpu, usage, Failure, Outcome};
use clap::Args;
use glam::{DQuat, DVec3};
use rpnet_gpu::checkpoint;
use rpnet_gpu::data::cambridge::parse_pose;
use rpnet_gpu::data::pairs::scene_relative;
use rpnet_gpu::data::preprocess;
use rpnet_gpu::experiment::{assess, comparison};
use rpnet_gpu::experiment::evaluate::predict_relative;
use rpnet_gpu::experiment::report::{self, Evaluation};
use rpnet_gpu::experiment::train::{mean_from_checkpoint, short_side_from_checkpoint};
use rpnet_gpu::geometry::{relative_pose, rotation_angle_deg, wxyz};
use rpnet_gpu::metrics::{floor_summary, table_header, table_row, PairErrors, Summary};
use rpnet_gpu::tensor::Tensor;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args)]
// Given twice, the last one counts (as in most tools, and in scripts that append options).
#[command(args_override_self = true)]
pub struct EvalArgs {
    /// The checkpoint (a run's last.safetensors or best.safetensors).
    #[arg(long)]
    checkpoint: PathBuf,
    /// The scene [default: the one the checkpoint was trained on, checked by fingerprint].
    #[arg(long)]
    scene: Option<PathBuf>,
    /// The split: test, validation or train.
    #[arg(long, default_value = "test", value_parser = ["test", "validation", "train"])]
    split: String,
    /// Crops per frame: 1 judges the centre crop; more average the poses predicted from
    /// that many crops spaced evenly along the frame's long side.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=64))]
    crops: u32,
    /// Where the results and plots go [default: the checkpoint's folder].
    #[arg(long)]
    out: Option<PathBuf>,
    /// The adapter: an index from `devices`, or part of its name
    /// [default: $RPNET_DEVICE, else the most capable adapter].
    #[arg(long)]
    device: Option<String>,
    /// Print the summary as JSON (implies --quiet).
    #[arg(long)]
    json: bool,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
}

pub fn eval(a: EvalArgs) -> Outcome {
    let gpu = open_gpu(a.device.as_deref())?;
    let (eval, scene) = assess::evaluate_checkpoint(&gpu, &a.checkpoint, a.scene.as_deref(), &a.split, a.crops as usize, a.quiet || a.json)?;
    // A rendered scene gives each test pair its kind: the medians of each kind too.
    let kinds = rpnet_gpu::data::synth::kinds::read(&scene)?;
    let by_kind = kinds.map(|kinds| rpnet_gpu::experiment::split::split(&[&eval], Some(&kinds), None).tables()).filter(|t| !t.is_empty());
    let out = a.out.clone().unwrap_or_else(|| a.checkpoint.parent().map(Path::to_path_buf).unwrap_or_default());
    let stem = a.checkpoint.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let written = report::write_evaluation(&out, &format!("eval_{stem}_{}_", a.split), &eval)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "summary": eval.summary, "floor": eval.floor, "results": written.results, "pairs_csv": written.pairs, "plots": written.plots })).expect("serialises"));
    } else {
        print!("{}", eval.table());
        if let Some(tables) = &by_kind {
            print!("\n{tables}");
        }
        println!("results: {}", written.results.display());
        println!("pairs: {}", written.pairs.display());
        for p in &written.plots {
            println!("plot: {}", p.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Args)]
#[command(after_help = "Give two photos, or --pairs with a list. A list holds one pair a line: two image paths, or the \
    authors' 16-column format (path and 7 pose numbers, twice; its three header lines are skipped). Relative paths are \
    taken from the list's folder; a 16-column path that is not found there is looked up as its trailing seqN/frame.png. \
    With the cameras' poses (16 columns) each pair also gets its errors, and their medians beside the no-image floors go \
    to stderr (and to the JSON's `summary` and `floor`). Results go to --out (.json: JSON, else CSV) or, as CSV, to stdout. A photo unlike the training frames (another \
    orientation or shape, or smaller than the network reads) is still predicted, with a warning on stderr and in the \
    JSON's `warnings`: the network knows only its training camera.")]
pub struct PredictArgs {
    /// The checkpoint (a run's last.safetensors or best.safetensors).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Two photos: camera A's, then camera B's.
    #[arg(value_name = "IMAGE")]
    images: Vec<PathBuf>,
    /// A list of pairs to predict in one go.
    #[arg(long, value_name = "LIST", conflicts_with = "images")]
    pairs: Option<PathBuf>,
    /// Where a list's results go (.json or .csv) [default: CSV on stdout].
    #[arg(long, requires = "pairs")]
    out: Option<PathBuf>,
    /// Pairs per forward pass.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u64).range(1..=256))]
    batch: u64,
    /// The adapter: an index from `devices`, or part of its name
    /// [default: $RPNET_DEVICE, else the most capable adapter].
    #[arg(long)]
    device: Option<String>,
    /// Print one pair's result as JSON.
    #[arg(long, conflicts_with = "pairs")]
    json: bool,
}

/// One predicted pair.
struct Prediction {
    a: PathBuf,
    b: PathBuf,
    t: DVec3,
    q: DQuat,
    /// What makes the pair unlike the training pairs (each photo's `photo_warnings`).
    warnings: Vec<String>,
    /// Against the list's poses, where it gives them.
    errors: Option<PairErrors>,
}

impl Prediction {
    fn json(&self) -> serde_json::Value {
        let dir = if self.t.length() > 0.0 { self.t / self.t.length() } else { self.t };
        let mut v = serde_json::json!({
            "image_a": self.a, "image_b": self.b,
            "rotation_wxyz": wxyz(self.q), "rotation_deg": rotation_angle_deg(self.q),
            "translation_m": self.t.to_array(), "distance_m": self.t.length(), "direction": dir.to_array(),
            "warnings": self.warnings,
        });
        if let Some(e) = &self.errors {
            v["errors"] = serde_json::json!(e);
        }
        v
    }
}

const CSV_HEADER: &str = "image_a,image_b,qw,qx,qy,qz,rotation_deg,tx_m,ty_m,tz_m,distance_m";
/// Added when the list gives the cameras' poses.
const CSV_ERRORS: &str = ",translation_error_m,rotation_error_deg,direction_error_deg";

fn csv_field(p: &Path) -> String {
    let s = p.display().to_string();
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

fn is_json(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

/// What makes a photo unlike the frames the network was trained on: its size's
/// `preprocess::photo_warnings` and its colours' `colour_warning`, naming the photo. Two
/// sizes of one shape are no warning: both are resized to the same short side.
fn photo_warnings(path: &Path, img: &image::RgbImage, mean: &preprocess::MeanImage, short: u32) -> Vec<String> {
    let (w, h) = img.dimensions();
    let mut found = preprocess::photo_warnings(w, h, mean, short);
    found.extend(preprocess::colour_warning(img, mean));
    found.into_iter().map(|m| format!("{}: {m}", path.display())).collect()
}

/// The warnings on standard error: every one for a single pair, a few and a count for a
/// list (a JSON result holds each pair's in full).
fn report_warnings(results: &[Prediction], to_json: bool) {
    const SHOWN: usize = 5;
    let mut seen = std::collections::HashSet::new();
    let distinct: Vec<&String> = results.iter().flat_map(|p| &p.warnings).filter(|w| seen.insert(*w)).collect();
    for w in distinct.iter().take(if results.len() == 1 { usize::MAX } else { SHOWN }) {
        eprintln!("warning: {w}");
    }
    if distinct.len() > SHOWN && results.len() > 1 {
        let where_all = if to_json { "the JSON result has each pair's" } else { "--out with .json lists each pair's" };
        eprintln!("warning: and {} more ({where_all})", distinct.len() - SHOWN);
    }
    let flagged = results.iter().filter(|p| !p.warnings.is_empty()).count();
    if flagged > 0 {
        eprintln!("warning: {flagged} of {} pair(s) unlike the training pairs: their poses are less reliable", results.len());
    }
}

pub fn predict(a: PredictArgs) -> Outcome {
    let pairs: Vec<ListedPair> = match (&a.pairs, a.images.as_slice()) {
        (Some(list), _) => read_image_pairs(list)?,
        (None, [x, y]) => vec![ListedPair { a: x.clone(), b: y.clone(), truth: None }],
        (None, other) => return Err(usage(format!("predict needs two images (A.png B.png) or --pairs LIST, got {} image(s)", other.len()))),
    };
    if pairs.is_empty() {
        return Err(usage("the pair list holds no pair"));
    }
    let gpu = open_gpu(a.device.as_deref())?;
    let loaded = checkpoint::load(&a.checkpoint, &gpu)?;
    let mean = mean_from_checkpoint(&loaded, &a.checkpoint)?;
    let short = short_side_from_checkpoint(&loaded);
    let crop = loaded.model.config.input;
    let per_image = 3 * crop * crop;
    let started = std::time::Instant::now();
    let mut results = Vec::with_capacity(pairs.len());
    for chunk in pairs.chunks(a.batch as usize) {
        let n = chunk.len();
        let mut input = vec![0.0f32; 2 * n * per_image];
        let mut warnings = Vec::with_capacity(n);
        for (i, ListedPair { a: x, b: y, .. }) in chunk.iter().enumerate() {
            let mut found = Vec::new();
            // First images, then second ones: the Siamese batch layout.
            for (slot, path) in [(i, x), (n + i, y)] {
                let img = preprocess::decode(path, "")?;
                preprocess::refuse_tiny(path, &img, "")?;
                found.extend(photo_warnings(path, &img, &mean, short));
                preprocess::centre_input(&img, &mean, short, crop as u32, &mut input[slot * per_image..(slot + 1) * per_image])
                    .map_err(|e| Failure::Runtime(format!("{}: {e}", path.display())))?;
            }
            warnings.push(found);
        }
        let tensor = Tensor::from_slice(&gpu, &[2 * n, 3, crop, crop], &input)?;
        for ((pair, (t, q)), warnings) in chunk.iter().zip(predict_relative(&loaded.model, &tensor)?).zip(warnings) {
            let q = rpnet_gpu::geometry::w_positive(q);
            let errors = pair.truth.map(|(t_true, q_true)| PairErrors::of(t, q, t_true, q_true));
            results.push(Prediction { a: pair.a.clone(), b: pair.b.clone(), t, q, warnings, errors });
        }
    }
    report_warnings(&results, a.out.as_ref().is_some_and(|o| is_json(o)));
    // A list with the cameras' poses is a test: its medians beside the no-image floors.
    let judged: Vec<PairErrors> = results.iter().filter_map(|p| p.errors).collect();
    let summary = (!judged.is_empty()).then(|| {
        let floor = floor_summary(pairs.iter().filter_map(|p| p.truth));
        (Summary::of(loaded.model.config.variant.paper_name(), &judged), floor)
    });
    let seconds = started.elapsed().as_secs_f64();
    if a.pairs.is_none() {
        let p = &results[0];
        if a.json {
            let mut v = p.json();
            v["checkpoint"] = serde_json::json!(a.checkpoint);
            println!("{}", serde_json::to_string_pretty(&v).expect("serialises"));
        } else {
            let w = wxyz(p.q);
            let dir = if p.t.length() > 0.0 { p.t / p.t.length() } else { p.t };
            println!("camera B relative to camera A (in B's frame, x_B = R x_A + T):");
            println!("  rotation      q = [{:.5}, {:.5}, {:.5}, {:.5}] (w x y z), {:.2} deg", w[0], w[1], w[2], w[3], rotation_angle_deg(p.q));
            println!("  translation   T = [{:.3}, {:.3}, {:.3}] m, |T| = {:.3} m", p.t.x, p.t.y, p.t.z, p.t.length());
            println!("  direction     [{:.4}, {:.4}, {:.4}]", dir.x, dir.y, dir.z);
        }
        return Ok(ExitCode::SUCCESS);
    }
    let text = match &a.out {
        Some(out) if is_json(out) => {
            let mut v = serde_json::json!({ "checkpoint": a.checkpoint, "pairs": results.iter().map(Prediction::json).collect::<Vec<_>>() });
            if let Some((summary, floor)) = &summary {
                v["summary"] = serde_json::json!(summary);
                v["floor"] = serde_json::json!(floor);
            }
            serde_json::to_string_pretty(&v).expect("serialises") + "\n"
        }
        _ => {
            let with_errors = summary.is_some();
            let mut s = format!("{CSV_HEADER}{}\n", if with_errors { CSV_ERRORS } else { "" });
            for p in &results {
                let w = wxyz(p.q);
                let _ = write!(
                    s,
                    "{},{},{:.6},{:.6},{:.6},{:.6},{:.4},{:.4},{:.4},{:.4},{:.4}",
                    csv_field(&p.a),
                    csv_field(&p.b),
                    w[0],
                    w[1],
                    w[2],
                    w[3],
                    rotation_angle_deg(p.q),
                    p.t.x,
                    p.t.y,
                    p.t.z,
                    p.t.length()
                );
                match (&p.errors, with_errors) {
                    (Some(e), _) => {
                        let _ = write!(s, ",{:.4},{:.4},{:.4}", e.translation_m, e.rotation_deg, e.direction_deg);
                    }
                    (None, true) => s.push_str(",,,"),
                    (None, false) => {}
                }
                s.push('\n');
            }
            s
        }
    };
    match &a.out {
        Some(out) => rpnet_gpu::fsutil::write_atomic(out, text.as_bytes())?,
        None => print!("{text}"),
    }
    if let Some((summary, floor)) = &summary {
        eprintln!("against the list's poses ({} of {} pairs):\n{}\n{}\n{}", summary.pairs, results.len(), table_header(), table_row(summary), table_row(floor));
    }
    eprintln!(
        "{} pairs in {:.1} s ({:.1} pairs/s){}",
        results.len(),
        seconds,
        results.len() as f64 / seconds.max(1e-9),
        a.out.as_ref().map(|o| format!("; written to {}", o.display())).unwrap_or_default()
    );
    Ok(ExitCode::SUCCESS)
}

/// A pair of a list: its two photos, and their true relative pose where the list gives
/// the cameras' poses (the authors' 16-column format).
struct ListedPair {
    a: PathBuf,
    b: PathBuf,
    truth: Option<(DVec3, DQuat)>,
}

/// A list of image pairs: two paths a line, or the authors' 16-column format.
fn read_image_pairs(list: &Path) -> Result<Vec<ListedPair>, Failure> {
    let text = std::fs::read_to_string(list).map_err(|e| Failure::Runtime(format!("{}: cannot read: {e}", list.display())))?;
    let base = list.parent().unwrap_or(Path::new(""));
    let authors = text.starts_with("Visual Landmark Dataset");
    let mut pairs = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if (authors && i < 3) || fields.is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        let resolve = |s: &str, authors_path: bool| -> PathBuf {
            let p = base.join(s);
            if authors_path && !p.exists() {
                if let Some(r) = scene_relative(s) {
                    return base.join(r);
                }
            }
            p
        };
        match fields.len() {
            2 => pairs.push(ListedPair { a: resolve(fields[0], false), b: resolve(fields[1], false), truth: None }),
            16 => {
                let (pose_a, pose_b) = (parse_pose(&fields[1..8], list, i + 1)?, parse_pose(&fields[9..16], list, i + 1)?);
                pairs.push(ListedPair { a: resolve(fields[0], true), b: resolve(fields[8], true), truth: Some(relative_pose(&pose_a, &pose_b)) });
            }
            n => {
                return Err(Failure::Runtime(format!(
                    "{}:{}: expected two image paths or the 16-column format, found {n} fields",
                    list.display(),
                    i + 1
                )))
            }
        }
    }
    Ok(pairs)
}

#[derive(Args)]
pub struct ReportArgs {
    /// Run folders (their test_results.json) or results files (eval's, baseline's).
    #[arg(value_name = "RUN|RESULTS.json", required = true)]
    runs: Vec<PathBuf>,
    /// A baseline's results file to add (repeatable).
    #[arg(long, value_name = "RESULTS.json")]
    baseline: Vec<PathBuf>,
    /// Where the table and the figures go.
    #[arg(long, default_value = "report")]
    out: PathBuf,
}

pub fn report(a: ReportArgs) -> Outcome {
    let mut evals = Vec::new();
    for p in &a.runs {
        let file = if p.is_dir() { p.join("test_results.json") } else { p.to_path_buf() };
        if !file.exists() {
            return Err(Failure::Runtime(format!(
                "{}: no results ({} is missing: train writes it when a run ends; for a run stopped early or trained with --no-eval, give the file `rpnet-gpu eval --checkpoint RUN/last.safetensors` writes, eval_last_test_results.json)",
                p.display(),
                file.display()
            )));
        }
        let mut eval = Evaluation::load(&file)?;
        if p.is_dir() {
            // Runs of one variant would share a name: label each by its folder.
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            eval.method = format!("{} ({name})", eval.method);
            eval.summary.method = eval.method.clone();
        }
        evals.push(eval);
    }
    for file in &a.baseline {
        evals.push(Evaluation::load(file)?);
    }
    let (table, mut files) = report::compare(&evals, &a.out)?;
    // Of the same pairs (one scene's split): their errors side by side, pair by pair.
    if evals.iter().all(|e| comparison::same_pairs(&evals[0], e)) {
        let csv = a.out.join("pairs.csv");
        rpnet_gpu::fsutil::write_atomic(&csv, comparison::pairs_csv(&evals, None).as_bytes())?;
        files.push(csv);
    }
    print!("{table}");
    println!("written to {}: {}", a.out.display(), files.iter().filter_map(|f| f.file_name()).map(|f| f.to_string_lossy()).collect::<Vec<_>>().join(", "));
    Ok(ExitCode::SUCCESS)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum GraphChoice {
    /// Two photos in, their relative pose out (every variant).
    Siamese,
    /// One photo in, its camera's absolute pose out (not RPNetFC).
    Branch,
}

#[derive(Args)]
#[command(args_override_self = true)]
#[command(after_help = "The graph takes the photo's centre crop, BGR, float 0-255 (the mean image is subtracted inside); \
    the model's metadata says how to make that crop (resize, crop size) and what the outputs mean. Opset 17: Conv, MaxPool, \
    AveragePool, LRN, Concat, Gemm, Relu and plain arithmetic; auxiliary heads and dropout are left out.")]
pub struct ExportArgs {
    /// The checkpoint (a run's last.safetensors or best.safetensors).
    #[arg(long)]
    checkpoint: PathBuf,
    /// The ONNX file to write.
    #[arg(long)]
    out: PathBuf,
    /// Which graph.
    #[arg(long, value_enum, default_value_t = GraphChoice::Siamese)]
    graph: GraphChoice,
    /// Pairs per run of the Siamese graph (its batch is fixed; the branch graph's is free).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pairs: u64,
    /// The adapter used to read the checkpoint: an index from `devices`, or part of its name
    /// [default: $RPNET_DEVICE, else the most capable adapter].
    #[arg(long)]
    device: Option<String>,
}

pub fn export(a: ExportArgs) -> Outcome {
    use rpnet_gpu::nn::export::{self, Exportable, GraphKind};
    if a.out.extension().is_none_or(|e| e != "onnx") {
        return Err(usage(format!("--out {}: the file name must end in .onnx", a.out.display())));
    }
    let gpu = open_gpu(a.device.as_deref())?;
    let loaded = checkpoint::load(&a.checkpoint, &gpu)?;
    let mean = mean_from_checkpoint(&loaded, &a.checkpoint)?;
    let model = &loaded.model;
    let values = Tensor::read_all(&model.params.iter().collect::<Vec<_>>())?;
    let params = model.specs.iter().zip(values).map(|(s, v)| (s.name.clone(), (s.shape.clone(), v))).collect();
    let mut metadata = vec![("checkpoint".to_string(), a.checkpoint.display().to_string()), ("step".to_string(), loaded.optimizer.step.to_string())];
    if let Some(scene) = loaded.metadata.get("scene") {
        metadata.push(("scene".into(), scene.clone()));
    }
    let exportable = Exportable { config: &model.config, params, mean_crop: mean.centre_crop_bgr_chw(model.config.input as u32), short_side: short_side_from_checkpoint(&loaded), metadata };
    let kind = match a.graph {
        GraphChoice::Siamese => GraphKind::Siamese { pairs: a.pairs as usize },
        GraphChoice::Branch => GraphKind::Branch,
    };
    let bytes = export::export(&exportable, kind)?;
    rpnet_gpu::fsutil::write_atomic(&a.out, &bytes)?;
    println!("{} ({}, {:?} graph, {:.1} MB): {}", a.out.display(), model.config.variant.paper_name(), a.graph, bytes.len() as f64 / 1e6, exportable_inputs(kind, model.config.input));
    Ok(ExitCode::SUCCESS)
}

fn exportable_inputs(kind: rpnet_gpu::nn::export::GraphKind, crop: usize) -> String {
    match kind {
        rpnet_gpu::nn::export::GraphKind::Siamese { pairs } => format!("inputs image_a, image_b [{pairs},3,{crop},{crop}]; outputs translation, rotation"),
        rpnet_gpu::nn::export::GraphKind::Branch => format!("input image [N,3,{crop},{crop}]; outputs position, rotation"),
    }
}
