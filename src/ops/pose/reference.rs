//! The relative-pose module and the pose loss in f64, written with explicit rotation of a
//! pure quaternion (q v conj(q)), independent of the kernel's expanded formula.

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn conj(a: [f64; 4]) -> [f64; 4] {
    [a[0], -a[1], -a[2], -a[3]]
}

fn q_at(v: &[f64], i: usize) -> [f64; 4] {
    [v[4 * i], v[4 * i + 1], v[4 * i + 2], v[4 * i + 3]]
}

/// (T12 [n,3], q12 [n,4]) from c1, q1, c2, q2 (un-normalised quaternions allowed).
pub fn relative_forward(c1: &[f64], q1: &[f64], c2: &[f64], q2: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = c1.len() / 3;
    let (mut t, mut q) = (Vec::with_capacity(3 * n), Vec::with_capacity(4 * n));
    for i in 0..n {
        let (a, b) = (q_at(q1, i), q_at(q2, i));
        let v = [0.0, c1[3 * i] - c2[3 * i], c1[3 * i + 1] - c2[3 * i + 1], c1[3 * i + 2] - c2[3 * i + 2]];
        let r = qmul(qmul(b, v), conj(b));
        t.extend_from_slice(&r[1..]);
        q.extend_from_slice(&qmul(b, conj(a)));
    }
    (t, q)
}

/// Per-pair loss terms [n, 2]: weight * ||t_hat - t|| and weight * beta * ||q_hat - q||.
pub fn loss_terms(t_hat: &[f64], q_hat: &[f64], t: &[f64], q: &[f64], beta: f64, weight: f64) -> Vec<f64> {
    let n = t.len() / 3;
    (0..n)
        .flat_map(|i| {
            let et: f64 = (0..3).map(|k| (t_hat[3 * i + k] - t[3 * i + k]).powi(2)).sum::<f64>().sqrt();
            let eq: f64 = (0..4).map(|k| (q_hat[4 * i + k] - q[4 * i + k]).powi(2)).sum::<f64>().sqrt();
            [weight * et, weight * beta * eq]
        })
        .collect()
}

/// The gradient of the summed loss with respect to t_hat and q_hat.
pub fn loss_backward(t_hat: &[f64], q_hat: &[f64], t: &[f64], q: &[f64], beta: f64, weight: f64) -> (Vec<f64>, Vec<f64>) {
    let n = t.len() / 3;
    let (mut gt, mut gq) = (vec![0.0; 3 * n], vec![0.0; 4 * n]);
    for i in 0..n {
        let et: f64 = (0..3).map(|k| (t_hat[3 * i + k] - t[3 * i + k]).powi(2)).sum::<f64>().sqrt();
        let eq: f64 = (0..4).map(|k| (q_hat[4 * i + k] - q[4 * i + k]).powi(2)).sum::<f64>().sqrt();
        for k in 0..3 {
            gt[3 * i + k] = if et > 0.0 { weight * (t_hat[3 * i + k] - t[3 * i + k]) / et } else { 0.0 };
        }
        for k in 0..4 {
            gq[4 * i + k] = if eq > 0.0 { weight * beta * (q_hat[4 * i + k] - q[4 * i + k]) / eq } else { 0.0 };
        }
    }
    (gt, gq)
}
