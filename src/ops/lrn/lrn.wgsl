// Local response normalisation across channels, Caffe semantics:
//   scale[c] = k + (alpha / size) * sum_{|c' - c| <= size/2} x[c']^2,   y[c] = x[c] * scale[c]^-beta
// The forward saves `scale` for the backward:
//   dx[c] = dy[c] * scale[c]^-beta
//           - (2 alpha beta / size) * x[c] * sum_{|c' - c| <= size/2} dy[c'] * y[c'] / scale[c']

override WG: u32 = 256u;

struct Params {
    n: u32,
    C: u32, HW: u32,
    size: u32,
    alpha: f32, beta: f32, k: f32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(3) var<storage, read_write> scale_out: array<f32>;
@group(0) @binding(4) var<storage, read> yv: array<f32>;
@group(0) @binding(5) var<storage, read> scale_in: array<f32>;
@group(0) @binding(6) var<storage, read> dy: array<f32>;
@group(0) @binding(7) var<storage, read_write> dx: array<f32>;
// The same tensors as quads of neighbouring pixels, for planes of a multiple of 4 pixels:
// each storage access on lavapipe is a loop over the lanes, so a vec4 costs about what
// one float does.
@group(0) @binding(8) var<storage, read> x4: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> y4: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read_write> scale_out4: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read> yv4: array<vec4<f32>>;
@group(0) @binding(12) var<storage, read> scale_in4: array<vec4<f32>>;
@group(0) @binding(13) var<storage, read> dy4: array<vec4<f32>>;
@group(0) @binding(14) var<storage, read_write> dx4: array<vec4<f32>>;

fn linear(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * WG;
}

// x -> y, scale_out
@compute @workgroup_size(WG)
fn lrn_forward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    let p = i % P.HW;
    let c = (i / P.HW) % P.C;
    let base = (i / (P.HW * P.C)) * P.C * P.HW + p;
    let half = P.size / 2u;
    let c0 = select(c - half, 0u, c < half);
    let c1 = min(c + half + 1u, P.C);
    var sq = 0.0;
    for (var cc = c0; cc < c1; cc++) {
        let v = x[base + cc * P.HW];
        sq += v * v;
    }
    let s = P.k + P.alpha / f32(P.size) * sq;
    scale_out[i] = s;
    y[i] = x[i] * exp(-P.beta * log(s));
}

// x, yv, scale_in, dy -> dx
@compute @workgroup_size(WG)
fn lrn_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    let p = i % P.HW;
    let c = (i / P.HW) % P.C;
    let base = (i / (P.HW * P.C)) * P.C * P.HW + p;
    let half = P.size / 2u;
    let c0 = select(c - half, 0u, c < half);
    let c1 = min(c + half + 1u, P.C);
    var acc = 0.0;
    for (var cc = c0; cc < c1; cc++) {
        let j = base + cc * P.HW;
        acc += dy[j] * yv[j] / scale_in[j];
    }
    let s = scale_in[i];
    dx[i] = dy[i] * exp(-P.beta * log(s)) - 2.0 * P.alpha * P.beta / f32(P.size) * x[i] * acc;
}

// The channel window of quad i4 (planes of HW / 4 quads): the offset of its channel 0 and
// the window's channels [c0, c1).
fn window4(i4: u32) -> vec3<u32> {
    let hw4 = P.HW / 4u;
    let c = (i4 / hw4) % P.C;
    let base = (i4 / (hw4 * P.C)) * P.C * hw4 + i4 % hw4;
    let half = P.size / 2u;
    return vec3<u32>(base, select(c - half, 0u, c < half), min(c + half + 1u, P.C));
}

// lrn_forward, four pixels per invocation (P.HW a multiple of 4).
@compute @workgroup_size(WG)
fn lrn_forward4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i4 = linear(gid, nwg);
    if (i4 >= P.n / 4u) { return; }
    let win = window4(i4);
    let hw4 = P.HW / 4u;
    var sq = vec4<f32>(0.0);
    for (var cc = win.y; cc < win.z; cc++) {
        let v = x4[win.x + cc * hw4];
        sq += v * v;
    }
    let s = P.k + P.alpha / f32(P.size) * sq;
    scale_out4[i4] = s;
    y4[i4] = x4[i4] * exp(-P.beta * log(s));
}

// lrn_backward, four pixels per invocation (P.HW a multiple of 4).
@compute @workgroup_size(WG)
fn lrn_backward4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i4 = linear(gid, nwg);
    if (i4 >= P.n / 4u) { return; }
    let win = window4(i4);
    let hw4 = P.HW / 4u;
    var acc = vec4<f32>(0.0);
    for (var cc = win.y; cc < win.z; cc++) {
        let j = win.x + cc * hw4;
        acc += dy4[j] * yv4[j] / scale_in4[j];
    }
    let s = scale_in4[i4];
    dx4[i4] = dy4[i4] * exp(-P.beta * log(s)) - 2.0 * P.alpha * P.beta / f32(P.size) * x4[i4] * acc;
}
