//! Importing ImageNet weights from an ONNX file laid out like the model zoo's bvlc_googlenet
//! (the fixture is written by scripts/make_onnx_fixture.py).

use crate::common::gpu;
use rpnet_gpu::nn::googlenet::{ModelConfig, Variant};
use rpnet_gpu::nn::model::{Init, Model};
use rpnet_gpu::nn::onnx::{import, read_initializers};
use std::path::PathBuf;

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/googlenet_w16.onnx")
}

#[test]
fn trunk_weights_come_from_the_file_and_the_heads_start_fresh() {
    let g = gpu();
    let inits = read_initializers(&fixture()).unwrap();
    assert_eq!(inits.len(), 116);
    let mut model = Model::new(&g, ModelConfig::quick(Variant::RpNet, 64, 1.0 / 16.0), Init::Xavier, 1).unwrap();
    let before: Vec<Vec<f32>> = model.params.iter().map(|t| t.to_vec().unwrap()).collect();
    let report = import(&mut model, &g, &fixture()).unwrap();
    assert_eq!(report.imported.len(), 114, "every convolution of the trunk, weight and bias");
    assert_eq!(report.unused, ["loss3/classifier_w_0", "loss3/classifier_b_0"]);
    assert!(report.fresh.iter().all(|n| n.starts_with("cls")), "{:?}", report.fresh);
    // The values are the script's formula, for both raw_data and float_data tensors.
    for name in ["conv1/7x7_s2", "conv2/3x3_reduce", "inception_5b/pool_proj"] {
        let i = model.index_of(&format!("{name}.weight")).unwrap();
        let w = model.params[i].to_vec().unwrap();
        for (e, v) in w.iter().enumerate().take(50) {
            let want = ((e as f64 * 0.37 + name.len() as f64).sin() * 0.1) as f32;
            assert!((v - want).abs() < 1e-7, "{name}[{e}] = {v}, want {want}");
        }
        let b = model.params[model.index_of(&format!("{name}.bias")).unwrap()].to_vec().unwrap();
        assert!((b[1] - 0.01).abs() < 1e-7);
    }
    let head = model.index_of("cls3_fc_xyz.weight").unwrap();
    assert_eq!(model.params[head].to_vec().unwrap(), before[head], "pose heads keep their initialisation");
}

#[test]
fn a_file_for_another_width_is_refused_with_the_shapes() {
    let g = gpu();
    let mut model = Model::new(&g, ModelConfig::quick(Variant::PoseNet, 64, 1.0 / 8.0), Init::Xavier, 1).unwrap();
    let err = import(&mut model, &g, &fixture()).unwrap_err().to_string();
    assert!(err.contains("conv1/7x7_s2_w_0 is [4, 3, 7, 7] but the model's conv1/7x7_s2.weight is [8, 3, 7, 7]"), "{err}");
    let junk = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("rpnet-junk-{}.onnx", std::process::id()));
    std::fs::write(&junk, b"\xff\xff\xff").unwrap();
    let err = import(&mut model, &g, &junk).unwrap_err().to_string();
    assert!(err.contains("not a readable ONNX model"), "{err}");
}
