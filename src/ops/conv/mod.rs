//! 2-D convolution, NCHW input, OIHW weights, square kernels, through im2col + GEMM.
//! 1x1 stride-1 convolutions (most of an inception module) skip im2col: the input already
//! is the column matrix. The column buffer is built a chunk of images at a time, so it stays
//! inside the device's binding limit whatever the batch. On the subgroup schedule,
//! convolutions and their weight and stride-1 input gradients skip the column matrix
//! (`direct`).

#[doc(hidden)]
pub mod generated;
pub mod cases;
pub mod reference;
mod direct;

use super::gemm::{gemm, Bias, Gemm, View};
use super::{as_u32, plane_launch, reduce};
use crate::error::{shape_err, Error, Result};
use crate::gpu::{Gpu, Shader};
use crate::tensor::Tensor;

pub(crate) static CONV_SG: Shader = Shader { name: "conv_sg", source: include_str!("generated/conv_sg.wgsl") };
pub(crate) static CONV2D: Shader = Shader { name: "conv2d", source: include_str!("conv2d.wgsl") };

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Conv2d {
    pub stride: usize,
    pub pad: usize,
}

/// Resolved sizes of one convolution.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Geometry {
    batch: usize,
    c: usize,
    h: usize,
    w: usize,
    o: usize,
    k: usize,
    oh: usize,
    ow: usize,
    stride: usize,
    pad: usize,
}

impl Geometry {
    fn rows(&self) -> usize {
        self.c * self.k * self.k
    }
    fn out_plane(&self) -> usize {
        self.oh * self.ow
    }
    fn is_pointwise(&self) -> bool {
        self.k == 1 && self.stride == 1 && self.pad == 0
    }
    fn in_image(&self) -> usize {
        self.c * self.h * self.w
    }
    fn out_image(&self) -> usize {
        self.o * self.out_plane()
    }
}

/// Output height and width of a convolution (floor rule, as Caffe's convolution).
pub fn output_hw(h: usize, w: usize, kernel: usize, stride: usize, pad: usize) -> Option<(usize, usize)> {
    if stride == 0 || h + 2 * pad < kernel || w + 2 * pad < kernel {
        return None;
    }
    Some(((h + 2 * pad - kernel) / stride + 1, (w + 2 * pad - kernel) / stride + 1))
}

pub(crate) fn geometry(x: &[usize], weight: &[usize], p: Conv2d) -> Result<Geometry> {
    const OP: &str = "conv2d";
    if x.len() != 4 || weight.len() != 4 {
        return shape_err(OP, format!("input {x:?} and weight {weight:?}: need NCHW input and OIHW weight"));
    }
    if weight[1] != x[1] {
        return shape_err(OP, format!("input {x:?} has {} channels but weight {weight:?} expects {}", x[1], weight[1]));
    }
    if weight[2] != weight[3] {
        return shape_err(OP, format!("weight {weight:?}: only square kernels"));
    }
    let (oh, ow) = output_hw(x[2], x[3], weight[2], p.stride, p.pad).ok_or_else(|| Error::Shape {
        op: OP,
        detail: format!("kernel {} stride {} pad {} does not fit input {x:?}", weight[2], p.stride, p.pad),
    })?;
    Ok(Geometry { batch: x[0], c: x[1], h: x[2], w: x[3], o: weight[0], k: weight[2], oh, ow, stride: p.stride, pad: p.pad })
}

/// Images per chunk of a per-image scratch buffer of `per_image` floats (the column matrix,
/// or the direct path's padded planes): as many as keep it under a quarter of the binding
/// limit (room for the other operands), at least one.
fn images_per_chunk(gpu: &Gpu, g: &Geometry, per_image: usize, what: impl FnOnce() -> String) -> Result<usize> {
    let per_image = (per_image * 4) as u64;
    gpu.check_fits(what, per_image)?;
    let budget = (gpu.max_binding_bytes() / 4).max(per_image);
    Ok(((budget / per_image) as usize).clamp(1, g.batch))
}

/// Images per im2col chunk.
fn chunk_images(gpu: &Gpu, g: &Geometry) -> Result<usize> {
    images_per_chunk(gpu, g, g.rows() * g.out_plane(), || format!("conv2d column matrix of one image ({} x {})", g.rows(), g.out_plane()))
}

fn conv_params(g: &Geometry, x_off: usize) -> Result<[u32; 12]> {
    let u = |v: usize| as_u32("conv2d", v);
    Ok([u(g.o)?, u(g.c)?, u(g.h)?, u(g.w)?, u(g.k)?, u(g.k)?, u(g.stride)?, u(g.pad)?, u(g.oh)?, u(g.ow)?, u(x_off)?, 0])
}

/// Lays images b0..b0+nb of x out as columns in `col` ([nb, rows, OH*OW]).
fn im2col(g: &Geometry, x: &Tensor, b0: usize, nb: usize, col: &Tensor) -> Result<()> {
    let gpu = x.gpu();
    let params = conv_params(g, b0 * g.in_image())?;
    if g.out_plane().is_multiple_of(4) {
        let (kernel, grid) = plane_launch(gpu, "im2col", &CONV2D, "im2col4", g.out_plane() / 4, g.rows(), nb)?;
        gpu.dispatch(&kernel, &params, &[(1, x.buffer()), (3, col.buffer())], grid);
    } else {
        let (kernel, grid) = plane_launch(gpu, "im2col", &CONV2D, "im2col", g.out_plane(), g.rows(), nb)?;
        gpu.dispatch(&kernel, &params, &[(1, x.buffer()), (2, col.buffer())], grid);
    }
    Ok(())
}

/// The columns of images b0.. as a GEMM operand with (row = column-matrix row, col = pixel):
/// either a fresh im2col chunk or, for pointwise convolutions, x itself.
fn columns(g: &Geometry, x: &Tensor, b0: usize, nb: usize, scratch: &mut Option<Tensor>) -> Result<(Tensor, View)> {
    if g.is_pointwise() {
        return Ok((x.clone(), View::row_major(g.h * g.w).at(b0 * g.in_image()).batch(g.in_image())));
    }
    let col = match scratch {
        Some(col) => col.clone(),
        None => {
            let col = Tensor::uninit(x.gpu(), &[nb, g.rows(), g.out_plane()])?;
            *scratch = Some(col.clone());
            col
        }
    };
    im2col(g, x, b0, nb, &col)?;
    Ok((col, View::row_major(g.out_plane()).batch(g.rows() * g.out_plane())))
}

fn chunks(batch: usize, per: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..batch).step_by(per).map(move |b0| (b0, per.min(batch - b0)))
}

pub fn forward(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, p: Conv2d) -> Result<Tensor> {
    forward_with(x, weight, bias, p, false)
}

/// The convolution followed by ReLU, applied as its GEMM stores (one dispatch fewer).
pub fn forward_relu(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, p: Conv2d) -> Result<Tensor> {
    forward_with(x, weight, bias, p, true)
}

fn forward_with(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, p: Conv2d, relu: bool) -> Result<Tensor> {
    let g = geometry(x.shape(), weight.shape(), p)?;
    if let Some(b) = bias {
        if b.numel() != g.o {
            return shape_err("conv2d", format!("bias {:?} for {} output channels", b.shape(), g.o));
        }
    }
    let gpu = x.gpu();
    let y = Tensor::uninit(gpu, &[g.batch, g.o, g.oh, g.ow])?;
    if direct::applies(&g, gpu) {
        direct::forward(&g, x, weight, bias, relu, &y)?;
        return Ok(y);
    }
    let per = chunk_images(gpu, &g)?;
    let mut scratch = None;
    for (b0, nb) in chunks(g.batch, per) {
        let (cols, cv) = columns(&g, x, b0, nb, &mut scratch)?;
        let mut gm = Gemm::new(g.o, g.out_plane(), g.rows());
        gm.batch = nb;
        gm.relu = relu;
        gemm(
            &gm,
            weight,
            View::row_major(g.rows()),
            &cols,
            cv,
            &y,
            View::row_major(g.out_plane()).at(b0 * g.out_image()).batch(g.out_image()),
            bias.map(|b| (b, Bias::PerRow)),
            None,
        )?;
    }
    Ok(y)
}

fn check_dy(g: &Geometry, dy: &Tensor) -> Result<()> {
    if dy.shape() != [g.batch, g.o, g.oh, g.ow] {
        return shape_err(
            "conv2d_backward",
            format!("output gradient {:?}, expected [{}, {}, {}, {}]", dy.shape(), g.batch, g.o, g.oh, g.ow),
        );
    }
    Ok(())
}

/// dx = col2im(W^T dy), chunk by chunk (or the direct path's transposed convolution).
pub fn backward_input(x_shape: &[usize], weight: &Tensor, dy: &Tensor, p: Conv2d) -> Result<Tensor> {
    let g = geometry(x_shape, weight.shape(), p)?;
    check_dy(&g, dy)?;
    let gpu = weight.gpu();
    let dx = Tensor::uninit(gpu, x_shape)?;
    if direct::applies_to_input_gradient(&g, gpu) {
        direct::backward_input(&g, weight, dy, &dx)?;
        return Ok(dx);
    }
    let per = chunk_images(gpu, &g)?;
    let mut dcol: Option<Tensor> = None;
    for (b0, nb) in chunks(g.batch, per) {
        let mut gm = Gemm::new(g.rows(), g.out_plane(), g.o);
        gm.batch = nb;
        let dyv = View::row_major(g.out_plane()).at(b0 * g.out_image()).batch(g.out_image());
        if g.is_pointwise() {
            let dxv = View::row_major(g.out_plane()).at(b0 * g.in_image()).batch(g.in_image());
            gemm(&gm, weight, View::transposed(g.rows()), dy, dyv, &dx, dxv, None, None)?;
            continue;
        }
        let col = match &dcol {
            Some(c) => c.clone(),
            None => Tensor::uninit(gpu, &[per, g.rows(), g.out_plane()])?,
        };
        dcol = Some(col.clone());
        let colv = View::row_major(g.out_plane()).batch(g.rows() * g.out_plane());
        gemm(&gm, weight, View::transposed(g.rows()), dy, dyv, &col, colv, None, None)?;
        let (kernel, grid) = plane_launch(gpu, "col2im", &CONV2D, "col2im", g.h * g.w, g.c, nb)?;
        gpu.dispatch(&kernel, &conv_params(&g, b0 * g.in_image())?, &[(1, col.buffer()), (2, dx.buffer())], grid);
    }
    Ok(dx)
}

/// (dW = sum over images of dy col^T, db = sum of dy per channel)
pub fn backward_params(x: &Tensor, weight: &Tensor, dy: &Tensor, p: Conv2d) -> Result<(Tensor, Tensor)> {
    let g = geometry(x.shape(), weight.shape(), p)?;
    check_dy(&g, dy)?;
    let gpu = x.gpu();
    let dw = Tensor::uninit(gpu, weight.shape())?;
    if direct::applies(&g, gpu) {
        direct::backward_weight(&g, x, dy, &dw)?;
    } else {
        let per = chunk_images(gpu, &g)?;
        let mut scratch = None;
        for (i, (b0, nb)) in chunks(g.batch, per).enumerate() {
            let (cols, cv) = columns(&g, x, b0, nb, &mut scratch)?;
            // The column operand transposed: element (pixel, row).
            let colt = View { offset: cv.offset, rows: cv.cols, cols: cv.rows, batch: 0, reduce: cv.batch };
            let mut gm = Gemm::new(g.o, g.rows(), g.out_plane());
            gm.reduce = nb;
            gm.accumulate = i > 0;
            let dyv = View::row_major(g.out_plane()).at(b0 * g.out_image()).reduce(g.out_image());
            gemm(&gm, dy, dyv, &cols, colt, &dw, View::row_major(g.rows()), None, None)?;
        }
    }
    let db = reduce::sum_per_channel(dy)?;
    Ok((dw, db))
}
