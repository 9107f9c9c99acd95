//! The fully connected layer's cases: (batch, inputs, outputs).

pub const CHECKS: [(usize, usize, usize); 3] = [(1, 1, 1), (8, 33, 17), (3, 70, 129)];

/// The benchmark's layer: the main pose head's FC 1024 -> 2048.
pub const BENCH: (usize, usize) = (1024, 2048);
