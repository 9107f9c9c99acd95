// The parameter-free relative-pose module and the pose loss, per pair, forward and backward.
//
// Quaternions are w-first [w, x, y, z] and may be un-normalised (training applies the
// module to raw predictions). With v = c1 - c2 as a pure quaternion:
//   q12 = q2 * conj(q1)
//   T12 = q2 * v * conj(q2) = (w^2 - |u|^2) v + 2 (u.v) u + 2 w (u x v),   q2 = (w, u)
// which is R2 (c1 - c2) for a unit q2 (and scales with |q2|^2 otherwise).
// Loss per pair: weight * (||T_hat - T|| + beta * ||q_hat - q||), norms not squared.

override WG: u32 = 64u;

struct Params {
    n: u32,         // pairs
    beta: f32,
    weight: f32,
    eps: f32,       // a norm below eps has gradient 0 (the norm's subgradient at 0)
}

@group(0) @binding(0) var<uniform> P: Params;
// relative: c1 [n,3], q1 [n,4], c2 [n,3], q2 [n,4] -> t [n,3], q [n,4]
@group(0) @binding(1) var<storage, read> c1: array<f32>;
@group(0) @binding(2) var<storage, read> q1: array<f32>;
@group(0) @binding(3) var<storage, read> c2: array<f32>;
@group(0) @binding(4) var<storage, read> q2: array<f32>;
@group(0) @binding(5) var<storage, read_write> t_out: array<f32>;
@group(0) @binding(6) var<storage, read_write> q_out: array<f32>;
// relative backward: + dt [n,3], dq [n,4] -> dc1, dq1, dc2, dq2
@group(0) @binding(7) var<storage, read> dt: array<f32>;
@group(0) @binding(8) var<storage, read> dq: array<f32>;
@group(0) @binding(9) var<storage, read_write> dc1: array<f32>;
@group(0) @binding(10) var<storage, read_write> dq1: array<f32>;
@group(0) @binding(11) var<storage, read_write> dc2: array<f32>;
@group(0) @binding(12) var<storage, read_write> dq2: array<f32>;

fn qmul(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(
        a.x * b.x - a.y * b.y - a.z * b.z - a.w * b.w,
        a.x * b.y + a.y * b.x + a.z * b.w - a.w * b.z,
        a.x * b.z - a.y * b.w + a.z * b.x + a.w * b.y,
        a.x * b.w + a.y * b.z - a.z * b.y + a.w * b.x);
}

fn conj(a: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(a.x, -a.y, -a.z, -a.w);
}

fn c1v(i: u32) -> vec3<f32> { return vec3<f32>(c1[3u * i], c1[3u * i + 1u], c1[3u * i + 2u]); }
fn c2v(i: u32) -> vec3<f32> { return vec3<f32>(c2[3u * i], c2[3u * i + 1u], c2[3u * i + 2u]); }
fn dtv(i: u32) -> vec3<f32> { return vec3<f32>(dt[3u * i], dt[3u * i + 1u], dt[3u * i + 2u]); }
fn q1v(i: u32) -> vec4<f32> { return vec4<f32>(q1[4u * i], q1[4u * i + 1u], q1[4u * i + 2u], q1[4u * i + 3u]); }
fn q2v(i: u32) -> vec4<f32> { return vec4<f32>(q2[4u * i], q2[4u * i + 1u], q2[4u * i + 2u], q2[4u * i + 3u]); }
fn dqv(i: u32) -> vec4<f32> { return vec4<f32>(dq[4u * i], dq[4u * i + 1u], dq[4u * i + 2u], dq[4u * i + 3u]); }

@compute @workgroup_size(WG)
fn relative_forward(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let a = q1v(i);
    let b = q2v(i);
    let v = c1v(i) - c2v(i);
    let w = b.x;
    let u = b.yzw;
    let t = (w * w - dot(u, u)) * v + 2.0 * dot(u, v) * u + 2.0 * w * cross(u, v);
    let q = qmul(b, conj(a));
    for (var k = 0u; k < 3u; k++) { t_out[3u * i + k] = t[k]; }
    for (var k = 0u; k < 4u; k++) { q_out[4u * i + k] = q[k]; }
}

@compute @workgroup_size(WG)
fn relative_backward(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let a = q1v(i);
    let b = q2v(i);
    let v = c1v(i) - c2v(i);
    let g = dtv(i);
    let h = dqv(i);
    let w = b.x;
    let u = b.yzw;
    // T = M(q2) v: dv = M^T g; dq2 from T by the product rule on each term.
    let dv = (w * w - dot(u, u)) * g + 2.0 * dot(u, g) * u - 2.0 * w * cross(u, g);
    let dw_t = dot(g, 2.0 * w * v + 2.0 * cross(u, v));
    let du_t = -2.0 * dot(g, v) * u + 2.0 * dot(g, u) * v + 2.0 * dot(u, v) * g + 2.0 * w * cross(v, g);
    // q12 = q2 * conj(q1): dq2 = h * q1, d conj(q1) = conj(q2) * h.
    let dq2_q = qmul(h, a);
    let g1 = conj(qmul(conj(b), h));
    let g2 = dq2_q + vec4<f32>(dw_t, du_t);
    for (var k = 0u; k < 3u; k++) {
        dc1[3u * i + k] = dv[k];
        dc2[3u * i + k] = -dv[k];
    }
    for (var k = 0u; k < 4u; k++) {
        dq1[4u * i + k] = g1[k];
        dq2[4u * i + k] = g2[k];
    }
}

// loss: t_hat (c1 slot) [n,3], q_hat (q1 slot) [n,4], t (c2 slot), q (q2 slot) -> per-pair
// loss terms [n, 2] (translation, rotation) in t_out.
@compute @workgroup_size(WG)
fn loss_forward(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let et = length(c1v(i) - c2v(i));
    let eq = length(q1v(i) - q2v(i));
    t_out[2u * i] = P.weight * et;
    t_out[2u * i + 1u] = P.weight * P.beta * eq;
}

// The gradient of the summed loss, scaled by the upstream gradient dt[0] (a scalar):
// d t_hat -> dc1 slot, d q_hat -> dq1 slot.
@compute @workgroup_size(WG)
fn loss_backward(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let s = dt[0] * P.weight;
    let et = c1v(i) - c2v(i);
    let eq = q1v(i) - q2v(i);
    let lt = length(et);
    let lq = length(eq);
    let gt = select(vec3<f32>(0.0), s * et / lt, lt > P.eps);
    let gq = select(vec4<f32>(0.0), s * P.beta * eq / lq, lq > P.eps);
    for (var k = 0u; k < 3u; k++) { dc1[3u * i + k] = gt[k]; }
    for (var k = 0u; k < 4u; k++) { dq1[4u * i + k] = gq[k]; }
}
