//! Adapter enumeration and choice: Vulkan first, then whatever else this build can drive;
//! a user picks by index or by a substring of the name (`--device` or `RPNET_DEVICE`).

use crate::error::{Error, Result};

/// What `rpnet-gpu devices` prints for one adapter.
#[derive(Debug, Clone)]
pub struct AdapterSummary {
    pub index: usize,
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub max_storage_binding: u64,
    pub max_buffer: u64,
    pub max_workgroup_invocations: u32,
    pub max_workgroup_storage: u32,
}

impl std::fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "[{}] {} ({}, {}, driver {}) storage binding {} MiB, buffer {} MiB, workgroup {} invocations / {} KiB",
            self.index,
            self.name,
            self.backend,
            self.device_type,
            if self.driver.is_empty() { "?" } else { &self.driver },
            self.max_storage_binding >> 20,
            self.max_buffer >> 20,
            self.max_workgroup_invocations,
            self.max_workgroup_storage >> 10
        )
    }
}

pub(crate) fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

/// All adapters, Vulkan ones first, in a stable order (the index the user picks by).
pub(crate) fn enumerate(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
    let others = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all() - wgpu::Backends::VULKAN));
    adapters.extend(others.into_iter().filter(|a| a.get_info().backend != wgpu::Backend::Noop));
    adapters
}

pub(crate) fn summarize(index: usize, adapter: &wgpu::Adapter) -> AdapterSummary {
    let info = adapter.get_info();
    let limits = adapter.limits();
    AdapterSummary {
        index,
        name: info.name.clone(),
        backend: format!("{:?}", info.backend),
        device_type: format!("{:?}", info.device_type),
        driver: format!("{} {}", info.driver, info.driver_info).trim().to_string(),
        max_storage_binding: limits.max_storage_buffer_binding_size,
        max_buffer: limits.max_buffer_size,
        max_workgroup_invocations: limits.max_compute_invocations_per_workgroup,
        max_workgroup_storage: limits.max_compute_workgroup_storage_size,
    }
}

/// Lists every adapter this build can see.
pub fn list_adapters() -> Vec<AdapterSummary> {
    let instance = instance();
    enumerate(&instance).iter().enumerate().map(|(i, a)| summarize(i, a)).collect()
}

fn preference(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// Picks an adapter: by `selector` (an index, or a case-insensitive name substring) when given,
/// else the most capable kind (discrete > integrated > virtual > CPU), Vulkan before others.
pub(crate) fn choose(adapters: Vec<wgpu::Adapter>, selector: Option<&str>) -> Result<wgpu::Adapter> {
    if adapters.is_empty() {
        return Err(Error::Device(
            "no GPU adapter found; on Debian install a Vulkan driver, e.g. `apt-get install mesa-vulkan-drivers` (lavapipe)"
                .into(),
        ));
    }
    let names: Vec<String> = adapters.iter().enumerate().map(|(i, a)| format!("[{i}] {}", a.get_info().name)).collect();
    match selector.map(str::trim).filter(|s| !s.is_empty()) {
        Some(sel) => {
            if let Ok(index) = sel.parse::<usize>() {
                let n = adapters.len();
                return adapters.into_iter().nth(index).ok_or_else(|| {
                    Error::NoSuchAdapter(format!("device index {index} out of range: {n} adapter(s): {}", names.join(", ")))
                });
            }
            let wanted = sel.to_lowercase();
            adapters.into_iter().find(|a| a.get_info().name.to_lowercase().contains(&wanted)).ok_or_else(|| {
                Error::NoSuchAdapter(format!("no adapter name contains {sel:?}; adapters: {}", names.join(", ")))
            })
        }
        None => {
            let mut adapters = adapters;
            // Stable sort keeps Vulkan ahead of other backends within one device kind.
            adapters.sort_by_key(|a| preference(a.get_info().device_type));
            Ok(adapters.into_iter().next().expect("non-empty"))
        }
    }
}
