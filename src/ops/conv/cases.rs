//! The convolution's cases: the small shapes every check runs (the test suite on both
//! schedules, `rpnet-gpu check` on the chosen adapter) and the benchmark's layers.

use super::reference::ConvShape;
use super::Conv2d;

#[allow(clippy::too_many_arguments)]
const fn shape(batch: usize, in_channels: usize, height: usize, width: usize, out_channels: usize, kernel: usize, stride: usize, pad: usize) -> ConvShape {
    ConvShape { batch, in_channels, height, width, out_channels, kernel, stride, pad }
}

/// Shapes that reach every path of the launcher: im2col and not, each schedule's kernels,
/// the stride-1 input gradient on padded planes, quad loads, the 32-row and the
/// one-row-per-lane (M <= 8) forms of each conv_sg kernel.
pub const CHECKS: [ConvShape; 17] = [
    shape(2, 3, 9, 9, 4, 3, 1, 1),   // inception 3x3
    shape(2, 5, 11, 10, 6, 5, 2, 2), // 5x5, stride 2, non-square input
    shape(3, 3, 15, 15, 8, 7, 2, 3), // conv1's 7x7/2 pad 3
    shape(2, 16, 7, 7, 8, 1, 1, 0),  // pointwise: the GEMM path without im2col
    shape(2, 4, 6, 6, 5, 1, 2, 0),   // 1x1 with stride 2 goes through im2col
    shape(1, 2, 5, 5, 3, 3, 2, 0),   // no padding, stride 2, odd size
    shape(2, 3, 9, 9, 12, 3, 2, 1),  // M past the one-row-per-lane forms' 8, scalar planes (stride 2)
    shape(2, 8, 6, 6, 20, 3, 1, 1),  // 4-aligned sizes: every pass on the vec4 kernels
    shape(3, 8, 4, 4, 12, 1, 1, 0),  // pointwise, 4-aligned
    // Stride 1: on the subgroup schedule the input gradient too reads padded planes (conv::direct):
    shape(3, 4, 7, 7, 33, 5, 1, 2),  // a 7x7 map (49 pixels: quads span images), M past one row block
    shape(2, 3, 6, 9, 5, 3, 1, 0),   // no padding: no tap reads a pad
    shape(2, 3, 7, 5, 4, 5, 1, 1),   // 5x5 pad 1: output smaller than the input
    shape(1, 2, 5, 6, 3, 3, 1, 2),   // pad k - 1: the input gradient's padding is 0
    shape(1, 2, 4, 4, 3, 3, 1, 3),   // pad >= k: the input gradient goes through col2im
    // Stride 1 with C x K x K a multiple of 4 reads quads (conv_sg4); the cases above
    // with 8 or 4 input channels do too, rows of 6 and 7 pixels padded to quads:
    shape(2, 4, 8, 8, 8, 3, 1, 1),   // rows of 8: whole quads, vec4 stores, both passes
    shape(1, 4, 12, 8, 6, 5, 1, 2),  // 5x5 on rows of 8 (its input gradient: 150 rows, scalar)
    // Output rows of whole quads: the weight gradient reads quads too (conv_wgrad_sg4); the
    // two above on its one-row-per-lane form, this one (no padding, 27 taps) on the 32-row one:
    shape(2, 3, 8, 10, 12, 3, 1, 0),
];

/// The launcher's parameters of a case.
pub fn conv2d(s: &ConvShape) -> Conv2d {
    Conv2d { stride: s.stride, pad: s.pad }
}

/// GoogLeNet's convolutions the benchmark times, at `batch` images: (name, shape).
pub fn googlenet(batch: usize) -> Vec<(&'static str, ConvShape)> {
    vec![
        ("conv7x7s2", shape(batch, 3, 224, 224, 64, 7, 2, 3)),
        ("conv1x1", shape(batch, 480, 14, 14, 192, 1, 1, 0)),
        ("conv1x1", shape(batch, 192, 28, 28, 64, 1, 1, 0)),
        ("conv3x3", shape(batch, 64, 56, 56, 192, 3, 1, 1)),
        ("conv3x3", shape(batch, 96, 28, 28, 128, 3, 1, 1)),
        ("conv3x3", shape(batch, 112, 14, 14, 224, 3, 1, 1)),
        ("conv5x5", shape(batch, 16, 28, 28, 32, 5, 1, 2)),
        ("conv5x5", shape(batch, 24, 14, 14, 64, 5, 1, 2)),
    ]
}

/// Images per step of the built-in job's network (8 pairs).
pub const BUILTIN_JOB_IMAGES: usize = 16;

/// The built-in job's network (input 64, width 1/8): planes of 16x16 down to 2x2, where
/// per-workgroup cost, not arithmetic, sets the time.
pub fn builtin_job() -> Vec<(&'static str, ConvShape)> {
    let b = BUILTIN_JOB_IMAGES;
    vec![
        ("demo_conv7x7s2", shape(b, 3, 64, 64, 8, 7, 2, 3)),
        ("demo_conv3x3", shape(b, 8, 16, 16, 24, 3, 1, 1)),
        ("demo_conv3x3", shape(b, 12, 8, 8, 16, 3, 1, 1)),
        ("demo_conv3x3", shape(b, 12, 4, 4, 26, 3, 1, 1)),
        ("demo_conv3x3", shape(b, 20, 2, 2, 40, 3, 1, 1)),
        ("demo_conv5x5", shape(b, 2, 8, 8, 4, 5, 1, 2)),
        ("demo_conv1x1", shape(b, 24, 8, 8, 8, 1, 1, 0)),
    ]
}
