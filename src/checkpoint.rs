//! Checkpoints as safetensors: the parameters (`param/<name>`), the optimiser state
//! (`optim/<name>/0`, `optim/<name>/1`), and in the metadata the step, the model config and
//! the optimiser config as JSON. Written atomically; loading checks every name and shape
//! against the config and names the first one that is wrong.
//!
//! The format: an 8-byte little-endian header length, a JSON header mapping each tensor
//! name to {dtype, shape, data_offsets} (plus `__metadata__`), then the raw data.

use crate::error::{input_err, Result};
use crate::gpu::Gpu;
use crate::nn::googlenet::{self, ModelConfig};
use crate::nn::model::Model;
use crate::nn::optim::{Optimizer, OptimizerConfig, Slot};
use crate::tensor::Tensor;
use std::collections::BTreeMap;
use std::path::Path;

const FORMAT: &str = "rpnet-gpu checkpoint 1";

/// Extra facts stored with a checkpoint (anything a run wants to find again).
pub type Metadata = BTreeMap<String, String>;

pub fn save(path: &Path, model: &Model, opt: &Optimizer, extra: &Metadata) -> Result<()> {
    save_with_inputs(path, model, opt, extra, &[])
}

/// A host tensor: name, shape, values.
pub type HostTensor = (String, Vec<usize>, Vec<f32>);

/// As `save`, with tensors about the input the model needs to be used on new images (the
/// training mean image), stored as `input/<name>`.
pub fn save_with_inputs(path: &Path, model: &Model, opt: &Optimizer, extra: &Metadata, inputs: &[HostTensor]) -> Result<()> {
    let mut tensors: Vec<HostTensor> = inputs.iter().map(|(n, s, v)| (format!("input/{n}"), s.clone(), v.clone())).collect();
    for (i, (spec, t)) in model.specs.iter().zip(&model.params).enumerate() {
        tensors.push((format!("param/{}", spec.name), spec.shape.clone(), t.to_vec()?));
        if let Some(slot) = opt.slot(i) {
            tensors.push((format!("optim/{}/0", spec.name), spec.shape.clone(), slot.first.to_vec()?));
            if let Some(second) = &slot.second {
                tensors.push((format!("optim/{}/1", spec.name), spec.shape.clone(), second.to_vec()?));
            }
        }
    }
    let mut meta = extra.clone();
    meta.insert("format".into(), FORMAT.into());
    meta.insert("step".into(), opt.step.to_string());
    meta.insert("model".into(), serde_json::to_string(&model.config).expect("config serialises"));
    meta.insert("optimizer".into(), serde_json::to_string(&opt.config).expect("config serialises"));
    let mut header = serde_json::Map::new();
    header.insert("__metadata__".into(), serde_json::to_value(&meta).expect("strings serialise"));
    let mut offset = 0usize;
    for (name, shape, data) in &tensors {
        let end = offset + data.len() * 4;
        header.insert(name.clone(), serde_json::json!({ "dtype": "F32", "shape": shape, "data_offsets": [offset, end] }));
        offset = end;
    }
    let mut head = serde_json::to_vec(&serde_json::Value::Object(header)).expect("header serialises");
    while head.len() % 8 != 0 {
        head.push(b' '); // the data starts 8-byte aligned
    }
    let mut bytes = Vec::with_capacity(8 + head.len() + offset);
    bytes.extend_from_slice(&(head.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&head);
    for (_, _, data) in &tensors {
        bytes.extend_from_slice(bytemuck::cast_slice(data));
    }
    crate::fsutil::write_atomic(path, &bytes)
}

/// A parsed safetensors file: metadata and tensors by name.
pub struct SafeTensors {
    pub metadata: Metadata,
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
}

pub fn read_safetensors(path: &Path) -> Result<SafeTensors> {
    let bytes = std::fs::read(path).map_err(|e| input_err(path, None, format!("cannot read: {e}")))?;
    let bad = |what: String| input_err(path, None, format!("not a valid checkpoint: {what}"));
    if bytes.len() < 8 {
        return Err(bad(format!("{} bytes, shorter than the 8-byte header length", bytes.len())));
    }
    let head_len = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) as usize;
    let data_start = 8usize.checked_add(head_len).filter(|&e| e <= bytes.len()).ok_or_else(|| {
        bad(format!("header of {head_len} bytes but the file has {} (truncated?)", bytes.len()))
    })?;
    let header: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(&bytes[8..data_start]).map_err(|e| bad(format!("header is not JSON: {e}")))?;
    let data = &bytes[data_start..];
    let mut out = SafeTensors { metadata: Metadata::new(), tensors: BTreeMap::new() };
    for (name, v) in header {
        if name == "__metadata__" {
            out.metadata = serde_json::from_value(v).map_err(|e| bad(format!("metadata: {e}")))?;
            continue;
        }
        if v["dtype"] != "F32" {
            return Err(bad(format!("tensor {name} has dtype {}, only F32 is read", v["dtype"])));
        }
        let shape: Vec<usize> = serde_json::from_value(v["shape"].clone()).map_err(|e| bad(format!("tensor {name} shape: {e}")))?;
        let offsets: [usize; 2] = serde_json::from_value(v["data_offsets"].clone()).map_err(|e| bad(format!("tensor {name} offsets: {e}")))?;
        let n: usize = shape.iter().product();
        if offsets[1] < offsets[0] || offsets[1] - offsets[0] != n * 4 {
            return Err(bad(format!("tensor {name} {shape:?} has {} data bytes", offsets[1].saturating_sub(offsets[0]))));
        }
        let raw = data.get(offsets[0]..offsets[1]).ok_or_else(|| bad(format!("tensor {name} lies past the end of the file (truncated?)")))?;
        out.tensors.insert(name, (shape, bytemuck::pod_collect_to_vec(raw)));
    }
    Ok(out)
}

/// What `load` gives back.
pub struct Loaded {
    pub model: Model,
    pub optimizer: Optimizer,
    pub metadata: Metadata,
    /// The `input/<name>` tensors, by name without the prefix.
    pub inputs: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
}

/// Loads a checkpoint: the model config from its metadata, every parameter checked by name
/// and shape, and the optimiser state.
pub fn load(path: &Path, gpu: &Gpu) -> Result<Loaded> {
    let st = read_safetensors(path)?;
    let bad = |what: String| input_err(path, None, what);
    if st.metadata.get("format").map(String::as_str) != Some(FORMAT) {
        return Err(bad(format!("not an rpnet-gpu checkpoint (format {:?})", st.metadata.get("format"))));
    }
    let config: ModelConfig = serde_json::from_str(st.metadata.get("model").ok_or_else(|| bad("metadata lacks the model config".into()))?)
        .map_err(|e| bad(format!("model config: {e}")))?;
    let opt_config: OptimizerConfig =
        serde_json::from_str(st.metadata.get("optimizer").ok_or_else(|| bad("metadata lacks the optimiser config".into()))?)
            .map_err(|e| bad(format!("optimiser config: {e}")))?;
    let step: u64 = st.metadata.get("step").and_then(|s| s.parse().ok()).ok_or_else(|| bad("metadata lacks the step".into()))?;
    let specs = googlenet::parameter_specs(&config)?;
    let tensor = |name: &str, shape: &[usize]| -> Result<Option<Tensor>> {
        match st.tensors.get(name) {
            None => Ok(None),
            Some((s, _)) if s != shape => Err(bad(format!("tensor {name} is {s:?} but the model needs {shape:?}"))),
            Some((s, v)) => Ok(Some(Tensor::from_slice(gpu, s, v)?)),
        }
    };
    let mut params = Vec::with_capacity(specs.len());
    let mut optimizer = Optimizer::new(opt_config, specs.len());
    optimizer.step = step;
    for (i, spec) in specs.iter().enumerate() {
        let name = format!("param/{}", spec.name);
        params.push(tensor(&name, &spec.shape)?.ok_or_else(|| bad(format!("missing tensor {name}")))?);
        if let Some(first) = tensor(&format!("optim/{}/0", spec.name), &spec.shape)? {
            let second = tensor(&format!("optim/{}/1", spec.name), &spec.shape)?;
            optimizer.set_slot(i, Slot { first, second });
        }
    }
    let known: std::collections::HashSet<String> =
        specs.iter().flat_map(|s| [format!("param/{}", s.name), format!("optim/{}/0", s.name), format!("optim/{}/1", s.name)]).collect();
    if let Some(extra) = st.tensors.keys().find(|k| !known.contains(*k) && !k.starts_with("input/")) {
        return Err(bad(format!("tensor {extra} is not part of this model")));
    }
    let inputs = st.tensors.into_iter().filter_map(|(k, v)| k.strip_prefix("input/").map(|n| (n.to_string(), v))).collect();
    Ok(Loaded { model: Model { config, specs, params }, optimizer, metadata: st.metadata, inputs })
}
