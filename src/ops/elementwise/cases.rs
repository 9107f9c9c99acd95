//! The elementwise kernels' cases: tensor lengths. 1000: the vec4 kernels, one partial
//! workgroup; 1001: the scalar ones; 12292: the vec4 kernels over several workgroups of
//! several vec4s per lane, the last one ragged.

pub const CHECK_LENGTHS: [usize; 3] = [1000, 1001, 12292];
