//! The spatial-aggregation network of the paper, inference in plain Rust:
//! three blocks of (conv 3x3, pad 1) + batch norm (eval mode) + ReLU with
//! 3 -> 16 -> 32 -> 64 channels, global average pooling, then an MLP
//! 64 -> 128 -> 64 -> 1 with ReLU between layers, and a sigmoid.

use crate::weights::Tensor;
use std::collections::BTreeMap;

/// Batch-norm epsilon (PyTorch's default, used by the research code).
pub const BN_EPS: f32 = 1e-5;

/// Channel widths of the three conv blocks (input has 3 channels).
pub const CONV_CHANNELS: [usize; 4] = [3, 16, 32, 64];
/// Widths of the MLP layers.
pub const MLP_WIDTHS: [usize; 4] = [64, 128, 64, 1];

/// A conv block with its batch norm folded in.
#[derive(Debug, Clone)]
struct Conv {
    cin: usize,
    cout: usize,
    /// [cout][cin][3][3]
    w: Vec<f32>,
    b: Vec<f32>,
}

#[derive(Debug, Clone)]
struct Linear {
    cin: usize,
    cout: usize,
    /// [cout][cin]
    w: Vec<f32>,
    b: Vec<f32>,
}

/// The loaded network.
#[derive(Debug, Clone)]
pub struct Net {
    convs: Vec<Conv>,
    fcs: Vec<Linear>,
}

fn get<'a>(
    t: &'a BTreeMap<String, Tensor>,
    name: &str,
    dims: &[usize],
) -> Result<&'a [f32], String> {
    let x = t
        .get(name)
        .ok_or_else(|| format!("weights asset lacks tensor `{name}`"))?;
    if x.dims != dims {
        return Err(format!(
            "weights tensor `{name}` has shape {:?}, expected {:?}",
            x.dims, dims
        ));
    }
    if let Some(i) = x.data.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "weights tensor `{name}` has a non-finite value at {i}"
        ));
    }
    Ok(&x.data)
}

impl Net {
    /// Builds the network from named tensors (`conv1.weight`, `bn1.running_var`, ...,
    /// `fc3.bias`; see README.md), checking every shape. Unknown tensors are refused.
    pub fn from_tensors(t: &BTreeMap<String, Tensor>) -> Result<Net, String> {
        let mut expected = Vec::new();
        let mut convs = Vec::new();
        for i in 0..3 {
            let (cin, cout) = (CONV_CHANNELS[i], CONV_CHANNELS[i + 1]);
            let l = i + 1;
            let w = get(t, &format!("conv{l}.weight"), &[cout, cin, 3, 3])?;
            let b = get(t, &format!("conv{l}.bias"), &[cout])?;
            let g = get(t, &format!("bn{l}.weight"), &[cout])?;
            let beta = get(t, &format!("bn{l}.bias"), &[cout])?;
            let mean = get(t, &format!("bn{l}.running_mean"), &[cout])?;
            let var = get(t, &format!("bn{l}.running_var"), &[cout])?;
            for s in [
                "conv{}.weight",
                "conv{}.bias",
                "bn{}.weight",
                "bn{}.bias",
                "bn{}.running_mean",
                "bn{}.running_var",
            ] {
                expected.push(s.replace("{}", &l.to_string()));
            }
            let mut fw = w.to_vec();
            let mut fb = vec![0.0; cout];
            for o in 0..cout {
                if var[o] < 0.0 {
                    return Err(format!(
                        "weights tensor `bn{l}.running_var` is negative at {o}"
                    ));
                }
                let scale = g[o] / (var[o] + BN_EPS).sqrt();
                for x in &mut fw[o * cin * 9..(o + 1) * cin * 9] {
                    *x *= scale;
                }
                fb[o] = (b[o] - mean[o]) * scale + beta[o];
            }
            convs.push(Conv {
                cin,
                cout,
                w: fw,
                b: fb,
            });
        }
        let mut fcs = Vec::new();
        for i in 0..3 {
            let (cin, cout) = (MLP_WIDTHS[i], MLP_WIDTHS[i + 1]);
            let l = i + 1;
            let w = get(t, &format!("fc{l}.weight"), &[cout, cin])?;
            let b = get(t, &format!("fc{l}.bias"), &[cout])?;
            expected.push(format!("fc{l}.weight"));
            expected.push(format!("fc{l}.bias"));
            fcs.push(Linear {
                cin,
                cout,
                w: w.to_vec(),
                b: b.to_vec(),
            });
        }
        if let Some(extra) = t.keys().find(|k| !expected.contains(k)) {
            return Err(format!("weights asset has an unexpected tensor `{extra}`"));
        }
        Ok(Net { convs, fcs })
    }

    /// Deploy probability for a `[3, rows, cols]` grid (channels in class order
    /// no_deploy, coral, deploy), flat channel-major.
    pub fn forward(&self, grid: &[f32], rows: usize, cols: usize) -> Result<f32, String> {
        let hw = rows * cols;
        if hw == 0 || grid.len() != CONV_CHANNELS[0] * hw {
            return Err(format!(
                "network input has {} values, expected 3 x {rows} x {cols}",
                grid.len()
            ));
        }
        let mut x = grid.to_vec();
        for c in &self.convs {
            x = conv3x3_relu(c, &x, rows, cols);
        }
        // Global average pooling.
        let last = CONV_CHANNELS[3];
        let mut v: Vec<f32> = (0..last)
            .map(|ch| x[ch * hw..(ch + 1) * hw].iter().sum::<f32>() / hw as f32)
            .collect();
        for (i, fc) in self.fcs.iter().enumerate() {
            let mut y = fc.b.clone();
            for (o, yo) in y.iter_mut().enumerate() {
                let row = &fc.w[o * fc.cin..(o + 1) * fc.cin];
                *yo += row.iter().zip(&v).map(|(a, b)| a * b).sum::<f32>();
            }
            if i + 1 < self.fcs.len() {
                for yo in &mut y {
                    *yo = yo.max(0.0);
                }
            }
            debug_assert_eq!(y.len(), fc.cout);
            v = y;
        }
        let z = v[0];
        Ok(1.0 / (1.0 + (-z).exp()))
    }
}

fn conv3x3_relu(c: &Conv, x: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let hw = rows * cols;
    let (pr, pc) = (rows + 2, cols + 2);
    // Zero-padded copy of the input: [cin][rows + 2][cols + 2].
    let mut padded = vec![0.0f32; c.cin * pr * pc];
    for i in 0..c.cin {
        for r in 0..rows {
            let dst = (i * pr + r + 1) * pc + 1;
            padded[dst..dst + cols].copy_from_slice(&x[i * hw + r * cols..i * hw + (r + 1) * cols]);
        }
    }
    let mut y = vec![0.0f32; c.cout * hw];
    for o in 0..c.cout {
        let out = &mut y[o * hw..(o + 1) * hw];
        out.fill(c.b[o]);
        for i in 0..c.cin {
            let k = &c.w[(o * c.cin + i) * 9..(o * c.cin + i + 1) * 9];
            let inp = &padded[i * pr * pc..(i + 1) * pr * pc];
            for dr in 0..3 {
                for dc in 0..3 {
                    let w = k[dr * 3 + dc];
                    for r in 0..rows {
                        let src = &inp[(r + dr) * pc + dc..(r + dr) * pc + dc + cols];
                        let dst = &mut out[r * cols..(r + 1) * cols];
                        for (d, s) in dst.iter_mut().zip(src) {
                            *d += w * s;
                        }
                    }
                }
            }
        }
        for v in out.iter_mut() {
            *v = v.max(0.0);
        }
    }
    y
}
