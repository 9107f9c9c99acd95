//! One file per op (src/ops/<op>/): its forward against the f64 reference, its backward
//! against the reference backward, and the reference backward against central differences,
//! over the op's case table (src/ops/<op>/cases.rs, which `rpnet-gpu check` and the kernel
//! benchmark read too). Tolerances are relative to the largest reference value
//! (`common::assert_close`):
//! - 1e-6 for ops with no accumulation (ReLU, dropout, copies, pooling selects or averages
//!   a handful of values): f32 rounding of the result alone.
//! - 2e-5 for products and sums over up to ~1000 terms: f32 accumulation error grows with
//!   the number of terms (about sqrt(K) * 6e-8 typical, K * 6e-8 worst).
//! - 1e-5 for LRN: a power computed as exp(-beta * log(scale)) in f32.

mod concat;
mod conv;
mod elementwise;
mod gemm;
mod generated;
mod linear;
mod lrn;
mod optim;
mod pool;
mod pose;
mod reduce;

use crate::common::gpu;
use rpnet_gpu::gpu::{shared_other_profile, KernelProfile};

#[test]
fn every_profile_runs_on_this_adapter() {
    // The second device really runs the other schedule (or the test above proves nothing new).
    assert_ne!(gpu().profile(), shared_other_profile().unwrap().profile());
    assert!(matches!(gpu().profile(), KernelProfile::Registers | KernelProfile::Tiled));
}
