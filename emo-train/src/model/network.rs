//! The Gaussian dynamics network of the spec, in candle.
//!
//! `[s, a]` z-scored with the training rows' statistics, a swish trunk, and two linear heads on
//! the last hidden layer: the mean of `[delta s, y]` and the raw log-variance, soft-clamped into
//! `[log_var_min, log_var_max]` exactly as `emo_core::network::bound_log_var` does. Weights are
//! kept `[fan_in][fan_out]`, the `.emo` layout, so export is a copy.

use candle_core::{DType, Device, Tensor, Var};
use emo_core::rng::{standard_normal, uniform_open0};
use emo_core::SplitMix64;

use super::data::TrainingData;
use crate::config::NetworkConfig;

/// A dense layer `y = x W + b`.
#[derive(Debug, Clone)]
pub struct Dense {
    /// `[fan_in, fan_out]`.
    pub w: Var,
    /// `[fan_out]`.
    pub b: Var,
}

impl Dense {
    /// Truncated-normal weights with std `1 / (2 sqrt(fan_in))` (cut at 2 std, as TF's
    /// `truncated_normal` in MOPO's code), zero biases.
    fn new(fan_in: usize, fan_out: usize, rng: &mut SplitMix64, dev: &Device) -> candle_core::Result<Dense> {
        let std = 1.0 / (2.0 * (fan_in as f32).sqrt());
        let w: Vec<f32> = (0..fan_in * fan_out)
            .map(|_| loop {
                let z = standard_normal(rng);
                if z.abs() <= 2.0 {
                    break z * std;
                }
            })
            .collect();
        Ok(Dense {
            w: Var::from_tensor(&Tensor::from_vec(w, (fan_in, fan_out), dev)?)?,
            b: Var::zeros(fan_out, DType::F32, dev)?,
        })
    }

    /// PyTorch's default `nn.Linear` initialisation, `U(-k, k)` with `k = 1 / sqrt(fan_in)` for
    /// weights and biases: what the SAC networks of the MOPO family start from.
    pub fn uniform(fan_in: usize, fan_out: usize, rng: &mut SplitMix64, dev: &Device) -> candle_core::Result<Dense> {
        let k = 1.0 / (fan_in as f32).sqrt();
        let mut draw = |n: usize| -> Vec<f32> { (0..n).map(|_| k * (2.0 * uniform_open0(rng) - 1.0)).collect() };
        let (w, b) = (draw(fan_in * fan_out), draw(fan_out));
        Ok(Dense {
            w: Var::from_tensor(&Tensor::from_vec(w, (fan_in, fan_out), dev)?)?,
            b: Var::from_tensor(&Tensor::from_vec(b, fan_out, dev)?)?,
        })
    }

    /// A layer holding `w` (`[fan_in, fan_out]`) and `b`, e.g. read from a `.emo` file.
    pub fn from_values(w: &[f32], b: &[f32], fan_in: usize, fan_out: usize, dev: &Device) -> candle_core::Result<Dense> {
        Ok(Dense {
            w: Var::from_tensor(&Tensor::from_slice(w, (fan_in, fan_out), dev)?)?,
            b: Var::from_tensor(&Tensor::from_slice(b, fan_out, dev)?)?,
        })
    }

    /// `x W + b`.
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        x.matmul(self.w.as_tensor())?.broadcast_add(self.b.as_tensor())
    }

    /// `(fan_in, fan_out)`.
    pub fn dims(&self) -> (usize, usize) {
        let d = self.w.as_tensor().dims();
        (d[0], d[1])
    }
}

/// The network and its fixed statistics.
#[derive(Debug, Clone)]
pub struct GaussianNet {
    /// Hidden layers, swish after each.
    pub trunk: Vec<Dense>,
    /// Mean of `[delta s, y]`.
    pub mean_head: Dense,
    /// Raw log-variance.
    pub log_var_head: Dense,
    /// Lower soft bound, `[1, d + 1]`; trained when the config says so.
    pub log_var_min: Var,
    /// Upper soft bound `ln(Sigma_max)`, `[1, d + 1]`; fixed.
    pub log_var_max: Tensor,
    /// Input mean, `[1, in]`.
    pub input_mean: Tensor,
    /// Input std, `[1, in]`.
    pub input_std: Tensor,
    /// Whether `log_var_min` is trained.
    pub learn_log_var_min: bool,
}

/// `ln(1 + e^x) = max(x, 0) + ln(1 + e^-|x|)`, stable for large `|x|`.
pub fn softplus(x: &Tensor) -> candle_core::Result<Tensor> {
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

impl GaussianNet {
    /// A freshly initialised network for `data`.
    pub fn new(cfg: &NetworkConfig, data: &TrainingData, rng: &mut SplitMix64, dev: &Device) -> candle_core::Result<Self> {
        let (n_in, n_out) = (data.in_dim(), data.out_dim());
        let mut trunk = Vec::new();
        let mut width = n_in;
        for &h in &cfg.hidden {
            trunk.push(Dense::new(width, h, rng, dev)?);
            width = h;
        }
        Ok(GaussianNet {
            trunk,
            mean_head: Dense::new(width, n_out, rng, dev)?,
            log_var_head: Dense::new(width, n_out, rng, dev)?,
            log_var_min: Var::from_tensor(&Tensor::full(cfg.log_var_min, (1, n_out), dev)?)?,
            log_var_max: Tensor::full(cfg.log_var_max, (1, n_out), dev)?,
            input_mean: Tensor::from_slice(&data.input_mean, (1, n_in), dev)?,
            input_std: Tensor::from_slice(&data.input_std, (1, n_in), dev)?,
            learn_log_var_min: cfg.learn_log_var_min,
        })
    }

    /// The network of a `.emo` file's dynamics (for batched rollouts in candle, and for
    /// algorithm 4, which goes on training a warm-up model). `learn_log_var_min` is off: a
    /// loaded model's bounds stay as the file has them unless a caller turns it on.
    pub fn from_file(d: &emo_core::format::Dynamics<'_>, dev: &Device) -> candle_core::Result<Self> {
        if d.activation != emo_core::format::Activation::Swish {
            return Err(candle_core::Error::Msg(format!("dynamics activation {:?}: the trainer's network is swish", d.activation)));
        }
        let v = |x: &emo_core::format::F32s<'_>| x.iter().collect::<Vec<f32>>();
        let layer = |l: &emo_core::format::Layer<'_>| Dense::from_values(&v(&l.weight), &v(&l.bias), l.fan_in as usize, l.fan_out as usize, dev);
        let n_in = d.input_norm.mean.len();
        let n_out = d.log_var_max.len();
        Ok(GaussianNet {
            trunk: d.trunk.iter().map(layer).collect::<candle_core::Result<_>>()?,
            mean_head: layer(&d.mean_head)?,
            log_var_head: layer(&d.log_var_head)?,
            log_var_min: Var::from_tensor(&Tensor::from_vec(v(&d.log_var_min), (1, n_out), dev)?)?,
            log_var_max: Tensor::from_vec(v(&d.log_var_max), (1, n_out), dev)?,
            input_mean: Tensor::from_vec(v(&d.input_norm.mean), (1, n_in), dev)?,
            input_std: Tensor::from_vec(v(&d.input_norm.std), (1, n_in), dev)?,
            learn_log_var_min: false,
        })
    }

    /// The last hidden activation for raw inputs `x`, `[B, in]`.
    pub fn hidden(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let mut h = x.broadcast_sub(&self.input_mean)?.broadcast_div(&self.input_std)?;
        for layer in &self.trunk {
            h = layer.forward(&h)?.silu()?;
        }
        Ok(h)
    }

    /// Mean and bounded log-variance from a hidden activation.
    pub fn heads(&self, h: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let mean = self.mean_head.forward(h)?;
        Ok((mean, self.log_var(h)?))
    }

    /// The bounded log-variance from a hidden activation.
    pub fn log_var(&self, h: &Tensor) -> candle_core::Result<Tensor> {
        let raw = self.log_var_head.forward(h)?;
        let lv = self.log_var_max.broadcast_sub(&softplus(&self.log_var_max.broadcast_sub(&raw)?)?)?;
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
        for l in self.trunk.iter().chain([&self.mean_head, &self.log_var_head]) {
            v.push(l.w.clone());
            v.push(l.b.clone());
        }
        if self.learn_log_var_min {
            v.push(self.log_var_min.clone());
        }
        v
    }

    /// The variables that `Sigma` depends on through the log-variance head only.
    pub fn log_var_head_vars(&self) -> Vec<Var> {
        let mut v = vec![self.log_var_head.w.clone(), self.log_var_head.b.clone()];
        if self.learn_log_var_min {
            v.push(self.log_var_min.clone());
        }
        v
    }

    /// Weights and biases (the bounds excluded).
    pub fn parameter_count(&self) -> usize {
        self.trunk.iter().chain([&self.mean_head, &self.log_var_head]).map(|l| l.w.elem_count() + l.b.elem_count()).sum()
    }

    /// A copy of every variable's value, to restore the best epoch later.
    pub fn snapshot(&self) -> candle_core::Result<Vec<Tensor>> {
        self.all_vars().iter().map(|v| Ok(v.as_tensor().detach().copy()?.detach())).collect()
    }

    /// Sets every variable to a [`GaussianNet::snapshot`].
    pub fn restore(&self, snapshot: &[Tensor]) -> candle_core::Result<()> {
        for (v, t) in self.all_vars().iter().zip(snapshot) {
            v.set(t)?;
        }
        Ok(())
    }

    fn all_vars(&self) -> Vec<Var> {
        let mut v = Vec::new();
        for l in self.trunk.iter().chain([&self.mean_head, &self.log_var_head]) {
            v.push(l.w.clone());
            v.push(l.b.clone());
        }
        v.push(self.log_var_min.clone());
        v
    }
}
