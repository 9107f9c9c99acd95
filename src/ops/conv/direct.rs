//! Convolutions without a column matrix (conv_sg.wgsl): the product reads zero-padded
//! copies of the input planes, one pass over the input where im2col wrote and read back
//! KH x KW copies of it. A stride-1 input gradient is the same product over dy with the
//! kernels turned and transposed (`flip_weights`), so it needs no col2im either.
//! The weight gradient sums dy times the same padded columns over the images.
//! Only on the subgroup GEMM schedule (the kernels share A by subgroup broadcasts).

use super::super::gemm::{with_epilogue, Schedule, REGISTER_WGX};
use super::super::{as_u32, plane_launch, workgroup_grid, CONV2D, CONV_SG};
use super::{chunks, conv_params, images_per_chunk, Geometry};
use crate::error::Result;
use crate::gpu::{Gpu, Kernel};
use crate::tensor::Tensor;

/// Rows of C per workgroup and columns per lane of conv_sg (the generator's TM_SG and
/// 4 x TQ).
const ROWS: usize = 32;
const COLS: usize = 16;

/// Whether a convolution takes this path on `gpu`.
pub(super) fn applies(g: &Geometry, gpu: &Gpu) -> bool {
    !g.is_pointwise() && Schedule::for_gpu(gpu) == Schedule::Subgroups
}

/// Whether its input gradient can: stride 1 (a strided one would convolve a dilated dy),
/// and the turned kernels need a padding of k - 1 - pad >= 0.
pub(super) fn applies_to_input_gradient(g: &Geometry, gpu: &Gpu) -> bool {
    applies(g, gpu) && g.stride == 1 && g.pad < g.k
}

/// Row length and plane size of the padded planes (see pad_planes in conv2d.wgsl).
fn padded(g: &Geometry) -> (usize, usize) {
    let row = g.w + g.pad;
    (row, (g.h + 2 * g.pad + 1) * row)
}

/// Images per chunk of padded planes (the rule of im2col's chunks).
fn chunk_images(gpu: &Gpu, g: &Geometry) -> Result<usize> {
    images_per_chunk(gpu, g, g.c * padded(g).1, || format!("conv2d padded planes of one image ({} x {})", g.c, padded(g).1))
}

/// The fields of conv_sg.wgsl's Params that differ between its two kernels.
struct Product<'a> {
    entry: &'static str,
    m: usize,
    n: usize,
    k: usize,
    /// Images summed (R): the weight gradient's; the forward folds its images into n.
    images: usize,
    /// A and its offset, row stride and per-summed-image stride.
    a: (&'a Tensor, usize, usize, usize),
    /// Columns per image of C (the forward's OH * OW); 0: C's columns are not images.
    pixels: usize,
    /// C and its offset, row stride and per-image stride.
    c: (&'a Tensor, usize, usize, usize),
    bias: Option<&'a Tensor>,
    epilogue: u32,
}

/// Records one conv_sg.wgsl product over the padded planes of g's input.
fn record(g: &Geometry, planes: &Tensor, p: Product) -> Result<()> {
    let gpu = planes.gpu();
    let u = |v: usize| as_u32("conv2d", v);
    let (row, plane) = padded(g);
    let (a, a_off, a_rs, a_img) = p.a;
    let (c, c_off, c_rs, c_img) = p.c;
    // One vec4 store per quad where C's quads are 4-aligned and inside one image.
    let quads = [c_off, c_rs, c_img, p.pixels, p.n].iter().all(|v| v % 4 == 0);
    let params = [
        u(p.m)?, u(p.n)?, u(p.k)?, u(p.images)?,
        u(a_off)?, u(a_rs)?, u(a_img)?,
        0, u(g.c * plane)?, u(plane)?, u(row)?,
        u(g.k)?, u(g.k)?, u(g.stride)?,
        u(g.ow)?, u(p.pixels)?,
        u(c_off)?, u(c_rs)?, u(c_img)?,
        p.bias.is_some() as u32,
        p.epilogue | (quads as u32) << 2,
    ];
    let kernel = with_epilogue(Kernel::new(&CONV_SG, p.entry).with("WGX", REGISTER_WGX as f64), params[19], params[20]);
    let grid = workgroup_grid(gpu, "conv2d", [p.n.div_ceil(COLS * REGISTER_WGX), p.m.div_ceil(ROWS), 1], || format!("{} x {} outputs", p.m, p.n))?;
    let bias = p.bias.unwrap_or(a).buffer();
    gpu.dispatch(&kernel, &params, &[(1, a.buffer()), (2, planes.buffer()), (3, bias), (4, c.buffer())], grid);
    Ok(())
}

/// Zero-padded planes of images b0..b0+nb of x (see pad_planes in conv2d.wgsl).
fn pad(g: &Geometry, x: &Tensor, b0: usize, nb: usize, planes: &Tensor) -> Result<()> {
    let gpu = x.gpu();
    let (kernel, grid) = plane_launch(gpu, "conv2d", &CONV2D, "pad_planes", padded(g).1, g.c, nb)?;
    gpu.dispatch(&kernel, &conv_params(g, b0 * g.in_image())?, &[(1, x.buffer()), (2, planes.buffer())], grid);
    Ok(())
}

/// y (already allocated, [batch, O, OH, OW]) = the convolution of x by weight (+ bias) (ReLU).
pub(super) fn forward(g: &Geometry, x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, relu: bool, y: &Tensor) -> Result<()> {
    let per = chunk_images(x.gpu(), g)?;
    let planes = Tensor::uninit(x.gpu(), &[per, g.c, padded(g).1])?;
    for (b0, nb) in chunks(g.batch, per) {
        pad(g, x, b0, nb, &planes)?;
        record(g, &planes, Product {
            entry: "conv_sg",
            m: g.o,
            n: nb * g.out_plane(),
            k: g.rows(),
            images: 1,
            a: (weight, 0, g.rows(), 0),
            pixels: g.out_plane(),
            c: (y, b0 * g.out_image(), g.out_plane(), g.out_image()),
            bias,
            epilogue: (relu as u32) << 1,
        })?;
    }
    Ok(())
}

/// dw (already allocated, the weight's shape) = the sum over images of dy times the
/// columns transposed.
pub(super) fn backward_weight(g: &Geometry, x: &Tensor, dy: &Tensor, dw: &Tensor) -> Result<()> {
    let per = chunk_images(x.gpu(), g)?;
    let planes = Tensor::uninit(x.gpu(), &[per, g.c, padded(g).1])?;
    for (i, (b0, nb)) in chunks(g.batch, per).enumerate() {
        pad(g, x, b0, nb, &planes)?;
        record(g, &planes, Product {
            entry: "conv_wgrad_sg",
            m: g.o,
            n: g.rows(),
            k: g.out_plane(),
            images: nb,
            a: (dy, b0 * g.out_image(), g.out_plane(), g.out_image()),
            pixels: 0,
            c: (dw, 0, g.rows(), 0),
            bias: None,
            epilogue: (i > 0) as u32,
        })?;
    }
    Ok(())
}

/// dx (already allocated, the input's shape) = the convolution of dy by the turned,
/// transposed kernels with padding k - 1 - pad (`applies_to_input_gradient` holds).
pub(super) fn backward_input(g: &Geometry, weight: &Tensor, dy: &Tensor, dx: &Tensor) -> Result<()> {
    let gpu = weight.gpu();
    let turned = Tensor::uninit(gpu, &[g.c, g.o, g.k, g.k])?;
    let (kernel, grid) = plane_launch(gpu, "conv2d", &CONV2D, "flip_weights", g.k * g.k, g.c * g.o, 1)?;
    gpu.dispatch(&kernel, &conv_params(g, 0)?, &[(1, weight.buffer()), (2, turned.buffer())], grid);
    let transposed = Geometry {
        batch: g.batch,
        c: g.o,
        h: g.oh,
        w: g.ow,
        o: g.c,
        k: g.k,
        oh: g.h,
        ow: g.w,
        stride: 1,
        pad: g.k - 1 - g.pad,
    };
    forward(&transposed, dy, &turned, None, false, dx)
}
