//! One error type for the library: every failure names what went wrong in words a user can act on.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An op was given tensors whose shapes do not fit together.
    Shape { op: &'static str, detail: String },
    /// A tensor or binding is larger than the device allows.
    TooLarge { what: String, bytes: u64, limit_name: &'static str, limit: u64 },
    /// No adapter matched, the device could not be created, a map failed, ...
    Device(String),
    /// Misuse of the autograd tape (unknown variable, backward from a non-scalar, ...).
    Tape(String),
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
            Error::Device(msg) => write!(f, "device: {msg}"),
            Error::Tape(msg) => write!(f, "autograd tape: {msg}"),
        }
    }
}

impl std::error::Error for Error {}

/// Shorthand for building a shape error inside an op's checks.
pub(crate) fn shape_err<T>(op: &'static str, detail: impl Into<String>) -> Result<T> {
    Err(Error::Shape { op, detail: detail.into() })
}
