//! The generator of `gemm_vec4.wgsl` and `gemm_vec4_sg.wgsl` (and, through the helpers it
//! shares with `ops::conv::generated`, of `conv_sg.wgsl`): the unrolled register-blocked
//! GEMMs for CPU Vulkan. The kernels are plain WGSL; this only spares writing out hundreds of
//! accumulators by hand. After changing it, rewrite the committed files with
//! `RPNET_REGENERATE=1 cargo test --release --test engine generated`; without the variable
//! that test fails on any difference between them and this generator's output.

/// Rows of C per workgroup of the plain kernels (uniform across the workgroup: A loads are
/// broadcasts).
pub(crate) const TM: usize = 16;
/// Rows per workgroup of the subgroup kernels (A costs a load per 8 rows there).
pub(crate) const TM_SG: usize = 32;
/// Column quads per invocation (16 columns).
pub(crate) const TQ: usize = 4;
/// Subgroup lanes the subgroup kernels assume (lavapipe on AVX2).
pub(crate) const SG: usize = 8;

const XYZW: [&str; 4] = ["x", "y", "z", "w"];

/// The lines of one kernel, joined with newlines at the end.
#[derive(Default)]
pub(crate) struct Lines(Vec<String>);

impl Lines {
    pub(crate) fn w(&mut self, line: impl Into<String>) {
        self.0.push(line.into());
    }

    pub(crate) fn join(self) -> String {
        self.0.join("\n")
    }
}

/// A formatted line.
macro_rules! w {
    ($lines:expr, $($fmt:tt)*) => { $lines.w(format!($($fmt)*)) };
}
pub(crate) use w;


/// The k loop of the kernels whose A runs along k: four k per pass (vec4 loads of A).
fn k4_body(l: &mut Lines, tm: usize, sg: bool, b_n4: bool) {
    l.w("        for (var k = 0u; k < P.K; k += 4u) {");
    if sg {
        broadcast_a_quads(l, tm, "            ", |i| format!("A[abase + al{i} + k / 4u]"));
    } else {
        // 4 consecutive k of one row
        for i in 0..tm {
            w!(l, "            let a{i} = A[abase + ar{i} + k / 4u];");
        }
    }
    if b_n4 {
        for kk in 0..4 {
            for q in 0..TQ {
                w!(l, "            let b{kk}_{q} = B[bbase + (k + {kk}u) * P.b_ks / 4u + bq{q}];");
            }
        }
        n4_fmas(l, tm, "            ");
    } else {
        for j in 0..4 * TQ {
            w!(l, "            let b{j} = B[bbase + bc{j} + k / 4u];");
        }
        dot_fmas(l, tm);
    }
    l.w("        }");
    l.w("    }");
}

/// One pass of the k loop of gemm_m4_n4 over `unroll` consecutive k.
fn m4_body(l: &mut Lines, tm: usize, sg: bool, unroll: usize) {
    for u in 0..unroll {
        if sg {
            w!(l, "            let alk{u} = A[abase + (k + {u}u) * P.a_ks / 4u + al];");
            for i in 0..tm / 4 {
                w!(l, "            let a{u}_{i} = subgroupBroadcast(alk{u}, {i}u);");
            }
        } else {
            for i in 0..tm / 4 {
                w!(l, "            let a{u}_{i} = A[abase + (k + {u}u) * P.a_ks / 4u + aq{i}];");
            }
        }
        for q in 0..TQ {
            w!(l, "            let b{u}_{q} = B[bbase + (k + {u}u) * P.b_ks / 4u + bq{q}];");
        }
    }
    for i in 0..tm {
        for q in 0..TQ {
            let terms: Vec<String> = (0..unroll).map(|u| format!("a{u}_{}.{} * b{u}_{q}", i / 4, XYZW[i % 4])).collect();
            w!(l, "            c{i}_{q} += {};", terms.join(" + "));
        }
    }
}

/// The operand layouts of the vec4 kernels: (entry point, A along k (else m), B along n (else
/// k), doc).
const LAYOUTS: [(&str, bool, bool, &str); 3] = [
    ("gemm_k4_n4", true, true, "A contiguous along k, B along n."),
    ("gemm_k4_k4", true, false, "A and B both contiguous along k (C = A B^T in row-major terms)."),
    ("gemm_m4_n4", false, true, "A contiguous along m (A^T row-major), B along n."),
];

/// One entry point. With sg, lane l of each subgroup loads only the A values of rows l,
/// l + 8, ... (or row quad l) and subgroupBroadcast hands every lane all TM rows: on lavapipe
/// a storage load is a loop over the 8 lanes whatever its address, so a load every lane makes
/// at the same address costs as much as 8 distinct ones. Every lane must then reach the
/// broadcasts: no early return (columns past N are clamped for the loads and skipped by the
/// stores).
fn kernel(name: &str, a_k4: bool, b_n4: bool, doc: &str, tm: usize, sg: bool) -> String {
    let mut l = Lines::default();
    w!(l, "// {doc}");
    l.w("@compute @workgroup_size(WGX, 1, 1)");
    let lane = if sg { ", @builtin(subgroup_invocation_id) lane: u32" } else { "" };
    w!(l, "fn {name}(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>{lane}) {{");
    l.w("    let z = wid.z;");
    w!(l, "    let m0 = wid.y * {tm}u;");
    w!(l, "    let n0 = (wid.x * WGX + lid.x) * {}u;", 4 * TQ);
    if !sg {
        l.w("    if (n0 >= P.N) { return; }");
    }
    // Per-row (A) and per-column (B) base offsets, clamped into range.
    if a_k4 && sg {
        l.w("    let mlast = P.M - 1u;");
        for i in 0..tm / SG {
            w!(l, "    let al{i} = min(m0 + lane + {}u, mlast) * P.a_rs / 4u;", i * SG);
        }
    } else if a_k4 {
        l.w("    let mlast = P.M - 1u;");
        for i in 0..tm {
            w!(l, "    let ar{i} = min(m0 + {i}u, mlast) * P.a_rs / 4u;");
        }
    } else if sg {
        // m4, one row quad per lane
        assert_eq!(tm, 4 * SG);
        l.w("    let al = min(m0 / 4u + lane, P.M / 4u - 1u);");
    } else {
        // m4: quads of rows
        l.w("    let mqlast = P.M / 4u - 1u;");
        for i in 0..tm / 4 {
            w!(l, "    let aq{i} = min(m0 / 4u + {i}u, mqlast);");
        }
    }
    if b_n4 {
        l.w("    let nqlast = P.N / 4u - 1u;");
        l.w("    let fold_q = max(P.n_fold / 4u, 1u);");
        for j in 0..TQ {
            w!(l, "    var bq{j} = min(n0 / 4u + {j}u, nqlast);");
            w!(l, "    if (P.n_fold > 0u) {{ let img = bq{j} / fold_q; bq{j} = img * (P.b_bs / 4u) + bq{j} - img * fold_q; }}");
        }
    } else {
        // k4: one column per accumulator column
        l.w("    let nlast = P.N - 1u;");
        for j in 0..4 * TQ {
            w!(l, "    let bc{j} = min(n0 + {j}u, nlast) * P.b_ns / 4u;");
        }
    }
    accumulators(&mut l, tm);
    l.w("    for (var r = 0u; r < P.R; r++) {");
    l.w("        let abase = (P.a_off + z * P.a_bs + r * P.a_rbs) / 4u;");
    l.w("        let bbase = (P.b_off + z * P.b_bs + r * P.b_rbs) / 4u;");
    if !a_k4 {
        // A quads run along m, so one k at a time would touch every accumulator once per
        // FMA (they live on the stack: hundreds per lane); four k per pass, then the rest.
        l.w("        var k = 0u;");
        l.w("        for (; k + 4u <= P.K; k += 4u) {");
        m4_body(&mut l, tm, sg, 4);
        l.w("        }");
        l.w("        for (; k < P.K; k += 1u) {");
        m4_body(&mut l, tm, sg, 1);
        l.w("        }");
        l.w("    }");
    } else {
        k4_body(&mut l, tm, sg, b_n4);
    }
    quad_stores(&mut l, tm, "cb", |n| format!("column_base(z, {n})"), "store4", StoreBias::RowAndColumn);
    l.w("}");
    l.join()
}

/// The signature of a subgroup kernel with scalar loads.
pub(crate) fn sg_entry(l: &mut Lines, name: &str) {
    l.w("@compute @workgroup_size(WGX, 1, 1)");
    w!(l, "fn {name}(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(subgroup_invocation_id) lane: u32) {{");
}

/// The block's first row and column and the last valid ones.
pub(crate) fn block_origin(l: &mut Lines, tm: usize) {
    w!(l, "    let m0 = wid.y * {tm}u;");
    w!(l, "    let n0 = (wid.x * WGX + lid.x) * {}u;", 4 * TQ);
    l.w("    let mlast = P.M - 1u;");
    l.w("    let nlast = P.N - 1u;");
}

/// c{i}_{q} holds row i, columns 4q..4q+3.
pub(crate) fn accumulators(l: &mut Lines, tm: usize) {
    for i in 0..tm {
        let vars: Vec<String> = (0..TQ).map(|q| format!("var c{i}_{q} = vec4<f32>(0.0);")).collect();
        w!(l, "    {}", vars.join(" "));
    }
}

/// Which biases an epilogue's store takes besides the row's.
#[derive(Clone, Copy, PartialEq)]
pub(crate) enum StoreBias {
    /// The row's only (the convolutions: a bias per output channel).
    Row,
    /// The row's and each column quad's (the GEMMs' `store4`).
    RowAndColumn,
}

/// The epilogue: each column quad's base (`base` of its first column n), each row's bias
/// (and each quad's, with `bias`) read once, then `store` of every row of every quad. Read
/// per store, the bias loads were about half of LLVM's compile time of a kernel with one.
pub(crate) fn quad_stores(l: &mut Lines, tm: usize, var: &str, base: impl Fn(&str) -> String, store: &str, bias: StoreBias) {
    for q in 0..TQ {
        w!(l, "    let {var}{q} = {};", base(&format!("n0 + {}u", 4 * q)));
        if bias == StoreBias::RowAndColumn {
            w!(l, "    let bcol{q} = column_bias4(n0 + {}u, {var}{q}.y);", 4 * q);
        }
    }
    row_biases(l, tm);
    for i in 0..tm {
        for q in 0..TQ {
            let column = if bias == StoreBias::RowAndColumn { format!(", bcol{q}") } else { String::new() };
            w!(l, "    {store}(m0 + {i}u, n0 + {}u, {var}{q}, c{i}_{q}, brow{i}{column});", 4 * q);
        }
    }
}

/// brow{i}: row i's bias (row_bias), read once for all the row's stores.
fn row_biases(l: &mut Lines, tm: usize) {
    for i in 0..tm {
        w!(l, "    let brow{i} = row_bias(m0 + {i}u);");
    }
}

/// Four k of FMAs with A values a{i} (vec4 over k) and B quads b{kk}_{q} along n.
pub(crate) fn n4_fmas(l: &mut Lines, tm: usize, indent: &str) {
    for i in 0..tm {
        for q in 0..TQ {
            let terms: Vec<String> = (0..4).map(|kk| format!("a{i}.{} * b{kk}_{q}", XYZW[kk])).collect();
            w!(l, "{indent}c{i}_{q} += {};", terms.join(" + "));
        }
    }
}

/// Four k of A per row as quads a{i}: lane l loads rows l, l + 8, ... (`load(i)` for its
/// i-th, into al{i}k) and subgroupBroadcast hands every lane all tm rows.
pub(crate) fn broadcast_a_quads(l: &mut Lines, tm: usize, indent: &str, load: impl Fn(usize) -> String) {
    for i in 0..tm / SG {
        w!(l, "{indent}let al{i}k = {};", load(i));
    }
    for i in 0..tm {
        w!(l, "{indent}let a{i} = subgroupBroadcast(al{}k, {}u);", i / SG, i % SG);
    }
}

/// Four k of FMAs with A values a{i} and B values b{j} both quads along k (column j's):
/// dot products.
pub(crate) fn dot_fmas(l: &mut Lines, tm: usize) {
    for i in 0..tm {
        for q in 0..TQ {
            let comps: Vec<String> = (0..4).map(|c| format!("dot(a{i}, b{})", 4 * q + c)).collect();
            w!(l, "            c{i}_{q} += vec4<f32>({});", comps.join(", "));
        }
    }
}

/// The FMAs of one pass: lane l's A values al{i}k{u} of rows l + 8i, broadcast to all.
pub(crate) fn broadcast_fmas(l: &mut Lines, tm: usize, unroll: usize) {
    for i in 0..tm {
        for q in 0..TQ {
            let terms: Vec<String> = (0..unroll).map(|u| format!("subgroupBroadcast(al{}k{u}, {}u) * b{u}_{q}", i / SG, i % SG)).collect();
            w!(l, "            c{i}_{q} += {};", terms.join(" + "));
        }
    }
}

/// Any strides (the products no vec4 kernel fits: K or N not a multiple of 4, such as conv1's
/// K = 147 or a 7x7 map's 49 pixels): scalar loads, A rows shared by subgroup broadcasts, 16
/// columns per lane, K four at a time, then the rest. A batch sharing A may be folded into
/// the columns with any image size (one division per column).
fn kernel_any(name: &str, tm: usize) -> String {
    let mut l = Lines::default();
    l.w("// Any layout: scalar loads of A and B.");
    sg_entry(&mut l, name);
    l.w("    let z = wid.z;");
    block_origin(&mut l, tm);
    for i in 0..tm / SG {
        w!(l, "    let al{i} = min(m0 + lane + {}u, mlast) * P.a_rs;", i * SG);
    }
    for j in 0..4 * TQ {
        w!(l, "    let nc{j} = min(n0 + {j}u, nlast);");
        w!(l, "    let cb{j} = column_base(z, nc{j});");
        w!(l, "    let bc{j} = select(nc{j} * P.b_ns, (nc{j} / max(P.n_fold, 1u)) * P.b_bs + cb{j}.y * P.b_ns, P.n_fold > 0u);");
    }
    accumulators(&mut l, tm);
    l.w("    for (var r = 0u; r < P.R; r++) {");
    l.w("        let abase = P.a_off + z * P.a_bs + r * P.a_rbs;");
    l.w("        let bbase = P.b_off + z * P.b_bs + r * P.b_rbs;");
    l.w("        var k = 0u;");
    for (unroll, head) in [(4, "for (; k + 4u <= P.K; k += 4u) {"), (1, "for (; k < P.K; k += 1u) {")] {
        w!(l, "        {head}");
        for u in 0..unroll {
            for i in 0..tm / SG {
                w!(l, "            let ai{i}_{u} = abase + al{i} + (k + {u}u) * P.a_ks;");
                w!(l, "            let al{i}k{u} = A[ai{i}_{u} / 4u][ai{i}_{u} % 4u];");
            }
            for q in 0..TQ {
                w!(l, "            let bk{u}_{q} = bbase + (k + {u}u) * P.b_ks;");
                let mut parts = Vec::new();
                for c in 0..4 {
                    w!(l, "            let bi{u}_{q}_{c} = bk{u}_{q} + bc{};", 4 * q + c);
                    parts.push(format!("B[bi{u}_{q}_{c} / 4u][bi{u}_{q}_{c} % 4u]"));
                }
                w!(l, "            let b{u}_{q} = vec4<f32>({});", parts.join(", "));
            }
        }
        broadcast_fmas(&mut l, tm, unroll);
        l.w("        }");
    }
    l.w("    }");
    // Each row's and column's bias read once, not once per element.
    row_biases(&mut l, tm);
    for n in 0..4 * TQ {
        w!(l, "    let bcol{n} = column_bias(cb{n}.y);");
    }
    for i in 0..tm {
        for q in 0..TQ {
            for (c, component) in XYZW.iter().enumerate() {
                let n = 4 * q + c;
                w!(l, "    store1(m0 + {i}u, n0 + {n}u, cb{n}, c{i}_{q}.{component}, brow{i}, bcol{n});");
            }
        }
    }
    l.w("}");
    l.join()
}

/// gemm_vec4.wgsl: the plain vec4 kernels.
pub fn gemm_vec4() -> String {
    let kernels: Vec<String> = LAYOUTS.iter().map(|&(name, a, b, doc)| kernel(name, a, b, doc, TM, false)).collect();
    format!("{}\n{}\n", header(), kernels.join("\n\n"))
}

/// gemm_vec4_sg.wgsl: the same products with A shared by subgroup broadcasts, and the
/// any-layout kernel.
pub fn gemm_vec4_sg() -> String {
    let header = header();
    // The plain header's declarations, without its comment.
    let body = &header[header.find("override WGX").expect("the header declares WGX")..];
    let sg_header = SG_HEADER.replace("@TM_SG@", &TM_SG.to_string()).replace("@SG@", &SG.to_string()).replace("@ROWS_PER_LANE@", &(TM_SG / SG).to_string());
    let mut kernels: Vec<String> = LAYOUTS.iter().map(|&(name, a, b, doc)| kernel(&format!("{name}_sg"), a, b, doc, TM_SG, true)).collect();
    kernels.push(kernel_any("gemm_any_sg", TM_SG));
    format!("{sg_header}{body}{STORE1}\n{}\n", kernels.join("\n\n"))
}

fn header() -> String {
    HEADER.replace("@EPILOGUE_DECLS@", EPILOGUE_DECLS)
}

/// The epilogue's override declarations, shared with the convolution kernels.
pub(crate) const EPILOGUE_DECLS: &str = r#"// The epilogue, fixed per pipeline: the launcher sets these from the bias_mode and epilogue
// it also writes into P (the layout gemm.wgsl reads at run time). Lavapipe runs every
// branch with the lanes masked, taken or not, so flags read from P made each of a lane's
// 128 stores pay for the loads and stores of every path: half the time of a product
// with K = 192, and most of LLVM's compile time.
override BIAS_MODE: u32 = 0u;  // 1: bias per row, 2: per column
override EPILOGUE: u32 = 0u;   // bit 0: add to the existing C; bit 1: ReLU; bit 2: C rows take vec4 stores

// Row m's bias where BIAS_MODE takes one (else unused), read once per row for all its stores.
fn row_bias(m: u32) -> f32 {
    if (BIAS_MODE == 1u) { return bias[min(m, P.M - 1u)]; }
    return 0.0;
}
"#;

const HEADER: &str = r#"// GENERATED by src/ops/gemm/generated/mod.rs (edit the generator, not this file).
//
// Register-blocked GEMMs for CPU Vulkan (lavapipe), same contract as gemm.wgsl:
//   C[z][m][n] = alpha * sum_r sum_k A[z,r][m][k] * B[z,r][k][n] (+ bias) (+ C if accumulate) (ReLU if relu)
// What llvmpipe makes fast (measured, see README): each storage load costs a loop over the
// 8 SIMD lanes, so every kernel here loads vec4s and reuses each loaded value many times;
// a workgroup owns 16 rows of C (the same for all its invocations, so A is read at uniform
// addresses) and each invocation owns 16 columns held in 256 accumulators.
// The entry point is chosen by which axis each operand is contiguous along:
//   gemm_k4_n4: A contiguous along k, B along n   (convolution forward, FC input gradient)
//   gemm_k4_k4: A along k, B along k              (convolution weight gradient, FC forward)
//   gemm_m4_n4: A along m, B along n              (convolution input gradient, FC weight gradient)
// The launcher checks alignment (offsets and strides multiples of 4, K and the quad axis
// multiples of 4); other products take the scalar kernels of gemm.wgsl.

override WGX: u32 = 64u;
@EPILOGUE_DECLS@
struct Params {
    M: u32, N: u32, K: u32, R: u32,
    a_off: u32, a_rs: u32, a_ks: u32, a_bs: u32, a_rbs: u32,
    b_off: u32, b_ks: u32, b_ns: u32, b_bs: u32, b_rbs: u32,
    c_off: u32, c_rs: u32, c_ns: u32, c_bs: u32,
    bias_mode: u32,  // BIAS_MODE and EPILOGUE here as well (gemm.wgsl reads them from P)
    epilogue: u32,
    alpha: f32,
    // > 0: the batch is folded into the columns, n = image * n_fold + pixel, image strides
    // b_bs (B) and c_bs (C); small images then still fill whole workgroups.
    n_fold: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> A: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> B: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
// C as quads: rows of C that are contiguous and 4-aligned take one vec4 store per four
// columns (a store, like a load, is a loop over the lanes); others store single components.
@group(0) @binding(4) var<storage, read_write> C: array<vec4<f32>>;

// Where column n's outputs start in C (image and column offset) and its column index within
// the image: resolved once per column quad (a quad never straddles two folded images, as
// n_fold is a multiple of 4), so the per-element stores do no division.
fn column_base(z: u32, n: u32) -> vec2<u32> {
    var zz = z;
    var nn = n;
    if (P.n_fold > 0u) {
        zz = n / P.n_fold;
        nn = n - zz * P.n_fold;
    }
    return vec2<u32>(P.c_off + zz * P.c_bs + nn * P.c_ns, nn);
}

// Columns n..n+3's biases (from column_base(n).y) where BIAS_MODE takes them; columns
// past N read nothing.
fn column_bias4(n: u32, y: u32) -> vec4<f32> {
    var b = vec4<f32>(0.0);
    if (BIAS_MODE == 2u) {
        for (var c = 0u; c < 4u; c++) {
            if (n + c < P.N) { b[c] = bias[y + c]; }
        }
    }
    return b;
}

// Row m, columns n..n+3 (from column_base(n)) of C: alpha * acc (+ bias) (+ C) (ReLU),
// with the row's bias and the quad's column biases already read.
// EPILOGUE bit 2 says the launcher found C's rows contiguous and 4-aligned with N a
// multiple of 4: then the quad is one vec4 store.
fn store4(m: u32, n: u32, base: vec2<u32>, acc: vec4<f32>, brow: f32, bcol: vec4<f32>) {
    if (m >= P.M || n >= P.N) { return; }
    let row = base.x + m * P.c_rs;
    var v = P.alpha * acc;
    if (BIAS_MODE == 1u) { v += vec4<f32>(brow); }
    if ((EPILOGUE & 4u) != 0u) {
        if (BIAS_MODE == 2u) { v += bcol; }
        if ((EPILOGUE & 1u) != 0u) { v += C[row / 4u]; }
        if ((EPILOGUE & 2u) != 0u) { v = max(v, vec4<f32>(0.0)); }
        C[row / 4u] = v;
        return;
    }
    for (var c = 0u; c < 4u; c++) {
        if (n + c >= P.N) { return; }
        let idx = row + c * P.c_ns;
        var e = v[c];
        if (BIAS_MODE == 2u) { e += bcol[c]; }
        if ((EPILOGUE & 1u) != 0u) { e += C[idx / 4u][idx % 4u]; }
        if ((EPILOGUE & 2u) != 0u) { e = max(e, 0.0); }
        C[idx / 4u][idx % 4u] = e;
    }
}
"#;

const SG_HEADER: &str = r#"// GENERATED by src/ops/gemm/generated/mod.rs (edit the generator, not this file).
//
// The kernels of gemm_vec4.wgsl (same contract, same entry points with a _sg suffix) with
// @TM_SG@ rows of C per workgroup, where each lane of an @SG@-lane subgroup loads the A values of
// @ROWS_PER_LANE@ of those rows and subgroupBroadcast shares them: lavapipe turns each storage
// load into a loop over the lanes even when every lane reads the same address, so the
// plain kernels spend most of their time loading A. Compiled only on adapters whose
// subgroups are exactly @SG@ lanes (src/ops/gemm/mod.rs).
"#;

const STORE1: &str = r#"
// Column n's bias where BIAS_MODE takes one (else unused), read once per column.
fn column_bias(n: u32) -> f32 {
    if (BIAS_MODE == 2u) { return bias[n]; }
    return 0.0;
}

// Row m, column n (its column_base) of C, one element: the any-layout kernel's store, with
// the row's and the column's bias already read.
fn store1(m: u32, n: u32, base: vec2<u32>, acc: f32, brow: f32, bcol: f32) {
    if (m >= P.M || n >= P.N) { return; }
    let idx = base.x + m * P.c_rs;
    var e = P.alpha * acc;
    if (BIAS_MODE == 1u) { e += brow; }
    if (BIAS_MODE == 2u) { e += bcol; }
    if ((EPILOGUE & 1u) != 0u) { e += C[idx / 4u][idx % 4u]; }
    if ((EPILOGUE & 2u) != 0u) { e = max(e, 0.0); }
    C[idx / 4u][idx % 4u] = e;
}
"#;
