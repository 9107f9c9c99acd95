//! Reading a Cambridge Landmarks scene folder: `dataset_train.txt` / `dataset_test.txt`
//! (three header lines, then `seqN/frameNNNNN.png X Y Z W P Q R`), and the per-image focal
//! lengths of `reconstruction.nvm`.

use crate::error::{input_err, Error, Result};
use crate::geometry::{quat_wxyz, Pose};
use glam::DVec3;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// One labelled image.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Path relative to the scene folder, e.g. `seq2/frame00008.png`.
    pub image: String,
    /// The sequence folder, e.g. `seq2`.
    pub sequence: String,
    pub pose: Pose,
    /// Where the frame was listed (pose file and 1-based line), for error messages.
    pub source: Option<(PathBuf, usize)>,
}

impl Frame {
    /// " (listed at FILE:LINE)" when known, to append to an error about this frame.
    pub fn listed_at(&self) -> String {
        listed_at(&self.source)
    }
}

/// " (listed at FILE:LINE)" for a (file, line) source, empty when unknown.
pub(crate) fn listed_at(source: &Option<(PathBuf, usize)>) -> String {
    source.as_ref().map(|(f, l)| format!(" (listed at {}:{l})", f.display())).unwrap_or_default()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    Train,
    Test,
}

impl Split {
    pub fn file_name(self) -> &'static str {
        match self {
            Split::Train => "dataset_train.txt",
            Split::Test => "dataset_test.txt",
        }
    }
}

/// A scene folder with its parsed pose files.
#[derive(Debug, Clone)]
pub struct Scene {
    pub root: PathBuf,
    pub train: Vec<Frame>,
    pub test: Vec<Frame>,
}

impl Scene {
    /// Reads both pose files of a scene folder (images are not touched).
    pub fn open(root: &Path) -> Result<Scene> {
        if !root.is_dir() {
            return Err(input_err(root, None, "not a scene folder (expected dataset_train.txt and dataset_test.txt inside)"));
        }
        Ok(Scene {
            root: root.to_path_buf(),
            train: read_pose_file(&root.join(Split::Train.file_name()))?,
            test: read_pose_file(&root.join(Split::Test.file_name()))?,
        })
    }

    pub fn frames(&self, split: Split) -> &[Frame] {
        match split {
            Split::Train => &self.train,
            Split::Test => &self.test,
        }
    }

    pub fn image_path(&self, frame: &Frame) -> PathBuf {
        self.root.join(&frame.image)
    }

    /// The name of the scene (its folder name).
    pub fn name(&self) -> String {
        self.root.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into())
    }
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| input_err(path, None, format!("cannot read: {e}")))
}

/// The sequence folder of a relative image path (`seq2/frame00008.png` -> `seq2`).
pub fn sequence_of(image: &str) -> Option<&str> {
    let (seq, file) = image.rsplit_once('/')?;
    (!seq.is_empty() && !file.is_empty()).then(|| seq.rsplit('/').next().unwrap_or(seq))
}

/// Parses one `X Y Z W P Q R` pose from seven fields; the quaternion is normalised (real
/// files hold rows with |q| up to 2).
pub fn parse_pose(fields: &[&str], file: &Path, line: usize) -> Result<Pose> {
    let mut v = [0.0f64; 7];
    for (i, (slot, text)) in v.iter_mut().zip(fields).enumerate() {
        *slot = text.parse::<f64>().map_err(|_| {
            let name = ["X", "Y", "Z", "W", "P", "Q", "R"][i];
            input_err(file, Some(line), format!("field {name} is not a number: {text:?}"))
        })?;
        if !slot.is_finite() {
            return Err(input_err(file, Some(line), format!("field {} is not finite: {text:?}", i + 1)));
        }
    }
    let q = quat_wxyz(v[3], v[4], v[5], v[6]);
    // Finite components can still overflow the norm (1e200), and normalising would then
    // turn the rotation into zeros or NaN.
    if !q.length().is_finite() {
        return Err(input_err(file, Some(line), "the quaternion's norm overflows (its components are too large)"));
    }
    if q.length() < 1e-9 {
        return Err(input_err(file, Some(line), "the quaternion is zero"));
    }
    Ok(Pose::new(DVec3::new(v[0], v[1], v[2]), q.normalize()))
}

/// An image path and seven numbers.
fn looks_like_pose(line: &str) -> bool {
    let fields: Vec<&str> = line.split_whitespace().collect();
    fields.len() == 8 && fields[1..].iter().all(|f| f.parse::<f64>().is_ok())
}

/// Reads a `dataset_*.txt` pose file. Every bad line is an error naming the file and line.
pub fn read_pose_file(path: &Path) -> Result<Vec<Frame>> {
    let text = read_text(path)?;
    let mut frames = Vec::new();
    let mut lines = 0;
    for (i, raw) in text.lines().enumerate() {
        lines += 1;
        let line = i + 1;
        if line <= 3 {
            // "Visual Landmark Dataset V1", the column names, a blank line. A header line
            // that reads as a pose means the header is missing: skipping it would lose a frame.
            if looks_like_pose(raw) {
                return Err(input_err(
                    path,
                    Some(line),
                    "reads as a pose, but the first three lines of a pose file are its header (\"Visual Landmark Dataset V1\", the column names, a blank line): is the header missing?",
                ));
            }
            continue;
        }
        let raw = raw.trim();
        if raw.is_empty() {
            continue;
        }
        let fields: Vec<&str> = raw.split_whitespace().collect();
        if fields.len() != 8 {
            return Err(input_err(path, Some(line), format!("expected an image path and 7 numbers, found {} fields", fields.len())));
        }
        let image = fields[0].to_string();
        let sequence = sequence_of(&image)
            .ok_or_else(|| input_err(path, Some(line), format!("image path {image:?} has no sequence folder (seqN/frameNNNNN.png)")))?
            .to_string();
        frames.push(Frame { image, sequence, pose: parse_pose(&fields[1..], path, line)?, source: Some((path.to_path_buf(), line)) });
    }
    if lines < 3 {
        return Err(input_err(path, None, "empty or truncated: expected three header lines and then one image per line"));
    }
    if frames.is_empty() {
        return Err(input_err(path, None, "no images listed after the three header lines"));
    }
    Ok(frames)
}

/// Per-image focal lengths (pixels of the frames) from an NVM_V3 reconstruction, keyed by
/// the image path with the `.png` extension the frames use (NVM names end in `.jpg`).
pub fn read_nvm_focals(path: &Path) -> Result<HashMap<String, f64>> {
    let text = read_text(path)?;
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    match lines.next() {
        Some((_, h)) if h.starts_with("NVM_V3") => {}
        _ => return Err(input_err(path, Some(1), "not an NVM_V3 file (first line must be NVM_V3)")),
    }
    let (count_line, count) = lines
        .by_ref()
        .find(|(_, l)| !l.is_empty())
        .ok_or_else(|| input_err(path, None, "missing the camera count"))?;
    let count: usize = count.parse().map_err(|_| input_err(path, Some(count_line), format!("camera count is not a number: {count:?}")))?;
    let mut focals = HashMap::with_capacity(count);
    for _ in 0..count {
        let (line, text) = lines.next().ok_or_else(|| input_err(path, None, format!("file ends before its {count} cameras")))?;
        let fields: Vec<&str> = text.split_whitespace().collect();
        if fields.len() < 2 {
            return Err(input_err(path, Some(line), "expected `<name> <focal> <qw qx qy qz> <cx cy cz> <k> 0`"));
        }
        let focal: f64 = fields[1].parse().map_err(|_| input_err(path, Some(line), format!("focal length is not a number: {:?}", fields[1])))?;
        if !(focal.is_finite() && focal > 0.0) {
            return Err(input_err(path, Some(line), format!("focal length must be positive, got {focal}")));
        }
        let name = fields[0].replace('\\', "/");
        // The Cambridge frames are PNGs of the reconstruction's JPEGs; an imported scene
        // keeps its JPEGs. Both names find the camera.
        if let Some(stem) = name.strip_suffix(".jpg") {
            focals.insert(format!("{stem}.png"), focal);
        }
        focals.insert(name, focal);
    }
    Ok(focals)
}

/// Writes a pose file: the three header lines, then `IMAGE X Y Z W P Q R` per frame, with
/// enough digits that a pose read back is the pose written to 1e-10.
pub fn write_pose_file(path: &Path, frames: &[(&str, Pose)]) -> Result<()> {
    use std::fmt::Write as _;
    let mut out = String::from("Visual Landmark Dataset V1\nImageFile, Camera Position [X Y Z W P Q R]\n\n");
    for (image, p) in frames {
        let q = crate::geometry::wxyz(p.rotation);
        let _ = writeln!(out, "{image} {:.10} {:.10} {:.10} {:.12} {:.12} {:.12} {:.12}", p.centre.x, p.centre.y, p.centre.z, q[0], q[1], q[2], q[3]);
    }
    crate::fsutil::write_atomic(path, out.as_bytes())
}

/// One camera line of an NVM_V3 file: `name focal qw qx qy qz cx cy cz k 0` (the name's
/// `.png` as `.jpg`, as the Cambridge reconstructions name their images).
pub fn nvm_camera_line(out: &mut String, image: &str, focal: f64, p: &Pose) {
    use std::fmt::Write as _;
    let (q, c) = (crate::geometry::wxyz(p.rotation), p.centre);
    let name = image.replace(".png", ".jpg");
    let _ = writeln!(out, "{name}\t{focal:.6} {:.9} {:.9} {:.9} {:.9} {:.6} {:.6} {:.6} 0 0", q[0], q[1], q[2], q[3], c.x, c.y, c.z);
}

/// The focal length of one frame from an NVM map, with a clear error when it is missing.
pub fn focal_of(focals: &HashMap<String, f64>, nvm: &Path, image: &str) -> Result<f64> {
    focals.get(image).copied().ok_or_else(|| Error::Input {
        file: nvm.display().to_string(),
        line: None,
        detail: format!("no camera for image {image}"),
    })
}
