//! Channel concat, its split and the batch slices against the f64 reference.

use crate::common::{assert_close, check_numeric, dot, download, gpu, upload, upload_on, Rng};
use rpnet_gpu::ops::concat::{self, cases, reference};
use rpnet_gpu::Tensor;

#[test]
fn concat_split_and_batch_slices_match_reference() {
    let mut rng = Rng::new(10);
    for (batch, plane) in cases::CHECKS {
        let channels = cases::CHECK_CHANNELS;
        let total: usize = channels.iter().sum();
        let parts: Vec<Vec<f64>> = channels.iter().map(|c| rng.vec_f32(batch * c * plane, 1.0)).collect();
        let tensors: Vec<Tensor> = parts.iter().zip(channels).map(|(p, c)| upload(&[batch, c, plane], p)).collect();
        let refs: Vec<&Tensor> = tensors.iter().collect();
        let cat = concat::concat_channels(&refs).unwrap();
        assert_eq!(cat.shape(), &[batch, total, plane]);
        let ref_parts: Vec<(&[f64], usize)> = parts.iter().map(|p| p.as_slice()).zip(channels).collect();
        let want = reference::concat_channels(&ref_parts, batch, plane);
        assert_close("concat", &download(&cat), &want, 0.0);
        let split = concat::split_channels(&cat, &channels).unwrap();
        for (i, (got, want)) in split.iter().zip(reference::split_channels(&want, &channels, batch, plane)).enumerate() {
            assert_close(&format!("split part {i}"), &download(got), &want, 0.0);
            assert_close(&format!("split round trip {i}"), &download(got), &parts[i], 0.0);
        }
        let s = concat::slice_batch(&cat, 1, batch - 1).unwrap();
        assert_close("slice_batch", &download(&s), &want[total * plane..batch * total * plane], 0.0);
        let both = concat::concat_batch(&[&s, &cat]).unwrap();
        assert_eq!(both.shape(), &[2 * batch - 1, total, plane]);
        let mut want_both = want[total * plane..].to_vec();
        want_both.extend_from_slice(&want);
        assert_close("concat_batch", &download(&both), &want_both, 0.0);
    }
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
        let split = reference::split_channels(&dy, &channels, batch, plane);
        let cat = |a: &[f64], b: &[f64]| reference::concat_channels(&[(a, channels[0]), (b, channels[1])], batch, plane);
        check_numeric("concat da", &a, &split[0], |a| dot(&dy, &cat(a, &b)));
        check_numeric("concat db", &b, &split[1], |b| dot(&dy, &cat(&a, b)));
        let parts = concat::split_channels(&upload_on(&gpu(), &[batch, 5, plane], &dy), &channels).unwrap();
        assert_close("split da", &download(&parts[0]), &split[0], 0.0);
        assert_close("split db", &download(&parts[1]), &split[1], 0.0);
    }
}
