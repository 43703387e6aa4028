//! The dynamics network's gradient step without a graph: forward pass, backward pass and Adam on
//! buffers allocated once (issue 11's "fused" path).
//!
//! The candle path ([`super::warm_up::data_loss`] then [`super::adam::Adam::step`]) builds a
//! graph of ~40 small ops a step, each allocating its output, and runs swish, softplus and exp as
//! scalar maps. Here the same equations are written out by hand:
//!
//! - forward: `z_l = h_{l-1} W_l + b_l`, `h_l = z_l sigma(z_l)` (swish, with `sigma` kept for the
//!   backward pass), the heads, and the two soft clamps of [`GaussianNet::log_var`];
//! - backward: `dz_l = dh_l (sigma_l + h_l (1 - sigma_l))` (swish' written with what the forward
//!   pass kept), the matmuls by `gemm` (the kernels candle itself calls), bias sums;
//! - the losses' gradients: equation 2 (NLL, [`FusedNet::add_nll`]), equation 3 (entropy,
//!   [`FusedNet::add_rollout_terms`], with the mean anchor), weight decay and the bound term ([`FusedNet::add_penalties`]);
//! - Adam exactly as [`super::adam::Adam`] (same constants, bias correction, epsilon).
//!
//! The network's candle variables stay the model of record: a [`FusedNet`] is loaded from them
//! (and the optimiser's moments), takes steps, and is stored back before anything else reads the
//! network (holdout checks, rollouts, snapshots, checkpoints, export). Results agree with the
//! candle path to float rounding (tests below, and `tests/fused_step.rs`), and a seeded run is
//! deterministic (one thread, fixed summation order).

use candle_core::Var;

use super::adam::Adam;
use super::network::GaussianNet;
use crate::kernels::{
    adam_step, affine, both, column_sums, elementwise, input_grad, standardise, values,
    weight_grad, Layer, Param,
};

/// How near (in log-variance) a learned bound may come to a fixed one: a learned lower bound
/// stays at most `ln Sigma_max - BOUND_GAP`, a learned upper bound at least `min + BOUND_GAP`.
///
/// Why: with `Sigma_max` fixed (EMO's appendix A.3) the lower bound learned as MOPO's is pushed
/// up both by its bound term and, on an output whose noise the data puts above `Sigma_max`, by
/// the fit itself; nothing then stops it crossing the fixed cap, which leaves no valid file
/// (halfcheetah-medium of collection seed 2 did this at warm-up epoch 23 on output 16 with
/// `log_var_max = 0`). Held one nat below the cap, that output's log-variance stays within
/// `(max - 1, max + 0.31)`: saturated, as the fixed bound says it must be. Where the bounds
/// never come this close the rule does nothing (the same bits). Two learned bounds are held
/// [`LEARNED_BOUND_GAP`] apart instead.
pub(crate) const BOUND_GAP: f32 = 1.0;

/// How near two learned bounds (MOPO's members) may come: held at least this far apart, about
/// their midpoint, after each Adam step.
///
/// Why: on an output whose change the data hardly varies, the fit pulls the lower bound down to
/// the data's log-variance while the bound term walks the upper one down at Adam's rate (a
/// constant sign, so about one learning rate a step, whatever the term's weight): on
/// hopper-medium of collection seed 2 they met at -13.9 on output 2 in warm-up epoch 42. The
/// Kit's members let them cross, which pins that log-variance within `(min, min + ln 2)`; a
/// crossed pair leaves no valid file here, and a pair held 0.1 apart gives `(min, min + 0.74)`,
/// the same place. Where the bounds never come this close the rule does nothing (the same bits).
pub(crate) const LEARNED_BOUND_GAP: f32 = 0.1;

/// Where a log-variance bound lives: trained (a param) or fixed.
#[derive(Debug, Clone)]
enum Bound {
    Learned(usize),
    Fixed(Vec<f32>),
}

/// The rollout pass of a regularisation step: `alpha L2` (equation 3) on the rollout inputs
/// `x` (raw, row-major), the trunk held fixed for it with `head_only`, and the mean anchor
/// where there is one.
#[derive(Debug, Clone, Copy)]
pub struct RolloutTerms<'a> {
    /// Rollout inputs `[s, a]`.
    pub x: &'a [f32],
    /// alpha.
    pub alpha: f32,
    /// `EntropyGradient::HeadOnly`.
    pub head_only: bool,
    /// The mean anchor, `None` where `regularise.mean_anchor` is 0.
    pub anchor: Option<Anchor<'a>>,
}

/// The mean anchor's weight and targets: the warm-up model's mean and bounded log-variance at
/// each of the rollout inputs (`[rows, d + 1]`, row-major).
#[derive(Debug, Clone, Copy)]
pub struct Anchor<'a> {
    /// `regularise.mean_anchor`.
    pub weight: f32,
    /// `mu0`.
    pub mean: &'a [f32],
    /// `lv0`.
    pub log_var: &'a [f32],
}

/// The losses of a rollout pass, as written (before their weights).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutLosses {
    /// `L2`.
    pub l2: f32,
    /// `L3`, 0 without an anchor.
    pub anchor: f32,
}

/// Per-batch buffers, grown to the largest batch seen and then reused.
#[derive(Debug, Default, Clone)]
struct Workspace {
    rows: usize,
    /// The z-scored input, `[B, in]`.
    x: Vec<f32>,
    /// Per trunk layer: the activation `h_l` and `sigma(z_l)`, `[B, width_l]`.
    h: Vec<Vec<f32>>,
    sig: Vec<Vec<f32>>,
    /// The heads' outputs: mean and raw log-variance, `[B, o]`; then their gradients.
    mean: Vec<f32>,
    raw: Vec<f32>,
    d_mean: Vec<f32>,
    d_raw: Vec<f32>,
    /// Gradients flowing back through the trunk, `[B, widest]`.
    dh: Vec<f32>,
    dh_below: Vec<f32>,
}

/// What does not change within a step: the layers (as indices into the params), where the
/// bounds live, the input statistics.
#[derive(Debug, Clone)]
struct Layout {
    trunk: Vec<Layer>,
    mean_head: Layer,
    log_var_head: Layer,
    min: Bound,
    max: Bound,
    input_mean: Vec<f32>,
    input_std: Vec<f32>,
}

/// One pass's own state: its buffers and the gradient it computes (one vector a param), so two
/// passes can run at once over the same params and be summed in a fixed order.
#[derive(Debug, Default, Clone)]
struct Shard {
    ws: Workspace,
    grads: Vec<Vec<f32>>,
}

/// The dynamics network's trained variables as flat buffers, with Adam's state.
#[derive(Debug, Clone)]
pub struct FusedNet {
    params: Vec<Param>,
    layout: Layout,
    /// The regularisation step's two passes (the NLL's on D, the entropy's on rollouts); the
    /// warm-up uses the first.
    shards: [Shard; 2],
    /// Adam's step count and learning rate.
    t: usize,
    lr: f64,
}

impl FusedNet {
    /// The state of `net` and its optimiser `adam` (built over `net.vars()`), with the weight
    /// decay `wd` of [`super::loss::weight_decay`] (one value a layer, the last for both heads).
    pub fn load(net: &GaussianNet, adam: &Adam, wd: &[f32]) -> candle_core::Result<FusedNet> {
        let mut params = Param::all(&net.vars(), adam)?;
        let layer = |i: usize, l: &crate::nn::Dense| {
            let (fan_in, fan_out) = l.dims();
            Layer { w: 2 * i, b: 2 * i + 1, fan_in, fan_out }
        };
        let trunk: Vec<Layer> =
            net.trunk.layers.iter().enumerate().map(|(i, l)| layer(i, l)).collect();
        let n = trunk.len();
        let (mean_head, log_var_head) = (layer(n, &net.mean_head), layer(n + 1, &net.log_var_head));
        for (i, l) in trunk.iter().chain([&mean_head, &log_var_head]).enumerate() {
            params[l.w].decay = wd.get(i.min(wd.len().saturating_sub(1))).copied().unwrap_or(0.0);
        }
        let mut next = 2 * (n + 2);
        let mut bound = |learned: bool, var: &Var| -> candle_core::Result<Bound> {
            Ok(if learned {
                next += 1;
                Bound::Learned(next - 1)
            } else {
                Bound::Fixed(values(var.as_tensor())?)
            })
        };
        let min = bound(net.learn_log_var_min, &net.log_var_min)?;
        let max = bound(net.learn_log_var_max, &net.log_var_max)?;
        let shard = || Shard {
            ws: Workspace::default(),
            grads: params.iter().map(|p| vec![0.0; p.value.len()]).collect(),
        };
        let shards = [shard(), shard()];
        Ok(FusedNet {
            layout: Layout {
                trunk,
                mean_head,
                log_var_head,
                min,
                max,
                input_mean: values(&net.input_mean)?,
                input_std: values(&net.input_std)?,
            },
            shards,
            params,
            t: adam.t,
            lr: adam.lr,
        })
    }

    /// Writes the values back into `net`'s variables and the moments and step count into
    /// `adam`: after this the candle path sees every step taken here.
    pub fn store(&self, net: &GaussianNet, adam: &mut Adam) -> candle_core::Result<()> {
        Param::store_all(&self.params, &net.vars(), adam, self.t)
    }

    /// Sets every gradient to zero (the start of a step).
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            p.grad.fill(0.0);
        }
    }

    /// Adds the gradient of `factor * L1` (equation 2) on the rows `x`, `y` (raw inputs,
    /// targets `[delta s, y]`) and returns `L1` as written.
    pub fn add_nll(&mut self, x: &[f32], y: &[f32], factor: f32) -> f32 {
        let shard = &mut self.shards[0];
        let l1 = nll(&self.layout, &self.params, shard, x, y, factor);
        add_into(&mut self.params, &[&shard.grads]);
        l1
    }

    /// Sets the gradient to that of `factor * L1` on `(x, y)` (the warm-up's step) and returns
    /// `L1`. The batch is taken in two halves, each pass with its own gradient, summed in one
    /// order: with `parallel` the halves run on two threads, and the result is the same bit for
    /// bit on one thread or two.
    pub fn set_nll_gradient(&mut self, x: &[f32], y: &[f32], factor: f32, parallel: bool) -> f32 {
        let (n_in, o) = (self.layout.input_mean.len(), self.layout.mean_head.fan_out);
        let rows = y.len() / o;
        let half = rows.div_ceil(2);
        let ((x0, x1), (y0, y1)) = (x.split_at(half * n_in), y.split_at(half * o));
        let (layout, params) = (&self.layout, &self.params);
        let [s0, s1] = &mut self.shards;
        let (a, b) = both(
            parallel,
            || nll_part(layout, params, s0, x0, y0, factor, rows),
            || nll_part(layout, params, s1, x1, y1, factor, rows),
        );
        self.zero_grad();
        let [s0, s1] = &self.shards;
        add_into(&mut self.params, &[&s0.grads, &s1.grads]);
        (0.5 * (a + b) / rows.max(1) as f64) as f32
    }

    /// Adds the gradient of the rollout pass `terms` (`alpha L2`, equation 3, and the mean
    /// anchor's `weight L3` where it has one) and returns its losses.
    pub fn add_rollout_terms(&mut self, terms: RolloutTerms<'_>) -> RolloutLosses {
        let shard = &mut self.shards[0];
        let losses = rollout_terms(&self.layout, &self.params, shard, terms);
        add_into(&mut self.params, &[&shard.grads]);
        losses
    }

    /// Sets the gradient to that of `factor * L1` on `(x, y)` plus the rollout pass `terms`
    /// (equation 4, with the mean anchor where `terms` has one), the two passes on two threads
    /// when `parallel`; returns `L1` and the rollout pass's losses. Each pass has its own
    /// gradient and the two are summed in one order, so the result is the same bit for bit on
    /// one thread or two.
    pub fn set_regularise_gradient(
        &mut self,
        (x, y, factor): (&[f32], &[f32], f32),
        terms: RolloutTerms<'_>,
        parallel: bool,
    ) -> (f32, RolloutLosses) {
        let (layout, params) = (&self.layout, &self.params);
        let [s0, s1] = &mut self.shards;
        let (l1, rollout) = both(
            parallel,
            || nll(layout, params, s0, x, y, factor),
            || rollout_terms(layout, params, s1, terms),
        );
        self.zero_grad();
        let [s0, s1] = &self.shards;
        add_into(&mut self.params, &[&s0.grads, &s1.grads]);
        (l1, rollout)
    }

    /// Adds the gradients of weight decay ([`super::loss::weight_decay`]) and of the bound term
    /// `bound_weight (sum max - sum min)` ([`super::loss::bounds`]).
    pub fn add_penalties(&mut self, bound_weight: f32) {
        for (b, sign) in [(&self.layout.max, 1.0f32), (&self.layout.min, -1.0f32)] {
            if let Bound::Learned(i) = b {
                self.params[*i].grad.iter_mut().for_each(|g| *g += sign * bound_weight);
            }
        }
        for p in self.params.iter_mut().filter(|p| p.decay != 0.0) {
            let decay = p.decay;
            p.grad.iter_mut().zip(&p.value).for_each(|(g, w)| *g += decay * w);
        }
    }

    /// One Adam step over every variable with the gradients gathered since [`Self::zero_grad`].
    pub fn adam_step(&mut self) {
        self.t += 1;
        adam_step(&mut self.params, self.t, self.lr);
        self.keep_bounds_apart();
    }

    /// Holds a learned bound [`BOUND_GAP`] away from a fixed one, two learned ones
    /// [`LEARNED_BOUND_GAP`] apart (after each Adam step).
    fn keep_bounds_apart(&mut self) {
        match (&self.layout.min, &self.layout.max) {
            (Bound::Learned(i), Bound::Learned(j)) => {
                // Two distinct params (the layout gives each bound its own), borrowed together
                // without a copy: this runs after every Adam step.
                let (lo, hi) = (i.min(j), i.max(j));
                let (below, above) = self.params.split_at_mut(*hi);
                let (a, b) = (&mut below[*lo].value, &mut above[0].value);
                let (min, max) = if i < j { (a, b) } else { (b, a) };
                for (lo, hi) in min.iter_mut().zip(max.iter_mut()) {
                    if *hi - *lo < LEARNED_BOUND_GAP {
                        let mid = 0.5 * (*lo + *hi);
                        (*lo, *hi) = (mid - 0.5 * LEARNED_BOUND_GAP, mid + 0.5 * LEARNED_BOUND_GAP);
                    }
                }
            }
            (Bound::Learned(i), Bound::Fixed(max)) => {
                for (v, m) in self.params[*i].value.iter_mut().zip(max) {
                    *v = v.min(m - BOUND_GAP);
                }
            }
            (Bound::Fixed(min), Bound::Learned(i)) => {
                for (v, m) in self.params[*i].value.iter_mut().zip(min) {
                    *v = v.max(m + BOUND_GAP);
                }
            }
            _ => {}
        }
    }

    /// The gradients, in the order of [`GaussianNet::vars`] (for tests against candle's).
    #[cfg(test)]
    fn gradients(&self) -> Vec<&[f32]> {
        self.params.iter().map(|p| p.grad.as_slice()).collect()
    }
}

/// `params[i].grad += sum_k shards[k][i]`, the shards in order.
fn add_into(params: &mut [Param], shards: &[&Vec<Vec<f32>>]) {
    for (i, p) in params.iter_mut().enumerate() {
        for g in shards {
            p.grad.iter_mut().zip(&g[i]).for_each(|(a, b)| *a += b);
        }
    }
}

fn bound<'a>(params: &'a [Param], b: &'a Bound) -> &'a [f32] {
    match b {
        Bound::Learned(i) => &params[*i].value,
        Bound::Fixed(v) => v,
    }
}

/// The gradient of `factor * L1` (equation 2) on `(x, y)` into `shard`; returns `L1`.
fn nll(
    layout: &Layout,
    params: &[Param],
    shard: &mut Shard,
    x: &[f32],
    y: &[f32],
    factor: f32,
) -> f32 {
    let rows = y.len() / layout.mean_head.fan_out;
    (0.5 * nll_part(layout, params, shard, x, y, factor, rows) / rows.max(1) as f64) as f32
}

/// The gradient of `factor * L1` of a batch of `batch_rows` rows, of which `(x, y)` is a part,
/// into `shard`; returns the part's sum of `lv + (mu - y)^2 e^-lv`.
fn nll_part(
    layout: &Layout,
    params: &[Param],
    shard: &mut Shard,
    x: &[f32],
    y: &[f32],
    factor: f32,
    batch_rows: usize,
) -> f64 {
    let rows = y.len() / layout.mean_head.fan_out;
    forward(layout, params, &mut shard.ws, x, rows);
    let (g_mean, g_lv) = (factor / batch_rows as f32, 0.5 * factor / batch_rows as f32);
    // Per output: lv + (mu - y)^2 e^-lv, and its derivatives in mu and lv.
    through_heads(layout, params, shard, true, true, |i, mean, lv| {
        let (err, inv_var) = (mean - y[i], (-lv).exp());
        let sq = err * err * inv_var;
        (g_mean * err * inv_var, g_lv * (1.0 - sq), f64::from(lv + sq))
    })
}

/// The gradient of the rollout pass `terms` into `shard`: `alpha L2` (equation 3; the trunk's
/// share only without `head_only`) and, with an anchor, `weight L3`
/// ([`super::loss::mean_anchor`]) through the mean head and the trunk.
fn rollout_terms(
    layout: &Layout,
    params: &[Param],
    shard: &mut Shard,
    terms: RolloutTerms<'_>,
) -> RolloutLosses {
    let RolloutTerms { x, alpha, head_only, anchor } = terms;
    let rows = x.len() / layout.input_mean.len();
    forward(layout, params, &mut shard.ws, x, rows);
    let d_lv = -0.5 * alpha / rows as f32;
    let anchored = std::cell::Cell::new(0.0f64);
    let sum = through_heads(layout, params, shard, anchor.is_some(), !head_only, |i, mean, lv| {
        let d_mean = anchor.map_or(0.0, |a| {
            let (err, inv_var) = (mean - a.mean[i], (-a.log_var[i]).exp());
            anchored.set(anchored.get() + f64::from(0.5 * err * err * inv_var));
            a.weight / rows as f32 * err * inv_var
        });
        (d_mean, d_lv, f64::from(lv))
    });
    let per_row = |total: f64| (total / rows.max(1) as f64) as f32;
    RolloutLosses { l2: per_row(-0.5 * sum), anchor: per_row(anchored.get()) }
}

/// The forward pass of raw inputs `x` (`rows` x `in`), keeping what the backward pass needs.
fn forward(layout: &Layout, params: &[Param], ws: &mut Workspace, x: &[f32], rows: usize) {
    ws.rows = rows;
    standardise(&mut ws.x, x, &layout.input_mean, &layout.input_std);
    ws.h.resize(layout.trunk.len(), Vec::new());
    ws.sig.resize(layout.trunk.len(), Vec::new());
    for (l, layer) in layout.trunk.iter().enumerate() {
        let (below, here) = ws.h.split_at_mut(l);
        let input: &[f32] = if l == 0 { &ws.x } else { &below[l - 1] };
        let h = &mut here[0];
        h.resize(rows * layer.fan_out, 0.0);
        affine(h, input, &params[layer.w].value, &params[layer.b].value, *layer);
        let sig = &mut ws.sig[l];
        sig.resize(rows * layer.fan_out, 0.0);
        elementwise::swish(h, sig);
    }
    let last: &[f32] = ws.h.last().map_or(&ws.x, |h| h);
    let o = layout.mean_head.fan_out;
    for (buf, head) in [(&mut ws.mean, layout.mean_head), (&mut ws.raw, layout.log_var_head)] {
        buf.resize(rows * o, 0.0);
        affine(buf, last, &params[head.w].value, &params[head.b].value, head);
    }
}

/// The gradient of a loss that sums `per(i, mean_i, lv_i) = (dL/dmean_i, dL/dlv_i, term_i)`
/// over the shard's forward pass, back through the two clamps of the log-variance, the heads
/// (the mean head's only `with_mean`) and, with `trunk`, the trunk, into the shard's gradient
/// (set, not added). Returns the sum of the terms.
fn through_heads(
    layout: &Layout,
    params: &[Param],
    shard: &mut Shard,
    with_mean: bool,
    trunk: bool,
    per: impl Fn(usize, f32, f32) -> (f32, f32, f64),
) -> f64 {
    let o = layout.mean_head.fan_out;
    let (min, max) = (bound(params, &layout.min), bound(params, &layout.max));
    let ws = &mut shard.ws;
    let n = ws.rows * o;
    ws.d_mean.resize(n, 0.0);
    ws.d_raw.resize(n, 0.0);
    let (mut d_min, mut d_max, mut sum) = (vec![0.0f32; o], vec![0.0f32; o], 0.0f64);
    for i in 0..n {
        let j = i % o;
        let c = clamp(ws.raw[i], min[j], max[j]);
        let (d_mean, d_lv, term) = per(i, ws.mean[i], c.lv);
        sum += term;
        // Subnormals flushed to 0, as in the trunk's backward pass (kernels::elementwise).
        let flush = |v: f32| if v.abs() < f32::MIN_POSITIVE { 0.0 } else { v };
        ws.d_mean[i] = flush(d_mean);
        ws.d_raw[i] = flush(d_lv * c.d_raw);
        d_min[j] += d_lv * c.d_min;
        d_max[j] += d_lv * c.d_max;
    }
    shard.grads.iter_mut().for_each(|g| g.fill(0.0));
    backward(layout, params, shard, with_mean, trunk, &d_min, &d_max);
    sum
}

/// Back from the heads' gradients in the shard's workspace (and the bounds' `d_min`, `d_max`)
/// into its gradient: the mean head's only `with_mean` (the entropy has none), through the
/// trunk only with `trunk`.
fn backward(
    layout: &Layout,
    params: &[Param],
    shard: &mut Shard,
    with_mean: bool,
    trunk: bool,
    d_min: &[f32],
    d_max: &[f32],
) {
    let Shard { ws, grads } = shard;
    for (b, d) in [(&layout.min, d_min), (&layout.max, d_max)] {
        if let Bound::Learned(i) = b {
            grads[*i].iter_mut().zip(d).for_each(|(g, d)| *g += d);
        }
    }
    let rows = ws.rows;
    let last: &[f32] = ws.h.last().map_or(&ws.x, |h| h);
    let width = layout.mean_head.fan_in;
    let (mh, vh) = (layout.mean_head, layout.log_var_head);
    let heads = [(mh, &ws.d_mean), (vh, &ws.d_raw)];
    let heads = &heads[usize::from(!with_mean)..];
    for (head, d) in heads {
        weight_grad(&mut grads[head.w], last, d, rows, *head);
        column_sums(&mut grads[head.b], d);
    }
    if !trunk || layout.trunk.is_empty() {
        return;
    }
    ws.dh.resize(rows * width, 0.0);
    for (k, (head, d)) in heads.iter().enumerate() {
        input_grad(&mut ws.dh, d, &params[head.w].value, rows, *head, k > 0);
    }
    for l in (0..layout.trunk.len()).rev() {
        let layer = layout.trunk[l];
        let n = rows * layer.fan_out;
        elementwise::swish_backward(&mut ws.dh[..n], &ws.h[l], &ws.sig[l]);
        let input: &[f32] = if l == 0 { &ws.x } else { &ws.h[l - 1] };
        weight_grad(&mut grads[layer.w], input, &ws.dh[..n], rows, layer);
        column_sums(&mut grads[layer.b], &ws.dh[..n]);
        if l > 0 {
            ws.dh_below.resize(rows * layer.fan_in, 0.0);
            input_grad(&mut ws.dh_below, &ws.dh[..n], &params[layer.w].value, rows, layer, false);
            std::mem::swap(&mut ws.dh, &mut ws.dh_below);
        }
    }
}

/// The two soft clamps of [`GaussianNet::log_var`] at one output, with their derivatives.
struct Clamped {
    lv: f32,
    d_raw: f32,
    d_min: f32,
    d_max: f32,
}

fn softplus(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// `lv1 = max - softplus(max - raw)`, `lv = min + softplus(lv1 - min)`.
fn clamp(raw: f32, min: f32, max: f32) -> Clamped {
    let upper = max - raw;
    let lv1 = max - softplus(upper);
    let lower = lv1 - min;
    let lv = min + softplus(lower);
    let (s_up, s_low) = (sigmoid(upper), sigmoid(lower));
    Clamped { lv, d_raw: s_low * s_up, d_min: 1.0 - s_low, d_max: s_low * (1.0 - s_up) }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::config::{EntropyGradient, ModelConfig};
    use crate::model::data::TrainingData;
    use crate::model::loss::mean_anchor;
    use crate::model::regularise::rollout_entropy;
    use crate::model::train::stream;
    use crate::model::warm_up::data_loss;
    use candle_core::{Device, Tensor};
    use emo_core::rng::standard_normal;

    /// `n` rows of a small dataset (5 state dims, 2 action dims), the fused tests' and the
    /// predictor's.
    pub(crate) fn data(n: usize) -> TrainingData {
        let (d, a) = (5, 2);
        let mut rng = stream(0, 9);
        TrainingData {
            obs_dim: d,
            act_dim: a,
            inputs: (0..n * (d + a)).map(|_| 2.0 * standard_normal(&mut rng) + 0.5).collect(),
            targets: (0..n * (d + 1)).map(|_| 0.7 * standard_normal(&mut rng)).collect(),
            train: (0..n).collect(),
            holdout: vec![],
            input_mean: vec![0.5; d + a],
            input_std: vec![2.0; d + a],
        }
    }

    /// A small config with every part switched on: learned bounds on both sides (so their
    /// gradients are compared), narrow bounds (so both clamps bend), weight decay.
    pub(crate) fn config() -> ModelConfig {
        let mut cfg = ModelConfig::preset("default").unwrap();
        cfg.network.hidden = vec![16, 12, 9];
        (cfg.network.log_var_min, cfg.network.log_var_max) = (-1.5, 0.2);
        (cfg.network.learn_log_var_min, cfg.network.learn_log_var_max) = (true, true);
        cfg.network.weight_decay = vec![0.3, 0.2, 0.1, 0.05];
        cfg.network.bound_loss_weight = 0.02;
        cfg
    }

    fn assert_close(what: &str, ours: &[f32], theirs: &[f32]) {
        assert_eq!(ours.len(), theirs.len(), "{what}: lengths");
        let scale = theirs.iter().fold(0.0f32, |m, x| m.max(x.abs())).max(1e-6);
        for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
            assert!(
                (a - b).abs() <= 2e-5 * scale,
                "{what}[{i}]: fused {a}, candle {b} (scale {scale})"
            );
        }
    }

    /// The loss (to 1e-5 relative) and every variable's gradient agree with candle's.
    fn assert_same(label: &str, (ours, theirs): (f32, f32), fused: &FusedNet, grads: &[Vec<f32>]) {
        let close = (ours - theirs).abs() <= 1e-5 * theirs.abs().max(1.0);
        assert!(close, "{label}: loss {ours}, candle {theirs}");
        assert_eq!(fused.gradients().len(), grads.len(), "{label}: variables");
        for (k, (a, b)) in fused.gradients().iter().zip(grads).enumerate() {
            assert_close(&format!("{label} var {k}"), a, b);
        }
    }

    fn candle_grads(net: &GaussianNet, loss: &Tensor) -> Vec<Vec<f32>> {
        let grads = loss.backward().unwrap();
        // A variable the loss does not reach has no entry: its gradient is zero.
        let grad = |v: &Var| grads.get(v).map_or(Ok(vec![0.0; v.elem_count()]), values);
        net.vars().iter().map(|v| grad(v).unwrap()).collect()
    }

    #[test]
    fn the_nll_gradient_is_candles() {
        let (cfg, data) = (config(), data(40));
        let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &Device::Cpu).unwrap();
        let rows: Vec<usize> = (3..40).collect();
        let (total, l1) = data_loss(&net, &data, &rows, &cfg).unwrap();
        let theirs = candle_grads(&net, &total);
        let adam = Adam::new(net.vars(), 1e-3).unwrap();
        let mut fused = FusedNet::load(&net, &adam, &cfg.network.weight_decay).unwrap();
        let (x, y) = data.gather(&rows);
        fused.zero_grad();
        let ours_l1 = fused.add_nll(&x, &y, 1.0);
        fused.add_penalties(cfg.network.bound_loss_weight);
        assert_same("NLL", (ours_l1, l1.to_scalar::<f32>().unwrap()), &fused, &theirs);
    }

    #[test]
    fn the_entropy_gradient_is_candles_with_and_without_the_trunk() {
        let (cfg, data) = (config(), data(30));
        for gradient in [EntropyGradient::TrunkAndHead, EntropyGradient::HeadOnly] {
            let net =
                GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &Device::Cpu).unwrap();
            let (x, _) = data.gather(&(0..30).collect::<Vec<_>>());
            let xt = Tensor::from_slice(&x, (30, 7), &Device::Cpu).unwrap();
            let l2 = rollout_entropy(&net, &xt, gradient).unwrap();
            let theirs = candle_grads(&net, &(&l2 * 0.3).unwrap());
            let adam = Adam::new(net.vars(), 1e-3).unwrap();
            let mut fused = FusedNet::load(&net, &adam, &cfg.network.weight_decay).unwrap();
            fused.zero_grad();
            let head_only = matches!(gradient, EntropyGradient::HeadOnly);
            let ours = fused.add_rollout_terms(RolloutTerms {
                x: &x,
                alpha: 0.3,
                head_only,
                anchor: None,
            });
            assert_eq!(ours.anchor, 0.0, "no anchor, no L3");
            let l2 = l2.to_scalar::<f32>().unwrap();
            assert_same(&format!("{gradient:?}"), (ours.l2, l2), &fused, &theirs);
        }
    }

    /// Fixed anchor targets for `rows` rows of 6 outputs, of no network (a fresh network's
    /// outputs are all near 0, so any values far from 0 do): `(mu0, lv0)`.
    fn fixed_targets(rows: usize) -> (Vec<f32>, Vec<f32>) {
        let mu0 = (0..rows * 6).map(|i| (i as f32 * 0.37).sin()).collect();
        let lv0 = (0..rows * 6).map(|i| -1.0 + (i as f32 * 0.11).cos()).collect();
        (mu0, lv0)
    }

    #[test]
    fn the_mean_anchors_gradient_is_candles_through_the_mean_head_and_the_trunk() {
        let (cfg, data) = (config(), data(30));
        let dev = Device::Cpu;
        let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &dev).unwrap();
        let (x, _) = data.gather(&(0..30).collect::<Vec<_>>());
        let xt = Tensor::from_slice(&x, (30, 7), &dev).unwrap();
        let (mu0, lv0) = fixed_targets(30);
        let warm_mean = Tensor::from_slice(&mu0, (30, 6), &dev).unwrap();
        let warm_lv = Tensor::from_slice(&lv0, (30, 6), &dev).unwrap();
        let (mean, _) = net.forward(&xt).unwrap();
        let l2 = rollout_entropy(&net, &xt, EntropyGradient::TrunkAndHead).unwrap();
        let l3 = mean_anchor(&mean, &warm_mean, &warm_lv).unwrap();
        let total = ((&l2 * 0.3).unwrap() + (&l3 * 1.7).unwrap()).unwrap();
        let theirs = candle_grads(&net, &total);
        let adam = Adam::new(net.vars(), 1e-3).unwrap();
        let mut fused = FusedNet::load(&net, &adam, &cfg.network.weight_decay).unwrap();
        fused.zero_grad();
        let anchor = Some(Anchor { weight: 1.7, mean: &mu0, log_var: &lv0 });
        let ours =
            fused.add_rollout_terms(RolloutTerms { x: &x, alpha: 0.3, head_only: false, anchor });
        let (l2, l3) = (l2.to_scalar::<f32>().unwrap(), l3.to_scalar::<f32>().unwrap());
        assert!(l3 > 0.1, "the targets are far from the network: L3 {l3}");
        assert!((ours.anchor - l3).abs() <= 1e-5 * l3.max(1.0), "L3 {} vs {l3}", ours.anchor);
        assert_same("L2 + L3", (ours.l2, l2), &fused, &theirs);
    }

    #[test]
    fn two_learned_bounds_are_held_apart_about_their_midpoint_and_others_left_as_they_are() {
        let (cfg, data) = (config(), data(16));
        let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &Device::Cpu).unwrap();
        let adam = Adam::new(net.vars(), 1e-3).unwrap();
        let mut fused = FusedNet::load(&net, &adam, &cfg.network.weight_decay).unwrap();
        let (Bound::Learned(i), Bound::Learned(j)) = (&fused.layout.min, &fused.layout.max) else {
            panic!("the test config learns both bounds");
        };
        let (i, j) = (*i, *j);
        // Output 0 crossed, output 1 nearly met, output 2 apart (left alone), as hopper's met.
        fused.params[i].value[..3].copy_from_slice(&[-13.88, -5.0, -10.0]);
        fused.params[j].value[..3].copy_from_slice(&[-13.92, -4.95, 0.5]);
        fused.keep_bounds_apart();
        let (min, max) = (&fused.params[i].value, &fused.params[j].value);
        for (k, mid) in [(0, -13.9f32), (1, -4.975)] {
            assert!((max[k] - min[k] - LEARNED_BOUND_GAP).abs() < 1e-5, "output {k}");
            assert!((0.5 * (min[k] + max[k]) - mid).abs() < 1e-5, "output {k}");
        }
        assert_eq!((min[2], max[2]), (-10.0, 0.5));
        // What the file needs of them.
        let penalty = cfg.mdp.penalty;
        assert!(emo_core::validate::log_var_bounds_ok(penalty, &min[..3], &max[..3]));
    }

    #[test]
    fn steps_taken_here_and_stored_are_candles_steps() {
        let (cfg, data) = (config(), data(64));
        let dev = Device::Cpu;
        let ours = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &dev).unwrap();
        let theirs = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &dev).unwrap();
        let mut adam_ours = Adam::new(ours.vars(), 1e-2).unwrap();
        let mut adam_theirs = Adam::new(theirs.vars(), 1e-2).unwrap();
        let mut fused = FusedNet::load(&ours, &adam_ours, &cfg.network.weight_decay).unwrap();
        let batches: Vec<Vec<usize>> = (0..6).map(|k| (k * 8..k * 8 + 16).collect()).collect();
        for rows in &batches {
            let (total, _) = data_loss(&theirs, &data, rows, &cfg).unwrap();
            adam_theirs.backward_step(&total).unwrap();
            let (x, y) = data.gather(rows);
            fused.zero_grad();
            fused.add_nll(&x, &y, 1.0);
            fused.add_penalties(cfg.network.bound_loss_weight);
            fused.adam_step();
        }
        fused.store(&ours, &mut adam_ours).unwrap();
        assert_eq!(adam_ours.t, adam_theirs.t);
        for (k, (a, b)) in ours.vars().iter().zip(theirs.vars()).enumerate() {
            let (a, b) = (values(a.as_tensor()).unwrap(), values(b.as_tensor()).unwrap());
            // Six steps of 1e-2 from the same start: agreement to rounding, well below a step.
            for (i, (x, y)) in a.iter().zip(&b).enumerate() {
                assert!((x - y).abs() <= 1e-4, "var {k}[{i}]: fused {x}, candle {y}");
            }
        }
        let ((m1, v1), (m2, v2)) = (adam_ours.moments(), adam_theirs.moments());
        for (a, b) in m1.iter().zip(m2).chain(v1.iter().zip(v2)) {
            assert_close("moment", &values(a).unwrap(), &values(b).unwrap());
        }
    }

    #[test]
    fn the_regularisation_gradient_is_the_sum_of_its_passes_on_one_thread_or_two() {
        let (cfg, data) = (config(), data(48));
        let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &Device::Cpu).unwrap();
        let adam = Adam::new(net.vars(), 1e-3).unwrap();
        let (x, y) = data.gather(&(0..24).collect::<Vec<_>>());
        let (xp, _) = data.gather(&(24..48).collect::<Vec<_>>());
        let mut separate = FusedNet::load(&net, &adam, &cfg.network.weight_decay).unwrap();
        separate.zero_grad();
        let l1 = separate.add_nll(&x, &y, 1.0);
        // With an anchor.
        let (mu0, lv0) = fixed_targets(24);
        let anchor = Some(Anchor { weight: 0.8, mean: &mu0, log_var: &lv0 });
        let terms = RolloutTerms { x: &xp, alpha: 0.3, head_only: false, anchor };
        let l2 = separate.add_rollout_terms(terms);
        let mut runs = [false, true].map(|parallel| {
            let mut f = FusedNet::load(&net, &adam, &cfg.network.weight_decay).unwrap();
            let losses = f.set_regularise_gradient((&x, &y, 1.0), terms, parallel);
            (f, losses)
        });
        let bits = |f: &FusedNet| -> Vec<u32> {
            f.gradients().iter().flat_map(|g| g.iter().map(|v| v.to_bits())).collect()
        };
        assert_eq!(bits(&runs[0].0), bits(&runs[1].0), "one thread or two: the same bits");
        assert_eq!(runs[0].1, runs[1].1);
        assert_eq!(runs[0].1, (l1, l2), "the losses of the two passes");
        let reference: Vec<Vec<f32>> = separate.gradients().iter().map(|g| g.to_vec()).collect();
        let (f, _) = &mut runs[0];
        assert_eq!(f.gradients().len(), reference.len(), "variables");
        for (k, (a, b)) in f.gradients().iter().zip(&reference).enumerate() {
            assert_close(&format!("var {k}"), a, b);
        }
    }

    #[test]
    fn the_warm_up_gradient_in_two_halves_is_the_whole_batchs_on_one_thread_or_two() {
        let (cfg, data) = (config(), data(41));
        let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &Device::Cpu).unwrap();
        let adam = Adam::new(net.vars(), 1e-3).unwrap();
        // 41 rows: halves of 21 and 20.
        let (x, y) = data.gather(&(0..41).collect::<Vec<_>>());
        let mut whole = FusedNet::load(&net, &adam, &cfg.network.weight_decay).unwrap();
        whole.zero_grad();
        let l1 = whole.add_nll(&x, &y, 0.7);
        let runs = [false, true].map(|parallel| {
            let mut f = FusedNet::load(&net, &adam, &cfg.network.weight_decay).unwrap();
            let l = f.set_nll_gradient(&x, &y, 0.7, parallel);
            (f, l)
        });
        let bits = |f: &FusedNet| -> Vec<u32> {
            f.gradients().iter().flat_map(|g| g.iter().map(|v| v.to_bits())).collect()
        };
        assert_eq!(bits(&runs[0].0), bits(&runs[1].0), "one thread or two: the same bits");
        assert_eq!(runs[0].1.to_bits(), runs[1].1.to_bits());
        assert!((runs[0].1 - l1).abs() <= 1e-5 * l1.abs().max(1.0), "{} vs {l1}", runs[0].1);
        assert_eq!(runs[0].0.gradients().len(), whole.gradients().len(), "variables");
        for (k, (a, b)) in runs[0].0.gradients().iter().zip(whole.gradients()).enumerate() {
            assert_close(&format!("var {k}"), a, b);
        }
    }
}
