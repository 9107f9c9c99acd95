// Strided block copy: for each of `blocks` blocks, `len` contiguous elements move from
// src[src_off + b * src_stride ..] to dst[dst_off + b * dst_stride ..]. A channel concat
// (each part into its channel range of every image) and its backward split (the range back
// out), and batch slicing, are all this kernel.

override WG: u32 = 256u;

struct Params {
    n: u32,       // blocks * len
    len: u32,
    src_off: u32, src_stride: u32,
    dst_off: u32, dst_stride: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;
// The same as quads, where len, both offsets and both strides are multiples of 4 (P in
// quads then): on lavapipe each storage access is a loop over the lanes whatever its width.
@group(0) @binding(3) var<storage, read> src4: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> dst4: array<vec4<f32>>;

@compute @workgroup_size(WG)
fn copy_blocks(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * WG;
    if (i >= P.n) { return; }
    let b = i / P.len;
    let e = i % P.len;
    dst[P.dst_off + b * P.dst_stride + e] = src[P.src_off + b * P.src_stride + e];
}

@compute @workgroup_size(WG)
fn copy_blocks4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * WG;
    if (i >= P.n) { return; }
    let b = i / P.len;
    let e = i % P.len;
    dst4[P.dst_off + b * P.dst_stride + e] = src4[P.src_off + b * P.src_stride + e];
}
