//! The tape on a small Siamese graph: one convolution's weights serve two branches, and the
//! gradient of the whole graph is checked against central differences of the same graph
//! computed by the f64 reference.

use crate::common::{assert_close, dot, download, gpu, numeric_gradient, upload, Rng};
use rpnet_gpu::ops::conv::Conv2d;
use rpnet_gpu::ops::lrn::Lrn;
use rpnet_gpu::ops::pool::Pool2d;
use rpnet_gpu::ops::conv::reference::ConvShape;
use rpnet_gpu::ops::lrn::reference::LrnShape;
use rpnet_gpu::ops::pool::reference::PoolShape;
use rpnet_gpu::ops::concat::reference::concat_channels;
use rpnet_gpu::ops::elementwise::reference as ew;
use rpnet_gpu::{Error, Tape};

const B: usize = 2;
const C: usize = 3;
const HW: usize = 8;
const O: usize = 4;
const OUT: usize = 5;
const DROP: (f64, u32) = (0.25, 9);

struct Inputs {
    a: Vec<f64>,
    b: Vec<f64>,
    w1: Vec<f64>,
    b1: Vec<f64>,
    w2: Vec<f64>,
    b2: Vec<f64>,
    proj: Vec<f64>,
}

fn conv_shape() -> ConvShape {
    ConvShape { batch: B, in_channels: C, height: HW, width: HW, out_channels: O, kernel: 3, stride: 1, pad: 1 }
}

fn pool_shape() -> PoolShape {
    PoolShape { planes: B * O, height: HW, width: HW, kernel: 3, stride: 2, pad: 0, ceil_mode: true }
}

/// The graph in f64: per branch relu(conv(x; w1, b1)) -> max pool 3x3/2; concat the branches
/// on channels -> dropout -> LRN -> global average pool -> FC (w2, b2); loss = <proj, y>.
fn reference_loss(i: &Inputs, w1: &[f64], b1: &[f64], w2: &[f64], b2: &[f64]) -> f64 {
    let branch = |x: &[f64]| {
        let y = ew::relu_forward(&rpnet_gpu::ops::conv::reference::forward(&conv_shape(), x, w1, Some(b1)));
        rpnet_gpu::ops::pool::reference::max_forward(&pool_shape(), &y).0
    };
    let (pa, pb) = (branch(&i.a), branch(&i.b));
    let plane = 4 * 4; // 8 -> 4 with 3x3/2 ceil
    let cat = concat_channels(&[(&pa, O), (&pb, O)], B, plane);
    let dropped = ew::dropout(&cat, DROP.0, DROP.1);
    let lrn = LrnShape { batch: B, channels: 2 * O, plane, size: 5, alpha: 0.5, beta: 0.75, k: 1.0 };
    let normed = rpnet_gpu::ops::lrn::reference::forward(&lrn, &dropped);
    let gap = PoolShape { planes: B * 2 * O, height: 4, width: 4, kernel: 4, stride: 1, pad: 0, ceil_mode: true };
    let pooled = rpnet_gpu::ops::pool::reference::avg_forward(&gap, &normed);
    let y = rpnet_gpu::ops::linear::reference::fc_forward(&pooled, w2, b2, B, 2 * O, OUT);
    dot(&i.proj, &y)
}

fn inputs() -> Inputs {
    let mut rng = Rng::new(31);
    Inputs {
        a: rng.vec_f32(B * C * HW * HW, 1.0),
        b: rng.vec_f32(B * C * HW * HW, 1.0),
        w1: rng.vec_f32(O * C * 9, 0.4),
        b1: rng.vec_f32(O, 0.2),
        w2: rng.vec_f32(OUT * 2 * O, 0.5),
        b2: rng.vec_f32(OUT, 0.5),
        proj: rng.vec_f32(B * OUT, 1.0),
    }
}

#[test]
fn shared_weights_get_the_gradient_of_the_whole_graph() {
    let i = inputs();
    let mut tape = Tape::new();
    let a = tape.constant(upload(&[B, C, HW, HW], &i.a));
    let b = tape.constant(upload(&[B, C, HW, HW], &i.b));
    let w1 = tape.param(upload(&[O, C, 3, 3], &i.w1));
    let b1 = tape.param(upload(&[O], &i.b1));
    let w2 = tape.param(upload(&[OUT, 2 * O], &i.w2));
    let b2 = tape.param(upload(&[OUT], &i.b2));
    let proj = tape.constant(upload(&[B, OUT], &i.proj));
    let conv = Conv2d { stride: 1, pad: 1 };
    // Branch a runs the ReLU fused into the convolution, branch b as its own op: the same
    // function, so both backward paths meet the one numeric gradient.
    let branch = |tape: &mut Tape, x, fused: bool| -> rpnet_gpu::Result<_> {
        let y = if fused {
            tape.conv2d_relu(x, &w1, Some(&b1), conv)?
        } else {
            let y = tape.conv2d(x, &w1, Some(&b1), conv)?;
            tape.relu(&y)?
        };
        tape.max_pool(&y, Pool2d::new(3, 2, 0))
    };
    let pa = branch(&mut tape, &a, true).unwrap();
    let pb = branch(&mut tape, &b, false).unwrap();
    let cat = tape.concat_channels(&[&pa, &pb]).unwrap();
    let dropped = tape.dropout(&cat, DROP.0 as f32, DROP.1).unwrap();
    let normed = tape.lrn(&dropped, Lrn { size: 5, alpha: 0.5, beta: 0.75, k: 1.0 }).unwrap();
    let pooled = tape.avg_pool(&normed, Pool2d::new(4, 1, 0)).unwrap();
    let y = tape.linear(&pooled, &w2, Some(&b2)).unwrap();
    let weighted = tape.mul(&y, &proj).unwrap();
    let loss = tape.sum(&weighted).unwrap();

    let want_loss = reference_loss(&i, &i.w1, &i.b1, &i.w2, &i.b2);
    assert_close("loss", &[loss.value().scalar().unwrap() as f64], &[want_loss], 1e-5);

    let grads = tape.backward(&loss).unwrap();
    assert!(grads.get(&a).is_none(), "constants get no gradient");
    // f32 forward and backward against f64 central differences: 1e-4 relative.
    let eps = 1e-5;
    let nw1 = numeric_gradient(&i.w1, eps, |w| reference_loss(&i, w, &i.b1, &i.w2, &i.b2));
    assert_close("dL/dw1 (shared by both branches)", &download(grads.of(&w1).unwrap()), &nw1, 1e-4);
    let nb1 = numeric_gradient(&i.b1, eps, |b| reference_loss(&i, &i.w1, b, &i.w2, &i.b2));
    assert_close("dL/db1", &download(grads.of(&b1).unwrap()), &nb1, 1e-4);
    let nw2 = numeric_gradient(&i.w2, eps, |w| reference_loss(&i, &i.w1, &i.b1, w, &i.b2));
    assert_close("dL/dw2", &download(grads.of(&w2).unwrap()), &nw2, 1e-4);
    let nb2 = numeric_gradient(&i.b2, eps, |b| reference_loss(&i, &i.w1, &i.b1, &i.w2, b));
    assert_close("dL/db2", &download(grads.of(&b2).unwrap()), &nb2, 1e-4);
}

#[test]
fn fused_linear_relu_has_the_gradient_of_the_layer_then_relu() {
    let (batch, k, n) = (3, 7, 5);
    let mut rng = Rng::new(32);
    let (x, w, b, proj) = (rng.vec_f32(batch * k, 1.0), rng.vec_f32(n * k, 0.5), rng.vec_f32(n, 0.3), rng.vec_f32(batch * n, 1.0));
    let loss_of = |w: &[f64], b: &[f64]| dot(&proj, &ew::relu_forward(&rpnet_gpu::ops::linear::reference::fc_forward(&x, w, b, batch, k, n)));
    let mut tape = Tape::new();
    let xv = tape.constant(upload(&[batch, k], &x));
    let (wv, bv) = (tape.param(upload(&[n, k], &w)), tape.param(upload(&[n], &b)));
    let y = tape.linear_relu(&xv, &wv, Some(&bv)).unwrap();
    let zeros = download(y.value()).iter().filter(|v| **v == 0.0).count();
    assert!(zeros > 0 && zeros < batch * n, "the ReLU should cut some outputs, not all: {zeros} zeros");
    let pv = tape.constant(upload(&[batch, n], &proj));
    let weighted = tape.mul(&y, &pv).unwrap();
    let loss = tape.sum(&weighted).unwrap();
    assert_close("loss", &[loss.value().scalar().unwrap() as f64], &[loss_of(&w, &b)], 1e-5);
    let grads = tape.backward(&loss).unwrap();
    let eps = 1e-5;
    assert_close("dL/dw", &download(grads.of(&wv).unwrap()), &numeric_gradient(&w, eps, |w| loss_of(w, &b)), 1e-4);
    assert_close("dL/db", &download(grads.of(&bv).unwrap()), &numeric_gradient(&b, eps, |b| loss_of(&w, b)), 1e-4);
}

#[test]
fn a_weight_used_twice_gets_the_sum_of_both_uses() {
    // loss = sum(w * x) + sum(w * 3x): dL/dw = 4x, only right if the two uses add up.
    let x: Vec<f64> = (0..6).map(|v| v as f64 - 2.5).collect();
    let mut tape = Tape::new();
    let w = tape.param(upload(&[6], &[1.0; 6]));
    let xv = tape.constant(upload(&[6], &x));
    let x3 = tape.scale(&xv, 3.0).unwrap();
    let p1 = tape.mul(&w, &xv).unwrap();
    let p2 = tape.mul(&w, &x3).unwrap();
    let s = tape.add(&p1, &p2).unwrap();
    let loss = tape.sum(&s).unwrap();
    let grads = tape.backward(&loss).unwrap();
    let want: Vec<f64> = x.iter().map(|v| 4.0 * v).collect();
    assert_close("dL/dw", &download(grads.of(&w).unwrap()), &want, 1e-6);
}

#[test]
fn inference_tape_records_nothing() {
    let mut tape = Tape::inference();
    let w = tape.param(upload(&[4], &[1.0, 2.0, 3.0, 4.0]));
    let y = tape.relu(&w).unwrap();
    let loss = tape.mean(&y).unwrap();
    assert!((loss.value().scalar().unwrap() - 2.5).abs() < 1e-6);
    assert_eq!(tape.len(), 0);
    assert!(matches!(tape.backward(&loss), Err(Error::Tape(_))));
}

#[test]
fn backward_needs_a_scalar() {
    let mut tape = Tape::new();
    let w = tape.param(upload(&[4], &[1.0; 4]));
    let y = tape.relu(&w).unwrap();
    let err = tape.backward(&y).unwrap_err();
    assert!(err.to_string().contains("scalar"), "{err}");
    let _ = gpu();
}
