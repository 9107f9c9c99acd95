//! Fingerprints of what derived files and runs were made from: a scene's pose files (a run
//! is tied to the scene it trained on) and a split's frame files (the mean-image cache is
//! stale when a frame is replaced). FNV-1a, 64 bits: a guard against mix-ups, not against
//! an adversary.

use super::cambridge::{Frame, Split};
use crate::error::{input_err, Result};
use std::path::Path;

/// FNV-1a over everything fed to it.
#[derive(Debug, Clone, Copy)]
pub struct Fnv64(u64);

impl Default for Fnv64 {
    fn default() -> Fnv64 {
        Fnv64(0xcbf29ce484222325)
    }
}

impl Fnv64 {
    pub fn bytes(&mut self, bytes: &[u8]) -> &mut Fnv64 {
        self.0 = bytes.iter().fold(self.0, |h, b| (h ^ *b as u64).wrapping_mul(0x100000001b3));
        self
    }

    pub fn value(&self) -> u64 {
        self.0
    }

    /// Feeds a file's size and modification time, or nothing when it is missing (whoever
    /// reads it next says so): cheap stand-ins for its bytes.
    pub fn file_stamp(&mut self, path: &Path) -> &mut Fnv64 {
        if let Ok(meta) = std::fs::metadata(path) {
            let modified = meta.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos());
            self.bytes(&meta.len().to_le_bytes()).bytes(&modified.to_le_bytes());
        }
        self
    }

    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| input_err(path, None, format!("cannot read: {e}")))
}

/// The fingerprint of a scene: its two pose files, byte for byte (16 hex digits).
pub fn scene(root: &Path) -> Result<String> {
    let mut h = Fnv64::default();
    for split in [Split::Train, Split::Test] {
        h.bytes(&read(&root.join(split.file_name()))?).bytes(&[0]);
    }
    Ok(h.hex())
}

/// The fingerprint of a split's frames: its pose file and each listed image's size and
/// modification time (reading every image would cost as much as the mean itself). A
/// missing image counts as a change; whoever reads it next says which one it is.
pub fn frames(root: &Path, split: Split, frames: &[Frame]) -> Result<u64> {
    let mut h = Fnv64::default();
    h.bytes(&read(&root.join(split.file_name()))?);
    for f in frames {
        h.bytes(f.image.as_bytes()).file_stamp(&root.join(&f.image));
    }
    Ok(h.value())
}

/// Checks that the scene at `root` is the one with fingerprint `expected` (recorded by the
/// run `whose`); the error says how to point at the right one.
pub fn check_scene(root: &Path, expected: &str, whose: &str) -> Result<()> {
    if !root.is_dir() {
        return Err(input_err(
            root,
            None,
            format!("the scene {whose} was trained on is not there (moved or deleted?); give its folder with --scene DIR"),
        ));
    }
    let found = scene(root)?;
    if found != expected {
        return Err(input_err(
            root,
            None,
            format!(
                "not the scene {whose} was trained on: its pose files differ (fingerprint {found}, the run's {expected}); \
                 give the right folder with --scene DIR"
            ),
        ));
    }
    Ok(())
}
