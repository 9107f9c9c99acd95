//! The reductions against the f64 reference.

use crate::common::{assert_close, download, upload, Rng};
use rpnet_gpu::ops::reduce::{self, cases, reference};

#[test]
fn reductions_match_reference() {
    let mut rng = Rng::new(11);
    for (batch, channels, plane) in cases::CHECKS {
        let x = rng.vec_f32(batch * channels * plane, 1.0);
        let t = upload(&[batch, channels, plane], &x);
        let want = reference::sum_per_channel(&x, batch, channels, plane);
        assert_close("sum per channel", &download(&reduce::sum_per_channel(&t).unwrap()), &want, 2e-5);
        let total: f64 = x.iter().sum();
        assert_close("sum", &download(&reduce::sum_all(&t).unwrap()), &[total], 2e-5);
        assert_close("mean", &download(&reduce::mean_all(&t).unwrap()), &[total / x.len() as f64], 2e-5);
    }
}
