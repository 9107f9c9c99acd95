//! Reading a COLMAP sparse model: `cameras`, `images` and `points3D`, in the text format
//! (`.txt`) or the binary one (`.bin`), as COLMAP's `model_converter` writes them.
//!
//! COLMAP's image pose is the world-to-camera rotation `R` (w-first quaternion) and the
//! translation `t` of `x_cam = R X + t`, the Cambridge convention but for storing `t`
//! instead of the centre `c = -R^T t`. Only the pinhole models this project's keypoint
//! baseline can use are accepted; their distortion is reported so the importer can warn.

use crate::error::{input_err, Result};
use crate::geometry::{quat_wxyz, Pose};
use glam::{DMat3, DQuat, DVec3};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The camera models accepted, with COLMAP's names and ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraModel {
    /// f, cx, cy
    SimplePinhole,
    /// fx, fy, cx, cy
    Pinhole,
    /// f, cx, cy, k
    SimpleRadial,
    /// f, cx, cy, k1, k2
    Radial,
}

/// Every model COLMAP defines: (id, name, parameter count). The binary format needs the
/// count of a model even to skip it; the others are named in the error.
const COLMAP_MODELS: [(i32, &str, usize); 11] = [
    (0, "SIMPLE_PINHOLE", 3),
    (1, "PINHOLE", 4),
    (2, "SIMPLE_RADIAL", 4),
    (3, "RADIAL", 5),
    (4, "OPENCV", 8),
    (5, "OPENCV_FISHEYE", 8),
    (6, "FULL_OPENCV", 12),
    (7, "FOV", 5),
    (8, "SIMPLE_RADIAL_FISHEYE", 4),
    (9, "RADIAL_FISHEYE", 5),
    (10, "THIN_PRISM_FISHEYE", 12),
];

const SUPPORTED: &str = "SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL and RADIAL are supported (undistort the images with `colmap image_undistorter` for other models)";

impl CameraModel {
    fn from_name(name: &str) -> std::result::Result<CameraModel, String> {
        match name {
            "SIMPLE_PINHOLE" => Ok(CameraModel::SimplePinhole),
            "PINHOLE" => Ok(CameraModel::Pinhole),
            "SIMPLE_RADIAL" => Ok(CameraModel::SimpleRadial),
            "RADIAL" => Ok(CameraModel::Radial),
            other if COLMAP_MODELS.iter().any(|m| m.1 == other) => Err(format!("camera model {other} is not supported: {SUPPORTED}")),
            other => Err(format!("unknown camera model {other:?}: {SUPPORTED}")),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            CameraModel::SimplePinhole => "SIMPLE_PINHOLE",
            CameraModel::Pinhole => "PINHOLE",
            CameraModel::SimpleRadial => "SIMPLE_RADIAL",
            CameraModel::Radial => "RADIAL",
        }
    }

    pub fn parameter_count(self) -> usize {
        COLMAP_MODELS.iter().find(|m| m.1 == self.name()).map(|m| m.2).expect("every accepted model is in the table")
    }
}

/// One camera (intrinsics shared by the images that name it).
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub id: u32,
    pub model: CameraModel,
    pub width: u64,
    pub height: u64,
    pub params: Vec<f64>,
}

impl Camera {
    /// The focal length in pixels (PINHOLE: the mean of fx and fy).
    pub fn focal(&self) -> f64 {
        match self.model {
            CameraModel::Pinhole => 0.5 * (self.params[0] + self.params[1]),
            _ => self.params[0],
        }
    }

    /// (fx, fy).
    pub fn focals(&self) -> (f64, f64) {
        match self.model {
            CameraModel::Pinhole => (self.params[0], self.params[1]),
            _ => (self.params[0], self.params[0]),
        }
    }

    /// The principal point (cx, cy) in pixels.
    pub fn principal_point(&self) -> (f64, f64) {
        match self.model {
            CameraModel::Pinhole => (self.params[2], self.params[3]),
            _ => (self.params[1], self.params[2]),
        }
    }

    /// The radial distortion coefficients (empty for the pinhole models).
    pub fn distortion(&self) -> &[f64] {
        match self.model {
            CameraModel::SimpleRadial => &self.params[3..4],
            CameraModel::Radial => &self.params[3..5],
            _ => &[],
        }
    }
}

/// One registered image.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub id: u32,
    /// World-to-camera rotation (unit quaternion).
    pub rotation: DQuat,
    /// `t` of `x_cam = R X + t`, in the model's units.
    pub translation: DVec3,
    pub camera_id: u32,
    /// The path relative to the image folder, as COLMAP stores it (`/` separated).
    pub name: String,
    /// Where it was listed: file and 1-based line (text) or 1-based entry (binary).
    pub source: (PathBuf, usize),
}

impl Image {
    /// The pose in the Cambridge convention: centre `c = -R^T t`, the same rotation.
    pub fn pose(&self) -> Pose {
        let r = DMat3::from_quat(self.rotation);
        Pose::new(-(r.transpose() * self.translation), self.rotation)
    }

    /// An error about this image naming where it was listed: FILE:LINE in a text model,
    /// "entry N" of a binary one (which has no lines).
    pub fn error(&self, detail: impl Into<String>) -> crate::Error {
        let (file, n) = &self.source;
        let e = input_err(file, Some(*n), detail);
        if file.extension().is_some_and(|x| x == "bin") {
            reword_entry(e, *n)
        } else {
            e
        }
    }
}

/// A sparse model: its cameras by id, its images in the file's order, and the number of
/// 3D points (read and checked, not kept: a scene needs none).
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub cameras: BTreeMap<u32, Camera>,
    pub images: Vec<Image>,
    pub points: usize,
    /// "text" or "binary".
    pub format: &'static str,
}

/// Reads the model in `dir`: the text files when `cameras.txt` is there, else the binary ones.
pub fn read_model(dir: &Path) -> Result<Model> {
    if !dir.is_dir() {
        return Err(input_err(dir, None, "is not a folder (expected a COLMAP sparse model: cameras, images and points3D, .txt or .bin)"));
    }
    let model = if dir.join("cameras.txt").exists() {
        let cameras = read_cameras_txt(&dir.join("cameras.txt"))?;
        let images = read_images_txt(&dir.join("images.txt"))?;
        let points = count_points_txt(&dir.join("points3D.txt"))?;
        Model { cameras, images, points, format: "text" }
    } else if dir.join("cameras.bin").exists() {
        let cameras = read_cameras_bin(&dir.join("cameras.bin"))?;
        let images = read_images_bin(&dir.join("images.bin"))?;
        let points = count_points_bin(&dir.join("points3D.bin"))?;
        Model { cameras, images, points, format: "binary" }
    } else {
        return Err(input_err(dir, None, "holds neither cameras.txt nor cameras.bin (expected a COLMAP sparse model, e.g. sparse/0)"));
    };
    for image in &model.images {
        if !model.cameras.contains_key(&image.camera_id) {
            return Err(image.error(format!("image {} names camera {}, which the cameras file does not define", image.name, image.camera_id)));
        }
    }
    let mut names = std::collections::HashSet::new();
    if let Some(dup) = model.images.iter().find(|i| !names.insert(i.name.as_str())) {
        return Err(dup.error(format!("image {} is listed twice", dup.name)));
    }
    if model.images.is_empty() {
        return Err(input_err(&dir.join(if model.format == "text" { "images.txt" } else { "images.bin" }), None, "lists no registered image"));
    }
    Ok(model)
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| input_err(path, None, format!("cannot read: {e}")))
}

fn number<T: std::str::FromStr>(text: &str, what: &str, path: &Path, line: usize) -> Result<T> {
    text.parse().map_err(|_| input_err(path, Some(line), format!("{what} is not a number: {text:?}")))
}

/// The lines that are not comments, with their 1-based numbers; blank lines kept (an
/// image's second line, its 2D points, may be blank).
fn content_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.starts_with('#'))
}

fn camera(id: u32, model: CameraModel, width: u64, height: u64, params: Vec<f64>, path: &Path, line: usize) -> Result<Camera> {
    if params.len() != model.parameter_count() {
        return Err(input_err(path, Some(line), format!("camera {id}: {} takes {} parameters, found {}", model.name(), model.parameter_count(), params.len())));
    }
    if width == 0 || height == 0 {
        return Err(input_err(path, Some(line), format!("camera {id}: its size {width}x{height} is empty")));
    }
    if let Some(bad) = params.iter().find(|p| !p.is_finite()) {
        return Err(input_err(path, Some(line), format!("camera {id}: parameter {bad} is not finite")));
    }
    let cam = Camera { id, model, width, height, params };
    let (fx, fy) = cam.focals();
    if !(fx > 0.0 && fy > 0.0) {
        return Err(input_err(path, Some(line), format!("camera {id}: the focal length must be positive, got {fx} / {fy}")));
    }
    Ok(cam)
}

fn read_cameras_txt(path: &Path) -> Result<BTreeMap<u32, Camera>> {
    let text = read_text(path)?;
    let mut cameras = BTreeMap::new();
    for (line, l) in content_lines(&text).filter(|(_, l)| !l.is_empty()) {
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() < 4 {
            return Err(input_err(path, Some(line), "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]"));
        }
        let id: u32 = number(f[0], "the camera id", path, line)?;
        let model = CameraModel::from_name(f[1]).map_err(|e| input_err(path, Some(line), e))?;
        let (width, height) = (number(f[2], "the width", path, line)?, number(f[3], "the height", path, line)?);
        let params = f[4..].iter().map(|p| number(p, "a camera parameter", path, line)).collect::<Result<Vec<f64>>>()?;
        if cameras.insert(id, camera(id, model, width, height, params, path, line)?).is_some() {
            return Err(input_err(path, Some(line), format!("camera {id} is defined twice")));
        }
    }
    Ok(cameras)
}

fn unit_quaternion(w: f64, x: f64, y: f64, z: f64, path: &Path, line: usize) -> Result<DQuat> {
    let q = quat_wxyz(w, x, y, z);
    let l = q.length();
    if !(l.is_finite() && l > 1e-9) {
        return Err(input_err(path, Some(line), format!("the rotation quaternion ({w}, {x}, {y}, {z}) is zero or not finite")));
    }
    Ok(q / l)
}

fn read_images_txt(path: &Path) -> Result<Vec<Image>> {
    let text = read_text(path)?;
    let mut images = Vec::new();
    let mut lines = content_lines(&text);
    while let Some((line, l)) = lines.next() {
        if l.is_empty() {
            continue;
        }
        // IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME (the name may hold spaces).
        let f: Vec<&str> = l.splitn(10, char::is_whitespace).collect();
        if f.len() < 10 || f[9].trim().is_empty() {
            return Err(input_err(path, Some(line), "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, then a line of 2D points"));
        }
        let v: Vec<f64> = f[1..8].iter().map(|x| number(x, "a pose number", path, line)).collect::<Result<_>>()?;
        if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
            return Err(input_err(path, Some(line), format!("pose number {bad} is not finite")));
        }
        images.push(Image {
            id: number(f[0], "the image id", path, line)?,
            rotation: unit_quaternion(v[0], v[1], v[2], v[3], path, line)?,
            translation: DVec3::new(v[4], v[5], v[6]),
            camera_id: number(f[8], "the camera id", path, line)?,
            name: f[9].trim().replace('\\', "/"),
            source: (path.to_path_buf(), line),
        });
        // Its 2D points: not needed.
        lines.next();
    }
    Ok(images)
}

fn count_points_txt(path: &Path) -> Result<usize> {
    let text = read_text(path)?;
    let mut n = 0;
    for (line, l) in content_lines(&text).filter(|(_, l)| !l.is_empty()) {
        // POINT3D_ID X Y Z R G B ERROR TRACK[]
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() < 8 {
            return Err(input_err(path, Some(line), "expected POINT3D_ID X Y Z R G B ERROR TRACK[]"));
        }
        for x in &f[1..4] {
            let v: f64 = number(x, "a point coordinate", path, line)?;
            if !v.is_finite() {
                return Err(input_err(path, Some(line), format!("point coordinate {v} is not finite")));
            }
        }
        n += 1;
    }
    Ok(n)
}

/// Little-endian reads from a binary model file; running out of bytes names the file and
/// the entry being read.
struct Bytes<'a> {
    path: &'a Path,
    buf: &'a [u8],
    pos: usize,
    entry: usize,
}

impl<'a> Bytes<'a> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N]> {
        let end = self.pos + N;
        let slice = self.buf.get(self.pos..end).ok_or_else(|| self.truncated())?;
        self.pos = end;
        Ok(slice.try_into().expect("N bytes"))
    }

    fn truncated(&self) -> crate::Error {
        input_err(self.path, None, format!("truncated: it ends inside entry {} (at byte {} of {})", self.entry, self.pos, self.buf.len()))
    }

    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn i32(&mut self) -> Result<i32> {
        Ok(i32::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    fn skip(&mut self, n: u64) -> Result<()> {
        let end = usize::try_from(n).ok().and_then(|n| self.pos.checked_add(n)).filter(|&e| e <= self.buf.len()).ok_or_else(|| self.truncated())?;
        self.pos = end;
        Ok(())
    }
    /// A NUL-terminated string.
    fn cstr(&mut self) -> Result<String> {
        let rest = &self.buf[self.pos..];
        let len = rest.iter().position(|&b| b == 0).ok_or_else(|| self.truncated())?;
        let s = std::str::from_utf8(&rest[..len]).map_err(|_| input_err(self.path, None, format!("entry {}: the image name is not UTF-8", self.entry)))?.to_string();
        self.pos += len + 1;
        Ok(s)
    }
    /// An entry count, refused when the file could not hold that many entries of `min_size` bytes.
    fn count(&mut self, min_size: u64) -> Result<u64> {
        let n = self.u64()?;
        if n.saturating_mul(min_size) > (self.buf.len() - self.pos) as u64 {
            return Err(input_err(self.path, None, format!("says it holds {n} entries, more than its {} bytes can (a truncated or foreign file?)", self.buf.len())));
        }
        Ok(n)
    }
    fn finish(&self) -> Result<()> {
        if self.pos != self.buf.len() {
            return Err(input_err(self.path, None, format!("{} bytes are left after its last entry (not a COLMAP model file?)", self.buf.len() - self.pos)));
        }
        Ok(())
    }
}

fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| input_err(path, None, format!("cannot read: {e}")))
}

fn read_cameras_bin(path: &Path) -> Result<BTreeMap<u32, Camera>> {
    let buf = read_bytes(path)?;
    let mut b = Bytes { path, buf: &buf, pos: 0, entry: 0 };
    let n = b.count(24)?;
    let mut cameras = BTreeMap::new();
    for entry in 1..=n as usize {
        b.entry = entry;
        let id = b.u32()?;
        let model_id = b.i32()?;
        let (width, height) = (b.u64()?, b.u64()?);
        let (_, name, count) = *COLMAP_MODELS.iter().find(|m| m.0 == model_id).ok_or_else(|| input_err(path, None, format!("entry {entry}: unknown camera model id {model_id}: {SUPPORTED}")))?;
        let params = (0..count).map(|_| b.f64()).collect::<Result<Vec<f64>>>()?;
        let model = CameraModel::from_name(name).map_err(|e| input_err(path, None, format!("entry {entry} (camera {id}): {e}")))?;
        let cam = camera(id, model, width, height, params, path, entry).map_err(|e| reword_entry(e, entry))?;
        if cameras.insert(id, cam).is_some() {
            return Err(input_err(path, None, format!("entry {entry}: camera {id} is defined twice")));
        }
    }
    b.finish()?;
    Ok(cameras)
}

/// Errors of the shared checks name a line; in a binary file that number is the entry.
fn reword_entry(e: crate::Error, entry: usize) -> crate::Error {
    match e {
        crate::Error::Input { file, line: Some(_), detail } => crate::Error::Input { file, line: None, detail: format!("entry {entry}: {detail}") },
        other => other,
    }
}

fn read_images_bin(path: &Path) -> Result<Vec<Image>> {
    let buf = read_bytes(path)?;
    let mut b = Bytes { path, buf: &buf, pos: 0, entry: 0 };
    let n = b.count(77)?;
    let mut images = Vec::with_capacity(n as usize);
    for entry in 1..=n as usize {
        b.entry = entry;
        let id = b.u32()?;
        let v: Vec<f64> = (0..7).map(|_| b.f64()).collect::<Result<_>>()?;
        let camera_id = b.u32()?;
        let name = b.cstr()?.replace('\\', "/");
        let points = b.u64()?;
        b.skip(points.saturating_mul(24))?;
        if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
            return Err(input_err(path, None, format!("entry {entry} (image {name}): pose number {bad} is not finite")));
        }
        let rotation = unit_quaternion(v[0], v[1], v[2], v[3], path, entry).map_err(|e| reword_entry(e, entry))?;
        images.push(Image { id, rotation, translation: DVec3::new(v[4], v[5], v[6]), camera_id, name, source: (path.to_path_buf(), entry) });
    }
    b.finish()?;
    Ok(images)
}

fn count_points_bin(path: &Path) -> Result<usize> {
    let buf = read_bytes(path)?;
    let mut b = Bytes { path, buf: &buf, pos: 0, entry: 0 };
    let n = b.count(51)?;
    for entry in 1..=n as usize {
        b.entry = entry;
        let _id = b.u64()?;
        for _ in 0..3 {
            let v = b.f64()?;
            if !v.is_finite() {
                return Err(input_err(path, None, format!("entry {entry}: point coordinate {v} is not finite")));
            }
        }
        b.skip(3)?; // colour
        let _error = b.f64()?;
        let track = b.u64()?;
        b.skip(track.saturating_mul(8))?;
    }
    b.finish()?;
    Ok(n as usize)
}

/// Writes a model in COLMAP's text format (with no 2D points or 3D points): what the
/// tests round-trip, and a way to hand this project's scenes to COLMAP.
pub fn write_model_txt(dir: &Path, cameras: &[Camera], images: &[Image]) -> Result<()> {
    use std::fmt::Write as _;
    std::fs::create_dir_all(dir).map_err(|e| input_err(dir, None, format!("cannot create: {e}")))?;
    let mut c = String::from("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
    for cam in cameras {
        let params: Vec<String> = cam.params.iter().map(|p| format!("{p}")).collect();
        let _ = writeln!(c, "{} {} {} {} {}", cam.id, cam.model.name(), cam.width, cam.height, params.join(" "));
    }
    let mut i = String::from("# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n");
    for im in images {
        let (q, t) = (im.rotation, im.translation);
        let _ = writeln!(i, "{} {} {} {} {} {} {} {} {} {}\n", im.id, q.w, q.x, q.y, q.z, t.x, t.y, t.z, im.camera_id, im.name);
    }
    for (name, text) in [("cameras.txt", c), ("images.txt", i), ("points3D.txt", "# 3D point list (none)\n".to_string())] {
        crate::fsutil::write_atomic(&dir.join(name), text.as_bytes())?;
    }
    Ok(())
}
