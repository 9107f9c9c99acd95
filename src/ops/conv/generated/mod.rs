//! The generator of `conv_sg.wgsl`: convolutions as the products of
//! `ops::gemm::generated`'s any-layout kernel, reading the columns im2col would write straight
//! from zero-padded input planes. Checked against the committed file by the same test.

use crate::ops::gemm::generated::{EPILOGUE_DECLS, accumulators, block_origin, broadcast_a_quads, broadcast_fmas, dot_fmas, n4_fmas, quad_stores, sg_entry, StoreBias, w, Lines, SG, TM_SG, TQ};

/// conv_sg with quad loads (stride 1, K a multiple of 4): a quad of output pixels of one row
/// reads four consecutive plane elements per tap, at an offset whose remainder mod 4 is the
/// tap's (every column quad starts 4-aligned), so the copy of the planes shifted by that
/// remainder has them as one aligned vec4. A is read four k at a time. The loop is
/// gemm_k4_n4_sg's.
fn kernel_conv4(name: &str, tm: usize) -> String {
    let mut l = Lines::default();
    l.w("// Quad loads: columns are output pixels of rows padded to OWQ, k runs over taps.");
    sg_entry(&mut l, name);
    block_origin(&mut l, tm);
    for i in 0..tm / SG {
        w!(l, "    let al{i} = (P.a_off + min(m0 + lane + {}u, mlast) * P.a_rs) / 4u;", i * SG);
    }
    for q in 0..TQ {
        w!(l, "    let bq{q} = quad_column(min(n0 + {}u, P.N - 4u));", 4 * q);
    }
    accumulators(&mut l, tm);
    l.w("    var at = vec3<u32>(P.b_off, 0u, 0u);");
    l.w("    for (var k = 0u; k < P.K; k += 4u) {");
    broadcast_a_quads(&mut l, tm, "        ", |i| format!("A4[al{i} + k / 4u]"));
    for kk in 0..4 {
        w!(l, "        let s{kk} = at.x % 4u;");
        w!(l, "        let t{kk} = s{kk} * P.copy4 + (at.x - s{kk}) / 4u;");
        l.w("        at = next_tap(at);");
        for q in 0..TQ {
            w!(l, "        let b{kk}_{q} = B4[t{kk} + bq{q}];");
        }
    }
    n4_fmas(&mut l, tm, "        ");
    l.w("    }");
    quad_stores(&mut l, tm, "cq", |n| format!("quad_output({n})"), "store_quad4", StoreBias::Row);
    l.w("}");
    l.join()
}

/// conv_wgrad_sg with quad loads (stride 1, output rows a multiple of 4 pixels): k runs
/// over one image's output pixels four at a time, A (dy) read as quads along them; tap
/// column n's four consecutive input pixels are one aligned vec4 of the shifted copy that
/// its tap offset's remainder mod 4 picks (the pixel part of every offset is 4-aligned, as
/// the padded rows are). The FMAs are gemm_k4_k4's dot products.
fn kernel_wgrad4(name: &str, tm: usize) -> String {
    let mut l = Lines::default();
    l.w("// Quad loads: columns are taps, k runs over one image's output pixels four at a time, R over images.");
    column_prologue(&mut l, name, tm, "tap_quad_column");
    l.w("    for (var r = 0u; r < P.R; r++) {");
    l.w("        let abase = r * P.a_img;");
    l.w("        var at = vec2<u32>(r * P.b_img / 4u, 0u);");
    l.w("        for (var k = 0u; k < P.K; k += 4u) {");
    broadcast_a_quads(&mut l, tm, "            ", |i| format!("A4[(abase + al{i} + k) / 4u]"));
    for j in 0..4 * TQ {
        w!(l, "            let b{j} = B4[bc{j} + at.x];");
    }
    l.w("            at = next_pixel_quad(at);");
    dot_fmas(&mut l, tm);
    l.w("        }");
    l.w("    }");
    quad_stores(&mut l, tm, "cq", |n| format!("c_columns4({n})"), "store_quad", StoreBias::Row);
    l.w("}");
    l.join()
}

/// The start shared by the kernels that take B's part per column from `columns`: the
/// entry, the block, lane l's A row offsets al{i} (rows l, l + 8, ...), each column's
/// bc{j}, the accumulators.
fn column_prologue(l: &mut Lines, name: &str, tm: usize, columns: &str) {
    sg_entry(l, name);
    block_origin(l, tm);
    for i in 0..tm / SG {
        w!(l, "    let al{i} = P.a_off + min(m0 + lane + {}u, mlast) * P.a_rs;", i * SG);
    }
    for j in 0..4 * TQ {
        w!(l, "    let bc{j} = {columns}(min(n0 + {j}u, nlast));");
    }
    accumulators(l, tm);
}

/// A product over padded planes (see CONV_HEADER): gemm_any_sg's loop with B's offset the sum
/// of a per-column part (`columns`) and a per-k part walked by `step`.
fn kernel_conv(name: &str, tm: usize, columns: &str, step: &str, doc: &str) -> String {
    let mut l = Lines::default();
    w!(l, "// {doc}");
    column_prologue(&mut l, name, tm, columns);
    l.w("    for (var r = 0u; r < P.R; r++) {");
    l.w("        let abase = r * P.a_img;");
    l.w("        var at = vec3<u32>(P.b_off + r * P.b_img, 0u, 0u);");
    l.w("        var k = 0u;");
    for (unroll, head) in [(4, "for (; k + 4u <= P.K; k += 4u) {"), (1, "for (; k < P.K; k += 1u) {")] {
        w!(l, "        {head}");
        for u in 0..unroll {
            for i in 0..tm / SG {
                w!(l, "            let al{i}k{u} = A[abase + al{i} + k + {u}u];");
            }
            w!(l, "            let t{u} = at.x;");
            w!(l, "            at = {step}(at);");
            for q in 0..TQ {
                let parts: Vec<String> = (0..4).map(|c| format!("B[t{u} + bc{}]", 4 * q + c)).collect();
                w!(l, "            let b{u}_{q} = vec4<f32>({});", parts.join(", "));
            }
        }
        broadcast_fmas(&mut l, tm, unroll);
        l.w("        }");
    }
    l.w("    }");
    quad_stores(&mut l, tm, "cq", |n| format!("c_columns4({n})"), "store_quad", StoreBias::Row);
    l.w("}");
    l.join()
}

/// conv_sg.wgsl: the forward, the weight gradient and their quad-load forms.
pub fn conv_sg() -> String {
    let header = CONV_HEADER.replace("@TM_SG@", &TM_SG.to_string()).replace("@SG@", &SG.to_string()).replace("@EPILOGUE_DECLS@", EPILOGUE_DECLS);
    let forward = "Columns are output pixels, k runs over taps (R = 1).";
    let wgrad = "Columns are taps, k runs over one image's output pixels, R over images.";
    let kernels = [
        kernel_conv("conv_sg", TM_SG, "pixel_column", "next_tap", forward),
        kernel_conv("conv_wgrad_sg", TM_SG, "tap_column", "next_pixel", wgrad),
        kernel_conv4("conv_sg4", TM_SG),
        kernel_wgrad4("conv_wgrad_sg4", TM_SG),
        // One row per lane, for products of at most SG rows (a narrow network's layers).
        kernel_conv(&format!("conv_sg_m{SG}"), SG, "pixel_column", "next_tap", forward),
        kernel_conv(&format!("conv_wgrad_sg_m{SG}"), SG, "tap_column", "next_pixel", wgrad),
        kernel_conv4(&format!("conv_sg4_m{SG}"), SG),
        kernel_wgrad4(&format!("conv_wgrad_sg4_m{SG}"), SG),
    ];
    format!("{header}\n{}\n", kernels.join("\n\n"))
}

const CONV_HEADER: &str = r#"// GENERATED by src/ops/conv/generated/mod.rs (edit the generator, not this file).
//
// Convolutions as the products of gemm_vec4_sg.wgsl's any-layout kernel, without
// the column matrix: they read the columns im2col would write straight from the input
// planes. The launcher (src/ops/conv/direct.rs) zero-pads each plane to rows of
// Wp = W + pad values (the pad columns on the left; a tap past a row's end reads the next
// row's left pad, which is zero as well) with pad zero rows above and pad + 1 below, so
// column matrix entry (tap (c, kh, kw), output pixel (oh, ow)) of image i is
//     B[b_off + i * b_img + c * b_plane + (S * oh + kh) * b_row + S * ow + kw]
// for stride S
// with no bounds test: a tap part plus a pixel part, one of them fixed per column of C
// (computed before the k loop) and the other stepped along k.
//   conv_sg:       C (O x images*pixels) = W (O x C*KH*KW) times the columns: the forward,
//                  and a stride-1 input gradient (dy by the turned kernels). Columns are pixels.
//   conv_wgrad_sg: C (O x C*KH*KW) = sum over images of dy (O x pixels) times the columns
//                  transposed: the weight gradient. Columns are taps.
//   conv_sg4, conv_wgrad_sg4: the same with quad loads from four shifted copies of the
//                  planes (stride 1; see the kernels).
// Each im2col entry costs a store and a load on lavapipe, which made the column matrix a
// third of a 3x3 convolution's time. @TM_SG@ rows of C per workgroup, 16 columns per lane, A
// rows shared by subgroupBroadcast as in gemm_vec4_sg.wgsl; @SG@-lane subgroups only.

override WGX: u32 = 64u;
@EPILOGUE_DECLS@
struct Params {
    M: u32, N: u32, K: u32, R: u32,  // C is M x N; K per image; R images summed (weight gradient)
    a_off: u32, a_rs: u32, a_img: u32,  // A(m, k) of summed image r = A[a_off + r * a_img + m * a_rs + k]
    b_off: u32, b_img: u32, b_plane: u32, b_row: u32,  // the padded planes (see above)
    KH: u32, KW: u32, S: u32,   // kernel size, stride
    OW: u32,                    // output row length
    pixels: u32,                // conv_sg: OH * OW, columns per image; conv_wgrad_sg: 0
    c_off: u32, c_rs: u32, c_img: u32,  // C(m, n) = C[c_off + image * c_img + m * c_rs + pixel]
    bias_mode: u32,             // unused: BIAS_MODE and EPILOGUE (1: bias per row, the output channel)
    epilogue: u32,
    OWQ: u32,                   // conv_sg4: output rows rounded up to quads (columns per row)
    copy4: u32,                 // conv_sg4, conv_wgrad_sg4: quads per shifted copy of the planes
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> A: array<f32>;
@group(0) @binding(2) var<storage, read> B: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> C: array<vec4<f32>>;
// The quad forms' operands: A (rows of K a multiple of 4) and the four shifted copies
// of the padded planes (copy s holds plane element j + s at j; see pad_planes4).
@group(0) @binding(5) var<storage, read> B4: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> A4: array<vec4<f32>>;

// conv_sg's column part of B's offset: output pixel n's receptive field (tap 0 of channel 0).
fn pixel_column(n: u32) -> u32 {
    let image = n / P.pixels;
    let pixel = n - image * P.pixels;
    let oh = pixel / P.OW;
    return image * P.b_img + P.S * (oh * P.b_row + pixel - oh * P.OW);
}

// conv_wgrad_sg's column part: tap n = (c, kh, kw).
fn tap_column(n: u32) -> u32 {
    let taps = P.KH * P.KW;
    let c = n / taps;
    let t = n - c * taps;
    let kh = t / P.KW;
    return c * P.b_plane + kh * P.b_row + t - kh * P.KW;
}

// conv_sg's k part, stepped: (offset in B, kh, kw) of the next tap along kw, wrapping into
// kh and c. Selects, not branches: a branch inside the unrolled k loop splits the block that
// keeps the 512 accumulators live, and LLVM then took minutes to compile the kernel.
fn next_tap(t: vec3<u32>) -> vec3<u32> {
    let row_end = t.z + 1u == P.KW;
    let plane_end = row_end && t.y + 1u == P.KH;
    var off = t.x + 1u;
    off += select(0u, P.b_row - P.KW, row_end);
    off += select(0u, P.b_plane - P.KH * P.b_row, plane_end);
    let kh = select(t.y + u32(row_end), 0u, plane_end);
    let kw = select(t.z + 1u, 0u, row_end);
    return vec3<u32>(off, kh, kw);
}

// conv_wgrad_sg's k part, stepped: (offset in B, ow, unused) of the next output pixel.
fn next_pixel(t: vec3<u32>) -> vec3<u32> {
    let row_end = t.y + 1u == P.OW;
    let off = t.x + P.S + select(0u, P.S * (P.b_row - P.OW), row_end);
    return vec3<u32>(off, select(t.y + 1u, 0u, row_end), 0u);
}

// conv_wgrad_sg4's column part in quads: tap n read from the shifted copy its offset's
// remainder mod 4 picks (every pixel part is a multiple of 4).
fn tap_quad_column(n: u32) -> u32 {
    let t = tap_column(n);
    let s = t % 4u;
    return s * P.copy4 + (t - s) / 4u;
}

// conv_wgrad_sg4's k part, stepped: (quad offset in the planes, ow) of the next four output
// pixels (stride 1, OW a multiple of 4).
fn next_pixel_quad(t: vec2<u32>) -> vec2<u32> {
    let row_end = t.y + 4u == P.OW;
    let off = t.x + 1u + select(0u, (P.b_row - P.OW) / 4u, row_end);
    return vec2<u32>(off, select(t.y + 4u, 0u, row_end));
}

// C's offset of column n in row 0.
fn c_column(n: u32) -> u32 {
    if (P.pixels == 0u) { return P.c_off + n; }
    let image = n / P.pixels;
    return P.c_off + image * P.c_img + n - image * P.pixels;
}

// The row-0 offsets of columns n..n+3, found once per quad for all its rows' stores (the
// first only where the quad is one vec4 store).
fn c_columns4(n: u32) -> vec4<u32> {
    if ((EPILOGUE & 4u) != 0u) { return vec4<u32>(c_column(n), 0u, 0u, 0u); }
    return vec4<u32>(c_column(n), c_column(n + 1u), c_column(n + 2u), c_column(n + 3u));
}

// Row m, columns n..n+3 of C, whose row-0 offsets are `cols` (c_columns4(n)); `brow` is row
// m's bias (row_bias).
fn store_quad(m: u32, n: u32, cols: vec4<u32>, acc: vec4<f32>, brow: f32) {
    if (m >= P.M || n >= P.N) { return; }
    var v = acc;
    if (BIAS_MODE == 1u) { v += vec4<f32>(brow); }
    if ((EPILOGUE & 4u) != 0u) {
        let q = (cols.x + m * P.c_rs) / 4u;
        if ((EPILOGUE & 1u) != 0u) { v += C[q]; }
        if ((EPILOGUE & 2u) != 0u) { v = max(v, vec4<f32>(0.0)); }
        C[q] = v;
        return;
    }
    // Unaligned C, or images whose pixel count is no multiple of 4 (a quad may then span
    // two images): element by element.
    for (var c = 0u; c < 4u; c++) {
        if (n + c >= P.N) { return; }
        let idx = cols[c] + m * P.c_rs;
        var e = v[c];
        if ((EPILOGUE & 1u) != 0u) { e += C[idx / 4u][idx % 4u]; }
        if ((EPILOGUE & 2u) != 0u) { e = max(e, 0.0); }
        C[idx / 4u][idx % 4u] = e;
    }
}

// conv_sg4's columns: per image OH rows of OWQ columns (pixels = OH * OWQ); the OWQ - OW
// columns past a row's end are computed from whatever the planes hold there and never
// stored. (image, oh, ow) of column n, a multiple of 4.
fn quad_pixel(n: u32) -> vec3<u32> {
    let image = n / P.pixels;
    let pixel = n - image * P.pixels;
    let oh = pixel / P.OWQ;
    return vec3<u32>(image, oh, pixel - oh * P.OWQ);
}

// Its B part in quads: the receptive field of the quad's first pixel (stride 1).
fn quad_column(n: u32) -> u32 {
    let p = quad_pixel(n);
    return (p.x * P.b_img + p.y * P.b_row + p.z) / 4u;
}

// Its offset in C (row 0) and its ow.
fn quad_output(n: u32) -> vec2<u32> {
    let p = quad_pixel(n);
    return vec2<u32>(P.c_off + p.x * P.c_img + p.y * P.OW + p.z, p.z);
}

// Row m of the quad at `out` (quad_output): one vec4 store where OW is a multiple of 4
// (EPILOGUE bit 2), else the columns inside the row one by one. Never accumulates.
fn store_quad4(m: u32, n: u32, out: vec2<u32>, acc: vec4<f32>, brow: f32) {
    if (m >= P.M || n >= P.N) { return; }
    var v = acc;
    if (BIAS_MODE == 1u) { v += vec4<f32>(brow); }
    if ((EPILOGUE & 2u) != 0u) { v = max(v, vec4<f32>(0.0)); }
    let idx = out.x + m * P.c_rs;
    if ((EPILOGUE & 4u) != 0u) {
        C[idx / 4u] = v;
        return;
    }
    for (var c = 0u; c < 4u; c++) {
        if (out.y + c < P.OW) { C[(idx + c) / 4u][(idx + c) % 4u] = v[c]; }
    }
}
"#;
