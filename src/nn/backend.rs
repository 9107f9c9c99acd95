//! One network definition, several ways to run it. The model code (googlenet.rs) is
//! written against `Backend`; `Shapes` only follows shapes and collects the parameter list,
//! `Gpu` runs it on the device through the autograd tape, and `Reference` runs it in f64 on
//! the CPU with the reference ops (the oracle the GPU network is tested against); the ONNX
//! exporter (export.rs) walks it to emit a graph.

use crate::autograd::{Tape, Var};
use crate::error::{shape_err, Error, Result};
use crate::ops::conv::{output_hw, Conv2d};
use crate::ops::lrn::Lrn;
use crate::ops::pool::Pool2d;
use crate::tensor::{numel, Tensor};
use std::collections::HashMap;

/// A parameter of the network: its Caffe-style name, OIHW / (out, in) shape, and whether
/// weight decay applies (weights yes, biases no).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamSpec {
    pub name: String,
    pub shape: Vec<usize>,
    pub decays: bool,
}

pub trait Backend {
    type T: Clone;
    fn shape(&self, x: &Self::T) -> Vec<usize>;
    fn param(&mut self, name: &str, shape: &[usize], decays: bool) -> Result<Self::T>;
    fn conv(&mut self, x: &Self::T, w: &Self::T, b: &Self::T, p: Conv2d) -> Result<Self::T>;
    fn linear(&mut self, x: &Self::T, w: &Self::T, b: &Self::T) -> Result<Self::T>;
    fn relu(&mut self, x: &Self::T) -> Result<Self::T>;
    /// Convolution then ReLU; backends that can fuse the two override it.
    fn conv_relu(&mut self, x: &Self::T, w: &Self::T, b: &Self::T, p: Conv2d) -> Result<Self::T> {
        let y = self.conv(x, w, b, p)?;
        self.relu(&y)
    }
    /// Fully connected layer then ReLU; backends that can fuse the two override it.
    fn linear_relu(&mut self, x: &Self::T, w: &Self::T, b: &Self::T) -> Result<Self::T> {
        let y = self.linear(x, w, b)?;
        self.relu(&y)
    }
    fn max_pool(&mut self, x: &Self::T, p: Pool2d) -> Result<Self::T>;
    fn avg_pool(&mut self, x: &Self::T, p: Pool2d) -> Result<Self::T>;
    fn lrn(&mut self, x: &Self::T, p: Lrn) -> Result<Self::T>;
    fn dropout(&mut self, x: &Self::T, p: f32, seed: u32) -> Result<Self::T>;
    fn concat(&mut self, parts: &[&Self::T]) -> Result<Self::T>;
    fn slice_batch(&mut self, x: &Self::T, start: usize, len: usize) -> Result<Self::T>;
    fn relative_pose(&mut self, c1: &Self::T, q1: &Self::T, c2: &Self::T, q2: &Self::T) -> Result<(Self::T, Self::T)>;
    /// weight * sum (||t_hat - t|| + beta ||q_hat - q||), a one-element value.
    fn pose_loss(&mut self, t_hat: &Self::T, q_hat: &Self::T, t: &Self::T, q: &Self::T, beta: f32, weight: f32) -> Result<Self::T>;
    fn add(&mut self, a: &Self::T, b: &Self::T) -> Result<Self::T>;
    /// The layer the following ops belong to (profiling only; most backends ignore it).
    fn scope(&mut self, _layer: &str) {}
}

/// Follows shapes and records every parameter the definition asks for, and the largest
/// activation (a convolution's output) with the layer it belongs to: the tensor that first
/// outgrows a device's binding limit as the batch grows.
#[derive(Default)]
pub struct Shapes {
    pub params: Vec<ParamSpec>,
    pub largest_activation: (usize, String),
    layer: String,
}

impl Backend for Shapes {
    type T = Vec<usize>;
    fn shape(&self, x: &Vec<usize>) -> Vec<usize> {
        x.clone()
    }
    fn param(&mut self, name: &str, shape: &[usize], decays: bool) -> Result<Vec<usize>> {
        if self.params.iter().any(|p| p.name == name) {
            return Err(Error::Tape(format!("parameter {name} defined twice")));
        }
        self.params.push(ParamSpec { name: name.to_string(), shape: shape.to_vec(), decays });
        Ok(shape.to_vec())
    }
    fn conv(&mut self, x: &Vec<usize>, w: &Vec<usize>, _: &Vec<usize>, p: Conv2d) -> Result<Vec<usize>> {
        let (oh, ow) = output_hw(x[2], x[3], w[2], p.stride, p.pad)
            .ok_or_else(|| Error::Shape { op: "conv2d", detail: format!("kernel {w:?} does not fit input {x:?}") })?;
        let out = vec![x[0], w[0], oh, ow];
        if numel(&out) > self.largest_activation.0 {
            self.largest_activation = (numel(&out), self.layer.clone());
        }
        Ok(out)
    }
    fn linear(&mut self, x: &Vec<usize>, w: &Vec<usize>, _: &Vec<usize>) -> Result<Vec<usize>> {
        if numel(&x[1..]) != w[1] {
            return shape_err("linear", format!("input {x:?} into weight {w:?}"));
        }
        Ok(vec![x[0], w[0]])
    }
    fn relu(&mut self, x: &Vec<usize>) -> Result<Vec<usize>> {
        Ok(x.clone())
    }
    fn max_pool(&mut self, x: &Vec<usize>, p: Pool2d) -> Result<Vec<usize>> {
        p.output_shape(x)
    }
    fn avg_pool(&mut self, x: &Vec<usize>, p: Pool2d) -> Result<Vec<usize>> {
        p.output_shape(x)
    }
    fn lrn(&mut self, x: &Vec<usize>, _: Lrn) -> Result<Vec<usize>> {
        Ok(x.clone())
    }
    fn dropout(&mut self, x: &Vec<usize>, _: f32, _: u32) -> Result<Vec<usize>> {
        Ok(x.clone())
    }
    fn concat(&mut self, parts: &[&Vec<usize>]) -> Result<Vec<usize>> {
        let mut s = parts[0].clone();
        s[1] = parts.iter().map(|p| p[1]).sum();
        Ok(s)
    }
    fn slice_batch(&mut self, x: &Vec<usize>, _: usize, len: usize) -> Result<Vec<usize>> {
        let mut s = x.clone();
        s[0] = len;
        Ok(s)
    }
    fn relative_pose(&mut self, c1: &Vec<usize>, q1: &Vec<usize>, _: &Vec<usize>, _: &Vec<usize>) -> Result<(Vec<usize>, Vec<usize>)> {
        Ok((c1.clone(), q1.clone()))
    }
    fn pose_loss(&mut self, _: &Vec<usize>, _: &Vec<usize>, _: &Vec<usize>, _: &Vec<usize>, _: f32, _: f32) -> Result<Vec<usize>> {
        Ok(vec![1])
    }
    fn add(&mut self, a: &Vec<usize>, _: &Vec<usize>) -> Result<Vec<usize>> {
        Ok(a.clone())
    }
    fn scope(&mut self, layer: &str) {
        self.layer = layer.to_string();
    }
}

/// The GPU: every op through the autograd tape; parameters are the tape's leaves.
pub struct Gpu<'a> {
    pub tape: &'a mut Tape,
    pub params: &'a HashMap<String, Var>,
}

impl Backend for Gpu<'_> {
    type T = Var;
    fn shape(&self, x: &Var) -> Vec<usize> {
        x.shape().to_vec()
    }
    fn param(&mut self, name: &str, shape: &[usize], _: bool) -> Result<Var> {
        let v = self.params.get(name).ok_or_else(|| Error::Tape(format!("no parameter {name}")))?;
        if v.shape() != shape {
            return shape_err("param", format!("{name} is {:?} but the network needs {shape:?}", v.shape()));
        }
        Ok(v.clone())
    }
    fn conv(&mut self, x: &Var, w: &Var, b: &Var, p: Conv2d) -> Result<Var> {
        self.tape.conv2d(x, w, Some(b), p)
    }
    fn linear(&mut self, x: &Var, w: &Var, b: &Var) -> Result<Var> {
        self.tape.linear(x, w, Some(b))
    }
    fn relu(&mut self, x: &Var) -> Result<Var> {
        self.tape.relu(x)
    }
    fn conv_relu(&mut self, x: &Var, w: &Var, b: &Var, p: Conv2d) -> Result<Var> {
        self.tape.conv2d_relu(x, w, Some(b), p)
    }
    fn linear_relu(&mut self, x: &Var, w: &Var, b: &Var) -> Result<Var> {
        self.tape.linear_relu(x, w, Some(b))
    }
    fn max_pool(&mut self, x: &Var, p: Pool2d) -> Result<Var> {
        self.tape.max_pool(x, p)
    }
    fn avg_pool(&mut self, x: &Var, p: Pool2d) -> Result<Var> {
        self.tape.avg_pool(x, p)
    }
    fn lrn(&mut self, x: &Var, p: Lrn) -> Result<Var> {
        self.tape.lrn(x, p)
    }
    fn dropout(&mut self, x: &Var, p: f32, seed: u32) -> Result<Var> {
        self.tape.dropout(x, p, seed)
    }
    fn concat(&mut self, parts: &[&Var]) -> Result<Var> {
        self.tape.concat_channels(parts)
    }
    fn slice_batch(&mut self, x: &Var, start: usize, len: usize) -> Result<Var> {
        self.tape.slice_batch(x, start, len)
    }
    fn relative_pose(&mut self, c1: &Var, q1: &Var, c2: &Var, q2: &Var) -> Result<(Var, Var)> {
        self.tape.relative_pose(c1, q1, c2, q2)
    }
    fn pose_loss(&mut self, t_hat: &Var, q_hat: &Var, t: &Var, q: &Var, beta: f32, weight: f32) -> Result<Var> {
        Ok(self.tape.pose_loss(t_hat, q_hat, t.value(), q.value(), beta, weight)?.0)
    }
    fn add(&mut self, a: &Var, b: &Var) -> Result<Var> {
        self.tape.add(a, b)
    }
    fn scope(&mut self, layer: &str) {
        self.tape.set_scope(layer);
    }
}

/// An f64 array with its shape.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    pub data: Vec<f64>,
    pub shape: Vec<usize>,
}

/// The CPU reference: plain f64 loops, forward only (gradients by central differences).
pub struct Reference<'a> {
    pub params: &'a HashMap<String, Array>,
}

fn nchw(x: &Array) -> (usize, usize, usize, usize) {
    (x.shape[0], x.shape[1], x.shape[2], x.shape[3])
}

impl Backend for Reference<'_> {
    type T = Array;
    fn shape(&self, x: &Array) -> Vec<usize> {
        x.shape.clone()
    }
    fn param(&mut self, name: &str, shape: &[usize], _: bool) -> Result<Array> {
        let a = self.params.get(name).ok_or_else(|| Error::Tape(format!("no parameter {name}")))?;
        if a.shape != shape {
            return shape_err("param", format!("{name} is {:?} but the network needs {shape:?}", a.shape));
        }
        Ok(a.clone())
    }
    fn conv(&mut self, x: &Array, w: &Array, b: &Array, p: Conv2d) -> Result<Array> {
        let (batch, c, h, wd) = nchw(x);
        let s = crate::ops::conv::reference::ConvShape { batch, in_channels: c, height: h, width: wd, out_channels: w.shape[0], kernel: w.shape[2], stride: p.stride, pad: p.pad };
        let (oh, ow) = s.out_hw();
        Ok(Array { data: crate::ops::conv::reference::forward(&s, &x.data, &w.data, Some(&b.data)), shape: vec![batch, w.shape[0], oh, ow] })
    }
    fn linear(&mut self, x: &Array, w: &Array, b: &Array) -> Result<Array> {
        let batch = x.shape[0];
        Ok(Array { data: crate::ops::linear::reference::fc_forward(&x.data, &w.data, &b.data, batch, w.shape[1], w.shape[0]), shape: vec![batch, w.shape[0]] })
    }
    fn relu(&mut self, x: &Array) -> Result<Array> {
        Ok(Array { data: crate::ops::elementwise::reference::relu_forward(&x.data), shape: x.shape.clone() })
    }
    fn max_pool(&mut self, x: &Array, p: Pool2d) -> Result<Array> {
        let (b, c, h, w) = nchw(x);
        let s = crate::ops::pool::reference::PoolShape { planes: b * c, height: h, width: w, kernel: p.kernel, stride: p.stride, pad: p.pad, ceil_mode: p.ceil_mode };
        let (oh, ow) = s.out_hw();
        Ok(Array { data: crate::ops::pool::reference::max_forward(&s, &x.data).0, shape: vec![b, c, oh, ow] })
    }
    fn avg_pool(&mut self, x: &Array, p: Pool2d) -> Result<Array> {
        let (b, c, h, w) = nchw(x);
        let s = crate::ops::pool::reference::PoolShape { planes: b * c, height: h, width: w, kernel: p.kernel, stride: p.stride, pad: p.pad, ceil_mode: p.ceil_mode };
        let (oh, ow) = s.out_hw();
        Ok(Array { data: crate::ops::pool::reference::avg_forward(&s, &x.data), shape: vec![b, c, oh, ow] })
    }
    fn lrn(&mut self, x: &Array, p: Lrn) -> Result<Array> {
        let s = crate::ops::lrn::reference::LrnShape {
            batch: x.shape[0],
            channels: x.shape[1],
            plane: numel(&x.shape[2..]),
            size: p.size,
            alpha: p.alpha as f64,
            beta: p.beta as f64,
            k: p.k as f64,
        };
        Ok(Array { data: crate::ops::lrn::reference::forward(&s, &x.data), shape: x.shape.clone() })
    }
    fn dropout(&mut self, x: &Array, p: f32, seed: u32) -> Result<Array> {
        Ok(Array { data: crate::ops::elementwise::reference::dropout(&x.data, p as f64, seed), shape: x.shape.clone() })
    }
    fn concat(&mut self, parts: &[&Array]) -> Result<Array> {
        let (batch, plane) = (parts[0].shape[0], numel(&parts[0].shape[2..]));
        let refs: Vec<(&[f64], usize)> = parts.iter().map(|p| (p.data.as_slice(), p.shape[1])).collect();
        let mut shape = parts[0].shape.clone();
        shape[1] = parts.iter().map(|p| p.shape[1]).sum();
        Ok(Array { data: crate::ops::concat::reference::concat_channels(&refs, batch, plane), shape })
    }
    fn slice_batch(&mut self, x: &Array, start: usize, len: usize) -> Result<Array> {
        let item = numel(&x.shape[1..]);
        let mut shape = x.shape.clone();
        shape[0] = len;
        Ok(Array { data: x.data[start * item..(start + len) * item].to_vec(), shape })
    }
    fn relative_pose(&mut self, c1: &Array, q1: &Array, c2: &Array, q2: &Array) -> Result<(Array, Array)> {
        let (t, q) = crate::ops::pose::reference::relative_forward(&c1.data, &q1.data, &c2.data, &q2.data);
        Ok((Array { data: t, shape: c1.shape.clone() }, Array { data: q, shape: q1.shape.clone() }))
    }
    fn pose_loss(&mut self, t_hat: &Array, q_hat: &Array, t: &Array, q: &Array, beta: f32, weight: f32) -> Result<Array> {
        let terms = crate::ops::pose::reference::loss_terms(&t_hat.data, &q_hat.data, &t.data, &q.data, beta as f64, weight as f64);
        Ok(Array { data: vec![terms.iter().sum()], shape: vec![1] })
    }
    fn add(&mut self, a: &Array, b: &Array) -> Result<Array> {
        Ok(Array { data: a.data.iter().zip(&b.data).map(|(x, y)| x + y).collect(), shape: a.shape.clone() })
    }
}

/// Uploads nothing: a helper for building the GPU backend's parameter map from tensors.
pub fn tape_params(tape: &mut Tape, specs: &[ParamSpec], values: &[Tensor]) -> HashMap<String, Var> {
    specs.iter().zip(values).map(|(s, t)| (s.name.clone(), tape.param(t.clone()))).collect()
}
