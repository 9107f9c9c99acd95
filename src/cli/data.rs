//! `pairs`, `params` and `synth`: a scene's pair lists, the network's parameters, a
//! rendered scene.

use super::{finite, usage, Outcome};
use clap::Args;
use rpnet_gpu::data::cambridge::Scene;
use rpnet_gpu::data::pairs::{pair_stats, read_pair_list, scene_splits, write_pair_list, PairRecord, PairStats, SplitPairs};
use rpnet_gpu::data::scene_pairs::{holds_authors_split, AUTHORS_SPLIT};
use rpnet_gpu::error::input_err;
use rpnet_gpu::data::synth::{self, SynthConfig};
use rpnet_gpu::experiment::progress::Progress;
use rpnet_gpu::nn::googlenet::{ModelConfig, Variant};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args)]
// Given twice, the last one counts (as in most tools, and in scripts that append options).
#[command(args_override_self = true)]
pub struct PairsArgs {
    /// The scene folder (Cambridge layout: dataset_train.txt, dataset_test.txt, seqN/).
    #[arg(long)]
    scene: PathBuf,
    /// Where the pair lists go [default: the scene folder].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seed of the validation hold-out and of the pair rule's sampling.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Replace pair lists already there that hold other pairs, or that would hide the
    /// authors' split in the scene folder (runs started on the old ones then refuse to
    /// resume).
    #[arg(long)]
    force: bool,
    /// Write nothing: the statistics of the pairs train would use (the scene's lists, ours
    /// or the authors', else the rule's with --seed).
    #[arg(long, conflicts_with_all = ["out", "force"])]
    show: bool,
    /// Print the statistics as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(serde::Serialize)]
struct SplitReport {
    split: &'static str,
    file: String,
    images: usize,
    stats: Option<PairStats>,
}

#[derive(serde::Serialize)]
struct PairsReport {
    scene: String,
    seed: u64,
    /// Where the pairs came from (`--show`: the scene's lists, or the rule's).
    source: String,
    splits: Vec<SplitReport>,
}

pub fn pairs(a: PairsArgs) -> Outcome {
    let out = a.out.clone().unwrap_or_else(|| a.scene.clone());
    let report = if a.show { show_pairs(&a.scene, a.seed)? } else { write_pairs(&a.scene, &out, a.seed, a.force)? };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report).expect("serialises"));
    } else {
        print!("{}", pairs_table(&report));
    }
    Ok(ExitCode::SUCCESS)
}

/// Generates and writes the pair lists of a scene: the validation hold-out of the training
/// images, then the authors' pair rule inside each split.
fn write_pairs(scene_dir: &Path, out: &Path, seed: u64, force: bool) -> rpnet_gpu::Result<PairsReport> {
    let scene = Scene::open(scene_dir)?;
    let splits = scene_splits(&scene, seed);
    let files: Vec<PathBuf> = ["train", "validation", "test"].iter().map(|name| out.join(format!("pairs_{name}.txt"))).collect();
    if !force {
        refuse_to_replace(scene_dir, out, seed, &files, &splits)?;
    }
    let mut reports = Vec::new();
    for ((name, split), file) in ["train", "validation", "test"].into_iter().zip(splits).zip(files) {
        write_pair_list(&file, &split.pairs)?;
        reports.push(SplitReport { split: name, file: file.display().to_string(), images: split.images, stats: pair_stats(&split.pairs) });
    }
    Ok(PairsReport { scene: scene.name(), seed, source: format!("pairs generated with seed {seed}"), splits: reports })
}

/// The statistics of the pairs a run on the scene would take (`ScenePairs::load`).
fn show_pairs(scene_dir: &Path, seed: u64) -> rpnet_gpu::Result<PairsReport> {
    let pairs = rpnet_gpu::data::scene_pairs::ScenePairs::load(scene_dir, seed)?;
    let splits = [("train", &pairs.train), ("validation", &pairs.validation), ("test", &pairs.test)]
        .into_iter()
        .map(|(name, list)| {
            let images: std::collections::HashSet<&str> = list.iter().flat_map(|p| [p.image_a.as_str(), p.image_b.as_str()]).collect();
            let file = list.first().and_then(|p| p.source.as_ref()).map_or_else(|| pairs.source.clone(), |(f, _)| f.display().to_string());
            SplitReport { split: name, file, images: images.len(), stats: pair_stats(list) }
        })
        .collect();
    Ok(PairsReport { scene: pairs.scene.name(), seed, source: pairs.source, splits })
}

/// Lists are written over only where nothing is lost: the same pairs again, or none there.
/// Lists of other pairs (another seed, edited by hand, the authors' copied in) are what
/// runs trained on, and in the scene folder ours would hide the authors' split.
fn refuse_to_replace(scene_dir: &Path, out: &Path, seed: u64, files: &[PathBuf], splits: &[SplitPairs; 3]) -> rpnet_gpu::Result<()> {
    let names = |pairs: &[PairRecord]| pairs.iter().map(|p| (p.image_a.clone(), p.image_b.clone())).collect::<Vec<_>>();
    for (file, split) in files.iter().zip(splits) {
        if !file.exists() {
            continue;
        }
        let same = read_pair_list(file).is_ok_and(|old| names(&old) == names(&split.pairs));
        if !same {
            return Err(input_err(
                file,
                None,
                format!("holds other pairs than seed {seed} gives, and runs started on them would refuse to resume on new ones: give --force to replace the lists, or --out DIR to write them elsewhere"),
            ));
        }
    }
    let into_scene = std::fs::canonicalize(out).ok().is_some_and(|o| std::fs::canonicalize(scene_dir).ok() == Some(o));
    if into_scene && holds_authors_split(scene_dir) && !files.iter().all(|f| f.exists()) {
        return Err(input_err(
            scene_dir,
            None,
            format!("holds the authors' split ({}), which train uses; lists written here would take its place: --show prints its statistics, --out DIR writes new lists elsewhere, --force here", AUTHORS_SPLIT.join(", ")),
        ));
    }
    Ok(())
}

fn pairs_table(r: &PairsReport) -> String {
    let mut s = format!("scene {} ({})\n\n", r.scene, r.source);
    let _ = writeln!(s, "{:<11} {:>7} {:>7}   file", "split", "images", "pairs");
    for sp in &r.splits {
        let _ = writeln!(s, "{:<11} {:>7} {:>7}   {}", sp.split, sp.images, sp.stats.as_ref().map_or(0, |st| st.pairs), sp.file);
    }
    let _ = writeln!(s, "\nrelative translation T12 (m, camera 2 frame) and rotation (deg):");
    let _ = writeln!(s, "{:<11} {:<6} {:>9} {:>9} {:>9} {:>9}", "split", "axis", "min", "max", "mean", "std");
    for sp in &r.splits {
        let Some(st) = &sp.stats else {
            let _ = writeln!(s, "{:<11} (no pairs)", sp.split);
            continue;
        };
        for (axis, v) in [("X", st.x), ("Y", st.y), ("Z", st.z), ("|T|", st.length), ("angle", st.rotation_deg)] {
            let _ = writeln!(s, "{:<11} {:<6} {:>9.2} {:>9.2} {:>9.2} {:>9.2}", sp.split, axis, v.min, v.max, v.mean, v.std);
        }
        let _ = writeln!(s, "{:<11} median |T| {:.2} m, median angle {:.1} deg", sp.split, st.median_length, st.median_rotation_deg);
    }
    s
}

/// `posenet`, `rpnet`, `rpnet+` (or `rpnetplus`), `rpnetfc`.
pub fn parse_variant(s: &str) -> Result<Variant, String> {
    Variant::parse(s).ok_or_else(|| format!("unknown variant {s:?} (posenet, rpnet, rpnet+, rpnetfc)"))
}

#[derive(Args)]
// Given twice, the last one counts (as in most tools, and in scripts that append options).
#[command(args_override_self = true)]
pub struct ParamsArgs {
    /// The network: posenet, rpnet, rpnet+ or rpnetfc.
    #[arg(long, default_value = "rpnet", value_parser = parse_variant)]
    variant: Variant,
    /// The input crop's side (pixels).
    #[arg(long, default_value_t = 224)]
    input: usize,
    /// Channel width as a share of GoogLeNet's.
    #[arg(long, default_value_t = 1.0, value_parser = finite::<f64>, allow_negative_numbers = true)]
    width: f64,
}

pub fn params(a: ParamsArgs) -> Outcome {
    let cfg = ModelConfig::quick(a.variant, a.input, a.width);
    let specs = rpnet_gpu::nn::googlenet::parameter_specs(&cfg).map_err(|e| usage(format!("--input {} / --width {}: {e}", a.input, a.width)))?;
    let mut total = 0;
    for s in &specs {
        let n: usize = s.shape.iter().product();
        total += n;
        println!("{:<36} {:<20} {:>10}", s.name, format!("{:?}", s.shape), n);
    }
    println!("{} tensors, {total} parameters", specs.len());
    Ok(ExitCode::SUCCESS)
}

#[derive(Args)]
// Given twice, the last one counts (as in most tools, and in scripts that append options).
#[command(args_override_self = true, after_long_help = synth_defaults())]
pub struct SynthArgs {
    /// The scene folder to write (created; a scene rendered there before is replaced, and
    /// the files derived from it removed; any other scene needs --force).
    #[arg(long)]
    out: PathBuf,
    /// Start from the built-in job's street (32 training and 4 test walks, test frames at
    /// 1920x1080) instead of the small default; the options below change it.
    #[arg(long)]
    builtin: bool,
    /// Seed of the street and the walks.
    #[arg(long)]
    seed: Option<u64>,
    /// Frames per walk.
    #[arg(long)]
    frames: Option<usize>,
    /// Training walks.
    #[arg(long = "train-seqs")]
    train_seqs: Option<usize>,
    /// Test walks.
    #[arg(long = "test-seqs")]
    test_seqs: Option<usize>,
    /// Frame width (pixels).
    #[arg(long)]
    width: Option<u32>,
    /// Frame height (pixels).
    #[arg(long)]
    height: Option<u32>,
    /// Test frames' size, WIDTHxHEIGHT (e.g. 1920x1080), or `same` as the training frames.
    #[arg(long = "test-size", value_parser = parse_test_size)]
    test_size: Option<TestSize>,
    /// 3-D points written to reconstruction.nvm.
    #[arg(long)]
    points: Option<usize>,
    /// Distance between frames along a walk (m).
    #[arg(long, value_parser = finite::<f64>, allow_negative_numbers = true)]
    step: Option<f64>,
    /// Amplitude of the heading's swing along a walk (rad).
    #[arg(long = "yaw-swing", value_parser = finite::<f64>, allow_negative_numbers = true)]
    yaw_swing: Option<f64>,
    /// Rate of the heading's swing (rad per frame).
    #[arg(long = "yaw-rate", value_parser = finite::<f64>, allow_negative_numbers = true)]
    yaw_rate: Option<f64>,
    /// Sideways wander of a walk (m).
    #[arg(long, value_parser = finite::<f64>, allow_negative_numbers = true)]
    lateral: Option<f64>,
    /// Render along the trajectories of a Cambridge scene's pose files instead of walks.
    #[arg(long)]
    poses: Option<PathBuf>,
    /// With --poses: copy that scene's split in the authors' files (train_set.txt,
    /// validation_set.txt, test_set.txt: ShopFacade's) beside the render, whose frames keep
    /// the real names, so it trains and tests on the paper's pairs instead of the pair rule's.
    #[arg(long = "authors-split", requires = "poses")]
    authors_split: bool,
    /// Write into a scene that synth did not render (photos, an import), whose pose files
    /// and frames of the same names are then replaced.
    #[arg(long)]
    force: bool,
}

/// `synth --help`'s table of the two starting points' values, read from them.
fn synth_defaults() -> String {
    let (small, builtin) = (SynthConfig::default(), SynthConfig::builtin());
    let frames = |c: &SynthConfig| match c.test_frames_per_sequence {
        Some(t) if t != c.frames_per_sequence => format!("{} (test walks {t})", c.frames_per_sequence),
        _ => c.frames_per_sequence.to_string(),
    };
    let test_size = |c: &SynthConfig| match c.test_size {
        Some((w, h)) => format!("{w}x{h}"),
        None => "same".into(),
    };
    type Value = fn(&SynthConfig) -> String;
    let rows: [(&str, Value); 12] = [
        ("--seed", |c| c.seed.to_string()),
        ("--frames", frames),
        ("--train-seqs", |c| c.train_sequences.to_string()),
        ("--test-seqs", |c| c.test_sequences.to_string()),
        ("--width", |c| c.width.to_string()),
        ("--height", |c| c.height.to_string()),
        ("--test-size", test_size),
        ("--points", |c| c.points.to_string()),
        ("--step", |c| c.step_m.to_string()),
        ("--yaw-swing", |c| c.yaw_swing.to_string()),
        ("--yaw-rate", |c| c.yaw_rate.to_string()),
        ("--lateral", |c| c.lateral_m.to_string()),
    ];
    let mut table = vec![["option", "default", "--builtin"].map(String::from).to_vec()];
    table.extend(rows.iter().map(|(name, value)| vec![name.to_string(), value(&small), value(&builtin)]));
    format!("Defaults, without and with --builtin:\n\n{}", rpnet_gpu::experiment::defaults::columns(&table))
}

#[derive(Clone, Copy)]
pub enum TestSize {
    Same,
    Size(u32, u32),
}

fn parse_test_size(v: &str) -> Result<TestSize, String> {
    if v == "same" {
        return Ok(TestSize::Same);
    }
    let size = v.split_once('x').and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)));
    size.map(|(w, h)| TestSize::Size(w, h)).ok_or_else(|| "expects WIDTHxHEIGHT (e.g. 1920x1080) or same".into())
}

pub fn synth(a: SynthArgs) -> Outcome {
    let d = if a.builtin { SynthConfig::builtin() } else { SynthConfig::default() };
    let cfg = SynthConfig {
        seed: a.seed.unwrap_or(d.seed),
        width: a.width.unwrap_or(d.width),
        height: a.height.unwrap_or(d.height),
        train_sequences: a.train_seqs.unwrap_or(d.train_sequences),
        test_sequences: a.test_seqs.unwrap_or(d.test_sequences),
        frames_per_sequence: a.frames.unwrap_or(d.frames_per_sequence),
        points: a.points.unwrap_or(d.points),
        poses: a.poses.clone(),
        yaw_swing: a.yaw_swing.unwrap_or(d.yaw_swing),
        yaw_rate: a.yaw_rate.unwrap_or(d.yaw_rate),
        lateral_m: a.lateral.unwrap_or(d.lateral_m),
        step_m: a.step.unwrap_or(d.step_m),
        test_size: match a.test_size {
            None => d.test_size,
            Some(TestSize::Same) => None,
            Some(TestSize::Size(w, h)) => Some((w, h)),
        },
        ..d.clone()
    };
    cfg.check().map_err(usage)?;
    // Every render writes its pair kinds: a scene without them is someone's photos.
    let a_scene = ["dataset_train.txt", "dataset_test.txt"].iter().any(|f| a.out.join(f).exists());
    if a_scene && !a.out.join(synth::kinds::FILE).exists() && !a.force {
        return Err(input_err(
            &a.out,
            None,
            format!("holds a scene that synth did not render (no {}): its pose files and frames would be replaced; choose another --out, or give --force", synth::kinds::FILE),
        )
        .into());
    }
    let source_has_split = a.poses.as_deref().is_some_and(holds_authors_split);
    if a.authors_split && !source_has_split {
        let dir = a.poses.as_ref().expect("clap: --authors-split requires --poses");
        return Err(input_err(dir, None, format!("--authors-split: the scene does not hold the authors' split ({})", AUTHORS_SPLIT.join(", "))).into());
    }
    // The shared progress line: redrawn on a terminal, one line per tenth in a log.
    let mut bar: Option<Progress> = None;
    let summary = synth::generate(&a.out, &cfg, |done, total| {
        let bar = bar.get_or_insert_with(|| Progress::new("rendering", 0, total as u64, false));
        bar.update(done as u64, "frames");
        if done == total {
            bar.finish();
        }
    })?;
    println!(
        "wrote {}: {} train frames ({}x{}) and {} test frames ({}x{}), {} points, in {:.1} s ({:.1} frames/s)",
        a.out.display(),
        summary.train_frames,
        cfg.width,
        cfg.height,
        summary.test_frames,
        cfg.size(true).0,
        cfg.size(true).1,
        summary.points,
        summary.seconds,
        (summary.train_frames + summary.test_frames) as f64 / summary.seconds.max(1e-9)
    );
    let kinds: Vec<String> = summary.test_kinds.iter().map(|(k, n)| format!("{n} {}", k.name())).collect();
    println!("test pairs of the pair rule by kind ({}): {}", synth::kinds::FILE, kinds.join(", "));
    if let Some(frame) = &summary.world_frame {
        let (axis, off) = frame.nearest_axis();
        println!(
            "world up from the cameras: ({:.3}, {:.3}, {:.3}) in the pose files' world, nearest {axis} ({off:.1} deg off; their image-down axes agree to {:.2}); the street is built upright in that frame",
            frame.up.x, frame.up.y, frame.up.z, frame.agreement
        );
    }
    let f = &summary.facades;
    match (&f.least, f.bare.len()) {
        (Some((share, image)), 0) => println!("facades in view: every test frame (least {:.0} % of the view, {image})", share * 100.0),
        (Some(_), n) => eprintln!(
            "warning: {n} of {} test frames show under {:.0} % facade (all sky or ground), e.g. {}: look at them before training on the scene",
            f.frames,
            synth::FACADE_MIN_SHARE * 100.0,
            f.bare.iter().take(3).cloned().collect::<Vec<_>>().join(", ")
        ),
        (None, _) => {}
    }
    for f in &summary.removed_stale {
        println!("removed {} (derived from the scene rendered there before)", f.display());
    }
    if let (true, Some(source)) = (a.authors_split, &a.poses) {
        for name in AUTHORS_SPLIT {
            let (from, to) = (source.join(name), a.out.join(name));
            // Rendered into the pose files' own folder (--force): the split is already there.
            if std::fs::canonicalize(&from).ok() == std::fs::canonicalize(&to).ok() {
                continue;
            }
            std::fs::copy(&from, &to).map_err(|e| input_err(&to, None, format!("cannot copy {}: {e}", from.display())))?;
        }
        println!("copied the authors' split ({}): the scene trains and tests on it (`rpnet-gpu pairs --scene {} --show`)", AUTHORS_SPLIT.join(", "), a.out.display());
    } else if source_has_split {
        println!("note: {} holds the authors' split; this render uses the pair rule's pairs (--authors-split copies theirs)", a.poses.as_ref().expect("a split's scene").display());
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Args)]
// Given twice, the last one counts (as in most tools, and in scripts that append options).
#[command(args_override_self = true)]
#[command(after_help = "Sequences are the images' folders (COLMAP names like walk2/0001.jpg), or runs of --sequence-length \
    images in the model's order (image ids) when the images sit in one folder. Poses become camera centres and world-to-camera quaternions \
    (the Cambridge convention); each frame's focal length goes to reconstruction.nvm for the keypoint baseline. \
    Then: `rpnet-gpu train --scene OUT`.")]
pub struct ImportArgs {
    /// A COLMAP sparse model folder (cameras, images, points3D as .txt or .bin).
    #[arg(long, value_name = "MODEL_DIR")]
    colmap: PathBuf,
    /// The folder the model's image names are relative to.
    #[arg(long, value_name = "DIR")]
    images: PathBuf,
    /// The scene folder to write (new, or without pose files).
    #[arg(long, value_name = "SCENE")]
    out: PathBuf,
    /// Metres per model unit (COLMAP's scale is arbitrary).
    #[arg(long, value_name = "M", value_parser = finite::<f64>, conflicts_with = "scale_from")]
    scale: Option<f64>,
    /// The scale from two images whose cameras are METRES apart (names as in the model).
    #[arg(long, num_args = 3, value_names = ["IMAGE_A", "IMAGE_B", "METRES"])]
    scale_from: Option<Vec<String>>,
    /// The test sequences, comma-separated (as written in the scene).
    #[arg(long, value_delimiter = ',', value_name = "SEQ,...", conflicts_with = "test_fraction")]
    test_sequences: Option<Vec<String>>,
    /// The share of frames held out for testing: whole sequences from the last by name, or
    /// the last frames when there is one sequence.
    #[arg(long, default_value_t = 0.25, value_parser = finite::<f64>)]
    test_fraction: f64,
    /// Cut a flat image folder into sequences of this many images (image id order) [default: one sequence].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    sequence_length: Option<u64>,
    /// Link to the images instead of copying them.
    #[arg(long)]
    link: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

pub fn import(a: ImportArgs) -> Outcome {
    use rpnet_gpu::data::import::{self, ImportConfig, Scale, TestSplit};
    let scale = match (a.scale, a.scale_from) {
        (Some(m), _) if m > 0.0 => Scale::MetresPerUnit(m),
        (Some(m), _) => return Err(usage(format!("--scale {m} must be a positive number of metres per unit"))),
        (None, Some(v)) => {
            let metres: f64 = finite(&v[2]).map_err(|e| usage(format!("--scale-from: METRES {:?} {e}", v[2])))?;
            if metres <= 0.0 {
                return Err(usage(format!("--scale-from: METRES must be positive, got {metres}")));
            }
            Scale::FromPair(v[0].clone(), v[1].clone(), metres)
        }
        (None, None) => Scale::Unknown,
    };
    let test = match a.test_sequences {
        Some(names) => TestSplit::Sequences(names),
        None if a.test_fraction > 0.0 && a.test_fraction < 1.0 => TestSplit::Fraction(a.test_fraction),
        None => return Err(usage(format!("--test-fraction {} must lie strictly between 0 and 1", a.test_fraction))),
    };
    let cfg = ImportConfig { model: a.colmap, images: a.images, out: a.out, scale, test, link: a.link, sequence_length: a.sequence_length.map(|n| n as usize) };
    let verb = if a.link { "linking" } else { "copying" };
    let mut bar: Option<Progress> = None;
    let summary = import::import_with_progress(&cfg, |done, total| {
        let bar = bar.get_or_insert_with(|| Progress::new(verb, 0, total as u64, false));
        bar.update(done as u64, "frames");
        if done == total {
            bar.finish();
        }
    })?;
    for w in &summary.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary).expect("serialises"));
    } else {
        print!("{}", import::summary_text(&summary));
        println!("next: rpnet-gpu train --scene {}", summary.scene.display());
    }
    Ok(ExitCode::SUCCESS)
}
