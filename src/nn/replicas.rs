//! Data parallelism over several devices. Each replica holds the same parameters and
//! optimiser state on its own device and computes the gradient of its share of the batch's
//! pairs; the shares' gradients are summed on the host (the loss is a sum over pairs, so
//! the sum is the whole batch's gradient) and every replica applies that same update, so
//! the replicas stay identical.
//!
//! Why on one adapter: lavapipe runs each dispatch on a thread pool and waits for it, and
//! the small dispatches of a small network leave a core idle; two devices with one thread
//! each keep both cores busy (measured in docs/BENCHMARKS.md). On a real GPU one replica is the rule.

use super::googlenet::Targets;
use super::model::{read_step, Model, StepLosses};
use super::optim::Optimizer;
use crate::error::{Error, Result};
use crate::gpu::Gpu;
use crate::tensor::Tensor;
use std::ops::Range;

/// One model and its optimiser on one device.
pub struct Replica {
    pub gpu: Gpu,
    pub model: Model,
    pub opt: Optimizer,
}

pub struct Replicas {
    replicas: Vec<Replica>,
    /// Whether the replicas have compiled their kernels together (`warm_up`).
    warmed: bool,
}

/// What one replica computed, read back: its losses and its gradients.
struct Share {
    losses: StepLosses,
    grads: Vec<Vec<f32>>,
}

/// How many data-parallel replicas to train on by default: one per core on a CPU adapter
/// (lavapipe runs one device per thread, so replicas are how a CPU's cores are used),
/// one on a GPU.
pub fn default_count(cpu_adapter: bool) -> usize {
    if cpu_adapter {
        crate::workers::default_count()
    } else {
        1
    }
}

/// Splits `pairs` into `parts` contiguous ranges whose lengths differ by at most one (the
/// first ones longer); ranges may be empty when there are fewer pairs than parts.
pub fn split_pairs(pairs: usize, parts: usize) -> Vec<Range<usize>> {
    let (base, extra) = (pairs / parts, pairs % parts);
    let mut start = 0;
    (0..parts)
        .map(|i| {
            let len = base + usize::from(i < extra);
            start += len;
            start - len..start
        })
        .collect()
}

/// The dropout seed of replica `r`: replica 0 keeps the step's seed, so one replica trains
/// exactly as a plain model does.
fn replica_seed(seed: u32, r: usize) -> u32 {
    seed.wrapping_add((r as u32).wrapping_mul(0x9E37_79B9))
}

/// A replica thread's result; a panic there becomes an error here.
fn joined<T>(worker: std::thread::ScopedJoinHandle<'_, Result<T>>) -> Result<T> {
    crate::gpu::joined(worker, "a replica's thread")
}

impl Replicas {
    /// `count` replicas: the given model and optimiser first, copies on sibling devices of
    /// its adapter after it.
    pub fn new(primary: Replica, count: usize) -> Result<Replicas> {
        let mut replicas = Vec::with_capacity(count.max(1));
        for r in 1..count {
            let gpu = primary.gpu.sibling().map_err(|e| Error::Device(format!("opening replica {} of {count}: {e} (--replicas 1 trains on one device)", r + 1)))?;
            let model = primary.model.to_device(&gpu)?;
            let opt = primary.opt.to_device(&gpu)?;
            replicas.push(Replica { gpu, model, opt });
        }
        replicas.insert(0, primary);
        Ok(Replicas { replicas, warmed: false })
    }

    pub fn len(&self) -> usize {
        self.replicas.len()
    }

    pub fn is_empty(&self) -> bool {
        self.replicas.is_empty()
    }

    /// The first replica: what is evaluated and checkpointed (all are equal).
    pub fn primary(&self) -> &Replica {
        &self.replicas[0]
    }

    pub fn all(&self) -> &[Replica] {
        &self.replicas
    }

    /// A new learning-rate schedule for every replica's optimiser (a run whose budget
    /// shortened it keeps its cuts at their share of the run).
    pub fn set_schedule(&mut self, schedule: crate::nn::optim::StepSchedule) {
        for r in &mut self.replicas {
            r.opt.config.schedule = schedule;
        }
    }

    /// One training step on a batch of `pairs` pairs. `inputs(gpu, range)` builds the images
    /// and targets of the pairs in `range` on `gpu` (each replica's share, on its device).
    pub fn train_step<F>(&mut self, pairs: usize, seed: u32, inputs: F) -> Result<StepLosses>
    where
        F: Fn(&Gpu, Range<usize>) -> Result<(Tensor, Targets<Tensor>)> + Sync,
    {
        if let [only] = self.replicas.as_mut_slice() {
            let (images, targets) = inputs(&only.gpu, 0..pairs)?;
            return only.model.train_step(&mut only.opt, &images, &targets, seed);
        }
        let ranges = split_pairs(pairs, self.replicas.len());
        if !self.warmed {
            self.warm_up(&ranges, seed, &inputs)?;
            self.warmed = true;
        }
        let shares: Vec<Result<Option<Share>>> = std::thread::scope(|scope| {
            let workers: Vec<_> = self
                .replicas
                .iter()
                .zip(&ranges)
                .enumerate()
                .map(|(r, (replica, range))| {
                    let inputs = &inputs;
                    scope.spawn(move || {
                        if range.is_empty() {
                            return Ok(None);
                        }
                        let (images, targets) = inputs(&replica.gpu, range.clone())?;
                        replica.share(&images, &targets, replica_seed(seed, r)).map(Some)
                    })
                })
                .collect();
            workers.into_iter().map(joined).collect()
        });
        let mut shares = shares.into_iter().collect::<Result<Vec<_>>>()?.into_iter().flatten();
        let mut sum = shares.next().ok_or_else(|| Error::Training("an empty batch".into()))?;
        for share in shares {
            sum.losses.total += share.losses.total;
            for (acc, (_, v)) in sum.losses.terms.iter_mut().zip(&share.losses.terms) {
                acc.1 += v;
            }
            for (acc, g) in sum.grads.iter_mut().zip(&share.grads) {
                acc.iter_mut().zip(g).for_each(|(a, b)| *a += b);
            }
        }
        let grads = &sum.grads;
        std::thread::scope(|scope| {
            let workers: Vec<_> = self.replicas.iter_mut().map(|replica| scope.spawn(move || replica.apply(grads))).collect();
            workers.into_iter().try_for_each(joined)
        })?;
        Ok(sum.losses)
    }

    /// Before the first step: every replica goes through its share's gradients at once,
    /// running only the first dispatch of each new kernel it is the first replica to meet
    /// (`Gpu::share_compiles`); what that computes is dropped. On lavapipe a kernel is
    /// compiled when it first runs, on its device's one queue thread, seconds each for the
    /// large GEMM and convolution kernels (the built-in job's network needs 64: about two
    /// minutes of LLVM on one core with an empty shader cache); each replica compiling all
    /// of them itself kept every core on the same work. Mesa's shader cache serves each
    /// replica the others' kernels in the first step, which computes exactly what it did
    /// before (the warm-up changes no parameter or optimiser state).
    fn warm_up<F>(&self, ranges: &[Range<usize>], seed: u32, inputs: &F) -> Result<()>
    where
        F: Fn(&Gpu, Range<usize>) -> Result<(Tensor, Targets<Tensor>)> + Sync,
    {
        let busy: Vec<(&Replica, &Range<usize>)> = self.replicas.iter().zip(ranges).filter(|(_, range)| !range.is_empty()).collect();
        let gpus: Vec<&Gpu> = busy.iter().map(|(replica, _)| &replica.gpu).collect();
        crate::gpu::warm_up_together(&gpus, |i, gpu| {
            let (replica, range) = busy[i];
            let (images, targets) = inputs(gpu, range.clone())?;
            replica.model.gradients(&images, &targets, seed).map(|_| ())
        })
    }
}

impl Replica {
    /// The loss and gradients of one share of the batch, read back in one wait.
    fn share(&self, images: &Tensor, targets: &Targets<Tensor>, seed: u32) -> Result<Share> {
        let super::model::BatchGradients { total, terms, grads } = self.model.gradients(images, targets, seed)?;
        let (losses, grads) = read_step(&total, &terms, &grads)?;
        Ok(Share { losses, grads })
    }

    /// The optimiser's update with the whole batch's gradients.
    fn apply(&mut self, grads: &[Vec<f32>]) -> Result<()> {
        let grads = self.model.specs.iter().zip(grads).map(|(s, g)| Tensor::from_slice(&self.gpu, &s.shape, g)).collect::<Result<Vec<_>>>()?;
        self.model.apply_gradients(&mut self.opt, &grads)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_cover_the_batch_evenly() {
        assert_eq!(split_pairs(8, 2), vec![0..4, 4..8]);
        assert_eq!(split_pairs(3, 2), vec![0..2, 2..3]);
        assert_eq!(split_pairs(7, 3), vec![0..3, 3..5, 5..7]);
        assert_eq!(split_pairs(1, 3), vec![0..1, 1..1, 1..1]);
        assert_eq!(split_pairs(5, 1), vec![0..5]);
    }

    #[test]
    fn replica_zero_keeps_the_step_seed() {
        assert_eq!(replica_seed(42, 0), 42);
        assert_ne!(replica_seed(42, 1), 42);
        assert_ne!(replica_seed(42, 1), replica_seed(42, 2));
    }
}
