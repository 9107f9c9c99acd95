// The elementwise kernels of elementwise.wgsl on vec4s, for tensors whose size is a
// multiple of 4, each invocation taking PER vec4s. On llvmpipe every storage access is a
// loop over the lanes and every workgroup a fixed cost, so four elements per access and
// several accesses per invocation are what make these kernels cheap there; a GPU runs
// PER = 1. The access pattern keeps neighbouring lanes on neighbouring vec4s.

override WG: u32 = 256u;
override PER: u32 = 1u;

struct Params {
    // vec4s, not elements
    n: u32,
    alpha: f32,
    beta: f32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> src2: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> dst: array<vec4<f32>>;

// The k-th vec4 of this invocation; the grid is 1-D folded into y (Gpu::grid_1d).
fn index(lid: u32, wid: vec3<u32>, nwg: vec3<u32>, k: u32) -> u32 {
    let group = wid.x + wid.y * nwg.x;
    return (group * PER + k) * WG + lid;
}

@compute @workgroup_size(WG)
fn relu_forward(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    for (var k = 0u; k < PER; k++) {
        let i = index(lid, wid, nwg, k);
        if (i < P.n) {
            dst[i] = max(src[i], vec4<f32>(0.0));
        }
    }
}

// dx = dy where x > 0 (src = x, src2 = dy)
@compute @workgroup_size(WG)
fn relu_backward(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    for (var k = 0u; k < PER; k++) {
        let i = index(lid, wid, nwg, k);
        if (i < P.n) {
            dst[i] = select(vec4<f32>(0.0), src2[i], src[i] > vec4<f32>(0.0));
        }
    }
}

// z = alpha * x + beta * x2
@compute @workgroup_size(WG)
fn axpby(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    for (var k = 0u; k < PER; k++) {
        let i = index(lid, wid, nwg, k);
        if (i < P.n) {
            dst[i] = P.alpha * src[i] + P.beta * src2[i];
        }
    }
}

// z = x * x2
@compute @workgroup_size(WG)
fn mul(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    for (var k = 0u; k < PER; k++) {
        let i = index(lid, wid, nwg, k);
        if (i < P.n) {
            dst[i] = src[i] * src2[i];
        }
    }
}

// y = alpha * x
@compute @workgroup_size(WG)
fn scale(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    for (var k = 0u; k < PER; k++) {
        let i = index(lid, wid, nwg, k);
        if (i < P.n) {
            dst[i] = P.alpha * src[i];
        }
    }
}

// dst = alpha
@compute @workgroup_size(WG)
fn fill(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    for (var k = 0u; k < PER; k++) {
        let i = index(lid, wid, nwg, k);
        if (i < P.n) {
            dst[i] = vec4<f32>(P.alpha);
        }
    }
}
