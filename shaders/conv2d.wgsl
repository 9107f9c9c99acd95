// Convolution as im2col + GEMM (gemm.wgsl). im2col lays each image's receptive fields out as
// a [C*KH*KW, OH*OW] matrix; col2im is its adjoint, written as a gather (each input pixel
// sums the column entries that read it), so no float atomics are needed.

override WG: u32 = 256u;

struct Params {
    n: u32,         // elements this dispatch covers
    C: u32, H: u32, W: u32,
    KH: u32, KW: u32,
    stride: u32, pad: u32,
    OH: u32, OW: u32,
    x_off: u32,     // element offset of the first image of this chunk in x / dx
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

fn linear(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * WG;
}

// src = x (from x_off), dst = col chunk [b][(c, kh, kw)][oh * OW + ow]
@compute @workgroup_size(WG)
fn im2col(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    let ohw = P.OH * P.OW;
    let rows = P.C * P.KH * P.KW;
    let p = i % ohw;
    let row = (i / ohw) % rows;
    let b = i / (ohw * rows);
    let ow = p % P.OW;
    let oh = p / P.OW;
    let kw = row % P.KW;
    let kh = (row / P.KW) % P.KH;
    let c = row / (P.KW * P.KH);
    let h = i32(oh * P.stride + kh) - i32(P.pad);
    let w = i32(ow * P.stride + kw) - i32(P.pad);
    var v = 0.0;
    if (h >= 0 && h < i32(P.H) && w >= 0 && w < i32(P.W)) {
        v = src[P.x_off + ((b * P.C + c) * P.H + u32(h)) * P.W + u32(w)];
    }
    dst[i] = v;
}

// src = dcol chunk, dst = dx (from x_off): dx[b][c][h][w] = sum of the dcol entries whose
// receptive field covers (h, w).
@compute @workgroup_size(WG)
fn col2im(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.n) { return; }
    let w = i % P.W;
    let h = (i / P.W) % P.H;
    let c = (i / (P.W * P.H)) % P.C;
    let b = i / (P.W * P.H * P.C);
    let ohw = P.OH * P.OW;
    let rows = P.C * P.KH * P.KW;
    var acc = 0.0;
    for (var kh = 0u; kh < P.KH; kh++) {
        let hp = i32(h + P.pad) - i32(kh);
        if (hp < 0 || hp % i32(P.stride) != 0) { continue; }
        let oh = u32(hp) / P.stride;
        if (oh >= P.OH) { continue; }
        for (var kw = 0u; kw < P.KW; kw++) {
            let wp = i32(w + P.pad) - i32(kw);
            if (wp < 0 || wp % i32(P.stride) != 0) { continue; }
            let ow = u32(wp) / P.stride;
            if (ow >= P.OW) { continue; }
            let row = (c * P.KH + kh) * P.KW + kw;
            acc += src[(b * rows + row) * ohw + oh * P.OW + ow];
        }
    }
    dst[P.x_off + i] = acc;
}
