//! A Q network `Q(s, a)`: `[s, a]` through ReLU hidden layers to one output.

use candle_core::{Device, Tensor, Var};
use emo_core::SplitMix64;

use crate::nn::{Activation, Dense, Init, Mlp};

/// One critic.
#[derive(Debug, Clone)]
pub struct Critic {
    /// Hidden layers, ReLU after each.
    pub trunk: Mlp,
    /// The output layer, `Q(s, a)`.
    pub head: Dense,
}

impl Critic {
    /// A freshly initialised critic for `in_dim = obs_dim + act_dim`.
    pub fn new(
        in_dim: usize,
        hidden: &[usize],
        rng: &mut SplitMix64,
        dev: &Device,
    ) -> candle_core::Result<Critic> {
        let trunk = Mlp::new(in_dim, hidden, Activation::Relu, Init::TorchUniform, rng, dev)?;
        let head = Dense::new(trunk.out_dim(in_dim), 1, Init::TorchUniform, rng, dev)?;
        Ok(Critic { trunk, head })
    }

    /// `Q(s, a)` for `x = [s, a]`, `[B, in]`: a `[B]` tensor.
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.head.forward(&self.trunk.forward(x)?)?.squeeze(1)
    }

    /// Weights and biases, in layer order.
    pub fn vars(&self) -> Vec<Var> {
        let mut v = self.trunk.vars();
        v.extend([self.head.w.clone(), self.head.b.clone()]);
        v
    }

    /// A copy with its own variables (a target network).
    pub fn deep_copy(&self) -> candle_core::Result<Critic> {
        Ok(Critic { trunk: self.trunk.deep_copy()?, head: self.head.deep_copy()? })
    }
}
