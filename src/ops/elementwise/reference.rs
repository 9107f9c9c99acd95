//! ReLU and dropout (with the kernels' hash, bit for bit).

pub fn relu_forward(x: &[f64]) -> Vec<f64> {
    x.iter().map(|v| v.max(0.0)).collect()
}

pub fn relu_backward(x: &[f64], dy: &[f64]) -> Vec<f64> {
    x.iter().zip(dy).map(|(x, g)| if *x > 0.0 { *g } else { 0.0 }).collect()
}

/// The kernels' PCG-style hash.
pub fn hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747796405).wrapping_add(2891336453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277803737);
    (word >> 22) ^ word
}

/// The keep decision of element `i` for dropout rate `p` and `seed`.
pub fn dropout_keeps(i: usize, p: f64, seed: u32) -> bool {
    hash(i as u32 ^ hash(seed)) as u64 >= dropout_threshold(p) as u64
}

/// p * 2^32 as an integer threshold, clamped below 2^32.
pub fn dropout_threshold(p: f64) -> u32 {
    (p * 4294967296.0).min(4294967295.0) as u32
}

pub fn dropout(x: &[f64], p: f64, seed: u32) -> Vec<f64> {
    let scale = 1.0 / (1.0 - p);
    x.iter().enumerate().map(|(i, v)| if dropout_keeps(i, p, seed) { v * scale } else { 0.0 }).collect()
}
