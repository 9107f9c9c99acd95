//! The per-channel sum (a convolution's bias gradient).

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
