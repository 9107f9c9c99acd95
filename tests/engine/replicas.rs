//! Data-parallel replicas: a step spread over two devices is the step of one device on the
//! whole batch, and the replicas stay identical.

use crate::common::{gpu, random_batch, Batch, Rng};
use rpnet_gpu::nn::googlenet::{ModelConfig, Targets, Variant};
use rpnet_gpu::nn::model::{Init, Model};
use rpnet_gpu::nn::optim::{Optimizer, OptimizerConfig, OptimizerKind, StepSchedule};
use rpnet_gpu::nn::replicas::{Replica, Replicas};
use rpnet_gpu::{Gpu, Tensor};
use std::ops::Range;

const INPUT: usize = 48;
const PAIRS: usize = 3;

/// The pairs in `r` of a batch on `gpu`: what `Replicas::train_step` asks each replica for.
fn share(batch: &Batch, gpu: &Gpu, r: Range<usize>) -> rpnet_gpu::Result<(Tensor, Targets<Tensor>)> {
    let n = r.len();
    let rows = |v: &[f64], width: usize, offset: usize| -> Vec<f32> {
        v[(offset + r.start) * width..(offset + r.end) * width].iter().map(|&x| x as f32).collect()
    };
    let per_image = 3 * INPUT * INPUT;
    let images = [rows(&batch.images, per_image, 0), rows(&batch.images, per_image, PAIRS)].concat();
    let abs_c = [rows(&batch.abs_c, 3, 0), rows(&batch.abs_c, 3, PAIRS)].concat();
    let abs_q = [rows(&batch.abs_q, 4, 0), rows(&batch.abs_q, 4, PAIRS)].concat();
    Ok((
        Tensor::from_slice(gpu, &[2 * n, 3, INPUT, INPUT], &images)?,
        Targets {
            abs_c: Tensor::from_slice(gpu, &[2 * n, 3], &abs_c)?,
            abs_q: Tensor::from_slice(gpu, &[2 * n, 4], &abs_q)?,
            rel_t: Tensor::from_slice(gpu, &[n, 3], &rows(&batch.rel_t, 3, 0))?,
            rel_q: Tensor::from_slice(gpu, &[n, 4], &rows(&batch.rel_q, 4, 0))?,
        },
    ))
}

fn model_and_optimizer(g: &Gpu) -> (Model, Optimizer) {
    // RPNet+ so that both the relative and the absolute loss terms are summed over shares.
    let mut cfg = ModelConfig::quick(Variant::RpNetPlus, INPUT, 0.125);
    cfg.dropout = false;
    let model = Model::new(g, cfg, Init::Xavier, 3).unwrap();
    // SGD with momentum: unlike Adam its update scales with the gradient, so a share
    // averaged instead of summed (or dropped) shows, and the momentum carries step 1 into 2.
    let opt = Optimizer::new(
        OptimizerConfig { kind: OptimizerKind::Sgd { momentum: 0.9, nesterov: false }, schedule: StepSchedule::constant(1e-4), weight_decay: 0.01, xyz_decay: true },
        model.specs.len(),
    );
    (model, opt)
}

fn parameters(model: &Model) -> Vec<f32> {
    let all: Vec<&Tensor> = model.params.iter().collect();
    Tensor::read_all(&all).unwrap().concat()
}

/// ||a - b|| / ||b|| over all elements.
fn relative_difference(a: &[f32], b: &[f32]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (*x as f64 - *y as f64).powi(2)).sum();
    let n: f64 = b.iter().map(|y| (*y as f64).powi(2)).sum();
    (d / n).sqrt()
}

#[test]
fn two_replicas_take_the_step_of_one_device() {
    let g = gpu();
    let batches = [random_batch(11, PAIRS, INPUT), random_batch(12, PAIRS, INPUT)];

    // One device, two steps on the whole batch.
    let (mut alone, mut alone_opt) = model_and_optimizer(&g);
    let before = parameters(&alone);
    let mut alone_losses = Vec::new();
    for (step, b) in batches.iter().enumerate() {
        let (x, t) = share(b, &g, 0..PAIRS).unwrap();
        alone_losses.push(alone.train_step(&mut alone_opt, &x, &t, step as u32).unwrap());
    }

    // The same start; step 1 on one device, then two replicas (the second one copies the
    // momentum) split the 3 pairs 2 + 1 for step 2.
    let (mut model, mut opt) = model_and_optimizer(&g);
    let (x, t) = share(&batches[0], &g, 0..PAIRS).unwrap();
    model.train_step(&mut opt, &x, &t, 0).unwrap();
    let mut replicas = Replicas::new(Replica { gpu: g.clone(), model, opt }, 2).unwrap();
    assert_eq!(replicas.len(), 2);
    assert!(!replicas.all()[1].gpu.same_device(&g), "the second replica has its own device");
    let losses = replicas.train_step(PAIRS, 1, |gpu, r| share(&batches[1], gpu, r)).unwrap();

    // Summation order differs between one GEMM over 3 pairs and 2 + 1 (f32, ~1e-6
    // relative); a share averaged or dropped moves the update by a third or more.
    let rel = (losses.total - alone_losses[1].total).abs() / alone_losses[1].total.abs();
    assert!(rel < 1e-4, "loss {} vs one device {}", losses.total, alone_losses[1].total);
    for ((name, v), (name1, v1)) in losses.terms.iter().zip(&alone_losses[1].terms) {
        assert_eq!(name, name1);
        assert!((v - v1).abs() <= 1e-4 * v1.abs().max(1.0), "{name}: {v} vs one device {v1}");
    }
    let (want, got) = (parameters(&alone), parameters(&replicas.primary().model));
    let updates = |after: &[f32]| after.iter().zip(&before).map(|(a, b)| a - b).collect::<Vec<f32>>();
    let rel = relative_difference(&updates(&got), &updates(&want));
    assert!(rel < 1e-3, "two steps' update differs from one device's by {rel:.2e} (relative)");
    assert_eq!(parameters(&replicas.all()[1].model), got, "the replicas drifted apart");
    assert_eq!(replicas.primary().opt.step, 2);
    assert_eq!(replicas.all()[1].opt.step, 2);
}

#[test]
fn read_all_reads_each_tensor_in_one_wait() {
    let g = gpu();
    let mut rng = Rng::new(5);
    let sizes = [1usize, 7, 1000, 4];
    let data: Vec<Vec<f32>> = sizes.iter().map(|&n| rng.vec_f32(n, 3.0).into_iter().map(|v| v as f32).collect()).collect();
    let tensors: Vec<Tensor> = data.iter().map(|d| Tensor::from_slice(&g, &[d.len()], d).unwrap()).collect();
    let refs: Vec<&Tensor> = tensors.iter().collect();
    assert_eq!(Tensor::read_all(&refs).unwrap(), data);
    assert!(Tensor::read_all(&[]).unwrap().is_empty());
    let other = g.sibling().unwrap();
    let elsewhere = Tensor::from_slice(&other, &[2], &[1.0, 2.0]).unwrap();
    let err = Tensor::read_all(&[&tensors[0], &elsewhere]).unwrap_err().to_string();
    assert!(err.contains("read_all") && err.contains("two devices"), "{err}");
}

#[test]
fn devices_warming_up_together_compile_each_new_kernel_once() {
    // Devices of their own: no other test dispatches on them, so their dispatch counts are ours.
    let (a, b) = (gpu().sibling().unwrap(), gpu().sibling().unwrap());
    let values = [-1.0, 2.0, -3.0, 4.0, 5.0, -6.0, 7.0, -8.0];
    let (xa, xb) = (Tensor::from_slice(&a, &[8], &values).unwrap(), Tensor::from_slice(&b, &[8], &values).unwrap());
    let doubled = rpnet_gpu::ops::elementwise::scale(&xb, 2.0).unwrap(); // b has this kernel already
    let claims = rpnet_gpu::gpu::CompileClaims::default();
    a.share_compiles(Some(&claims));
    b.share_compiles(Some(&claims));
    let (a0, b0) = (a.dispatch_count(), b.dispatch_count());
    rpnet_gpu::ops::elementwise::relu(&xa).unwrap(); // a meets relu first: a compiles it
    assert_eq!(a.dispatch_count(), a0 + 1);
    let skipped = rpnet_gpu::ops::elementwise::relu(&xb).unwrap(); // claimed by a: b skips it
    assert_eq!(b.dispatch_count(), b0, "b ran a kernel a had claimed");
    let mul = rpnet_gpu::ops::elementwise::mul(&xb, &doubled).unwrap(); // b meets mul first
    assert_eq!(b.dispatch_count(), b0 + 1);
    rpnet_gpu::ops::elementwise::scale(&xb, 3.0).unwrap(); // compiled on b already: nothing to gain
    rpnet_gpu::ops::elementwise::mul(&xb, &xb).unwrap(); // compiled now
    rpnet_gpu::ops::elementwise::mul(&xa, &xa).unwrap(); // claimed by b: a skips it ...
    rpnet_gpu::ops::elementwise::relu(&xb).unwrap(); // ... and b skips relu every time
    assert_eq!((a.dispatch_count(), b.dispatch_count()), (a0 + 1, b0 + 1));
    drop(skipped);
    a.share_compiles(None);
    b.share_compiles(None);
    let relu = rpnet_gpu::ops::elementwise::relu(&xb).unwrap();
    rpnet_gpu::ops::elementwise::scale(&xb, 3.0).unwrap();
    assert_eq!(b.dispatch_count(), b0 + 3);
    assert_eq!(relu.to_vec().unwrap(), [0.0, 2.0, 0.0, 4.0, 5.0, 0.0, 7.0, 0.0]);
    assert_eq!(mul.to_vec().unwrap(), [2.0, 8.0, 18.0, 32.0, 50.0, 72.0, 98.0, 128.0]);
}

#[test]
fn a_warm_up_together_runs_each_kernel_once_on_one_device_then_lets_all_run() {
    use rpnet_gpu::ops::elementwise::{add, mul, relu, scale};
    let values = [-1.0, 2.0, -3.0, 4.0, 5.0, -6.0, 7.0, -8.0];
    let work = |g: &Gpu| -> rpnet_gpu::Result<Tensor> {
        let x = Tensor::from_slice(g, &[8], &values)?;
        let y = relu(&scale(&x, 2.0)?)?;
        add(&mul(&y, &x)?, &relu(&x)?)
    };
    let want: Vec<f32> = values.iter().map(|&v: &f32| (2.0 * v).max(0.0) * v + v.max(0.0)).collect();
    // How many kernels the work needs: counted on a device of its own.
    let counter = gpu().sibling().unwrap();
    work(&counter).unwrap();
    let kernels = counter.pipelines_compiled();
    assert!(kernels >= 3, "{kernels} kernels");

    let (a, b) = (gpu().sibling().unwrap(), gpu().sibling().unwrap());
    let (a0, b0) = (a.dispatch_count(), b.dispatch_count());
    rpnet_gpu::gpu::warm_up_together(&[&a, &b], |i, g| {
        assert!(g.same_device([&a, &b][i]));
        work(g).map(|_| ())
    })
    .unwrap();
    // Each kernel ran once, on the device that met it first; nothing else ran.
    assert_eq!((a.dispatch_count() - a0) + (b.dispatch_count() - b0), kernels as u64);
    assert_eq!(a.pipelines_compiled() + b.pipelines_compiled(), kernels);
    // Afterwards both compute everything again.
    assert_eq!(work(&a).unwrap().to_vec().unwrap(), want);
    assert_eq!(work(&b).unwrap().to_vec().unwrap(), want);

    // A failing share is the warm-up's error, and it leaves no device warming up.
    let err = rpnet_gpu::gpu::warm_up_together(&[&a, &b], |i, g| if i == 1 { Err(rpnet_gpu::Error::Device("share 1 failed".into())) } else { work(g).map(|_| ()) }).unwrap_err();
    assert!(err.to_string().contains("share 1 failed"), "{err}");
    assert_eq!(work(&b).unwrap().to_vec().unwrap(), want);
}
