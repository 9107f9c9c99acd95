//! Checkpoints: a round trip gives bit-identical parameters and optimiser state; truncated,
//! foreign or mismatched files give an error that says what is wrong.

use crate::common::{gpu, upload, Rng};
use rpnet_gpu::checkpoint::{self, read_safetensors, Metadata};
use rpnet_gpu::nn::googlenet::{ModelConfig, Variant};
use rpnet_gpu::nn::model::{Init, Model};
use rpnet_gpu::nn::optim::{Optimizer, OptimizerConfig, OptimizerKind, StepSchedule};
use rpnet_gpu::Tensor;

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("rpnet-ckpt-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A model one Adam update in, so every parameter and both moments hold values of their
/// own. The gradients are random: a checkpoint stores whatever the tensors hold, and a
/// training step would compile and run the whole network's kernels (most of these tests'
/// time with an empty shader cache) for nothing a round trip looks at.
fn trained(variant: Variant) -> (Model, Optimizer) {
    let g = gpu();
    let mut cfg = ModelConfig::quick(variant, 64, 0.0625);
    cfg.dropout = false;
    let mut model = Model::new(&g, cfg, Init::He, 3).unwrap();
    let mut opt = Optimizer::new(
        OptimizerConfig { kind: OptimizerKind::Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8 }, schedule: StepSchedule::constant(1e-3), weight_decay: 0.01, xyz_decay: true },
        model.specs.len(),
    );
    let mut rng = Rng::new(4);
    let grads: Vec<Tensor> = model.params.iter().map(|p| upload(p.shape(), &rng.vec_f32(p.numel(), 1.0))).collect();
    model.apply_gradients(&mut opt, &grads).unwrap();
    (model, opt)
}

#[test]
fn a_round_trip_is_bit_identical() {
    let (model, opt) = trained(Variant::RpNet);
    let path = scratch("rt").join("model.safetensors");
    let mut extra = Metadata::new();
    extra.insert("scene".into(), "synthetic".into());
    checkpoint::save(&path, &model, &opt, &extra).unwrap();
    let back = checkpoint::load(&path, &gpu()).unwrap();
    assert_eq!(back.model.config, model.config);
    assert_eq!(back.model.specs, model.specs);
    assert_eq!(back.optimizer.step, 1);
    assert_eq!(back.optimizer.config, opt.config);
    assert_eq!(back.metadata["scene"], "synthetic");
    for (i, (a, b)) in model.params.iter().zip(&back.model.params).enumerate() {
        let (a, b) = (a.to_vec().unwrap(), b.to_vec().unwrap());
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "parameter {}", model.specs[i].name);
        let (sa, sb) = (opt.slot(i).unwrap(), back.optimizer.slot(i).unwrap());
        assert_eq!(sa.first.to_vec().unwrap(), sb.first.to_vec().unwrap());
        assert_eq!(sa.second.as_ref().unwrap().to_vec().unwrap(), sb.second.as_ref().unwrap().to_vec().unwrap());
    }
    // No temporary file is left beside it.
    let names: Vec<_> = std::fs::read_dir(path.parent().unwrap()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 1, "{names:?}");
}

#[test]
fn truncated_foreign_and_mismatched_checkpoints_are_refused_clearly() {
    let (model, opt) = trained(Variant::RpNetFc);
    let dir = scratch("bad");
    let path = dir.join("model.safetensors");
    checkpoint::save(&path, &model, &opt, &Metadata::new()).unwrap();
    let bytes = std::fs::read(&path).unwrap();

    let cut = dir.join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    let err = checkpoint::load(&cut, &gpu()).err().expect("truncated").to_string();
    assert!(err.contains("cut.safetensors") && err.contains("truncated"), "{err}");
    std::fs::write(&cut, &bytes[..5]).unwrap();
    let err = checkpoint::load(&cut, &gpu()).err().expect("tiny").to_string();
    assert!(err.contains("shorter than the 8-byte header"), "{err}");

    let junk = dir.join("junk.safetensors");
    std::fs::write(&junk, b"\x10\0\0\0\0\0\0\0not json at all!").unwrap();
    let err = checkpoint::load(&junk, &gpu()).err().expect("junk").to_string();
    assert!(err.contains("header is not JSON"), "{err}");

    // The same tensors under another config: the first wrong name or shape is named.
    let st = read_safetensors(&path).unwrap();
    let mut meta = st.metadata.clone();
    let mut other = model.config;
    other.width = 0.125;
    meta.insert("model".into(), serde_json::to_string(&other).unwrap());
    let mut header = serde_json::Map::new();
    header.insert("__metadata__".into(), serde_json::to_value(&meta).unwrap());
    let mut data = Vec::new();
    for (name, (shape, v)) in &st.tensors {
        header.insert(name.clone(), serde_json::json!({"dtype": "F32", "shape": shape, "data_offsets": [data.len(), data.len() + v.len() * 4]}));
        data.extend_from_slice(bytemuck::cast_slice(v));
    }
    let head = serde_json::to_vec(&serde_json::Value::Object(header)).unwrap();
    let mut file = (head.len() as u64).to_le_bytes().to_vec();
    file.extend_from_slice(&head);
    file.extend_from_slice(&data);
    let mismatched = dir.join("mismatched.safetensors");
    std::fs::write(&mismatched, file).unwrap();
    let err = checkpoint::load(&mismatched, &gpu()).err().expect("mismatched").to_string();
    assert!(err.contains("param/conv1/7x7_s2.weight is [4, 3, 7, 7] but the model needs [8, 3, 7, 7]"), "{err}");
}
