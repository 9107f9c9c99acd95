//! One small worker pool for the CPU-parallel jobs (rendering a scene, the mean image, the
//! baseline's features and pairs): scoped threads pulling indices from a shared counter,
//! so uneven items balance themselves, and the first error stops the rest.

use crate::error::{Error, Result};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// The default number of workers: one per core the process may use.
pub fn default_count() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Runs `f(i)` for i in 0..n on `workers` threads, in any order; the results come back in
/// index order, or the first error (items not yet started are skipped after it).
pub fn parallel_map<T: Send>(n: usize, workers: usize, f: impl Fn(usize) -> Result<T> + Sync) -> Result<Vec<T>> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<T>>> = Mutex::new((0..n).map(|_| None).collect());
    let failure: Mutex<Option<Error>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..workers.clamp(1, n.max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n || failure.lock().unwrap().is_some() {
                    return;
                }
                match f(i) {
                    Ok(v) => results.lock().unwrap()[i] = Some(v),
                    Err(e) => {
                        failure.lock().unwrap().get_or_insert(e);
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().unwrap() {
        return Err(e);
    }
    Ok(results.into_inner().unwrap().into_iter().map(|v| v.expect("every index ran")).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_keep_index_order() {
        let squares = parallel_map(100, 3, |i| Ok(i * i)).unwrap();
        assert_eq!(squares, (0..100).map(|i| i * i).collect::<Vec<_>>());
        assert!(parallel_map(0, 4, Ok).unwrap().is_empty());
    }

    #[test]
    fn the_first_error_is_returned() {
        let ran = AtomicUsize::new(0);
        let err = parallel_map(1000, 2, |i| {
            ran.fetch_add(1, Ordering::Relaxed);
            if i == 3 {
                Err(Error::Training("item 3 failed".into()))
            } else {
                Ok(i)
            }
        })
        .unwrap_err();
        assert!(err.to_string().contains("item 3 failed"), "{err}");
        assert!(ran.load(Ordering::Relaxed) < 1000, "items after the error still ran");
    }
}
