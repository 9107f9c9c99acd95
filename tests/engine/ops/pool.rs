//! Max and average pooling against the f64 reference (Caffe's output sizes, the argmax, both
//! gradients).

use crate::common::{assert_close, check_numeric, dot, download, gpu, upload, upload_on, Rng};
use rpnet_gpu::ops::pool::{self, cases, reference, Pool2d};

#[test]
fn pool_output_sizes_follow_caffe() {
    // GoogLeNet's own sizes: 112 -> 56, 56 -> 28, 28 -> 14, 14 -> 7 (3x3/2 ceil), 14 -> 4 (5x5/3).
    let p = Pool2d::new(3, 2, 0);
    assert_eq!([112, 56, 28, 14].map(|h| p.output_len(h).unwrap()), [56, 28, 14, 7]);
    assert_eq!(Pool2d::new(5, 3, 0).output_len(14), Some(4));
    assert_eq!(Pool2d::new(3, 1, 1).output_len(28), Some(28));
    for (s, p) in cases::checks() {
        let (oh, ow) = s.out_hw();
        assert_eq!((p.output_len(s.height), p.output_len(s.width)), (Some(oh), Some(ow)), "{s:?}");
    }
}

#[test]
fn max_pool_forward_matches_reference() {
    let mut rng = Rng::new(5);
    for (s, p) in cases::checks() {
        let x = rng.distinct(s.planes * s.height * s.width, 0.01);
        let (want, want_arg) = reference::max_forward(&s, &x);
        let tx = upload(&cases::nchw(&s, s.height, s.width), &x);
        let (y, arg) = pool::max_forward(&tx, p).unwrap();
        assert_close(&format!("max pool {s:?}"), &download(&y), &want, 1e-6);
        let arg: Vec<usize> = arg.to_vec_u32().unwrap().into_iter().map(|v| v as usize).collect();
        assert_eq!(arg, want_arg, "argmax {s:?}");
    }
}

#[test]
fn avg_pool_forward_matches_reference() {
    let mut rng = Rng::new(6);
    for (s, p) in cases::checks() {
        let x = rng.vec_f32(s.planes * s.height * s.width, 1.0);
        let want = reference::avg_forward(&s, &x);
        let y = pool::avg_forward(&upload(&cases::nchw(&s, s.height, s.width), &x), p).unwrap();
        assert_close(&format!("avg pool {s:?}"), &download(&y), &want, 1e-6);
    }
}

#[test]
fn max_pool_backward() {
    let mut rng = Rng::new(23);
    for (s, p) in cases::checks() {
        // Distinct inputs 0.01 apart: a 1e-5 probe never changes which element is the max.
        let x = rng.distinct(s.planes * s.height * s.width, 0.01);
        let (_, arg) = reference::max_forward(&s, &x);
        let (oh, ow) = s.out_hw();
        let dy = rng.vec_f32(s.planes * oh * ow, 1.0);
        let dx = reference::max_backward(&s, &arg, &dy);
        check_numeric(&format!("max pool {s:?}"), &x, &dx, |x| dot(&dy, &reference::max_forward(&s, x).0));
        let g = gpu();
        let xs = cases::nchw(&s, s.height, s.width);
        let (_, targ) = pool::max_forward(&upload_on(&g, &xs, &x), p).unwrap();
        let gdx = pool::max_backward(&xs, &targ, &upload_on(&g, &cases::nchw(&s, oh, ow), &dy), p).unwrap();
        assert_close(&format!("max pool dx {s:?}"), &download(&gdx), &dx, 1e-6);
    }
}

#[test]
fn avg_pool_backward() {
    let mut rng = Rng::new(24);
    for (s, p) in cases::checks() {
        let x = rng.vec_f32(s.planes * s.height * s.width, 1.0);
        let (oh, ow) = s.out_hw();
        let dy = rng.vec_f32(s.planes * oh * ow, 1.0);
        let dx = reference::avg_backward(&s, &dy);
        check_numeric(&format!("avg pool {s:?}"), &x, &dx, |x| dot(&dy, &reference::avg_forward(&s, x)));
        let xs = cases::nchw(&s, s.height, s.width);
        let gdx = pool::avg_backward(&xs, &upload_on(&gpu(), &cases::nchw(&s, oh, ow), &dy), p).unwrap();
        assert_close(&format!("avg pool dx {s:?}"), &download(&gdx), &dx, 1e-6);
    }
}
