//! The command line: listing devices, the self-check, and one-line errors with a non-zero
//! exit for bad arguments.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rpnet-gpu")).args(args).output().expect("run rpnet-gpu");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

#[test]
fn devices_lists_at_least_one_adapter_with_its_limits() {
    let (code, out, _) = run(&["devices"]);
    assert_eq!(code, 0);
    assert!(out.starts_with("[0] "), "{out}");
    assert!(out.contains("storage binding"), "{out}");
}

#[test]
fn check_reports_every_kernel_and_passes() {
    let (code, out, err) = run(&["check", "--device", "0"]);
    assert_eq!(code, 0, "{out}{err}");
    for name in ["gemm", "conv2d weight gradient", "max pool gradient", "lrn gradient"] {
        assert!(out.contains(name), "{name} missing from {out}");
    }
    assert!(out.contains(" 0 failed"), "{out}");
}

#[test]
fn bad_arguments_give_one_line_and_exit_2() {
    let (code, _, err) = run(&["frobnicate"]);
    assert_eq!(code, 2);
    assert!(err.starts_with("error: unknown command \"frobnicate\""), "{err}");
    let (code, _, err) = run(&["check", "--device", "no-such-adapter"]);
    assert_eq!(code, 2);
    assert!(err.contains("no adapter name contains \"no-such-adapter\""), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let (code, _, err) = run(&["check", "--device"]);
    assert_eq!(code, 2);
    assert!(err.contains("--device needs a value"), "{err}");
}
