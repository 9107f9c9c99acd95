//! The differentiable ops: each runs its forward kernels and records the backward that the
//! op module provides.

use super::{Tape, Var};
use crate::error::{shape_err, Result};
use crate::ops::conv::{self, Conv2d};
use crate::ops::lrn::{self, Lrn};
use crate::ops::pool::{self, Pool2d};
use crate::ops::{concat, elementwise, linear, reduce};
use crate::tensor::Tensor;

impl Tape {
    /// Convolution with optional bias.
    pub fn conv2d(&mut self, x: &Var, w: &Var, b: Option<&Var>, p: Conv2d) -> Result<Var> {
        self.conv2d_activated(x, w, b, p, false)
    }

    /// Convolution then ReLU as one op: the ReLU runs in the convolution's GEMM stores,
    /// and the backward masks dy by y > 0 (the same mask as by the pre-activation > 0).
    pub fn conv2d_relu(&mut self, x: &Var, w: &Var, b: Option<&Var>, p: Conv2d) -> Result<Var> {
        self.conv2d_activated(x, w, b, p, true)
    }

    fn conv2d_activated(&mut self, x: &Var, w: &Var, b: Option<&Var>, p: Conv2d, relu: bool) -> Result<Var> {
        let b_value = b.map(|b| &b.value);
        let y = if relu { conv::forward_relu(&x.value, &w.value, b_value, p)? } else { conv::forward(&x.value, &w.value, b_value, p)? };
        let (xs, ws) = (x.value.clone(), w.value.clone());
        let ys = relu.then(|| y.clone());
        let mut inputs = vec![x, w];
        inputs.extend(b);
        Ok(self.record("conv2d", &inputs, y, move |dy, want| {
            let masked = ys.as_ref().map(|y| elementwise::relu_backward(y, dy)).transpose()?;
            let dy = masked.as_ref().unwrap_or(dy);
            let dx = if want[0] { Some(conv::backward_input(xs.shape(), &ws, dy, p)?) } else { None };
            let (dw, db) = if want[1] || want.get(2) == Some(&true) {
                let (dw, db) = conv::backward_params(&xs, &ws, dy, p)?;
                (Some(dw), Some(db))
            } else {
                (None, None)
            };
            let mut out = vec![dx, dw];
            if want.len() == 3 {
                out.push(db);
            }
            Ok(out)
        }))
    }

    /// Fully connected layer y = x W^T + b (x flattened past the batch axis).
    pub fn linear(&mut self, x: &Var, w: &Var, b: Option<&Var>) -> Result<Var> {
        self.linear_activated(x, w, b, false)
    }

    /// Fully connected layer then ReLU as one op (as `conv2d_relu`).
    pub fn linear_relu(&mut self, x: &Var, w: &Var, b: Option<&Var>) -> Result<Var> {
        self.linear_activated(x, w, b, true)
    }

    fn linear_activated(&mut self, x: &Var, w: &Var, b: Option<&Var>, relu: bool) -> Result<Var> {
        let b_value = b.map(|b| &b.value);
        let y = if relu { linear::forward_relu(&x.value, &w.value, b_value)? } else { linear::forward(&x.value, &w.value, b_value)? };
        let (xs, ws) = (x.value.clone(), w.value.clone());
        let ys = relu.then(|| y.clone());
        let mut inputs = vec![x, w];
        inputs.extend(b);
        Ok(self.record("linear", &inputs, y, move |dy, want| {
            let masked = ys.as_ref().map(|y| elementwise::relu_backward(y, dy)).transpose()?;
            let dy = masked.as_ref().unwrap_or(dy);
            let dx = if want[0] { Some(linear::backward_input(xs.shape(), &ws, dy)?) } else { None };
            let (dw, db) = linear::backward_params(&xs, &ws, dy)?;
            let mut out = vec![dx, Some(dw)];
            if want.len() == 3 {
                out.push(Some(db));
            }
            Ok(out)
        }))
    }

    pub fn relu(&mut self, x: &Var) -> Result<Var> {
        let y = elementwise::relu(&x.value)?;
        let xs = x.value.clone();
        Ok(self.record("relu", &[x], y, move |dy, _| Ok(vec![Some(elementwise::relu_backward(&xs, dy)?)])))
    }

    /// Inverted dropout; `seed` fixes the mask (the backward reuses it).
    pub fn dropout(&mut self, x: &Var, p: f32, seed: u32) -> Result<Var> {
        let y = elementwise::dropout(&x.value, p, seed)?;
        Ok(self.record("dropout", &[x], y, move |dy, _| Ok(vec![Some(elementwise::dropout(dy, p, seed)?)])))
    }

    pub fn max_pool(&mut self, x: &Var, p: Pool2d) -> Result<Var> {
        let (y, argmax) = pool::max_forward(&x.value, p)?;
        let shape = x.shape().to_vec();
        Ok(self.record("max_pool", &[x], y, move |dy, _| Ok(vec![Some(pool::max_backward(&shape, &argmax, dy, p)?)])))
    }

    pub fn avg_pool(&mut self, x: &Var, p: Pool2d) -> Result<Var> {
        let y = pool::avg_forward(&x.value, p)?;
        let shape = x.shape().to_vec();
        Ok(self.record("avg_pool", &[x], y, move |dy, _| Ok(vec![Some(pool::avg_backward(&shape, dy, p)?)])))
    }

    pub fn lrn(&mut self, x: &Var, p: Lrn) -> Result<Var> {
        let (y, scale) = lrn::forward(&x.value, p)?;
        let (xs, ys) = (x.value.clone(), y.clone());
        Ok(self.record("lrn", &[x], y, move |dy, _| Ok(vec![Some(lrn::backward(&xs, &ys, &scale, dy, p)?)])))
    }

    pub fn concat_channels(&mut self, parts: &[&Var]) -> Result<Var> {
        let values: Vec<&Tensor> = parts.iter().map(|v| &v.value).collect();
        let y = concat::concat_channels(&values)?;
        let channels: Vec<usize> = parts.iter().map(|v| v.shape()[1]).collect();
        Ok(self.record("concat", parts, y, move |dy, _| {
            Ok(concat::split_channels(dy, &channels)?.into_iter().map(Some).collect())
        }))
    }

    pub fn slice_batch(&mut self, x: &Var, start: usize, len: usize) -> Result<Var> {
        let y = concat::slice_batch(&x.value, start, len)?;
        let (gpu, shape) = (x.value.gpu().clone(), x.shape().to_vec());
        Ok(self.record("slice_batch", &[x], y, move |dy, _| {
            let dx = Tensor::zeros(&gpu, &shape)?;
            concat::write_batch(&dx, start, dy)?;
            Ok(vec![Some(dx)])
        }))
    }

    pub fn add(&mut self, a: &Var, b: &Var) -> Result<Var> {
        let y = elementwise::add(&a.value, &b.value)?;
        Ok(self.record("add", &[a, b], y, |dy, _| Ok(vec![Some(dy.clone()), Some(dy.clone())])))
    }

    pub fn mul(&mut self, a: &Var, b: &Var) -> Result<Var> {
        let y = elementwise::mul(&a.value, &b.value)?;
        let (av, bv) = (a.value.clone(), b.value.clone());
        Ok(self.record("mul", &[a, b], y, move |dy, want| {
            let da = if want[0] { Some(elementwise::mul(dy, &bv)?) } else { None };
            let db = if want[1] { Some(elementwise::mul(dy, &av)?) } else { None };
            Ok(vec![da, db])
        }))
    }

    pub fn scale(&mut self, x: &Var, alpha: f32) -> Result<Var> {
        let y = elementwise::scale(&x.value, alpha)?;
        Ok(self.record("scale", &[x], y, move |dy, _| Ok(vec![Some(elementwise::scale(dy, alpha)?)])))
    }

    /// The sum of all elements (a one-element tensor).
    pub fn sum(&mut self, x: &Var) -> Result<Var> {
        let y = reduce::sum_all(&x.value)?;
        let (gpu, shape) = (x.value.gpu().clone(), x.shape().to_vec());
        Ok(self.record("sum", &[x], y, move |dy, _| Ok(vec![Some(broadcast_scalar(&gpu, &shape, dy, 1.0)?)])))
    }

    pub fn mean(&mut self, x: &Var) -> Result<Var> {
        let y = reduce::mean_all(&x.value)?;
        let (gpu, shape) = (x.value.gpu().clone(), x.shape().to_vec());
        let n = x.value.numel() as f32;
        Ok(self.record("mean", &[x], y, move |dy, _| Ok(vec![Some(broadcast_scalar(&gpu, &shape, dy, 1.0 / n)?)])))
    }

    pub fn reshape(&mut self, x: &Var, shape: &[usize]) -> Result<Var> {
        let y = x.value.reshape(shape)?;
        let orig = x.shape().to_vec();
        Ok(self.record("reshape", &[x], y, move |dy, _| Ok(vec![Some(dy.reshape(&orig)?)])))
    }
}

/// A tensor of `shape` filled with alpha * the one value of `g`, built on the device (the
/// scalar gradient stays on the GPU: no read-back inside backward).
fn broadcast_scalar(gpu: &crate::Gpu, shape: &[usize], g: &Tensor, alpha: f32) -> Result<Tensor> {
    if g.numel() != 1 {
        return shape_err("broadcast", format!("{:?} is not a scalar", g.shape()));
    }
    let n = crate::tensor::numel(shape);
    // A [1] x [1, n] product with alpha: the GEMM kernel already broadcasts.
    let ones = elementwise::full(gpu, &[1, n], 1.0)?;
    let out = Tensor::uninit(gpu, shape)?;
    let mut gm = crate::ops::gemm::Gemm::new(1, n, 1);
    gm.alpha = alpha;
    use crate::ops::gemm::View;
    crate::ops::gemm::gemm(&gm, g, View::row_major(1), &ones, View::row_major(n), &out, View::row_major(n), None, None)?;
    Ok(out)
}

impl Tape {
    /// The relative pose of camera 2 w.r.t. camera 1 from predicted absolute poses:
    /// (T12 [n,3], q12 [n,4]). Two outputs, recorded as two nodes whose backward steps add
    /// up (the module's backward is linear in the two output gradients).
    pub fn relative_pose(&mut self, c1: &Var, q1: &Var, c2: &Var, q2: &Var) -> Result<(Var, Var)> {
        let (t, q) = crate::ops::pose::relative_forward(&c1.value, &q1.value, &c2.value, &q2.value)?;
        let saved = [c1.value.clone(), q1.value.clone(), c2.value.clone(), q2.value.clone()];
        let saved2 = saved.clone();
        let t_var = self.record("relative_pose.t", &[c1, q1, c2, q2], t, move |dt, _| {
            let dq = Tensor::zeros(dt.gpu(), &[dt.shape()[0], 4])?;
            let [a, b, c, d] = crate::ops::pose::relative_backward(&saved[0], &saved[1], &saved[2], &saved[3], dt, &dq)?;
            Ok(vec![Some(a), Some(b), Some(c), Some(d)])
        });
        let q_var = self.record("relative_pose.q", &[c1, q1, c2, q2], q, move |dq, _| {
            let dt = Tensor::zeros(dq.gpu(), &[dq.shape()[0], 3])?;
            let [a, b, c, d] = crate::ops::pose::relative_backward(&saved2[0], &saved2[1], &saved2[2], &saved2[3], &dt, dq)?;
            Ok(vec![Some(a), Some(b), Some(c), Some(d)])
        });
        Ok((t_var, q_var))
    }

    /// weight * sum over pairs of (||t_hat - t|| + beta ||q_hat - q||), and the two summed
    /// terms [translation, rotation] for logging (not differentiable).
    pub fn pose_loss(&mut self, t_hat: &Var, q_hat: &Var, t: &Tensor, q: &Tensor, beta: f32, weight: f32) -> Result<(Var, Tensor)> {
        let (loss, terms) = crate::ops::pose::loss(&t_hat.value, &q_hat.value, t, q, beta, weight)?;
        let (th, qh, tt, qt) = (t_hat.value.clone(), q_hat.value.clone(), t.clone(), q.clone());
        let var = self.record("pose_loss", &[t_hat, q_hat], loss, move |g, _| {
            let (dt, dq) = crate::ops::pose::loss_backward(&th, &qh, &tt, &qt, beta, weight, g)?;
            Ok(vec![Some(dt), Some(dq)])
        });
        Ok((var, terms))
    }
}
