// General matrix multiply, strided and batched, with a reduction over a second batch index:
//
//   C[z][m][n] = alpha * sum_r sum_k A[z,r][m][k] * B[z,r][k][n]  (+ bias) (+ C[z][m][n] if accumulate) (ReLU if relu)
//
// Every operand is addressed through (offset, strides), so transposes, the per-image GEMMs
// of a convolution (batch z) and the weight gradient summed over images (reduction r) are
// all this one kernel. Two schedules:
//   gemm_registers: for CPU Vulkan (lavapipe). 8x8 invocations, each owning an 8x8 block of C
//     in registers, no shared memory and no barriers (barriers are coroutine switches there).
//   gemm_tiled: for real GPUs. 16x16 invocations share 64x64 output tiles through
//     workgroup memory, 4x4 outputs each, K in steps of 16.
// Out-of-range rows and columns load from a clamped index (always valid memory) and are
// simply not stored, which keeps the inner loop free of branches.

struct Params {
    M: u32, N: u32, K: u32, R: u32,
    a_off: u32, a_rs: u32, a_ks: u32, a_bs: u32, a_rbs: u32,
    b_off: u32, b_ks: u32, b_ns: u32, b_bs: u32, b_rbs: u32,
    c_off: u32, c_rs: u32, c_ns: u32, c_bs: u32,
    bias_mode: u32,   // 0 none, 1 bias[m], 2 bias[n]
    epilogue: u32,    // bit 0: add to the existing C; bit 1: ReLU of the result (fused activation)
    alpha: f32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> A: array<f32>;
@group(0) @binding(2) var<storage, read> B: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> C: array<f32>;

fn store(z: u32, m: u32, n: u32, acc: f32) {
    if (m >= P.M || n >= P.N) { return; }
    let idx = P.c_off + z * P.c_bs + m * P.c_rs + n * P.c_ns;
    var v = P.alpha * acc;
    if (P.bias_mode == 1u) { v += bias[m]; }
    if (P.bias_mode == 2u) { v += bias[n]; }
    if ((P.epilogue & 1u) != 0u) { v += C[idx]; }
    if ((P.epilogue & 2u) != 0u) { v = max(v, 0.0); }
    C[idx] = v;
}

// Rows m0..m0+7 of this invocation; columns nb + 8*j (j = 0..7), so that the 8 lanes of a
// row read neighbouring columns of B and share the same element of A.
@compute @workgroup_size(8, 8, 1)
fn gemm_registers(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let z = wid.z;
    let m0 = (wid.y * 8u + lid.y) * 8u;
    let nb = wid.x * 64u + lid.x;
    if (m0 >= P.M || nb >= P.N) { return; }
    let mlast = P.M - 1u;
    let nlast = P.N - 1u;
    let ar0 = min(m0 + 0u, mlast) * P.a_rs;
    let ar1 = min(m0 + 1u, mlast) * P.a_rs;
    let ar2 = min(m0 + 2u, mlast) * P.a_rs;
    let ar3 = min(m0 + 3u, mlast) * P.a_rs;
    let ar4 = min(m0 + 4u, mlast) * P.a_rs;
    let ar5 = min(m0 + 5u, mlast) * P.a_rs;
    let ar6 = min(m0 + 6u, mlast) * P.a_rs;
    let ar7 = min(m0 + 7u, mlast) * P.a_rs;
    let bc0 = min(nb + 0u, nlast) * P.b_ns;
    let bc1 = min(nb + 8u, nlast) * P.b_ns;
    let bc2 = min(nb + 16u, nlast) * P.b_ns;
    let bc3 = min(nb + 24u, nlast) * P.b_ns;
    let bc4 = min(nb + 32u, nlast) * P.b_ns;
    let bc5 = min(nb + 40u, nlast) * P.b_ns;
    let bc6 = min(nb + 48u, nlast) * P.b_ns;
    let bc7 = min(nb + 56u, nlast) * P.b_ns;
    var c0a = vec4<f32>(0.0); var c0b = vec4<f32>(0.0);
    var c1a = vec4<f32>(0.0); var c1b = vec4<f32>(0.0);
    var c2a = vec4<f32>(0.0); var c2b = vec4<f32>(0.0);
    var c3a = vec4<f32>(0.0); var c3b = vec4<f32>(0.0);
    var c4a = vec4<f32>(0.0); var c4b = vec4<f32>(0.0);
    var c5a = vec4<f32>(0.0); var c5b = vec4<f32>(0.0);
    var c6a = vec4<f32>(0.0); var c6b = vec4<f32>(0.0);
    var c7a = vec4<f32>(0.0); var c7b = vec4<f32>(0.0);
    for (var r = 0u; r < P.R; r++) {
        let abase = P.a_off + z * P.a_bs + r * P.a_rbs;
        let bbase = P.b_off + z * P.b_bs + r * P.b_rbs;
        var ka = abase;
        var kb = bbase;
        for (var k = 0u; k < P.K; k++) {
            let ba = vec4<f32>(B[kb + bc0], B[kb + bc1], B[kb + bc2], B[kb + bc3]);
            let bb = vec4<f32>(B[kb + bc4], B[kb + bc5], B[kb + bc6], B[kb + bc7]);
            let a0 = A[ka + ar0]; c0a += a0 * ba; c0b += a0 * bb;
            let a1 = A[ka + ar1]; c1a += a1 * ba; c1b += a1 * bb;
            let a2 = A[ka + ar2]; c2a += a2 * ba; c2b += a2 * bb;
            let a3 = A[ka + ar3]; c3a += a3 * ba; c3b += a3 * bb;
            let a4 = A[ka + ar4]; c4a += a4 * ba; c4b += a4 * bb;
            let a5 = A[ka + ar5]; c5a += a5 * ba; c5b += a5 * bb;
            let a6 = A[ka + ar6]; c6a += a6 * ba; c6b += a6 * bb;
            let a7 = A[ka + ar7]; c7a += a7 * ba; c7b += a7 * bb;
            ka += P.a_ks;
            kb += P.b_ks;
        }
    }
    store(z, m0 + 0u, nb + 0u, c0a.x);
    store(z, m0 + 0u, nb + 8u, c0a.y);
    store(z, m0 + 0u, nb + 16u, c0a.z);
    store(z, m0 + 0u, nb + 24u, c0a.w);
    store(z, m0 + 0u, nb + 32u, c0b.x);
    store(z, m0 + 0u, nb + 40u, c0b.y);
    store(z, m0 + 0u, nb + 48u, c0b.z);
    store(z, m0 + 0u, nb + 56u, c0b.w);
    store(z, m0 + 1u, nb + 0u, c1a.x);
    store(z, m0 + 1u, nb + 8u, c1a.y);
    store(z, m0 + 1u, nb + 16u, c1a.z);
    store(z, m0 + 1u, nb + 24u, c1a.w);
    store(z, m0 + 1u, nb + 32u, c1b.x);
    store(z, m0 + 1u, nb + 40u, c1b.y);
    store(z, m0 + 1u, nb + 48u, c1b.z);
    store(z, m0 + 1u, nb + 56u, c1b.w);
    store(z, m0 + 2u, nb + 0u, c2a.x);
    store(z, m0 + 2u, nb + 8u, c2a.y);
    store(z, m0 + 2u, nb + 16u, c2a.z);
    store(z, m0 + 2u, nb + 24u, c2a.w);
    store(z, m0 + 2u, nb + 32u, c2b.x);
    store(z, m0 + 2u, nb + 40u, c2b.y);
    store(z, m0 + 2u, nb + 48u, c2b.z);
    store(z, m0 + 2u, nb + 56u, c2b.w);
    store(z, m0 + 3u, nb + 0u, c3a.x);
    store(z, m0 + 3u, nb + 8u, c3a.y);
    store(z, m0 + 3u, nb + 16u, c3a.z);
    store(z, m0 + 3u, nb + 24u, c3a.w);
    store(z, m0 + 3u, nb + 32u, c3b.x);
    store(z, m0 + 3u, nb + 40u, c3b.y);
    store(z, m0 + 3u, nb + 48u, c3b.z);
    store(z, m0 + 3u, nb + 56u, c3b.w);
    store(z, m0 + 4u, nb + 0u, c4a.x);
    store(z, m0 + 4u, nb + 8u, c4a.y);
    store(z, m0 + 4u, nb + 16u, c4a.z);
    store(z, m0 + 4u, nb + 24u, c4a.w);
    store(z, m0 + 4u, nb + 32u, c4b.x);
    store(z, m0 + 4u, nb + 40u, c4b.y);
    store(z, m0 + 4u, nb + 48u, c4b.z);
    store(z, m0 + 4u, nb + 56u, c4b.w);
    store(z, m0 + 5u, nb + 0u, c5a.x);
    store(z, m0 + 5u, nb + 8u, c5a.y);
    store(z, m0 + 5u, nb + 16u, c5a.z);
    store(z, m0 + 5u, nb + 24u, c5a.w);
    store(z, m0 + 5u, nb + 32u, c5b.x);
    store(z, m0 + 5u, nb + 40u, c5b.y);
    store(z, m0 + 5u, nb + 48u, c5b.z);
    store(z, m0 + 5u, nb + 56u, c5b.w);
    store(z, m0 + 6u, nb + 0u, c6a.x);
    store(z, m0 + 6u, nb + 8u, c6a.y);
    store(z, m0 + 6u, nb + 16u, c6a.z);
    store(z, m0 + 6u, nb + 24u, c6a.w);
    store(z, m0 + 6u, nb + 32u, c6b.x);
    store(z, m0 + 6u, nb + 40u, c6b.y);
    store(z, m0 + 6u, nb + 48u, c6b.z);
    store(z, m0 + 6u, nb + 56u, c6b.w);
    store(z, m0 + 7u, nb + 0u, c7a.x);
    store(z, m0 + 7u, nb + 8u, c7a.y);
    store(z, m0 + 7u, nb + 16u, c7a.z);
    store(z, m0 + 7u, nb + 24u, c7a.w);
    store(z, m0 + 7u, nb + 32u, c7b.x);
    store(z, m0 + 7u, nb + 40u, c7b.y);
    store(z, m0 + 7u, nb + 48u, c7b.z);
    store(z, m0 + 7u, nb + 56u, c7b.w);
}

const TILE: u32 = 64u;
const KT: u32 = 16u;
var<workgroup> As: array<f32, 1024>; // [KT][TILE]: As[k * TILE + m]
var<workgroup> Bs: array<f32, 1024>; // [KT][TILE]: Bs[k * TILE + n]

@compute @workgroup_size(16, 16, 1)
fn gemm_tiled(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>,
              @builtin(local_invocation_index) li: u32) {
    let z = wid.z;
    let tm = wid.y * TILE;
    let tn = wid.x * TILE;
    let mlast = P.M - 1u;
    let nlast = P.N - 1u;
    var acc: array<f32, 16>;
    for (var i = 0u; i < 16u; i++) { acc[i] = 0.0; }
    for (var r = 0u; r < P.R; r++) {
        let abase = P.a_off + z * P.a_bs + r * P.a_rbs;
        let bbase = P.b_off + z * P.b_bs + r * P.b_rbs;
        for (var k0 = 0u; k0 < P.K; k0 += KT) {
            // 256 invocations load 1024 elements of each tile, 4 each.
            for (var e = 0u; e < 4u; e++) {
                let flat = li + e * 256u;
                let kk = flat / TILE;
                let mm = flat % TILE;
                let kidx = k0 + kk;
                let in_k = kidx < P.K;
                let kc = min(kidx, P.K - 1u);
                let av = A[abase + min(tm + mm, mlast) * P.a_rs + kc * P.a_ks];
                let bv = B[bbase + kc * P.b_ks + min(tn + mm, nlast) * P.b_ns];
                As[flat] = select(0.0, av, in_k);
                Bs[flat] = select(0.0, bv, in_k);
            }
            workgroupBarrier();
            for (var kk = 0u; kk < KT; kk++) {
                var a: array<f32, 4>;
                var b: array<f32, 4>;
                for (var i = 0u; i < 4u; i++) {
                    a[i] = As[kk * TILE + lid.y + 16u * i];
                    b[i] = Bs[kk * TILE + lid.x + 16u * i];
                }
                for (var i = 0u; i < 4u; i++) {
                    for (var j = 0u; j < 4u; j++) {
                        acc[i * 4u + j] += a[i] * b[j];
                    }
                }
            }
            workgroupBarrier();
        }
    }
    for (var i = 0u; i < 4u; i++) {
        for (var j = 0u; j < 4u; j++) {
            store(z, tm + lid.y + 16u * i, tn + lid.x + 16u * j, acc[i * 4u + j]);
        }
    }
}
