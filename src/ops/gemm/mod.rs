//! The strided, batched GEMM every matrix product goes through (FC layers, convolutions
//! and their gradients), and the choice of schedule per adapter.

#[doc(hidden)]
pub mod generated;
pub mod cases;
pub mod reference;

use super::{as_u32, bits, workgroup_grid};
use crate::error::{shape_err, Error, Result};
use crate::gpu::{Gpu, Kernel, KernelProfile, Shader};
use crate::tensor::Tensor;

pub(crate) static GEMM: Shader = Shader { name: "gemm", source: include_str!("gemm.wgsl") };
pub(crate) static GEMM_VEC4: Shader = Shader { name: "gemm_vec4", source: include_str!("generated/gemm_vec4.wgsl") };
pub(crate) static GEMM_VEC4_SG: Shader = Shader { name: "gemm_vec4_sg", source: include_str!("generated/gemm_vec4_sg.wgsl") };

/// Where one operand's elements live: element (z, r, row, col) is at
/// `offset + z * batch + r * reduce + row * rows + col * cols`.
#[derive(Debug, Clone, Copy, Default)]
pub struct View {
    pub offset: usize,
    pub rows: usize,
    pub cols: usize,
    pub batch: usize,
    pub reduce: usize,
}

impl View {
    /// A row-major matrix with `cols_len` columns.
    pub fn row_major(cols_len: usize) -> View {
        View { rows: cols_len, cols: 1, ..View::default() }
    }

    /// The transpose of a row-major matrix with `cols_len` columns.
    pub fn transposed(cols_len: usize) -> View {
        View { rows: 1, cols: cols_len, ..View::default() }
    }

    pub fn at(mut self, offset: usize) -> View {
        self.offset = offset;
        self
    }

    pub fn batch(mut self, stride: usize) -> View {
        self.batch = stride;
        self
    }

    pub fn reduce(mut self, stride: usize) -> View {
        self.reduce = stride;
        self
    }

    /// The largest element index touched over the given extents.
    fn last_index(&self, batches: usize, reduces: usize, rows: usize, cols: usize) -> usize {
        self.offset + (batches - 1) * self.batch + (reduces - 1) * self.reduce + (rows - 1) * self.rows + (cols - 1) * self.cols
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bias {
    None,
    PerRow,
    PerCol,
}

/// C (M x N) = alpha * sum_r A_r (M x K) B_r (K x N), over `batch` independent products.
#[derive(Debug, Clone, Copy)]
pub struct Gemm {
    pub m: usize,
    pub n: usize,
    pub k: usize,
    pub batch: usize,
    pub reduce: usize,
    pub alpha: f32,
    pub accumulate: bool,
    /// ReLU of the stored result (a layer's activation fused into its product's store).
    pub relu: bool,
}

impl Gemm {
    pub fn new(m: usize, n: usize, k: usize) -> Gemm {
        Gemm { m, n, k, batch: 1, reduce: 1, alpha: 1.0, accumulate: false, relu: false }
    }
}

/// Output block of one scalar `gemm_registers` workgroup (see gemm.wgsl).
const REGISTER_ROWS: usize = 64;
const REGISTER_COLS: usize = 64;
/// Rows per workgroup and columns per invocation of the vec4 kernels (gemm_vec4.wgsl).
const VEC4_ROWS: usize = 16;
const VEC4_COLS: usize = 16;
/// Rows per workgroup of their subgroup forms (gemm_vec4_sg.wgsl), and the subgroup size
/// those are written for.
const VEC4_SG_ROWS: usize = 32;
const VEC4_SG_LANES: u32 = 8;

/// Workgroup width (WGX) of the register-blocked kernels (these and conv_sg.wgsl's): one
/// 8-lane subgroup. Lavapipe runs an idle invocation's whole block of FMAs, and widths
/// rounded up to a power of two left up to 28 of 64 idle (a 3x3 weight gradient of 576
/// columns is 36 invocations wide); 8-wide groups leave at most 7. Measured against the
/// best of 8..64 per product: the same time within this VM's noise, and one pipeline per
/// entry point instead of four (each of these unrolled kernels takes LLVM seconds to
/// compile on a cold start).
pub(crate) const REGISTER_WGX: usize = 8;

/// The generated kernels' epilogue as override constants (see gemm_vec4.wgsl): lavapipe
/// runs every path of a run-time branch, so each pipeline compiles only its own store.
pub(crate) fn with_epilogue(kernel: Kernel, bias_mode: u32, epilogue: u32) -> Kernel {
    kernel.with("BIAS_MODE", bias_mode as f64).with("EPILOGUE", epilogue as f64)
}

/// Every offset and stride but the contiguous one must be a multiple of 4 for vec4 loads.
fn quad_aligned(v: &View, contiguous_rows: bool) -> bool {
    let other = if contiguous_rows { v.cols } else { v.rows };
    [v.offset, other, v.batch, v.reduce].iter().all(|x| x % 4 == 0)
}

/// The vec4 kernel that fits the operands' layouts, if any (see gemm_vec4.wgsl).
fn vec4_kernel(g: &Gemm, a: &View, b: &View) -> Option<GemmKernel> {
    let a_k4 = a.cols == 1 && g.k.is_multiple_of(4) && quad_aligned(a, false);
    let a_m4 = a.rows == 1 && g.m.is_multiple_of(4) && quad_aligned(a, true);
    let b_n4 = b.cols == 1 && g.n.is_multiple_of(4) && quad_aligned(b, false);
    let b_k4 = b.rows == 1 && g.k.is_multiple_of(4) && quad_aligned(b, true);
    match (a_k4, a_m4, b_n4, b_k4) {
        (true, _, true, _) => Some(GemmKernel::K4N4),
        (true, _, _, true) => Some(GemmKernel::K4K4),
        (_, true, true, _) => Some(GemmKernel::M4N4),
        _ => None,
    }
}

/// Every GEMM kernel, with what it needs and how it tiles: the one place that knows
/// which shader, entry point, output block and layout rules go with a kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GemmKernel {
    /// Shared-memory tiles of 64x64 for GPUs (gemm.wgsl); any layout.
    Tiled,
    /// Scalar register blocks of 64x64 (gemm.wgsl); any layout.
    Registers,
    /// vec4 register kernels (gemm_vec4.wgsl, generated): A along k and B along n ...
    K4N4,
    /// ... A and B both along k ...
    K4K4,
    /// ... A along m and B along n.
    M4N4,
    /// The same three with A shared by 8-lane subgroup broadcasts (gemm_vec4_sg.wgsl) ...
    K4N4Sg,
    K4K4Sg,
    M4N4Sg,
    /// ... and its any-layout kernel.
    AnySg,
}

impl GemmKernel {
    pub const ALL: [GemmKernel; 9] = [
        GemmKernel::Tiled,
        GemmKernel::Registers,
        GemmKernel::K4N4,
        GemmKernel::K4K4,
        GemmKernel::M4N4,
        GemmKernel::K4N4Sg,
        GemmKernel::K4K4Sg,
        GemmKernel::M4N4Sg,
        GemmKernel::AnySg,
    ];

    /// Its entry point, which is also its name on the command line.
    pub fn entry(self) -> &'static str {
        match self {
            GemmKernel::Tiled => "gemm_tiled",
            GemmKernel::Registers => "gemm_registers",
            GemmKernel::K4N4 => "gemm_k4_n4",
            GemmKernel::K4K4 => "gemm_k4_k4",
            GemmKernel::M4N4 => "gemm_m4_n4",
            GemmKernel::K4N4Sg => "gemm_k4_n4_sg",
            GemmKernel::K4K4Sg => "gemm_k4_k4_sg",
            GemmKernel::M4N4Sg => "gemm_m4_n4_sg",
            GemmKernel::AnySg => "gemm_any_sg",
        }
    }

    pub fn from_name(name: &str) -> Option<GemmKernel> {
        GemmKernel::ALL.into_iter().find(|k| k.entry() == name)
    }

    /// The vec4 layout kernel this is (itself, or the plain form of a subgroup one).
    fn layout(self) -> Option<GemmKernel> {
        match self {
            GemmKernel::K4N4 | GemmKernel::K4N4Sg => Some(GemmKernel::K4N4),
            GemmKernel::K4K4 | GemmKernel::K4K4Sg => Some(GemmKernel::K4K4),
            GemmKernel::M4N4 | GemmKernel::M4N4Sg => Some(GemmKernel::M4N4),
            _ => None,
        }
    }

    /// Its subgroup form (the any-layout one for the scalar kernels).
    fn with_subgroups(self) -> GemmKernel {
        match self {
            GemmKernel::K4N4 => GemmKernel::K4N4Sg,
            GemmKernel::K4K4 => GemmKernel::K4K4Sg,
            GemmKernel::M4N4 => GemmKernel::M4N4Sg,
            GemmKernel::Tiled => GemmKernel::Tiled,
            _ => GemmKernel::AnySg,
        }
    }

    pub fn uses_subgroups(self) -> bool {
        matches!(self, GemmKernel::K4N4Sg | GemmKernel::K4K4Sg | GemmKernel::M4N4Sg | GemmKernel::AnySg)
    }

    /// Whether it computes products of these layouts (the vec4 kernels read quads).
    pub fn fits(self, g: &Gemm, a: &View, b: &View) -> bool {
        match self.layout() {
            Some(layout) => vec4_kernel(g, a, b) == Some(layout),
            None => true,
        }
    }

    /// Whether it can fold a batch that shares A into its columns (B along n, or any layout).
    fn folds_batch(self) -> bool {
        matches!(self.layout(), Some(GemmKernel::K4N4 | GemmKernel::M4N4)) || self == GemmKernel::AnySg
    }

    /// Whether it stores quads of C where C's rows allow (see store4).
    fn stores_quads(self) -> bool {
        self.layout().is_some()
    }

    /// The pipeline and its output block (rows, columns per workgroup).
    fn pipeline(self, bias_mode: u32, epilogue: u32) -> (Kernel, usize, usize) {
        match self {
            GemmKernel::Tiled => (Kernel::new(&GEMM, self.entry()), 64, 64),
            GemmKernel::Registers => (Kernel::new(&GEMM, self.entry()), REGISTER_ROWS, REGISTER_COLS),
            _ => {
                let (shader, rows) = if self.uses_subgroups() { (&GEMM_VEC4_SG, VEC4_SG_ROWS) } else { (&GEMM_VEC4, VEC4_ROWS) };
                let kernel = Kernel::new(shader, self.entry()).with("WGX", REGISTER_WGX as f64);
                (with_epilogue(kernel, bias_mode, epilogue), rows, VEC4_COLS * REGISTER_WGX)
            }
        }
    }
}

thread_local! {
    /// A kernel every product launched from this thread takes while set (benchmarks compare
    /// kernels with it: `cargo bench --bench kernels -- --kernel NAME`); a product it cannot
    /// run then fails. Per thread, so tests that force one do not disturb the others.
    static FORCED: std::cell::Cell<Option<GemmKernel>> = const { std::cell::Cell::new(None) };
}

/// Forces (or, with None, frees) the kernel of this thread's products.
pub fn force_kernel(kernel: Option<GemmKernel>) {
    FORCED.with(|f| f.set(kernel));
}

fn forced_kernel() -> Option<GemmKernel> {
    FORCED.with(|f| f.get())
}

/// Which kernel runs a GEMM; by default the one that suits the adapter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Schedule {
    /// Register blocking for CPU Vulkan (gemm_vec4.wgsl, else gemm.wgsl's scalar kernel).
    Registers,
    /// The same with the A operand shared by subgroup broadcasts (gemm_vec4_sg.wgsl);
    /// needs 8-lane subgroups.
    Subgroups,
    /// Shared-memory tiles for GPUs.
    Tiled,
}

impl Schedule {
    pub fn for_gpu(gpu: &Gpu) -> Schedule {
        match gpu.profile() {
            KernelProfile::Registers if Schedule::Subgroups.runs_on(gpu) => Schedule::Subgroups,
            KernelProfile::Registers => Schedule::Registers,
            KernelProfile::Tiled => Schedule::Tiled,
        }
    }

    /// Whether the device can run this schedule (only the subgroup kernels need more).
    pub fn runs_on(self, gpu: &Gpu) -> bool {
        self != Schedule::Subgroups || gpu.subgroup_lanes() == Some(VEC4_SG_LANES)
    }

    /// Every schedule the device can run (tests compare each against the reference).
    pub fn available(gpu: &Gpu) -> Vec<Schedule> {
        [Schedule::Registers, Schedule::Tiled, Schedule::Subgroups].into_iter().filter(|s| s.runs_on(gpu)).collect()
    }
}

/// The kernel a product runs on: tiled on GPUs; on CPU Vulkan the vec4 kernel that fits
/// the operands' layouts (in its subgroup form where the device has one), else the scalar one.
pub fn kernel_for(g: &Gemm, a: &View, b: &View, schedule: Schedule) -> GemmKernel {
    let plain = vec4_kernel(g, a, b).unwrap_or(GemmKernel::Registers);
    match schedule {
        Schedule::Tiled => GemmKernel::Tiled,
        Schedule::Subgroups => plain.with_subgroups(),
        Schedule::Registers => plain,
    }
}

#[allow(clippy::too_many_arguments)]
pub fn gemm(
    g: &Gemm,
    a: &Tensor,
    av: View,
    b: &Tensor,
    bv: View,
    c: &Tensor,
    cv: View,
    bias: Option<(&Tensor, Bias)>,
    schedule: Option<Schedule>,
) -> Result<()> {
    const OP: &str = "gemm";
    if g.m == 0 || g.n == 0 || g.batch == 0 {
        return Ok(());
    }
    if g.k == 0 || g.reduce == 0 {
        return shape_err(OP, format!("empty inner dimension (K = {}, reduce = {})", g.k, g.reduce));
    }
    let check = |name: &str, t: &Tensor, last: usize| {
        if last >= t.numel() {
            shape_err(OP, format!("operand {name} {:?} has {} elements but the product reads index {last}", t.shape(), t.numel()))
        } else {
            Ok(())
        }
    };
    check("A", a, av.last_index(g.batch, g.reduce, g.m, g.k))?;
    check("B", b, bv.last_index(g.batch, g.reduce, g.k, g.n))?;
    check("C", c, cv.last_index(g.batch, 1, g.m, g.n))?;
    let (bias_mode, bias_t) = match bias {
        Some((t, Bias::PerRow)) if t.numel() >= g.m => (1u32, t),
        Some((t, Bias::PerCol)) if t.numel() >= g.n => (2u32, t),
        Some((t, mode)) => return shape_err(OP, format!("bias {:?} too short for {mode:?} of a {}x{} product", t.shape(), g.m, g.n)),
        None => (0u32, c),
    };
    let gpu = c.gpu();
    let u = |v: usize| as_u32(OP, v);
    let mut params = vec![
        u(g.m)?, u(g.n)?, u(g.k)?, u(g.reduce)?,
        u(av.offset)?, u(av.rows)?, u(av.cols)?, u(av.batch)?, u(av.reduce)?,
        u(bv.offset)?, u(bv.rows)?, u(bv.cols)?, u(bv.batch)?, u(bv.reduce)?,
        u(cv.offset)?, u(cv.rows)?, u(cv.cols)?, u(cv.batch)?,
        bias_mode, g.accumulate as u32 | (g.relu as u32) << 1, bits(g.alpha),
    ];
    let schedule = schedule.unwrap_or_else(|| Schedule::for_gpu(gpu));
    if !schedule.runs_on(gpu) {
        return Err(Error::Device(format!("gemm: the {schedule:?} schedule needs {VEC4_SG_LANES}-lane subgroups, which {} lacks", gpu.adapter().name)));
    }
    let kernel = match forced_kernel() {
        Some(k) if !k.fits(g, &av, &bv) => {
            return shape_err(OP, format!("the forced kernel {} cannot run a {}x{}x{} product of these layouts", k.entry(), g.m, g.k, g.n));
        }
        Some(k) if k.uses_subgroups() && gpu.subgroup_lanes() != Some(VEC4_SG_LANES) => {
            return Err(Error::Device(format!("gemm: the forced kernel {} needs {VEC4_SG_LANES}-lane subgroups, which {} lacks", k.entry(), gpu.adapter().name)));
        }
        Some(k) => k,
        None => kernel_for(g, &av, &bv, schedule),
    };
    // A bias-less product still binds something at the bias slot (the layout is fixed).
    let bias_buffer = if bias_mode == 0 { a.buffer() } else { bias_t.buffer() };
    // The vec4 kernels with B along n can fold a batch that shares A (a convolution's
    // weights) into the columns: per-image products of small images then fill workgroups.
    // The any-layout kernel folds any batch that shares A (it resolves each column's image).
    let fold = g.batch > 1
        && av.batch == 0
        && kernel.folds_batch()
        && (kernel == GemmKernel::AnySg || cv.cols == 1 && bv.batch.is_multiple_of(4));
    let (n_cols, grid_batch) = if fold { (g.n * g.batch, 1) } else { (g.n, g.batch) };
    params[1] = u(n_cols)?;
    params.push(if fold { u(g.n)? } else { 0 });
    // The vec4 kernels store a quad of C in one go where C's rows allow it (see store4).
    let quad_rows = cv.cols == 1 && [cv.rows, cv.offset, cv.batch, g.n].iter().all(|x| x % 4 == 0);
    if kernel.stores_quads() {
        params[19] |= (quad_rows as u32) << 2;
    }
    let (pipeline, rows, cols) = kernel.pipeline(bias_mode, params[19]);
    let grid = workgroup_grid(gpu, OP, [n_cols.div_ceil(cols), g.m.div_ceil(rows), grid_batch], || {
        format!("{} products of {}x{} by {}x{}", g.batch, g.m, g.k, g.k, g.n)
    })?;
    gpu.dispatch(&pipeline, &params, &[(1, a.buffer()), (2, b.buffer()), (3, bias_buffer), (4, c.buffer())], grid);
    Ok(())
}

/// Row-major A [M, K] times B [K, N]; leading dimensions of A are a batch when B is 2-D.
pub fn matmul(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    matmul_with(a, b, None)
}

pub fn matmul_with(a: &Tensor, b: &Tensor, schedule: Option<Schedule>) -> Result<Tensor> {
    let (as_, bs) = (a.shape(), b.shape());
    if as_.len() != 2 || bs.len() != 2 || as_[1] != bs[0] {
        return shape_err("matmul", format!("A {as_:?} times B {bs:?}: need [M, K] x [K, N]"));
    }
    let (m, k, n) = (as_[0], as_[1], bs[1]);
    let c = Tensor::uninit(a.gpu(), &[m, n])?;
    gemm(&Gemm::new(m, n, k), a, View::row_major(k), b, View::row_major(n), &c, View::row_major(n), None, schedule)?;
    Ok(c)
}
