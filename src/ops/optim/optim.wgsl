// Optimiser steps, in place, one invocation per parameter element. Weight decay is L2
// (added to the gradient), as in Caffe and TensorFlow's regularisers.
//   SGD:   g = grad + wd w;  v = mu v + g;  w -= lr (nesterov ? g + mu v : v)
//   Adam:  g = grad + wd w;  m = b1 m + (1 - b1) g;  s = b2 s + (1 - b2) g^2;
//          w -= lr (m / c1) / (sqrt(s / c2) + eps),  c1 = 1 - b1^t, c2 = 1 - b2^t

override WG: u32 = 256u;

struct Params {
    n: u32,
    lr: f32,
    weight_decay: f32,
    momentum: f32,
    nesterov: u32,
    beta1: f32,
    beta2: f32,
    eps: f32,
    c1: f32,
    c2: f32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> grad: array<f32>;
@group(0) @binding(2) var<storage, read_write> param: array<f32>;
@group(0) @binding(3) var<storage, read_write> state1: array<f32>;
@group(0) @binding(4) var<storage, read_write> state2: array<f32>;

fn linear(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * WG;
}

@compute @workgroup_size(WG)
fn sgd(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    let w = param[i];
    let g = grad[i] + P.weight_decay * w;
    let v = P.momentum * state1[i] + g;
    state1[i] = v;
    let update = select(v, g + P.momentum * v, P.nesterov == 1u);
    param[i] = w - P.lr * update;
}

@compute @workgroup_size(WG)
fn adam(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    let w = param[i];
    let g = grad[i] + P.weight_decay * w;
    let m = P.beta1 * state1[i] + (1.0 - P.beta1) * g;
    let s = P.beta2 * state2[i] + (1.0 - P.beta2) * g * g;
    state1[i] = m;
    state2[i] = s;
    param[i] = w - P.lr * (m / P.c1) / (sqrt(s / P.c2) + P.eps);
}
