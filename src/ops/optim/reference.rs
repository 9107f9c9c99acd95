//! One optimiser step in f64 for one element stream, written from the update rules.

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rule {
    Sgd { momentum: f64, nesterov: bool },
    Adam { beta1: f64, beta2: f64, eps: f64 },
}

/// Step `t` (from 1) with learning rate `lr` and L2 weight decay `wd`: updates the
/// parameters `w` and the state `s1` (velocity or first moment) and `s2` (second moment).
#[allow(clippy::too_many_arguments)]
pub fn step(rule: Rule, lr: f64, wd: f64, t: u64, w: &mut [f64], grad: &[f64], s1: &mut [f64], s2: &mut [f64]) {
    for i in 0..w.len() {
        let g = grad[i] + wd * w[i];
        match rule {
            Rule::Sgd { momentum: mu, nesterov } => {
                s1[i] = mu * s1[i] + g;
                let update = if nesterov { g + mu * s1[i] } else { s1[i] };
                w[i] -= lr * update;
            }
            Rule::Adam { beta1: b1, beta2: b2, eps } => {
                s1[i] = b1 * s1[i] + (1.0 - b1) * g;
                s2[i] = b2 * s2[i] + (1.0 - b2) * g * g;
                let (c1, c2) = (1.0 - b1.powi(t as i32), 1.0 - b2.powi(t as i32));
                w[i] -= lr * (s1[i] / c1) / ((s2[i] / c2).sqrt() + eps);
            }
        }
    }
}
