//! One error type for the library: every failure names what went wrong in words a user can act on.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An op was given tensors whose shapes do not fit together.
    Shape { op: &'static str, detail: String },
    /// A tensor or binding is larger than the device allows.
    TooLarge { what: String, bytes: u64, limit_name: &'static str, limit: u64 },
    /// The device could not be created, a map failed, ...
    Device(String),
    /// The adapter asked for (--device, RPNET_DEVICE) is not there: the caller's choice is
    /// wrong, not the device.
    NoSuchAdapter(String),
    /// Misuse of the autograd tape (unknown variable, backward from a non-scalar, ...).
    Tape(String),
    /// A file that could not be read or parsed: where, and what was wrong.
    Input { file: String, line: Option<usize>, detail: String },
    /// Values that must be finite are not (a diverged model's parameters): what and where.
    NonFinite(String),
    /// A training run that cannot go on (a loss that diverged, a batch that does not fit).
    Training(String),
    /// Training stopped on request (Ctrl-C) after `step`, its checkpoint written in `run`.
    Interrupted { run: std::path::PathBuf, step: u64, steps: u64 },
}

pub type Result<T> = std::result::Result<T, Error>;

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Shape { op, detail } => write!(f, "{op}: shape mismatch: {detail}"),
            Error::TooLarge { what, bytes, limit_name, limit } => write!(
                f,
                "{what} needs {bytes} bytes ({:.1} MiB) but the device limit {limit_name} is {limit} bytes ({:.1} MiB)",
                *bytes as f64 / 1048576.0,
                *limit as f64 / 1048576.0
            ),
            Error::Device(msg) | Error::NoSuchAdapter(msg) => write!(f, "device: {msg}"),
            Error::Tape(msg) => write!(f, "autograd tape: {msg}"),
            Error::Input { file, line: Some(line), detail } => write!(f, "{file}:{line}: {detail}"),
            Error::Input { file, line: None, detail } => write!(f, "{file}: {detail}"),
            Error::NonFinite(msg) => write!(f, "non-finite values: {msg}"),
            Error::Training(msg) => write!(f, "training: {msg}"),
            Error::Interrupted { run, step, steps } => write!(f, "interrupted after step {step} of {steps}: {} holds the run at that step", run.join("last.safetensors").display()),
        }
    }
}

impl std::error::Error for Error {}

/// An input error about `file` (at `line`, 1-based, when known).
pub fn input_err(file: &std::path::Path, line: Option<usize>, detail: impl Into<String>) -> Error {
    Error::Input { file: file.display().to_string(), line, detail: detail.into() }
}

/// Shorthand for building a shape error inside an op's checks.
pub(crate) fn shape_err<T>(op: &'static str, detail: impl Into<String>) -> Result<T> {
    Err(Error::Shape { op, detail: detail.into() })
}
