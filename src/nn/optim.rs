//! Optimisers: SGD with (Nesterov) momentum and Adam, L2 weight decay on the parameters that
//! want it, and a step learning-rate schedule. The state lives here; each step is the kernel
//! of `ops::optim`.

use crate::error::{shape_err, Result};
use crate::gpu::Gpu;
use crate::ops::optim::{self, Rule};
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
    /// Whether the weight decay also reaches the layers that output positions in metres
    /// (`*_fc_xyz.weight`). Decaying them pulls every predicted position towards the
    /// origin, which a relative translation inherits as a length that is too short
    /// (docs/EXPERIMENTS.md). Runs written before the option decayed them.
    #[serde(default = "decays_xyz_by_default")]
    pub xyz_decay: bool,
}

fn decays_xyz_by_default() -> bool {
    true
}

/// A layer that outputs positions (absolute centres, or RPNetFC's T12), which
/// `OptimizerConfig::xyz_decay` may exempt from the weight decay.
pub fn is_xyz_output(parameter: &str) -> bool {
    parameter.ends_with("_fc_xyz.weight")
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
            let rule = match self.config.kind {
                OptimizerKind::Sgd { momentum, nesterov } => Rule::Sgd { momentum, nesterov },
                OptimizerKind::Adam { beta1, beta2, eps } => Rule::Adam { beta1, beta2, eps, t },
            };
            optim::step(rule, lr, wd, param, grad, &slot.first, slot.second.as_ref())?;
        }
        self.step += 1;
        Ok(())
    }
}
