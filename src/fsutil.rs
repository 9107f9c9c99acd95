//! File helpers: writes that never leave a half-written file behind.

use crate::error::{input_err, Result};
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to a temporary file beside `path`, syncs it, then renames it over `path`:
/// a crash leaves either the old file or the new one, never a truncated one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| input_err(dir, None, format!("cannot create folder: {e}")))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        input_err(path, None, format!("cannot write: {e}"))
    })
}

/// Opens (creating) a file that is only ever locked, never truncated: its text, where it
/// has one, names the holder.
pub fn open_lock_file(path: &Path) -> std::io::Result<std::fs::File> {
    std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(false).open(path)
}

/// An exclusive lock on the file `path` (created), held until the file is dropped. Taken
/// at once when free; otherwise `waiting` is called and the lock waited for. None where the
/// lock file cannot be created (a read-only folder): the caller goes on unlocked.
pub fn wait_for_lock(path: &Path, waiting: impl FnOnce()) -> Option<std::fs::File> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        let _ = std::fs::create_dir_all(dir);
    }
    let file = open_lock_file(path).ok()?;
    match file.try_lock() {
        Ok(()) => Some(file),
        Err(std::fs::TryLockError::WouldBlock) => {
            waiting();
            file.lock().ok().map(|()| file)
        }
        Err(std::fs::TryLockError::Error(_)) => None,
    }
}

/// Work whose result is kept on disk and that several processes may ask for at once (two
/// built-in jobs started together, seeds run side by side): `load` reads the kept result;
/// when there is none, the first process to take `lock` runs `make`, which keeps its
/// result, while the others wait (`waiting` says so) and then load what it kept instead
/// of doing the same work beside it, or over its files.
pub fn once_across_processes<T>(lock: &Path, mut load: impl FnMut() -> Option<T>, waiting: impl FnOnce(), make: impl FnOnce() -> Result<T>) -> Result<T> {
    if let Some(kept) = load() {
        return Ok(kept);
    }
    let _held = wait_for_lock(lock, waiting);
    if let Some(kept) = load() {
        return Ok(kept);
    }
    make()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A second asker waits for the first's result and takes it: `make` is not run again.
    #[test]
    fn a_second_asker_waits_and_loads_the_first_ones_result() {
        let dir = std::env::temp_dir().join(format!("rpnet-fsutil-once-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (lock, kept) = (dir.join("work.lock"), dir.join("result.txt"));
        let load = || std::fs::read_to_string(&kept).ok();
        let first = wait_for_lock(&lock, || panic!("the lock is free")).expect("a writable folder");
        let (at_lock, waited) = std::sync::mpsc::channel();
        let second = std::thread::spawn({
            let (lock, kept) = (lock.clone(), kept.clone());
            move || once_across_processes(&lock, || std::fs::read_to_string(&kept).ok(), move || at_lock.send(()).unwrap(), || Ok("made again".to_string()))
        });
        waited.recv().expect("the second asker waits for the lock");
        write_atomic(&kept, b"made once").unwrap();
        drop(first);
        assert_eq!(second.join().unwrap().unwrap(), "made once");
        // A kept result is loaded without the lock; with none, the asker makes it.
        let held = wait_for_lock(&lock, || panic!("free again")).unwrap();
        assert_eq!(once_across_processes(&lock, load, || panic!("a kept result needs no lock"), || Ok("no".into())).unwrap(), "made once");
        drop(held);
        std::fs::remove_file(&kept).unwrap();
        assert_eq!(once_across_processes(&lock, load, || panic!("free"), || Ok("made".to_string())).unwrap(), "made");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
