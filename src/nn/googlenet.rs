//! GoogLeNet in Caffe's bvlc_googlenet layout, as PoseNet uses it, and the RPNet variants on
//! top. Written once against `Backend`, so the same definition gives the parameter list
//! (`Shapes`), runs on the GPU with gradients (`backend::Gpu`) and in f64 on the CPU
//! (`Reference`).
//!
//! Parameters are named by their Caffe layer with `.weight` / `.bias` (`conv1/7x7_s2.weight`,
//! `inception_3a/3x3_reduce.bias`, `cls3_fc_pose.weight`, ...), weights in OIHW (convolution)
//! or (out, in) (fully connected) layout.

use super::backend::{Backend, ParamSpec, Shapes};
use crate::error::{shape_err, Result};
use crate::ops::conv::Conv2d;
use crate::ops::lrn::Lrn;
use crate::ops::pool::Pool2d;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Variant {
    /// One branch regressing absolute poses (the baseline); relative pose from the module.
    PoseNet,
    /// Two weight-sharing branches, the relative-pose module on every head, relative loss.
    RpNet,
    /// RPNet plus PoseNet's absolute losses on both branches.
    RpNetPlus,
    /// Branch features concatenated and regressed by fully connected layers.
    RpNetFc,
}

impl Variant {
    pub fn parse(s: &str) -> Option<Variant> {
        match s.to_ascii_lowercase().as_str() {
            "posenet" => Some(Variant::PoseNet),
            "rpnet" => Some(Variant::RpNet),
            "rpnet+" | "rpnetplus" => Some(Variant::RpNetPlus),
            "rpnetfc" => Some(Variant::RpNetFc),
            _ => None,
        }
    }

    /// The paper's name.
    pub fn paper_name(self) -> &'static str {
        match self {
            Variant::PoseNet => "PoseNet",
            Variant::RpNet => "RPNet",
            Variant::RpNetPlus => "RPNet+",
            Variant::RpNetFc => "RPNetFC",
        }
    }

    /// A name for files and folders ("rpnetplus" for RPNet+).
    pub fn file_name(self) -> String {
        self.paper_name().to_ascii_lowercase().replace('+', "plus")
    }
}

/// Every variant, in the paper's order.
pub const ALL_VARIANTS: [Variant; 4] = [Variant::PoseNet, Variant::RpNet, Variant::RpNetPlus, Variant::RpNetFc];

/// RPNetFC's head: the paper's (branch output 256, two FC 128) or the authors' code's
/// (branch output 2048, concatenated [second, first], one FC 128).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum FcForm {
    Paper,
    AuthorsCode,
}

/// Loss weights. Relative and absolute terms: weight_t * ||T_hat - T|| + weight_q * ||q_hat - q||.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LossWeights {
    /// Weight of each auxiliary head's loss (the main head has 1).
    pub aux: f32,
    pub rel_t: f32,
    pub rel_q: f32,
    pub abs_t: f32,
    pub abs_q: f32,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModelConfig {
    pub variant: Variant,
    /// Square input size (224 for the full network).
    pub input: usize,
    /// Channel width factor (1 for the full network).
    pub width: f64,
    /// The two auxiliary pose heads at 4a and 4d (not used by RPNetFC).
    pub aux_heads: bool,
    /// Dropout as in GoogLeNet / PoseNet (0.7 on aux heads, 0.4 and 0.5 on the main head).
    pub dropout: bool,
    pub fc_form: FcForm,
    pub weights: LossWeights,
    /// The length, in metres, of one unit of the network's position outputs: the loss
    /// compares positions and translations divided by it, and every reader of a
    /// prediction multiplies them back (`experiment::evaluate::predict_relative`, the ONNX
    /// graph). 1 (metres) unless the recipe sets it from the scene's scale. Older configs
    /// lack it: 1.
    #[serde(default = "metre", skip_serializing_if = "is_metre")]
    pub position_unit_m: f64,
}

fn metre() -> f64 {
    1.0
}

fn is_metre(v: &f64) -> bool {
    *v == 1.0
}

impl ModelConfig {
    /// The paper's network and the authors' loss weights (docs/REFERENCE.md).
    pub fn full(variant: Variant) -> ModelConfig {
        let weights = match variant {
            Variant::PoseNet => LossWeights { aux: 0.3, rel_t: 0.0, rel_q: 0.0, abs_t: 1.0, abs_q: 100.0 },
            Variant::RpNet => LossWeights { aux: 0.3, rel_t: 1.0, rel_q: 1.0, abs_t: 0.0, abs_q: 0.0 },
            Variant::RpNetPlus => LossWeights { aux: 0.3, rel_t: 10.0, rel_q: 100.0, abs_t: 1.0, abs_q: 1.0 },
            Variant::RpNetFc => LossWeights { aux: 0.0, rel_t: 1.0, rel_q: 10.0, abs_t: 0.0, abs_q: 0.0 },
        };
        ModelConfig { variant, input: 224, width: 1.0, aux_heads: variant != Variant::RpNetFc, dropout: true, fc_form: FcForm::Paper, weights, position_unit_m: 1.0 }
    }

    /// A small network for tests and a quick demo on a CPU adapter.
    pub fn quick(variant: Variant, input: usize, width: f64) -> ModelConfig {
        ModelConfig { input, width, ..ModelConfig::full(variant) }
    }

    fn ch(&self, c: usize) -> usize {
        ((c as f64 * self.width).round() as usize).max(1)
    }

    /// Images per pair the network reads (PoseNet reads both images as separate samples).
    pub fn is_siamese(&self) -> bool {
        self.variant != Variant::PoseNet
    }
}

/// What the loss compares against: absolute poses of the 2B images (first images, then
/// second images) and the B relative poses.
pub struct Targets<T> {
    pub abs_c: T,
    pub abs_q: T,
    pub rel_t: T,
    pub rel_q: T,
}

/// A trunk's pooled features and the auxiliary heads it passed on the way.
type Trunk<T> = (T, Vec<Head<T>>);

/// The training loss and its named terms.
pub type LossTerms<T> = (T, Vec<(String, T)>);

/// A pose head's output for all images: positions [N,3], quaternions [N,4], and its weight.
pub struct Head<T> {
    pub name: &'static str,
    pub xyz: T,
    pub wpqr: T,
    pub weight: f32,
}

struct Net<'a, B: Backend> {
    b: &'a mut B,
    cfg: &'a ModelConfig,
    seed: u32,
    dropouts: u32,
}

impl<B: Backend> Net<'_, B> {
    /// Profile scope: the block a layer belongs to (`inception_4b`, `cls1`, `conv2`, ...).
    fn scope(&mut self, name: &str) {
        let block = name.split(['/', '_']).next().unwrap_or(name);
        let block = if block == "inception" { name.split('/').next().unwrap_or(name) } else { block };
        self.b.scope(block);
    }

    fn conv_relu(&mut self, name: &str, x: &B::T, out: usize, k: usize, stride: usize, pad: usize) -> Result<B::T> {
        self.scope(name);
        let c = self.b.shape(x)[1];
        let w = self.b.param(&format!("{name}.weight"), &[out, c, k, k], true)?;
        let bias = self.b.param(&format!("{name}.bias"), &[out], false)?;
        self.b.conv_relu(x, &w, &bias, Conv2d { stride, pad })
    }

    fn fc(&mut self, name: &str, x: &B::T, out: usize, relu: bool) -> Result<B::T> {
        self.scope(name);
        let s = self.b.shape(x);
        let inputs: usize = s[1..].iter().product();
        let w = self.b.param(&format!("{name}.weight"), &[out, inputs], true)?;
        let bias = self.b.param(&format!("{name}.bias"), &[out], false)?;
        if relu {
            self.b.linear_relu(x, &w, &bias)
        } else {
            self.b.linear(x, &w, &bias)
        }
    }

    fn dropout(&mut self, x: &B::T, p: f32) -> Result<B::T> {
        self.dropouts += 1;
        if !self.cfg.dropout {
            return Ok(x.clone());
        }
        self.b.dropout(x, p, self.seed.wrapping_mul(2654435761).wrapping_add(self.dropouts))
    }

    /// An inception module: 1x1 | 1x1 -> 3x3 | 1x1 -> 5x5 | 3x3 max pool -> 1x1, concatenated.
    fn inception(&mut self, name: &str, x: &B::T, c: [usize; 6]) -> Result<B::T> {
        let c = c.map(|v| self.cfg.ch(v));
        let b1 = self.conv_relu(&format!("{name}/1x1"), x, c[0], 1, 1, 0)?;
        let r3 = self.conv_relu(&format!("{name}/3x3_reduce"), x, c[1], 1, 1, 0)?;
        let b2 = self.conv_relu(&format!("{name}/3x3"), &r3, c[2], 3, 1, 1)?;
        let r5 = self.conv_relu(&format!("{name}/5x5_reduce"), x, c[3], 1, 1, 0)?;
        let b3 = self.conv_relu(&format!("{name}/5x5"), &r5, c[4], 5, 1, 2)?;
        self.scope(name);
        let pooled = self.b.max_pool(x, Pool2d::new(3, 1, 1))?;
        let b4 = self.conv_relu(&format!("{name}/pool_proj"), &pooled, c[5], 1, 1, 0)?;
        self.b.concat(&[&b1, &b2, &b3, &b4])
    }

    /// An auxiliary pose head (at 4a and 4d): average pool 5x5/3 (global on small maps),
    /// 1x1 conv 128, FC 1024, dropout 0.7, then xyz and wpqr.
    fn aux_head(&mut self, name: &'static str, x: &B::T) -> Result<Head<B::T>> {
        self.b.scope(name);
        let h = self.b.shape(x)[2];
        let pool = if h >= 5 { Pool2d::new(5, 3, 0) } else { Pool2d::new(h, 1, 0) };
        let p = self.b.avg_pool(x, pool)?;
        let r = self.conv_relu(&format!("{name}_reduction_pose"), &p, self.cfg.ch(128), 1, 1, 0)?;
        let f = self.fc(&format!("{name}_fc_pose"), &r, self.cfg.ch(1024), true)?;
        let f = self.dropout(&f, 0.7)?;
        let xyz = self.fc(&format!("{name}_fc_xyz"), &f, 3, false)?;
        let wpqr = self.fc(&format!("{name}_fc_wpqr"), &f, 4, false)?;
        Ok(Head { name, xyz, wpqr, weight: self.cfg.weights.aux })
    }

    /// The GoogLeNet trunk up to the global average pool, with the auxiliary heads.
    fn branch(&mut self, images: &B::T) -> Result<Trunk<B::T>> {
        let cfg = *self.cfg;
        let mut heads = Vec::new();
        let x = self.conv_relu("conv1/7x7_s2", images, cfg.ch(64), 7, 2, 3)?;
        self.b.scope("pool1+norm1");
        let x = self.b.max_pool(&x, Pool2d::new(3, 2, 0))?;
        let x = self.b.lrn(&x, Lrn::default())?;
        let x = self.conv_relu("conv2/3x3_reduce", &x, cfg.ch(64), 1, 1, 0)?;
        let x = self.conv_relu("conv2/3x3", &x, cfg.ch(192), 3, 1, 1)?;
        self.b.scope("norm2+pool2");
        let x = self.b.lrn(&x, Lrn::default())?;
        let x = self.b.max_pool(&x, Pool2d::new(3, 2, 0))?;
        let x = self.inception("inception_3a", &x, [64, 96, 128, 16, 32, 32])?;
        let x = self.inception("inception_3b", &x, [128, 128, 192, 32, 96, 64])?;
        self.b.scope("pool3");
        let x = self.b.max_pool(&x, Pool2d::new(3, 2, 0))?;
        let x = self.inception("inception_4a", &x, [192, 96, 208, 16, 48, 64])?;
        if cfg.aux_heads {
            heads.push(self.aux_head("cls1", &x)?);
        }
        let x = self.inception("inception_4b", &x, [160, 112, 224, 24, 64, 64])?;
        let x = self.inception("inception_4c", &x, [128, 128, 256, 24, 64, 64])?;
        let x = self.inception("inception_4d", &x, [112, 144, 288, 32, 64, 64])?;
        if cfg.aux_heads {
            heads.push(self.aux_head("cls2", &x)?);
        }
        let x = self.inception("inception_4e", &x, [256, 160, 320, 32, 128, 128])?;
        self.b.scope("pool4");
        let x = self.b.max_pool(&x, Pool2d::new(3, 2, 0))?;
        let x = self.inception("inception_5a", &x, [256, 160, 320, 32, 128, 128])?;
        let x = self.inception("inception_5b", &x, [384, 192, 384, 48, 128, 128])?;
        let h = self.b.shape(&x)[2];
        self.b.scope("pool5");
        let x = self.b.avg_pool(&x, Pool2d::new(h, 1, 0))?; // 7x7 at 224: global
        let x = self.dropout(&x, 0.4)?;
        Ok((x, heads))
    }

    /// PoseNet's main head: FC 2048, dropout 0.5, xyz and wpqr.
    fn main_head(&mut self, features: &B::T) -> Result<Head<B::T>> {
        let f = self.fc("cls3_fc_pose", features, self.cfg.ch(2048), true)?;
        let f = self.dropout(&f, 0.5)?;
        let xyz = self.fc("cls3_fc_xyz", &f, 3, false)?;
        let wpqr = self.fc("cls3_fc_wpqr", &f, 4, false)?;
        Ok(Head { name: "cls3", xyz, wpqr, weight: 1.0 })
    }
}

/// The forward pass: every pose head for the images, or for RPNetFC the regressed relative
/// pose as one head (its xyz / wpqr are T12 / q12).
pub fn heads<B: Backend>(b: &mut B, cfg: &ModelConfig, images: &B::T, seed: u32) -> Result<Vec<Head<B::T>>> {
    let s = b.shape(images);
    if s.len() != 4 || s[1] != 3 || s[2] != cfg.input || s[3] != cfg.input {
        return shape_err("model", format!("images {s:?}, the network takes [N, 3, {0}, {0}]", cfg.input));
    }
    if cfg.is_siamese() && s[0] % 2 != 0 {
        return shape_err("model", format!("{} images: a Siamese batch holds the first images, then the second ones", s[0]));
    }
    let mut net = Net { b, cfg, seed, dropouts: 0 };
    let (features, mut heads) = net.branch(images)?;
    if cfg.variant != Variant::RpNetFc {
        heads.push(net.main_head(&features)?);
        return Ok(heads);
    }
    let pairs = s[0] / 2;
    let (reduced, hidden_layers) = match cfg.fc_form {
        FcForm::Paper => (cfg.ch(256), 2),
        FcForm::AuthorsCode => (cfg.ch(2048), 1),
    };
    let f = net.fc("cls3_fc_pose", &features, reduced, true)?;
    let (fa, fb) = (net.b.slice_batch(&f, 0, pairs)?, net.b.slice_batch(&f, pairs, pairs)?);
    let mut x = match cfg.fc_form {
        FcForm::Paper => net.b.concat(&[&fa, &fb])?,
        FcForm::AuthorsCode => net.b.concat(&[&fb, &fa])?,
    };
    for i in 1..=hidden_layers {
        x = net.fc(&format!("rpnet_fc{i}"), &x, cfg.ch(128), true)?;
    }
    let xyz = net.fc("rpnet_fc_xyz", &x, 3, false)?;
    let wpqr = net.fc("rpnet_fc_wpqr", &x, 4, false)?;
    heads.push(Head { name: "rpnet_fc", xyz, wpqr, weight: 1.0 });
    Ok(heads)
}

/// The training loss and its named terms (one per head and kind).
pub fn loss<B: Backend>(b: &mut B, cfg: &ModelConfig, images: &B::T, t: &Targets<B::T>, seed: u32) -> Result<LossTerms<B::T>> {
    let hs = heads(b, cfg, images, seed)?;
    b.scope("relative pose + loss");
    let w = cfg.weights;
    let n = b.shape(images)[0];
    let mut terms = Vec::new();
    for h in &hs {
        match cfg.variant {
            Variant::PoseNet => {
                terms.push((format!("{}_abs", h.name), b.pose_loss(&h.xyz, &h.wpqr, &t.abs_c, &t.abs_q, w.abs_q / w.abs_t, h.weight * w.abs_t)?));
            }
            Variant::RpNet | Variant::RpNetPlus => {
                let pairs = n / 2;
                let (ca, cb) = (b.slice_batch(&h.xyz, 0, pairs)?, b.slice_batch(&h.xyz, pairs, pairs)?);
                let (qa, qb) = (b.slice_batch(&h.wpqr, 0, pairs)?, b.slice_batch(&h.wpqr, pairs, pairs)?);
                let (rt, rq) = b.relative_pose(&ca, &qa, &cb, &qb)?;
                terms.push((format!("{}_rel", h.name), b.pose_loss(&rt, &rq, &t.rel_t, &t.rel_q, w.rel_q / w.rel_t, h.weight * w.rel_t)?));
                if cfg.variant == Variant::RpNetPlus {
                    terms.push((format!("{}_abs", h.name), b.pose_loss(&h.xyz, &h.wpqr, &t.abs_c, &t.abs_q, w.abs_q / w.abs_t, h.weight * w.abs_t)?));
                }
            }
            Variant::RpNetFc => {
                terms.push((format!("{}_rel", h.name), b.pose_loss(&h.xyz, &h.wpqr, &t.rel_t, &t.rel_q, w.rel_q / w.rel_t, w.rel_t)?));
            }
        }
    }
    let mut total = terms[0].1.clone();
    for (_, v) in &terms[1..] {
        total = b.add(&total, v)?;
    }
    Ok((total, terms))
}

/// The largest activation of one training batch of `pairs` pairs: (elements, layer).
pub fn largest_activation(cfg: &ModelConfig, pairs: usize) -> Result<(usize, String)> {
    let mut shapes = Shapes::default();
    let n = 2 * pairs; // PoseNet too reads both images of each pair
    heads(&mut shapes, cfg, &vec![n, 3, cfg.input, cfg.input], 0)?;
    Ok(shapes.largest_activation)
}

/// The network's parameters, in definition order.
pub fn parameter_specs(cfg: &ModelConfig) -> Result<Vec<ParamSpec>> {
    let mut shapes = Shapes::default();
    let n = if cfg.is_siamese() { 2 } else { 1 };
    heads(&mut shapes, cfg, &vec![n, 3, cfg.input, cfg.input], 0)?;
    Ok(shapes.params)
}
