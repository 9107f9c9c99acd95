//! Training-step and inference throughput of RPNet on the chosen adapter: the full network
//! at 224 with 4 and 8 pairs (8 and 16 images) and the quick config, then where the time of
//! one full step goes, by op kind.
//!
//!     cargo bench --bench train_step [-- quick | full4 | demo | replicas | full-pairs=4,16,64 [steps=N]]
//!
//! `full4` measures only the full network with 4 pairs and its profile (the speed-up loop).
//! `demo` measures and profiles only the built-in job's network (input 64, width 1/8), then
//! on a CPU adapter the data-parallel replicas the built-in job trains with; `replicas`
//! adds the full network on replicas to the full run.
//!
//! One line per case:
//!     model=<full|quick> size=<224> pairs=<4> train_pairs_s=<v> infer_pairs_s=<v> peak_mib=<v> dispatches_per_step=<n>
//! then `profile kind=<op> pass=<fwd|bwd> ms=<per step> calls=<n>` lines. After the full
//! network with 4 pairs (the default run and `full4`), the same network in PyTorch on the
//! same cores (`scripts/torch_rpnet.py 224 4 2`, with `RPNET_PYTHON` or `python3`, run
//! before our device opens) and the ratios, in the same run; where Python or torch is
//! missing it says so and goes on.

use rpnet_gpu::nn::googlenet::{ModelConfig, Targets, Variant};
use rpnet_gpu::nn::model::{Init, Model};
use rpnet_gpu::nn::optim::{Optimizer, OptimizerConfig, OptimizerKind, StepSchedule};
use rpnet_gpu::nn::replicas::{Replica, Replicas};
use rpnet_gpu::{Gpu, Tensor};
use std::time::Instant;

/// Uniform values in [-scale, scale), seeded (the crate's one generator).
fn random(gpu: &Gpu, shape: &[usize], scale: f32, seed: u32) -> Tensor {
    let mut rng = rpnet_gpu::rng::Rng::new(seed as u64);
    let v: Vec<f32> = (0..shape.iter().product::<usize>()).map(|_| ((rng.unit() * 2.0 - 1.0) as f32) * scale).collect();
    Tensor::from_slice(gpu, shape, &v).unwrap()
}

fn targets(gpu: &Gpu, pairs: usize) -> Targets<Tensor> {
    Targets {
        abs_c: random(gpu, &[2 * pairs, 3], 5.0, 1),
        abs_q: random(gpu, &[2 * pairs, 4], 1.0, 2),
        rel_t: random(gpu, &[pairs, 3], 5.0, 3),
        rel_q: random(gpu, &[pairs, 4], 1.0, 4),
    }
}

/// Times training and inference and prints one line; returns the model and (train,
/// inference) pairs/s.
fn case(gpu: &Gpu, label: &str, cfg: ModelConfig, pairs: usize, steps: usize) -> (Model, f64, f64) {
    let mut model = Model::new(gpu, cfg, Init::Xavier, 1).unwrap();
    let mut opt = Optimizer::new(
        OptimizerConfig { kind: OptimizerKind::Sgd { momentum: 0.9, nesterov: true }, schedule: StepSchedule::constant(1e-5), weight_decay: 0.01, xyz_decay: true },
        model.specs.len(),
    );
    let x = random(gpu, &[2 * pairs, 3, cfg.input, cfg.input], 100.0, 5);
    let t = targets(gpu, pairs);
    model.train_step(&mut opt, &x, &t, 0).unwrap(); // warm-up: pipelines, pool
    gpu.reset_peak_memory();
    let dispatches_before = gpu.dispatch_count();
    let start = Instant::now();
    for s in 0..steps {
        model.train_step(&mut opt, &x, &t, s as u32 + 1).unwrap();
    }
    let train = (steps * pairs) as f64 / start.elapsed().as_secs_f64();
    let dispatches = (gpu.dispatch_count() - dispatches_before) / steps as u64;
    let peak = gpu.memory_in_use().1 as f64 / 1048576.0;
    model.predict(&x).unwrap();
    let start = Instant::now();
    for _ in 0..steps {
        model.predict(&x).unwrap();
    }
    let infer = (steps * pairs) as f64 / start.elapsed().as_secs_f64();
    println!("model={label} size={} pairs={pairs} train_pairs_s={train:.3} infer_pairs_s={infer:.3} peak_mib={peak:.0} dispatches_per_step={dispatches}", cfg.input);
    (model, train, infer)
}

/// Training throughput of `count` data-parallel replicas, each step's shares uploaded from
/// the host as the training loop does.
fn replica_case(gpu: &Gpu, label: &str, cfg: ModelConfig, pairs: usize, count: usize, steps: usize) {
    let model = Model::new(gpu, cfg, Init::Xavier, 1).unwrap();
    let opt = Optimizer::new(
        OptimizerConfig { kind: OptimizerKind::Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8 }, schedule: StepSchedule::constant(1e-5), weight_decay: 0.01, xyz_decay: true },
        model.specs.len(),
    );
    let mut replicas = Replicas::new(Replica { gpu: gpu.clone(), model, opt }, count).unwrap();
    let per_image = 3 * cfg.input * cfg.input;
    let host: Vec<f32> = (0..2 * pairs * per_image).map(|i| ((i * 7919) % 255) as f32 - 127.0).collect();
    let inputs = |g: &Gpu, r: std::ops::Range<usize>| {
        let n = r.len();
        let images = [&host[r.start * per_image..r.end * per_image], &host[(pairs + r.start) * per_image..(pairs + r.end) * per_image]].concat();
        Ok((Tensor::from_slice(g, &[2 * n, 3, cfg.input, cfg.input], &images)?, targets(g, n)))
    };
    replicas.train_step(pairs, 0, inputs).unwrap(); // warm-up
    let start = Instant::now();
    for s in 0..steps {
        replicas.train_step(pairs, s as u32 + 1, inputs).unwrap();
    }
    let train = (steps * pairs) as f64 / start.elapsed().as_secs_f64();
    println!("model={label} size={} pairs={pairs} replicas={count} train_pairs_s={train:.3}", cfg.input);
}

/// What `train` does on a CPU adapter: a replica per core (at most one per pair), one
/// lavapipe thread each. Only devices opened after this get one thread, so the one-device
/// cases before it keep lavapipe's default.
fn replicas_per_core(label: &str, cfg: ModelConfig, pairs: usize, steps: usize) {
    rpnet_gpu::gpu::one_cpu_thread_per_device();
    let count = rpnet_gpu::workers::default_count().min(pairs);
    replica_case(&Gpu::new(None).expect("a GPU adapter"), label, cfg, pairs, count, steps);
}

/// PyTorch's figures for the same network (`scripts/torch_rpnet.py`): (train, inference)
/// pairs/s, or why there are none.
fn pytorch_pairs_per_s(size: usize, pairs: usize, threads: usize) -> Result<(f64, f64), String> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let script = root.join("scripts/torch_rpnet.py");
    let python = std::env::var("RPNET_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = std::process::Command::new(&python)
        .arg(&script)
        .args([size.to_string(), pairs.to_string(), threads.to_string()])
        .output()
        .map_err(|e| format!("{python}: {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!("{python} {} failed: {}", script.display(), err.lines().last().unwrap_or("")));
    }
    parse_torch_line(&text).ok_or_else(|| format!("no figures in its output {:?}", text.trim()))
}

/// "... = 5.08 pairs/s; inference 11.80 pairs/s" -> (5.08, 11.80).
fn parse_torch_line(text: &str) -> Option<(f64, f64)> {
    let line = text.lines().find(|l| l.contains("pairs/s; inference"))?;
    let train = line.split(" = ").nth(1)?.split_whitespace().next()?.parse().ok()?;
    let infer = line.split("inference ").nth(1)?.split_whitespace().next()?.parse().ok()?;
    Some((train, infer))
}

/// PyTorch's figures for the full network with `pairs` pairs at 224, on as many threads as
/// this machine's workers; measured before our device opens (as a child of a process that
/// holds a lavapipe device, its training step ran at half its own speed, 2.5-4.0 against 5.4
/// pairs/s, with most of its time in the kernel).
fn pytorch_first(pairs: usize) -> (usize, Result<(f64, f64), String>) {
    let threads = rpnet_gpu::workers::default_count();
    (threads, pytorch_pairs_per_s(224, pairs, threads))
}

/// Ours beside PyTorch's (measured by `pytorch_first`).
fn compare_with_pytorch(train: f64, infer: f64, pairs: usize, pytorch: &(usize, Result<(f64, f64), String>)) {
    match pytorch {
        (threads, Ok((t, i))) => {
            println!("pytorch size=224 pairs={pairs} threads={threads} train_pairs_s={t:.3} infer_pairs_s={i:.3}");
            println!("ratio size=224 pairs={pairs} train={:.2} infer={:.2} (ours / PyTorch)", train / t, infer / i);
        }
        (_, Err(why)) => println!("# PyTorch not measured: {why}"),
    }
}

fn print_profile(model: &Model, x: &Tensor, t: &Targets<Tensor>) {
    let start = Instant::now();
    let (_, profile) = model.gradients_profiled(x, t, 0, true).unwrap();
    let total = start.elapsed().as_secs_f64();
    let profile = profile.expect("profiling was on");
    let mut rows: Vec<_> = profile.entries.iter().collect();
    rows.sort_by(|a, b| b.1 .0.total_cmp(&a.1 .0));
    for ((kind, pass), (s, n)) in rows {
        println!("profile kind={} pass={pass} ms={:.1} calls={n}", kind.replace(' ', "_"), s * 1e3);
    }
    for (layer, fwd, bwd) in &profile.layers {
        println!("layer name={} fwd_ms={:.1} bwd_ms={:.1}", layer.replace(' ', "_"), fwd * 1e3, bwd * 1e3);
    }
    println!("profile total_ms={:.0} (forward and backward with a wait after every op)", total * 1e3);
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick_only = args.iter().any(|a| a == "quick");
    // `full-pairs=4,16,64 [steps=N]`: the full network at those batch sizes only
    // (scripts/gpu_check.sh); N timed steps each (default: 64 pairs' worth, 2 to 8).
    if let Some(list) = args.iter().find_map(|a| a.strip_prefix("full-pairs=")) {
        let steps: Option<usize> = args.iter().find_map(|a| a.strip_prefix("steps=")).map(|n| n.parse().expect("steps=N"));
        let gpu = Gpu::new(None).expect("a GPU adapter");
        let a = gpu.adapter();
        println!("# adapter: {} ({}, {}), kernels: {:?}, gemm: {:?}", a.name, a.backend, a.device_type, gpu.profile(), rpnet_gpu::ops::gemm::Schedule::for_gpu(&gpu));
        for pairs in list.split(',').map(|p| p.parse::<usize>().expect("full-pairs=N,N,...")) {
            case(&gpu, "full", ModelConfig::full(Variant::RpNet), pairs, steps.unwrap_or((64 / pairs).clamp(2, 8)));
        }
        return;
    }
    let full4_only = args.iter().any(|a| a == "full4");
    if args.iter().any(|a| a == "demo") {
        // The built-in job's network: input 64, width 1/8, 8 pairs.
        let gpu = Gpu::new(None).expect("a GPU adapter");
        let mut demo = ModelConfig::quick(Variant::RpNet, 64, 0.125);
        demo.dropout = false;
        let (model, _, _) = case(&gpu, "demo", demo, 8, 5);
        print_profile(&model, &random(&gpu, &[16, 3, 64, 64], 100.0, 5), &targets(&gpu, 8));
        if gpu.adapter().device_type == "Cpu" {
            replicas_per_core("demo", demo, 8, 10);
        }
        return;
    }
    let pytorch = (!quick_only).then(|| pytorch_first(4));
    let gpu = Gpu::new(None).expect("a GPU adapter");
    let a = gpu.adapter();
    println!("# adapter: {} ({}, {}), kernels: {:?}, gemm: {:?}", a.name, a.backend, a.device_type, gpu.profile(), rpnet_gpu::ops::gemm::Schedule::for_gpu(&gpu));
    let mut quick = ModelConfig::quick(Variant::RpNet, 112, 0.25);
    quick.dropout = true;
    if !full4_only {
        case(&gpu, "quick", quick, 4, 3);
    }
    if quick_only {
        return;
    }
    let full = ModelConfig::full(Variant::RpNet);
    let (model, train, infer) = case(&gpu, "full", full, 4, 2);
    compare_with_pytorch(train, infer, 4, pytorch.as_ref().expect("measured unless quick"));
    if !full4_only {
        case(&gpu, "full", full, 8, 1);
    }

    // Where the time of one full step (4 pairs) goes.
    print_profile(&model, &random(&gpu, &[8, 3, 224, 224], 100.0, 5), &targets(&gpu, 4));
    if gpu.adapter().device_type == "Cpu" && args.iter().any(|a| a == "replicas") {
        replicas_per_core("full", full, 4, 2);
    }
}
