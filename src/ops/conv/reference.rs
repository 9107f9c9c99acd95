//! 2-D convolution (cross-correlation, as in Caffe), NCHW input, OIHW weights.

#[derive(Debug, Clone, Copy)]
pub struct ConvShape {
    pub batch: usize,
    pub in_channels: usize,
    pub height: usize,
    pub width: usize,
    pub out_channels: usize,
    pub kernel: usize,
    pub stride: usize,
    pub pad: usize,
}

impl ConvShape {
    pub fn out_hw(&self) -> (usize, usize) {
        (
            (self.height + 2 * self.pad - self.kernel) / self.stride + 1,
            (self.width + 2 * self.pad - self.kernel) / self.stride + 1,
        )
    }

    fn x_index(&self, b: usize, c: usize, h: usize, w: usize) -> usize {
        ((b * self.in_channels + c) * self.height + h) * self.width + w
    }

    fn w_index(&self, o: usize, c: usize, kh: usize, kw: usize) -> usize {
        ((o * self.in_channels + c) * self.kernel + kh) * self.kernel + kw
    }

    /// The input pixel read by output (oh, ow) at kernel tap (kh, kw), if not padding.
    fn tap(&self, oh: usize, ow: usize, kh: usize, kw: usize) -> Option<(usize, usize)> {
        let h = (oh * self.stride + kh) as isize - self.pad as isize;
        let w = (ow * self.stride + kw) as isize - self.pad as isize;
        (h >= 0 && w >= 0 && (h as usize) < self.height && (w as usize) < self.width).then_some((h as usize, w as usize))
    }
}

pub fn forward(s: &ConvShape, x: &[f64], weight: &[f64], bias: Option<&[f64]>) -> Vec<f64> {
    let (oh_n, ow_n) = s.out_hw();
    let mut y = vec![0.0; s.batch * s.out_channels * oh_n * ow_n];
    for b in 0..s.batch {
        for o in 0..s.out_channels {
            for oh in 0..oh_n {
                for ow in 0..ow_n {
                    let mut acc = bias.map_or(0.0, |bias| bias[o]);
                    for c in 0..s.in_channels {
                        for kh in 0..s.kernel {
                            for kw in 0..s.kernel {
                                if let Some((h, w)) = s.tap(oh, ow, kh, kw) {
                                    acc += x[s.x_index(b, c, h, w)] * weight[s.w_index(o, c, kh, kw)];
                                }
                            }
                        }
                    }
                    y[((b * s.out_channels + o) * oh_n + oh) * ow_n + ow] = acc;
                }
            }
        }
    }
    y
}

/// Gradients with respect to input, weights and bias, given the output gradient.
pub fn backward(s: &ConvShape, x: &[f64], weight: &[f64], dy: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (oh_n, ow_n) = s.out_hw();
    let mut dx = vec![0.0; x.len()];
    let mut dw = vec![0.0; weight.len()];
    let mut db = vec![0.0; s.out_channels];
    for b in 0..s.batch {
        for o in 0..s.out_channels {
            for oh in 0..oh_n {
                for ow in 0..ow_n {
                    let g = dy[((b * s.out_channels + o) * oh_n + oh) * ow_n + ow];
                    db[o] += g;
                    for c in 0..s.in_channels {
                        for kh in 0..s.kernel {
                            for kw in 0..s.kernel {
                                if let Some((h, w)) = s.tap(oh, ow, kh, kw) {
                                    dx[s.x_index(b, c, h, w)] += g * weight[s.w_index(o, c, kh, kw)];
                                    dw[s.w_index(o, c, kh, kw)] += g * x[s.x_index(b, c, h, w)];
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    (dx, dw, db)
}
