//! Bad input gives an error value that names the op and the shapes, never a panic; a tensor
//! too large for the device names the limit.

use crate::common::{gpu, upload};
use rpnet_gpu::ops::conv::{self, Conv2d};
use rpnet_gpu::ops::gemm::{self, Gemm, View};
use rpnet_gpu::ops::pool::{self, Pool2d};
use rpnet_gpu::ops::{concat, elementwise, linear};
use rpnet_gpu::{Error, Tensor};

fn expect_shape_error(r: rpnet_gpu::Result<impl std::fmt::Debug>, op: &str, mentions: &[&str]) {
    let err = r.expect_err("expected a shape error");
    let msg = err.to_string();
    assert!(matches!(&err, Error::Shape { op: o, .. } if *o == op), "wrong error: {msg}");
    for m in mentions {
        assert!(msg.contains(m), "message {msg:?} should mention {m:?}");
    }
}

#[test]
fn mismatched_shapes_name_the_op_and_shapes() {
    let x = Tensor::zeros(&gpu(), &[2, 3, 8, 8]).unwrap();
    let w = Tensor::zeros(&gpu(), &[4, 5, 3, 3]).unwrap();
    expect_shape_error(conv::forward(&x, &w, None, Conv2d { stride: 1, pad: 1 }), "conv2d", &["[2, 3, 8, 8]", "[4, 5, 3, 3]"]);
    let big = Tensor::zeros(&gpu(), &[4, 3, 11, 11]).unwrap();
    expect_shape_error(conv::forward(&x, &big, None, Conv2d { stride: 1, pad: 0 }), "conv2d", &["[2, 3, 8, 8]"]);

    let fx = Tensor::zeros(&gpu(), &[2, 10]).unwrap();
    let fw = Tensor::zeros(&gpu(), &[3, 11]).unwrap();
    expect_shape_error(linear::forward(&fx, &fw, None), "linear", &["[2, 10]", "[3, 11]"]);

    let a = Tensor::zeros(&gpu(), &[2, 3, 4, 4]).unwrap();
    let b = Tensor::zeros(&gpu(), &[2, 3, 5, 4]).unwrap();
    expect_shape_error(concat::concat_channels(&[&a, &b]), "concat", &["[2, 3, 4, 4]", "[2, 3, 5, 4]"]);
    expect_shape_error(elementwise::add(&a, &b), "add", &["[2, 3, 4, 4]", "[2, 3, 5, 4]"]);
    expect_shape_error(pool::max_forward(&a, Pool2d::new(7, 2, 0)), "pool", &["[2, 3, 4, 4]"]);
    expect_shape_error(gemm::matmul(&fx, &fw), "matmul", &["[2, 10]", "[3, 11]"]);
}

#[test]
fn a_view_past_the_end_is_refused_before_any_kernel_runs() {
    let a = upload(&[4], &[1.0; 4]);
    let b = upload(&[4], &[1.0; 4]);
    let c = Tensor::zeros(&gpu(), &[4]).unwrap();
    let r = gemm::gemm(&Gemm::new(2, 2, 3), &a, View::row_major(3), &b, View::row_major(2), &c, View::row_major(2), None, None);
    expect_shape_error(r, "gemm", &["operand A", "[4]"]);
}

#[test]
fn a_tensor_too_large_names_the_limit() {
    let g = gpu();
    let limit = g.limits().max_storage_buffer_binding_size;
    let elements = (limit / 4 + 1) as usize;
    let err = Tensor::uninit(&g, &[elements]).unwrap_err();
    match &err {
        Error::TooLarge { limit_name, limit: l, .. } => {
            assert_eq!(*limit_name, "max_storage_buffer_binding_size");
            assert_eq!(*l, limit);
        }
        other => panic!("expected TooLarge, got {other}"),
    }
    assert!(err.to_string().contains("max_storage_buffer_binding_size"), "{err}");
}

#[test]
fn uploads_check_their_length() {
    let err = Tensor::from_slice(&gpu(), &[2, 3], &[1.0; 5]).unwrap_err();
    assert!(err.to_string().contains("[2, 3]") && err.to_string().contains('5'), "{err}");
}

#[test]
fn the_self_check_passes_on_this_device() {
    let results = rpnet_gpu::selfcheck::run(&gpu()).unwrap();
    assert!(results.len() >= 16, "{} families", results.len());
    // Each family runs its op's whole case table (four conv2d families of one table).
    let conv: Vec<usize> = results.iter().filter(|r| r.name.starts_with("conv2d")).map(|r| r.cases).collect();
    assert_eq!(conv, vec![rpnet_gpu::ops::conv::cases::CHECKS.len(); 4]);
    for r in &results {
        assert!(r.passed(), "{}: error {:.2e} over {:.0e}", r.name, r.error, r.tolerance);
    }
}
