//! LRN against the f64 reference, forward and backward.

use crate::common::{assert_close, check_numeric, dot, download, gpu, upload, upload_on, Rng};
use rpnet_gpu::ops::lrn::{self, cases, reference};

#[test]
fn lrn_forward_matches_reference() {
    let mut rng = Rng::new(7);
    for (s, p) in cases::checks() {
        let x = rng.vec_f32(s.batch * s.channels * s.plane, 2.0);
        let want = reference::forward(&s, &x);
        let (y, _) = lrn::forward(&upload(&[s.batch, s.channels, s.plane], &x), p).unwrap();
        assert_close(&format!("lrn {s:?}"), &download(&y), &want, 1e-5);
    }
}

#[test]
fn lrn_backward() {
    let mut rng = Rng::new(25);
    for (s, p) in cases::checks() {
        let shape = [s.batch, s.channels, s.plane];
        let x = rng.vec_f32(shape.iter().product(), 2.0);
        let dy = rng.vec_f32(x.len(), 1.0);
        let dx = reference::backward(&s, &x, &dy);
        check_numeric(&format!("lrn {s:?}"), &x, &dx, |x| dot(&dy, &reference::forward(&s, x)));
        let g = gpu();
        let tx = upload_on(&g, &shape, &x);
        let (y, scale) = lrn::forward(&tx, p).unwrap();
        let gdx = lrn::backward(&tx, &y, &scale, &upload_on(&g, &shape, &dy), p).unwrap();
        assert_close(&format!("lrn dx {s:?}"), &download(&gdx), &dx, 1e-5);
    }
}
