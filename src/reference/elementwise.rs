//! ReLU, dropout (with the kernels' hash, bit for bit), channel concat and sums.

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

/// Concatenates NCHW tensors along channels; `parts` are (data, channels), all of one batch
/// and plane size.
pub fn concat_channels(parts: &[(&[f64], usize)], batch: usize, plane: usize) -> Vec<f64> {
    let mut out = Vec::new();
    for b in 0..batch {
        for (data, c) in parts {
            out.extend_from_slice(&data[b * c * plane..(b + 1) * c * plane]);
        }
    }
    out
}

/// The backward of a concat: the output gradient split back into the parts' channel ranges.
pub fn split_channels(dy: &[f64], channels: &[usize], batch: usize, plane: usize) -> Vec<Vec<f64>> {
    let total: usize = channels.iter().sum();
    let mut offset = 0;
    channels
        .iter()
        .map(|&c| {
            let part = (0..batch)
                .flat_map(|b| dy[(b * total + offset) * plane..(b * total + offset + c) * plane].iter().copied())
                .collect();
            offset += c;
            part
        })
        .collect()
}

/// Sum over batch and plane per channel ([B, C, P] -> [C]): the bias gradient.
pub fn sum_per_channel(x: &[f64], batch: usize, channels: usize, plane: usize) -> Vec<f64> {
    let mut out = vec![0.0; channels];
    for b in 0..batch {
        for (c, o) in out.iter_mut().enumerate() {
            *o += x[(b * channels + c) * plane..(b * channels + c + 1) * plane].iter().sum::<f64>();
        }
    }
    out
}
