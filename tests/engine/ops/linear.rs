//! The fully connected layer against the f64 reference on both schedules, forward (with and
//! without the fused ReLU) and backward.

use crate::common::{assert_close, both_devices, check_numeric, dot, download, upload_on, Rng};
use rpnet_gpu::ops::elementwise::reference::relu_forward;
use rpnet_gpu::ops::linear::{self, cases, reference};

#[test]
fn linear_forward_matches_reference() {
    let mut rng = Rng::new(4);
    for (batch, inputs, outputs) in cases::CHECKS {
        let x = rng.vec_f32(batch * inputs, 1.0);
        let w = rng.vec_f32(outputs * inputs, 0.5);
        let b = rng.vec_f32(outputs, 0.5);
        let want = reference::fc_forward(&x, &w, &b, batch, inputs, outputs);
        let want_relu = relu_forward(&want);
        for g in both_devices() {
            let (tx, tw, tb) = (upload_on(&g, &[batch, inputs], &x), upload_on(&g, &[outputs, inputs], &w), upload_on(&g, &[outputs], &b));
            let y = linear::forward(&tx, &tw, Some(&tb)).unwrap();
            assert_close(&format!("linear {batch}x{inputs}->{outputs}"), &download(&y), &want, 2e-5);
            let y = linear::forward_relu(&tx, &tw, Some(&tb)).unwrap();
            assert_close(&format!("linear + relu {batch}x{inputs}->{outputs}"), &download(&y), &want_relu, 2e-5);
        }
    }
}

#[test]
fn linear_backward() {
    let mut rng = Rng::new(22);
    for (batch, inputs, outputs) in cases::CHECKS {
        let x = rng.vec_f32(batch * inputs, 1.0);
        let w = rng.vec_f32(outputs * inputs, 0.5);
        let b = rng.vec_f32(outputs, 0.5);
        let dy = rng.vec_f32(batch * outputs, 1.0);
        let (dx, dw, db) = reference::fc_backward(&x, &w, &dy, batch, inputs, outputs);
        let fwd = |x: &[f64], w: &[f64], b: &[f64]| dot(&dy, &reference::fc_forward(x, w, b, batch, inputs, outputs));
        check_numeric("fc dx", &x, &dx, |x| fwd(x, &w, &b));
        check_numeric("fc dw", &w, &dw, |w| fwd(&x, w, &b));
        check_numeric("fc db", &b, &db, |b| fwd(&x, &w, b));
        for g in both_devices() {
            let (tx, tw, tdy) = (upload_on(&g, &[batch, inputs], &x), upload_on(&g, &[outputs, inputs], &w), upload_on(&g, &[batch, outputs], &dy));
            let gdx = linear::backward_input(&[batch, inputs], &tw, &tdy).unwrap();
            let (gdw, gdb) = linear::backward_params(&tx, &tw, &tdy).unwrap();
            let what = format!("{batch}x{inputs}->{outputs} on {:?}", g.profile());
            assert_close(&format!("fc dx {what}"), &download(&gdx), &dx, 2e-5);
            assert_close(&format!("fc dw {what}"), &download(&gdw), &dw, 2e-5);
            assert_close(&format!("fc db {what}"), &download(&gdb), &db, 2e-5);
        }
    }
}
