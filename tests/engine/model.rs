//! The whole network at a reduced config (input 96, width 1/8), GPU against the f64 CPU
//! reference running the same definition: the loss, and gradients of parameters from every
//! layer type against central differences of the reference loss, for each variant.

use crate::common::{gpu, random_batch, upload, Batch as Case, Rng};
use rpnet_gpu::nn::backend::{Array, Reference};
use rpnet_gpu::nn::googlenet::{self, ModelConfig, Targets, Variant};
use rpnet_gpu::nn::model::{Init, Model};
use std::collections::HashMap;

const PAIRS: usize = 2;
const INPUT: usize = 96;

fn case(seed: u64) -> Case {
    random_batch(seed, PAIRS, INPUT)
}

fn arr(data: &[f64], shape: &[usize]) -> Array {
    Array { data: data.to_vec(), shape: shape.to_vec() }
}

fn reference_loss(cfg: &ModelConfig, params: &HashMap<String, Array>, c: &Case, images: usize) -> f64 {
    let mut b = Reference { params };
    let t = Targets {
        abs_c: arr(&c.abs_c[..images * 3], &[images, 3]),
        abs_q: arr(&c.abs_q[..images * 4], &[images, 4]),
        rel_t: arr(&c.rel_t, &[PAIRS, 3]),
        rel_q: arr(&c.rel_q, &[PAIRS, 4]),
    };
    let x = arr(&c.images[..images * 3 * INPUT * INPUT], &[images, 3, INPUT, INPUT]);
    googlenet::loss(&mut b, cfg, &x, &t, 5).unwrap().0.data[0]
}

/// Parameters covering every layer type the variant has.
fn sampled(variant: Variant) -> Vec<&'static str> {
    let mut v = vec![
        "conv1/7x7_s2.weight",          // 7x7/2 convolution, then max pool and LRN downstream
        "conv2/3x3.bias",
        "inception_3a/5x5.weight",      // 5x5 branch
        "inception_4b/3x3.weight",      // 3x3 branch
        "inception_4e/1x1.weight",      // pointwise
        "inception_5b/pool_proj.weight", // after the 3x3/1 max pool
    ];
    match variant {
        Variant::RpNetFc => v.extend(["cls3_fc_pose.weight", "rpnet_fc1.weight", "rpnet_fc_xyz.bias", "rpnet_fc_wpqr.weight"]),
        _ => v.extend(["cls1_reduction_pose.weight", "cls2_fc_pose.weight", "cls3_fc_pose.bias", "cls3_fc_xyz.weight", "cls3_fc_wpqr.bias"]),
    }
    v
}

fn check_variant(variant: Variant, seed: u64) {
    let g = gpu();
    let cfg = ModelConfig::quick(variant, INPUT, 0.125);
    let model = Model::new(&g, cfg, Init::Xavier, seed).unwrap();
    let c = case(seed + 100);
    let images = if cfg.is_siamese() { 2 * PAIRS } else { PAIRS };
    let targets = Targets {
        abs_c: upload(&[images, 3], &c.abs_c[..images * 3]),
        abs_q: upload(&[images, 4], &c.abs_q[..images * 4]),
        rel_t: upload(&[PAIRS, 3], &c.rel_t),
        rel_q: upload(&[PAIRS, 4], &c.rel_q),
    };
    let x = upload(&[images, 3, INPUT, INPUT], &c.images[..images * 3 * INPUT * INPUT]);
    let rpnet_gpu::nn::model::BatchGradients { total: loss, terms, grads } = model.gradients(&x, &targets, 5).unwrap();
    assert!(!terms.is_empty());

    let mut params: HashMap<String, Array> = model
        .specs
        .iter()
        .zip(&model.params)
        .map(|(s, t)| (s.name.clone(), Array { data: t.to_vec().unwrap().into_iter().map(f64::from).collect(), shape: s.shape.clone() }))
        .collect();
    let want = reference_loss(&cfg, &params, &c, images);
    let got = loss.scalar().unwrap() as f64;
    assert!((got - want).abs() <= 1e-3 * want.abs().max(1.0), "{variant:?}: loss {got} vs reference {want}");

    let mut rng = Rng::new(seed);
    for name in sampled(variant) {
        let i = model.index_of(name).unwrap_or_else(|| panic!("{variant:?} has no {name}"));
        let grad: Vec<f64> = grads[i].to_vec().unwrap().into_iter().map(f64::from).collect();
        let scale = grad.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(scale > 0.0, "{variant:?}: {name} gets no gradient");
        let largest = grad.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).unwrap().0;
        for e in [largest, (rng.next_u64() % grad.len() as u64) as usize] {
            let orig = params[name].data[e];
            let h = 1e-4 * orig.abs().max(1e-2);
            params.get_mut(name).unwrap().data[e] = orig + h;
            let plus = reference_loss(&cfg, &params, &c, images);
            params.get_mut(name).unwrap().data[e] = orig - h;
            let minus = reference_loss(&cfg, &params, &c, images);
            params.get_mut(name).unwrap().data[e] = orig;
            let numeric = (plus - minus) / (2.0 * h);
            // f32 forward and backward through ~60 layers against f64 central differences:
            // 1 % of the tensor's largest gradient.
            assert!(
                (grad[e] - numeric).abs() <= 1e-2 * scale,
                "{variant:?}: d loss / d {name}[{e}] = {} on the GPU, {numeric} by central differences (scale {scale})",
                grad[e]
            );
        }
    }
}

#[test]
fn posenet_matches_the_reference() {
    check_variant(Variant::PoseNet, 61);
}

#[test]
fn rpnet_matches_the_reference() {
    check_variant(Variant::RpNet, 62);
}

#[test]
fn rpnet_plus_matches_the_reference() {
    check_variant(Variant::RpNetPlus, 63);
}

#[test]
fn rpnet_fc_matches_the_reference() {
    check_variant(Variant::RpNetFc, 64);
}

#[test]
fn parameter_names_and_shapes_follow_caffe() {
    let specs = googlenet::parameter_specs(&ModelConfig::full(Variant::RpNet)).unwrap();
    let shape = |n: &str| specs.iter().find(|s| s.name == n).map(|s| s.shape.clone()).unwrap_or_else(|| panic!("no {n}"));
    assert_eq!(shape("conv1/7x7_s2.weight"), [64, 3, 7, 7]);
    assert_eq!(shape("inception_3a/3x3.weight"), [128, 96, 3, 3]);
    assert_eq!(shape("inception_5b/pool_proj.weight"), [128, 832, 1, 1]);
    assert_eq!(shape("cls1_fc_pose.weight"), [1024, 128 * 4 * 4]);
    assert_eq!(shape("cls3_fc_pose.weight"), [2048, 1024]);
    assert_eq!(shape("cls3_fc_xyz.weight"), [3, 2048]);
    assert_eq!(shape("cls3_fc_wpqr.bias"), [4]);
    let fc = googlenet::parameter_specs(&ModelConfig::full(Variant::RpNetFc)).unwrap();
    let fshape = |n: &str| fc.iter().find(|s| s.name == n).map(|s| s.shape.clone()).unwrap();
    assert_eq!(fshape("cls3_fc_pose.weight"), [256, 1024]);
    assert_eq!(fshape("rpnet_fc1.weight"), [128, 512]);
    assert_eq!(fshape("rpnet_fc2.weight"), [128, 128]);
    assert!(fc.iter().all(|s| !s.name.starts_with("cls1")), "no aux heads on RPNetFC");
    // Weights decay, biases do not.
    assert!(specs.iter().all(|s| s.decays == s.name.ends_with(".weight")));
}
