//! The forward passes of the two networks, in stack buffers.
//!
//! The dynamics network (section 3.2): z-score `[s, a]`, the trunk with its activation after
//! every hidden layer, then two linear heads on the last hidden layer: the mean of
//! `[delta s, y]` and the log-variance, soft-clamped into `[log_var_min, log_var_max]`.
//! The policy: optional z-scoring, the trunk, the mean head, `tanh`, scaled into the bounds.

use crate::format::{Activation, Dynamics, Layer, Normalisation, Policy};
use crate::kernel::Kernel;
use crate::limits::MAX_WIDTH;

/// Two ping-pong activation buffers.
struct Buffers {
    a: [f32; MAX_WIDTH],
    b: [f32; MAX_WIDTH],
}

impl Buffers {
    fn new() -> Self {
        Buffers { a: [0.0; MAX_WIDTH], b: [0.0; MAX_WIDTH] }
    }
}

/// Writes `(x - mean) / std` for `x` into `out`.
fn normalise(norm: &Normalisation<'_>, offset: usize, x: &[f32], out: &mut [f32]) {
    for (i, (o, &v)) in out.iter_mut().zip(x).enumerate() {
        // Validation made both arrays long enough; the fallbacks leave `v` unchanged.
        let mean = norm.mean.get(offset + i).unwrap_or(0.0);
        let std = norm.std.get(offset + i).unwrap_or(1.0);
        *o = (v - mean) / std;
    }
}

/// Runs `layers` on the first `width` values of `bufs.a`; returns the last hidden activation.
fn trunk<'b>(
    kernel: Kernel,
    layers: &[Layer<'_>],
    activation: Activation,
    width: usize,
    bufs: &'b mut Buffers,
) -> &'b [f32] {
    let (mut cur, mut next) = (&mut bufs.a, &mut bufs.b);
    let mut width = width;
    for layer in layers {
        let out = layer.fan_out as usize;
        kernel.dense(layer, &cur[..width], &mut next[..out]);
        kernel.activate(activation, &mut next[..out]);
        core::mem::swap(&mut cur, &mut next);
        width = out;
    }
    &cur[..width]
}

/// The soft clamp of MOPO's code: `lv = max - softplus(max - lv); lv = min + softplus(lv - min)`.
/// Smooth, so gradients still flow near the bounds while training; here it is just the function.
pub fn bound_log_var(lv: f32, min: f32, max: f32) -> f32 {
    let lv = max - softplus(max - lv);
    min + softplus(lv - min)
}

/// `ln(1 + e^x)`, without overflow for large `x`.
pub fn softplus(x: f32) -> f32 {
    x.max(0.0) + libm::log1pf(libm::expf(-x.abs()))
}

/// The raw Gaussian: `mean` of `[delta s, y]` and the bounded `log_var`, each `d + 1` long.
/// The caller checked every length.
pub(crate) fn dynamics(
    kernel: Kernel,
    d: &Dynamics<'_>,
    obs: &[f32],
    act: &[f32],
    mean: &mut [f32],
    log_var: &mut [f32],
) {
    let mut bufs = Buffers::new();
    let n_obs = obs.len();
    normalise(&d.input_norm, 0, obs, &mut bufs.a[..n_obs]);
    normalise(&d.input_norm, n_obs, act, &mut bufs.a[n_obs..n_obs + act.len()]);
    let hidden = trunk(kernel, &d.trunk, d.activation, n_obs + act.len(), &mut bufs);
    kernel.dense(&d.mean_head, hidden, mean);
    kernel.dense(&d.log_var_head, hidden, log_var);
    kernel.bound_log_var(log_var, d.log_var_min, d.log_var_max);
}

/// The deterministic action `low + (tanh(mu) + 1) / 2 * (high - low)`. The caller checked
/// every length.
pub(crate) fn policy(kernel: Kernel, p: &Policy<'_>, obs: &[f32], action: &mut [f32]) {
    let mut bufs = Buffers::new();
    let n_obs = obs.len();
    match &p.obs_norm {
        Some(norm) => normalise(norm, 0, obs, &mut bufs.a[..n_obs]),
        None => bufs.a[..n_obs].copy_from_slice(obs),
    }
    let hidden = trunk(kernel, &p.trunk, p.activation, n_obs, &mut bufs);
    kernel.dense(&p.mean_head, hidden, action);
    for (i, a) in action.iter_mut().enumerate() {
        let low = p.action_low.get(i).unwrap_or(-1.0);
        let high = p.action_high.get(i).unwrap_or(1.0);
        *a = low + (libm::tanhf(*a) + 1.0) * 0.5 * (high - low);
    }
}
