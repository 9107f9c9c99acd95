//! Channel concatenation and its backward split, and batch slicing (the two branches of a
//! Siamese pair share one batch), all through one strided block-copy kernel.

pub mod cases;
pub mod reference;

use super::{as_u32, WG};
use crate::error::{shape_err, Result};
use crate::gpu::{Kernel, Shader};
use crate::tensor::Tensor;

pub(crate) static CONCAT: Shader = Shader { name: "concat", source: include_str!("concat.wgsl") };

/// Where a tensor's runs of elements start: the first at `offset`, each next `stride` on.
struct Runs<'a> {
    tensor: &'a Tensor,
    offset: usize,
    stride: usize,
}

fn runs(tensor: &Tensor, offset: usize, stride: usize) -> Runs<'_> {
    Runs { tensor, offset, stride }
}

/// Copies `blocks` runs of `len` elements from src's runs to dst's.
fn copy_blocks(src: Runs<'_>, dst: Runs<'_>, blocks: usize, len: usize) -> Result<()> {
    let (Runs { tensor: src, offset: src_off, stride: src_stride }, Runs { tensor: dst, offset: dst_off, stride: dst_stride }) = (src, dst);
    let n = blocks * len;
    if n == 0 {
        return Ok(());
    }
    let u = |v: usize| as_u32("concat", v);
    let gpu = src.gpu();
    // In quads where every run and offset allows (all of GoogLeNet's concats).
    let quads = [len, src_off, src_stride, dst_off, dst_stride].iter().all(|v| v % 4 == 0);
    let (entry, q, slots) = if quads { ("copy_blocks4", 4, (3, 4)) } else { ("copy_blocks", 1, (1, 2)) };
    gpu.dispatch(
        &Kernel::new(&CONCAT, entry).with("WG", WG as f64),
        &[u(n / q)?, u(len / q)?, u(src_off / q)?, u(src_stride / q)?, u(dst_off / q)?, u(dst_stride / q)?],
        &[(slots.0, src.buffer()), (slots.1, dst.buffer())],
        gpu.grid_1d(n / q, WG),
    );
    Ok(())
}

/// Concatenates [B, C_i, H, W] tensors into [B, sum C_i, H, W].
pub fn concat_channels(parts: &[&Tensor]) -> Result<Tensor> {
    let first = parts.first().ok_or(crate::Error::Shape { op: "concat", detail: "no inputs".into() })?;
    let s0 = first.shape();
    if s0.len() < 2 {
        return shape_err("concat", format!("{s0:?} has no channel axis"));
    }
    for p in parts {
        let s = p.shape();
        if s.len() != s0.len() || s[0] != s0[0] || s[2..] != s0[2..] {
            let all: Vec<_> = parts.iter().map(|p| p.shape().to_vec()).collect();
            return shape_err("concat", format!("inputs {all:?} differ outside the channel axis"));
        }
    }
    let plane: usize = s0[2..].iter().product();
    let total: usize = parts.iter().map(|p| p.shape()[1]).sum();
    let mut shape = s0.to_vec();
    shape[1] = total;
    let out = Tensor::uninit(first.gpu(), &shape)?;
    let mut c0 = 0;
    for p in parts {
        let c = p.shape()[1];
        copy_blocks(runs(p, 0, c * plane), runs(&out, c0 * plane, total * plane), s0[0], c * plane)?;
        c0 += c;
    }
    Ok(out)
}

/// The backward of a concat: the channel ranges of `dy`, one tensor per part.
pub fn split_channels(dy: &Tensor, channels: &[usize]) -> Result<Vec<Tensor>> {
    let s = dy.shape();
    let total: usize = channels.iter().sum();
    if s.len() < 2 || s[1] != total {
        return shape_err("split", format!("{s:?} into channel counts {channels:?}"));
    }
    let plane: usize = s[2..].iter().product();
    let mut c0 = 0;
    channels
        .iter()
        .map(|&c| {
            let mut shape = s.to_vec();
            shape[1] = c;
            let part = Tensor::uninit(dy.gpu(), &shape)?;
            copy_blocks(runs(dy, c0 * plane, total * plane), runs(&part, 0, c * plane), s[0], c * plane)?;
            c0 += c;
            Ok(part)
        })
        .collect()
}

/// Items start..start+len of the leading (batch) axis.
pub fn slice_batch(x: &Tensor, start: usize, len: usize) -> Result<Tensor> {
    let s = x.shape();
    if s.is_empty() || start + len > s[0] {
        return shape_err("slice_batch", format!("items {start}..{} of {s:?}", start + len));
    }
    let item: usize = s[1..].iter().product();
    let mut shape = s.to_vec();
    shape[0] = len;
    let out = Tensor::uninit(x.gpu(), &shape)?;
    copy_blocks(runs(x, start * item, 0), runs(&out, 0, 0), 1, len * item)?;
    Ok(out)
}

/// Writes `part` into items start.. of `dst` (the backward of `slice_batch`, and batch concat).
pub fn write_batch(dst: &Tensor, start: usize, part: &Tensor) -> Result<()> {
    let (ds, ps) = (dst.shape(), part.shape());
    if ds.is_empty() || ps.is_empty() || ds[1..] != ps[1..] || start + ps[0] > ds[0] {
        return shape_err("write_batch", format!("{ps:?} into items {start}.. of {ds:?}"));
    }
    let item: usize = ds[1..].iter().product();
    copy_blocks(runs(part, 0, 0), runs(dst, start * item, 0), 1, ps[0] * item)
}

/// Stacks tensors along the batch axis.
pub fn concat_batch(parts: &[&Tensor]) -> Result<Tensor> {
    let first = parts.first().ok_or(crate::Error::Shape { op: "concat_batch", detail: "no inputs".into() })?;
    let mut shape = first.shape().to_vec();
    if shape.is_empty() {
        return shape_err("concat_batch", "scalar inputs");
    }
    shape[0] = parts.iter().map(|p| p.shape().first().copied().unwrap_or(0)).sum();
    let out = Tensor::uninit(first.gpu(), &shape)?;
    let mut b0 = 0;
    for p in parts {
        write_batch(&out, b0, p)?;
        b0 += p.shape()[0];
    }
    Ok(out)
}
