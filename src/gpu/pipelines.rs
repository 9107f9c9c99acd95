//! The pipeline cache: one compute pipeline per (shader, entry point, override constants).

use std::collections::HashMap;
use std::sync::Arc;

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

    fn key(&self) -> String {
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
