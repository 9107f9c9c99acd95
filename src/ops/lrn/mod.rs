//! Local response normalisation across channels (Caffe semantics), forward and backward.

pub mod cases;
pub mod reference;

use super::{as_u32, bits, WG};
use crate::error::{shape_err, Result};
use crate::gpu::{Kernel, Shader};
use crate::tensor::Tensor;

pub(crate) static LRN: Shader = Shader { name: "lrn", source: include_str!("lrn.wgsl") };

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lrn {
    pub size: usize,
    pub alpha: f32,
    pub beta: f32,
    pub k: f32,
}

impl Default for Lrn {
    /// GoogLeNet's: size 5, alpha 1e-4, beta 0.75, k 1.
    fn default() -> Lrn {
        Lrn { size: 5, alpha: 1e-4, beta: 0.75, k: 1.0 }
    }
}

fn params(p: &Lrn, x: &[usize]) -> Result<[u32; 7]> {
    if x.len() < 2 || p.size == 0 || p.size.is_multiple_of(2) {
        return shape_err("lrn", format!("input {x:?} with size {}: need [B, C, ...] and an odd size", p.size));
    }
    let plane: usize = x[2..].iter().product();
    let u = |v: usize| as_u32("lrn", v);
    Ok([u(x.iter().product())?, u(x[1])?, u(plane)?, u(p.size)?, bits(p.alpha), bits(p.beta), bits(p.k)])
}

/// The kernel and its grid: four pixels per invocation where the planes allow (vec4
/// loads: a storage access costs a loop over the lanes on lavapipe whatever its width).
/// The quad kernels bind the same tensors 7 slots up.
fn launch(x: &Tensor, entry: &'static str, entry4: &'static str) -> (Kernel, [u32; 3], u32) {
    let plane: usize = x.shape()[2..].iter().product();
    let gpu = x.gpu();
    if plane.is_multiple_of(4) {
        (Kernel::new(&LRN, entry4).with("WG", WG as f64), gpu.grid_1d(x.numel() / 4, WG), 7)
    } else {
        (Kernel::new(&LRN, entry).with("WG", WG as f64), gpu.grid_1d(x.numel(), WG), 0)
    }
}

/// (y, scale): the scale is saved for the backward.
pub fn forward(x: &Tensor, p: Lrn) -> Result<(Tensor, Tensor)> {
    let params = params(&p, x.shape())?;
    let gpu = x.gpu();
    let y = Tensor::uninit(gpu, x.shape())?;
    let scale = Tensor::uninit(gpu, x.shape())?;
    let (kernel, grid, slot) = launch(x, "lrn_forward", "lrn_forward4");
    gpu.dispatch(&kernel, &params, &[(1 + slot, x.buffer()), (2 + slot, y.buffer()), (3 + slot, scale.buffer())], grid);
    Ok((y, scale))
}

pub fn backward(x: &Tensor, y: &Tensor, scale: &Tensor, dy: &Tensor, p: Lrn) -> Result<Tensor> {
    let params = params(&p, x.shape())?;
    for (name, t) in [("output", y), ("scale", scale), ("gradient", dy)] {
        if t.shape() != x.shape() {
            return shape_err("lrn_backward", format!("{name} {:?} for input {:?}", t.shape(), x.shape()));
        }
    }
    let gpu = x.gpu();
    let dx = Tensor::uninit(gpu, x.shape())?;
    let (kernel, grid, slot) = launch(x, "lrn_backward", "lrn_backward4");
    let bound = [(1 + slot, x.buffer()), (4 + slot, y.buffer()), (5 + slot, scale.buffer()), (6 + slot, dy.buffer()), (7 + slot, dx.buffer())];
    gpu.dispatch(&kernel, &params, &bound, grid);
    Ok(dx)
}
