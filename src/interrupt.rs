//! Ctrl-C (or SIGTERM) during training: the run keeps its place. While a training loop
//! runs (`TrainingLoop`) past its first step, the binary's signal handler (main.rs) only
//! asks for a stop (`take_signal`); the loop sees it between steps (`requested`), writes a
//! checkpoint at the step it reached and returns `Error::Interrupted`. During a start's
//! first step (on a new machine a minute of compiling) a stop would keep nothing that is
//! not kept already (the run's last checkpoint is where the step began; the kernels
//! compiled so far are in the shader cache), so the process ends at once, saying so.
//! Outside training the signal ends the process as it always would (a render or a keypoint
//! row has nothing to save). A second signal ends the process at once.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Training loops past their first step (the replicas' threads share their trainer's),
/// and those still in it.
static SECTIONS: AtomicUsize = AtomicUsize::new(0);
static FIRST_STEPS: AtomicUsize = AtomicUsize::new(0);
static REQUESTED: AtomicBool = AtomicBool::new(false);

/// What a Ctrl-C or SIGTERM means now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// Taken as a stop request: training stops after the step under way.
    Stop,
    /// A training start's first step: ending now loses nothing (say so, then end).
    NothingToKeep,
    /// No training: the signal's default.
    Default,
}

/// A training loop while it lives: in its first step until `first_step_done`, stoppable
/// from then on (each phase counted where `take_signal` looks).
pub struct TrainingLoop {
    past_first_step: bool,
}

impl TrainingLoop {
    pub fn start() -> TrainingLoop {
        FIRST_STEPS.fetch_add(1, Ordering::SeqCst);
        TrainingLoop { past_first_step: false }
    }

    /// From here a signal is a stop request (counted as stoppable before the first step's
    /// count goes, so no moment has neither).
    pub fn first_step_done(&mut self) {
        if !self.past_first_step {
            SECTIONS.fetch_add(1, Ordering::SeqCst);
            FIRST_STEPS.fetch_sub(1, Ordering::SeqCst);
            self.past_first_step = true;
        }
    }
}

impl Drop for TrainingLoop {
    fn drop(&mut self) {
        let phase = if self.past_first_step { &SECTIONS } else { &FIRST_STEPS };
        phase.fetch_sub(1, Ordering::SeqCst);
    }
}

/// For the signal handler (async-signal-safe: atomics only): a stop request where a
/// stoppable section takes one (then recorded), else whether ending loses anything.
pub fn take_signal() -> Signal {
    if SECTIONS.load(Ordering::SeqCst) > 0 {
        REQUESTED.store(true, Ordering::SeqCst);
        return Signal::Stop;
    }
    if FIRST_STEPS.load(Ordering::SeqCst) > 0 {
        return Signal::NothingToKeep;
    }
    Signal::Default
}

/// Whether a stop was asked for; the request is consumed.
pub fn requested() -> bool {
    REQUESTED.swap(false, Ordering::SeqCst)
}

/// Asks for a stop as the handler would (tests, and callers that stop a run themselves).
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}
