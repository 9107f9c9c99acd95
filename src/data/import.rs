//! A COLMAP model and its images turned into a scene in the Cambridge Landmarks layout,
//! which every command here reads: `SEQ/IMAGE` frames, `dataset_train.txt` /
//! `dataset_test.txt` (camera centres and world-to-camera quaternions) and a
//! `reconstruction.nvm` holding each frame's focal length for the keypoint baseline.
//!
//! Sequences are the images' folders (COLMAP names like `walk2/0001.jpg`), or runs of
//! `--sequence-length` images in the model's order (image ids) for a flat folder. COLMAP's scale is
//! arbitrary; it becomes metres by a factor given or measured between two images.

use super::colmap::{self, Camera, Image};
use crate::error::{input_err, Error, Result};
use crate::geometry::Pose;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// How COLMAP's units become metres.
#[derive(Debug, Clone, PartialEq)]
pub enum Scale {
    /// Left in COLMAP's units (a warning says so).
    Unknown,
    /// Metres per model unit.
    MetresPerUnit(f64),
    /// Two images (COLMAP names) whose cameras are this many metres apart.
    FromPair(String, String, f64),
}

/// Which frames are test frames.
#[derive(Debug, Clone, PartialEq)]
pub enum TestSplit {
    /// These sequences (folder names as written in the scene).
    Sequences(Vec<String>),
    /// About this share of the frames: whole sequences from the last by name while there
    /// are several (the Cambridge way: test walks apart from training walks), else the
    /// last frames of the one sequence.
    Fraction(f64),
}

#[derive(Debug, Clone)]
pub struct ImportConfig {
    pub model: PathBuf,
    pub images: PathBuf,
    pub out: PathBuf,
    pub scale: Scale,
    pub test: TestSplit,
    /// Symbolic links to the images instead of copies.
    pub link: bool,
    /// Split a flat image folder into sequences of this many images (image id order).
    pub sequence_length: Option<usize>,
}

/// What was written.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ImportSummary {
    pub scene: PathBuf,
    pub format: &'static str,
    pub cameras: usize,
    pub points: usize,
    pub train_frames: usize,
    pub test_frames: usize,
    /// (name, frames, is test).
    pub sequences: Vec<(String, usize, bool)>,
    /// Metres per model unit, when known.
    pub metres_per_unit: Option<f64>,
    pub warnings: Vec<String>,
}

/// One frame to write: where it comes from and where it goes.
struct Planned<'a> {
    image: &'a Image,
    camera: &'a Camera,
    sequence: String,
    /// `SEQ/FILE` in the scene.
    frame: String,
    source: PathBuf,
}

/// Reads the model, checks every image, and writes the scene. Nothing is written unless
/// all of the model and every image listed are sound.
pub fn import(cfg: &ImportConfig) -> Result<ImportSummary> {
    import_with_progress(cfg, |_, _| {})
}

/// `import`, reporting `progress(done, total)` frames as they are copied or linked.
pub fn import_with_progress(cfg: &ImportConfig, mut progress: impl FnMut(usize, usize)) -> Result<ImportSummary> {
    let model = colmap::read_model(&cfg.model)?;
    if cfg.out.join("dataset_train.txt").exists() || cfg.out.join("dataset_test.txt").exists() {
        return Err(input_err(&cfg.out, None, "already holds a scene (dataset_*.txt); import into a new folder"));
    }
    if cfg.sequence_length == Some(0) {
        return Err(Error::Training("--sequence-length must be at least 1".into()));
    }
    let mut warnings = Vec::new();
    let mut images: Vec<&Image> = model.images.iter().collect();
    // COLMAP's order (image ids follow the order images were added, by default their names'),
    // so a model written from a scene lists its frames back in the scene's order.
    images.sort_by_key(|i| i.id);

    let mut planned = Vec::with_capacity(images.len());
    let flat = images.iter().filter(|i| !i.name.contains('/')).count();
    for (order, image) in images.iter().enumerate() {
        let source = cfg.images.join(&image.name);
        if !source.is_file() {
            return Err(image.error(format!("image {} is registered in the model but not in {}", image.name, cfg.images.display())));
        }
        let (folder, file) = match image.name.rsplit_once('/') {
            Some((folder, file)) => (Some(folder), file),
            None => (None, image.name.as_str()),
        };
        let sequence = match (folder, cfg.sequence_length) {
            (Some(folder), _) => folder.replace('/', "_"),
            (None, Some(n)) => format!("seq{}", order / n + 1),
            (None, None) => "seq1".to_string(),
        };
        planned.push(Planned { image, camera: &model.cameras[&image.camera_id], frame: format!("{sequence}/{file}"), sequence, source });
    }
    if flat > 0 && flat < images.len() {
        warnings.push(format!("{flat} images sit at the image folder's top and the others in folders: the top ones form their own sequence{}", if cfg.sequence_length.is_some() { "s" } else { " seq1" }));
    }
    if let Some(clash) = find_duplicate(planned.iter().map(|p| p.frame.as_str())) {
        return Err(input_err(&cfg.model, None, format!("two images would both be written as {clash} (folders a/b and a_b?); rename one")));
    }

    let metres_per_unit = match &cfg.scale {
        Scale::Unknown => {
            warnings.push("no --scale or --scale-from: translations are in COLMAP's units, not metres (errors in m will be in those units)".into());
            None
        }
        Scale::MetresPerUnit(s) => Some(*s),
        Scale::FromPair(a, b, metres) => {
            let find = |name: &str| {
                model.images.iter().find(|i| i.name == name).ok_or_else(|| Error::Training(format!("--scale-from: image {name} is not in the model (give its name as COLMAP stores it, e.g. {})", model.images[0].name)))
            };
            let units = (find(a)?.pose().centre - find(b)?.pose().centre).length();
            if units.is_nan() || units <= 1e-12 {
                return Err(Error::Training(format!("--scale-from: images {a} and {b} have the same camera centre; pick two images apart")));
            }
            Some(metres / units)
        }
    };
    let scale = metres_per_unit.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::Training(format!("the scale must be a positive number of metres per unit, got {scale}")));
    }

    let mut sequences: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, p) in planned.iter().enumerate() {
        sequences.entry(p.sequence.clone()).or_default().push(i);
    }
    let test = test_frames(&cfg.test, &sequences, planned.len())?;
    warn_about_cameras(&model, &mut warnings);

    // Focal lengths refer to the camera's size; a frame stored at another size (an
    // undistorted or resized copy) gets its focal rescaled to the frame.
    let mut rescaled = 0;
    let mut focals = Vec::with_capacity(planned.len());
    // Training frames of each shape (their size at the paper's short side), for the warning below.
    let mut shapes: BTreeMap<(u32, u32), ShapeCount> = BTreeMap::new();
    for (i, p) in planned.iter().enumerate() {
        let (w, h) = image::image_dimensions(&p.source).map_err(|e| input_err(&p.source, None, format!("not a readable image: {e}")))?;
        if !test[i] {
            shapes.entry(super::preprocess::resized_size(w, h, super::preprocess::SHORT_SIDE)).or_insert((0, (w, h), p.image.name.as_str())).0 += 1;
        }
        let mut focal = p.camera.focal();
        if w as u64 != p.camera.width {
            focal *= w as f64 / p.camera.width as f64;
            rescaled += 1;
        }
        focals.push(focal);
    }
    if rescaled > 0 {
        warnings.push(format!("{rescaled} images are not the size of their camera: their focal lengths were scaled to the image width"));
    }
    if shapes.len() > 1 {
        let listed: Vec<String> = shapes.values().map(|(n, (w, h), first)| format!("{n} of {w}x{h} ({first} among them)")).collect();
        warnings.push(format!(
            "the training frames come in {} shapes: {}; `train` needs one (its mean image is per pixel) and refuses the scene as it is: rotate or crop them to one shape first (the keypoint baseline takes any)",
            shapes.len(),
            listed.join(", ")
        ));
    }

    std::fs::create_dir_all(&cfg.out).map_err(|e| input_err(&cfg.out, None, format!("cannot create: {e}")))?;
    for seq in sequences.keys() {
        let dir = cfg.out.join(seq);
        std::fs::create_dir_all(&dir).map_err(|e| input_err(&dir, None, format!("cannot create: {e}")))?;
    }
    // The pose files come last: an import cut short leaves none, so it can be run again.
    for (i, p) in planned.iter().enumerate() {
        place_frame(&p.source, &cfg.out.join(&p.frame), cfg.link)?;
        progress(i + 1, planned.len());
    }
    let poses: Vec<Pose> = planned.iter().map(|p| scaled(p.image.pose(), scale)).collect();
    let pick = |want_test: bool| -> Vec<(&str, Pose)> { (0..planned.len()).filter(|i| test[*i] == want_test).map(|i| (planned[i].frame.as_str(), poses[i])).collect() };
    super::cambridge::write_pose_file(&cfg.out.join("dataset_train.txt"), &pick(false))?;
    super::cambridge::write_pose_file(&cfg.out.join("dataset_test.txt"), &pick(true))?;
    let mut nvm = format!("NVM_V3\n\n{}\n", planned.len());
    for ((p, pose), focal) in planned.iter().zip(&poses).zip(&focals) {
        super::cambridge::nvm_camera_line(&mut nvm, &p.frame, *focal, pose);
    }
    nvm.push_str("\n0\n\n0\n");
    crate::fsutil::write_atomic(&cfg.out.join("reconstruction.nvm"), nvm.as_bytes())?;

    let count_test = test.iter().filter(|&&t| t).count();
    Ok(ImportSummary {
        scene: cfg.out.clone(),
        format: model.format,
        cameras: model.cameras.len(),
        points: model.points,
        train_frames: planned.len() - count_test,
        test_frames: count_test,
        sequences: sequences.iter().map(|(name, idx)| (name.clone(), idx.len(), test[idx[0]])).collect(),
        metres_per_unit,
        warnings,
    })
}

/// How many frames have one shape, one of their sizes on disk and one of their names.
type ShapeCount<'a> = (usize, (u32, u32), &'a str);

fn scaled(p: Pose, s: f64) -> Pose {
    Pose::new(p.centre * s, p.rotation)
}

fn find_duplicate<'a>(names: impl Iterator<Item = &'a str>) -> Option<&'a str> {
    let mut seen = std::collections::HashSet::new();
    names.into_iter().find(|n| !seen.insert(*n))
}

/// Which frames (by index) are test frames.
fn test_frames(split: &TestSplit, sequences: &BTreeMap<String, Vec<usize>>, frames: usize) -> Result<Vec<bool>> {
    let mut test = vec![false; frames];
    match split {
        TestSplit::Sequences(names) => {
            for name in names {
                let idx = sequences.get(name).ok_or_else(|| {
                    Error::Training(format!("--test-sequences: no sequence {name:?} (the sequences are {})", sequences.keys().cloned().collect::<Vec<_>>().join(", ")))
                })?;
                idx.iter().for_each(|&i| test[i] = true);
            }
        }
        TestSplit::Fraction(f) => {
            if !(f.is_finite() && *f > 0.0 && *f < 1.0) {
                return Err(Error::Training(format!("--test-fraction {f} must lie strictly between 0 and 1")));
            }
            let want = ((f * frames as f64).round() as usize).max(1);
            if sequences.len() > 1 {
                let mut taken = 0;
                // Whole sequences from the last, keeping at least one for training.
                for idx in sequences.values().rev().take(sequences.len() - 1) {
                    if taken >= want {
                        break;
                    }
                    idx.iter().for_each(|&i| test[i] = true);
                    taken += idx.len();
                }
            } else {
                let idx = sequences.values().next().expect("at least one image");
                if idx.len() < 2 {
                    return Err(Error::Training("one image cannot be split into training and test frames".into()));
                }
                idx[idx.len() - want.min(idx.len() - 1)..].iter().for_each(|&i| test[i] = true);
            }
        }
    }
    if test.iter().all(|&t| t) {
        return Err(Error::Training("every frame would be a test frame; keep at least one sequence for training".into()));
    }
    if !test.iter().any(|&t| t) {
        return Err(Error::Training("no frame would be a test frame".into()));
    }
    Ok(test)
}

/// Warnings for what the scene cannot represent: distortion (the frames are used as they
/// are), an off-centre principal point or unequal focals (the baseline assumes neither).
fn warn_about_cameras(model: &colmap::Model, warnings: &mut Vec<String>) {
    let used: std::collections::BTreeSet<u32> = model.images.iter().map(|i| i.camera_id).collect();
    for id in used {
        let cam = &model.cameras[&id];
        if let Some(k) = cam.distortion().iter().find(|k| **k != 0.0) {
            warnings.push(format!("camera {id} ({}) has radial distortion (k = {k}), which is ignored: the frames are used undistorted as they are", cam.model.name()));
        }
        let (cx, cy) = cam.principal_point();
        let (w, h) = (cam.width as f64, cam.height as f64);
        if (cx - w / 2.0).abs() > 0.02 * w || (cy - h / 2.0).abs() > 0.02 * h {
            warnings.push(format!("camera {id}: its principal point ({cx:.1}, {cy:.1}) is off the image centre ({:.1}, {:.1}); the keypoint baseline assumes the centre", w / 2.0, h / 2.0));
        }
        let (fx, fy) = cam.focals();
        if (fx - fy).abs() > 0.01 * fx.max(fy) {
            warnings.push(format!("camera {id}: fx {fx:.1} and fy {fy:.1} differ; their mean is the focal length written"));
        }
    }
}

/// Copies `from` to `to`, or links it (an absolute link, so the scene can move).
fn place_frame(from: &Path, to: &Path, link: bool) -> Result<()> {
    if to.exists() || to.symlink_metadata().is_ok() {
        std::fs::remove_file(to).map_err(|e| input_err(to, None, format!("cannot replace: {e}")))?;
    }
    let result = if link {
        let target = std::fs::canonicalize(from).map_err(|e| input_err(from, None, format!("cannot resolve: {e}")))?;
        symlink(&target, to)
    } else {
        std::fs::copy(from, to).map(|_| ())
    };
    result.map_err(|e| input_err(to, None, format!("cannot {} {}: {e}", if link { "link to" } else { "copy" }, from.display())))
}

#[cfg(unix)]
fn symlink(target: &Path, link: &Path) -> std::io::Result<()> {
    std::os::unix::fs::symlink(target, link)
}

#[cfg(not(unix))]
fn symlink(target: &Path, link: &Path) -> std::io::Result<()> {
    std::fs::copy(target, link).map(|_| ())
}

/// The summary as the command prints it.
pub fn summary_text(s: &ImportSummary) -> String {
    let mut out = format!(
        "imported a COLMAP {} model ({} cameras, {} 3D points) into {}\n",
        s.format,
        s.cameras,
        s.points,
        s.scene.display()
    );
    let _ = writeln!(out, "{} training frames, {} test frames; {}", s.train_frames, s.test_frames, match s.metres_per_unit {
        Some(m) => format!("{m:.6} metres per model unit"),
        None => "translations in COLMAP units".into(),
    });
    for (name, n, test) in &s.sequences {
        let _ = writeln!(out, "  {name:<20} {n:>6} frames  {}", if *test { "test" } else { "train" });
    }
    out
}
