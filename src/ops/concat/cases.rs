//! The concat's cases.

/// Channels of the parts each check concatenates.
pub const CHECK_CHANNELS: [usize; 3] = [2, 4, 1];

/// (batch, plane) of the checks: 5-pixel planes take the scalar copy, 4-pixel ones the quad
/// copy (every run and offset a multiple of 4).
pub const CHECKS: [(usize, usize); 2] = [(3, 5), (3, 4)];

/// The benchmark's concat: inception_3b's four branches at 28x28.
pub const BENCH_CHANNELS: [usize; 4] = [128, 192, 96, 64];
pub const BENCH_SIDE: usize = 28;
