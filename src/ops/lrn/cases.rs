//! LRN's cases: the small shapes every check runs (the benchmark times it on
//! `pool::cases::GOOGLENET_MAPS`, where GoogLeNet applies it).

use super::reference::LrnShape;
use super::Lrn;

/// GoogLeNet's alpha barely moves the output; a large alpha makes the check bite. Planes of
/// 15 and 6 pixels take the scalar kernels, 4 and 12 the quad ones.
pub fn checks() -> Vec<(LrnShape, Lrn)> {
    let case = |batch, channels, plane, alpha: f64| {
        (LrnShape { batch, channels, plane, size: 5, alpha, beta: 0.75, k: 1.0 }, Lrn { size: 5, alpha: alpha as f32, beta: 0.75, k: 1.0 })
    };
    vec![case(2, 7, 15, 1e-4), case(2, 9, 6, 0.8), case(1, 3, 4, 2.0), case(2, 11, 12, 0.8)]
}
