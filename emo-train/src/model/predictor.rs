//! The dynamics network's forward pass for batches without gradients: the policy stage's
//! rollouts. The network's current values are copied once ([`Predictor::of`]) at a
//! [`Precision`], then each batch goes through [`FrozenLayer`]s in chunks of rows whose
//! activations stay in the L2 cache, on one thread or two.
//!
//! At f32 the answers are [`GaussianNet::forward`]'s to float rounding (tested). Two threads
//! take whole chunks each, the same chunks one thread takes, so the answers are the same bits.

use super::network::GaussianNet;
use crate::config::Precision;
use crate::kernels::frozen::{FrozenLayer, Scratch};
use crate::kernels::values;
use crate::kernels::{both, elementwise, standardise};

/// Rows a forward pass takes at once: its activations (200 floats a row a layer) stay within
/// the L2 cache.
const CHUNK_ROWS: usize = 1024;

/// The network, frozen for forward passes.
#[derive(Debug, Clone)]
pub struct Predictor {
    trunk: Vec<FrozenLayer>,
    mean_head: FrozenLayer,
    log_var_head: FrozenLayer,
    min: Vec<f32>,
    max: Vec<f32>,
    input_mean: Vec<f32>,
    input_std: Vec<f32>,
}

impl Predictor {
    /// `net` as it is now, its matmuls at `precision`.
    pub fn of(net: &GaussianNet, precision: Precision) -> candle_core::Result<Predictor> {
        let layer = |l: &crate::nn::Dense| -> candle_core::Result<FrozenLayer> {
            let (fan_in, fan_out) = l.dims();
            let (w, b) = (values(l.w.as_tensor())?, values(l.b.as_tensor())?);
            Ok(FrozenLayer::new(&w, &b, fan_in, fan_out, precision))
        };
        Ok(Predictor {
            trunk: net.trunk.layers.iter().map(layer).collect::<candle_core::Result<_>>()?,
            mean_head: layer(&net.mean_head)?,
            log_var_head: layer(&net.log_var_head)?,
            min: values(net.log_var_min.as_tensor())?,
            max: values(net.log_var_max.as_tensor())?,
            input_mean: values(&net.input_mean)?,
            input_std: values(&net.input_std)?,
        })
    }

    /// The mean and the bounded log-variance of each row of `x` (raw inputs, row-major), on
    /// `threads` threads (1 or more; above 2 counts as 2).
    pub fn predict(&self, x: &[f32], threads: usize) -> (Vec<f32>, Vec<f32>) {
        let n_in = self.input_mean.len().max(1);
        let chunks = (x.len() / n_in).div_ceil(CHUNK_ROWS);
        if threads < 2 || chunks < 2 {
            return self.predict_chunks(x);
        }
        // The first half of the chunks here, the rest on the other thread.
        let (left, right) = x.split_at((chunks / 2) * CHUNK_ROWS * n_in);
        let ((mut mean, mut log_var), (m2, lv2)) =
            both(true, || self.predict_chunks(left), || self.predict_chunks(right));
        mean.extend_from_slice(&m2);
        log_var.extend_from_slice(&lv2);
        (mean, log_var)
    }

    /// [`Self::predict`] on this thread, chunk after chunk.
    fn predict_chunks(&self, x: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let n_in = self.input_mean.len().max(1);
        let o = self.mean_head.fan_out();
        let rows_total = x.len() / n_in;
        let (mut mean, mut log_var) = (vec![0.0; rows_total * o], vec![0.0; rows_total * o]);
        let (mut h, mut next) = (Vec::new(), Vec::new());
        let (mut head, mut s) = (Vec::new(), Scratch::default());
        for (c, chunk) in x.chunks(CHUNK_ROWS * n_in).enumerate() {
            let rows = chunk.len() / n_in;
            standardise(&mut h, chunk, &self.input_mean, &self.input_std);
            for layer in &self.trunk {
                layer.forward(&mut next, &h, rows, &mut s);
                elementwise::swish_only(&mut next);
                std::mem::swap(&mut h, &mut next);
            }
            let at = c * CHUNK_ROWS * o..c * CHUNK_ROWS * o + rows * o;
            for (out, layer) in [(&mut mean, &self.mean_head), (&mut log_var, &self.log_var_head)] {
                layer.forward(&mut head, &h, rows, &mut s);
                out[at.clone()].copy_from_slice(&head);
            }
            elementwise::bound_log_var(&mut log_var[at], &self.min, &self.max);
        }
        (mean, log_var)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::fused::tests::{config, data};
    use crate::model::train::stream;
    use candle_core::{Device, Tensor};

    /// The fused tests' network (narrow bounds, so both clamps bend far out of the data) and
    /// rows of its data, then up to 30x as far out, over several chunks (2,400 rows).
    fn net() -> (GaussianNet, Vec<f32>) {
        let (cfg, data) = (config(), data(30));
        let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &Device::Cpu).unwrap();
        let (x, _) = data.gather(&(0..30).collect::<Vec<_>>());
        let mut rows = Vec::new();
        for k in 0..80 {
            rows.extend(x.iter().map(|v| v * (1.0 + (k % 4) as f32 * 10.0)));
        }
        (net, rows)
    }

    fn worst(ours: &[f32], theirs: &[f32]) -> f32 {
        assert_eq!(ours.len(), theirs.len());
        let scale = theirs.iter().fold(0.0f32, |m, x| m.max(x.abs())).max(1e-6);
        ours.iter().zip(theirs).map(|(a, b)| (a - b).abs() / scale).fold(0.0, f32::max)
    }

    #[test]
    fn the_predictor_answers_as_the_candle_network_in_and_far_out_of_the_data() {
        let (net, rows) = net();
        let n = rows.len() / 7;
        let (m, l) =
            net.forward(&Tensor::from_slice(&rows, (n, 7), &Device::Cpu).unwrap()).unwrap();
        let (m, l) = (values(&m).unwrap(), values(&l).unwrap());
        let p = Predictor::of(&net, Precision::F32).unwrap();
        let (mean, lv) = p.predict(&rows, 1);
        assert!(worst(&mean, &m) <= 2e-5 && worst(&lv, &l) <= 2e-5, "f32");
        // bf16: within bf16 rounding (each operand 2^-9) through three layers.
        let (mean16, lv16) = Predictor::of(&net, Precision::Bf16).unwrap().predict(&rows, 1);
        let (wm, wl) = (worst(&mean16, &m), worst(&lv16, &l));
        assert!(wm <= 2e-2 && wl <= 2e-2, "bf16: worst {wm} (mean), {wl} (log-variance)");
        assert!(wm > 0.0, "bf16 rounds: it differs from f32 somewhere");
    }

    #[test]
    fn two_threads_give_the_same_bits_as_one() {
        let (net, rows) = net();
        for precision in [Precision::F32, Precision::Bf16] {
            let p = Predictor::of(&net, precision).unwrap();
            let one = p.predict(&rows, 1);
            let two = p.predict(&rows, 2);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&one.0), bits(&two.0), "{precision:?} means");
            assert_eq!(bits(&one.1), bits(&two.1), "{precision:?} log-variances");
        }
    }
}
