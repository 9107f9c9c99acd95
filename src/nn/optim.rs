//! Optimisers as kernels (shaders/optim.wgsl): SGD with (Nesterov) momentum and Adam, L2
//! weight decay on the parameters that want it, and a step learning-rate schedule.

use crate::error::{shape_err, Result};
use crate::gpu::{Gpu, Kernel};
use crate::ops::{bits, OPTIM, WG};
use crate::tensor::Tensor;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum OptimizerKind {
    Sgd { momentum: f32, nesterov: bool },
    Adam { beta1: f32, beta2: f32, eps: f32 },
}

/// lr = base * gamma ^ floor(step / every): the authors decay by 0.9 every 80 epochs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepSchedule {
    pub base: f32,
    pub gamma: f32,
    /// Steps between decays (0: constant).
    pub every: u64,
}

impl StepSchedule {
    pub fn constant(lr: f32) -> StepSchedule {
        StepSchedule { base: lr, gamma: 1.0, every: 0 }
    }

    pub fn at(&self, step: u64) -> f32 {
        if self.every == 0 {
            return self.base;
        }
        self.base * self.gamma.powi((step / self.every) as i32)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OptimizerConfig {
    pub kind: OptimizerKind,
    pub schedule: StepSchedule,
    pub weight_decay: f32,
}

/// The state of one parameter: SGD's velocity, or Adam's two moments.
pub struct Slot {
    pub first: Tensor,
    pub second: Option<Tensor>,
}

pub struct Optimizer {
    pub config: OptimizerConfig,
    /// Steps taken so far (the schedule and Adam's bias correction read it).
    pub step: u64,
    slots: Vec<Option<Slot>>,
}

impl Optimizer {
    pub fn new(config: OptimizerConfig, parameters: usize) -> Optimizer {
        Optimizer { config, step: 0, slots: (0..parameters).map(|_| None).collect() }
    }

    pub fn learning_rate(&self) -> f32 {
        self.config.schedule.at(self.step)
    }

    /// The state tensors of parameter `i` (created on its first update).
    pub fn slot(&self, i: usize) -> Option<&Slot> {
        self.slots.get(i).and_then(Option::as_ref)
    }

    /// Restores parameter `i`'s state (from a checkpoint).
    pub fn set_slot(&mut self, i: usize, slot: Slot) {
        if i >= self.slots.len() {
            self.slots.resize_with(i + 1, || None);
        }
        self.slots[i] = Some(slot);
    }

    /// The same state on another device (a data-parallel replica starts where this is).
    pub fn to_device(&self, gpu: &Gpu) -> Result<Optimizer> {
        let slots = self
            .slots
            .iter()
            .map(|slot| {
                slot.as_ref()
                    .map(|s| Ok(Slot { first: s.first.to_device(gpu)?, second: s.second.as_ref().map(|t| t.to_device(gpu)).transpose()? }))
                    .transpose()
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Optimizer { config: self.config, step: self.step, slots })
    }

    /// One update of every parameter: (index, parameter, gradient, decays?).
    pub fn update(&mut self, params: &[(usize, &Tensor, &Tensor, bool)]) -> Result<()> {
        let lr = self.learning_rate();
        let t = (self.step + 1) as i32;
        for &(i, param, grad, decays) in params {
            if param.shape() != grad.shape() {
                return shape_err("optimizer", format!("parameter {i} is {:?} but its gradient {:?}", param.shape(), grad.shape()));
            }
            if i >= self.slots.len() {
                self.slots.resize_with(i + 1, || None);
            }
            let gpu = param.gpu();
            let adam = matches!(self.config.kind, OptimizerKind::Adam { .. });
            if self.slots[i].is_none() {
                let first = Tensor::zeros(gpu, param.shape())?;
                let second = if adam { Some(Tensor::zeros(gpu, param.shape())?) } else { None };
                self.slots[i] = Some(Slot { first, second });
            }
            let slot = self.slots[i].as_ref().expect("just made");
            let wd = if decays { self.config.weight_decay } else { 0.0 };
            let n = param.numel() as u32;
            let (entry, params_words, buffers): (&str, [u32; 10], Vec<(u32, &wgpu::Buffer)>) = match self.config.kind {
                OptimizerKind::Sgd { momentum, nesterov } => (
                    "sgd",
                    [n, bits(lr), bits(wd), bits(momentum), nesterov as u32, 0, 0, 0, 0, 0],
                    vec![(1, grad.buffer()), (2, param.buffer()), (3, slot.first.buffer())],
                ),
                OptimizerKind::Adam { beta1, beta2, eps } => (
                    "adam",
                    [n, bits(lr), bits(wd), 0, 0, bits(beta1), bits(beta2), bits(eps), bits(1.0 - beta1.powi(t)), bits(1.0 - beta2.powi(t))],
                    vec![
                        (1, grad.buffer()),
                        (2, param.buffer()),
                        (3, slot.first.buffer()),
                        (4, slot.second.as_ref().expect("adam has two moments").buffer()),
                    ],
                ),
            };
            gpu.dispatch(&Kernel::new(&OPTIM, entry).with("WG", WG as f64), &params_words, &buffers, gpu.grid_1d(param.numel(), WG));
        }
        self.step += 1;
        Ok(())
    }
}

/// The f64 reference of one step for one element stream (tests check the kernels with it).
pub fn reference_step(kind: OptimizerKind, lr: f64, wd: f64, t: u64, w: &mut [f64], grad: &[f64], s1: &mut [f64], s2: &mut [f64]) {
    for i in 0..w.len() {
        let g = grad[i] + wd * w[i];
        match kind {
            OptimizerKind::Sgd { momentum, nesterov } => {
                let mu = momentum as f64;
                s1[i] = mu * s1[i] + g;
                let update = if nesterov { g + mu * s1[i] } else { s1[i] };
                w[i] -= lr * update;
            }
            OptimizerKind::Adam { beta1, beta2, eps } => {
                let (b1, b2) = (beta1 as f64, beta2 as f64);
                s1[i] = b1 * s1[i] + (1.0 - b1) * g;
                s2[i] = b2 * s2[i] + (1.0 - b2) * g * g;
                let (c1, c2) = (1.0 - b1.powi(t as i32), 1.0 - b2.powi(t as i32));
                w[i] -= lr * (s1[i] / c1) / ((s2[i] / c2).sqrt() + eps as f64);
            }
        }
    }
}
