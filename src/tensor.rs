//! Device tensors: a pooled buffer and an NCHW shape, f32 (or u32 for saved indices).

use crate::error::{shape_err, Result};
use crate::gpu::{pool::PooledBuffer, Gpu};
use std::sync::Arc;

#[derive(Clone)]
pub struct Tensor {
    buf: Arc<PooledBuffer>,
    shape: Vec<usize>,
    gpu: Gpu,
}

impl std::fmt::Debug for Tensor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Tensor{:?}", self.shape)
    }
}

pub fn numel(shape: &[usize]) -> usize {
    shape.iter().product()
}

impl Tensor {
    /// A tensor whose contents are whatever the pooled buffer held: only for outputs that a
    /// kernel overwrites completely.
    pub fn uninit(gpu: &Gpu, shape: &[usize]) -> Result<Tensor> {
        let bytes = (numel(shape) * 4) as u64;
        gpu.check_fits(|| format!("tensor {shape:?}"), bytes)?;
        Ok(Tensor { buf: Arc::new(gpu.alloc(bytes)), shape: shape.to_vec(), gpu: gpu.clone() })
    }

    pub fn zeros(gpu: &Gpu, shape: &[usize]) -> Result<Tensor> {
        let t = Tensor::uninit(gpu, shape)?;
        gpu.clear(t.buffer());
        Ok(t)
    }

    /// An f64 array (the reference's numbers) rounded to f32 and uploaded.
    pub fn from_f64(gpu: &Gpu, shape: &[usize], data: &[f64]) -> Result<Tensor> {
        Tensor::from_slice(gpu, shape, &data.iter().map(|&v| v as f32).collect::<Vec<_>>())
    }

    pub fn from_slice(gpu: &Gpu, shape: &[usize], data: &[f32]) -> Result<Tensor> {
        if numel(shape) != data.len() {
            return shape_err("upload", format!("shape {shape:?} holds {} values, got {}", numel(shape), data.len()));
        }
        let t = Tensor::uninit(gpu, shape)?;
        gpu.write_bytes(t.buffer(), bytemuck::cast_slice(data));
        Ok(t)
    }

    pub fn from_u32(gpu: &Gpu, shape: &[usize], data: &[u32]) -> Result<Tensor> {
        if numel(shape) != data.len() {
            return shape_err("upload", format!("shape {shape:?} holds {} values, got {}", numel(shape), data.len()));
        }
        let t = Tensor::uninit(gpu, shape)?;
        gpu.write_bytes(t.buffer(), bytemuck::cast_slice(data));
        Ok(t)
    }

    pub fn to_vec(&self) -> Result<Vec<f32>> {
        let bytes = self.gpu.read_bytes(self.buffer(), (self.numel() * 4) as u64)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// A copy on another device, through the host.
    pub fn to_device(&self, gpu: &Gpu) -> Result<Tensor> {
        Tensor::from_slice(gpu, &self.shape, &self.to_vec()?)
    }

    /// Reads tensors of one device back with a single wait (each `to_vec` waits on its own).
    pub fn read_all(tensors: &[&Tensor]) -> Result<Vec<Vec<f32>>> {
        let Some(first) = tensors.first() else { return Ok(Vec::new()) };
        if let Some(other) = tensors.iter().find(|t| !t.gpu.same_device(&first.gpu)) {
            return shape_err("read_all", format!("tensors on two devices ({:?} and {:?})", first.gpu, other.gpu));
        }
        let sources: Vec<(&wgpu::Buffer, u64)> = tensors.iter().map(|t| (t.buffer(), (t.numel() * 4) as u64)).collect();
        Ok(first.gpu.read_many(&sources)?.iter().map(|b| bytemuck::pod_collect_to_vec(b)).collect())
    }

    pub fn to_vec_u32(&self) -> Result<Vec<u32>> {
        let bytes = self.gpu.read_bytes(self.buffer(), (self.numel() * 4) as u64)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// The single value of a one-element tensor (a loss).
    pub fn scalar(&self) -> Result<f32> {
        if self.numel() != 1 {
            return shape_err("scalar", format!("tensor {:?} is not a scalar", self.shape));
        }
        Ok(self.to_vec()?[0])
    }

    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    pub fn numel(&self) -> usize {
        numel(&self.shape)
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }

    pub fn buffer(&self) -> &wgpu::Buffer {
        self.buf.raw()
    }

    /// The same storage under another shape with the same element count.
    pub fn reshape(&self, shape: &[usize]) -> Result<Tensor> {
        if numel(shape) != self.numel() {
            return shape_err("reshape", format!("{:?} ({} values) to {shape:?}", self.shape, self.numel()));
        }
        Ok(Tensor { buf: self.buf.clone(), shape: shape.to_vec(), gpu: self.gpu.clone() })
    }

    /// A new tensor with the same contents.
    pub fn deep_copy(&self) -> Result<Tensor> {
        let t = Tensor::uninit(&self.gpu, &self.shape)?;
        self.gpu.copy(self.buffer(), 0, t.buffer(), 0, (self.numel() * 4) as u64);
        Ok(t)
    }

    /// Whether two handles share one buffer.
    pub fn same_storage(&self, other: &Tensor) -> bool {
        Arc::ptr_eq(&self.buf, &other.buf)
    }
}
