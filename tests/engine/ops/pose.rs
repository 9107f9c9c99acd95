//! The relative-pose module and the pose loss: GPU against the f64 reference, and every
//! backward against central differences.

use crate::common::{assert_close, dot, download, numeric_gradient, upload, Rng};
use rpnet_gpu::ops::pose::{self, reference};
use rpnet_gpu::Tape;

fn inputs(n: usize, seed: u64) -> [Vec<f64>; 4] {
    let mut rng = Rng::new(seed);
    // Un-normalised quaternions on purpose: training applies the module to raw outputs.
    [rng.vec_f32(3 * n, 10.0), rng.vec_f32(4 * n, 1.0), rng.vec_f32(3 * n, 10.0), rng.vec_f32(4 * n, 1.0)]
}

#[test]
fn relative_pose_forward_matches_reference_and_geometry() {
    let n = 37;
    let [c1, q1, c2, q2] = inputs(n, 41);
    let (want_t, want_q) = reference::relative_forward(&c1, &q1, &c2, &q2);
    let (t, q) = pose::relative_forward(&upload(&[n, 3], &c1), &upload(&[n, 4], &q1), &upload(&[n, 3], &c2), &upload(&[n, 4], &q2)).unwrap();
    assert_close("T12", &download(&t), &want_t, 1e-5);
    assert_close("q12", &download(&q), &want_q, 1e-5);
    // With unit quaternions the reference agrees with geometry.rs (R2 (c1 - c2), q2 conj(q1)).
    let unit = |v: &[f64]| -> Vec<f64> {
        v.chunks(4).flat_map(|c| {
            let l = c.iter().map(|x| x * x).sum::<f64>().sqrt();
            c.iter().map(move |x| x / l).collect::<Vec<_>>()
        }).collect()
    };
    let (u1, u2) = (unit(&q1), unit(&q2));
    let (rt, rq) = reference::relative_forward(&c1, &u1, &c2, &u2);
    for i in 0..n {
        let pose = |c: &[f64], q: &[f64]| {
            rpnet_gpu::geometry::Pose::new(glam::DVec3::new(c[3 * i], c[3 * i + 1], c[3 * i + 2]), rpnet_gpu::geometry::quat_wxyz(q[4 * i], q[4 * i + 1], q[4 * i + 2], q[4 * i + 3]))
        };
        let (gt, gq) = rpnet_gpu::geometry::relative_pose(&pose(&c1, &u1), &pose(&c2, &u2));
        assert!((gt - glam::DVec3::new(rt[3 * i], rt[3 * i + 1], rt[3 * i + 2])).length() < 1e-9);
        let gq = rpnet_gpu::geometry::wxyz(gq);
        assert!((0..4).all(|k| (gq[k] - rq[4 * i + k]).abs() < 1e-12));
    }
}

#[test]
fn relative_pose_backward_matches_central_differences() {
    let n = 9;
    let [c1, q1, c2, q2] = inputs(n, 42);
    let mut rng = Rng::new(43);
    let (gt, gq) = (rng.vec_f32(3 * n, 1.0), rng.vec_f32(4 * n, 1.0));
    let loss = |c1: &[f64], q1: &[f64], c2: &[f64], q2: &[f64]| {
        let (t, q) = reference::relative_forward(c1, q1, c2, q2);
        dot(&gt, &t) + dot(&gq, &q)
    };
    let numeric = [
        numeric_gradient(&c1, 1e-5, |v| loss(v, &q1, &c2, &q2)),
        numeric_gradient(&q1, 1e-5, |v| loss(&c1, v, &c2, &q2)),
        numeric_gradient(&c2, 1e-5, |v| loss(&c1, &q1, v, &q2)),
        numeric_gradient(&q2, 1e-5, |v| loss(&c1, &q1, &c2, v)),
    ];
    let got = pose::relative_backward(
        &upload(&[n, 3], &c1),
        &upload(&[n, 4], &q1),
        &upload(&[n, 3], &c2),
        &upload(&[n, 4], &q2),
        &upload(&[n, 3], &gt),
        &upload(&[n, 4], &gq),
    )
    .unwrap();
    for (name, (g, want)) in ["dc1", "dq1", "dc2", "dq2"].iter().zip(got.iter().zip(&numeric)) {
        assert_close(&format!("relative pose {name}"), &download(g), want, 1e-5);
    }
}

#[test]
fn pose_loss_matches_reference_and_its_gradient() {
    let n = 11;
    let mut rng = Rng::new(44);
    let (th, qh, t, q) = (rng.vec_f32(3 * n, 5.0), rng.vec_f32(4 * n, 1.0), rng.vec_f32(3 * n, 5.0), rng.vec_f32(4 * n, 1.0));
    let (beta, weight) = (7.5, 0.3);
    let terms = reference::loss_terms(&th, &qh, &t, &q, beta, weight);
    let total: f64 = terms.iter().sum();
    let (gt, gq) = (upload(&[n, 3], &th), upload(&[n, 4], &qh));
    let (tt, tq) = (upload(&[n, 3], &t), upload(&[n, 4], &q));
    let (loss, sums) = pose::loss(&gt, &gq, &tt, &tq, beta as f32, weight as f32).unwrap();
    assert_close("pose loss", &download(&loss), &[total], 1e-5);
    let want_sums = [terms.iter().step_by(2).sum::<f64>(), terms.iter().skip(1).step_by(2).sum::<f64>()];
    assert_close("loss terms", &download(&sums), &want_sums, 1e-5);

    let (rdt, rdq) = reference::loss_backward(&th, &qh, &t, &q, beta, weight);
    let sum_terms = |th: &[f64], qh: &[f64]| reference::loss_terms(th, qh, &t, &q, beta, weight).iter().sum::<f64>();
    assert_close("reference d t_hat vs central differences", &rdt, &numeric_gradient(&th, 1e-6, |v| sum_terms(v, &qh)), 1e-6);
    assert_close("reference d q_hat vs central differences", &rdq, &numeric_gradient(&qh, 1e-6, |v| sum_terms(&th, v)), 1e-6);
    let g = upload(&[1], &[2.0]);
    let (dt, dq) = pose::loss_backward(&gt, &gq, &tt, &tq, beta as f32, weight as f32, &g).unwrap();
    let twice = |v: &[f64]| v.iter().map(|x| 2.0 * x).collect::<Vec<_>>();
    assert_close("d t_hat", &download(&dt), &twice(&rdt), 1e-5);
    assert_close("d q_hat", &download(&dq), &twice(&rdq), 1e-5);
}

#[test]
fn the_tape_runs_module_and_loss_end_to_end() {
    // Loss of the relative pose against a target, gradient w.r.t. the four inputs, against
    // central differences of the same composition in f64.
    let n = 5;
    let [c1, q1, c2, q2] = inputs(n, 45);
    let mut rng = Rng::new(46);
    let (tt, tq) = (rng.vec_f32(3 * n, 10.0), rng.vec_f32(4 * n, 1.0));
    let mut tape = Tape::new();
    let vars = [tape.param(upload(&[n, 3], &c1)), tape.param(upload(&[n, 4], &q1)), tape.param(upload(&[n, 3], &c2)), tape.param(upload(&[n, 4], &q2))];
    let (t, q) = tape.relative_pose(&vars[0], &vars[1], &vars[2], &vars[3]).unwrap();
    let (loss, _) = tape.pose_loss(&t, &q, &upload(&[n, 3], &tt), &upload(&[n, 4], &tq), 4.0, 1.0).unwrap();
    let grads = tape.backward(&loss).unwrap();
    let f = |c1: &[f64], q1: &[f64], c2: &[f64], q2: &[f64]| {
        let (t, q) = reference::relative_forward(c1, q1, c2, q2);
        reference::loss_terms(&t, &q, &tt, &tq, 4.0, 1.0).iter().sum::<f64>()
    };
    let numeric = [
        numeric_gradient(&c1, 1e-6, |v| f(v, &q1, &c2, &q2)),
        numeric_gradient(&q1, 1e-6, |v| f(&c1, v, &c2, &q2)),
        numeric_gradient(&c2, 1e-6, |v| f(&c1, &q1, v, &q2)),
        numeric_gradient(&q2, 1e-6, |v| f(&c1, &q1, &c2, v)),
    ];
    for (i, want) in numeric.iter().enumerate() {
        assert_close(&format!("dL/d input {i}"), &download(grads.of(&vars[i]).unwrap()), want, 1e-4);
    }
}
