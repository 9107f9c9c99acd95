//! The device: adapter choice, real limits, a buffer pool, a pipeline cache and one pending
//! command encoder that every op records into. Nothing is submitted until a read-back (or
//! an explicit `flush`) needs it, so a training step becomes a handful of submissions.

mod adapter;
mod pipelines;
pub(crate) mod pool;

pub use adapter::{list_adapters, AdapterSummary};
pub use pipelines::{CompileClaims, Kernel, Shader};

use crate::error::{Error, Result};
use pool::{BufferPool, PooledBuffer};
use std::sync::{Arc, Mutex};

/// Which family of kernels suits the adapter. CPU Vulkan (lavapipe) runs one invocation per
/// SIMD lane and turns barriers into coroutine switches, so register blocking without
/// shared memory wins there; real GPUs want shared-memory tiles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelProfile {
    Registers,
    Tiled,
}

/// Commands (dispatches and copies) recorded before the pending encoder is submitted on its
/// own, so that a long graph does not hold every temporary buffer alive until its end. On a
/// CPU adapter a short encoder also lets the device start on the first commands while the
/// host records the rest (lavapipe's queue thread runs them: 64 rather than 512 trained the
/// built-in job's network a few per cent faster, docs/BENCHMARKS.md); a GPU keeps the long
/// encoder, two submissions per training step of the full network.
const MAX_PENDING_DISPATCHES_CPU: usize = 64;
const MAX_PENDING_DISPATCHES_GPU: usize = 512;

pub(crate) struct GpuInner {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    pub(crate) summary: AdapterSummary,
    pub(crate) limits: wgpu::Limits,
    pub(crate) profile: KernelProfile,
    /// Lanes per subgroup when the adapter has subgroup operations of one fixed size.
    subgroup_lanes: Option<u32>,
    pipelines: Mutex<pipelines::PipelineCache>,
    /// Set while this device warms up beside others (`share_compiles`).
    compile_share: Mutex<Option<pipelines::CompileShare>>,
    pool: Arc<Mutex<BufferPool>>,
    pending: Mutex<Pending>,
    /// MAX_PENDING_DISPATCHES_CPU or _GPU, by the adapter's type.
    max_pending: usize,
    /// Dispatches recorded since the device opened (benchmarks report them per step).
    dispatched: std::sync::atomic::AtomicU64,
}

struct Pending {
    encoder: Option<wgpu::CommandEncoder>,
    dispatches: usize,
}

/// A handle on the device; cheap to clone.
#[derive(Clone)]
pub struct Gpu {
    pub(crate) inner: Arc<GpuInner>,
}

impl Gpu {
    /// Opens the adapter picked by `selector` (index or name substring), else by the
    /// `RPNET_DEVICE` environment variable, else the most capable one.
    pub fn new(selector: Option<&str>) -> Result<Gpu> {
        Gpu::with_profile(selector, None)
    }

    /// As `new`, with the kernel family forced (tests and benchmarks run both on one adapter).
    pub fn with_profile(selector: Option<&str>, forced: Option<KernelProfile>) -> Result<Gpu> {
        let from_env = std::env::var("RPNET_DEVICE").ok();
        let selector = selector.or(from_env.as_deref());
        let instance = adapter::instance();
        let adapters = adapter::enumerate(&instance);
        let all: Vec<AdapterSummary> = adapters.iter().enumerate().map(|(i, a)| adapter::summarize(i, a)).collect();
        let chosen = adapter::choose(adapters, selector)?;
        let info = chosen.get_info();
        let summary = all
            .into_iter()
            .find(|s| s.name == info.name && s.backend == format!("{:?}", info.backend))
            .unwrap_or_else(|| adapter::summarize(0, &chosen));
        // Ask for everything the adapter offers: the defaults cap storage bindings at 128 MiB
        // and workgroup memory at 16 KiB even where the hardware has far more.
        let limits = chosen.limits();
        // Subgroup broadcasts let the CPU kernels share loads between lanes; kernels are
        // written for one subgroup size, so only a fixed size counts. RPNET_SUBGROUPS=0
        // leaves them off (to compare, or to rule them out when hunting a bug).
        let subgroups = chosen.features().contains(wgpu::Features::SUBGROUP)
            && info.subgroup_min_size == info.subgroup_max_size
            && std::env::var("RPNET_SUBGROUPS").as_deref() != Ok("0");
        let subgroup_lanes = subgroups.then_some(info.subgroup_min_size);
        let (device, queue) = pollster::block_on(chosen.request_device(&wgpu::DeviceDescriptor {
            label: Some("rpnet-gpu"),
            required_features: if subgroups { wgpu::Features::SUBGROUP } else { wgpu::Features::empty() },
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::Device(format!("cannot open {}: {e}", info.name)))?;
        let profile = forced.unwrap_or_else(|| match std::env::var("RPNET_KERNELS").ok().as_deref() {
            Some("registers") => KernelProfile::Registers,
            Some("tiled") => KernelProfile::Tiled,
            _ if info.device_type == wgpu::DeviceType::Cpu => KernelProfile::Registers,
            _ => KernelProfile::Tiled,
        });
        Ok(Gpu {
            inner: Arc::new(GpuInner {
                device,
                queue,
                summary,
                limits,
                profile,
                subgroup_lanes,
                pipelines: Mutex::new(pipelines::PipelineCache::default()),
                compile_share: Mutex::new(None),
                pool: Arc::new(Mutex::new(BufferPool::default())),
                pending: Mutex::new(Pending { encoder: None, dispatches: 0 }),
                max_pending: if info.device_type == wgpu::DeviceType::Cpu { MAX_PENDING_DISPATCHES_CPU } else { MAX_PENDING_DISPATCHES_GPU },
                dispatched: std::sync::atomic::AtomicU64::new(0),
            }),
        })
    }

    /// Another device on the same adapter with the same kernel family: each holds its own
    /// queue, so work submitted to two of them runs side by side (data-parallel replicas).
    pub fn sibling(&self) -> Result<Gpu> {
        Gpu::with_profile(Some(&self.inner.summary.index.to_string()), Some(self.inner.profile))
    }

    /// From now until `None`: of this thread's dispatches, only the first of each new kernel
    /// this device claims first among the devices sharing `claims` runs, waited for (so that
    /// a device busy compiling leaves the next kernels to the others); every other dispatch
    /// is skipped, so what the thread computes is meaningless. For a warm-up whose results
    /// are thrown away; other threads' work on the device is untouched; `None` dispatches
    /// everything again.
    pub fn share_compiles(&self, claims: Option<&CompileClaims>) {
        *self.inner.compile_share.lock().unwrap() = claims.map(pipelines::CompileShare::new);
    }

    /// The warm-up's turn (if one is under way) for a dispatch of `kernel`.
    fn warm_up_turn(&self, kernel: &Kernel) -> pipelines::WarmUpTurn {
        match self.inner.compile_share.lock().unwrap().as_ref() {
            Some(share) => share.turn(kernel, self.inner.pipelines.lock().unwrap().contains(kernel)),
            None => pipelines::WarmUpTurn::Run,
        }
    }

    /// Whether two handles name the same device.
    pub fn same_device(&self, other: &Gpu) -> bool {
        Arc::ptr_eq(&self.inner, &other.inner)
    }

    pub fn adapter(&self) -> &AdapterSummary {
        &self.inner.summary
    }

    /// Compute dispatches recorded on this device so far.
    pub fn dispatch_count(&self) -> u64 {
        self.inner.dispatched.load(std::sync::atomic::Ordering::Relaxed)
    }

    pub fn profile(&self) -> KernelProfile {
        self.inner.profile
    }

    /// Lanes per subgroup, when the device runs subgroup operations of one fixed size.
    pub fn subgroup_lanes(&self) -> Option<u32> {
        self.inner.subgroup_lanes
    }

    pub fn limits(&self) -> &wgpu::Limits {
        &self.inner.limits
    }

    pub fn device(&self) -> &wgpu::Device {
        &self.inner.device
    }

    /// The largest storage binding, the cap on any one tensor.
    pub fn max_binding_bytes(&self) -> u64 {
        self.inner.limits.max_storage_buffer_binding_size.min(self.inner.limits.max_buffer_size)
    }

    /// Fails with the limit's name when `bytes` cannot be bound as one storage buffer.
    pub fn check_fits(&self, what: impl FnOnce() -> String, bytes: u64) -> Result<()> {
        let binding = self.inner.limits.max_storage_buffer_binding_size;
        if bytes > binding {
            return Err(Error::TooLarge { what: what(), bytes, limit_name: "max_storage_buffer_binding_size", limit: binding });
        }
        if bytes > self.inner.limits.max_buffer_size {
            return Err(Error::TooLarge {
                what: what(),
                bytes,
                limit_name: "max_buffer_size",
                limit: self.inner.limits.max_buffer_size,
            });
        }
        Ok(())
    }

    pub(crate) fn alloc(&self, bytes: u64) -> PooledBuffer {
        pool::take(&self.inner.pool, &self.inner.device, bytes)
    }

    /// Bytes held by live tensors now, and the most ever held at once.
    pub fn memory_in_use(&self) -> (u64, u64) {
        let pool = self.inner.pool.lock().unwrap();
        (pool.live_bytes, pool.peak_live_bytes)
    }

    pub fn reset_peak_memory(&self) {
        let mut pool = self.inner.pool.lock().unwrap();
        pool.peak_live_bytes = pool.live_bytes;
    }

    /// Frees idle pooled buffers.
    pub fn trim_pool(&self) {
        self.inner.pool.lock().unwrap().trim();
    }

    /// Runs `f` with the pending encoder, creating it when needed; returns how many
    /// commands the encoder now holds.
    pub(crate) fn record(&self, f: impl FnOnce(&mut wgpu::CommandEncoder)) -> usize {
        let mut pending = self.inner.pending.lock().unwrap();
        let encoder = pending.encoder.get_or_insert_with(|| {
            self.inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("ops") })
        });
        f(encoder);
        pending.dispatches += 1;
        pending.dispatches
    }

    /// Records one compute dispatch. `params` go to binding 0 as a uniform; `buffers` are
    /// (binding, buffer) pairs: exactly the bindings the entry point uses.
    pub fn dispatch(&self, kernel: &Kernel, params: &[u32], buffers: &[(u32, &wgpu::Buffer)], workgroups: [u32; 3]) {
        if workgroups.contains(&0) {
            return;
        }
        let turn = self.warm_up_turn(kernel);
        if turn == pipelines::WarmUpTurn::Skip {
            return;
        }
        self.inner.dispatched.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let timed = compile_times_wanted() && !self.inner.pipelines.lock().unwrap().contains(kernel);
        let started = timed.then(|| {
            let _ = self.sync();
            std::time::Instant::now()
        });
        let pipeline = self.inner.pipelines.lock().unwrap().get(&self.inner.device, kernel);
        let timing = started.map(|t| (t, t.elapsed().as_secs_f64()));
        let device = &self.inner.device;
        let mut entries = Vec::with_capacity(buffers.len() + 1);
        let uniform;
        if !params.is_empty() {
            let mut words = params.to_vec();
            words.resize(params.len().div_ceil(4) * 4, 0); // uniform structs round to 16 bytes
            uniform = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("params"),
                size: (words.len() * 4) as u64,
                usage: wgpu::BufferUsages::UNIFORM,
                mapped_at_creation: true,
            });
            uniform
                .slice(..)
                .get_mapped_range_mut()
                .expect("freshly mapped")
                .copy_from_slice(bytemuck::cast_slice(&words));
            uniform.unmap();
            entries.push(wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() });
        }
        for (binding, b) in buffers {
            entries.push(wgpu::BindGroupEntry { binding: *binding, resource: b.as_entire_binding() });
        }
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(kernel.entry),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let pending_dispatches = self.record(|encoder| {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(kernel.entry), timestamp_writes: None });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(workgroups[0], workgroups[1], workgroups[2]);
        });
        if let Some((started, created)) = timing {
            let _ = self.sync();
            eprintln!("first dispatch of {}: {:.2} s ({created:.2} s creating the pipeline)", kernel.key(), started.elapsed().as_secs_f64());
        }
        if turn == pipelines::WarmUpTurn::Compile {
            // A failed wait shows again at the warm-up's own sync.
            let _ = self.sync();
        } else if pending_dispatches >= self.inner.max_pending {
            self.flush();
        }
    }

    /// Submits everything recorded so far (does not wait). The submit happens under the
    /// lock: were it outside, another thread could open and submit a newer encoder first,
    /// and its commands would run before older ones they depend on.
    pub fn flush(&self) {
        let mut pending = self.inner.pending.lock().unwrap();
        pending.dispatches = 0;
        if let Some(encoder) = pending.encoder.take() {
            self.inner.queue.submit([encoder.finish()]);
        }
    }

    /// Submits and waits until the device is idle.
    pub fn sync(&self) -> Result<()> {
        self.flush();
        self.inner
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| Error::Device(format!("waiting for the device: {e}")))
    }

    /// Copies `bytes` of `src` to the host, in program order after everything recorded.
    pub(crate) fn read_bytes(&self, src: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>> {
        Ok(self.read_many(&[(src, bytes)])?.pop().expect("one buffer in, one out"))
    }

    /// Reads several buffers back with one staging buffer and one wait (a read-back costs
    /// a device round trip; a training step on several replicas reads a hundred gradients).
    pub(crate) fn read_many(&self, sources: &[(&wgpu::Buffer, u64)]) -> Result<Vec<Vec<u8>>> {
        let sizes: Vec<u64> = sources.iter().map(|&(_, bytes)| bytes.div_ceil(4) * 4).collect();
        let total: u64 = sizes.iter().sum();
        let staging = self.inner.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: total.max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut offset = 0;
        for (&(src, _), &size) in sources.iter().zip(&sizes) {
            if size > 0 {
                self.record(|enc| enc.copy_buffer_to_buffer(src, 0, &staging, offset, size));
            }
            offset += size;
        }
        self.flush();
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.sync()?;
        rx.recv()
            .map_err(|_| Error::Device("read-back callback never ran".into()))?
            .map_err(|e| Error::Device(format!("mapping a read-back buffer: {e}")))?;
        let view = slice.get_mapped_range().map_err(|e| Error::Device(format!("read-back range: {e}")))?;
        let mut offset = 0;
        let out = sources
            .iter()
            .zip(&sizes)
            .map(|(&(_, bytes), &size)| {
                let part = view[offset as usize..(offset + bytes) as usize].to_vec();
                offset += size;
                part
            })
            .collect();
        drop(view);
        staging.unmap();
        Ok(out)
    }

    /// Writes host data into `dst` through a staging copy recorded in the pending encoder, so
    /// the write lands in program order (a `queue.write_buffer` would jump ahead of work
    /// still waiting in the encoder).
    pub(crate) fn write_bytes(&self, dst: &wgpu::Buffer, data: &[u8]) {
        if data.is_empty() {
            return;
        }
        let size = (data.len() as u64).div_ceil(4) * 4;
        let staging = self.inner.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("upload"),
            size,
            usage: wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: true,
        });
        {
            let mut view = staging.slice(..).get_mapped_range_mut().expect("freshly mapped");
            view.slice(..data.len()).copy_from_slice(data);
        }
        staging.unmap();
        self.record(|enc| enc.copy_buffer_to_buffer(&staging, 0, dst, 0, size));
    }

    pub(crate) fn clear(&self, dst: &wgpu::Buffer) {
        self.record(|enc| enc.clear_buffer(dst, 0, None));
    }

    pub(crate) fn copy(&self, src: &wgpu::Buffer, src_offset: u64, dst: &wgpu::Buffer, dst_offset: u64, bytes: u64) {
        if bytes > 0 {
            self.record(|enc| enc.copy_buffer_to_buffer(src, src_offset, dst, dst_offset, bytes));
        }
    }

    /// How many pipelines have been compiled (a cache test looks at this).
    pub fn pipelines_compiled(&self) -> usize {
        self.inner.pipelines.lock().unwrap().len()
    }

    /// One-dimensional grid over `n` items with `group` invocations per workgroup, folded
    /// into y when x would pass the per-dimension limit. Kernels rebuild the linear index
    /// as `gid.x + gid.y * num_workgroups.x * group`.
    pub fn grid_1d(&self, n: usize, group: u32) -> [u32; 3] {
        let groups = n.div_ceil(group as usize) as u64;
        let max_x = self.inner.limits.max_compute_workgroups_per_dimension as u64;
        if groups <= max_x {
            [groups as u32, 1, 1]
        } else {
            let y = groups.div_ceil(max_x);
            [groups.div_ceil(y) as u32, y as u32, 1]
        }
    }
}

/// A device thread's result (`whose` names the thread); a panic there becomes an error here.
pub(crate) fn joined<T>(worker: std::thread::ScopedJoinHandle<'_, Result<T>>, whose: &str) -> Result<T> {
    worker.join().unwrap_or_else(|_| Err(Error::Device(format!("{whose} panicked"))))
}

/// Runs `work(i, gpus[i])` on every device at once, each on a thread of its own, as a
/// warm-up (`Gpu::share_compiles`): each kernel it meets is compiled by the first device to
/// meet it, and every other dispatch is skipped, so what `work` computes is meaningless and
/// is dropped. Afterwards Mesa's shader cache serves each device the kernels the others
/// compiled. On lavapipe a kernel compiles on its device's one queue thread when it first
/// runs (seconds each for the large ones), so this spreads a first run's compiles over one
/// device per core: for data-parallel replicas before their first step, and for `check`.
pub fn warm_up_together<F>(gpus: &[&Gpu], work: F) -> Result<()>
where
    F: Fn(usize, &Gpu) -> Result<()> + Sync,
{
    let claims = CompileClaims::default();
    let results: Vec<Result<()>> = std::thread::scope(|scope| {
        let workers: Vec<_> = gpus
            .iter()
            .enumerate()
            .map(|(i, gpu)| {
                let (claims, work) = (&claims, &work);
                scope.spawn(move || {
                    gpu.share_compiles(Some(claims));
                    let warmed = work(i, gpu).and_then(|_| gpu.sync());
                    gpu.share_compiles(None);
                    warmed
                })
            })
            .collect();
        workers.into_iter().map(|w| joined(w, "a warm-up thread")).collect()
    });
    results.into_iter().collect()
}

/// Runs every CPU Vulkan (lavapipe) device opened from now on without a worker pool, unless
/// the user set `LP_NUM_THREADS`: lavapipe then runs each dispatch on the device's own queue
/// thread instead of handing it to pool threads and waiting for them (a thread wake-up per
/// dispatch), and data-parallel replicas (one device per core) keep the cores busy.
/// `LP_NUM_THREADS=0` measured a few per cent above the `1` used before (docs/BENCHMARKS.md).
/// Lavapipe reads the variable when an instance enumerates its adapters, so devices opened
/// before are unchanged; call it before the process starts other threads.
pub fn one_cpu_thread_per_device() {
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        std::env::set_var("LP_NUM_THREADS", "0");
    }
}

/// Shared one-per-process device for tests and benches (device creation costs ~100 ms on
/// lavapipe and every test binary would otherwise pay it per test).
pub fn shared() -> Result<Gpu> {
    static SHARED: Mutex<Option<Gpu>> = Mutex::new(None);
    let mut guard = SHARED.lock().unwrap();
    if let Some(g) = guard.as_ref() {
        return Ok(g.clone());
    }
    let g = Gpu::new(None)?;
    *guard = Some(g.clone());
    Ok(g)
}

/// A second shared device on the same adapter running the other kernel family, so tests
/// cover both schedules wherever they run.
pub fn shared_other_profile() -> Result<Gpu> {
    static OTHER: Mutex<Option<Gpu>> = Mutex::new(None);
    let mut guard = OTHER.lock().unwrap();
    if let Some(g) = guard.as_ref() {
        return Ok(g.clone());
    }
    let main = shared()?;
    let other = match main.profile() {
        KernelProfile::Registers => KernelProfile::Tiled,
        KernelProfile::Tiled => KernelProfile::Registers,
    };
    let g = Gpu::with_profile(Some(&main.adapter().index.to_string()), Some(other))?;
    *guard = Some(g.clone());
    Ok(g)
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Gpu({}, {:?})", self.inner.summary.name, self.inner.profile)
    }
}

/// RPNET_COMPILE_TIMES=1: each pipeline's first dispatch on a device is waited for and timed
/// on stderr (creating the pipeline, then its first run, where lavapipe compiles it). A
/// diagnostic: the waits serialise the work they time.
fn compile_times_wanted() -> bool {
    static WANTED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *WANTED.get_or_init(|| std::env::var("RPNET_COMPILE_TIMES").as_deref() == Ok("1"))
}
