//! ReLU, dropout, linear combinations, products, fill.

pub mod cases;
pub mod reference;

use super::{bits, WG};
use crate::error::{shape_err, Result};
use crate::gpu::{Kernel, KernelProfile, Shader};
use crate::tensor::Tensor;

pub(crate) static ELEMENTWISE: Shader = Shader { name: "elementwise", source: include_str!("elementwise.wgsl") };
pub(crate) static ELEMENTWISE_VEC4: Shader = Shader { name: "elementwise_vec4", source: include_str!("elementwise_vec4.wgsl") };

fn same_shape(op: &'static str, a: &Tensor, b: &Tensor) -> Result<()> {
    if a.shape() != b.shape() {
        return shape_err(op, format!("{:?} vs {:?}", a.shape(), b.shape()));
    }
    Ok(())
}

/// Records one elementwise kernel over `n` elements. Sizes that are a multiple of 4 (nearly
/// every activation) take the vec4 kernels, several vec4s per lane on a CPU adapter, where
/// each storage access and each workgroup has a fixed cost; ragged sizes take the scalar ones.
fn launch(entry: &'static str, n: usize, params: [u32; 5], inputs: &[&Tensor], out: &Tensor) {
    if !n.is_multiple_of(4) {
        return launch_scalar(entry, n, params, inputs, out);
    }
    let gpu = out.gpu();
    let per = match gpu.profile() {
        KernelProfile::Registers => 4,
        KernelProfile::Tiled => 1,
    };
    let mut p = params;
    p[0] = (n / 4) as u32;
    let kernel = Kernel::new(&ELEMENTWISE_VEC4, entry).with("WG", WG as f64).with("PER", per as f64);
    gpu.dispatch(&kernel, &p, &bindings(inputs, out), gpu.grid_1d(n / 4, WG * per));
}

/// The scalar kernels of elementwise.wgsl, one element per lane (dropout, whose mask is
/// hashed per element, has only this form).
fn launch_scalar(entry: &'static str, n: usize, params: [u32; 5], inputs: &[&Tensor], out: &Tensor) {
    let gpu = out.gpu();
    let mut p = params;
    p[0] = n as u32;
    gpu.dispatch(&Kernel::new(&ELEMENTWISE, entry).with("WG", WG as f64), &p, &bindings(inputs, out), gpu.grid_1d(n, WG));
}

/// Inputs at bindings 1 and 2, the output at 3.
fn bindings<'a>(inputs: &[&'a Tensor], out: &'a Tensor) -> Vec<(u32, &'a wgpu::Buffer)> {
    let mut buffers: Vec<(u32, &wgpu::Buffer)> = inputs.iter().enumerate().map(|(i, t)| (i as u32 + 1, t.buffer())).collect();
    buffers.push((3, out.buffer()));
    buffers
}

pub fn relu(x: &Tensor) -> Result<Tensor> {
    let y = Tensor::uninit(x.gpu(), x.shape())?;
    launch("relu_forward", x.numel(), [0; 5], &[x], &y);
    Ok(y)
}

/// dx = dy where x > 0.
pub fn relu_backward(x: &Tensor, dy: &Tensor) -> Result<Tensor> {
    same_shape("relu_backward", x, dy)?;
    let dx = Tensor::uninit(x.gpu(), x.shape())?;
    launch("relu_backward", x.numel(), [0; 5], &[x, dy], &dx);
    Ok(dx)
}

/// Inverted dropout with rate `p` and a seeded mask; the backward is the same call on dy.
pub fn dropout(x: &Tensor, p: f32, seed: u32) -> Result<Tensor> {
    if !(0.0..1.0).contains(&p) {
        return shape_err("dropout", format!("rate {p} outside [0, 1)"));
    }
    let y = Tensor::uninit(x.gpu(), x.shape())?;
    let threshold = dropout_threshold(p);
    launch_scalar("dropout", x.numel(), [0, bits(1.0 / (1.0 - p)), 0, seed, threshold], &[x], &y);
    Ok(y)
}

/// alpha * x + beta * y
pub fn axpby(alpha: f32, x: &Tensor, beta: f32, y: &Tensor) -> Result<Tensor> {
    same_shape("axpby", x, y)?;
    let z = Tensor::uninit(x.gpu(), x.shape())?;
    launch("axpby", x.numel(), [0, bits(alpha), bits(beta), 0, 0], &[x, y], &z);
    Ok(z)
}

pub fn add(x: &Tensor, y: &Tensor) -> Result<Tensor> {
    axpby(1.0, x, 1.0, y).map_err(|e| rename(e, "add"))
}

pub fn mul(x: &Tensor, y: &Tensor) -> Result<Tensor> {
    same_shape("mul", x, y)?;
    let z = Tensor::uninit(x.gpu(), x.shape())?;
    launch("mul", x.numel(), [0; 5], &[x, y], &z);
    Ok(z)
}

pub fn scale(x: &Tensor, alpha: f32) -> Result<Tensor> {
    let y = Tensor::uninit(x.gpu(), x.shape())?;
    launch("scale", x.numel(), [0, bits(alpha), 0, 0, 0], &[x], &y);
    Ok(y)
}

pub fn full(gpu: &crate::Gpu, shape: &[usize], value: f32) -> Result<Tensor> {
    let y = Tensor::uninit(gpu, shape)?;
    launch("fill", y.numel(), [0, bits(value), 0, 0, 0], &[], &y);
    Ok(y)
}

fn rename(e: crate::Error, op: &'static str) -> crate::Error {
    match e {
        crate::Error::Shape { detail, .. } => crate::Error::Shape { op, detail },
        other => other,
    }
}

/// A dropped element's hash falls below p * 2^32 (clamped below 2^32). Written here and in the
/// reference separately: the oracle shares no code with what it checks.
fn dropout_threshold(p: f32) -> u32 {
    (p as f64 * 4294967296.0).min(4294967295.0) as u32
}
