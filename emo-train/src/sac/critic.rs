//! A Q network `Q(s, a)`: `[s, a]` through ReLU hidden layers to one output.

use candle_core::{Device, Tensor, Var};
use emo_core::SplitMix64;

use crate::model::network::Dense;

/// One critic.
#[derive(Debug, Clone)]
pub struct Critic {
    /// Hidden layers (ReLU after each), then the output layer.
    pub layers: Vec<Dense>,
}

impl Critic {
    /// A freshly initialised critic for `in_dim = obs_dim + act_dim`.
    pub fn new(in_dim: usize, hidden: &[usize], rng: &mut SplitMix64, dev: &Device) -> candle_core::Result<Critic> {
        let mut layers = Vec::new();
        let mut width = in_dim;
        for &h in hidden.iter().chain([&1]) {
            layers.push(Dense::uniform(width, h, rng, dev)?);
            width = h;
        }
        Ok(Critic { layers })
    }

    /// `Q(s, a)` for `x = [s, a]`, `[B, in]`: a `[B]` tensor.
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h)?;
            if i < last {
                h = h.relu()?;
            }
        }
        h.squeeze(1)
    }

    /// Weights and biases, in layer order.
    pub fn vars(&self) -> Vec<Var> {
        self.layers.iter().flat_map(|l| [l.w.clone(), l.b.clone()]).collect()
    }

    /// A copy with its own variables (a target network).
    pub fn deep_copy(&self) -> candle_core::Result<Critic> {
        let layers = self
            .layers
            .iter()
            .map(|l| {
                Ok(Dense {
                    w: Var::from_tensor(&l.w.as_tensor().detach().copy()?)?,
                    b: Var::from_tensor(&l.b.as_tensor().detach().copy()?)?,
                })
            })
            .collect::<candle_core::Result<_>>()?;
        Ok(Critic { layers })
    }
}
