//! Channel concatenation of NCHW tensors and its backward, the split.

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
