//! Max and average pooling (Caffe semantics), forward and backward.

pub mod cases;
pub mod reference;

use super::{as_u32, plane_launch};
use crate::error::{shape_err, Result};
use crate::gpu::Shader;
use crate::tensor::Tensor;

pub(crate) static POOL: Shader = Shader { name: "pool", source: include_str!("pool.wgsl") };

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pool2d {
    pub kernel: usize,
    pub stride: usize,
    pub pad: usize,
    /// Caffe rounds the output size up (GoogLeNet relies on it: 112 -> 56 with 3x3/2).
    pub ceil_mode: bool,
}

impl Pool2d {
    pub fn new(kernel: usize, stride: usize, pad: usize) -> Pool2d {
        Pool2d { kernel, stride, pad, ceil_mode: true }
    }

    /// Output size along one axis; None when the window does not fit.
    pub fn output_len(&self, input: usize) -> Option<usize> {
        if self.stride == 0 || self.kernel == 0 || input + 2 * self.pad < self.kernel || self.pad >= self.kernel {
            return None;
        }
        let span = input + 2 * self.pad - self.kernel;
        if !self.ceil_mode {
            return Some(span / self.stride + 1);
        }
        let mut out = span.div_ceil(self.stride) + 1;
        // Caffe: the last window must start inside the (left-padded) input.
        if self.pad > 0 && (out - 1) * self.stride >= input + self.pad {
            out -= 1;
        }
        // A window starting past the input (stride > kernel, no padding) would have no pixel.
        if (out - 1) * self.stride >= input + self.pad {
            return None;
        }
        Some(out)
    }

    pub fn output_shape(&self, x: &[usize]) -> Result<Vec<usize>> {
        if x.len() != 4 {
            return shape_err("pool", format!("input {x:?}: need NCHW"));
        }
        match (self.output_len(x[2]), self.output_len(x[3])) {
            (Some(oh), Some(ow)) => Ok(vec![x[0], x[1], oh, ow]),
            _ => shape_err("pool", format!("{self:?} does not fit input {x:?}")),
        }
    }
}

fn params(p: &Pool2d, x: &[usize], y: &[usize]) -> Result<[u32; 8]> {
    let u = |v: usize| as_u32("pool", v);
    Ok([u(x[1])?, u(x[2])?, u(x[3])?, u(y[2])?, u(y[3])?, u(p.kernel)?, u(p.stride)?, u(p.pad)?])
}

/// One invocation per pixel of a plane of `pixels` (x), per channel (y), per image (z).
fn launch(entry: &'static str, shape: &[usize], pixels: usize, params: &[u32], buffers: &[(u32, &wgpu::Buffer)], gpu: &crate::Gpu) -> Result<()> {
    let (kernel, grid) = plane_launch(gpu, "pool", &POOL, entry, pixels, shape[1], shape[0])?;
    gpu.dispatch(&kernel, params, buffers, grid);
    Ok(())
}

/// (y, argmax): the argmax (u32, index within the input plane) is what the backward needs.
pub fn max_forward(x: &Tensor, p: Pool2d) -> Result<(Tensor, Tensor)> {
    let ys = p.output_shape(x.shape())?;
    let gpu = x.gpu();
    let y = Tensor::uninit(gpu, &ys)?;
    let arg = Tensor::uninit(gpu, &ys)?;
    launch("max_forward", &ys, ys[2] * ys[3].div_ceil(4), &params(&p, x.shape(), &ys)?, &[(1, x.buffer()), (2, y.buffer()), (3, arg.buffer())], gpu)?;
    Ok((y, arg))
}

pub fn max_backward(x_shape: &[usize], argmax: &Tensor, dy: &Tensor, p: Pool2d) -> Result<Tensor> {
    let ys = p.output_shape(x_shape)?;
    if dy.shape() != ys.as_slice() || argmax.shape() != ys.as_slice() {
        return shape_err("max_pool_backward", format!("gradient {:?} / argmax {:?} for output {ys:?}", dy.shape(), argmax.shape()));
    }
    let gpu = dy.gpu();
    let dx = Tensor::uninit(gpu, x_shape)?;
    launch("max_backward", x_shape, x_shape[2] * x_shape[3].div_ceil(4), &params(&p, x_shape, &ys)?, &[(1, dy.buffer()), (2, dx.buffer()), (4, argmax.buffer())], gpu)?;
    Ok(dx)
}

pub fn avg_forward(x: &Tensor, p: Pool2d) -> Result<Tensor> {
    let ys = p.output_shape(x.shape())?;
    let gpu = x.gpu();
    let y = Tensor::uninit(gpu, &ys)?;
    launch("avg_forward", &ys, ys[2] * ys[3], &params(&p, x.shape(), &ys)?, &[(1, x.buffer()), (2, y.buffer())], gpu)?;
    Ok(y)
}

pub fn avg_backward(x_shape: &[usize], dy: &Tensor, p: Pool2d) -> Result<Tensor> {
    let ys = p.output_shape(x_shape)?;
    if dy.shape() != ys.as_slice() {
        return shape_err("avg_pool_backward", format!("gradient {:?} for output {ys:?}", dy.shape()));
    }
    let gpu = dy.gpu();
    let dx = Tensor::uninit(gpu, x_shape)?;
    launch("avg_backward", x_shape, x_shape[2] * x_shape[3], &params(&p, x_shape, &ys)?, &[(1, dy.buffer()), (2, dx.buffer())], gpu)?;
    Ok(dx)
}
