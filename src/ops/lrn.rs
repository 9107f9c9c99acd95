//! Local response normalisation across channels (Caffe semantics), forward and backward.

use super::{as_u32, bits, LRN, WG};
use crate::error::{shape_err, Result};
use crate::gpu::Kernel;
use crate::tensor::Tensor;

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
    if x.len() < 2 || p.size == 0 || p.size % 2 == 0 {
        return shape_err("lrn", format!("input {x:?} with size {}: need [B, C, ...] and an odd size", p.size));
    }
    let plane: usize = x[2..].iter().product();
    let u = |v: usize| as_u32("lrn", v);
    Ok([u(x.iter().product())?, u(x[1])?, u(plane)?, u(p.size)?, bits(p.alpha), bits(p.beta), bits(p.k)])
}

/// (y, scale): the scale is saved for the backward.
pub fn forward(x: &Tensor, p: Lrn) -> Result<(Tensor, Tensor)> {
    let params = params(&p, x.shape())?;
    let gpu = x.gpu();
    let y = Tensor::uninit(gpu, x.shape())?;
    let scale = Tensor::uninit(gpu, x.shape())?;
    gpu.dispatch(
        &Kernel::new(&LRN, "lrn_forward").with("WG", WG as f64),
        &params,
        &[(1, x.buffer()), (2, y.buffer()), (3, scale.buffer())],
        gpu.grid_1d(x.numel(), WG),
    );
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
    gpu.dispatch(
        &Kernel::new(&LRN, "lrn_backward").with("WG", WG as f64),
        &params,
        &[(1, x.buffer()), (4, y.buffer()), (5, scale.buffer()), (6, dy.buffer()), (7, dx.buffer())],
        gpu.grid_1d(x.numel(), WG),
    );
    Ok(dx)
}
