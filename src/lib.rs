//! rpnet-gpu: RPNet relative camera pose on a from-scratch WGSL compute engine.
//!
//! Layers, bottom up: `gpu` (device, pool, pipelines, dispatch) <- `tensor` <- `ops`
//! (one folder per op: its kernels, their launcher with its shape rules and its f64 CPU
//! reference, which depends on nothing else) <- `autograd` (the tape).

pub mod autograd;
pub mod baseline;
pub mod checkpoint;
pub mod data;
pub mod error;
pub mod experiment;
pub mod fsutil;
pub mod geometry;
pub mod gpu;
pub mod interrupt;
pub mod nn;
pub mod ops;
pub mod metrics;
pub mod rng;
pub mod selfcheck;
pub mod tensor;
pub mod workers;

/// The version and the git commit this build came from (build.rs), for `--version` and
/// run folders.
pub const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("RPNET_GIT_COMMIT"), ")");

pub use autograd::{Grads, Profile, Tape, Var};
pub use error::{Error, Result};
pub use gpu::Gpu;
pub use tensor::Tensor;
