//! Gradient checks, in two steps for every op:
//! 1. the f64 reference backward against central differences of the f64 reference forward
//!    (L = <dy, f(x)>, so dL/dx is exactly what backward(dy) must return); eps 1e-5 gives
//!    truncation error around 1e-10, so the bound is 1e-6 relative;
//! 2. the GPU backward against the reference backward, with the f32 tolerances of
//!    `kernels.rs` (2e-5 where gradients are sums over many terms).

use crate::common::{assert_close, download, gpu, Rng};
use crate::kernels::{conv_cases, conv_param, lrn_cases, pool_cases, pool_nchw};
use rpnet_gpu::gpu::shared_other_profile;
use rpnet_gpu::ops::{concat, conv, elementwise, linear, lrn, pool};
use rpnet_gpu::reference::{self, dot, numeric_gradient};
use rpnet_gpu::{Gpu, Tensor};

const EPS: f64 = 1e-5;
const NUMERIC_TOL: f64 = 1e-6;

fn check_numeric(what: &str, x: &[f64], analytic: &[f64], f: impl FnMut(&[f64]) -> f64) {
    let numeric = numeric_gradient(x, EPS, f);
    assert_close(&format!("{what}: reference backward vs central differences"), analytic, &numeric, NUMERIC_TOL);
}

fn on(g: &Gpu, shape: &[usize], data: &[f64]) -> Tensor {
    Tensor::from_f64(g, shape, data).unwrap()
}

#[test]
fn conv2d_backward() {
    let mut rng = Rng::new(21);
    for s in conv_cases() {
        let xs = [s.batch, s.in_channels, s.height, s.width];
        let ws = [s.out_channels, s.in_channels, s.kernel, s.kernel];
        let x = rng.vec_f32(xs.iter().product(), 1.0);
        let w = rng.vec_f32(ws.iter().product(), 0.5);
        let b = rng.vec_f32(s.out_channels, 0.5);
        let (oh, ow) = s.out_hw();
        let dy = rng.vec_f32(s.batch * s.out_channels * oh * ow, 1.0);
        let (dx, dw, db) = reference::conv::backward(&s, &x, &w, &dy);
        check_numeric(&format!("conv dx {s:?}"), &x, &dx, |x| dot(&dy, &reference::conv::forward(&s, x, &w, Some(&b))));
        check_numeric(&format!("conv dw {s:?}"), &w, &dw, |w| dot(&dy, &reference::conv::forward(&s, &x, w, Some(&b))));
        check_numeric(&format!("conv db {s:?}"), &b, &db, |b| dot(&dy, &reference::conv::forward(&s, &x, &w, Some(b))));
        for g in [gpu(), shared_other_profile().unwrap()] {
            let (tx, tw) = (on(&g, &xs, &x), on(&g, &ws, &w));
            let tdy = on(&g, &[s.batch, s.out_channels, oh, ow], &dy);
            let p = conv_param(&s);
            let gdx = conv::backward_input(&xs, &tw, &tdy, p).unwrap();
            let (gdw, gdb) = conv::backward_params(&tx, &tw, &tdy, p).unwrap();
            let what = format!("{s:?} on {:?}", g.profile());
            assert_close(&format!("conv dx {what}"), &download(&gdx), &dx, 2e-5);
            assert_close(&format!("conv dw {what}"), &download(&gdw), &dw, 2e-5);
            assert_close(&format!("conv db {what}"), &download(&gdb), &db, 2e-5);
        }
    }
}

#[test]
fn linear_backward() {
    let mut rng = Rng::new(22);
    for &(batch, inputs, outputs) in &[(1, 1, 1), (8, 33, 17), (3, 70, 129)] {
        let x = rng.vec_f32(batch * inputs, 1.0);
        let w = rng.vec_f32(outputs * inputs, 0.5);
        let b = rng.vec_f32(outputs, 0.5);
        let dy = rng.vec_f32(batch * outputs, 1.0);
        let (dx, dw, db) = reference::linear::fc_backward(&x, &w, &dy, batch, inputs, outputs);
        let fwd = |x: &[f64], w: &[f64], b: &[f64]| dot(&dy, &reference::linear::fc_forward(x, w, b, batch, inputs, outputs));
        check_numeric("fc dx", &x, &dx, |x| fwd(x, &w, &b));
        check_numeric("fc dw", &w, &dw, |w| fwd(&x, w, &b));
        check_numeric("fc db", &b, &db, |b| fwd(&x, &w, b));
        for g in [gpu(), shared_other_profile().unwrap()] {
            let (tx, tw, tdy) = (on(&g, &[batch, inputs], &x), on(&g, &[outputs, inputs], &w), on(&g, &[batch, outputs], &dy));
            let gdx = linear::backward_input(&[batch, inputs], &tw, &tdy).unwrap();
            let (gdw, gdb) = linear::backward_params(&tx, &tw, &tdy).unwrap();
            let what = format!("{batch}x{inputs}->{outputs} on {:?}", g.profile());
            assert_close(&format!("fc dx {what}"), &download(&gdx), &dx, 2e-5);
            assert_close(&format!("fc dw {what}"), &download(&gdw), &dw, 2e-5);
            assert_close(&format!("fc db {what}"), &download(&gdb), &db, 2e-5);
        }
    }
}

#[test]
fn max_pool_backward() {
    let mut rng = Rng::new(23);
    for (s, p) in pool_cases() {
        // Distinct inputs 0.01 apart: a 1e-5 probe never changes which element is the max.
        let x = rng.distinct(s.planes * s.height * s.width, 0.01);
        let (_, arg) = reference::pool::max_forward(&s, &x);
        let (oh, ow) = s.out_hw();
        let dy = rng.vec_f32(s.planes * oh * ow, 1.0);
        let dx = reference::pool::max_backward(&s, &arg, &dy);
        check_numeric(&format!("max pool {s:?}"), &x, &dx, |x| dot(&dy, &reference::pool::max_forward(&s, x).0));
        let g = gpu();
        let xs = pool_nchw(&s, s.height, s.width);
        let (_, targ) = pool::max_forward(&on(&g, &xs, &x), p).unwrap();
        let gdx = pool::max_backward(&xs, &targ, &on(&g, &pool_nchw(&s, oh, ow), &dy), p).unwrap();
        assert_close(&format!("max pool dx {s:?}"), &download(&gdx), &dx, 1e-6);
    }
}

#[test]
fn avg_pool_backward() {
    let mut rng = Rng::new(24);
    for (s, p) in pool_cases() {
        let x = rng.vec_f32(s.planes * s.height * s.width, 1.0);
        let (oh, ow) = s.out_hw();
        let dy = rng.vec_f32(s.planes * oh * ow, 1.0);
        let dx = reference::pool::avg_backward(&s, &dy);
        check_numeric(&format!("avg pool {s:?}"), &x, &dx, |x| dot(&dy, &reference::pool::avg_forward(&s, x)));
        let xs = pool_nchw(&s, s.height, s.width);
        let gdx = pool::avg_backward(&xs, &on(&gpu(), &pool_nchw(&s, oh, ow), &dy), p).unwrap();
        assert_close(&format!("avg pool dx {s:?}"), &download(&gdx), &dx, 1e-6);
    }
}

#[test]
fn lrn_backward() {
    let mut rng = Rng::new(25);
    for (s, p) in lrn_cases() {
        let shape = [s.batch, s.channels, s.plane];
        let x = rng.vec_f32(shape.iter().product(), 2.0);
        let dy = rng.vec_f32(x.len(), 1.0);
        let dx = reference::lrn::backward(&s, &x, &dy);
        check_numeric(&format!("lrn {s:?}"), &x, &dx, |x| dot(&dy, &reference::lrn::forward(&s, x)));
        let g = gpu();
        let tx = on(&g, &shape, &x);
        let (y, scale) = lrn::forward(&tx, p).unwrap();
        let gdx = lrn::backward(&tx, &y, &scale, &on(&g, &shape, &dy), p).unwrap();
        assert_close(&format!("lrn dx {s:?}"), &download(&gdx), &dx, 1e-5);
    }
}

#[test]
fn relu_and_dropout_backward() {
    let mut rng = Rng::new(26);
    // Keep inputs away from ReLU's kink so the central difference does not straddle it.
    let x: Vec<f64> = rng.vec_f32(500, 1.0).into_iter().map(|v| if v.abs() < 1e-3 { 0.5 } else { v }).collect();
    let dy = rng.vec_f32(500, 1.0);
    let dx = reference::elementwise::relu_backward(&x, &dy);
    check_numeric("relu", &x, &dx, |x| dot(&dy, &reference::elementwise::relu_forward(x)));
    let g = gpu();
    let (tx, tdy) = (on(&g, &[500], &x), on(&g, &[500], &dy));
    assert_close("relu dx", &download(&elementwise::relu_backward(&tx, &tdy).unwrap()), &dx, 1e-6);

    let (p, seed) = (0.3, 5);
    let dx = reference::elementwise::dropout(&dy, p, seed);
    check_numeric("dropout", &x, &dx, |x| dot(&dy, &reference::elementwise::dropout(x, p, seed)));
    assert_close("dropout dx", &download(&elementwise::dropout(&tdy, p as f32, seed).unwrap()), &dx, 1e-6);
}

#[test]
fn concat_backward() {
    let mut rng = Rng::new(27);
    // Planes of 3 pixels take the scalar copy, of 4 the quad copy.
    for plane in [3, 4] {
        let (batch, channels) = (2, [3usize, 2]);
        let a = rng.vec_f32(batch * channels[0] * plane, 1.0);
        let b = rng.vec_f32(batch * channels[1] * plane, 1.0);
        let dy = rng.vec_f32(batch * 5 * plane, 1.0);
        let split = reference::elementwise::split_channels(&dy, &channels, batch, plane);
        let cat = |a: &[f64], b: &[f64]| reference::elementwise::concat_channels(&[(a, channels[0]), (b, channels[1])], batch, plane);
        check_numeric("concat da", &a, &split[0], |a| dot(&dy, &cat(a, &b)));
        check_numeric("concat db", &b, &split[1], |b| dot(&dy, &cat(&a, b)));
        let parts = concat::split_channels(&on(&gpu(), &[batch, 5, plane], &dy), &channels).unwrap();
        assert_close("split da", &download(&parts[0]), &split[0], 0.0);
        assert_close("split db", &download(&parts[1]), &split[1], 0.0);
    }
}
