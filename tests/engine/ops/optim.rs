//! Optimiser kernels against the f64 reference over several steps.

use crate::common::{assert_close, download, upload, Rng};
use rpnet_gpu::nn::optim::{Optimizer, OptimizerConfig, OptimizerKind, StepSchedule};
use rpnet_gpu::ops::optim::reference::{self, Rule};

#[test]
fn sgd_nesterov_sgd_and_adam_follow_the_reference() {
    let kinds = [
        OptimizerKind::Sgd { momentum: 0.9, nesterov: true },
        OptimizerKind::Sgd { momentum: 0.5, nesterov: false },
        OptimizerKind::Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8 },
    ];
    for kind in kinds {
        let mut rng = Rng::new(51);
        let n = 1000;
        let w0 = rng.vec_f32(n, 1.0);
        let schedule = StepSchedule { base: 0.01, gamma: 0.5, every: 2 };
        let cfg = OptimizerConfig { kind, schedule, weight_decay: 0.01, xyz_decay: true };
        let rule = match kind {
            OptimizerKind::Sgd { momentum, nesterov } => Rule::Sgd { momentum: momentum as f64, nesterov },
            OptimizerKind::Adam { beta1, beta2, eps } => Rule::Adam { beta1: beta1 as f64, beta2: beta2 as f64, eps: eps as f64 },
        };
        let mut opt = Optimizer::new(cfg, 2);
        let (wa, wb) = (upload(&[n], &w0), upload(&[n], &w0));
        let (mut ra, mut rb) = (w0.clone(), w0.clone());
        let (mut a1, mut a2, mut b1, mut b2) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for step in 0..5u64 {
            let g = rng.vec_f32(n, 1.0);
            let tg = upload(&[n], &g);
            let lr = schedule.at(step) as f64;
            assert_eq!(opt.learning_rate() as f64, lr);
            // Parameter 0 decays, parameter 1 (a bias) does not.
            opt.update(&[(0, &wa, &tg, true), (1, &wb, &tg, false)]).unwrap();
            reference::step(rule, lr, 0.01, step + 1, &mut ra, &g, &mut a1, &mut a2);
            reference::step(rule, lr, 0.0, step + 1, &mut rb, &g, &mut b1, &mut b2);
        }
        assert_close(&format!("{kind:?} decayed"), &download(&wa), &ra, 1e-5);
        assert_close(&format!("{kind:?} not decayed"), &download(&wb), &rb, 1e-5);
        assert_eq!(opt.step, 5);
        assert!((schedule.at(4) - 0.0025).abs() < 1e-9);
    }
}
