// Sum over the outer and inner axes of an [O, M, I] view, one workgroup per m:
//   out[m] = alpha * sum_{o, i} x[o][m][i]  (+ out[m] if accumulate)
// Covers the bias gradients of convolutions ([B, C, HW] -> [C]) and FC layers
// ([B, N, 1] -> [N]), and full sums / means ([1, 1, n] -> [1]).
// Each invocation sums a strided share, then a tree in workgroup memory finishes.

const WG: u32 = 64u;

struct Params {
    O: u32, M: u32, I: u32,
    accumulate: u32,
    alpha: f32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;

var<workgroup> partial: array<f32, WG>;

@compute @workgroup_size(WG)
fn sum_outer_inner(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let m = wid.x;
    let total = P.O * P.I;
    var acc = 0.0;
    for (var j = lid.x; j < total; j += WG) {
        let o = j / P.I;
        let i = j % P.I;
        acc += x[(o * P.M + m) * P.I + i];
    }
    partial[lid.x] = acc;
    workgroupBarrier();
    for (var step = WG / 2u; step > 0u; step /= 2u) {
        if (lid.x < step) { partial[lid.x] += partial[lid.x + step]; }
        workgroupBarrier();
    }
    if (lid.x == 0u) {
        var v = P.alpha * partial[0];
        if (P.accumulate == 1u) { v += out[m]; }
        out[m] = v;
    }
}
