//! Dense layers for forward passes only (rollouts: the dynamics model's [`Predictor`] and the
//! policy's actions), at the precision a run asks for ([`Precision`]).
//!
//! - `f32`: gemm on the f32 weights, the same numbers as the training path's forward pass.
//! - `bf16`: weights and inputs rounded to bf16, products summed in f32. On a CPU with AMX the
//!   tiles form them ([`super::amx`]); elsewhere gemm does, on the rounded values, so a run
//!   means the same thing on every machine (the two differ only in the order of f32 sums).
//!
//! [`Predictor`]: crate::model::predictor::Predictor

use super::amx::{self, PackedA, PackedB};
use super::{affine, Layer};
use crate::config::Precision;

/// How a layer's weights are held.
#[derive(Debug, Clone)]
enum Weights {
    /// f32 (`[fan_in, fan_out]`), multiplied by gemm: `Precision::F32`.
    F32(Vec<f32>),
    /// `Precision::Bf16` where the tiles are not usable: the weights rounded to bf16 (still
    /// `[fan_in, fan_out]` f32), the inputs rounded at each pass, multiplied by gemm.
    RoundedBf16(Vec<f32>),
    /// `Precision::Bf16` on the tiles.
    Tiles(PackedB),
}

/// A dense layer's weights and bias, copied once, for `y = x W + b`.
#[derive(Debug, Clone)]
pub(crate) struct FrozenLayer {
    weights: Weights,
    bias: Vec<f32>,
    fan_in: usize,
    fan_out: usize,
}

/// Buffers of one thread's forward passes, grown once and reused.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    packed: PackedA,
    product: Vec<f32>,
    rounded: Vec<f32>,
}

impl FrozenLayer {
    /// The layer of `w` (`[fan_in, fan_out]`, row-major) and `b` at `precision`.
    pub fn new(w: &[f32], b: &[f32], fan_in: usize, fan_out: usize, p: Precision) -> FrozenLayer {
        let weights = match p {
            Precision::F32 => Weights::F32(w.to_vec()),
            Precision::Bf16 => match PackedB::of(fan_in, fan_out, |i, j| w[i * fan_out + j]) {
                Some(tiles) => Weights::Tiles(tiles),
                None => Weights::RoundedBf16(w.iter().map(|&v| amx::round_bf16(v)).collect()),
            },
        };
        FrozenLayer { weights, bias: b.to_vec(), fan_in, fan_out }
    }

    /// Outputs a row.
    pub fn fan_out(&self) -> usize {
        self.fan_out
    }

    /// `y = x W + b` for the `rows` rows of `x`; `y` is resized to `rows x fan_out`.
    pub fn forward(&self, y: &mut Vec<f32>, x: &[f32], rows: usize, s: &mut Scratch) {
        y.resize(rows * self.fan_out, 0.0);
        let layer = Layer { w: 0, b: 0, fan_in: self.fan_in, fan_out: self.fan_out };
        match &self.weights {
            Weights::RoundedBf16(w) => {
                s.rounded.clear();
                s.rounded.extend(x[..rows * self.fan_in].iter().map(|&v| amx::round_bf16(v)));
                affine(y, &s.rounded, w, &self.bias, layer);
            }
            Weights::F32(w) => affine(y, &x[..rows * self.fan_in], w, &self.bias, layer),
            Weights::Tiles(tiles) => {
                s.packed.set(x, rows, self.fan_in);
                amx::matmul(&s.packed, tiles, &mut s.product);
                let stride = tiles.padded_n();
                for (dst, src) in
                    y.chunks_exact_mut(self.fan_out).zip(s.product.chunks_exact(stride))
                {
                    for ((d, c), b) in dst.iter_mut().zip(src).zip(&self.bias) {
                        *d = c + b;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn operands(rows: usize, k: usize, n: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let x = (0..rows * k).map(|i| ((i * 7919) % 1000) as f32 / 300.0 - 1.6).collect();
        let w = (0..k * n).map(|i| ((i * 104_729) % 1000) as f32 / 4000.0 - 0.12).collect();
        let b = (0..n).map(|j| j as f32 * 0.01 - 0.1).collect();
        (x, w, b)
    }

    /// f32 is the training path's `affine`; bf16 is within bf16 rounding of it, and on a CPU
    /// with AMX the tiles give the gemm fallback's numbers to f32 summation order.
    #[test]
    fn each_precision_is_what_it_says() {
        let (rows, k, n) = (77, 200, 36);
        let (x, w, b) = operands(rows, k, n);
        let mut want = vec![0.0; rows * n];
        affine(&mut want, &x, &w, &b, Layer { w: 0, b: 0, fan_in: k, fan_out: n });
        let mut s = Scratch::default();
        let run = |layer: &FrozenLayer, s: &mut Scratch| {
            let mut y = Vec::new();
            layer.forward(&mut y, &x, rows, s);
            y
        };
        let f32_out = run(&FrozenLayer::new(&w, &b, k, n, Precision::F32), &mut s);
        assert_eq!(f32_out, want, "f32: the same numbers as the training path");
        let bf16_out = run(&FrozenLayer::new(&w, &b, k, n, Precision::Bf16), &mut s);
        let scale: f32 = x.iter().map(|v| v.abs()).sum::<f32>() / rows as f32 * 0.12;
        for (i, (a, e)) in bf16_out.iter().zip(&want).enumerate() {
            // Each operand within 2^-9 relative: a sum of k products within 2 * 2^-9 of |x||w|.
            assert!((a - e).abs() <= 4e-3 * scale, "[{i}] bf16 {a}, f32 {e} (scale {scale})");
        }
        assert_ne!(bf16_out, f32_out, "bf16 rounds: its numbers are not f32's");
        let emulated = FrozenLayer {
            weights: Weights::RoundedBf16(w.iter().map(|&v| amx::round_bf16(v)).collect()),
            bias: b.clone(),
            fan_in: k,
            fan_out: n,
        };
        let fallback = run(&emulated, &mut s);
        // The fallback against the exact sums of the rounded operands, in f64: it is what every
        // machine without AMX runs, so it is checked on its own, not only against the tiles.
        for i in 0..rows {
            for j in 0..n {
                let (mut exact, mut size) = (f64::from(b[j]), f64::from(b[j].abs()));
                for t in 0..k {
                    let p = f64::from(amx::round_bf16(x[i * k + t]))
                        * f64::from(amx::round_bf16(w[t * n + j]));
                    exact += p;
                    size += p.abs();
                }
                let got = f64::from(fallback[i * n + j]);
                assert!((got - exact).abs() <= 1e-5 * size, "[{i},{j}] fallback {got}, {exact}");
            }
        }
        let bf16 = FrozenLayer::new(&w, &b, k, n, Precision::Bf16);
        if !matches!(bf16.weights, Weights::Tiles(_)) {
            // Then bf16_out is the fallback itself; the tiles are checked where AMX is.
            eprintln!("no AMX here: bf16 runs the fallback (checked above against f64)");
            assert_eq!(bf16_out, fallback);
            return;
        }
        for (i, (a, e)) in bf16_out.iter().zip(&fallback).enumerate() {
            assert!((a - e).abs() <= 1e-5 * scale, "[{i}] tiles {a}, fallback {e}");
        }
    }
}
