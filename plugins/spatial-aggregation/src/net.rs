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

/// Output channels a conv kernel computes together (two 128-bit vectors of `f32`).
const OB: usize = 8;
/// Pixels a conv kernel computes together (the kernel is written out for 4).
const PB: usize = 4;

const _: () = {
    let mut i = 1;
    while i < CONV_CHANNELS.len() {
        assert!(
            CONV_CHANNELS[i].is_multiple_of(OB),
            "conv widths must be whole kernel blocks"
        );
        i += 1;
    }
};

/// Why named tensors do not make the network, or an input does not fit it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NetError {
    /// A tensor the network needs is absent.
    #[error("weights asset lacks tensor `{0}`")]
    MissingTensor(String),
    /// A tensor of the wrong shape.
    #[error("weights tensor `{name}` has shape {got:?}, expected {expected:?}")]
    Shape {
        /// The tensor.
        name: String,
        /// Its shape.
        got: Vec<usize>,
        /// The shape the network needs.
        expected: Vec<usize>,
    },
    /// A tensor holding NaN or an infinity.
    #[error("weights tensor `{name}` has a non-finite value at {index}")]
    NonFinite {
        /// The tensor.
        name: String,
        /// Index of the first such value.
        index: usize,
    },
    /// A batch norm's running variance below 0.
    #[error("weights tensor `bn{layer}.running_var` is negative at {index}")]
    NegativeVariance {
        /// The block, from 1.
        layer: usize,
        /// The channel.
        index: usize,
    },
    /// A tensor that is no part of the network.
    #[error("weights asset has an unexpected tensor `{0}`")]
    UnexpectedTensor(String),
    /// An input grid of the wrong size.
    #[error("network input has {got} values, expected 3 x {rows} x {cols}")]
    InputSize {
        /// Values given.
        got: usize,
        /// Grid rows.
        rows: usize,
        /// Grid columns.
        cols: usize,
    },
}

/// A conv block with its batch norm folded in.
#[derive(Debug, Clone)]
struct Conv {
    cin: usize,
    cout: usize,
    /// Blocks of `OB` output channels: `[cout / OB][cin][3][3][OB]`, so that a kernel
    /// reads its weights in the order it sums them.
    w: Vec<f32>,
    b: Vec<f32>,
}

#[derive(Debug, Clone)]
struct Linear {
    cin: usize,
    cout: usize,
    /// Transposed, `[cin][cout]`: one input's weights to every output are contiguous.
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
) -> Result<&'a [f32], NetError> {
    let x = t
        .get(name)
        .ok_or_else(|| NetError::MissingTensor(name.to_string()))?;
    if x.dims != dims {
        return Err(NetError::Shape {
            name: name.to_string(),
            got: x.dims.clone(),
            expected: dims.to_vec(),
        });
    }
    if let Some(index) = x.data.iter().position(|v| !v.is_finite()) {
        return Err(NetError::NonFinite {
            name: name.to_string(),
            index,
        });
    }
    Ok(&x.data)
}

impl Net {
    /// Builds the network from named tensors (`conv1.weight`, `bn1.running_var`, ...,
    /// `fc3.bias`; see README.md), checking every shape. Unknown tensors are refused.
    pub fn from_tensors(t: &BTreeMap<String, Tensor>) -> Result<Net, NetError> {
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
                    return Err(NetError::NegativeVariance { layer: l, index: o });
                }
                let scale = g[o] / (var[o] + BN_EPS).sqrt();
                for x in &mut fw[o * cin * 9..(o + 1) * cin * 9] {
                    *x *= scale;
                }
                fb[o] = (b[o] - mean[o]) * scale + beta[o];
            }
            // [cout][cin * 9] -> [cout / OB][cin * 9][OB].
            let k = cin * 9;
            let mut bw = vec![0.0; cout * k];
            for (o, row) in fw.chunks_exact(k).enumerate() {
                let (ob, lane) = (o / OB, o % OB);
                for (j, &v) in row.iter().enumerate() {
                    bw[(ob * k + j) * OB + lane] = v;
                }
            }
            convs.push(Conv {
                cin,
                cout,
                w: bw,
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
            let mut wt = vec![0.0; cout * cin];
            for (o, row) in w.chunks_exact(cin).enumerate() {
                for (j, &v) in row.iter().enumerate() {
                    wt[j * cout + o] = v;
                }
            }
            fcs.push(Linear {
                cin,
                cout,
                w: wt,
                b: b.to_vec(),
            });
        }
        if let Some(extra) = t.keys().find(|k| !expected.contains(k)) {
            return Err(NetError::UnexpectedTensor(extra.clone()));
        }
        Ok(Net { convs, fcs })
    }

    /// Deploy probability for a `[3, rows, cols]` grid (channels in class order
    /// no_deploy, coral, deploy), flat channel-major.
    pub fn forward(&self, grid: &[f32], rows: usize, cols: usize) -> Result<f32, NetError> {
        let hw = rows * cols;
        if hw == 0 || grid.len() != CONV_CHANNELS[0] * hw {
            return Err(NetError::InputSize {
                got: grid.len(),
                rows,
                cols,
            });
        }
        let mut x = conv3x3_relu(&self.convs[0], grid, rows, cols);
        for c in &self.convs[1..] {
            x = conv3x3_relu(c, &x, rows, cols);
        }
        // Global average pooling.
        let last = CONV_CHANNELS[3];
        let mut v: Vec<f32> = (0..last)
            .map(|ch| x[ch * hw..(ch + 1) * hw].iter().sum::<f32>() / hw as f32)
            .collect();
        for (i, fc) in self.fcs.iter().enumerate() {
            let mut y = linear(fc, &v);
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

/// `b + w v`, each output summed in input order as `b + (w0 v0 + w1 v1 + ...)`
/// (the order of `Iterator::sum`, from -0.0), vectorised across the outputs.
#[cfg_attr(target_arch = "wasm32", target_feature(enable = "simd128"))]
fn linear(fc: &Linear, v: &[f32]) -> Vec<f32> {
    debug_assert_eq!(v.len(), fc.cin);
    let mut acc = vec![-0.0f32; fc.cout];
    for (wk, &vk) in fc.w.chunks_exact(fc.cout).zip(v) {
        for (a, &w) in acc.iter_mut().zip(wk) {
            *a += w * vk;
        }
    }
    for (a, &b) in acc.iter_mut().zip(&fc.b) {
        *a += b;
    }
    acc
}

/// Four `f32` lanes: a wasm SIMD vector in the plugin, plain arrays elsewhere (the
/// native tests); either way each lane is an ordinary IEEE `f32` multiply and add, so
/// both give the same bits.
#[cfg(target_arch = "wasm32")]
mod lanes {
    use core::arch::wasm32::{f32x4, f32x4_add, f32x4_extract_lane, f32x4_mul, f32x4_splat, v128};

    #[derive(Clone, Copy)]
    pub struct F4(v128);

    impl F4 {
        #[inline]
        #[target_feature(enable = "simd128")]
        pub fn load(s: &[f32; 4]) -> F4 {
            F4(f32x4(s[0], s[1], s[2], s[3]))
        }
        #[inline]
        #[target_feature(enable = "simd128")]
        pub fn splat(x: f32) -> F4 {
            F4(f32x4_splat(x))
        }
        /// `self + w * x`, lane by lane.
        #[inline]
        #[target_feature(enable = "simd128")]
        pub fn add_mul(self, w: F4, x: F4) -> F4 {
            F4(f32x4_add(self.0, f32x4_mul(w.0, x.0)))
        }
        #[inline]
        #[target_feature(enable = "simd128")]
        pub fn to_array(self) -> [f32; 4] {
            [
                f32x4_extract_lane::<0>(self.0),
                f32x4_extract_lane::<1>(self.0),
                f32x4_extract_lane::<2>(self.0),
                f32x4_extract_lane::<3>(self.0),
            ]
        }
    }
}

#[cfg(not(target_arch = "wasm32"))]
mod lanes {
    #[derive(Clone, Copy)]
    pub struct F4([f32; 4]);

    impl F4 {
        #[inline]
        pub fn load(s: &[f32; 4]) -> F4 {
            F4(*s)
        }
        #[inline]
        pub fn splat(x: f32) -> F4 {
            F4([x; 4])
        }
        /// `self + w * x`, lane by lane.
        #[inline]
        pub fn add_mul(self, w: F4, x: F4) -> F4 {
            F4(std::array::from_fn(|l| self.0[l] + w.0[l] * x.0[l]))
        }
        #[inline]
        pub fn to_array(self) -> [f32; 4] {
            self.0
        }
    }
}

use lanes::F4;

/// 3x3 convolution (zero padding 1) + bias + ReLU of a `[cin][rows][cols]` input into
/// `[cout][rows][cols]`. Each output is summed as `b + w x` over `(cin, 3, 3)` in that
/// order, padding zeros included, as a plain loop would; the kernel computes `PB` (= 4)
/// pixels x `OB` (= 8, two vectors) channels at once, vectorised across the channels.
#[cfg_attr(target_arch = "wasm32", target_feature(enable = "simd128"))]
fn conv3x3_relu(c: &Conv, x: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let hw = rows * cols;
    let k = c.cin * 9;
    let np = hw.div_ceil(PB) * PB;
    // im2col: `[np][cin][3][3]`, zero where a tap falls in the padding, and in the
    // rows past `hw` that round the pixels up to whole blocks.
    let mut col = vec![0.0f32; np * k];
    for (p, dst) in col.chunks_exact_mut(k).take(hw).enumerate() {
        let (r, cc) = (p / cols, p % cols);
        for (plane, d) in x.chunks_exact(hw).zip(dst.chunks_exact_mut(9)) {
            for dr in 0..3 {
                let Some(rr) = (r + dr).checked_sub(1).filter(|&rr| rr < rows) else {
                    continue;
                };
                for dc in 0..3 {
                    if let Some(c2) = (cc + dc).checked_sub(1).filter(|&c2| c2 < cols) {
                        d[dr * 3 + dc] = plane[rr * cols + c2];
                    }
                }
            }
        }
    }
    let mut y = vec![0.0f32; c.cout * hw];
    for (pb, block) in col.chunks_exact(PB * k).enumerate() {
        let (c0, rest) = block.split_at(k);
        let (c1, rest) = rest.split_at(k);
        let (c2, c3) = rest.split_at(k);
        for (ob, (wb, bias)) in
            c.w.chunks_exact(k * OB)
                .zip(c.b.chunks_exact(OB))
                .enumerate()
        {
            let (bias, _) = bias.as_chunks::<4>();
            let (b0, b1) = (F4::load(&bias[0]), F4::load(&bias[1]));
            let mut acc = [[b0, b1]; PB];
            let (wb, _) = wb.as_chunks::<4>();
            let (wb, _) = wb.as_chunks::<2>();
            for ((((w, &x0), &x1), &x2), &x3) in wb.iter().zip(c0).zip(c1).zip(c2).zip(c3) {
                let (w0, w1) = (F4::load(&w[0]), F4::load(&w[1]));
                for (a, xj) in acc.iter_mut().zip([x0, x1, x2, x3]) {
                    let xj = F4::splat(xj);
                    a[0] = a[0].add_mul(w0, xj);
                    a[1] = a[1].add_mul(w1, xj);
                }
            }
            for (j, a) in acc.iter().enumerate() {
                let p = pb * PB + j;
                if p >= hw {
                    break;
                }
                for (l, v) in a.iter().flat_map(|v| v.to_array()).enumerate() {
                    y[(ob * OB + l) * hw + p] = v.max(0.0);
                }
            }
        }
    }
    y
}
