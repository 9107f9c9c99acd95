//! Fully connected layers: y [B, N] = x [B, K] W^T + b, W in the (out, in) layout.

pub mod cases;
pub mod reference;

use super::gemm::{gemm, Bias, Gemm, View};
use super::reduce;
use crate::error::{shape_err, Result};
use crate::tensor::Tensor;

/// (batch, inputs, outputs) of an FC layer, from the input's and the weight's shapes.
fn dims(xs: &[usize], ws: &[usize]) -> Result<(usize, usize, usize)> {
    if xs.len() < 2 || ws.len() != 2 {
        return shape_err("linear", format!("input {xs:?} and weight {ws:?}: need input [B, ...] and weight [N, K]"));
    }
    let batch = xs[0];
    let k: usize = xs[1..].iter().product();
    if ws[1] != k {
        return shape_err("linear", format!("input {xs:?} has {k} features per item but weight {ws:?} expects {}", ws[1]));
    }
    Ok((batch, k, ws[0]))
}

pub fn forward(x: &Tensor, w: &Tensor, b: Option<&Tensor>) -> Result<Tensor> {
    forward_with(x, w, b, false)
}

/// The layer followed by ReLU, applied as its GEMM stores.
pub fn forward_relu(x: &Tensor, w: &Tensor, b: Option<&Tensor>) -> Result<Tensor> {
    forward_with(x, w, b, true)
}

fn forward_with(x: &Tensor, w: &Tensor, b: Option<&Tensor>, relu: bool) -> Result<Tensor> {
    let (batch, k, n) = dims(x.shape(), w.shape())?;
    if let Some(b) = b {
        if b.numel() != n {
            return shape_err("linear", format!("bias {:?} for {n} outputs", b.shape()));
        }
    }
    let y = Tensor::uninit(x.gpu(), &[batch, n])?;
    gemm(
        &Gemm { relu, ..Gemm::new(batch, n, k) },
        x,
        View::row_major(k),
        w,
        View::transposed(k),
        &y,
        View::row_major(n),
        b.map(|b| (b, Bias::PerCol)),
        None,
    )?;
    Ok(y)
}

/// dx = dy W (shaped like x).
pub fn backward_input(x_shape: &[usize], w: &Tensor, dy: &Tensor) -> Result<Tensor> {
    let (batch, k, n) = dims(x_shape, w.shape())?;
    if dy.shape() != [batch, n] {
        return shape_err("linear_backward", format!("output gradient {:?} for weight {:?}", dy.shape(), w.shape()));
    }
    let dx = Tensor::uninit(w.gpu(), x_shape)?;
    gemm(&Gemm::new(batch, k, n), dy, View::row_major(n), w, View::row_major(k), &dx, View::row_major(k), None, None)?;
    Ok(dx)
}

/// (dW = dy^T x, db = sum over the batch of dy)
pub fn backward_params(x: &Tensor, w: &Tensor, dy: &Tensor) -> Result<(Tensor, Tensor)> {
    let (batch, k, n) = dims(x.shape(), w.shape())?;
    if dy.shape() != [batch, n] {
        return shape_err("linear_backward", format!("output gradient {:?}, expected [{batch}, {n}]", dy.shape()));
    }
    let dw = Tensor::uninit(x.gpu(), &[n, k])?;
    gemm(&Gemm::new(n, k, batch), dy, View::transposed(n), x, View::row_major(k), &dw, View::row_major(k), None, None)?;
    let db = reduce::sum_outer_inner(dy, batch, n, 1)?;
    Ok((dw, db))
}
