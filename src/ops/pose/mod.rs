//! The relative-pose module and the pose loss on the GPU (shaders/pose.wgsl).

pub mod reference;

use super::{as_u32, bits, reduce};
use crate::error::{shape_err, Result};
use crate::gpu::{Kernel, Shader};
use crate::tensor::Tensor;

pub(crate) static POSE: Shader = Shader { name: "pose", source: include_str!("pose.wgsl") };

const WG: u32 = 64;

fn pairs(op: &'static str, c: &Tensor, q: &Tensor) -> Result<usize> {
    let n = c.shape().first().copied().unwrap_or(0);
    if c.shape() != [n, 3] || q.shape() != [n, 4] {
        return shape_err(op, format!("positions {:?} and quaternions {:?}: need [n, 3] and [n, 4]", c.shape(), q.shape()));
    }
    Ok(n)
}

fn same_pairs(op: &'static str, n: usize, c: &Tensor, q: &Tensor) -> Result<()> {
    if pairs(op, c, q)? != n {
        return shape_err(op, format!("{n} pairs but {:?} / {:?}", c.shape(), q.shape()));
    }
    Ok(())
}

fn params(n: usize, beta: f32, weight: f32) -> Result<[u32; 4]> {
    Ok([as_u32("pose", n)?, bits(beta), bits(weight), bits(1e-12)])
}

/// (T12 [n,3], q12 [n,4]) from the two cameras' (position, quaternion).
pub fn relative_forward(c1: &Tensor, q1: &Tensor, c2: &Tensor, q2: &Tensor) -> Result<(Tensor, Tensor)> {
    let n = pairs("relative_pose", c1, q1)?;
    same_pairs("relative_pose", n, c2, q2)?;
    let gpu = c1.gpu();
    let (t, q) = (Tensor::uninit(gpu, &[n, 3])?, Tensor::uninit(gpu, &[n, 4])?);
    gpu.dispatch(
        &Kernel::new(&POSE, "relative_forward").with("WG", WG as f64),
        &params(n, 0.0, 0.0)?,
        &[(1, c1.buffer()), (2, q1.buffer()), (3, c2.buffer()), (4, q2.buffer()), (5, t.buffer()), (6, q.buffer())],
        [n.div_ceil(WG as usize) as u32, 1, 1],
    );
    Ok((t, q))
}

/// (dc1, dq1, dc2, dq2) given the gradients of T12 and q12.
pub fn relative_backward(c1: &Tensor, q1: &Tensor, c2: &Tensor, q2: &Tensor, dt: &Tensor, dq: &Tensor) -> Result<[Tensor; 4]> {
    let n = pairs("relative_pose_backward", c1, q1)?;
    same_pairs("relative_pose_backward", n, c2, q2)?;
    same_pairs("relative_pose_backward", n, dt, dq)?;
    let gpu = c1.gpu();
    let out = [Tensor::uninit(gpu, &[n, 3])?, Tensor::uninit(gpu, &[n, 4])?, Tensor::uninit(gpu, &[n, 3])?, Tensor::uninit(gpu, &[n, 4])?];
    gpu.dispatch(
        &Kernel::new(&POSE, "relative_backward").with("WG", WG as f64),
        &params(n, 0.0, 0.0)?,
        &[
            (1, c1.buffer()),
            (2, q1.buffer()),
            (3, c2.buffer()),
            (4, q2.buffer()),
            (7, dt.buffer()),
            (8, dq.buffer()),
            (9, out[0].buffer()),
            (10, out[1].buffer()),
            (11, out[2].buffer()),
            (12, out[3].buffer()),
        ],
        [n.div_ceil(WG as usize) as u32, 1, 1],
    );
    Ok(out)
}

/// Per-pair loss terms [n, 2]: weight * ||t_hat - t||, weight * beta * ||q_hat - q||.
pub fn loss_terms(t_hat: &Tensor, q_hat: &Tensor, t: &Tensor, q: &Tensor, beta: f32, weight: f32) -> Result<Tensor> {
    let n = pairs("pose_loss", t_hat, q_hat)?;
    same_pairs("pose_loss", n, t, q)?;
    let gpu = t.gpu();
    let terms = Tensor::uninit(gpu, &[n, 2])?;
    gpu.dispatch(
        &Kernel::new(&POSE, "loss_forward").with("WG", WG as f64),
        &params(n, beta, weight)?,
        &[(1, t_hat.buffer()), (2, q_hat.buffer()), (3, t.buffer()), (4, q.buffer()), (5, terms.buffer())],
        [n.div_ceil(WG as usize) as u32, 1, 1],
    );
    Ok(terms)
}

/// The summed loss (one value) and its per-term sums [translation, rotation].
pub fn loss(t_hat: &Tensor, q_hat: &Tensor, t: &Tensor, q: &Tensor, beta: f32, weight: f32) -> Result<(Tensor, Tensor)> {
    let terms = loss_terms(t_hat, q_hat, t, q, beta, weight)?;
    let n = terms.shape()[0];
    Ok((reduce::sum_all(&terms)?, reduce::sum_outer_inner(&terms, n, 2, 1)?))
}

/// (d t_hat, d q_hat) of the summed loss, scaled by the upstream scalar gradient `g`.
pub fn loss_backward(t_hat: &Tensor, q_hat: &Tensor, t: &Tensor, q: &Tensor, beta: f32, weight: f32, g: &Tensor) -> Result<(Tensor, Tensor)> {
    let n = pairs("pose_loss_backward", t_hat, q_hat)?;
    same_pairs("pose_loss_backward", n, t, q)?;
    if g.numel() != 1 {
        return shape_err("pose_loss_backward", format!("upstream gradient {:?} is not a scalar", g.shape()));
    }
    let gpu = t.gpu();
    let (dt, dq) = (Tensor::uninit(gpu, &[n, 3])?, Tensor::uninit(gpu, &[n, 4])?);
    gpu.dispatch(
        &Kernel::new(&POSE, "loss_backward").with("WG", WG as f64),
        &params(n, beta, weight)?,
        &[(1, t_hat.buffer()), (2, q_hat.buffer()), (3, t.buffer()), (4, q.buffer()), (7, g.buffer()), (9, dt.buffer()), (10, dq.buffer())],
        [n.div_ceil(WG as usize) as u32, 1, 1],
    );
    Ok((dt, dq))
}
