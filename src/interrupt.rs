//! Ctrl-C (or SIGTERM) during training: the run keeps its place. While a stoppable section
//! runs (`Stoppable`, around the training loop), the binary's signal handler (main.rs)
//! only asks for a stop (`take_signal`); the loop sees it between steps (`requested`),
//! writes a checkpoint at the step it reached and returns `Error::Interrupted`. Outside
//! such a section the signal ends the process as it always would (a render or a keypoint
//! row has nothing to save). A second signal ends the process at once.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Stoppable sections running now (the replicas' threads share their trainer's).
static SECTIONS: AtomicUsize = AtomicUsize::new(0);
static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Marks a stoppable section while it lives.
pub struct Stoppable(());

impl Stoppable {
    #[allow(clippy::new_without_default)]
    pub fn new() -> Stoppable {
        SECTIONS.fetch_add(1, Ordering::SeqCst);
        Stoppable(())
    }
}

impl Drop for Stoppable {
    fn drop(&mut self) {
        SECTIONS.fetch_sub(1, Ordering::SeqCst);
    }
}

/// For the signal handler (async-signal-safe: two atomics): true when a stoppable section
/// takes the signal as a stop request, false when the process should end as the signal's
/// default would.
pub fn take_signal() -> bool {
    if SECTIONS.load(Ordering::SeqCst) == 0 {
        return false;
    }
    REQUESTED.store(true, Ordering::SeqCst);
    true
}

/// Whether a stop was asked for; the request is consumed.
pub fn requested() -> bool {
    REQUESTED.swap(false, Ordering::SeqCst)
}

/// Asks for a stop as the handler would (tests, and callers that stop a run themselves).
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}
