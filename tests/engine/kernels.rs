//! Every forward kernel against the f64 CPU reference, at several shapes: batch > 1, odd
//! sizes, stride 2, padding, and the ceil-mode edges of pooling.
//!
//! Tolerances are relative to the largest reference value (see `assert_close`):
//! - 1e-6 for ops with no accumulation (ReLU, dropout, copies, pooling selects or averages
//!   a handful of values): f32 rounding of the result alone.
//! - 2e-5 for products and sums over up to ~1000 terms: f32 accumulation error grows with
//!   the number of terms (about sqrt(K) * 6e-8 typical, K * 6e-8 worst).
//! - 1e-5 for LRN: a power computed as exp(-beta * log(scale)) in f32.

use crate::common::{assert_close, download, gpu, upload, Rng};
use rpnet_gpu::gpu::{shared_other_profile, KernelProfile};
use rpnet_gpu::ops::conv::{self, Conv2d};
use rpnet_gpu::ops::gemm::{self, Bias, Gemm, GemmKernel, Schedule, View};
use rpnet_gpu::ops::lrn::{self, Lrn};
use rpnet_gpu::ops::pool::{self, Pool2d};
use rpnet_gpu::ops::{concat, elementwise, linear, reduce};
use rpnet_gpu::reference;
use rpnet_gpu::reference::conv::ConvShape;
use rpnet_gpu::reference::lrn::LrnShape;
use rpnet_gpu::reference::pool::PoolShape;
use rpnet_gpu::{Gpu, Tensor};

fn upload_on(g: &Gpu, shape: &[usize], data: &[f64]) -> Tensor {
    Tensor::from_f64(g, shape, data).unwrap()
}

/// Both GEMM schedules, whichever this adapter prefers.
fn both_devices() -> Vec<Gpu> {
    vec![gpu(), shared_other_profile().expect("second device")]
}

#[test]
fn gemm_matches_reference_in_both_schedules() {
    let mut rng = Rng::new(1);
    for &(m, k, n) in &[(1, 1, 1), (7, 13, 5), (64, 64, 64), (72, 20, 44), (65, 67, 130), (3, 300, 128), (130, 17, 3)] {
        let a = rng.vec_f32(m * k, 1.0);
        let b = rng.vec_f32(k * n, 1.0);
        let want = reference::linear::matmul(&a, &b, m, k, n);
        for schedule in Schedule::available(&gpu()) {
            let c = gemm::matmul_with(&upload(&[m, k], &a), &upload(&[k, n], &b), Some(schedule)).unwrap();
            assert_close(&format!("matmul {m}x{k}x{n} {schedule:?}"), &download(&c), &want, 2e-5);
        }
    }
}

/// Strided views, a batch, a reduction over a second batch, accumulation, both bias modes.
#[test]
fn gemm_views_batches_reduction_accumulate_and_bias() {
    let mut rng = Rng::new(2);
    let (m, n, k, batch, reduce) = (9, 11, 6, 3, 2);
    // A stored transposed per (z, r): element (m, k) at z*a_b + r*a_r + k*m_len + m.
    let a = rng.vec_f32(batch * reduce * m * k, 1.0);
    let b = rng.vec_f32(batch * reduce * k * n, 1.0);
    let c0 = rng.vec_f32(batch * m * n, 1.0);
    for bias_mode in [Bias::None, Bias::PerRow, Bias::PerCol] {
        let bias = rng.vec_f32(m.max(n), 1.0);
        let mut want = c0.clone();
        for z in 0..batch {
            for i in 0..m {
                for j in 0..n {
                    let mut acc = 0.0;
                    for r in 0..reduce {
                        for p in 0..k {
                            acc += a[(z * reduce + r) * m * k + p * m + i] * b[(z * reduce + r) * k * n + p * n + j];
                        }
                    }
                    acc *= 0.5;
                    acc += match bias_mode {
                        Bias::None => 0.0,
                        Bias::PerRow => bias[i],
                        Bias::PerCol => bias[j],
                    };
                    want[z * m * n + i * n + j] += acc;
                }
            }
        }
        for schedule in Schedule::available(&gpu()) {
            let (ta, tb, tbias) = (upload(&[a.len()], &a), upload(&[b.len()], &b), upload(&[bias.len()], &bias));
            let tc = upload(&[c0.len()], &c0);
            let g = Gemm { m, n, k, batch, reduce, alpha: 0.5, accumulate: true, relu: false };
            let av = View::transposed(m).batch(reduce * m * k).reduce(m * k);
            let bv = View::row_major(n).batch(reduce * k * n).reduce(k * n);
            let cv = View::row_major(n).batch(m * n);
            let bias_arg = (bias_mode != Bias::None).then_some((&tbias, bias_mode));
            gemm::gemm(&g, &ta, av, &tb, bv, &tc, cv, bias_arg, Some(schedule)).unwrap();
            assert_close(&format!("gemm views {bias_mode:?} {schedule:?}"), &download(&tc), &want, 2e-5);
        }
    }
}

/// Each register-kernel variant on a layout made for it, with ragged edges (M, N not
/// multiples of the 16 x 16 or 32 x 16 blocks; one row block and several), a batch, a
/// reduction and 4-aligned offsets.
#[test]
fn every_gemm_kernel_variant_matches_reference() {
    let mut rng = Rng::new(12);
    let (n, k, batch, reduce) = (36, 12, 2, 3);
    // (name, A contiguous along k?, B contiguous along n?)
    let cases = [("gemm_k4_n4", true, true), ("gemm_k4_k4", true, false), ("gemm_m4_n4", false, true), ("gemm_registers", false, false)];
    for (m, (entry, a_along_k, b_along_n)) in [21, 45].into_iter().flat_map(|m| cases.map(|c| (m, c))) {
        // (gemm_m4_n4 takes K four at a time, then the rest one by one: K = 13 runs both loops.)
        let (m, k) = if entry == "gemm_registers" { (m, k + 1) } else if entry == "gemm_m4_n4" { (m + 3, k + 1) } else { (m, k) };
        let pad = 4; // operands start at a 4-aligned offset
        let a = rng.vec_f32(pad + batch * reduce * m * k, 1.0);
        let b = rng.vec_f32(pad + batch * reduce * k * n, 1.0);
        let a_at = |z: usize, r: usize, i: usize, p: usize| {
            pad + (z * reduce + r) * m * k + if a_along_k { i * k + p } else { p * m + i }
        };
        let b_at = |z: usize, r: usize, p: usize, j: usize| {
            pad + (z * reduce + r) * k * n + if b_along_n { p * n + j } else { j * k + p }
        };
        let mut want = vec![0.0; batch * m * n];
        for z in 0..batch {
            for i in 0..m {
                for j in 0..n {
                    want[(z * m + i) * n + j] =
                        (0..reduce).flat_map(|r| (0..k).map(move |p| (r, p))).map(|(r, p)| a[a_at(z, r, i, p)] * b[b_at(z, r, p, j)]).sum();
                }
            }
        }
        let av = if a_along_k { View::row_major(k) } else { View::transposed(m) }.at(pad).batch(reduce * m * k).reduce(m * k);
        let bv = if b_along_n { View::row_major(n) } else { View::transposed(k) }.at(pad).batch(reduce * k * n).reduce(k * n);
        let g = Gemm { m, n, k, batch, reduce, alpha: 1.0, accumulate: false, relu: false };
        assert_eq!(gemm::kernel_for(&g, &av, &bv, Schedule::Registers).entry(), entry, "layout picks {entry}");
        let subgroup_form = if entry == "gemm_registers" { "gemm_any_sg".to_string() } else { format!("{entry}_sg") };
        assert_eq!(gemm::kernel_for(&g, &av, &bv, Schedule::Subgroups).entry(), subgroup_form, "{entry} in its subgroup form");
        assert_eq!(gemm::kernel_for(&g, &av, &bv, Schedule::Tiled), GemmKernel::Tiled);
        // The fused activation: ReLU applied by the same stores.
        let want_relu = reference::elementwise::relu_forward(&want);
        for (g, want, label) in [(g, &want, ""), (Gemm { relu: true, ..g }, &want_relu, " + relu")] {
            for schedule in Schedule::available(&gpu()) {
                let c = Tensor::zeros(&gpu(), &[batch * m * n]).unwrap();
                gemm::gemm(&g, &upload(&[a.len()], &a), av, &upload(&[b.len()], &b), bv, &c, View::row_major(n).batch(m * n), None, Some(schedule)).unwrap();
                assert_close(&format!("{entry} layout{label} M={m} on {schedule:?}"), &download(&c), want, 2e-5);
            }
            // Every kernel forced by name: those that fit the layouts compute the same
            // product; the others refuse it rather than read the operands wrongly.
            for kernel in GemmKernel::ALL {
                if kernel.uses_subgroups() && !Schedule::Subgroups.runs_on(&gpu()) {
                    continue;
                }
                assert_eq!(GemmKernel::from_name(kernel.entry()), Some(kernel));
                gemm::force_kernel(Some(kernel));
                let c = Tensor::zeros(&gpu(), &[batch * m * n]).unwrap();
                let result = gemm::gemm(&g, &upload(&[a.len()], &a), av, &upload(&[b.len()], &b), bv, &c, View::row_major(n).batch(m * n), None, None);
                gemm::force_kernel(None);
                if kernel.fits(&g, &av, &bv) {
                    result.unwrap();
                    assert_close(&format!("{entry} layout{label} M={m} forced to {}", kernel.entry()), &download(&c), want, 2e-5);
                } else {
                    let err = result.expect_err("a kernel that does not fit the layouts refuses").to_string();
                    assert!(err.contains(&format!("forced kernel {}", kernel.entry())), "{err}");
                }
            }
        }
    }
}

pub fn conv_cases() -> Vec<ConvShape> {
    let c = |batch, in_channels, height, width, out_channels, kernel, stride, pad| ConvShape {
        batch,
        in_channels,
        height,
        width,
        out_channels,
        kernel,
        stride,
        pad,
    };
    vec![
        c(2, 3, 9, 9, 4, 3, 1, 1),   // inception 3x3
        c(2, 5, 11, 10, 6, 5, 2, 2), // 5x5, stride 2, non-square input
        c(3, 3, 15, 15, 8, 7, 2, 3), // conv1's 7x7/2 pad 3
        c(2, 16, 7, 7, 8, 1, 1, 0),  // pointwise: the GEMM path without im2col
        c(2, 4, 6, 6, 5, 1, 2, 0),   // 1x1 with stride 2 goes through im2col
        c(1, 2, 5, 5, 3, 3, 2, 0),   // no padding, stride 2, odd size
        c(2, 8, 6, 6, 20, 3, 1, 1),  // 4-aligned sizes: every pass on the vec4 kernels
        c(3, 8, 4, 4, 12, 1, 1, 0),  // pointwise, 4-aligned
        // Stride 1: on the subgroup schedule the input gradient too reads padded planes (conv::direct):
        c(3, 4, 7, 7, 33, 5, 1, 2),  // a 7x7 map (49 pixels: quads span images), M past one row block
        c(2, 3, 6, 9, 5, 3, 1, 0),   // no padding: no tap reads a pad
        c(2, 3, 7, 5, 4, 5, 1, 1),   // 5x5 pad 1: output smaller than the input
        c(1, 2, 5, 6, 3, 3, 1, 2),   // pad k - 1: the input gradient's padding is 0
        c(1, 2, 4, 4, 3, 3, 1, 3),   // pad >= k: the input gradient goes through col2im
        // Stride 1 with C x K x K a multiple of 4 reads quads (conv_sg4); the cases above
        // with 8 or 4 input channels do too, rows of 6 and 7 pixels padded to quads:
        c(2, 4, 8, 8, 8, 3, 1, 1),   // rows of 8: whole quads, vec4 stores, both passes
        c(1, 4, 12, 8, 6, 5, 1, 2),  // 5x5 on rows of 8 (its input gradient: 150 rows, scalar)
    ]
}

pub fn conv_param(s: &ConvShape) -> Conv2d {
    Conv2d { stride: s.stride, pad: s.pad }
}

#[test]
fn conv2d_forward_matches_reference() {
    let mut rng = Rng::new(3);
    for s in conv_cases() {
        let x = rng.vec_f32(s.batch * s.in_channels * s.height * s.width, 1.0);
        let w = rng.vec_f32(s.out_channels * s.in_channels * s.kernel * s.kernel, 0.5);
        let b = rng.vec_f32(s.out_channels, 0.5);
        let want = reference::conv::forward(&s, &x, &w, Some(&b));
        for g in both_devices() {
            let tx = upload_on(&g, &[s.batch, s.in_channels, s.height, s.width], &x);
            let tw = upload_on(&g, &[s.out_channels, s.in_channels, s.kernel, s.kernel], &w);
            let tb = upload_on(&g, &[s.out_channels], &b);
            let y = conv::forward(&tx, &tw, Some(&tb), conv_param(&s)).unwrap();
            let (oh, ow) = s.out_hw();
            assert_eq!(y.shape(), &[s.batch, s.out_channels, oh, ow]);
            assert_close(&format!("conv2d {s:?} on {:?}", g.profile()), &download(&y), &want, 2e-5);
            // With the ReLU fused into the stores: the reference's ReLU of the same output.
            let y = conv::forward_relu(&tx, &tw, Some(&tb), conv_param(&s)).unwrap();
            let want = reference::elementwise::relu_forward(&want);
            assert_close(&format!("conv2d + relu {s:?} on {:?}", g.profile()), &download(&y), &want, 2e-5);
        }
    }
}

#[test]
fn linear_forward_matches_reference() {
    let mut rng = Rng::new(4);
    for &(batch, inputs, outputs) in &[(1, 1, 1), (8, 33, 17), (3, 70, 129)] {
        let x = rng.vec_f32(batch * inputs, 1.0);
        let w = rng.vec_f32(outputs * inputs, 0.5);
        let b = rng.vec_f32(outputs, 0.5);
        let want = reference::linear::fc_forward(&x, &w, &b, batch, inputs, outputs);
        let want_relu = reference::elementwise::relu_forward(&want);
        for g in both_devices() {
            let (tx, tw, tb) = (upload_on(&g, &[batch, inputs], &x), upload_on(&g, &[outputs, inputs], &w), upload_on(&g, &[outputs], &b));
            let y = linear::forward(&tx, &tw, Some(&tb)).unwrap();
            assert_close(&format!("linear {batch}x{inputs}->{outputs}"), &download(&y), &want, 2e-5);
            let y = linear::forward_relu(&tx, &tw, Some(&tb)).unwrap();
            assert_close(&format!("linear + relu {batch}x{inputs}->{outputs}"), &download(&y), &want_relu, 2e-5);
        }
    }
}

pub fn pool_cases() -> Vec<(PoolShape, Pool2d)> {
    let c = |planes, height, width, kernel, stride, pad| {
        (PoolShape { planes, height, width, kernel, stride, pad, ceil_mode: true }, Pool2d::new(kernel, stride, pad))
    };
    let mut floor = c(3, 10, 10, 3, 2, 0);
    floor.0.ceil_mode = false;
    floor.1.ceil_mode = false;
    vec![
        c(6, 14, 14, 3, 2, 0), // ceil mode: the last window hangs one pixel past the edge
        c(4, 13, 13, 3, 2, 0), // ceil mode where the windows fit exactly
        c(5, 7, 9, 3, 1, 1),   // the inception pool branch: 3x3/1 pad 1
        c(4, 14, 14, 5, 3, 0), // aux heads' average pool 5x5/3 (14 -> 4)
        c(2, 7, 7, 7, 1, 0),   // the final 7x7 average pool: one output
        c(3, 8, 8, 3, 2, 1),   // padding with ceil mode: Caffe drops a window starting in the pad
        floor,
    ]
}

/// The NCHW shape a pooling case runs on: its planes split into two images when they can
/// be, so the kernels' image and channel axes are both exercised.
pub fn pool_nchw(s: &PoolShape, height: usize, width: usize) -> [usize; 4] {
    if s.planes % 2 == 0 {
        [2, s.planes / 2, height, width]
    } else {
        [1, s.planes, height, width]
    }
}

#[test]
fn pool_output_sizes_follow_caffe() {
    // GoogLeNet's own sizes: 112 -> 56, 56 -> 28, 28 -> 14, 14 -> 7 (3x3/2 ceil), 14 -> 4 (5x5/3).
    let p = Pool2d::new(3, 2, 0);
    assert_eq!([112, 56, 28, 14].map(|h| p.output_len(h).unwrap()), [56, 28, 14, 7]);
    assert_eq!(Pool2d::new(5, 3, 0).output_len(14), Some(4));
    assert_eq!(Pool2d::new(3, 1, 1).output_len(28), Some(28));
    for (s, p) in pool_cases() {
        let (oh, ow) = s.out_hw();
        assert_eq!((p.output_len(s.height), p.output_len(s.width)), (Some(oh), Some(ow)), "{s:?}");
    }
}

#[test]
fn max_pool_forward_matches_reference() {
    let mut rng = Rng::new(5);
    for (s, p) in pool_cases() {
        let x = rng.distinct(s.planes * s.height * s.width, 0.01);
        let (want, want_arg) = reference::pool::max_forward(&s, &x);
        let tx = upload(&pool_nchw(&s, s.height, s.width), &x);
        let (y, arg) = pool::max_forward(&tx, p).unwrap();
        assert_close(&format!("max pool {s:?}"), &download(&y), &want, 1e-6);
        let arg: Vec<usize> = arg.to_vec_u32().unwrap().into_iter().map(|v| v as usize).collect();
        assert_eq!(arg, want_arg, "argmax {s:?}");
    }
}

#[test]
fn avg_pool_forward_matches_reference() {
    let mut rng = Rng::new(6);
    for (s, p) in pool_cases() {
        let x = rng.vec_f32(s.planes * s.height * s.width, 1.0);
        let want = reference::pool::avg_forward(&s, &x);
        let y = pool::avg_forward(&upload(&pool_nchw(&s, s.height, s.width), &x), p).unwrap();
        assert_close(&format!("avg pool {s:?}"), &download(&y), &want, 1e-6);
    }
}

pub fn lrn_cases() -> Vec<(LrnShape, Lrn)> {
    let c = |batch, channels, plane, alpha: f64| {
        (
            LrnShape { batch, channels, plane, size: 5, alpha, beta: 0.75, k: 1.0 },
            Lrn { size: 5, alpha: alpha as f32, beta: 0.75, k: 1.0 },
        )
    };
    // GoogLeNet's alpha barely moves the output; a large alpha makes the test bite.
    // Planes of 15 and 6 pixels take the scalar kernels, 4 and 12 the quad ones.
    vec![c(2, 7, 15, 1e-4), c(2, 9, 6, 0.8), c(1, 3, 4, 2.0), c(2, 11, 12, 0.8)]
}

#[test]
fn lrn_forward_matches_reference() {
    let mut rng = Rng::new(7);
    for (s, p) in lrn_cases() {
        let x = rng.vec_f32(s.batch * s.channels * s.plane, 2.0);
        let want = reference::lrn::forward(&s, &x);
        let (y, _) = lrn::forward(&upload(&[s.batch, s.channels, s.plane], &x), p).unwrap();
        assert_close(&format!("lrn {s:?}"), &download(&y), &want, 1e-5);
    }
}

/// A convolution whose padded planes fit one binding only as a single copy (on lavapipe's
/// 128 MiB limit the four shifted copies of conv_sg4 would not): it still runs, on the
/// scalar planes. Spot-checked at the corners and the middle against a direct sum (the
/// reference over the whole 64 x 400 x 400 input would take too long).
#[test]
fn a_convolution_too_large_for_shifted_copies_still_runs() {
    let (c, hw, o) = (64, 400, 4);
    let x: Vec<f64> = (0..c * hw * hw).map(|i| ((i * 7919 % 1013) as f64 / 1013.0 - 0.5) as f32 as f64).collect();
    let w: Vec<f64> = (0..o * c * 9).map(|i| ((i * 104729 % 997) as f64 / 997.0 - 0.5) as f32 as f64).collect();
    let y = conv::forward(&upload(&[1, c, hw, hw], &x), &upload(&[o, c, 3, 3], &w), None, Conv2d { stride: 1, pad: 1 }).unwrap();
    let y = download(&y);
    for &(oc, h, wx) in &[(0, 0, 0), (1, 0, hw - 1), (2, hw - 1, 0), (3, hw - 1, hw - 1), (1, 200, 201)] {
        let mut want = 0.0;
        for ic in 0..c {
            for kh in 0..3 {
                for kw in 0..3 {
                    let (ih, iw) = (h as isize + kh as isize - 1, wx as isize + kw as isize - 1);
                    if ih >= 0 && iw >= 0 && (ih as usize) < hw && (iw as usize) < hw {
                        want += w[((oc * c + ic) * 3 + kh) * 3 + kw] * x[(ic * hw + ih as usize) * hw + iw as usize];
                    }
                }
            }
        }
        // f32 sums of 576 products of magnitude <= 0.25.
        assert_close(&format!("output ({oc}, {h}, {wx})"), &[y[(oc * hw + h) * hw + wx]], &[want], 1e-4);
    }
}

#[test]
fn elementwise_ops_match_reference() {
    let mut rng = Rng::new(8);
    // 1000: the vec4 kernels, one partial workgroup; 1001: the scalar ones; 12292: the vec4
    // kernels over several workgroups of several vec4s per lane, the last one ragged.
    for n in [1000, 1001, 12292] {
        let x = rng.vec_f32(n, 1.0);
        let y = rng.vec_f32(n, 1.0);
        for g in both_devices() {
            let label = |op: &str| format!("{op} n={n} {:?}", g.profile());
            let (tx, ty) = (upload_on(&g, &[n], &x), upload_on(&g, &[n], &y));
            assert_close(&label("relu"), &download(&elementwise::relu(&tx).unwrap()), &reference::elementwise::relu_forward(&x), 1e-6);
            assert_close(&label("relu dx"), &download(&elementwise::relu_backward(&tx, &ty).unwrap()), &reference::elementwise::relu_backward(&x, &y), 0.0);
            let want: Vec<f64> = x.iter().zip(&y).map(|(a, b)| 2.0 * a - 0.5 * b).collect();
            assert_close(&label("axpby"), &download(&elementwise::axpby(2.0, &tx, -0.5, &ty).unwrap()), &want, 1e-6);
            let want: Vec<f64> = x.iter().zip(&y).map(|(a, b)| a * b).collect();
            assert_close(&label("mul"), &download(&elementwise::mul(&tx, &ty).unwrap()), &want, 1e-6);
            let want: Vec<f64> = x.iter().map(|a| -3.0 * a).collect();
            assert_close(&label("scale"), &download(&elementwise::scale(&tx, -3.0).unwrap()), &want, 1e-6);
            assert_close(&label("fill"), &download(&elementwise::full(&g, &[n], 2.5).unwrap()), &vec![2.5; n], 0.0);
        }
    }
}

#[test]
fn dropout_mask_is_seeded_and_matches_reference() {
    let mut rng = Rng::new(9);
    let n = 20000;
    let x = rng.vec_f32(n, 1.0);
    let tx = upload(&[n], &x);
    for (p, seed) in [(0.5, 1u32), (0.4, 77), (0.0, 3)] {
        let got = download(&elementwise::dropout(&tx, p as f32, seed).unwrap());
        assert_close(&format!("dropout p={p}"), &got, &reference::elementwise::dropout(&x, p, seed), 1e-6);
        let dropped = got.iter().filter(|v| **v == 0.0).count() as f64 / n as f64;
        assert!((dropped - p).abs() < 0.02, "p={p}: dropped {dropped}");
    }
    let a = download(&elementwise::dropout(&tx, 0.5, 1).unwrap());
    let b = download(&elementwise::dropout(&tx, 0.5, 2).unwrap());
    assert_ne!(a, b, "another seed gives another mask");
}

#[test]
fn concat_split_and_batch_slices_match_reference() {
    let mut rng = Rng::new(10);
    // 5-pixel planes take the scalar copy, 4-pixel ones the quad copy (every run and
    // offset a multiple of 4).
    for (batch, plane) in [(3, 5), (3, 4)] {
        let channels = [2, 4, 1];
        let parts: Vec<Vec<f64>> = channels.iter().map(|c| rng.vec_f32(batch * c * plane, 1.0)).collect();
        let tensors: Vec<Tensor> = parts.iter().zip(channels).map(|(p, c)| upload(&[batch, c, plane], p)).collect();
        let refs: Vec<&Tensor> = tensors.iter().collect();
        let cat = concat::concat_channels(&refs).unwrap();
        assert_eq!(cat.shape(), &[batch, 7, plane]);
        let ref_parts: Vec<(&[f64], usize)> = parts.iter().map(|p| p.as_slice()).zip(channels).collect();
        let want = reference::elementwise::concat_channels(&ref_parts, batch, plane);
        assert_close("concat", &download(&cat), &want, 0.0);
        let split = concat::split_channels(&cat, &channels).unwrap();
        for (i, (got, want)) in split.iter().zip(reference::elementwise::split_channels(&want, &channels, batch, plane)).enumerate() {
            assert_close(&format!("split part {i}"), &download(got), &want, 0.0);
            assert_close(&format!("split round trip {i}"), &download(got), &parts[i], 0.0);
        }
        let s = concat::slice_batch(&cat, 1, 2).unwrap();
        assert_close("slice_batch", &download(&s), &want[7 * plane..3 * 7 * plane], 0.0);
        let both = concat::concat_batch(&[&s, &cat]).unwrap();
        assert_eq!(both.shape(), &[5, 7, plane]);
        let mut want_both = want[7 * plane..].to_vec();
        want_both.extend_from_slice(&want);
        assert_close("concat_batch", &download(&both), &want_both, 0.0);
    }
}

#[test]
fn reductions_match_reference() {
    let mut rng = Rng::new(11);
    for &(batch, channels, plane) in &[(1, 1, 1), (2, 3, 50), (4, 17, 333), (1, 1, 70000)] {
        let x = rng.vec_f32(batch * channels * plane, 1.0);
        let t = upload(&[batch, channels, plane], &x);
        let want = reference::elementwise::sum_per_channel(&x, batch, channels, plane);
        assert_close("sum per channel", &download(&reduce::sum_per_channel(&t).unwrap()), &want, 2e-5);
        let total: f64 = x.iter().sum();
        assert_close("sum", &download(&reduce::sum_all(&t).unwrap()), &[total], 2e-5);
        assert_close("mean", &download(&reduce::mean_all(&t).unwrap()), &[total / x.len() as f64], 2e-5);
    }
}

#[test]
fn every_profile_runs_on_this_adapter() {
    // The second device really runs the other schedule (or the test above proves nothing new).
    assert_ne!(gpu().profile(), shared_other_profile().unwrap().profile());
    assert!(matches!(gpu().profile(), KernelProfile::Registers | KernelProfile::Tiled));
}
