//! Checkpoints as safetensors: the parameters (`param/<name>`), the optimiser state
//! (`optim/<name>/0`, `optim/<name>/1`), a run's weight average where it keeps one
//! (`average/<name>`, the snapshot count as `averaged`), and in the metadata the step, the
//! model config and the optimiser config as JSON. Written atomically; loading checks every name and shape
//! against the config and names the first one that is wrong.
//!
//! The format (read and written by the `safetensors` crate): an 8-byte little-endian header
//! length, a JSON header mapping each tensor name to {dtype, shape, data_offsets} (plus
//! `__metadata__`), then the raw data. What the crate checks (offsets, overlaps, sizes) is
//! said here in words a user can act on.

use crate::error::{input_err, Error, Result};
use crate::gpu::Gpu;
use crate::nn::googlenet::{self, ModelConfig};
use crate::nn::average::WeightAverage;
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
    save_run_state(path, model, opt, extra, inputs, None)
}

/// As `save_with_inputs`, with a run's weight average, so one atomic file holds all a
/// resume needs.
pub fn save_run_state(path: &Path, model: &Model, opt: &Optimizer, extra: &Metadata, inputs: &[HostTensor], average: Option<&WeightAverage>) -> Result<()> {
    let mut tensors = input_tensors(inputs);
    let mut meta = extra.clone();
    if let Some(a) = average.filter(|a| a.count > 0) {
        if a.mean.len() != model.specs.len() {
            return Err(Error::Shape { op: "checkpoint", detail: format!("a weight average of {} tensors for {} parameters", a.mean.len(), model.specs.len()) });
        }
        meta.insert("averaged".into(), a.count.to_string());
        for (spec, m) in model.specs.iter().zip(&a.mean) {
            tensors.push((format!("average/{}", spec.name), spec.shape.clone(), m.clone()));
        }
    }
    for (i, (spec, t)) in model.specs.iter().zip(&model.params).enumerate() {
        tensors.push((format!("param/{}", spec.name), spec.shape.clone(), t.to_vec()?));
        if let Some(slot) = opt.slot(i) {
            tensors.push((format!("optim/{}/0", spec.name), spec.shape.clone(), slot.first.to_vec()?));
            if let Some(second) = &slot.second {
                tensors.push((format!("optim/{}/1", spec.name), spec.shape.clone(), second.to_vec()?));
            }
        }
    }
    write(path, tensors, meta, &model.config, &opt.config, opt.step)
}

/// A checkpoint of weights held on the host (a run's weight average), with no optimiser
/// state: loadable for evaluation and prediction like any other, without a trip through
/// the device. `model` names the parameters and their shapes; its device tensors are not read.
pub fn save_host_weights(path: &Path, model: &Model, weights: &[Vec<f32>], opt: &OptimizerConfig, step: u64, extra: &Metadata, inputs: &[HostTensor]) -> Result<()> {
    let (config, specs) = (&model.config, &model.specs);
    if weights.len() != specs.len() {
        return Err(Error::Shape { op: "checkpoint", detail: format!("{} weight tensors for {} parameters", weights.len(), specs.len()) });
    }
    let mut tensors = input_tensors(inputs);
    for (spec, w) in specs.iter().zip(weights) {
        if w.len() != spec.shape.iter().product::<usize>() {
            return Err(Error::Shape { op: "checkpoint", detail: format!("{} needs {} values, got {}", spec.name, spec.shape.iter().product::<usize>(), w.len()) });
        }
        tensors.push((format!("param/{}", spec.name), spec.shape.clone(), w.clone()));
    }
    write(path, tensors, extra.clone(), config, opt, step)
}

fn input_tensors(inputs: &[HostTensor]) -> Vec<HostTensor> {
    inputs.iter().map(|(n, s, v)| (format!("input/{n}"), s.clone(), v.clone())).collect()
}

/// Encodes the tensors and the metadata every checkpoint carries, and writes them atomically.
fn write(path: &Path, tensors: Vec<HostTensor>, mut meta: Metadata, model: &ModelConfig, opt: &OptimizerConfig, step: u64) -> Result<()> {
    // A checkpoint is what a run falls back on: one holding a NaN or an infinity would be
    // a "last good" state that is not, so it is never written.
    if let Some(bad) = first_non_finite(tensors.iter().map(|(n, _, v)| (n.as_str(), v.as_slice()))) {
        return Err(Error::NonFinite(format!("{} not written: {bad}", path.display())));
    }
    meta.insert("format".into(), FORMAT.into());
    meta.insert("step".into(), step.to_string());
    meta.insert("model".into(), serde_json::to_string(model).expect("config serialises"));
    meta.insert("optimizer".into(), serde_json::to_string(opt).expect("config serialises"));
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = tensors
        .iter()
        .map(|(name, shape, data)| {
            let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), bytemuck::cast_slice(data)).expect("shape and data agree");
            (name.clone(), view)
        })
        .collect();
    let meta: hashbrown::HashMap<String, String> = meta.into_iter().collect();
    let bytes = safetensors::serialize(views, Some(meta)).map_err(|e| input_err(path, None, format!("cannot encode the checkpoint: {e}")))?;
    crate::fsutil::write_atomic(path, &bytes)
}

/// The first tensor holding a NaN or an infinity, described: "tensor NAME holds NaN at index I".
pub fn first_non_finite<'a>(tensors: impl IntoIterator<Item = (&'a str, &'a [f32])>) -> Option<String> {
    tensors.into_iter().find_map(|(name, values)| {
        values.iter().position(|v| !v.is_finite()).map(|i| format!("tensor {name} holds {} at index {i}", values[i]))
    })
}

/// A parsed safetensors file: metadata and tensors by name.
pub struct SafeTensors {
    pub metadata: Metadata,
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
}

pub fn read_safetensors(path: &Path) -> Result<SafeTensors> {
    if path.is_dir() {
        // A run folder given for one of its checkpoints: name them.
        let mut inside: Vec<String> = std::fs::read_dir(path)
            .map(|entries| entries.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.ends_with(".safetensors")).collect())
            .unwrap_or_default();
        inside.sort();
        let choice = match inside.as_slice() {
            [] => "it holds none".to_string(),
            names => format!("it holds {}", names.join(", ")),
        };
        return Err(input_err(path, None, format!("is a folder, not a checkpoint file ({choice})")));
    }
    let bytes = std::fs::read(path).map_err(|e| input_err(path, None, format!("cannot read: {e}")))?;
    let bad = |what: String| input_err(path, None, format!("not a valid checkpoint: {what}"));
    if bytes.len() < 8 {
        return Err(bad(format!("{} bytes, shorter than the 8-byte header length", bytes.len())));
    }
    let head_len = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes"));
    if head_len > bytes.len() as u64 - 8 {
        return Err(bad(format!("header of {head_len} bytes but the file has {} (truncated?)", bytes.len())));
    }
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| bad(describe(e)))?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| bad(describe(e)))?;
    let mut out = SafeTensors { metadata: header.metadata().clone().map(|m| m.into_iter().collect()).unwrap_or_default(), tensors: BTreeMap::new() };
    for (name, view) in st.tensors() {
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(bad(format!("tensor {name} has dtype {:?}, only F32 is read", view.dtype())));
        }
        out.tensors.insert(name, (view.shape().to_vec(), bytemuck::pod_collect_to_vec(view.data())));
    }
    Ok(out)
}

/// The crate's complaint in a user's words.
fn describe(e: safetensors::SafeTensorError) -> String {
    use safetensors::SafeTensorError as E;
    match e {
        E::InvalidHeaderDeserialization(_) | E::InvalidHeader(_) => "header is not JSON".into(),
        E::MetadataIncompleteBuffer => "the data ends before the last tensor (truncated?)".into(),
        E::HeaderTooLarge | E::HeaderTooSmall | E::InvalidHeaderLength => "the header length is wrong (truncated or not a checkpoint?)".into(),
        E::InvalidOffset(name) => format!("tensor {name} lies past the end of the data (truncated?)"),
        E::TensorInvalidInfo => "a tensor's shape and byte range disagree".into(),
        other => other.to_string(),
    }
}

fn bad_checkpoint(path: &Path, what: String) -> Error {
    input_err(path, None, format!("{what}: the run diverged before this checkpoint was written; use an earlier one"))
}

/// What `load` gives back.
pub struct Loaded {
    pub model: Model,
    pub optimizer: Optimizer,
    pub metadata: Metadata,
    /// The `input/<name>` tensors, by name without the prefix.
    pub inputs: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    /// The run's weight average, where the checkpoint holds one.
    pub average: Option<WeightAverage>,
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
    // A diverged state is refused here too (a file written by another tool, or before this
    // check existed), naming the first bad tensor.
    if let Some(bad) = first_non_finite(st.tensors.iter().map(|(n, (_, v))| (n.as_str(), v.as_slice()))) {
        return Err(bad_checkpoint(path, bad));
    }
    let tensor = |name: &str, shape: &[usize]| -> Result<Option<Tensor>> {
        match st.tensors.get(name) {
            None => Ok(None),
            Some((s, _)) if s != shape => Err(bad(format!("tensor {name} is {s:?} but the model needs {shape:?}"))),
            Some((s, v)) => Ok(Some(Tensor::from_slice(gpu, s, v)?)),
        }
    };
    let averaged: Option<u64> = match st.metadata.get("averaged") {
        None => None,
        Some(n) => Some(n.parse().map_err(|_| bad(format!("metadata averaged {n:?} is not a count")))?),
    };
    let mut average = averaged.map(|count| WeightAverage::resume(count, Vec::with_capacity(specs.len())));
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
        if let Some(a) = average.as_mut() {
            let name = format!("average/{}", spec.name);
            match st.tensors.get(&name) {
                Some((s, v)) if s == &spec.shape => a.mean.push(v.clone()),
                Some((s, _)) => return Err(bad(format!("tensor {name} is {s:?} but the model needs {:?}", spec.shape))),
                None => return Err(bad(format!("missing tensor {name} (the metadata says the run averaged its weights)"))),
            }
        }
    }
    let known: std::collections::HashSet<String> = specs
        .iter()
        .flat_map(|s| [format!("param/{}", s.name), format!("optim/{}/0", s.name), format!("optim/{}/1", s.name)])
        .chain(averaged.is_some().then(|| specs.iter().map(|s| format!("average/{}", s.name))).into_iter().flatten())
        .collect();
    if let Some(extra) = st.tensors.keys().find(|k| !known.contains(*k) && !k.starts_with("input/")) {
        return Err(bad(format!("tensor {extra} is not part of this model")));
    }
    let inputs = st.tensors.into_iter().filter_map(|(k, v)| k.strip_prefix("input/").map(|n| (n.to_string(), v))).collect();
    Ok(Loaded { model: Model { config, specs, params }, optimizer, metadata: st.metadata, inputs, average })
}
