//! Pooling's cases: the small shapes every check runs and the planes the benchmark times.

use super::reference::PoolShape;
use super::Pool2d;

fn case(planes: usize, height: usize, width: usize, kernel: usize, stride: usize, pad: usize) -> (PoolShape, Pool2d) {
    (PoolShape { planes, height, width, kernel, stride, pad, ceil_mode: true }, Pool2d::new(kernel, stride, pad))
}

/// GoogLeNet's windows with Caffe's ceil mode at its edges, and one floor-mode case.
pub fn checks() -> Vec<(PoolShape, Pool2d)> {
    let mut floor = case(3, 10, 10, 3, 2, 0);
    floor.0.ceil_mode = false;
    floor.1.ceil_mode = false;
    vec![
        case(6, 14, 14, 3, 2, 0), // ceil mode: the last window hangs one pixel past the edge
        case(4, 13, 13, 3, 2, 0), // ceil mode where the windows fit exactly
        case(5, 7, 9, 3, 1, 1),   // the inception pool branch: 3x3/1 pad 1
        case(4, 14, 14, 5, 3, 0), // aux heads' average pool 5x5/3 (14 -> 4)
        case(2, 7, 7, 7, 1, 0),   // the final 7x7 average pool: one output
        case(3, 8, 8, 3, 2, 1),   // padding with ceil mode: Caffe drops a window starting in the pad
        floor,
    ]
}

/// The NCHW shape a case runs on: its planes split into two images when they can be, so
/// the kernels' image and channel axes are both exercised.
pub fn nchw(s: &PoolShape, height: usize, width: usize) -> [usize; 4] {
    if s.planes.is_multiple_of(2) {
        [2, s.planes / 2, height, width]
    } else {
        [1, s.planes, height, width]
    }
}

/// (channels, side) of GoogLeNet's pooled maps the benchmark times (also its LRN inputs).
pub const GOOGLENET_MAPS: [(usize, usize); 2] = [(64, 56), (192, 28)];

/// (channels, side) of the built-in job's pooled maps (16 images).
pub const BUILTIN_JOB_MAPS: [(usize, usize); 3] = [(24, 16), (60, 8), (64, 4)];
