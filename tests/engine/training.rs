//! Training on the GPU overfits a handful of pairs.

use crate::common::{gpu, upload, Rng};
use rpnet_gpu::nn::googlenet::{ModelConfig, Targets, Variant};
use rpnet_gpu::nn::model::{Init, Model};
use rpnet_gpu::nn::optim::{Optimizer, OptimizerConfig, OptimizerKind, StepSchedule};

/// Adam from `lr`, halved every 100 steps: the loss is a sum of norms (not squared), whose
/// gradient does not shrink near the optimum, so a constant rate circles it.
/// A small input keeps the 200 steps cheap; the net is the same GoogLeNet (48 -> 1x1 at 5b).
const INPUT: usize = 48;

fn overfit(variant: Variant, steps: usize, lr: f32) -> (f32, f32) {
    let g = gpu();
    let mut cfg = ModelConfig::quick(variant, INPUT, 0.125);
    cfg.dropout = false;
    let mut model = Model::new(&g, cfg, Init::Xavier, 7).unwrap();
    let pairs = 3;
    let images = if cfg.is_siamese() { 2 * pairs } else { pairs };
    let mut rng = Rng::new(8);
    let x = upload(&[images, 3, INPUT, INPUT], &rng.vec_f32(images * 3 * INPUT * INPUT, 100.0));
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
        OptimizerConfig { kind: OptimizerKind::Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8 }, schedule: StepSchedule { base: lr, gamma: 0.5, every: 100 }, weight_decay: 0.0, xyz_decay: true },
        model.specs.len(),
    );
    let first = model.train_step(&mut opt, &x, &targets, 0).unwrap().total;
    let mut last = first;
    for step in 1..steps {
        last = model.train_step(&mut opt, &x, &targets, step as u32).unwrap().total;
        if std::env::var("TRACE_LOSS").is_ok() && step % 30 == 0 { eprintln!("{variant:?} {step} {last}"); }
        assert!(last.is_finite(), "{variant:?}: loss {last} at step {step}");
    }
    if std::env::var("TRACE_LOSS").is_ok() {
        eprintln!("{variant:?}: {first} -> {last}");
    }
    (first, last)
}

#[test]
fn rpnet_overfits_a_handful_of_pairs() {
    let (first, last) = overfit(Variant::RpNet, 200, 2e-3);
    assert!(last * 10.0 <= first, "RPNet: loss {first} -> {last}");
}

#[test]
fn rpnet_fc_overfits_a_handful_of_pairs() {
    let (first, last) = overfit(Variant::RpNetFc, 200, 3e-3);
    assert!(last * 10.0 <= first, "RPNetFC: loss {first} -> {last}");
}

/// With `xyz_decay` off the weight decay skips the layers that output positions and only
/// them: one SGD step on zero gradients (lr 1, decay 0.5, no momentum) halves every other
/// weight, leaves the biases, and leaves the xyz outputs' weights exactly as they were.
#[test]
fn xyz_decay_off_exempts_only_the_position_outputs() {
    let g = gpu();
    for (variant, xyz_decay) in [(Variant::RpNet, false), (Variant::RpNet, true), (Variant::RpNetFc, false)] {
        let mut cfg = ModelConfig::quick(variant, INPUT, 0.125);
        cfg.dropout = false;
        let mut model = Model::new(&g, cfg, Init::Xavier, 7).unwrap();
        let before: Vec<Vec<f32>> = model.params.iter().map(|p| p.to_vec().unwrap()).collect();
        let zeros: Vec<_> = model.specs.iter().map(|s| rpnet_gpu::tensor::Tensor::zeros(&g, &s.shape).unwrap()).collect();
        let sgd = OptimizerKind::Sgd { momentum: 0.0, nesterov: false };
        let mut opt = Optimizer::new(OptimizerConfig { kind: sgd, schedule: StepSchedule::constant(1.0), weight_decay: 0.5, xyz_decay }, model.specs.len());
        model.apply_gradients(&mut opt, &zeros).unwrap();
        let mut exempt = 0;
        for ((s, p), w0) in model.specs.iter().zip(&model.params).zip(&before) {
            let w = p.to_vec().unwrap();
            let xyz = s.name.ends_with("_fc_xyz.weight");
            exempt += (xyz && !xyz_decay) as usize;
            let factor = if s.decays && (xyz_decay || !xyz) { 0.5 } else { 1.0 };
            for (a, b) in w.iter().zip(w0) {
                assert_eq!(*a, b * factor, "{variant:?} xyz_decay {xyz_decay}: {} moved from {b} to {a}", s.name);
            }
        }
        // RPNet's main and two auxiliary heads, RPNetFC's one.
        let expected = match (variant, xyz_decay) {
            (_, true) => 0,
            (Variant::RpNetFc, false) => 1,
            _ => 3,
        };
        assert_eq!(exempt, expected, "{variant:?}");
    }
}
