//! A buffer pool keyed by size class: training allocates the same shapes every step, so
//! buffers freed by dropped tensors are handed out again instead of re-allocated.
//!
//! Reuse is safe without fences because every use of a buffer (dispatches, uploads as
//! copies, read-back copies) is recorded into the one pending encoder, in program order.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, Weak};

pub(crate) const STORAGE_USAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_SRC)
    .union(wgpu::BufferUsages::COPY_DST);

/// Rounds a request up to its size class: 256-byte steps below 64 KiB, then eight classes
/// per doubling (at most 12.5 % waste).
pub(crate) fn size_class(bytes: u64) -> u64 {
    let bytes = bytes.max(16);
    if bytes <= 65536 {
        return bytes.div_ceil(256) * 256;
    }
    let top = 63 - bytes.leading_zeros() as u64; // 2^top <= bytes
    let step = 1u64 << (top - 3);
    bytes.div_ceil(step) * step
}

#[derive(Default)]
pub(crate) struct BufferPool {
    free: HashMap<u64, Vec<wgpu::Buffer>>,
    pub(crate) live_bytes: u64,
    pub(crate) peak_live_bytes: u64,
    pub(crate) free_bytes: u64,
}

/// A device buffer on loan from the pool; dropping it gives it back.
pub struct PooledBuffer {
    pub(crate) buffer: Option<wgpu::Buffer>,
    pub(crate) class: u64,
    pool: Weak<Mutex<BufferPool>>,
}

impl PooledBuffer {
    pub fn raw(&self) -> &wgpu::Buffer {
        self.buffer.as_ref().expect("buffer present until drop")
    }
}

impl Drop for PooledBuffer {
    fn drop(&mut self) {
        if let (Some(buffer), Some(pool)) = (self.buffer.take(), self.pool.upgrade()) {
            let mut pool = pool.lock().unwrap();
            pool.live_bytes -= self.class;
            pool.free_bytes += self.class;
            pool.free.entry(self.class).or_default().push(buffer);
        }
    }
}

pub(crate) fn take(pool: &Arc<Mutex<BufferPool>>, device: &wgpu::Device, bytes: u64) -> PooledBuffer {
    let class = size_class(bytes);
    let mut guard = pool.lock().unwrap();
    let reused = guard.free.get_mut(&class).and_then(Vec::pop);
    if reused.is_some() {
        guard.free_bytes -= class;
    }
    guard.live_bytes += class;
    guard.peak_live_bytes = guard.peak_live_bytes.max(guard.live_bytes);
    drop(guard);
    let buffer = reused.unwrap_or_else(|| {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("tensor"),
            size: class,
            usage: STORAGE_USAGE,
            mapped_at_creation: false,
        })
    });
    PooledBuffer { buffer: Some(buffer), class, pool: Arc::downgrade(pool) }
}

impl BufferPool {
    /// Releases every idle buffer (e.g. between benchmark cases).
    pub(crate) fn trim(&mut self) {
        self.free.clear();
        self.free_bytes = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::size_class;

    #[test]
    fn size_classes_cover_the_request_and_waste_little() {
        for bytes in [1u64, 255, 256, 257, 65536, 65537, 1 << 20, (1 << 20) + 1, 123_456_789] {
            let c = size_class(bytes);
            assert!(c >= bytes, "{bytes} -> {c}");
            assert!(c.is_multiple_of(16));
            assert!((c as f64) <= (bytes.max(256) as f64) * 1.125 + 256.0, "{bytes} -> {c}");
        }
    }
}
