//! Convolutions without a column matrix (conv_sg.wgsl): the product reads zero-padded
//! copies of the input planes, one pass over the input where im2col wrote and read back
//! KH x KW copies of it. A stride-1 input gradient is the same product over dy with the
//! kernels turned and transposed (`flip_weights`), so it needs no col2im either.
//! The weight gradient sums dy times the same padded columns over the images.
//! Only on the subgroup GEMM schedule (the kernels share A by subgroup broadcasts).

use super::super::gemm::{with_epilogue, Schedule, REGISTER_WGX};
use super::super::{as_u32, plane_launch, workgroup_grid};
use super::{chunks, conv_params, images_per_chunk, Geometry, CONV2D, CONV_SG};
use crate::error::Result;
use crate::gpu::{Gpu, Kernel};
use crate::tensor::Tensor;

/// Rows of C per workgroup and columns per lane of conv_sg (the generator's TM_SG and
/// 4 x TQ).
const ROWS: usize = 32;
const COLS: usize = 16;
/// Rows per workgroup of the small forms (conv_sg_m8, ...): one per lane.
const SMALL_ROWS: usize = 8;

/// The entry point for a product of `m` rows and its rows per workgroup: the one-row-per-lane
/// form where m fits it (lavapipe runs a clamped duplicate row's FMAs like any other, so
/// a narrow layer's m = 8 on the 32-row form did four times its work). Only there: for
/// m = 16 or 24 the 32-row form was faster (the small form loads B once per 8 rows).
fn block_rows(entry: &'static str, m: usize) -> (&'static str, usize) {
    if m > SMALL_ROWS {
        return (entry, ROWS);
    }
    let small = match entry {
        "conv_sg" => "conv_sg_m8",
        "conv_wgrad_sg" => "conv_wgrad_sg_m8",
        "conv_sg4" => "conv_sg4_m8",
        "conv_wgrad_sg4" => "conv_wgrad_sg4_m8",
        _ => return (entry, ROWS),
    };
    (small, SMALL_ROWS)
}

/// Whether a convolution takes this path on `gpu`.
pub(super) fn applies(g: &Geometry, gpu: &Gpu) -> bool {
    !g.is_pointwise() && Schedule::for_gpu(gpu) == Schedule::Subgroups
}

/// Whether its input gradient can: stride 1 (a strided one would convolve a dilated dy),
/// and the turned kernels need a padding of k - 1 - pad >= 0.
pub(super) fn applies_to_input_gradient(g: &Geometry, gpu: &Gpu) -> bool {
    applies(g, gpu) && g.stride == 1 && g.pad < g.k
}

/// How a convolution's product reads its padded planes.
#[derive(Clone, Copy, PartialEq)]
enum Planes {
    /// Scalar loads (conv_sg, conv_wgrad_sg; pad_planes).
    Scalar,
    /// Quads from four shifted copies (conv_sg4, conv_wgrad_sg4; pad_planes4): stride 1
    /// with K a multiple of 4 (the forward's C x KH x KW, as every one of GoogLeNet's but
    /// conv1; the weight gradient's output rows, GoogLeNet's at 56 and 28).
    Quads,
}

impl Planes {
    /// Quads where they apply and one image's four copies can be bound (else the single
    /// copy, which may still fit).
    fn for_forward(gpu: &Gpu, g: &Geometry) -> Planes {
        let fits = (Planes::Quads.per_image(g) * 4) as u64 <= gpu.max_binding_bytes();
        if g.stride == 1 && g.rows().is_multiple_of(4) && fits {
            Planes::Quads
        } else {
            Planes::Scalar
        }
    }

    /// Quads for the weight gradient where they apply (stride 1 and output rows of whole
    /// quads, so the k quads of dy never span two rows) and fit.
    fn for_weight_gradient(gpu: &Gpu, g: &Geometry) -> Planes {
        let fits = (Planes::Quads.per_image(g) * 4) as u64 <= gpu.max_binding_bytes();
        if g.stride == 1 && g.ow.is_multiple_of(4) && fits {
            Planes::Quads
        } else {
            Planes::Scalar
        }
    }

    /// Row length and plane size (see pad_planes and pad_planes4 in conv2d.wgsl).
    fn padded(self, g: &Geometry) -> (usize, usize) {
        let row = match self {
            Planes::Scalar => g.w + g.pad,
            Planes::Quads => (g.w + g.pad).next_multiple_of(4),
        };
        (row, (g.h + 2 * g.pad + 1) * row)
    }

    /// Columns of the product per output row: conv_sg4 computes whole quads.
    fn row_columns(self, g: &Geometry) -> usize {
        match self {
            Planes::Scalar => g.ow,
            Planes::Quads => g.ow.next_multiple_of(4),
        }
    }

    /// Floats of one copy of the planes of a `per`-image chunk (the quad form's copies
    /// are that far apart).
    fn copy_floats(self, g: &Geometry, per: usize) -> usize {
        per * g.c * self.padded(g).1
    }

    /// Floats per image: the quad form keeps four copies.
    fn per_image(self, g: &Geometry) -> usize {
        let copies = if self == Planes::Quads { 4 } else { 1 };
        copies * g.c * self.padded(g).1
    }

    /// Images per chunk (the rule of im2col's chunks) and the planes of one chunk.
    fn allocate(self, gpu: &Gpu, g: &Geometry) -> Result<(usize, Tensor)> {
        let per = images_per_chunk(gpu, g, self.per_image(g), || format!("conv2d padded planes of one image ({} x {})", g.c, self.padded(g).1))?;
        Ok((per, Tensor::uninit(gpu, &[per * self.per_image(g)])?))
    }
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

/// Records one conv_sg.wgsl product over the padded planes of g's input (`per` images of
/// them; the quad form's copies are that far apart).
fn record(g: &Geometry, layout: Planes, planes: &Tensor, per: usize, p: Product) -> Result<()> {
    let gpu = planes.gpu();
    let u = |v: usize| as_u32("conv2d", v);
    let (row, plane) = layout.padded(g);
    let (a, a_off, a_rs, a_img) = p.a;
    let (c, c_off, c_rs, c_img) = p.c;
    let columns_row = layout.row_columns(g);
    let pixels = if p.pixels == 0 { 0 } else { g.oh * columns_row };
    // One vec4 store per quad where C's quads are 4-aligned and inside one image (one
    // output row for conv_sg4, whose quad stores need whole rows).
    let quads = [c_off, c_rs, c_img, pixels, p.n].iter().all(|v| v % 4 == 0) && (layout == Planes::Scalar || g.ow.is_multiple_of(4));
    let params = [
        u(p.m)?, u(p.n)?, u(p.k)?, u(p.images)?,
        u(a_off)?, u(a_rs)?, u(a_img)?,
        0, u(g.c * plane)?, u(plane)?, u(row)?,
        u(g.k)?, u(g.k)?, u(g.stride)?,
        u(g.ow)?, u(pixels)?,
        u(c_off)?, u(c_rs)?, u(c_img)?,
        p.bias.is_some() as u32,
        p.epilogue | (quads as u32) << 2,
        u(columns_row)?, u(layout.copy_floats(g, per) / 4)?,
    ];
    let (entry, rows) = block_rows(p.entry, p.m);
    let kernel = with_epilogue(Kernel::new(&CONV_SG, entry).with("WGX", REGISTER_WGX as f64), params[19], params[20]);
    let grid = workgroup_grid(gpu, "conv2d", [p.n.div_ceil(COLS * REGISTER_WGX), p.m.div_ceil(rows), 1], || format!("{} x {} outputs", p.m, p.n))?;
    let bias = p.bias.unwrap_or(a).buffer();
    let (a_slot, b_slot) = if layout == Planes::Quads { (6, 5) } else { (1, 2) };
    gpu.dispatch(&kernel, &params, &[(a_slot, a.buffer()), (b_slot, planes.buffer()), (3, bias), (4, c.buffer())], grid);
    Ok(())
}

/// Zero-padded planes of images b0..b0+nb of x (see pad_planes and pad_planes4 in
/// conv2d.wgsl).
fn pad(g: &Geometry, layout: Planes, x: &Tensor, b0: usize, nb: usize, per: usize, planes: &Tensor) -> Result<()> {
    let gpu = x.gpu();
    let entry = if layout == Planes::Quads { "pad_planes4" } else { "pad_planes" };
    // pad_planes4 writes a quad of each copy per invocation.
    let (invocations, slot) = if layout == Planes::Quads { (layout.padded(g).1 / 4, 3) } else { (layout.padded(g).1, 2) };
    let (kernel, grid) = plane_launch(gpu, "conv2d", &CONV2D, entry, invocations, g.c, nb)?;
    let mut params = conv_params(g, b0 * g.in_image())?;
    params[11] = as_u32("conv2d", layout.copy_floats(g, per))?; // pad_planes4's copy stride
    gpu.dispatch(&kernel, &params, &[(1, x.buffer()), (slot, planes.buffer())], grid);
    Ok(())
}

/// y (already allocated, [batch, O, OH, OW]) = the convolution of x by weight (+ bias) (ReLU).
pub(super) fn forward(g: &Geometry, x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, relu: bool, y: &Tensor) -> Result<()> {
    let layout = Planes::for_forward(x.gpu(), g);
    let (per, planes) = layout.allocate(x.gpu(), g)?;
    let entry = if layout == Planes::Quads { "conv_sg4" } else { "conv_sg" };
    for (b0, nb) in chunks(g.batch, per) {
        pad(g, layout, x, b0, nb, per, &planes)?;
        record(g, layout, &planes, per, Product {
            entry,
            m: g.o,
            n: nb * g.oh * layout.row_columns(g),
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
    let layout = Planes::for_weight_gradient(x.gpu(), g);
    let (per, planes) = layout.allocate(x.gpu(), g)?;
    let entry = if layout == Planes::Quads { "conv_wgrad_sg4" } else { "conv_wgrad_sg" };
    for (i, (b0, nb)) in chunks(g.batch, per).enumerate() {
        pad(g, layout, x, b0, nb, per, &planes)?;
        record(g, layout, &planes, per, Product {
            entry,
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
