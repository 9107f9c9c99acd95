//! One optimiser step in place on the GPU: SGD with (Nesterov) momentum or Adam, with L2
//! weight decay added to the gradient. `nn::optim` owns the state and the schedule; this is
//! the kernel launch.

pub mod reference;

use super::{bits, WG};
use crate::error::{shape_err, Result};
use crate::gpu::{Kernel, Shader};
use crate::tensor::Tensor;

pub(crate) static OPTIM: Shader = Shader { name: "optim", source: include_str!("optim.wgsl") };

/// The update rule with its constants for one step (Adam's bias corrections for step t).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rule {
    Sgd { momentum: f32, nesterov: bool },
    Adam { beta1: f32, beta2: f32, eps: f32, t: i32 },
}

/// `param -= lr * update(grad + weight_decay * param)`; `first` is SGD's velocity or Adam's
/// first moment, `second` Adam's second moment.
pub fn step(rule: Rule, lr: f32, weight_decay: f32, param: &Tensor, grad: &Tensor, first: &Tensor, second: Option<&Tensor>) -> Result<()> {
    for (what, t) in [("gradient", Some(grad)), ("first moment", Some(first)), ("second moment", second)] {
        if let Some(t) = t.filter(|t| t.shape() != param.shape()) {
            return shape_err("optimizer", format!("parameter is {:?} but its {what} {:?}", param.shape(), t.shape()));
        }
    }
    let gpu = param.gpu();
    let n = param.numel() as u32;
    let (entry, words, buffers): (&str, [u32; 10], Vec<(u32, &wgpu::Buffer)>) = match rule {
        Rule::Sgd { momentum, nesterov } => {
            ("sgd", [n, bits(lr), bits(weight_decay), bits(momentum), nesterov as u32, 0, 0, 0, 0, 0], vec![(1, grad.buffer()), (2, param.buffer()), (3, first.buffer())])
        }
        Rule::Adam { beta1, beta2, eps, t } => {
            let Some(second) = second else { return shape_err("optimizer", "Adam needs a second moment") };
            (
                "adam",
                [n, bits(lr), bits(weight_decay), 0, 0, bits(beta1), bits(beta2), bits(eps), bits(1.0 - beta1.powi(t)), bits(1.0 - beta2.powi(t))],
                vec![(1, grad.buffer()), (2, param.buffer()), (3, first.buffer()), (4, second.buffer())],
            )
        }
    };
    gpu.dispatch(&Kernel::new(&OPTIM, entry).with("WG", WG as f64), &words, &buffers, gpu.grid_1d(param.numel(), WG));
    Ok(())
}
