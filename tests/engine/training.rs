//! Training on the GPU overfits a handful of pairs.

use crate::common::{gpu, upload, Rng};
use rpnet_gpu::nn::googlenet::{ModelConfig, Targets, Variant};
use rpnet_gpu::nn::model::{Init, Model};
use rpnet_gpu::nn::optim::{Optimizer, OptimizerConfig, OptimizerKind, StepSchedule};

fn overfit(variant: Variant, steps: usize, lr: f32) -> (f32, f32) {
    let g = gpu();
    let mut cfg = ModelConfig::quick(variant, 64, 0.125);
    cfg.dropout = false;
    let mut model = Model::new(&g, cfg, Init::Xavier, 7).unwrap();
    let pairs = 3;
    let images = if cfg.is_siamese() { 2 * pairs } else { pairs };
    let mut rng = Rng::new(8);
    let x = upload(&[images, 3, 64, 64], &rng.vec_f32(images * 3 * 64 * 64, 100.0));
    // Unit target quaternions, translations of a few metres.
    let unit = |rng: &mut Rng, n: usize| -> Vec<f64> {
        (0..n).flat_map(|_| {
            let q = rng.vec(4, 1.0);
            let l = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            q.into_iter().map(move |v| v / l)
        }).collect()
    };
    let targets = Targets {
        abs_c: upload(&[images, 3], &rng.vec(images * 3, 5.0)),
        abs_q: upload(&[images, 4], &unit(&mut rng, images)),
        rel_t: upload(&[pairs, 3], &rng.vec(pairs * 3, 5.0)),
        rel_q: upload(&[pairs, 4], &unit(&mut rng, pairs)),
    };
    let mut opt = Optimizer::new(
        OptimizerConfig { kind: OptimizerKind::Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8 }, schedule: StepSchedule::constant(lr), weight_decay: 0.0 },
        model.specs.len(),
    );
    let first = model.train_step(&mut opt, &x, &targets, 0).unwrap().total;
    let mut last = first;
    for step in 1..steps {
        last = model.train_step(&mut opt, &x, &targets, step as u32).unwrap().total;
        assert!(last.is_finite(), "{variant:?}: loss {last} at step {step}");
    }
    (first, last)
}

#[test]
fn rpnet_overfits_a_handful_of_pairs() {
    let (first, last) = overfit(Variant::RpNet, 100, 1e-3);
    assert!(last * 10.0 <= first, "RPNet: loss {first} -> {last}");
}

#[test]
fn rpnet_fc_overfits_a_handful_of_pairs() {
    let (first, last) = overfit(Variant::RpNetFc, 100, 3e-3);
    assert!(last * 10.0 <= first, "RPNetFC: loss {first} -> {last}");
}
