// Elementwise kernels: ReLU, dropout, linear combinations, fill.
// The grid is 1-D folded into y when it passes the per-dimension limit (Gpu::grid_1d).

override WG: u32 = 256u;

struct Params {
    n: u32,
    alpha: f32,
    beta: f32,
    // dropout: keep an element when hash(seed, i) >= threshold, threshold = p * 2^32
    seed: u32,
    threshold: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
// Each entry point uses the subset it needs; the launcher binds exactly that subset.
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> src2: array<f32>;
@group(0) @binding(3) var<storage, read_write> dst: array<f32>;

fn linear(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * WG;
}

// y = max(x, 0)
@compute @workgroup_size(WG)
fn relu_forward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    dst[i] = max(src[i], 0.0);
}

// dx = dy where x > 0 (src = x, src2 = dy) (the sub-gradient at 0 is 0, as in Caffe and PyTorch)
@compute @workgroup_size(WG)
fn relu_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    dst[i] = select(0.0, src2[i], src[i] > 0.0);
}

// PCG-style integer hash; the CPU reference implements the same function bit for bit.
fn hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// Inverted dropout: y = x * keep / (1 - p). Its backward is the same kernel applied to dy
// with the same seed, so no mask is stored.
@compute @workgroup_size(WG)
fn dropout(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    let keep = hash(i ^ hash(P.seed)) >= P.threshold;
    dst[i] = select(0.0, src[i] * P.alpha, keep);
}

// z = alpha * x + beta * x2
@compute @workgroup_size(WG)
fn axpby(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    dst[i] = P.alpha * src[i] + P.beta * src2[i];
}

// z = x * x2 (elementwise product)
@compute @workgroup_size(WG)
fn mul(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    dst[i] = src[i] * src2[i];
}

// y = alpha * x
@compute @workgroup_size(WG)
fn scale(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    dst[i] = P.alpha * src[i];
}

// dst = alpha
@compute @workgroup_size(WG)
fn fill(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    dst[i] = P.alpha;
}
