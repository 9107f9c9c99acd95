//! The reductions' cases: (batch, channels, plane), up to a plane longer than one
//! workgroup's share many times over.

pub const CHECKS: [(usize, usize, usize); 4] = [(1, 1, 1), (2, 3, 50), (4, 17, 333), (1, 1, 70000)];
