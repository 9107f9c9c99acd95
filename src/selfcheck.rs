//! `rpnet-gpu check`: runs every kernel family on the chosen device over its op's case table
//! (`ops::<op>::cases`, the shapes the test suite checks) and compares it with the op's f64
//! CPU reference, so a user can tell whether a new adapter or driver computes correctly
//! before training on it. (The suite also checks both schedules, views and numeric
//! gradients.)

use crate::error::Result;
use crate::gpu::Gpu;
use crate::ops::{concat, conv, elementwise, gemm, linear, lrn, pool};
use crate::tensor::Tensor;

pub struct CheckResult {
    pub name: &'static str,
    /// Cases of the op's table the family ran.
    pub cases: usize,
    /// Largest |gpu - reference| relative to max(1, max |reference|), over the cases.
    pub error: f64,
    pub tolerance: f64,
}

impl CheckResult {
    pub fn passed(&self) -> bool {
        self.error <= self.tolerance
    }
}

/// Uniform values in [-1, 1), f32-exact so both sides see the same input.
fn uniform(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = crate::rng::Rng::new(seed);
    (0..n).map(|_| (rng.unit() * 2.0 - 1.0) as f32 as f64).collect()
}

/// Distinct values (max pooling must not see ties), f32-exact.
fn distinct(n: usize) -> Vec<f64> {
    (0..n).map(|i| ((i * 7919) % n) as f64 * 0.01).collect()
}

fn down(t: &Tensor) -> Result<Vec<f64>> {
    Ok(t.to_vec()?.into_iter().map(f64::from).collect())
}

fn relative_error(got: &[f64], want: &[f64]) -> f64 {
    if got.len() != want.len() {
        return f64::INFINITY;
    }
    let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let worst = got.iter().zip(want).map(|(g, w)| if g.is_finite() { (g - w).abs() } else { f64::INFINITY }).fold(0.0, f64::max);
    worst / scale
}

/// The families' results in the order they first report, each the worst over its cases.
struct Results(Vec<CheckResult>);

impl Results {
    fn push(&mut self, name: &'static str, got: &[f64], want: &[f64], tolerance: f64) {
        let error = relative_error(got, want);
        match self.0.iter_mut().find(|r| r.name == name) {
            Some(r) => {
                r.cases += 1;
                r.error = r.error.max(error);
            }
            None => self.0.push(CheckResult { name, cases: 1, error, tolerance }),
        }
    }
}

/// Every family's cases on `gpu`. On a CPU adapter the kernels are first compiled on two
/// devices at once (`gpu::warm_up_together`, a sibling of `gpu` beside it): lavapipe
/// compiles each on its device's one queue thread when it first runs, about two minutes on
/// one core for all of them with an empty shader cache (a new machine).
pub fn run(gpu: &Gpu) -> Result<Vec<CheckResult>> {
    if gpu.adapter().device_type == "Cpu" {
        if let Ok(sibling) = gpu.sibling() {
            crate::gpu::warm_up_together(&[gpu, &sibling], |_, g| every_family(g).map(|_| ()))?;
        }
    }
    every_family(gpu)
}

fn every_family(gpu: &Gpu) -> Result<Vec<CheckResult>> {
    let mut out = Results(Vec::new());
    let up = |shape: &[usize], v: &[f64]| Tensor::from_f64(gpu, shape, v);
    // Each draw of test data takes the next seed.
    let mut seed = 0;
    let mut data = |n: usize| {
        seed += 1;
        uniform(n, seed)
    };

    for (m, k, n) in gemm::cases::CHECKS {
        let (a, b) = (data(m * k), data(k * n));
        let c = gemm::matmul(&up(&[m, k], &a)?, &up(&[k, n], &b)?)?;
        out.push("gemm", &down(&c)?, &gemm::reference::matmul(&a, &b, m, k, n), 2e-5);
    }

    for s in conv::cases::CHECKS {
        let xs = [s.batch, s.in_channels, s.height, s.width];
        let ws = [s.out_channels, s.in_channels, s.kernel, s.kernel];
        let (x, w, bias) = (data(xs.iter().product()), data(ws.iter().product()), data(s.out_channels));
        let (oh, ow) = s.out_hw();
        let dy = data(s.batch * s.out_channels * oh * ow);
        let p = conv::cases::conv2d(&s);
        let (tx, tw, tdy) = (up(&xs, &x)?, up(&ws, &w)?, up(&[s.batch, s.out_channels, oh, ow], &dy)?);
        let y = conv::forward(&tx, &tw, Some(&up(&[s.out_channels], &bias)?), p)?;
        out.push("conv2d forward", &down(&y)?, &conv::reference::forward(&s, &x, &w, Some(&bias)), 2e-5);
        let (dx, dw, db) = conv::reference::backward(&s, &x, &w, &dy);
        out.push("conv2d input gradient", &down(&conv::backward_input(tx.shape(), &tw, &tdy, p)?)?, &dx, 2e-5);
        let (gdw, gdb) = conv::backward_params(&tx, &tw, &tdy, p)?;
        out.push("conv2d weight gradient", &down(&gdw)?, &dw, 2e-5);
        out.push("conv2d bias gradient", &down(&gdb)?, &db, 2e-5);
    }

    for (batch, fin, fout) in linear::cases::CHECKS {
        let (x, w, bias, dy) = (data(batch * fin), data(fout * fin), data(fout), data(batch * fout));
        let (tx, tw, tdy) = (up(&[batch, fin], &x)?, up(&[fout, fin], &w)?, up(&[batch, fout], &dy)?);
        let y = linear::forward(&tx, &tw, Some(&up(&[fout], &bias)?))?;
        out.push("fully connected", &down(&y)?, &linear::reference::fc_forward(&x, &w, &bias, batch, fin, fout), 2e-5);
        let (dx, dw, _) = linear::reference::fc_backward(&x, &w, &dy, batch, fin, fout);
        out.push("fully connected input gradient", &down(&linear::backward_input(tx.shape(), &tw, &tdy)?)?, &dx, 2e-5);
        out.push("fully connected weight gradient", &down(&linear::backward_params(&tx, &tw, &tdy)?.0)?, &dw, 2e-5);
    }

    for (s, p) in pool::cases::checks() {
        let x = distinct(s.planes * s.height * s.width);
        let tx = up(&pool::cases::nchw(&s, s.height, s.width), &x)?;
        let (y, arg) = pool::max_forward(&tx, p)?;
        let (want, want_arg) = pool::reference::max_forward(&s, &x);
        out.push("max pool", &down(&y)?, &want, 1e-6);
        let dy = data(y.numel());
        let tdy = up(y.shape(), &dy)?;
        out.push("max pool gradient", &down(&pool::max_backward(tx.shape(), &arg, &tdy, p)?)?, &pool::reference::max_backward(&s, &want_arg, &dy), 1e-6);
        out.push("average pool", &down(&pool::avg_forward(&tx, p)?)?, &pool::reference::avg_forward(&s, &x), 1e-6);
        out.push("average pool gradient", &down(&pool::avg_backward(tx.shape(), &tdy, p)?)?, &pool::reference::avg_backward(&s, &dy), 1e-6);
    }

    for (s, l) in lrn::cases::checks() {
        let shape = [s.batch, s.channels, s.plane];
        let (x, dy) = (data(shape.iter().product()), data(shape.iter().product()));
        let tx = up(&shape, &x)?;
        let (y, scale) = lrn::forward(&tx, l)?;
        out.push("lrn", &down(&y)?, &lrn::reference::forward(&s, &x), 1e-5);
        out.push("lrn gradient", &down(&lrn::backward(&tx, &y, &scale, &up(&shape, &dy)?, l)?)?, &lrn::reference::backward(&s, &x, &dy), 1e-5);
    }

    for n in elementwise::cases::CHECK_LENGTHS {
        let (x, dy) = (data(n), data(n));
        let (tx, tdy) = (up(&[n], &x)?, up(&[n], &dy)?);
        out.push("relu", &down(&elementwise::relu(&tx)?)?, &elementwise::reference::relu_forward(&x), 1e-6);
        out.push("relu gradient", &down(&elementwise::relu_backward(&tx, &tdy)?)?, &elementwise::reference::relu_backward(&x, &dy), 1e-6);
        out.push("dropout", &down(&elementwise::dropout(&tx, 0.4, 7)?)?, &elementwise::reference::dropout(&x, 0.4, 7), 1e-6);
    }

    for (batch, plane) in concat::cases::CHECKS {
        let channels = concat::cases::CHECK_CHANNELS;
        let parts: Vec<Vec<f64>> = channels.iter().map(|c| data(batch * c * plane)).collect();
        let tensors = parts.iter().zip(channels).map(|(p, c)| up(&[batch, c, plane], p)).collect::<Result<Vec<_>>>()?;
        let cat = concat::concat_channels(&tensors.iter().collect::<Vec<_>>())?;
        let ref_parts: Vec<(&[f64], usize)> = parts.iter().map(Vec::as_slice).zip(channels).collect();
        out.push("concat", &down(&cat)?, &concat::reference::concat_channels(&ref_parts, batch, plane), 0.0);
    }
    Ok(out.0)
}
