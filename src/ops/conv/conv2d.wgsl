// Convolution as im2col + GEMM (gemm.wgsl). im2col lays each image's receptive fields out as
// a [C*KH*KW, OH*OW] matrix; col2im is its adjoint, written as a gather (each input pixel
// sums the column entries that read it), so no float atomics are needed.

override WGX: u32 = 256u;
override WGY: u32 = 1u;

struct Params {
    O: u32,         // output channels (flip_weights; the other kernels take the grid)
    C: u32, H: u32, W: u32,
    KH: u32, KW: u32,
    stride: u32, pad: u32,
    OH: u32, OW: u32,
    x_off: u32,     // element offset of the first image of this chunk in x / dx
    copy: u32,      // pad_planes4: floats per shifted copy
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;
@group(0) @binding(3) var<storage, read_write> dst4: array<vec4<f32>>;

// src = x (from x_off), dst = col chunk [b][(c, kh, kw)][oh * OW + ow].
// Grid: x over output pixels, y over column rows, z over images, so that each invocation
// divides only once (integer division is scalarised on CPU Vulkan). A workgroup of a small
// plane spans several rows (WGY > 1, see ops::plane_launch).
@compute @workgroup_size(WGX, WGY)
fn im2col(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ohw = P.OH * P.OW;
    let p = gid.x;
    let row = gid.y;
    let rows = P.C * P.KH * P.KW;
    if (p >= ohw || row >= rows) { return; }
    let b = gid.z;
    let kw = row % P.KW;
    let kh = (row / P.KW) % P.KH;
    let c = row / (P.KW * P.KH);
    let oh = p / P.OW;
    let ow = p - oh * P.OW;
    let h = i32(oh * P.stride + kh) - i32(P.pad);
    let w = i32(ow * P.stride + kw) - i32(P.pad);
    var v = 0.0;
    if (h >= 0 && h < i32(P.H) && w >= 0 && w < i32(P.W)) {
        v = src[P.x_off + ((b * P.C + c) * P.H + u32(h)) * P.W + u32(w)];
    }
    dst[(b * rows + row) * ohw + p] = v;
}

fn x_value(b: u32, c: u32, oh: u32, ow: u32, kh: u32, kw: u32) -> f32 {
    let h = i32(oh * P.stride + kh) - i32(P.pad);
    let w = i32(ow * P.stride + kw) - i32(P.pad);
    if (h < 0 || h >= i32(P.H) || w < 0 || w >= i32(P.W)) { return 0.0; }
    return src[P.x_off + ((b * P.C + c) * P.H + u32(h)) * P.W + u32(w)];
}

// As im2col, four neighbouring pixels per invocation stored as one vec4 (each storage
// access costs a loop over the SIMD lanes on CPU Vulkan, so fewer, wider stores win).
// Needs OH * OW to be a multiple of 4.
@compute @workgroup_size(WGX, WGY)
fn im2col4(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ohw = P.OH * P.OW;
    let p0 = gid.x * 4u;
    let row = gid.y;
    let rows = P.C * P.KH * P.KW;
    if (p0 >= ohw || row >= rows) { return; }
    let b = gid.z;
    let kw = row % P.KW;
    let kh = (row / P.KW) % P.KH;
    let c = row / (P.KW * P.KH);
    var oh = p0 / P.OW;
    var ow = p0 - oh * P.OW;
    var v: array<f32, 4>;
    for (var i = 0u; i < 4u; i++) {
        v[i] = x_value(b, c, oh, ow, kh, kw);
        ow += 1u;
        if (ow == P.OW) { ow = 0u; oh += 1u; }
    }
    dst4[((b * rows + row) * ohw + p0) / 4u] = vec4<f32>(v[0], v[1], v[2], v[3]);
}

// Output index along one axis read by input coordinate x at kernel tap t, or -1.
fn tap_out(x: u32, t: u32, n_out: u32) -> i32 {
    let xp = i32(x + P.pad) - i32(t);
    if (xp < 0) { return -1; }
    var o = u32(xp);
    if (P.stride == 2u) {
        if ((o & 1u) != 0u) { return -1; }
        o = o >> 1u;
    } else if (P.stride != 1u) {
        if (o % P.stride != 0u) { return -1; }
        o = o / P.stride;
    }
    if (o >= n_out) { return -1; }
    return i32(o);
}

// src = dcol chunk, dst = dx (from x_off): dx[b][c][h][w] = sum of the dcol entries whose
// receptive field covers (h, w). Grid: x over the input plane, y over channels, z over images.
@compute @workgroup_size(WGX, WGY)
fn col2im(@builtin(global_invocation_id) gid: vec3<u32>) {
    let hw = gid.x;
    let c = gid.y;
    if (hw >= P.H * P.W || c >= P.C) { return; }
    let b = gid.z;
    let h = hw / P.W;
    let w = hw - h * P.W;
    let ohw = P.OH * P.OW;
    let rows = P.C * P.KH * P.KW;
    var acc = 0.0;
    for (var kh = 0u; kh < P.KH; kh++) {
        let oh = tap_out(h, kh, P.OH);
        if (oh < 0) { continue; }
        for (var kw = 0u; kw < P.KW; kw++) {
            let ow = tap_out(w, kw, P.OW);
            if (ow < 0) { continue; }
            let row = (c * P.KH + kh) * P.KW + kw;
            acc += src[(b * rows + row) * ohw + u32(oh) * P.OW + u32(ow)];
        }
    }
    dst[P.x_off + ((b * P.C + c) * P.H + h) * P.W + w] = acc;
}

// Element (row r, column j) of image b, channel c's padded plane: x, or zero in the pad.
fn padded_value(b: u32, c: u32, r: u32, j: u32) -> f32 {
    let h = i32(r) - i32(P.pad);
    let w = i32(j) - i32(P.pad);
    if (h >= 0 && h < i32(P.H) && w >= 0 && w < i32(P.W)) {
        return src[P.x_off + ((b * P.C + c) * P.H + u32(h)) * P.W + u32(w)];
    }
    return 0.0;
}

// src = x (from x_off), dst = zero-padded planes for conv_sg.wgsl: [b][c][r][j] with rows of
// W + pad values (pad zeros on the left: a tap past a row's end reads the next row's left
// pad) and H + 2 pad + 1 rows (pad zero rows above, pad + 1 below: the extra row catches the
// wrap of the last one). Grid: x over the padded plane, y over channels, z over images.
@compute @workgroup_size(WGX, WGY)
fn pad_planes(@builtin(global_invocation_id) gid: vec3<u32>) {
    let row = P.W + P.pad;
    let plane = (P.H + 2u * P.pad + 1u) * row;
    let i = gid.x;
    let c = gid.y;
    if (i >= plane || c >= P.C) { return; }
    let b = gid.z;
    let r = i / row;
    dst[(b * P.C + c) * plane + i] = padded_value(b, c, r, i - r * row);
}

// pad_planes for conv_sg4: rows rounded up to a multiple of 4 values (the extra ones zero,
// like the right pad they extend), and four copies of the chunk's planes, copy s at
// dst4[s * P.copy / 4 ..] holding plane element j + s at j: a stride-1 convolution's quad
// of neighbouring output pixels then reads each tap's four values as one aligned vec4 of
// the copy shifted by the tap's remainder mod 4. A copy's last s values of a plane are
// zero, not the next plane's first ones: only columns past an output row's end (computed,
// never stored) reach them. Grid: x over the quads of a padded plane, y over channels, z
// over images; each invocation reads the 7 values its quad's four copies need.
@compute @workgroup_size(WGX, WGY)
fn pad_planes4(@builtin(global_invocation_id) gid: vec3<u32>) {
    let row = (P.W + P.pad + 3u) / 4u * 4u;
    let rows = P.H + 2u * P.pad + 1u;
    let q = gid.x;
    let c = gid.y;
    if (q >= rows * row / 4u || c >= P.C) { return; }
    let b = gid.z;
    let r = q * 4u / row;
    let j = q * 4u - r * row;
    // Values j .. j + 6 of row r; those past its end are the next row's first ones (zero
    // past the last row: padded_value's h is then out of range).
    var v: array<f32, 7>;
    for (var i = 0u; i < 7u; i++) {
        let next = j + i >= row;
        v[i] = padded_value(b, c, r + u32(next), select(j + i, j + i - row, next));
    }
    let at = ((b * P.C + c) * rows * row) / 4u + q;
    let copy = P.copy / 4u;
    dst4[at] = vec4<f32>(v[0], v[1], v[2], v[3]);
    dst4[copy + at] = vec4<f32>(v[1], v[2], v[3], v[4]);
    dst4[2u * copy + at] = vec4<f32>(v[2], v[3], v[4], v[5]);
    dst4[3u * copy + at] = vec4<f32>(v[3], v[4], v[5], v[6]);
}

// src = weights [O][C][KH][KW], dst = [C][O][KH][KW] with each kernel turned by 180 degrees:
// a stride-1 convolution's input gradient is the convolution of dy with these (padding
// KH - 1 - pad). Grid: x over taps, y over (c, o) pairs.
@compute @workgroup_size(WGX, WGY)
fn flip_weights(@builtin(global_invocation_id) gid: vec3<u32>) {
    let taps = P.KH * P.KW;
    let t = gid.x;
    let pair = gid.y;
    if (t >= taps || pair >= P.C * P.O) { return; }
    let c = pair / P.O;
    let o = pair - c * P.O;
    dst[pair * taps + t] = src[(o * P.C + c) * taps + taps - 1u - t];
}
