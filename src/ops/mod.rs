//! GPU ops: one module per family. Each checks its shapes (an error names the op and the
//! shapes; the shaders trust their indices), then records its kernels into the pending
//! encoder. Forward and backward launches live side by side; the tape (`autograd`) wires
//! them together.

pub mod concat;
pub mod conv;
pub mod elementwise;
pub mod gemm;
pub mod linear;
pub mod lrn;
pub mod optim;
pub mod pool;
pub mod pose;
pub mod reduce;

use crate::gpu::Shader;


/// Elementwise kernels' workgroup size (one lane group of 8 on lavapipe runs 32 times).
pub(crate) const WG: u32 = 256;

/// A launch of a plane kernel (im2col, col2im, pooling): x over the pixels of one plane,
/// y over planes (channels or column rows), z over images. A workgroup laid only along the
/// pixels would leave most of its WG lanes idle on small planes (a 2x2 map has 4 pixels),
/// and CPU Vulkan runs every lane of it, so a short plane's workgroup spans several planes
/// along y (WGX * WGY = WG). The shaders check both bounds.
pub(crate) fn plane_launch(
    gpu: &crate::Gpu,
    op: &'static str,
    shader: &'static Shader,
    entry: &'static str,
    pixels: usize,
    planes: usize,
    images: usize,
) -> crate::Result<(crate::gpu::Kernel, [u32; 3])> {
    let wgx = pixels.next_power_of_two().min(WG as usize);
    let wgy = WG as usize / wgx;
    let groups = workgroup_grid(gpu, op, [pixels.div_ceil(wgx), planes.div_ceil(wgy), images], || format!("{planes} planes of {pixels} pixels, {images} images"))?;
    let kernel = crate::gpu::Kernel::new(shader, entry).with("WGX", wgx as f64).with("WGY", wgy as f64);
    Ok((kernel, groups))
}

/// A launch grid, or a shape error naming what needed it when a dimension passes the
/// device's per-dimension workgroup limit.
pub(crate) fn workgroup_grid(gpu: &crate::Gpu, op: &'static str, groups: [usize; 3], what: impl FnOnce() -> String) -> crate::Result<[u32; 3]> {
    let max = gpu.limits().max_compute_workgroups_per_dimension as usize;
    if groups.iter().any(|&g| g > max) {
        return crate::error::shape_err(op, format!("{} need workgroups {groups:?}, past the per-dimension limit {max}", what()));
    }
    Ok(groups.map(|g| g as u32))
}

pub(crate) fn bits(v: f32) -> u32 {
    v.to_bits()
}

/// u32 index arithmetic in the kernels: refuse tensors whose element count would overflow.
pub(crate) fn as_u32(op: &'static str, v: usize) -> crate::Result<u32> {
    u32::try_from(v).map_err(|_| crate::Error::Shape { op, detail: format!("size {v} passes the 32-bit index range") })
}

/// The kernels a generator writes rather than a person: (path from the repository root, the
/// generator's text). A test compares them with the committed files.
pub fn generated_kernels() -> Vec<(&'static str, String)> {
    vec![
        ("src/ops/gemm/generated/gemm_vec4.wgsl", gemm::generated::gemm_vec4()),
        ("src/ops/gemm/generated/gemm_vec4_sg.wgsl", gemm::generated::gemm_vec4_sg()),
        ("src/ops/conv/generated/conv_sg.wgsl", conv::generated::conv_sg()),
    ]
}
