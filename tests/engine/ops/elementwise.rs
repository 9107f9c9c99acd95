//! ReLU, dropout and the arithmetic kernels against the f64 reference on both schedules.

use crate::common::{assert_close, both_devices, check_numeric, dot, download, gpu, upload, upload_on, Rng};
use rpnet_gpu::ops::elementwise::{self, cases, reference};

#[test]
fn elementwise_ops_match_reference() {
    let mut rng = Rng::new(8);
    for n in cases::CHECK_LENGTHS {
        let x = rng.vec_f32(n, 1.0);
        let y = rng.vec_f32(n, 1.0);
        for g in both_devices() {
            let label = |op: &str| format!("{op} n={n} {:?}", g.profile());
            let (tx, ty) = (upload_on(&g, &[n], &x), upload_on(&g, &[n], &y));
            assert_close(&label("relu"), &download(&elementwise::relu(&tx).unwrap()), &reference::relu_forward(&x), 1e-6);
            assert_close(&label("relu dx"), &download(&elementwise::relu_backward(&tx, &ty).unwrap()), &reference::relu_backward(&x, &y), 0.0);
            let want: Vec<f64> = x.iter().zip(&y).map(|(a, b)| 2.0 * a - 0.5 * b).collect();
            assert_close(&label("axpby"), &download(&elementwise::axpby(2.0, &tx, -0.5, &ty).unwrap()), &want, 1e-6);
            let want: Vec<f64> = x.iter().zip(&y).map(|(a, b)| a * b).collect();
            assert_close(&label("mul"), &download(&elementwise::mul(&tx, &ty).unwrap()), &want, 1e-6);
            let want: Vec<f64> = x.iter().map(|a| -3.0 * a).collect();
            assert_close(&label("scale"), &download(&elementwise::scale(&tx, -3.0).unwrap()), &want, 1e-6);
            assert_close(&label("fill"), &download(&elementwise::full(&g, &[n], 2.5).unwrap()), &vec![2.5; n], 0.0);
        }
    }
}

#[test]
fn dropout_mask_is_seeded_and_matches_reference() {
    let mut rng = Rng::new(9);
    let n = 20000;
    let x = rng.vec_f32(n, 1.0);
    let tx = upload(&[n], &x);
    for (p, seed) in [(0.5, 1u32), (0.4, 77), (0.0, 3)] {
        let got = download(&elementwise::dropout(&tx, p as f32, seed).unwrap());
        assert_close(&format!("dropout p={p}"), &got, &reference::dropout(&x, p, seed), 1e-6);
        let dropped = got.iter().filter(|v| **v == 0.0).count() as f64 / n as f64;
        assert!((dropped - p).abs() < 0.02, "p={p}: dropped {dropped}");
    }
    let a = download(&elementwise::dropout(&tx, 0.5, 1).unwrap());
    let b = download(&elementwise::dropout(&tx, 0.5, 2).unwrap());
    assert_ne!(a, b, "another seed gives another mask");
}

#[test]
fn relu_and_dropout_backward() {
    let mut rng = Rng::new(26);
    // Keep inputs away from ReLU's kink so the central difference does not straddle it.
    let x: Vec<f64> = rng.vec_f32(500, 1.0).into_iter().map(|v| if v.abs() < 1e-3 { 0.5 } else { v }).collect();
    let dy = rng.vec_f32(500, 1.0);
    let dx = reference::relu_backward(&x, &dy);
    check_numeric("relu", &x, &dx, |x| dot(&dy, &reference::relu_forward(x)));
    let g = gpu();
    let (tx, tdy) = (upload_on(&g, &[500], &x), upload_on(&g, &[500], &dy));
    assert_close("relu dx", &download(&elementwise::relu_backward(&tx, &tdy).unwrap()), &dx, 1e-6);

    let (p, seed) = (0.3, 5);
    let dx = reference::dropout(&dy, p, seed);
    check_numeric("dropout", &x, &dx, |x| dot(&dy, &reference::dropout(x, p, seed)));
    assert_close("dropout dx", &download(&elementwise::dropout(&tdy, p as f32, seed).unwrap()), &dx, 1e-6);
}
