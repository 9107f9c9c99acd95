//! The GEMM against the f64 reference: plain products on every schedule, strided views with a
//! batch, a reduction and both bias modes, and every register kernel on a layout made for it
//! (forced by name too).

use crate::common::{assert_close, download, gpu, upload, Rng};
use rpnet_gpu::ops::elementwise::reference::relu_forward;
use rpnet_gpu::ops::gemm::{self, cases, reference, Bias, Gemm, GemmKernel, Schedule, View};
use rpnet_gpu::Tensor;

#[test]
fn gemm_matches_reference_in_both_schedules() {
    let mut rng = Rng::new(1);
    for (m, k, n) in cases::CHECKS {
        let a = rng.vec_f32(m * k, 1.0);
        let b = rng.vec_f32(k * n, 1.0);
        let want = reference::matmul(&a, &b, m, k, n);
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
/// multiples of the 16 x 16 or 32 x 16 blocks; one row block and several; N no multiple of
/// 4 where the layout allows it), a batch, a reduction and 4-aligned offsets; its store
/// with a bias per column, and with a bias per row and the ReLU (one pipeline each, as a
/// cold compile takes seconds).
#[test]
fn every_gemm_kernel_variant_matches_reference() {
    let mut rng = Rng::new(12);
    let (k, batch, reduce) = (12, 2, 3);
    // (name, A contiguous along k?, B contiguous along n?)
    let cases = [("gemm_k4_n4", true, true), ("gemm_k4_k4", true, false), ("gemm_m4_n4", false, true), ("gemm_registers", false, false)];
    for (m, (entry, a_along_k, b_along_n)) in [21, 45].into_iter().flat_map(|m| cases.map(|c| (m, c))) {
        // (gemm_m4_n4 takes K four at a time, then the rest one by one: K = 13 runs both loops.)
        let (m, k) = if entry == "gemm_registers" { (m, k + 1) } else if entry == "gemm_m4_n4" { (m + 3, k + 1) } else { (m, k) };
        // B along n reads column quads; the others take any N, and 37 stores element by element.
        let n = if b_along_n { 36 } else { 37 };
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
        // The stores' bias, and the fused activation: ReLU applied by the same stores.
        let bias = rng.vec_f32(m.max(n), 1.0);
        let tbias = upload(&[bias.len()], &bias);
        let with_bias = |mode: Bias| -> Vec<f64> {
            let at = |i: usize| if mode == Bias::PerRow { i / n % m } else { i % n };
            want.iter().enumerate().map(|(i, v)| v + bias[at(i)]).collect()
        };
        let (want_col, want_row_relu) = (with_bias(Bias::PerCol), relu_forward(&with_bias(Bias::PerRow)));
        let epilogues = [(g, Bias::PerCol, &want_col, " + column bias"), (Gemm { relu: true, ..g }, Bias::PerRow, &want_row_relu, " + row bias + relu")];
        for (g, bias_mode, want, label) in epilogues {
            let bias = Some((&tbias, bias_mode));
            for schedule in Schedule::available(&gpu()) {
                let c = Tensor::zeros(&gpu(), &[batch * m * n]).unwrap();
                gemm::gemm(&g, &upload(&[a.len()], &a), av, &upload(&[b.len()], &b), bv, &c, View::row_major(n).batch(m * n), bias, Some(schedule)).unwrap();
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
                let result = gemm::gemm(&g, &upload(&[a.len()], &a), av, &upload(&[b.len()], &b), bv, &c, View::row_major(n).batch(m * n), bias, None);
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
