//! The baseline's hot loops, compiled twice: for the x86-64 baseline (SSE2) and for AVX2,
//! chosen at run time by what the CPU has (as OpenCV dispatches its kernels). Both forms
//! do the same lane-wise multiplies and adds in the same order, without fused
//! multiply-add, so results are bit-identical on every machine; AVX2 does eight lanes per
//! instruction instead of four.

/// Runs `$body` (an expression over the function's arguments) in a function compiled with
/// AVX2 when the CPU has it, else in the plain one.
macro_rules! dispatch {
    (fn $name:ident($($arg:ident: $ty:ty),*) $(-> $ret:ty)? $body:block) => {
        pub fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn generic($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? { generic($($arg),*) }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has AVX2 (checked just above).
                    return unsafe { avx2($($arg),*) };
                }
            }
            generic($($arg),*)
        }
    };
}

dispatch! {
    fn scaled_into(out: &mut [f32], k: f32, a: &[f32]) {
        for (o, x) in out.iter_mut().zip(a) {
            *o = k * x;
        }
    }
}

dispatch! {
    fn add_scaled_pair(out: &mut [f32], k: f32, a: &[f32], b: &[f32]) {
        for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
            *o += k * (x + y);
        }
    }
}

/// Lanes of the dot products (the matcher pads rows to a multiple).
pub const LANES: usize = 8;

/// For each of four rows of `a` (row-major, `stride` values each, padded to LANES) the dot
/// products with every row of `b`, written to `out[k * rows_b + j]`.
#[inline(always)]
fn dots4_generic(a: [&[f32]; 4], b: &[f32], stride: usize, out: &mut [f32]) {
    let rows_b = b.len() / stride;
    for j in 0..rows_b {
        let row = &b[j * stride..(j + 1) * stride];
        let mut acc = [[0.0f32; LANES]; 4];
        for (c, bc) in row.chunks_exact(LANES).enumerate() {
            for (k, acc) in acc.iter_mut().enumerate() {
                let ac = &a[k][c * LANES..(c + 1) * LANES];
                for l in 0..LANES {
                    acc[l] += ac[l] * bc[l];
                }
            }
        }
        for k in 0..4 {
            out[k * rows_b + j] = acc[k].iter().sum();
        }
    }
}

dispatch! {
    fn dots4(a: [&[f32]; 4], b: &[f32], stride: usize, out: &mut [f32]) {
        dots4_generic(a, b, stride, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dispatched_loops_compute_what_they_say() {
        let a: Vec<f32> = (0..37).map(|i| i as f32 * 0.5).collect();
        let b: Vec<f32> = (0..37).map(|i| 3.0 - i as f32).collect();
        let mut out = vec![1.0f32; 37];
        add_scaled_pair(&mut out, 2.0, &a, &b);
        assert!(out.iter().enumerate().all(|(i, v)| *v == 1.0 + 2.0 * (a[i] + b[i])));
        scaled_into(&mut out, 0.5, &a);
        assert!(out.iter().enumerate().all(|(i, v)| *v == 0.5 * a[i]));
        let rows: Vec<Vec<f32>> = (0..4).map(|k| (0..16).map(|i| (k * 16 + i) as f32).collect()).collect();
        let bm: Vec<f32> = (0..48).map(|i| (i % 7) as f32).collect();
        let mut dots = vec![0.0f32; 12];
        dots4([&rows[0], &rows[1], &rows[2], &rows[3]], &bm, 16, &mut dots);
        for k in 0..4 {
            for j in 0..3 {
                let want: f32 = (0..16).map(|i| rows[k][i] * bm[j * 16 + i]).sum();
                assert_eq!(dots[k * 3 + j], want);
            }
        }
    }
}
