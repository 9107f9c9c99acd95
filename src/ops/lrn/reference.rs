//! Local response normalisation across channels (Caffe: alpha is divided by the size).

#[derive(Debug, Clone, Copy)]
pub struct LrnShape {
    pub batch: usize,
    pub channels: usize,
    pub plane: usize, // H * W
    pub size: usize,
    pub alpha: f64,
    pub beta: f64,
    pub k: f64,
}

impl LrnShape {
    fn neighbours(&self, c: usize) -> std::ops::Range<usize> {
        let half = self.size / 2;
        c.saturating_sub(half)..(c + half + 1).min(self.channels)
    }

    fn scale(&self, x: &[f64], b: usize, c: usize, p: usize) -> f64 {
        let sq: f64 = self.neighbours(c).map(|cc| x[(b * self.channels + cc) * self.plane + p].powi(2)).sum();
        self.k + self.alpha / self.size as f64 * sq
    }
}

pub fn forward(s: &LrnShape, x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; x.len()];
    for b in 0..s.batch {
        for c in 0..s.channels {
            for p in 0..s.plane {
                let i = (b * s.channels + c) * s.plane + p;
                y[i] = x[i] * s.scale(x, b, c, p).powf(-s.beta);
            }
        }
    }
    y
}

/// dx by the chain rule written out directly (not the closed form the kernel uses), so the
/// two derivations check each other.
pub fn backward(s: &LrnShape, x: &[f64], dy: &[f64]) -> Vec<f64> {
    let mut dx = vec![0.0; x.len()];
    for b in 0..s.batch {
        for p in 0..s.plane {
            for c in 0..s.channels {
                // y[c] = x[c] * scale[c]^-beta; scale[c] depends on x[j] for j near c.
                let i = (b * s.channels + c) * s.plane + p;
                let sc = s.scale(x, b, c, p);
                dx[i] += dy[i] * sc.powf(-s.beta);
                let dy_dscale = -s.beta * x[i] * sc.powf(-s.beta - 1.0);
                for j in s.neighbours(c) {
                    let xj = (b * s.channels + j) * s.plane + p;
                    dx[xj] += dy[i] * dy_dscale * 2.0 * s.alpha / s.size as f64 * x[xj];
                }
            }
        }
    }
    dx
}
