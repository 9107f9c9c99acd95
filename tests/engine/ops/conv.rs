//! The convolution against the f64 reference on both schedules, forward (with and without
//! the fused ReLU) and both gradients; the reference's backward against central differences.

use crate::common::{assert_close, both_devices, check_numeric, dot, download, upload, upload_on, Rng};
use rpnet_gpu::ops::conv::{self, cases, reference, Conv2d};
use rpnet_gpu::ops::elementwise::reference::relu_forward;

#[test]
fn conv2d_forward_matches_reference() {
    let mut rng = Rng::new(3);
    for s in cases::CHECKS {
        let x = rng.vec_f32(s.batch * s.in_channels * s.height * s.width, 1.0);
        let w = rng.vec_f32(s.out_channels * s.in_channels * s.kernel * s.kernel, 0.5);
        let b = rng.vec_f32(s.out_channels, 0.5);
        let want = reference::forward(&s, &x, &w, Some(&b));
        for g in both_devices() {
            let tx = upload_on(&g, &[s.batch, s.in_channels, s.height, s.width], &x);
            let tw = upload_on(&g, &[s.out_channels, s.in_channels, s.kernel, s.kernel], &w);
            let tb = upload_on(&g, &[s.out_channels], &b);
            let y = conv::forward(&tx, &tw, Some(&tb), cases::conv2d(&s)).unwrap();
            let (oh, ow) = s.out_hw();
            assert_eq!(y.shape(), &[s.batch, s.out_channels, oh, ow]);
            assert_close(&format!("conv2d {s:?} on {:?}", g.profile()), &download(&y), &want, 2e-5);
            // With the ReLU fused into the stores: the reference's ReLU of the same output.
            let y = conv::forward_relu(&tx, &tw, Some(&tb), cases::conv2d(&s)).unwrap();
            let want = relu_forward(&want);
            assert_close(&format!("conv2d + relu {s:?} on {:?}", g.profile()), &download(&y), &want, 2e-5);
        }
    }
}

#[test]
fn conv2d_backward() {
    let mut rng = Rng::new(21);
    for s in cases::CHECKS {
        let xs = [s.batch, s.in_channels, s.height, s.width];
        let ws = [s.out_channels, s.in_channels, s.kernel, s.kernel];
        let x = rng.vec_f32(xs.iter().product(), 1.0);
        let w = rng.vec_f32(ws.iter().product(), 0.5);
        let b = rng.vec_f32(s.out_channels, 0.5);
        let (oh, ow) = s.out_hw();
        let dy = rng.vec_f32(s.batch * s.out_channels * oh * ow, 1.0);
        let (dx, dw, db) = reference::backward(&s, &x, &w, &dy);
        check_numeric(&format!("conv dx {s:?}"), &x, &dx, |x| dot(&dy, &reference::forward(&s, x, &w, Some(&b))));
        check_numeric(&format!("conv dw {s:?}"), &w, &dw, |w| dot(&dy, &reference::forward(&s, &x, w, Some(&b))));
        check_numeric(&format!("conv db {s:?}"), &b, &db, |b| dot(&dy, &reference::forward(&s, &x, &w, Some(b))));
        for g in both_devices() {
            let (tx, tw) = (upload_on(&g, &xs, &x), upload_on(&g, &ws, &w));
            let tdy = upload_on(&g, &[s.batch, s.out_channels, oh, ow], &dy);
            let p = cases::conv2d(&s);
            let gdx = conv::backward_input(&xs, &tw, &tdy, p).unwrap();
            let (gdw, gdb) = conv::backward_params(&tx, &tw, &tdy, p).unwrap();
            let what = format!("{s:?} on {:?}", g.profile());
            assert_close(&format!("conv dx {what}"), &download(&gdx), &dx, 2e-5);
            assert_close(&format!("conv dw {what}"), &download(&gdw), &dw, 2e-5);
            assert_close(&format!("conv db {what}"), &download(&gdb), &db, 2e-5);
        }
    }
}

/// A convolution whose padded planes fit one binding only as a single copy (on lavapipe's
/// 128 MiB limit the four shifted copies of conv_sg4 would not): it still runs, on the
/// scalar planes. Spot-checked at the corners and the middle against a direct sum (the
/// reference over the whole 64 x 400 x 400 input would take too long).
#[test]
fn a_convolution_too_large_for_shifted_copies_still_runs() {
    let (c, hw, o) = (64, 400, 4);
    let x: Vec<f64> = (0..c * hw * hw).map(|i| ((i * 7919 % 1013) as f64 / 1013.0 - 0.5) as f32 as f64).collect();
    let w: Vec<f64> = (0..o * c * 9).map(|i| ((i * 104729 % 997) as f64 / 997.0 - 0.5) as f32 as f64).collect();
    let y = conv::forward(&upload(&[1, c, hw, hw], &x), &upload(&[o, c, 3, 3], &w), None, Conv2d { stride: 1, pad: 1 }).unwrap();
    let y = download(&y);
    for &(oc, h, wx) in &[(0, 0, 0), (1, 0, hw - 1), (2, hw - 1, 0), (3, hw - 1, hw - 1), (1, 200, 201)] {
        let mut want = 0.0;
        for ic in 0..c {
            for kh in 0..3 {
                for kw in 0..3 {
                    let (ih, iw) = (h as isize + kh as isize - 1, wx as isize + kw as isize - 1);
                    if ih >= 0 && iw >= 0 && (ih as usize) < hw && (iw as usize) < hw {
                        want += w[((oc * c + ic) * 3 + kh) * 3 + kw] * x[(ic * hw + ih as usize) * hw + iw as usize];
                    }
                }
            }
        }
        // f32 sums of 576 products of magnitude <= 0.25.
        assert_close(&format!("output ({oc}, {h}, {wx})"), &[y[(oc * hw + h) * hw + wx]], &[want], 1e-4);
    }
}
