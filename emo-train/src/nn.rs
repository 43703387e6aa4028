//! Dense layers and the one MLP builder every network of the trainer is made with: the
//! dynamics network's swish trunk (section 3.2), the actor's and the critics' ReLU stacks (SAC).
//!
//! Weights are kept `[fan_in][fan_out]`, the `.emo` layout, so export is a copy. The two
//! initialisations are the ones the reference implementations use, drawn from the run's own
//! seeded stream so that a seed gives the same bytes on every machine.

use candle_core::{DType, Device, Tensor, Var};
use emo_core::rng::{standard_normal, uniform_open0};
use emo_core::SplitMix64;

/// How a layer's weights start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Init {
    /// Normal with std `1 / (2 sqrt(fan_in))` cut at 2 std (TensorFlow's `truncated_normal`, as
    /// MOPO's dynamics code initialises its ensemble), zero biases: the dynamics network.
    TruncatedNormal,
    /// PyTorch's default `nn.Linear` initialisation, `U(-k, k)` with `k = 1 / sqrt(fan_in)` for
    /// weights and biases: what the SAC networks of the MOPO family start from.
    TorchUniform,
}

/// The nonlinearity after each hidden layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// `x * sigmoid(x)`: the dynamics network (the `.emo` file's `Swish`).
    Swish,
    /// `max(x, 0)`: the actor and the critics.
    Relu,
}

impl Activation {
    fn apply(self, x: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            Activation::Swish => x.silu(),
            Activation::Relu => x.relu(),
        }
    }
}

/// A dense layer `y = x W + b`.
#[derive(Debug, Clone)]
pub struct Dense {
    /// `[fan_in, fan_out]`.
    pub w: Var,
    /// `[fan_out]`.
    pub b: Var,
}

impl Dense {
    /// A fresh layer, its weights drawn from `rng` as `init` says.
    pub fn new(
        fan_in: usize,
        fan_out: usize,
        init: Init,
        rng: &mut SplitMix64,
        dev: &Device,
    ) -> candle_core::Result<Dense> {
        match init {
            Init::TruncatedNormal => {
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
            Init::TorchUniform => {
                let k = 1.0 / (fan_in as f32).sqrt();
                let mut draw = |n: usize| -> Vec<f32> {
                    (0..n).map(|_| k * (2.0 * uniform_open0(rng) - 1.0)).collect()
                };
                let (w, b) = (draw(fan_in * fan_out), draw(fan_out));
                Ok(Dense {
                    w: Var::from_tensor(&Tensor::from_vec(w, (fan_in, fan_out), dev)?)?,
                    b: Var::from_tensor(&Tensor::from_vec(b, fan_out, dev)?)?,
                })
            }
        }
    }

    /// A layer holding `w` (`[fan_in, fan_out]`) and `b`, e.g. read from a `.emo` file.
    pub fn from_values(
        w: &[f32],
        b: &[f32],
        fan_in: usize,
        fan_out: usize,
        dev: &Device,
    ) -> candle_core::Result<Dense> {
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

    /// Weights and biases.
    pub fn parameter_count(&self) -> usize {
        self.w.elem_count() + self.b.elem_count()
    }

    /// A copy with its own variables (a target network).
    pub fn deep_copy(&self) -> candle_core::Result<Dense> {
        Ok(Dense {
            w: Var::from_tensor(&self.w.as_tensor().detach().copy()?)?,
            b: Var::from_tensor(&self.b.as_tensor().detach().copy()?)?,
        })
    }
}

/// Hidden layers with a nonlinearity after each: the trunk of every network here.
#[derive(Debug, Clone)]
pub struct Mlp {
    /// The layers, input side first.
    pub layers: Vec<Dense>,
    /// After each layer.
    pub activation: Activation,
}

impl Mlp {
    /// Layers `in_dim -> widths[0] -> ... -> widths[n-1]`, drawn in that order from `rng`.
    pub fn new(
        in_dim: usize,
        widths: &[usize],
        activation: Activation,
        init: Init,
        rng: &mut SplitMix64,
        dev: &Device,
    ) -> candle_core::Result<Mlp> {
        let mut layers = Vec::with_capacity(widths.len());
        let mut width = in_dim;
        for &h in widths {
            layers.push(Dense::new(width, h, init, rng, dev)?);
            width = h;
        }
        Ok(Mlp { layers, activation })
    }

    /// Layers given as they are (e.g. read from a `.emo` file).
    pub fn from_layers(layers: Vec<Dense>, activation: Activation) -> Mlp {
        Mlp { layers, activation }
    }

    /// The width of the last layer (the input width when there are no layers).
    pub fn out_dim(&self, in_dim: usize) -> usize {
        self.layers.last().map_or(in_dim, |l| l.dims().1)
    }

    /// `act(... act(x W_1 + b_1) ...)`.
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let mut h = x.clone();
        for layer in &self.layers {
            h = self.activation.apply(&layer.forward(&h)?)?;
        }
        Ok(h)
    }

    /// Weights and biases, layer by layer (`w`, then `b`).
    pub fn vars(&self) -> Vec<Var> {
        self.layers.iter().flat_map(|l| [l.w.clone(), l.b.clone()]).collect()
    }

    /// Weights and biases.
    pub fn parameter_count(&self) -> usize {
        self.layers.iter().map(Dense::parameter_count).sum()
    }

    /// A copy with its own variables.
    pub fn deep_copy(&self) -> candle_core::Result<Mlp> {
        Ok(Mlp {
            layers: self.layers.iter().map(Dense::deep_copy).collect::<candle_core::Result<_>>()?,
            activation: self.activation,
        })
    }
}

/// `ln(1 + e^x) = max(x, 0) + ln(1 + e^-|x|)`, stable for large `|x|`.
pub fn softplus(x: &Tensor) -> candle_core::Result<Tensor> {
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}
