//! Max and average pooling with Caffe's output-size rule and Caffe's average divisor.

#[derive(Debug, Clone, Copy)]
pub struct PoolShape {
    pub planes: usize, // batch * channels
    pub height: usize,
    pub width: usize,
    pub kernel: usize,
    pub stride: usize,
    pub pad: usize,
    pub ceil_mode: bool,
}

/// Caffe: ceil((in + 2p - k) / s) + 1, minus one when the last window would start in the
/// padding; floor mode as in PyTorch's default.
fn out_len(input: usize, k: usize, s: usize, p: usize, ceil_mode: bool) -> usize {
    let span = input + 2 * p - k;
    if !ceil_mode {
        return span / s + 1;
    }
    let mut out = span.div_ceil(s) + 1;
    if p > 0 && (out - 1) * s >= input + p {
        out -= 1;
    }
    out
}

impl PoolShape {
    pub fn out_hw(&self) -> (usize, usize) {
        (
            out_len(self.height, self.kernel, self.stride, self.pad, self.ceil_mode),
            out_len(self.width, self.kernel, self.stride, self.pad, self.ceil_mode),
        )
    }

    /// The window of output (oh, ow) clipped to the real input: (h0, h1, w0, w1), half-open.
    fn window(&self, oh: usize, ow: usize) -> (usize, usize, usize, usize) {
        let hs = (oh * self.stride) as isize - self.pad as isize;
        let ws = (ow * self.stride) as isize - self.pad as isize;
        let he = (hs + self.kernel as isize).min(self.height as isize);
        let we = (ws + self.kernel as isize).min(self.width as isize);
        (hs.max(0) as usize, he as usize, ws.max(0) as usize, we as usize)
    }

    /// Caffe's divisor: the window clipped to the padded input, padding included.
    fn divisor(&self, oh: usize, ow: usize) -> f64 {
        let hs = (oh * self.stride) as isize - self.pad as isize;
        let ws = (ow * self.stride) as isize - self.pad as isize;
        let he = (hs + self.kernel as isize).min((self.height + self.pad) as isize);
        let we = (ws + self.kernel as isize).min((self.width + self.pad) as isize);
        ((he - hs) * (we - ws)) as f64
    }
}

/// (y, argmax as an index within each input plane)
pub fn max_forward(s: &PoolShape, x: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let (oh_n, ow_n) = s.out_hw();
    let mut y = Vec::with_capacity(s.planes * oh_n * ow_n);
    let mut arg = Vec::with_capacity(y.capacity());
    for p in 0..s.planes {
        let plane = &x[p * s.height * s.width..(p + 1) * s.height * s.width];
        for oh in 0..oh_n {
            for ow in 0..ow_n {
                let (h0, h1, w0, w1) = s.window(oh, ow);
                let mut best = (f64::NEG_INFINITY, 0);
                for h in h0..h1 {
                    for w in w0..w1 {
                        let v = plane[h * s.width + w];
                        if v > best.0 {
                            best = (v, h * s.width + w);
                        }
                    }
                }
                y.push(best.0);
                arg.push(best.1);
            }
        }
    }
    (y, arg)
}

pub fn max_backward(s: &PoolShape, argmax: &[usize], dy: &[f64]) -> Vec<f64> {
    let (oh_n, ow_n) = s.out_hw();
    let mut dx = vec![0.0; s.planes * s.height * s.width];
    for p in 0..s.planes {
        for o in 0..oh_n * ow_n {
            let i = p * oh_n * ow_n + o;
            dx[p * s.height * s.width + argmax[i]] += dy[i];
        }
    }
    dx
}

pub fn avg_forward(s: &PoolShape, x: &[f64]) -> Vec<f64> {
    let (oh_n, ow_n) = s.out_hw();
    let mut y = Vec::with_capacity(s.planes * oh_n * ow_n);
    for p in 0..s.planes {
        let plane = &x[p * s.height * s.width..(p + 1) * s.height * s.width];
        for oh in 0..oh_n {
            for ow in 0..ow_n {
                let (h0, h1, w0, w1) = s.window(oh, ow);
                let sum: f64 = (h0..h1).flat_map(|h| (w0..w1).map(move |w| (h, w))).map(|(h, w)| plane[h * s.width + w]).sum();
                y.push(sum / s.divisor(oh, ow));
            }
        }
    }
    y
}

pub fn avg_backward(s: &PoolShape, dy: &[f64]) -> Vec<f64> {
    let (oh_n, ow_n) = s.out_hw();
    let mut dx = vec![0.0; s.planes * s.height * s.width];
    for p in 0..s.planes {
        for oh in 0..oh_n {
            for ow in 0..ow_n {
                let g = dy[(p * oh_n + oh) * ow_n + ow] / s.divisor(oh, ow);
                let (h0, h1, w0, w1) = s.window(oh, ow);
                for h in h0..h1 {
                    for w in w0..w1 {
                        dx[p * s.height * s.width + h * s.width + w] += g;
                    }
                }
            }
        }
    }
    dx
}
