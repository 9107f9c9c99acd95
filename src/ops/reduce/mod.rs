//! Sums: per channel (bias gradients), whole tensors, means.

pub mod cases;
pub mod reference;

use super::{as_u32, bits};
use crate::error::{shape_err, Result};
use crate::gpu::{Kernel, Shader};
use crate::tensor::Tensor;

pub(crate) static REDUCE: Shader = Shader { name: "reduce", source: include_str!("reduce.wgsl") };

/// out[m] = sum over o and i of x viewed as [outer, m, inner].
pub fn sum_outer_inner(x: &Tensor, outer: usize, mid: usize, inner: usize) -> Result<Tensor> {
    let out = Tensor::uninit(x.gpu(), &[mid])?;
    sum_into(x, outer, mid, inner, 1.0, false, &out)?;
    Ok(out)
}

pub(crate) fn sum_into(x: &Tensor, outer: usize, mid: usize, inner: usize, alpha: f32, accumulate: bool, out: &Tensor) -> Result<()> {
    if outer * mid * inner != x.numel() || out.numel() != mid {
        return shape_err("sum", format!("{:?} viewed as [{outer}, {mid}, {inner}] into {:?}", x.shape(), out.shape()));
    }
    let gpu = x.gpu();
    if mid as u64 > gpu.limits().max_compute_workgroups_per_dimension as u64 {
        return shape_err("sum", format!("{mid} sums pass the workgroup grid limit"));
    }
    let params = [as_u32("sum", outer)?, as_u32("sum", mid)?, as_u32("sum", inner)?, accumulate as u32, bits(alpha)];
    gpu.dispatch(&Kernel::new(&REDUCE, "sum_outer_inner"), &params, &[(1, x.buffer()), (2, out.buffer())], [mid as u32, 1, 1]);
    Ok(())
}

/// Sum over batch and plane: [B, C, ...] -> [C].
pub fn sum_per_channel(x: &Tensor) -> Result<Tensor> {
    let s = x.shape();
    if s.len() < 2 {
        return shape_err("sum_per_channel", format!("{s:?} has no channel axis"));
    }
    sum_outer_inner(x, s[0], s[1], s[2..].iter().product())
}

/// The sum of every element, as a one-element tensor.
pub fn sum_all(x: &Tensor) -> Result<Tensor> {
    let out = Tensor::uninit(x.gpu(), &[1])?;
    sum_into(x, 1, 1, x.numel(), 1.0, false, &out)?;
    Ok(out)
}

pub fn mean_all(x: &Tensor) -> Result<Tensor> {
    let out = Tensor::uninit(x.gpu(), &[1])?;
    sum_into(x, 1, 1, x.numel(), 1.0 / x.numel().max(1) as f32, false, &out)?;
    Ok(out)
}
