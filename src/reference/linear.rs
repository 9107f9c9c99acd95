//! Matrix products: a plain matmul, and the fully connected layer y = x W^T + b with W in
//! the (out, in) layout of Caffe and ONNX.

/// C[m][n] = sum_k A[m][k] B[k][n], all row-major.
pub fn matmul(a: &[f64], b: &[f64], m: usize, k: usize, n: usize) -> Vec<f64> {
    let mut c = vec![0.0; m * n];
    for i in 0..m {
        for j in 0..n {
            c[i * n + j] = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
        }
    }
    c
}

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
