//! The pipeline cache: one compute pipeline per (shader, entry point, override constants),
//! and the share of new kernels a device compiles while several devices warm up together.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};

/// A WGSL source file, compiled once per device.
pub struct Shader {
    pub name: &'static str,
    pub source: &'static str,
}

/// One entry point of a shader with its override constants (tile sizes, workgroup size).
pub struct Kernel {
    pub shader: &'static Shader,
    pub entry: &'static str,
    pub constants: Vec<(&'static str, f64)>,
}

impl Kernel {
    pub fn new(shader: &'static Shader, entry: &'static str) -> Kernel {
        Kernel { shader, entry, constants: Vec::new() }
    }

    pub fn with(mut self, name: &'static str, value: f64) -> Kernel {
        self.constants.push((name, value));
        self
    }

    pub(crate) fn key(&self) -> String {
        let mut key = format!("{}::{}", self.shader.name, self.entry);
        for (k, v) in &self.constants {
            key.push_str(&format!(" {k}={v}"));
        }
        key
    }
}

#[derive(Default)]
pub(crate) struct PipelineCache {
    modules: HashMap<&'static str, wgpu::ShaderModule>,
    pipelines: HashMap<String, Arc<wgpu::ComputePipeline>>,
}

impl PipelineCache {
    pub(crate) fn len(&self) -> usize {
        self.pipelines.len()
    }

    pub(crate) fn contains(&self, kernel: &Kernel) -> bool {
        self.pipelines.contains_key(&kernel.key())
    }

    pub(crate) fn get(&mut self, device: &wgpu::Device, kernel: &Kernel) -> Arc<wgpu::ComputePipeline> {
        let key = kernel.key();
        if let Some(p) = self.pipelines.get(&key) {
            return p.clone();
        }
        let module = self.modules.entry(kernel.shader.name).or_insert_with(|| {
            let desc = wgpu::ShaderModuleDescriptor {
                label: Some(kernel.shader.name),
                source: wgpu::ShaderSource::Wgsl(kernel.shader.source.into()),
            };
            // The kernels are our own, index only inside bounds they check themselves and
            // have bounded loops, so the runtime checks wgpu would add only cost time
            // (RPNET_SHADER_CHECKS=1 turns them back on to hunt a bug).
            if std::env::var("RPNET_SHADER_CHECKS").as_deref() == Ok("1") {
                device.create_shader_module(desc)
            } else {
                // SAFETY: see above; every kernel guards its own indices and loops.
                unsafe { device.create_shader_module_trusted(desc, wgpu::ShaderRuntimeChecks::unchecked()) }
            }
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(kernel.entry),
            layout: None,
            module,
            entry_point: Some(kernel.entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants: &kernel.constants,
                zero_initialize_workgroup_memory: false,
            },
            cache: None,
        });
        let pipeline = Arc::new(pipeline);
        self.pipelines.insert(key, pipeline.clone());
        pipeline
    }
}

/// The kernels claimed so far by the devices warming up together: each new kernel is
/// compiled by the first of them to meet it. Lavapipe compiles a pipeline when it first runs,
/// on the device's one queue thread, and Mesa's shader cache then hands the compiled code to
/// any other device of the process that asks for the same pipeline.
#[derive(Clone, Default)]
pub struct CompileClaims(Arc<Mutex<HashSet<String>>>);

/// What a warming-up device does with a dispatch.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum WarmUpTurn {
    /// Run it: another thread's work.
    Run,
    /// Run it and wait until it has run: a kernel this device has just claimed, so that
    /// while it compiles, the other devices go on and claim the next ones.
    Compile,
    /// Skip it: compiled here already or claimed by another device (the warm-up's results
    /// are thrown away, so only compiling is worth its time).
    Skip,
}

/// One device's part in a warm-up (`Gpu::share_compiles`).
pub(crate) struct CompileShare {
    /// The warm-up's thread: dispatches from other threads (other work on a shared device)
    /// are not its own and run as always.
    thread: std::thread::ThreadId,
    claims: CompileClaims,
}

impl CompileShare {
    pub(crate) fn new(claims: &CompileClaims) -> CompileShare {
        CompileShare { thread: std::thread::current().id(), claims: claims.clone() }
    }

    /// The turn of a dispatch of `kernel`; `compiled` says whether this device has its pipeline.
    pub(crate) fn turn(&self, kernel: &Kernel, compiled: bool) -> WarmUpTurn {
        if std::thread::current().id() != self.thread {
            return WarmUpTurn::Run;
        }
        // A kernel claimed before, by another device or by this one (then compiled here),
        // is skipped every time after.
        if !compiled && self.claims.0.lock().unwrap().insert(kernel.key()) {
            WarmUpTurn::Compile
        } else {
            WarmUpTurn::Skip
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    static SHADER: Shader = Shader { name: "test", source: "" };

    #[test]
    fn the_first_device_to_meet_a_kernel_compiles_it() {
        let kernels: Vec<Kernel> = (0..4).map(|i| Kernel::new(&SHADER, "entry").with("N", i as f64)).collect();
        let claims = CompileClaims::default();
        let (first, second) = (CompileShare::new(&claims), CompileShare::new(&claims));
        assert_eq!(first.turn(&kernels[0], false), WarmUpTurn::Compile);
        assert_eq!(second.turn(&kernels[0], false), WarmUpTurn::Skip);
        assert_eq!(second.turn(&kernels[1], false), WarmUpTurn::Compile);
        assert_eq!(second.turn(&kernels[2], false), WarmUpTurn::Compile);
        assert_eq!(first.turn(&kernels[1], false), WarmUpTurn::Skip);
        assert_eq!(first.turn(&kernels[3], false), WarmUpTurn::Compile);
        // A kernel left to another device stays skipped here, and so does one compiled here.
        assert_eq!(second.turn(&kernels[0], false), WarmUpTurn::Skip);
        assert_eq!(second.turn(&kernels[1], true), WarmUpTurn::Skip);
        // Another thread's dispatches are not the warm-up's.
        std::thread::scope(|s| s.spawn(|| assert_eq!(second.turn(&kernels[3], false), WarmUpTurn::Run)).join().unwrap());
    }
}
