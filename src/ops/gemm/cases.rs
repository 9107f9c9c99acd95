//! The GEMM's cases: (M, K, N) of the plain products every check runs, from 1x1x1 through
//! ragged edges of every block size, and the benchmark's square size.

pub const CHECKS: [(usize, usize, usize); 7] = [(1, 1, 1), (7, 13, 5), (64, 64, 64), (72, 20, 44), (65, 67, 130), (3, 300, 128), (130, 17, 3)];

/// The benchmark's N x N x N product on a CPU adapter and on a discrete GPU.
pub const BENCH_SIDE: usize = 1024;
pub const BENCH_SIDE_GPU: usize = 4096;
