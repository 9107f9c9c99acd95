//! The CPU reference of every op, forward and backward, in f64: plain loops written straight
//! from the definitions. It is the oracle the GPU kernels are tested against and never calls
//! the GPU path (nor its shape rules) it checks.

pub mod conv;
pub mod elementwise;
pub mod linear;
pub mod lrn;
pub mod pool;
pub mod pose;

/// Central-difference gradient of a scalar function at `x`, one coordinate at a time.
pub fn numeric_gradient(x: &[f64], eps: f64, mut f: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
    let mut probe = x.to_vec();
    (0..x.len())
        .map(|i| {
            let orig = probe[i];
            probe[i] = orig + eps;
            let plus = f(&probe);
            probe[i] = orig - eps;
            let minus = f(&probe);
            probe[i] = orig;
            (plus - minus) / (2.0 * eps)
        })
        .collect()
}

/// sum_i w[i] * y[i]: projecting an output on fixed weights turns any op into a scalar
/// function whose gradient with respect to the output is exactly `w`.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
