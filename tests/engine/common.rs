//! Shared helpers: the device, seeded random data, and closeness checks that report the
//! worst element.

use rpnet_gpu::{Gpu, Tensor};

/// Central differences probe with this step: truncation error around 1e-10 ...
pub const EPS: f64 = 1e-5;
/// ... so a reference backward must match them to 1e-6, relative.
pub const NUMERIC_TOL: f64 = 1e-6;

pub fn gpu() -> Gpu {
    rpnet_gpu::gpu::shared().expect("a Vulkan adapter (install mesa-vulkan-drivers for lavapipe)")
}

/// The shared device and a second one on the other kernel schedule (registers or subgroups
/// against tiled), so every check runs both.
pub fn both_devices() -> Vec<Gpu> {
    vec![gpu(), rpnet_gpu::gpu::shared_other_profile().expect("second device")]
}

/// Test data from the crate's seeded generator.
pub struct Rng(rpnet_gpu::rng::Rng);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(rpnet_gpu::rng::Rng::new(seed))
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }
    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    pub fn vec(&mut self, n: usize, scale: f64) -> Vec<f64> {
        (0..n).map(|_| self.uniform() * scale).collect()
    }
    /// Values that are exactly representable in f32 (so GPU and reference see the same input).
    pub fn vec_f32(&mut self, n: usize, scale: f64) -> Vec<f64> {
        self.vec(n, scale).into_iter().map(|v| v as f32 as f64).collect()
    }
    /// Distinct values with gaps of at least `gap` (max pooling without ties), f32-exact.
    pub fn distinct(&mut self, n: usize, gap: f64) -> Vec<f64> {
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            order.swap(i, (self.next_u64() % (i as u64 + 1)) as usize);
        }
        order.into_iter().map(|r| ((r as f64 - n as f64 / 2.0) * gap) as f32 as f64).collect()
    }
}

/// A random training batch of `pairs` pairs at `input` pixels, f32-exact: the images (every
/// pair's first image, then every second one), the absolute poses of those images and the
/// relative poses of the pairs.
pub struct Batch {
    pub images: Vec<f64>,
    pub abs_c: Vec<f64>,
    pub abs_q: Vec<f64>,
    pub rel_t: Vec<f64>,
    pub rel_q: Vec<f64>,
}

pub fn random_batch(seed: u64, pairs: usize, input: usize) -> Batch {
    let mut rng = Rng::new(seed);
    let n = 2 * pairs;
    Batch {
        images: rng.vec_f32(n * 3 * input * input, 100.0),
        abs_c: rng.vec_f32(n * 3, 5.0),
        abs_q: rng.vec_f32(n * 4, 1.0),
        rel_t: rng.vec_f32(pairs * 3, 5.0),
        rel_q: rng.vec_f32(pairs * 4, 1.0),
    }
}

pub fn upload(shape: &[usize], data: &[f64]) -> Tensor {
    upload_on(&gpu(), shape, data)
}

pub fn upload_on(g: &Gpu, shape: &[usize], data: &[f64]) -> Tensor {
    Tensor::from_f64(g, shape, data).expect("upload")
}

pub fn download(t: &Tensor) -> Vec<f64> {
    t.to_vec().expect("download").into_iter().map(f64::from).collect()
}

/// Asserts |got - want| <= tol * max(1, max |want|) everywhere; the scale keeps the bound
/// meaningful for both small and large outputs. Reports the worst element.
pub fn assert_close(what: &str, got: &[f64], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let (mut worst, mut at) = (0.0f64, 0);
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(g.is_finite(), "{what}: element {i} is {g}");
        let e = (g - w).abs();
        if e > worst {
            worst = e;
            at = i;
        }
    }
    assert!(
        worst <= tol * scale,
        "{what}: worst error {worst:.3e} at element {at} (got {}, want {}), allowed {:.3e}",
        got[at],
        want[at],
        tol * scale
    );
}

/// Central-difference gradient of a scalar function at `x`, one coordinate at a time.
pub fn numeric_gradient(x: &[f64], eps: f64, mut f: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
    let mut probe = x.to_vec();
    (0..x.len())
        .map(|i| {
            let orig = probe[i];
            probe[i] = orig + eps;
            let plus = f(&probe);
            probe[i] = orig - eps;
            let minus = f(&probe);
            probe[i] = orig;
            (plus - minus) / (2.0 * eps)
        })
        .collect()
}

/// sum_i w[i] * y[i]: projecting an output on fixed weights turns any op into a scalar
/// function whose gradient with respect to the output is exactly `w`.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The first step of every gradient check: an f64 reference backward against central
/// differences of the f64 reference forward (L = <dy, f(x)>, so dL/dx is exactly what
/// backward(dy) must return). The second, the GPU backward against the reference backward,
/// uses the op's f32 tolerance.
pub fn check_numeric(what: &str, x: &[f64], analytic: &[f64], f: impl FnMut(&[f64]) -> f64) {
    let numeric = numeric_gradient(x, EPS, f);
    assert_close(&format!("{what}: reference backward vs central differences"), analytic, &numeric, NUMERIC_TOL);
}
