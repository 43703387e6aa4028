//! The Gaussian dynamics network of the spec, in candle.
//!
//! `[s, a]` z-scored with the training rows' statistics, a swish trunk ([`Mlp`]), and two linear
//! heads on the last hidden layer: the mean of `[delta s, y]` and the raw log-variance,
//! soft-clamped into `[log_var_min, log_var_max]` exactly as `emo_core::network::bound_log_var`
//! does.

use candle_core::{Device, Tensor, Var};
use emo_core::SplitMix64;

use super::data::TrainingData;
use crate::config::NetworkConfig;
pub use crate::nn::softplus;
use crate::nn::{Activation, Dense, Init, Mlp};

/// The network and its fixed statistics.
#[derive(Debug, Clone)]
pub struct GaussianNet {
    /// Hidden layers, swish after each.
    pub trunk: Mlp,
    /// Mean of `[delta s, y]`.
    pub mean_head: Dense,
    /// Raw log-variance.
    pub log_var_head: Dense,
    /// Lower soft bound, `[1, d + 1]`; trained when the config says so.
    pub log_var_min: Var,
    /// Upper soft bound `ln(Sigma_max)`, `[1, d + 1]`; fixed unless the config says to learn
    /// it (the MOPO baseline's members).
    pub log_var_max: Var,
    /// Input mean, `[1, in]`.
    pub input_mean: Tensor,
    /// Input std, `[1, in]`.
    pub input_std: Tensor,
    /// Whether `log_var_min` is trained.
    pub learn_log_var_min: bool,
    /// Whether `log_var_max` is trained.
    pub learn_log_var_max: bool,
}

impl GaussianNet {
    /// A freshly initialised network for `data`.
    pub fn new(
        cfg: &NetworkConfig,
        data: &TrainingData,
        rng: &mut SplitMix64,
        dev: &Device,
    ) -> candle_core::Result<Self> {
        let (n_in, n_out) = (data.in_dim(), data.out_dim());
        let trunk =
            Mlp::new(n_in, &cfg.hidden, Activation::Swish, Init::TruncatedNormal, rng, dev)?;
        let width = trunk.out_dim(n_in);
        Ok(GaussianNet {
            trunk,
            mean_head: Dense::new(width, n_out, Init::TruncatedNormal, rng, dev)?,
            log_var_head: Dense::new(width, n_out, Init::TruncatedNormal, rng, dev)?,
            log_var_min: Var::from_tensor(&Tensor::full(cfg.log_var_min, (1, n_out), dev)?)?,
            log_var_max: Var::from_tensor(&Tensor::full(cfg.log_var_max, (1, n_out), dev)?)?,
            input_mean: Tensor::from_slice(&data.input_mean, (1, n_in), dev)?,
            input_std: Tensor::from_slice(&data.input_std, (1, n_in), dev)?,
            learn_log_var_min: cfg.learn_log_var_min,
            learn_log_var_max: cfg.learn_log_var_max,
        })
    }

    /// The network of a `.emo` file's dynamics (for batched rollouts in candle, and for
    /// algorithm 4, which goes on training a warm-up model). `learn_log_var_min` is off: a
    /// loaded model's bounds stay as the file has them unless a caller turns it on.
    pub fn from_file(
        d: &emo_core::format::Dynamics<'_>,
        dev: &Device,
    ) -> candle_core::Result<Self> {
        if d.activation != emo_core::format::Activation::Swish {
            return Err(candle_core::Error::Msg(format!(
                "dynamics activation {:?}: the trainer's network is swish",
                d.activation
            )));
        }
        let v = |x: &emo_core::format::F32s<'_>| x.iter().collect::<Vec<f32>>();
        let layer = |l: &emo_core::format::Layer<'_>| {
            Dense::from_values(
                &l.weight.iter().collect::<Vec<f32>>(),
                &v(&l.bias),
                l.fan_in as usize,
                l.fan_out as usize,
                dev,
            )
        };
        let n_in = d.input_norm.mean.len();
        let n_out = d.log_var_max.len();
        Ok(GaussianNet {
            trunk: Mlp::from_layers(
                d.trunk.iter().map(layer).collect::<candle_core::Result<_>>()?,
                Activation::Swish,
            ),
            mean_head: layer(&d.mean_head)?,
            log_var_head: layer(&d.log_var_head)?,
            log_var_min: Var::from_tensor(&Tensor::from_vec(v(&d.log_var_min), (1, n_out), dev)?)?,
            log_var_max: Var::from_tensor(&Tensor::from_vec(v(&d.log_var_max), (1, n_out), dev)?)?,
            input_mean: Tensor::from_vec(v(&d.input_norm.mean), (1, n_in), dev)?,
            input_std: Tensor::from_vec(v(&d.input_norm.std), (1, n_in), dev)?,
            learn_log_var_min: false,
            learn_log_var_max: false,
        })
    }

    /// The last hidden activation for raw inputs `x`, `[B, in]`.
    pub fn hidden(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.trunk.forward(&x.broadcast_sub(&self.input_mean)?.broadcast_div(&self.input_std)?)
    }

    /// Mean and bounded log-variance from a hidden activation.
    pub fn heads(&self, h: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let mean = self.mean_head.forward(h)?;
        Ok((mean, self.log_var(h)?))
    }

    /// The bounded log-variance from a hidden activation.
    pub fn log_var(&self, h: &Tensor) -> candle_core::Result<Tensor> {
        let raw = self.log_var_head.forward(h)?;
        let max = self.log_var_max.as_tensor();
        let lv = max.broadcast_sub(&softplus(&max.broadcast_sub(&raw)?)?)?;
        let min = self.log_var_min.as_tensor();
        min.broadcast_add(&softplus(&lv.broadcast_sub(min)?)?)
    }

    /// Mean and bounded log-variance for raw inputs `x`, `[B, in]`.
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        self.heads(&self.hidden(x)?)
    }

    /// Every trained variable.
    pub fn vars(&self) -> Vec<Var> {
        let mut v = Vec::new();
        for l in self.trunk.layers.iter().chain([&self.mean_head, &self.log_var_head]) {
            v.push(l.w.clone());
            v.push(l.b.clone());
        }
        if self.learn_log_var_min {
            v.push(self.log_var_min.clone());
        }
        if self.learn_log_var_max {
            v.push(self.log_var_max.clone());
        }
        v
    }

    /// The variables that `Sigma` depends on through the log-variance head only.
    pub fn log_var_head_vars(&self) -> Vec<Var> {
        let mut v = vec![self.log_var_head.w.clone(), self.log_var_head.b.clone()];
        if self.learn_log_var_min {
            v.push(self.log_var_min.clone());
        }
        if self.learn_log_var_max {
            v.push(self.log_var_max.clone());
        }
        v
    }

    /// The first output whose learned bounds have crossed (`log_var_max <= log_var_min`), as
    /// `(output, max, min)`: emo-core refuses such a file, so training stops when it happens
    /// instead of hours later at export.
    pub fn crossed_bounds(&self) -> candle_core::Result<Option<(usize, f32, f32)>> {
        if !(self.learn_log_var_min || self.learn_log_var_max) {
            return Ok(None);
        }
        let (max, min) = self.bound_values()?;
        Ok(max
            .iter()
            .zip(&min)
            .enumerate()
            .find(|(_, (a, b))| a <= b)
            .map(|(i, (a, b))| (i, *a, *b)))
    }

    /// The outputs whose learned bound is held against a fixed one
    /// ([`super::fused::BOUND_GAP`]): where the data wants a log-variance past `Sigma_max`.
    pub fn held_bounds(&self) -> candle_core::Result<Vec<usize>> {
        if self.learn_log_var_min == self.learn_log_var_max {
            return Ok(Vec::new());
        }
        let (max, min) = self.bound_values()?;
        // The rule leaves the gap at exactly BOUND_GAP, up to one rounding of `max - gap`.
        let held = |(i, (a, b)): (usize, (&f32, &f32))| {
            (a - b <= super::fused::BOUND_GAP * (1.0 + 1e-5)).then_some(i)
        };
        Ok(max.iter().zip(&min).enumerate().filter_map(held).collect())
    }

    /// The bounds' current values, `(log_var_max, log_var_min)`, one per output.
    pub(crate) fn bound_values(&self) -> candle_core::Result<(Vec<f32>, Vec<f32>)> {
        let values = |v: &Var| v.as_tensor().flatten_all()?.to_vec1::<f32>();
        Ok((values(&self.log_var_max)?, values(&self.log_var_min)?))
    }

    /// Weights and biases (the bounds excluded).
    pub fn parameter_count(&self) -> usize {
        self.trunk
            .layers
            .iter()
            .chain([&self.mean_head, &self.log_var_head])
            .map(|l| l.w.elem_count() + l.b.elem_count())
            .sum()
    }

    /// A copy of every variable's value, to restore the best epoch later.
    pub fn snapshot(&self) -> candle_core::Result<Vec<Tensor>> {
        self.all_vars().iter().map(|v| Ok(v.as_tensor().detach().copy()?.detach())).collect()
    }

    /// Sets every variable to a [`GaussianNet::snapshot`]: one of another length or shape (a
    /// checkpoint cut short, or of another network) is an error, never a partial restore.
    pub fn restore(&self, snapshot: &[Tensor]) -> candle_core::Result<()> {
        let vars = self.all_vars();
        if snapshot.len() != vars.len() {
            return Err(candle_core::Error::Msg(format!(
                "a snapshot of {} tensors for a network of {}",
                snapshot.len(),
                vars.len()
            )));
        }
        if let Some((v, t)) = vars.iter().zip(snapshot).find(|(v, t)| v.dims() != t.dims()) {
            return Err(candle_core::Error::Msg(format!(
                "a snapshot tensor of shape {:?} for a variable of shape {:?}",
                t.dims(),
                v.dims()
            )));
        }
        for (v, t) in vars.iter().zip(snapshot) {
            v.set(t)?;
        }
        Ok(())
    }

    fn all_vars(&self) -> Vec<Var> {
        let mut v = Vec::new();
        for l in self.trunk.layers.iter().chain([&self.mean_head, &self.log_var_head]) {
            v.push(l.w.clone());
            v.push(l.b.clone());
        }
        v.push(self.log_var_min.clone());
        if self.learn_log_var_max {
            v.push(self.log_var_max.clone());
        }
        v
    }
}
