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

// SURF's box filters: `out[j] += weight * box sum` for the samples `start + j * step` of
// one row of an integral image, the box given by its corners' offsets (x1 y1, x0 y1, x1 y0,
// x0 y0).
dispatch! {
    fn add_box_row(out: &mut [f64], s: &[f64], start: usize, step: usize, corners: [usize; 4], weight: f64) {
        let [p, q, r, t] = corners.map(|k| start + k);
        let n = out.len();
        if n == 0 {
            return;
        }
        if step == 1 {
            let (sp, sq, sr, st) = (&s[p..p + n], &s[q..q + n], &s[r..r + n], &s[t..t + n]);
            for ((((o, a), b), c), d) in out.iter_mut().zip(sp).zip(sq).zip(sr).zip(st) {
                *o += weight * (a - b - c + d);
            }
        } else {
            for (j, o) in out.iter_mut().enumerate() {
                let k = j * step;
                *o += weight * (s[p + k] - s[q + k] - s[r + k] + s[t + k]);
            }
        }
    }
}

/// Lanes of the matcher's blocks (the matcher pads rows to a multiple).
pub const LANES: usize = 8;

/// Per lane, the smallest and second-smallest squared distance offered and the index of
/// the first that gave the smallest: a running nearest-neighbour search split over
/// LANES interleaved candidate streams, merged at the end.
#[derive(Debug, Clone, Copy)]
pub struct LaneBest {
    pub d1: [f32; LANES],
    pub d2: [f32; LANES],
    pub index: [u32; LANES],
}

impl LaneBest {
    pub const NONE: LaneBest = LaneBest { d1: [f32::INFINITY; LANES], d2: [f32::INFINITY; LANES], index: [0; LANES] };

    /// Each lane takes its candidate as a sequential search would (strictly smaller wins,
    /// so on a tie the first index seen stays), written as selects so that it vectorises.
    #[inline(always)]
    pub fn offer(&mut self, d: [f32; LANES], index: [u32; LANES]) {
        for l in 0..LANES {
            let (better, second) = (d[l] < self.d1[l], d[l] < self.d2[l]);
            self.d2[l] = if better { self.d1[l] } else if second { d[l] } else { self.d2[l] };
            self.d1[l] = if better { d[l] } else { self.d1[l] };
            self.index[l] = if better { index[l] } else { self.index[l] };
        }
    }
}

/// Rows of `a` taken together against one block of `b`, so the block is read from L1.
const GROUP: usize = 4;

/// Squared distances |a|^2 + |b|^2 - 2 a.b between every row of `a` (row-major, `stride`
/// values each, a multiple of LANES) and every row of `b`, given transposed in blocks of
/// LANES rows (`bt[block][dim][lane]`, norms padded with infinity), each offered to the a
/// row's lanes (`for_a[i]`, lane = b row mod LANES) and to the b block's (`for_b[block]`).
/// Each dot product sums dimension d into partial sum d mod LANES and then adds the
/// partials in order: the order of a dot product over LANES-wide chunks, so distances are
/// the same on every machine.
#[inline(always)]
pub(super) fn nearest_blocks_generic(a: &[f32], a_norms: &[f32], bt: &[f32], b_norms: &[f32], stride: usize, for_a: &mut [LaneBest], for_b: &mut [LaneBest]) {
    let block = stride * LANES;
    for g in (0..a_norms.len()).step_by(GROUP) {
        let rows = g..(g + GROUP).min(a_norms.len());
        for (blk, (bb, (nb, fb))) in bt.chunks_exact(block).zip(b_norms.chunks_exact(LANES).zip(for_b.iter_mut())).enumerate() {
            let j: [u32; LANES] = std::array::from_fn(|l| (blk * LANES + l) as u32);
            for i in rows.clone() {
                let row = &a[i * stride..(i + 1) * stride];
                let mut partial = [[0.0f32; LANES]; LANES];
                for (chunk, columns) in row.chunks_exact(LANES).zip(bb.chunks_exact(LANES * LANES)) {
                    let chunk: &[f32; LANES] = chunk.try_into().expect("LANES values");
                    for l in 0..LANES {
                        let column: &[f32; LANES] = columns[l * LANES..(l + 1) * LANES].try_into().expect("LANES values");
                        for lane in 0..LANES {
                            partial[l][lane] += chunk[l] * column[lane];
                        }
                    }
                }
                let nb: &[f32; LANES] = nb.try_into().expect("LANES norms");
                let mut d = [0.0f32; LANES];
                for lane in 0..LANES {
                    let mut dot = partial[0][lane];
                    for p in &partial[1..] {
                        dot += p[lane];
                    }
                    d[lane] = (a_norms[i] + nb[lane] - 2.0 * dot).max(0.0);
                }
                for_a[i].offer(d, j);
                fb.offer(d, [i as u32; LANES]);
            }
        }
    }
}

/// `nearest_blocks_generic`, in AVX2 intrinsics where the CPU has them (LLVM vectorises
/// either the dot products or the selects of the generic form, not both): the same
/// multiplies, adds and comparisons in the same order, so the same bits.
pub fn nearest_blocks(a: &[f32], a_norms: &[f32], bt: &[f32], b_norms: &[f32], stride: usize, for_a: &mut [LaneBest], for_b: &mut [LaneBest]) {
    assert!(stride.is_multiple_of(LANES) && a.len() == a_norms.len() * stride && bt.len() == b_norms.len() * stride && b_norms.len() == for_b.len() * LANES && for_a.len() == a_norms.len());
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above); the slices' lengths agree (asserted).
        return unsafe { avx2::nearest_blocks(a, a_norms, bt, b_norms, stride, for_a, for_b) };
    }
    nearest_blocks_generic(a, a_norms, bt, b_norms, stride, for_a, for_b)
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{LaneBest, LANES};
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx2")]
    unsafe fn offer(best: &mut LaneBest, d: __m256, index: __m256i) {
        let (d1, d2) = (_mm256_loadu_ps(best.d1.as_ptr()), _mm256_loadu_ps(best.d2.as_ptr()));
        let idx = _mm256_loadu_si256(best.index.as_ptr() as *const __m256i);
        let better = _mm256_cmp_ps::<_CMP_LT_OQ>(d, d1);
        let second = _mm256_cmp_ps::<_CMP_LT_OQ>(d, d2);
        _mm256_storeu_ps(best.d2.as_mut_ptr(), _mm256_blendv_ps(_mm256_blendv_ps(d2, d, second), d1, better));
        _mm256_storeu_ps(best.d1.as_mut_ptr(), _mm256_blendv_ps(d1, d, better));
        // idx + ((index - idx) & better), not a blend: LLVM turns a blend before a store into
        // a masked store, which is slow on AMD CPUs.
        let idx = _mm256_add_epi32(idx, _mm256_and_si256(_mm256_sub_epi32(index, idx), _mm256_castps_si256(better)));
        _mm256_storeu_si256(best.index.as_mut_ptr() as *mut __m256i, idx);
    }

    /// Rows of `a` per register tile (with TILE_BLOCKS blocks of `b`: 6 dot products and
    /// 6 partials in 12 of the 16 AVX2 registers). `nearest_blocks`' tails are written for
    /// 3 x 2.
    const TILE_ROWS: usize = 3;
    const TILE_BLOCKS: usize = 2;
    /// Blocks of `b` per pass over `a` (32 blocks of 64-d descriptors: 64 KB).
    const CHUNK: usize = 32;

    /// Rows of `a` and blocks of `b` in one register tile: ROWS x BLOCKS dot products
    /// (each eight lanes) in flight, so each broadcast of an `a` value serves BLOCKS blocks
    /// and each load of a block's column serves ROWS rows (the one-row form did a broadcast
    /// and a column load per multiply-add). The order of each dot product is kept: partial
    /// sum l (dimensions l, l + 8, ...) is summed over the chunks in order, then added to the
    /// dot in order of l, which is `(((p0 + p1) + p2) + ...)` as before, so one partial per
    /// dot is live at a time instead of eight.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn tile<const ROWS: usize, const BLOCKS: usize>(a: *const f32, stride: usize, bb: *const f32) -> [[__m256; BLOCKS]; ROWS] {
        let block = stride * LANES;
        let mut dot = [[_mm256_setzero_ps(); BLOCKS]; ROWS];
        for l in 0..LANES {
            let mut p = [[_mm256_setzero_ps(); BLOCKS]; ROWS];
            for c in 0..stride / LANES {
                let columns: [__m256; BLOCKS] = std::array::from_fn(|k| _mm256_loadu_ps(bb.add(k * block + c * LANES * LANES + l * LANES)));
                for (r, p) in p.iter_mut().enumerate() {
                    let x = _mm256_broadcast_ss(&*a.add(r * stride + c * LANES + l));
                    for (p, column) in p.iter_mut().zip(&columns) {
                        *p = _mm256_add_ps(*p, _mm256_mul_ps(x, *column));
                    }
                }
            }
            for (dot, p) in dot.iter_mut().zip(&p) {
                for (dot, p) in dot.iter_mut().zip(p) {
                    *dot = if l == 0 { *p } else { _mm256_add_ps(*dot, *p) };
                }
            }
        }
        dot
    }

    /// What the tiles read: `a` row-major, `b` transposed in blocks, and their norms.
    #[derive(Clone, Copy)]
    struct Sides<'s> {
        a: &'s [f32],
        a_norms: &'s [f32],
        bt: &'s [f32],
        b_norms: &'s [f32],
        stride: usize,
    }

    /// One tile's dot products (rows `row..row + ROWS`, blocks `blk..blk + BLOCKS`, all in
    /// range) turned into distances and offered: each row's lanes take the blocks in
    /// order, each block's lanes the rows in order, as in the sequential search (so ties
    /// keep the first index).
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn tile_offer<const ROWS: usize, const BLOCKS: usize>(s: Sides, row: usize, blk: usize, for_a: &mut [LaneBest], for_b: &mut [LaneBest]) {
        let dots = tile::<ROWS, BLOCKS>(s.a.as_ptr().add(row * s.stride), s.stride, s.bt.as_ptr().add(blk * s.stride * LANES));
        let (zero, two) = (_mm256_setzero_ps(), _mm256_set1_ps(2.0));
        // Each block's norms and row indices, for all the tile's rows.
        let nb: [__m256; BLOCKS] = std::array::from_fn(|k| _mm256_loadu_ps(s.b_norms[(blk + k) * LANES..][..LANES].as_ptr()));
        let j: [__m256i; BLOCKS] = std::array::from_fn(|k| _mm256_add_epi32(_mm256_set1_epi32(((blk + k) * LANES) as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)));
        for (r, dots) in dots.iter().enumerate() {
            let i = row + r;
            for (k, dot) in dots.iter().enumerate() {
                let d = _mm256_max_ps(_mm256_sub_ps(_mm256_add_ps(_mm256_set1_ps(s.a_norms[i]), nb[k]), _mm256_mul_ps(two, *dot)), zero);
                offer(&mut for_a[i], d, j[k]);
                offer(&mut for_b[blk + k], d, _mm256_set1_epi32(i as i32));
            }
        }
    }

    /// The caller has checked the lengths: `a` and `bt` hold `stride` values per row and
    /// per padded row of `b`, `for_b` one entry per block.
    #[target_feature(enable = "avx2")]
    pub unsafe fn nearest_blocks(a: &[f32], a_norms: &[f32], bt: &[f32], b_norms: &[f32], stride: usize, for_a: &mut [LaneBest], for_b: &mut [LaneBest]) {
        let sides = Sides { a, a_norms, bt, b_norms, stride };
        let (rows, blocks) = (a_norms.len(), for_b.len());
        // `b` in chunks of blocks that stay in L2 while every row of `a` passes them
        // (4706 SURF descriptors are 1.2 MB): each row still meets the blocks in order and
        // each block the rows in order.
        for chunk in (0..blocks).step_by(CHUNK) {
            let chunk_end = (chunk + CHUNK).min(blocks);
            for row in (0..rows).step_by(TILE_ROWS) {
                let group = TILE_ROWS.min(rows - row);
                for blk in (chunk..chunk_end).step_by(TILE_BLOCKS) {
                    // Whole tiles, then the last rows and blocks in smaller ones.
                    match (group, TILE_BLOCKS.min(chunk_end - blk)) {
                        (3, 2) => tile_offer::<3, 2>(sides, row, blk, for_a, for_b),
                        (3, _) => tile_offer::<3, 1>(sides, row, blk, for_a, for_b),
                        (2, 2) => tile_offer::<2, 2>(sides, row, blk, for_a, for_b),
                        (2, _) => tile_offer::<2, 1>(sides, row, blk, for_a, for_b),
                        (_, 2) => tile_offer::<1, 2>(sides, row, blk, for_a, for_b),
                        _ => tile_offer::<1, 1>(sides, row, blk, for_a, for_b),
                    }
                }
            }
        }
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
    }
}
