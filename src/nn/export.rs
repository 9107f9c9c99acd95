//! A trained network as a standard ONNX graph (opset 17), written by walking the one
//! network definition (googlenet.rs) with a backend that emits ONNX nodes instead of
//! running kernels: Conv, MaxPool / AveragePool (ceil mode), LRN, Concat, Gemm, Relu, and
//! the relative-pose module in plain arithmetic. The mean image is in the graph (its
//! input is the photo's centre crop, BGR on the 0-255 scale); how to make that crop is in
//! the model's metadata. Training-only parts (auxiliary heads, dropout) are left out.

use super::backend::{Backend, Shapes};
use super::googlenet::{heads, ModelConfig, Variant};
use crate::error::{Error, Result};
use crate::ops::conv::Conv2d;
use crate::ops::lrn::Lrn;
use crate::ops::pool::Pool2d;
use std::collections::{HashMap, HashSet};

/// Which graph to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraphKind {
    /// One branch: a batch of photos in, each camera's absolute pose out (not RPNetFC).
    Branch,
    /// The Siamese model: `pairs` first photos and `pairs` second ones in, the relative
    /// pose of each pair out.
    Siamese { pairs: usize },
}

pub const OPSET: i64 = 17;

/// A value of the graph: its name and shape.
#[derive(Debug, Clone)]
pub struct Value {
    name: String,
    shape: Vec<usize>,
}

enum Attr {
    Int(&'static str, i64),
    Ints(&'static str, Vec<i64>),
    Float(&'static str, f32),
}

struct Node {
    op: &'static str,
    inputs: Vec<String>,
    outputs: Vec<String>,
    attrs: Vec<Attr>,
}

/// The emitting backend: follows shapes with `Shapes`, records nodes and initializers.
struct Emitter<'a> {
    shapes: Shapes,
    params: &'a HashMap<String, (Vec<usize>, Vec<f32>)>,
    nodes: Vec<Node>,
    floats: Vec<(String, Vec<usize>, Vec<f32>)>,
    ints: Vec<(String, Vec<i64>)>,
    used_params: HashSet<String>,
    next: usize,
}

fn ints(v: &[usize]) -> Vec<i64> {
    v.iter().map(|&x| x as i64).collect()
}

impl Emitter<'_> {
    fn fresh(&mut self, op: &str) -> String {
        self.next += 1;
        format!("{}_{}", op.to_ascii_lowercase(), self.next)
    }

    fn node(&mut self, op: &'static str, inputs: &[&str], attrs: Vec<Attr>, shape: Vec<usize>) -> Value {
        let name = self.fresh(op);
        self.nodes.push(Node { op, inputs: inputs.iter().map(|s| s.to_string()).collect(), outputs: vec![name.clone()], attrs });
        Value { name, shape }
    }

    fn int_const(&mut self, values: Vec<i64>) -> String {
        let name = self.fresh("const");
        self.ints.push((name.clone(), values));
        name
    }

    fn float_const(&mut self, shape: Vec<usize>, values: Vec<f32>) -> String {
        let name = self.fresh("const");
        self.floats.push((name.clone(), shape, values));
        name
    }

    /// Indices `from..from + len` of `axis`.
    fn slice(&mut self, x: &Value, axis: usize, from: usize, len: usize) -> Value {
        let (s, e, a) = (self.int_const(vec![from as i64]), self.int_const(vec![(from + len) as i64]), self.int_const(vec![axis as i64]));
        let mut shape = x.shape.clone();
        shape[axis] = len;
        self.node("Slice", &[&x.name, &s, &e, &a], vec![], shape)
    }

    /// Columns `from..from + len` of a [N, k] value.
    fn columns(&mut self, x: &Value, from: usize, len: usize) -> Value {
        self.slice(x, 1, from, len)
    }

    /// Names `v` as the graph output `name`.
    /// Positions in the network's unit (`ModelConfig::position_unit_m`) as metres: a Mul
    /// node, none where the unit is the metre.
    fn in_metres(&mut self, x: &Value, unit: f64) -> Value {
        if unit == 1.0 {
            return x.clone();
        }
        let k = self.float_const(vec![1], vec![unit as f32]);
        self.node("Mul", &[&x.name, &k], vec![], x.shape.clone())
    }

    fn output(&mut self, v: &Value, name: &str) {
        self.nodes.push(Node { op: "Identity", inputs: vec![v.name.clone()], outputs: vec![name.into()], attrs: vec![] });
    }

    fn binary(&mut self, op: &'static str, a: &Value, b: &Value) -> Value {
        self.node(op, &[&a.name, &b.name], vec![], a.shape.clone())
    }

    fn unit_quaternions(&mut self, q: &Value) -> Value {
        self.node("LpNormalization", &[&q.name], vec![Attr::Int("axis", 1), Attr::Int("p", 2)], q.shape.clone())
    }
}

/// A quaternion's four components as [N, 1] values; None is a known zero.
type Quat = [Option<Value>; 4];

impl Emitter<'_> {
    fn split_quat(&mut self, q: &Value) -> Quat {
        [0, 1, 2, 3].map(|i| Some(self.columns(q, i, 1)))
    }

    fn mul(&mut self, a: &Option<Value>, b: &Option<Value>) -> Option<Value> {
        Some(self.binary("Mul", a.as_ref()?, b.as_ref()?))
    }

    /// sum of signed terms (true: subtract), zeros skipped.
    fn signed_sum(&mut self, terms: Vec<(bool, Option<Value>)>) -> Option<Value> {
        let mut acc: Option<Value> = None;
        for (minus, t) in terms {
            let Some(t) = t else { continue };
            acc = Some(match acc {
                None if minus => self.node("Neg", &[&t.name], vec![], t.shape.clone()),
                None => t,
                Some(a) => self.binary(if minus { "Sub" } else { "Add" }, &a, &t),
            });
        }
        acc
    }

    /// The Hamilton product, as ops/pose/reference.rs writes it.
    fn qmul(&mut self, a: &Quat, b: &Quat) -> Quat {
        let p = |e: &mut Self, i: usize, j: usize| e.mul(&a[i], &b[j]);
        let w = [(false, p(self, 0, 0)), (true, p(self, 1, 1)), (true, p(self, 2, 2)), (true, p(self, 3, 3))];
        let x = [(false, p(self, 0, 1)), (false, p(self, 1, 0)), (false, p(self, 2, 3)), (true, p(self, 3, 2))];
        let y = [(false, p(self, 0, 2)), (true, p(self, 1, 3)), (false, p(self, 2, 0)), (false, p(self, 3, 1))];
        let z = [(false, p(self, 0, 3)), (false, p(self, 1, 2)), (true, p(self, 2, 1)), (false, p(self, 3, 0))];
        [self.signed_sum(w.into()), self.signed_sum(x.into()), self.signed_sum(y.into()), self.signed_sum(z.into())]
    }

    fn conj(&mut self, q: &Quat) -> Quat {
        let neg = |e: &mut Self, v: &Option<Value>| v.as_ref().map(|v| e.node("Neg", &[&v.name], vec![], v.shape.clone()));
        [q[0].clone(), neg(self, &q[1]), neg(self, &q[2]), neg(self, &q[3])]
    }

    fn concat_columns(&mut self, parts: &[Option<Value>]) -> Result<Value> {
        let parts: Vec<&Value> = parts.iter().map(|p| p.as_ref().ok_or_else(|| Error::Tape("a pose component is identically zero".into()))).collect::<Result<_>>()?;
        let names: Vec<&str> = parts.iter().map(|p| p.name.as_str()).collect();
        Ok(self.node("Concat", &names, vec![Attr::Int("axis", 1)], vec![parts[0].shape[0], parts.len()]))
    }
}

fn not_exported(what: &str) -> Error {
    Error::Tape(format!("{what} is part of training, not of an exported graph"))
}

impl Backend for Emitter<'_> {
    type T = Value;
    fn shape(&self, x: &Value) -> Vec<usize> {
        x.shape.clone()
    }
    fn param(&mut self, name: &str, shape: &[usize], _: bool) -> Result<Value> {
        let (s, data) = self.params.get(name).ok_or_else(|| Error::Tape(format!("the checkpoint has no parameter {name}")))?;
        if s != shape {
            return Err(Error::Shape { op: "export", detail: format!("{name} is {s:?} but the network needs {shape:?}") });
        }
        if self.used_params.insert(name.to_string()) {
            self.floats.push((name.to_string(), s.clone(), data.clone()));
        }
        Ok(Value { name: name.to_string(), shape: s.clone() })
    }
    fn conv(&mut self, x: &Value, w: &Value, b: &Value, p: Conv2d) -> Result<Value> {
        let shape = self.shapes.conv(&x.shape, &w.shape, &b.shape, p)?;
        let attrs = vec![Attr::Ints("kernel_shape", ints(&w.shape[2..])), Attr::Ints("strides", ints(&[p.stride; 2])), Attr::Ints("pads", ints(&[p.pad; 4]))];
        Ok(self.node("Conv", &[&x.name, &w.name, &b.name], attrs, shape))
    }
    fn linear(&mut self, x: &Value, w: &Value, b: &Value) -> Result<Value> {
        let shape = self.shapes.linear(&x.shape, &w.shape, &b.shape)?;
        let flat = if x.shape.len() > 2 { self.node("Flatten", &[&x.name], vec![Attr::Int("axis", 1)], vec![x.shape[0], x.shape[1..].iter().product()]) } else { x.clone() };
        Ok(self.node("Gemm", &[&flat.name, &w.name, &b.name], vec![Attr::Int("transB", 1)], shape))
    }
    fn relu(&mut self, x: &Value) -> Result<Value> {
        Ok(self.node("Relu", &[&x.name], vec![], x.shape.clone()))
    }
    fn max_pool(&mut self, x: &Value, p: Pool2d) -> Result<Value> {
        let shape = self.shapes.max_pool(&x.shape, p)?;
        Ok(self.node("MaxPool", &[&x.name], pool_attrs(p), shape))
    }
    fn avg_pool(&mut self, x: &Value, p: Pool2d) -> Result<Value> {
        // Caffe divides by the window clipped to the padded input; with no padding that is
        // ONNX's count of the valid elements (count_include_pad 0), overhanging windows included.
        if p.pad != 0 {
            return Err(Error::Tape("average pooling with padding has Caffe's divisor, which ONNX cannot express".into()));
        }
        let shape = self.shapes.avg_pool(&x.shape, p)?;
        let mut attrs = pool_attrs(p);
        attrs.push(Attr::Int("count_include_pad", 0));
        Ok(self.node("AveragePool", &[&x.name], attrs, shape))
    }
    fn lrn(&mut self, x: &Value, p: Lrn) -> Result<Value> {
        // ONNX's LRN divides alpha by the size, as Caffe's does.
        let attrs = vec![Attr::Int("size", p.size as i64), Attr::Float("alpha", p.alpha), Attr::Float("beta", p.beta), Attr::Float("bias", p.k)];
        Ok(self.node("LRN", &[&x.name], attrs, x.shape.clone()))
    }
    fn dropout(&mut self, x: &Value, _: f32, _: u32) -> Result<Value> {
        Ok(x.clone())
    }
    fn concat(&mut self, parts: &[&Value]) -> Result<Value> {
        let shape = self.shapes.concat(&parts.iter().map(|p| &p.shape).collect::<Vec<_>>())?;
        let names: Vec<&str> = parts.iter().map(|p| p.name.as_str()).collect();
        Ok(self.node("Concat", &names, vec![Attr::Int("axis", 1)], shape))
    }
    fn slice_batch(&mut self, x: &Value, start: usize, len: usize) -> Result<Value> {
        Ok(self.slice(x, 0, start, len))
    }
    /// The module's formula (ops/pose/reference.rs): T12 = q2 (c1 - c2) conj(q2), q12 = q2 conj(q1).
    fn relative_pose(&mut self, c1: &Value, q1: &Value, c2: &Value, q2: &Value) -> Result<(Value, Value)> {
        let d = self.binary("Sub", c1, c2);
        let v: Quat = [None, Some(self.columns(&d, 0, 1)), Some(self.columns(&d, 1, 1)), Some(self.columns(&d, 2, 1))];
        let (a, b) = (self.split_quat(q1), self.split_quat(q2));
        let bv = self.qmul(&b, &v);
        let b_conj = self.conj(&b);
        let r = self.qmul(&bv, &b_conj);
        let a_conj = self.conj(&a);
        let q = self.qmul(&b, &a_conj);
        Ok((self.concat_columns(&r[1..])?, self.concat_columns(&q)?))
    }
    fn pose_loss(&mut self, _: &Value, _: &Value, _: &Value, _: &Value, _: f32, _: f32) -> Result<Value> {
        Err(not_exported("the pose loss"))
    }
    fn add(&mut self, _: &Value, _: &Value) -> Result<Value> {
        Err(not_exported("adding loss terms"))
    }
}

fn pool_attrs(p: Pool2d) -> Vec<Attr> {
    vec![
        Attr::Ints("kernel_shape", ints(&[p.kernel; 2])),
        Attr::Ints("strides", ints(&[p.stride; 2])),
        Attr::Ints("pads", ints(&[p.pad; 4])),
        Attr::Int("ceil_mode", p.ceil_mode as i64),
    ]
}

/// What the exporter needs of a trained model.
pub struct Exportable<'a> {
    pub config: &'a ModelConfig,
    /// Every parameter by name: shape and values.
    pub params: HashMap<String, (Vec<usize>, Vec<f32>)>,
    /// The centre crop of the training mean image, [3, crop, crop] BGR (CHW), 0-255.
    pub mean_crop: Vec<f32>,
    /// The short side photos are resized to before the crop.
    pub short_side: u32,
    /// Extra key / value pairs for the model's metadata (scene, step, version, ...).
    pub metadata: Vec<(String, String)>,
}

/// The ONNX model file's bytes.
pub fn export(m: &Exportable, kind: GraphKind) -> Result<Vec<u8>> {
    let cfg = m.config;
    let crop = cfg.input;
    let mut e = Emitter { shapes: Shapes::default(), params: &m.params, nodes: Vec::new(), floats: Vec::new(), ints: Vec::new(), used_params: HashSet::new(), next: 0 };
    let mean = e.float_const(vec![1, 3, crop, crop], m.mean_crop.clone());
    let centred = |e: &mut Emitter, input: &str, n: usize| e.node("Sub", &[input, &mean], vec![], vec![n, 3, crop, crop]);
    // The branch graph's batch is free (N); the Siamese one is built for `pairs` pairs,
    // since its slices into first and second images are fixed.
    let (inputs, outputs, doc) = match kind {
        GraphKind::Branch => {
            if cfg.variant == Variant::RpNetFc {
                return Err(Error::Training("RPNetFC has no single branch that predicts a pose (its FC head joins the two); export --graph siamese".into()));
            }
            // Shapes are followed for two images (a Siamese config wants an even batch);
            // the file's batch stays free.
            let x = centred(&mut e, "image", 2);
            let hs = heads(&mut e, cfg, &x, 0)?;
            let main = hs.last().expect("the main head comes last");
            let q = e.unit_quaternions(&main.wpqr);
            let position = e.in_metres(&main.xyz, cfg.position_unit_m);
            e.output(&position, "position");
            e.output(&q, "rotation");
            (
                vec![("image".to_string(), vec![None, Some(3), Some(crop), Some(crop)])],
                vec![("position".to_string(), vec![None, Some(3)]), ("rotation".to_string(), vec![None, Some(4)])],
                "One branch: each photo's camera pose. position [N,3]: the camera centre in the training scene's frame (metres); rotation [N,4]: the world-to-camera rotation as a unit quaternion (w, x, y, z).",
            )
        }
        GraphKind::Siamese { pairs } => {
            if pairs == 0 {
                return Err(Error::Training("a Siamese graph needs at least one pair".into()));
            }
            let (a, b) = (centred(&mut e, "image_a", pairs), centred(&mut e, "image_b", pairs));
            let both = e.node("Concat", &[&a.name, &b.name], vec![Attr::Int("axis", 0)], vec![2 * pairs, 3, crop, crop]);
            let hs = heads(&mut e, cfg, &both, 0)?;
            let main = hs.last().expect("the main head comes last");
            let (t, q) = if cfg.variant == Variant::RpNetFc {
                (main.xyz.clone(), e.unit_quaternions(&main.wpqr))
            } else {
                // As evaluation does: each camera's quaternion normalised, then the module.
                let q = e.unit_quaternions(&main.wpqr);
                let (ca, cb) = (e.slice_batch(&main.xyz, 0, pairs)?, e.slice_batch(&main.xyz, pairs, pairs)?);
                let (qa, qb) = (e.slice_batch(&q, 0, pairs)?, e.slice_batch(&q, pairs, pairs)?);
                let (t, q) = e.relative_pose(&ca, &qa, &cb, &qb)?;
                (t, e.unit_quaternions(&q))
            };
            let t = e.in_metres(&t, cfg.position_unit_m);
            e.output(&t, "translation");
            e.output(&q, "rotation");
            (
                vec![("image_a".to_string(), vec![Some(pairs), Some(3), Some(crop), Some(crop)]), ("image_b".to_string(), vec![Some(pairs), Some(3), Some(crop), Some(crop)])],
                vec![("translation".to_string(), vec![Some(pairs), Some(3)]), ("rotation".to_string(), vec![Some(pairs), Some(4)])],
                "The Siamese model: the pose of camera B relative to camera A, in camera B's frame (x_B = R x_A + T). translation [P,3] in metres; rotation [P,4] a unit quaternion (w, x, y, z).",
            )
        }
    };
    prune(&mut e, &outputs.iter().map(|o| o.0.clone()).collect::<Vec<_>>());
    let mut metadata = vec![
        ("variant".to_string(), cfg.variant.paper_name().to_string()),
        ("outputs".to_string(), doc.to_string()),
        (
            "preprocessing".to_string(),
            format!(
                "Resize the photo so that its shorter side is {} pixels (bilinear, antialiased when shrinking), take its centre {crop}x{crop} crop, and feed it as float32 [N,3,{crop},{crop}]: channels in BGR order, values 0-255 (no scaling). The graph subtracts the training mean image's centre crop itself.",
                m.short_side
            ),
        ),
        ("short_side".to_string(), m.short_side.to_string()),
        ("crop".to_string(), crop.to_string()),
        ("convention".to_string(), "Cambridge Landmarks / OpenCV: world-to-camera rotation R, camera centre c; a world point X is R (X - c) in the camera.".to_string()),
    ];
    metadata.extend(m.metadata.iter().cloned());
    Ok(proto::model(&e, &inputs, &outputs, &metadata))
}

/// Drops the nodes and initializers no output depends on (the auxiliary heads).
fn prune(e: &mut Emitter, outputs: &[String]) {
    let mut needed: HashSet<String> = outputs.iter().cloned().collect();
    let mut keep = vec![false; e.nodes.len()];
    for (i, n) in e.nodes.iter().enumerate().rev() {
        if n.outputs.iter().any(|o| needed.contains(o)) {
            keep[i] = true;
            needed.extend(n.inputs.iter().cloned());
        }
    }
    let mut k = keep.into_iter();
    e.nodes.retain(|_| k.next().unwrap_or(false));
    e.floats.retain(|f| needed.contains(&f.0));
    e.ints.retain(|f| needed.contains(&f.0));
}

/// Protobuf encoding of the ONNX messages used (onnx.proto field numbers).
mod proto {
    use super::{Attr, Emitter, OPSET};

    fn varint(out: &mut Vec<u8>, mut v: u64) {
        while v >= 0x80 {
            out.push((v as u8) | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    }

    fn key(out: &mut Vec<u8>, field: u32, wire: u8) {
        varint(out, ((field as u64) << 3) | wire as u64);
    }

    fn int(out: &mut Vec<u8>, field: u32, v: i64) {
        key(out, field, 0);
        varint(out, v as u64);
    }

    fn bytes(out: &mut Vec<u8>, field: u32, b: &[u8]) {
        key(out, field, 2);
        varint(out, b.len() as u64);
        out.extend_from_slice(b);
    }

    fn string(out: &mut Vec<u8>, field: u32, s: &str) {
        bytes(out, field, s.as_bytes());
    }

    fn float(out: &mut Vec<u8>, field: u32, v: f32) {
        key(out, field, 5);
        out.extend_from_slice(&v.to_le_bytes());
    }

    const FLOAT: i64 = 1;
    const INT64: i64 = 7;

    fn tensor(name: &str, dims: &[usize], data_type: i64, raw: &[u8]) -> Vec<u8> {
        let mut t = Vec::new();
        for &d in dims {
            int(&mut t, 1, d as i64);
        }
        int(&mut t, 2, data_type);
        string(&mut t, 8, name);
        bytes(&mut t, 9, raw);
        t
    }

    fn attribute(a: &Attr) -> Vec<u8> {
        let mut out = Vec::new();
        match a {
            Attr::Int(name, v) => {
                string(&mut out, 1, name);
                int(&mut out, 3, *v);
                int(&mut out, 20, 2);
            }
            Attr::Float(name, v) => {
                string(&mut out, 1, name);
                float(&mut out, 2, *v);
                int(&mut out, 20, 1);
            }
            Attr::Ints(name, vs) => {
                string(&mut out, 1, name);
                for v in vs {
                    int(&mut out, 8, *v);
                }
                int(&mut out, 20, 7);
            }
        }
        out
    }

    /// ValueInfoProto of a float tensor; None dims are the symbolic batch "N".
    fn value_info(name: &str, dims: &[Option<usize>]) -> Vec<u8> {
        let mut shape = Vec::new();
        for d in dims {
            let mut dim = Vec::new();
            match d {
                Some(v) => int(&mut dim, 1, *v as i64),
                None => string(&mut dim, 2, "N"),
            }
            bytes(&mut shape, 1, &dim);
        }
        let mut tensor_type = Vec::new();
        int(&mut tensor_type, 1, FLOAT);
        bytes(&mut tensor_type, 2, &shape);
        let mut type_proto = Vec::new();
        bytes(&mut type_proto, 1, &tensor_type);
        let mut vi = Vec::new();
        string(&mut vi, 1, name);
        bytes(&mut vi, 2, &type_proto);
        vi
    }

    pub(super) fn model(e: &Emitter, inputs: &[(String, Vec<Option<usize>>)], outputs: &[(String, Vec<Option<usize>>)], metadata: &[(String, String)]) -> Vec<u8> {
        let mut graph = Vec::new();
        for (i, n) in e.nodes.iter().enumerate() {
            let mut node = Vec::new();
            for input in &n.inputs {
                string(&mut node, 1, input);
            }
            for output in &n.outputs {
                string(&mut node, 2, output);
            }
            string(&mut node, 3, &format!("{}_{i}", n.op));
            string(&mut node, 4, n.op);
            for a in &n.attrs {
                bytes(&mut node, 5, &attribute(a));
            }
            bytes(&mut graph, 1, &node);
        }
        string(&mut graph, 2, "rpnet");
        for (name, dims, data) in &e.floats {
            bytes(&mut graph, 5, &tensor(name, dims, FLOAT, bytemuck::cast_slice(data)));
        }
        for (name, values) in &e.ints {
            bytes(&mut graph, 5, &tensor(name, &[values.len()], INT64, bytemuck::cast_slice(values)));
        }
        for (name, dims) in inputs {
            bytes(&mut graph, 11, &value_info(name, dims));
        }
        for (name, dims) in outputs {
            bytes(&mut graph, 12, &value_info(name, dims));
        }
        let mut model = Vec::new();
        int(&mut model, 1, 8); // IR version 8 (ONNX 1.13+, opset 17)
        string(&mut model, 2, "rpnet-gpu");
        string(&mut model, 3, crate::VERSION);
        bytes(&mut model, 7, &graph);
        let mut opset = Vec::new();
        string(&mut opset, 1, "");
        int(&mut opset, 2, OPSET);
        bytes(&mut model, 8, &opset);
        for (k, v) in metadata {
            let mut entry = Vec::new();
            string(&mut entry, 1, k);
            string(&mut entry, 2, v);
            bytes(&mut model, 14, &entry);
        }
        model
    }
}
