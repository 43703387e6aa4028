//! The tanh-Gaussian actor: `u ~ N(mu(s), sigma(s)^2)`, `a = mid + half * tanh(u)`.
//!
//! The deterministic action is `mid + half * tanh(mu(s))`, the same formula as
//! `emo_core::Model::act` (`low + (tanh(mu) + 1) / 2 * (high - low)`), so the exported policy
//! acts as the trained one does (tested in `tests/sac.rs`).

use candle_core::{Device, Tensor, Var};
use emo_core::rng::standard_normal;
use emo_core::SplitMix64;

use crate::nn::{softplus, Activation, Dense, Init, Mlp};

/// `ln(2 pi) / 2`.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// The policy network and its action box.
#[derive(Debug, Clone)]
pub struct Actor {
    /// Hidden layers, ReLU after each.
    pub trunk: Mlp,
    /// `mu(s)`.
    pub mean_head: Dense,
    /// `log sigma(s)`, clamped to `[log_std_min, log_std_max]`.
    pub log_std_head: Dense,
    /// Lower action bound per dimension.
    pub low: Vec<f32>,
    /// Upper action bound per dimension.
    pub high: Vec<f32>,
    mid: Tensor,
    half: Tensor,
    log_std_min: f64,
    log_std_max: f64,
}

/// A batch of sampled actions.
#[derive(Debug)]
pub struct Sampled {
    /// Actions in the environment's units, `[B, A]`.
    pub action: Tensor,
    /// `log pi(a | s)`, `[B]`.
    pub log_prob: Tensor,
}

impl Actor {
    /// A fresh actor for the box `[low, high]`.
    pub fn new(
        obs_dim: usize,
        low: &[f32],
        high: &[f32],
        hidden: &[usize],
        log_std_bounds: (f32, f32),
        rng: &mut SplitMix64,
        dev: &Device,
    ) -> candle_core::Result<Actor> {
        let act_dim = low.len();
        let trunk = Mlp::new(obs_dim, hidden, Activation::Relu, Init::TorchUniform, rng, dev)?;
        let width = trunk.out_dim(obs_dim);
        let mean_head = Dense::new(width, act_dim, Init::TorchUniform, rng, dev)?;
        let log_std_head = Dense::new(width, act_dim, Init::TorchUniform, rng, dev)?;
        let mid: Vec<f32> = low.iter().zip(high).map(|(l, h)| 0.5 * (l + h)).collect();
        let half: Vec<f32> = low.iter().zip(high).map(|(l, h)| 0.5 * (h - l)).collect();
        Ok(Actor {
            trunk,
            mean_head,
            log_std_head,
            low: low.to_vec(),
            high: high.to_vec(),
            mid: Tensor::from_vec(mid, (1, act_dim), dev)?,
            half: Tensor::from_vec(half, (1, act_dim), dev)?,
            log_std_min: f64::from(log_std_bounds.0),
            log_std_max: f64::from(log_std_bounds.1),
        })
    }

    /// The clamp of `log sigma(s)`: `(min, max)`.
    pub fn log_std_bounds(&self) -> (f64, f64) {
        (self.log_std_min, self.log_std_max)
    }

    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        self.low.len()
    }

    fn hidden(&self, obs: &Tensor) -> candle_core::Result<Tensor> {
        self.trunk.forward(obs)
    }

    /// `mid + half * tanh(mu(s))` for `obs`, `[B, D]`.
    pub fn deterministic(&self, obs: &Tensor) -> candle_core::Result<Tensor> {
        let mu = self.mean_head.forward(&self.hidden(obs)?)?;
        self.mid.broadcast_add(&mu.tanh()?.broadcast_mul(&self.half)?)
    }

    /// Reparameterised samples with their log-probabilities; `eps` is standard normal noise of
    /// shape `[B, A]`.
    pub fn sample(&self, obs: &Tensor, eps: &Tensor) -> candle_core::Result<Sampled> {
        let h = self.hidden(obs)?;
        let mu = self.mean_head.forward(&h)?;
        let log_std = self.log_std_head.forward(&h)?.clamp(self.log_std_min, self.log_std_max)?;
        let u = (mu + (log_std.exp()? * eps)?)?;
        // log N(u; mu, sigma) = -eps^2 / 2 - log sigma - ln(2 pi) / 2, per dimension.
        let gaussian = ((eps.sqr()? * -0.5)? - &log_std)?.affine(1.0, -HALF_LN_2PI)?;
        // log |d tanh(u) / du| = log(1 - tanh(u)^2) = 2 (ln 2 - u - softplus(-2u)), stable for
        // large |u| where 1 - tanh^2 underflows.
        let log_det =
            ((u.affine(-1.0, std::f64::consts::LN_2)? - softplus(&(&u * -2.0)?)?)? * 2.0)?;
        let log_half = self.half.log()?.sum_all()?;
        let log_prob = (gaussian - log_det)?.sum(1)?.broadcast_sub(&log_half)?;
        let action = self.mid.broadcast_add(&u.tanh()?.broadcast_mul(&self.half)?)?;
        Ok(Sampled { action, log_prob })
    }

    /// Actions for `n` states (`obs` row-major): stochastic draws from `rng`, or the
    /// deterministic action. Runs without building a graph.
    pub fn act(
        &self,
        obs: &[f32],
        n: usize,
        stochastic: bool,
        rng: &mut SplitMix64,
    ) -> candle_core::Result<Vec<f32>> {
        let dev = self.mid.device();
        let x = Tensor::from_slice(obs, (n, obs.len() / n.max(1)), dev)?;
        let a = if stochastic {
            let eps = noise(n, self.act_dim(), rng, dev)?;
            self.sample(&x, &eps)?.action
        } else {
            self.deterministic(&x)?
        };
        a.detach().flatten_all()?.to_vec1::<f32>()
    }

    /// Every trained variable.
    pub fn vars(&self) -> Vec<Var> {
        self.trunk
            .layers
            .iter()
            .chain([&self.mean_head, &self.log_std_head])
            .flat_map(|l| [l.w.clone(), l.b.clone()])
            .collect()
    }

    /// Weights and biases of what the `.emo` file carries: the trunk and the mean head (the
    /// log-std head is only for learning).
    pub fn deployed_parameter_count(&self) -> usize {
        self.trunk.parameter_count() + self.mean_head.parameter_count()
    }
}

/// Standard normal noise `[n, a]` from `rng`.
pub fn noise(
    n: usize,
    a: usize,
    rng: &mut SplitMix64,
    dev: &Device,
) -> candle_core::Result<Tensor> {
    let v: Vec<f32> = (0..n * a).map(|_| standard_normal(rng)).collect();
    Tensor::from_vec(v, (n, a), dev)
}
