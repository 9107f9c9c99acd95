//! Starting from ImageNet weights: reads the initializers of an ONNX file (the model zoo's
//! bvlc_googlenet names them `<caffe layer>_w_0` / `<caffe layer>_b_0`) with a minimal
//! protobuf reader, and copies every tensor whose Caffe layer the model has. Layers the
//! file lacks (the pose heads) keep their fresh initialisation. `read_outline` reads what
//! checking an exported file needs (ops, inputs, outputs, metadata).

use super::model::Model;
use crate::error::{input_err, Result};
use crate::gpu::Gpu;
use crate::tensor::Tensor;
use std::path::Path;

/// One protobuf field: number and value.
enum Field<'a> {
    Varint(u64),
    Bytes(&'a [u8]),
    Fixed32(u32),
    Fixed64,
}

struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(buf: &'a [u8]) -> Reader<'a> {
        Reader { buf, pos: 0 }
    }

    fn varint(&mut self) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let b = *self.buf.get(self.pos)?;
            self.pos += 1;
            v |= ((b & 0x7f) as u64) << shift;
            if b < 0x80 {
                return Some(v);
            }
        }
        None
    }

    /// The next field, or None at the end; Err(()) on malformed input.
    fn field(&mut self) -> std::result::Result<Option<(u32, Field<'a>)>, ()> {
        if self.pos >= self.buf.len() {
            return Ok(None);
        }
        let key = self.varint().ok_or(())?;
        let (num, wire) = ((key >> 3) as u32, key & 7);
        let value = match wire {
            0 => Field::Varint(self.varint().ok_or(())?),
            1 => {
                self.pos = self.pos.checked_add(8).filter(|&p| p <= self.buf.len()).ok_or(())?;
                Field::Fixed64
            }
            2 => {
                let len = self.varint().ok_or(())? as usize;
                let end = self.pos.checked_add(len).filter(|&e| e <= self.buf.len()).ok_or(())?;
                let bytes = &self.buf[self.pos..end];
                self.pos = end;
                Field::Bytes(bytes)
            }
            5 => {
                let b = self.buf.get(self.pos..self.pos + 4).ok_or(())?;
                self.pos += 4;
                Field::Fixed32(u32::from_le_bytes(b.try_into().map_err(|_| ())?))
            }
            _ => return Err(()),
        };
        Ok(Some((num, value)))
    }
}

/// A float tensor from an ONNX file.
#[derive(Debug, Clone, PartialEq)]
pub struct Initializer {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

const ONNX_FLOAT: u64 = 1;

fn tensor(bytes: &[u8]) -> std::result::Result<Option<Initializer>, String> {
    let mut r = Reader::new(bytes);
    let (mut name, mut dims, mut dtype, mut raw, mut floats) = (String::new(), Vec::new(), 0u64, None, Vec::new());
    while let Some((num, f)) = r.field().map_err(|_| "malformed tensor".to_string())? {
        match (num, f) {
            (1, Field::Varint(d)) => dims.push(d as usize),
            (1, Field::Bytes(packed)) => {
                let mut p = Reader::new(packed);
                while p.pos < packed.len() {
                    dims.push(p.varint().ok_or("malformed dims")? as usize);
                }
            }
            (2, Field::Varint(t)) => dtype = t,
            (4, Field::Bytes(packed)) => floats.extend(packed.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))),
            (4, Field::Fixed32(bits)) => floats.push(f32::from_bits(bits)),
            (8, Field::Bytes(s)) => name = String::from_utf8_lossy(s).into_owned(),
            (9, Field::Bytes(b)) => raw = Some(b),
            (14, Field::Varint(1)) => return Err(format!("tensor {name} keeps its data in an external file, which is not supported")),
            _ => {}
        }
    }
    if dtype != ONNX_FLOAT {
        return Ok(None); // integer shape constants and the like
    }
    let data = match raw {
        Some(b) => b.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))).collect(),
        None => floats,
    };
    if data.len() != dims.iter().product::<usize>() {
        return Err(format!("tensor {name} {dims:?} holds {} values", data.len()));
    }
    Ok(Some(Initializer { name, shape: dims, data }))
}

/// Every float initializer of an ONNX model (ModelProto.graph.initializer).
pub fn read_initializers(path: &Path) -> Result<Vec<Initializer>> {
    let bytes = std::fs::read(path).map_err(|e| input_err(path, None, format!("cannot read: {e}")))?;
    let bad = |what: String| input_err(path, None, format!("not a readable ONNX model: {what}"));
    let mut model = Reader::new(&bytes);
    let mut out = Vec::new();
    let mut saw_graph = false;
    while let Some((num, f)) = model.field().map_err(|_| bad("malformed protobuf".into()))? {
        if let (7, Field::Bytes(graph)) = (num, f) {
            saw_graph = true;
            let mut g = Reader::new(graph);
            while let Some((gnum, gf)) = g.field().map_err(|_| bad("malformed graph".into()))? {
                if let (5, Field::Bytes(t)) = (gnum, gf) {
                    if let Some(init) = tensor(t).map_err(bad)? {
                        out.push(init);
                    }
                }
            }
        }
    }
    if !saw_graph {
        return Err(bad("no graph in the file".into()));
    }
    Ok(out)
}

/// An ONNX model's outline: what a reader needs to check an exported file.
#[derive(Debug, Clone, Default)]
pub struct Outline {
    pub opset: i64,
    /// Every node's op type, in order.
    pub ops: Vec<String>,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    pub metadata: Vec<(String, String)>,
    pub initializers: Vec<Initializer>,
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Reads a model's opset, nodes' op types, graph inputs and outputs, metadata and float
/// initializers.
pub fn read_outline(path: &Path) -> Result<Outline> {
    let bytes = std::fs::read(path).map_err(|e| input_err(path, None, format!("cannot read: {e}")))?;
    let bad = |what: &str| input_err(path, None, format!("not a readable ONNX model: {what}"));
    let mut out = Outline { initializers: read_initializers(path)?, ..Outline::default() };
    let mut model = Reader::new(&bytes);
    while let Some((num, f)) = model.field().map_err(|_| bad("malformed protobuf"))? {
        match (num, f) {
            (7, Field::Bytes(graph)) => {
                let mut g = Reader::new(graph);
                while let Some((gnum, gf)) = g.field().map_err(|_| bad("malformed graph"))? {
                    let Field::Bytes(b) = gf else { continue };
                    // NodeProto.op_type is field 4; ValueInfoProto.name is field 1.
                    let field_text = |b: &[u8], want: u32| -> std::result::Result<Option<String>, ()> {
                        let mut r = Reader::new(b);
                        while let Some((n, f)) = r.field()? {
                            if let (true, Field::Bytes(s)) = (n == want, f) {
                                return Ok(Some(text(s)));
                            }
                        }
                        Ok(None)
                    };
                    let name = match gnum {
                        1 => field_text(b, 4),
                        11 | 12 => field_text(b, 1),
                        _ => continue,
                    }
                    .map_err(|_| bad("malformed node or value"))?
                    .unwrap_or_default();
                    match gnum {
                        1 => out.ops.push(name),
                        11 => out.inputs.push(name),
                        _ => out.outputs.push(name),
                    }
                }
            }
            (8, Field::Bytes(opset)) => {
                let mut r = Reader::new(opset);
                while let Some((n, f)) = r.field().map_err(|_| bad("malformed opset"))? {
                    if let (2, Field::Varint(v)) = (n, f) {
                        out.opset = v as i64;
                    }
                }
            }
            (14, Field::Bytes(entry)) => {
                let mut r = Reader::new(entry);
                let (mut k, mut v) = (String::new(), String::new());
                while let Some((n, f)) = r.field().map_err(|_| bad("malformed metadata"))? {
                    match (n, f) {
                        (1, Field::Bytes(s)) => k = text(s),
                        (2, Field::Bytes(s)) => v = text(s),
                        _ => {}
                    }
                }
                out.metadata.push((k, v));
            }
            _ => {}
        }
    }
    Ok(out)
}

/// What an import did.
#[derive(Debug, Clone, Default)]
pub struct ImportReport {
    /// Model parameters set from the file.
    pub imported: Vec<String>,
    /// Model parameters the file has nothing for (kept as initialised).
    pub fresh: Vec<String>,
    /// File tensors the model has no use for (e.g. the ImageNet classifier).
    pub unused: Vec<String>,
}

/// The names an ONNX file may give the parameter `layer.weight` / `layer.bias`.
fn candidates(param: &str) -> Vec<String> {
    let (layer, kind) = param.rsplit_once('.').unwrap_or((param, ""));
    let short = if kind == "weight" { "w" } else { "b" };
    vec![format!("{layer}_{short}_0"), format!("{layer}_{short}"), param.to_string(), format!("{layer}/{kind}")]
}

/// Copies the file's tensors into the model by Caffe layer name; a shape mismatch is an
/// error naming the tensor and both shapes.
pub fn import(model: &mut Model, gpu: &Gpu, path: &Path) -> Result<ImportReport> {
    let inits = read_initializers(path)?;
    let mut used = vec![false; inits.len()];
    let mut report = ImportReport::default();
    for (i, spec) in model.specs.iter().enumerate() {
        let found = candidates(&spec.name).iter().find_map(|c| inits.iter().position(|t| &t.name == c));
        let Some(j) = found else {
            report.fresh.push(spec.name.clone());
            continue;
        };
        let t = &inits[j];
        if t.shape != spec.shape {
            return Err(input_err(path, None, format!("tensor {} is {:?} but the model's {} is {:?}", t.name, t.shape, spec.name, spec.shape)));
        }
        model.params[i] = Tensor::from_slice(gpu, &spec.shape, &t.data)?;
        used[j] = true;
        report.imported.push(spec.name.clone());
    }
    report.unused = inits.iter().zip(&used).filter(|(_, u)| !**u).map(|(t, _)| t.name.clone()).collect();
    Ok(report)
}
