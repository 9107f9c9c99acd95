//! `rpnet-gpu check`: runs every kernel family once on the chosen device at a small shape and
//! compares it with the f64 CPU reference, so a user can tell whether a new adapter or
//! driver computes correctly before training on it. (The test suite checks far more shapes.)

use crate::error::Result;
use crate::gpu::Gpu;
use crate::ops::conv::{self, Conv2d};
use crate::ops::lrn::{self, Lrn};
use crate::ops::pool::{self, Pool2d};
use crate::ops::{gemm, linear};
use crate::reference;
use crate::tensor::Tensor;

pub struct CheckResult {
    pub name: &'static str,
    /// Largest |gpu - reference| relative to max(1, max |reference|).
    pub error: f64,
    pub tolerance: f64,
}

impl CheckResult {
    pub fn passed(&self) -> bool {
        self.error <= self.tolerance
    }
}

/// Uniform values in [-1, 1), f32-exact so both sides see the same input.
fn data(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = crate::rng::Rng::new(seed);
    (0..n).map(|_| (rng.unit() * 2.0 - 1.0) as f32 as f64).collect()
}

/// Distinct values (max pooling must not see ties), f32-exact.
fn distinct(n: usize) -> Vec<f64> {
    (0..n).map(|i| ((i * 7919) % n) as f64 * 0.01).collect()
}

fn up(gpu: &Gpu, shape: &[usize], v: &[f64]) -> Result<Tensor> {
    Tensor::from_f64(gpu, shape, v)
}

fn down(t: &Tensor) -> Result<Vec<f64>> {
    Ok(t.to_vec()?.into_iter().map(f64::from).collect())
}

fn relative_error(got: &[f64], want: &[f64]) -> f64 {
    let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let worst = got.iter().zip(want).map(|(g, w)| if g.is_finite() { (g - w).abs() } else { f64::INFINITY }).fold(0.0, f64::max);
    if got.len() != want.len() {
        return f64::INFINITY;
    }
    worst / scale
}

pub fn run(gpu: &Gpu) -> Result<Vec<CheckResult>> {
    let mut out = Vec::new();
    let mut push = |name, got: Vec<f64>, want: &[f64], tolerance| out.push(CheckResult { name, error: relative_error(&got, want), tolerance });

    let (m, k, n) = (37, 52, 70);
    let (a, b) = (data(m * k, 1), data(k * n, 2));
    let c = gemm::matmul(&up(gpu, &[m, k], &a)?, &up(gpu, &[k, n], &b)?)?;
    push("gemm", down(&c)?, &reference::linear::matmul(&a, &b, m, k, n), 2e-5);

    let s = reference::conv::ConvShape { batch: 2, in_channels: 4, height: 11, width: 11, out_channels: 8, kernel: 3, stride: 2, pad: 1 };
    let (x, w, bias) = (data(2 * 4 * 121, 3), data(8 * 4 * 9, 4), data(8, 5));
    let (oh, ow) = s.out_hw();
    let dy = data(2 * 8 * oh * ow, 6);
    let p = Conv2d { stride: 2, pad: 1 };
    let (tx, tw) = (up(gpu, &[2, 4, 11, 11], &x)?, up(gpu, &[8, 4, 3, 3], &w)?);
    let tdy = up(gpu, &[2, 8, oh, ow], &dy)?;
    push("conv2d forward", down(&conv::forward(&tx, &tw, Some(&up(gpu, &[8], &bias)?), p)?)?, &reference::conv::forward(&s, &x, &w, Some(&bias)), 2e-5);
    let (dx, dw, db) = reference::conv::backward(&s, &x, &w, &dy);
    push("conv2d input gradient", down(&conv::backward_input(tx.shape(), &tw, &tdy, p)?)?, &dx, 2e-5);
    let (gdw, gdb) = conv::backward_params(&tx, &tw, &tdy, p)?;
    push("conv2d weight gradient", down(&gdw)?, &dw, 2e-5);
    push("conv2d bias gradient", down(&gdb)?, &db, 2e-5);

    let (batch, fin, fout) = (3, 40, 24);
    let (x, w, bias) = (data(batch * fin, 7), data(fout * fin, 8), data(fout, 9));
    let y = linear::forward(&up(gpu, &[batch, fin], &x)?, &up(gpu, &[fout, fin], &w)?, Some(&up(gpu, &[fout], &bias)?))?;
    push("fully connected", down(&y)?, &reference::linear::fc_forward(&x, &w, &bias, batch, fin, fout), 2e-5);

    let ps = reference::pool::PoolShape { planes: 6, height: 14, width: 14, kernel: 3, stride: 2, pad: 0, ceil_mode: true };
    let x = distinct(6 * 196);
    let tx = up(gpu, &[1, 6, 14, 14], &x)?;
    let (y, arg) = pool::max_forward(&tx, Pool2d::new(3, 2, 0))?;
    let (want, want_arg) = reference::pool::max_forward(&ps, &x);
    push("max pool", down(&y)?, &want, 1e-6);
    let dy = data(y.numel(), 10);
    let gdx = pool::max_backward(tx.shape(), &arg, &up(gpu, y.shape(), &dy)?, Pool2d::new(3, 2, 0))?;
    push("max pool gradient", down(&gdx)?, &reference::pool::max_backward(&ps, &want_arg, &dy), 1e-6);
    let y = pool::avg_forward(&tx, Pool2d::new(3, 2, 0))?;
    push("average pool", down(&y)?, &reference::pool::avg_forward(&ps, &x), 1e-6);

    let ls = reference::lrn::LrnShape { batch: 2, channels: 9, plane: 10, size: 5, alpha: 0.5, beta: 0.75, k: 1.0 };
    let (x, dy) = (data(180, 11), data(180, 12));
    let l = Lrn { size: 5, alpha: 0.5, beta: 0.75, k: 1.0 };
    let tx = up(gpu, &[2, 9, 10], &x)?;
    let (y, scale) = lrn::forward(&tx, l)?;
    push("lrn", down(&y)?, &reference::lrn::forward(&ls, &x), 1e-5);
    let gdx = lrn::backward(&tx, &y, &scale, &up(gpu, &[2, 9, 10], &dy)?, l)?;
    push("lrn gradient", down(&gdx)?, &reference::lrn::backward(&ls, &x, &dy), 1e-5);
    Ok(out)
}
