//! The fully connected layer y = x W^T + b with W in the (out, in) layout of Caffe and ONNX.

pub fn fc_forward(x: &[f64], weight: &[f64], bias: &[f64], batch: usize, inputs: usize, outputs: usize) -> Vec<f64> {
    let mut y = vec![0.0; batch * outputs];
    for b in 0..batch {
        for o in 0..outputs {
            y[b * outputs + o] = bias[o] + (0..inputs).map(|i| x[b * inputs + i] * weight[o * inputs + i]).sum::<f64>();
        }
    }
    y
}

/// (dx, dW, db)
pub fn fc_backward(
    x: &[f64],
    weight: &[f64],
    dy: &[f64],
    batch: usize,
    inputs: usize,
    outputs: usize,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut dx = vec![0.0; batch * inputs];
    let mut dw = vec![0.0; outputs * inputs];
    let mut db = vec![0.0; outputs];
    for b in 0..batch {
        for o in 0..outputs {
            let g = dy[b * outputs + o];
            db[o] += g;
            for i in 0..inputs {
                dx[b * inputs + i] += g * weight[o * inputs + i];
                dw[o * inputs + i] += g * x[b * inputs + i];
            }
        }
    }
    (dx, dw, db)
}
