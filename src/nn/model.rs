//! A model on the device: its config, parameters (initialised, imported or loaded), one
//! training step (forward, backward, optimiser update), and inference.

use super::backend::{self, ParamSpec};
use super::googlenet::{self, ModelConfig, Targets};
use super::optim::{is_xyz_output, Optimizer};
use crate::autograd::Tape;
use crate::rng::Rng;
use crate::error::{shape_err, Result};
use crate::gpu::Gpu;
use crate::tensor::Tensor;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Init {
    /// Uniform in +-sqrt(6 / (fan_in + fan_out)) (Caffe's "xavier", GoogLeNet's filler).
    Xavier,
    /// Uniform in +-sqrt(6 / fan_in), for ReLU layers.
    He,
}

/// What one batch's forward and backward pass give: the loss and its named terms (values
/// on the device) and every parameter's gradient, in spec order.
pub struct BatchGradients {
    pub total: Tensor,
    pub terms: Vec<(String, Tensor)>,
    pub grads: Vec<Tensor>,
}

pub struct Model {
    pub config: ModelConfig,
    pub specs: Vec<ParamSpec>,
    pub params: Vec<Tensor>,
}

/// Host-side values of the initial parameters, by spec.
pub fn initial_values(specs: &[ParamSpec], init: Init, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = Rng::new(seed);
    specs
        .iter()
        .map(|s| {
            let n: usize = s.shape.iter().product();
            if !s.decays {
                // Biases start at 0, except the quaternion heads', which start at the
                // identity rotation so that the relative-pose module sees unit-scale rotations.
                let mut b = vec![0.0f32; n];
                if s.name.ends_with("_wpqr.bias") {
                    b[0] = 1.0;
                }
                return b;
            }
            let receptive: usize = s.shape[2..].iter().product();
            let (fan_in, fan_out) = (s.shape[1] * receptive, s.shape[0] * receptive);
            let limit = match init {
                Init::Xavier => (6.0 / (fan_in + fan_out) as f64).sqrt(),
                Init::He => (6.0 / fan_in as f64).sqrt(),
            };
            (0..n).map(|_| ((rng.unit() * 2.0 - 1.0) * limit) as f32).collect()
        })
        .collect()
}

/// The losses of one step, read back.
#[derive(Debug, Clone)]
pub struct StepLosses {
    pub total: f32,
    pub terms: Vec<(String, f32)>,
}

/// Reads a step's loss values and `extra` tensors (a replica's gradients) back in one wait.
pub fn read_step(total: &Tensor, terms: &[(String, Tensor)], extra: &[Tensor]) -> Result<(StepLosses, Vec<Vec<f32>>)> {
    let wanted: Vec<&Tensor> = std::iter::once(total).chain(terms.iter().map(|(_, t)| t)).chain(extra).collect();
    let mut values = Tensor::read_all(&wanted)?.into_iter();
    let total = values.next().expect("the total was read")[0];
    let terms = terms.iter().map(|(name, _)| (name.clone(), values.next().expect("each term was read")[0])).collect();
    Ok((StepLosses { total, terms }, values.collect()))
}

impl Model {
    pub fn new(gpu: &Gpu, config: ModelConfig, init: Init, seed: u64) -> Result<Model> {
        let specs = googlenet::parameter_specs(&config)?;
        let params = initial_values(&specs, init, seed)
            .iter()
            .zip(&specs)
            .map(|(v, s)| Tensor::from_slice(gpu, &s.shape, v))
            .collect::<Result<Vec<_>>>()?;
        Ok(Model { config, specs, params })
    }

    /// Total number of scalar parameters.
    pub fn parameter_count(&self) -> usize {
        self.specs.iter().map(|s| s.shape.iter().product::<usize>()).sum()
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.specs.iter().position(|s| s.name == name)
    }

    /// Forward and backward of the loss on one batch, recorded on a fresh tape.
    pub fn gradients(&self, images: &Tensor, targets: &Targets<Tensor>, seed: u32) -> Result<BatchGradients> {
        self.gradients_profiled(images, targets, seed, false).map(|(g, _)| g)
    }

    /// As `gradients`; with `profile`, also where the time went (see `autograd::Profile`).
    pub fn gradients_profiled(
        &self,
        images: &Tensor,
        targets: &Targets<Tensor>,
        seed: u32,
        profile: bool,
    ) -> Result<(BatchGradients, Option<crate::autograd::Profile>)> {
        let mut tape = Tape::new();
        if profile {
            tape.enable_profile();
        }
        let vars = backend::tape_params(&mut tape, &self.specs, &self.params);
        let images_v = tape.constant(images.clone());
        let t = Targets {
            abs_c: tape.constant(targets.abs_c.clone()),
            abs_q: tape.constant(targets.abs_q.clone()),
            rel_t: tape.constant(targets.rel_t.clone()),
            rel_q: tape.constant(targets.rel_q.clone()),
        };
        let (total, terms) = {
            let mut gpu_backend = backend::Gpu { tape: &mut tape, params: &vars };
            googlenet::loss(&mut gpu_backend, &self.config, &images_v, &t, seed)?
        };
        let total_t = total.value().clone();
        let terms_t: Vec<(String, Tensor)> = terms.into_iter().map(|(n, v)| (n, v.value().clone())).collect();
        let (grads, profile) = tape.backward_profiled(&total)?;
        let mut out = Vec::with_capacity(self.specs.len());
        for s in &self.specs {
            let v = &vars[&s.name];
            out.push(match grads.get(v) {
                Some(g) => g.clone(),
                None => Tensor::zeros(images.gpu(), &s.shape)?,
            });
        }
        Ok((BatchGradients { total: total_t, terms: terms_t, grads: out }, profile))
    }

    /// One training step: gradients, then the optimiser's update of every parameter.
    /// Reads back only the loss values.
    pub fn train_step(&mut self, opt: &mut Optimizer, images: &Tensor, targets: &Targets<Tensor>, seed: u32) -> Result<StepLosses> {
        let BatchGradients { total, terms, grads } = self.gradients(images, targets, seed)?;
        self.apply_gradients(opt, &grads)?;
        Ok(read_step(&total, &terms, &[])?.0)
    }

    /// The optimiser's update of every parameter with `grads` (in spec order).
    pub fn apply_gradients(&mut self, opt: &mut Optimizer, grads: &[Tensor]) -> Result<()> {
        if grads.len() != self.params.len() {
            return shape_err("apply_gradients", format!("{} gradients for {} parameters", grads.len(), self.params.len()));
        }
        let xyz_decay = opt.config.xyz_decay;
        let decays = |s: &ParamSpec| s.decays && (xyz_decay || !is_xyz_output(&s.name));
        let updates: Vec<(usize, &Tensor, &Tensor, bool)> =
            self.params.iter().zip(grads).zip(&self.specs).enumerate().map(|(i, ((p, g), s))| (i, p, g, decays(s))).collect();
        opt.update(&updates)
    }

    /// The same model on another device (a data-parallel replica).
    pub fn to_device(&self, gpu: &Gpu) -> Result<Model> {
        let params = self.params.iter().map(|p| p.to_device(gpu)).collect::<Result<Vec<_>>>()?;
        Ok(Model { config: self.config, specs: self.specs.clone(), params })
    }

    /// Inference on an inference tape (nothing recorded): every head's xyz and wpqr read back,
    /// [N,3] and [N,4] each.
    pub fn predict(&self, images: &Tensor) -> Result<Vec<googlenet::Head<Vec<f32>>>> {
        let mut tape = Tape::inference();
        let vars = backend::tape_params(&mut tape, &self.specs, &self.params);
        let images_v = tape.constant(images.clone());
        let mut cfg = self.config;
        cfg.dropout = false;
        let heads = {
            let mut b = backend::Gpu { tape: &mut tape, params: &vars };
            googlenet::heads(&mut b, &cfg, &images_v, 0)?
        };
        heads.into_iter().map(|h| Ok(googlenet::Head { name: h.name, xyz: h.xyz.value().to_vec()?, wpqr: h.wpqr.value().to_vec()?, weight: h.weight })).collect()
    }

    /// Replaces the parameters with host values (checked by name order and shape).
    pub fn set_parameters(&mut self, gpu: &Gpu, values: &[Vec<f32>]) -> Result<()> {
        if values.len() != self.specs.len() {
            return shape_err("parameters", format!("{} tensors for {} parameters", values.len(), self.specs.len()));
        }
        for (i, (s, v)) in self.specs.iter().zip(values).enumerate() {
            self.params[i] = Tensor::from_slice(gpu, &s.shape, v).map_err(|_| crate::Error::Shape {
                op: "parameters",
                detail: format!("{} needs {} values, got {}", s.name, s.shape.iter().product::<usize>(), v.len()),
            })?;
        }
        Ok(())
    }
}
