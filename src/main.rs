//! The `rpnet-gpu` command line: parses arguments and calls the library.

use rpnet_gpu::gpu::{list_adapters, Gpu};
use std::process::ExitCode;

const USAGE: &str = "\
rpnet-gpu: RPNet relative camera pose on a hand-written WGSL engine

USAGE:
    rpnet-gpu devices              list the GPU adapters this build can drive
    rpnet-gpu check [--device D]   run every kernel on a device against the CPU reference

The device is picked by --device (an index from `devices`, or part of the name), else by
the RPNET_DEVICE environment variable, else the most capable adapter. RPNET_KERNELS=
registers|tiled forces a GEMM schedule.";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(code) => code,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}

/// The value following `--name`, if given.
fn option<'a>(args: &'a [String], name: &str) -> Result<Option<&'a str>, String> {
    match args.iter().position(|a| a == name) {
        None => Ok(None),
        Some(i) => args.get(i + 1).map(|v| Some(v.as_str())).ok_or_else(|| format!("{name} needs a value")),
    }
}

fn run(args: &[String]) -> Result<ExitCode, String> {
    match args.first().map(String::as_str) {
        None | Some("-h") | Some("--help") | Some("help") => {
            println!("{USAGE}");
            Ok(ExitCode::SUCCESS)
        }
        Some("devices") => {
            let adapters = list_adapters();
            if adapters.is_empty() {
                return Err("no GPU adapter found; on Debian: apt-get install mesa-vulkan-drivers".into());
            }
            for a in adapters {
                println!("{a}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Some("check") => {
            for a in &args[1..] {
                if a.starts_with("--") && a != "--device" {
                    return Err(format!("check: unknown option {a}\n\n{USAGE}"));
                }
            }
            let gpu = Gpu::new(option(args, "--device")?).map_err(|e| e.to_string())?;
            let a = gpu.adapter();
            println!("device: {} ({}, {}), GEMM schedule {:?}", a.name, a.backend, a.device_type, gpu.profile());
            let results = rpnet_gpu::selfcheck::run(&gpu).map_err(|e| e.to_string())?;
            println!("{:<24} {:>12} {:>12}  result", "kernel", "error", "tolerance");
            for r in &results {
                println!("{:<24} {:>12.2e} {:>12.0e}  {}", r.name, r.error, r.tolerance, if r.passed() { "ok" } else { "FAILED" });
            }
            let failed = results.iter().filter(|r| !r.passed()).count();
            println!("{} passed, {} failed", results.len() - failed, failed);
            Ok(if failed == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
        }
        Some(other) => Err(format!("unknown command {other:?}\n\n{USAGE}")),
    }
}
