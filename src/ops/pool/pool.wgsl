// Max and average pooling in Caffe's semantics (ceil-mode output size, padding), forward and
// backward. Max pooling saves the argmax (index within the input plane) and its backward is
// a gather over the windows that can contain each input pixel: no float atomics.
// Average pooling divides by the window clipped to the padded input (Caffe), so windows that
// hang past the padded edge in ceil mode count only their real part.

override WGX: u32 = 256u;
override WGY: u32 = 1u;

struct Params {
    C: u32,         // channels: the grid's y extent
    H: u32, W: u32,
    OH: u32, OW: u32,
    K: u32, stride: u32, pad: u32,
}

// Grid: x over the pixels of one plane, y over channels, z over images, so each
// invocation divides once (integer division is scalarised on CPU Vulkan). A workgroup of a
// small plane spans several channels (WGY > 1, see ops::plane_launch).

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;
@group(0) @binding(3) var<storage, read_write> argmax_out: array<u32>;
@group(0) @binding(4) var<storage, read> argmax_in: array<u32>;

fn plane_of(gid: vec3<u32>) -> u32 {
    return gid.z * P.C + gid.y;
}

// src = x, dst = y, argmax_out = saved indices; one invocation per four neighbouring
// outputs of a row (the grid's x runs over OH * ceil(OW / 4) quads): the input columns their
// windows span are read once for all four (overlapping windows of a 3x3/1 pool would
// otherwise read each input three times). Each window keeps the first maximum in row-major
// order, as a plain loop over it would.
@compute @workgroup_size(WGX, WGY)
fn max_forward(@builtin(global_invocation_id) gid: vec3<u32>) {
    let quads = (P.OW + 3u) / 4u;
    if (gid.x >= P.OH * quads || gid.y >= P.C) { return; }
    let oh = gid.x / quads;
    let ow0 = (gid.x - oh * quads) * 4u;
    let plane = plane_of(gid);
    let hs = max(i32(oh * P.stride) - i32(P.pad), 0);
    let he = min(i32(oh * P.stride + P.K) - i32(P.pad), i32(P.H));
    // Window c spans columns [lo[c], hi[c]), clipped to the input by the loop below.
    let lo = vec4<i32>(i32(ow0 * P.stride) - i32(P.pad)) + vec4<i32>(0, 1, 2, 3) * i32(P.stride);
    let hi = lo + vec4<i32>(i32(P.K));
    let ws = max(lo.x, 0);
    let we = min(hi.w, i32(P.W));
    let base = plane * P.H * P.W;
    var best = vec4<f32>(-3.4e38);
    var best_idx = vec4<u32>(u32(hs) * P.W) + vec4<u32>(max(lo, vec4<i32>(0)));
    for (var h = hs; h < he; h++) {
        for (var w = ws; w < we; w++) {
            let idx = u32(h) * P.W + u32(w);
            let v = src[base + idx];
            let better = (vec4<i32>(w) >= lo) & (vec4<i32>(w) < hi) & (vec4<f32>(v) > best);
            best = select(best, vec4<f32>(v), better);
            best_idx = select(best_idx, vec4<u32>(idx), better);
        }
    }
    let i = plane * P.OH * P.OW + oh * P.OW + ow0;
    for (var c = 0u; c < 4u; c++) {
        if (ow0 + c < P.OW) {
            dst[i + c] = best[c];
            argmax_out[i + c] = best_idx[c];
        }
    }
}

// Output windows [first, last] along one axis that contain input coordinate `x`.
fn first_window(x: u32) -> u32 {
    let xp = i32(x + P.pad) - i32(P.K);
    if (xp < 0) { return 0u; }
    return u32(xp) / P.stride + 1u;
}

// src = dy, argmax_in = saved indices, dst = dx; one invocation per four neighbouring
// inputs of a row (the grid's x runs over H * ceil(W / 4) quads). The quad's windows are
// read once for all four (each storage load is a loop over the SIMD lanes on CPU Vulkan),
// and a window adds its gradient to the pixel its argmax names.
@compute @workgroup_size(WGX, WGY)
fn max_backward(@builtin(global_invocation_id) gid: vec3<u32>) {
    let quads = (P.W + 3u) / 4u;
    if (gid.x >= P.H * quads || gid.y >= P.C) { return; }
    let h = gid.x / quads;
    let w0 = (gid.x - h * quads) * 4u;
    let plane = plane_of(gid);
    let me = h * P.W + w0;
    let mine = vec4<u32>(me, me + 1u, me + 2u, me + 3u);
    let oh0 = first_window(h);
    let ow0 = first_window(w0);
    let oh1 = min((h + P.pad) / P.stride + 1u, P.OH);
    let ow1 = min((w0 + 3u + P.pad) / P.stride + 1u, P.OW);
    let obase = plane * P.OH * P.OW;
    var acc = vec4<f32>(0.0);
    for (var oh = oh0; oh < oh1; oh++) {
        for (var ow = ow0; ow < ow1; ow++) {
            let o = obase + oh * P.OW + ow;
            acc += select(vec4<f32>(0.0), vec4<f32>(src[o]), vec4<u32>(argmax_in[o]) == mine);
        }
    }
    // Past the row's end, mine names the next row's pixels: those lanes are not stored.
    let i = plane * P.H * P.W + me;
    for (var c = 0u; c < 4u; c++) {
        if (w0 + c < P.W) { dst[i + c] = acc[c]; }
    }
}

fn window_size(oh: u32, ow: u32) -> f32 {
    let hs = i32(oh * P.stride) - i32(P.pad);
    let ws = i32(ow * P.stride) - i32(P.pad);
    let he = min(hs + i32(P.K), i32(P.H + P.pad));
    let we = min(ws + i32(P.K), i32(P.W + P.pad));
    return f32((he - hs) * (we - ws));
}

// src = x, dst = y
@compute @workgroup_size(WGX, WGY)
fn avg_forward(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= P.OH * P.OW || gid.y >= P.C) { return; }
    let oh = gid.x / P.OW;
    let ow = gid.x - oh * P.OW;
    let plane = plane_of(gid);
    let i = plane * P.OH * P.OW + gid.x;
    let hs = max(i32(oh * P.stride) - i32(P.pad), 0);
    let ws = max(i32(ow * P.stride) - i32(P.pad), 0);
    let he = min(i32(oh * P.stride + P.K) - i32(P.pad), i32(P.H));
    let we = min(i32(ow * P.stride + P.K) - i32(P.pad), i32(P.W));
    let base = plane * P.H * P.W;
    var acc = 0.0;
    for (var h = hs; h < he; h++) {
        for (var w = ws; w < we; w++) {
            acc += src[base + u32(h) * P.W + u32(w)];
        }
    }
    dst[i] = acc / window_size(oh, ow);
}

// src = dy, dst = dx
@compute @workgroup_size(WGX, WGY)
fn avg_backward(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= P.H * P.W || gid.y >= P.C) { return; }
    let h = gid.x / P.W;
    let w = gid.x - h * P.W;
    let plane = plane_of(gid);
    let i = plane * P.H * P.W + gid.x;
    let oh0 = first_window(h);
    let ow0 = first_window(w);
    let oh1 = min((h + P.pad) / P.stride + 1u, P.OH);
    let ow1 = min((w + P.pad) / P.stride + 1u, P.OW);
    let obase = plane * P.OH * P.OW;
    var acc = 0.0;
    for (var oh = oh0; oh < oh1; oh++) {
        for (var ow = ow0; ow < ow1; ow++) {
            acc += src[obase + oh * P.OW + ow] / window_size(oh, ow);
        }
    }
    dst[i] = acc;
}
