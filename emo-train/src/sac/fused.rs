//! SAC's update without a graph: [`super::agent::Sac::update`]'s four steps (critics, actor,
//! alpha, targets) written out by hand on flat buffers (issue 11's fused path).
//!
//! The same equations as the candle path, with their gradients spelled out:
//!
//! - sampling: `u = mu + sigma eps`, `a = mid + half tanh(u)`, `log pi = sum_j (-eps_j^2 / 2 -
//!   log sigma_j - ln(2 pi) / 2 - 2 (ln 2 - u_j - softplus(-2 u_j))) - sum_j ln half_j`, so
//!   `d log pi / d u_j = 2 tanh(u_j)` and `d log pi / d log sigma_j = -1` (with `eps` held);
//! - critics: `d/dQ_k mean((Q_k - y)^2) = 2 (Q_k - y) / B`, back through ReLU layers by gemm;
//! - actor: `d/da` of `-min_k Q_k(s, a)` from the smaller critic's input gradient, then
//!   `da/du = half (1 - tanh^2 u)`; `log sigma`'s clamp passes gradient only inside its bounds;
//! - alpha: `d/d log alpha` of `-log alpha mean(log pi + target entropy)`;
//! - Adam as [`crate::model::adam::Adam`] (the kernels' [`adam_step`]); targets by Polyak.
//!
//! The agent's candle variables stay the model of record: [`FusedSac::load`] copies them and the
//! optimisers' moments, and [`FusedSac::store`] writes the steps back (the learner does so
//! before every rollout round and at every epoch's end, before evaluation and checkpoints).
//! Noise is drawn from the run's stream in the candle path's order, so both paths see the same
//! draws; results agree to float rounding (tests below).

use emo_core::rng::standard_normal;
use emo_core::SplitMix64;

use super::actor::Actor;
use super::agent::{Sac, UpdateMetrics};
use crate::config::{Precision, SacConfig};
use crate::kernels::frozen::{FrozenLayer, Scratch};
use crate::kernels::{
    adam_step, affine, both, column_sums, elementwise, input_grad, weight_grad, Layer, Param,
};
use crate::model::adam::Adam;

/// `ln(2 pi) / 2`.
const HALF_LN_2PI: f32 = 0.918_938_5;

/// A stack of dense layers by their indices in a param list: ReLU after each, except the last
/// unless `relu_last`.
#[derive(Debug, Clone)]
struct Net {
    layers: Vec<Layer>,
    relu_last: bool,
}

impl Net {
    /// The layers of `dims` (`(fan_in, fan_out)` each) whose weight and bias sit at params
    /// `first`, `first + 1`, then two further on for each next layer.
    fn of(dims: &[(usize, usize)], first: usize, relu_last: bool) -> Net {
        let layers = dims
            .iter()
            .enumerate()
            .map(|(i, &(fan_in, fan_out))| Layer {
                w: first + 2 * i,
                b: first + 2 * i + 1,
                fan_in,
                fan_out,
            })
            .collect();
        Net { layers, relu_last }
    }
}

/// One pass through a [`Net`]: its input and every layer's output (after its activation).
#[derive(Debug, Default, Clone)]
struct Pass {
    rows: usize,
    x: Vec<f32>,
    outs: Vec<Vec<f32>>,
}

impl Pass {
    fn out(&self) -> &[f32] {
        self.outs.last().map_or(&self.x, |o| o)
    }
}

/// `net`'s forward pass of `x` (`rows` rows), kept in `pass`.
fn forward(params: &[Param], net: &Net, x: &[f32], rows: usize, pass: &mut Pass) {
    pass.rows = rows;
    pass.x.clear();
    pass.x.extend_from_slice(x);
    pass.outs.resize(net.layers.len(), Vec::new());
    let last = net.layers.len().saturating_sub(1);
    for (l, layer) in net.layers.iter().enumerate() {
        let (below, here) = pass.outs.split_at_mut(l);
        let input: &[f32] = if l == 0 { &pass.x } else { &below[l - 1] };
        let out = &mut here[0];
        out.resize(rows * layer.fan_out, 0.0);
        affine(out, input, &params[layer.w].value, &params[layer.b].value, *layer);
        if l < last || net.relu_last {
            elementwise::relu(out);
        }
    }
}

/// Back from `d` (the gradient at `net`'s output of `pass`) through the layers: into the
/// params' gradients when `param_grads`, and the gradient at the input into `d_input` when
/// given. `d` and `scratch` are used up as buffers.
fn backward(
    params: &mut [Param],
    net: &Net,
    pass: &Pass,
    d: &mut Vec<f32>,
    scratch: &mut Vec<f32>,
    param_grads: bool,
    d_input: Option<&mut Vec<f32>>,
) {
    let (values, mut grads): (Vec<&[f32]>, Vec<&mut Vec<f32>>) =
        params.iter_mut().map(|p| (&p.value[..], &mut p.grad)).unzip();
    let grads = param_grads.then_some(&mut grads[..]);
    backward_into(&values, grads, net, pass, (d, scratch), d_input);
}

/// [`backward`] with the params' values and the gradients they get apart: `grads[i]` (added
/// to) for `values[i]`, so passes over parts of a batch can each fill their own.
fn backward_into(
    values: &[&[f32]],
    mut grads: Option<&mut [&mut Vec<f32>]>,
    net: &Net,
    pass: &Pass,
    (d, scratch): (&mut Vec<f32>, &mut Vec<f32>),
    d_input: Option<&mut Vec<f32>>,
) {
    let rows = pass.rows;
    let last = net.layers.len().saturating_sub(1);
    let want_input = d_input.is_some();
    for l in (0..net.layers.len()).rev() {
        let layer = net.layers[l];
        if l < last || net.relu_last {
            elementwise::relu_backward(d, &pass.outs[l]);
        }
        let input: &[f32] = if l == 0 { &pass.x } else { &pass.outs[l - 1] };
        if let Some(g) = grads.as_deref_mut() {
            weight_grad(g[layer.w], input, d, rows, layer);
            column_sums(g[layer.b], d);
        }
        if l > 0 || want_input {
            scratch.resize(rows * layer.fan_in, 0.0);
            input_grad(scratch, d, values[layer.w], rows, layer, false);
            std::mem::swap(d, scratch);
        }
    }
    if let Some(out) = d_input {
        std::mem::swap(out, d);
    }
}

fn softplus(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// `[s, a]` rows from `s` (`d` wide) and `a` (`a` wide).
fn concat(out: &mut Vec<f32>, s: &[f32], act: &[f32], d: usize, a: usize) {
    out.clear();
    for (s, act) in s.chunks_exact(d).zip(act.chunks_exact(a)) {
        out.extend_from_slice(s);
        out.extend_from_slice(act);
    }
}

/// A batch as flat rows: what [`crate::sac::replay::Rows`] holds.
#[derive(Debug, Clone, Copy)]
pub struct BatchRows<'a> {
    /// `[B, d]`.
    pub obs: &'a [f32],
    /// `[B, a]`.
    pub act: &'a [f32],
    /// `[B]`.
    pub reward: &'a [f32],
    /// `[B, d]`.
    pub next_obs: &'a [f32],
    /// `[B]`, 1 where the transition ended the episode.
    pub done: &'a [f32],
    /// How many of the rows, from the first, are D's (their actions the behaviour policy's):
    /// what the actor's behaviour-cloning term (`Sac::bc_weight`) clones. 0: none.
    pub behaviour: usize,
}

/// The actor's sampled actions for a batch, with what the backward pass needs.
#[derive(Debug, Default, Clone)]
struct Sample {
    trunk: Pass,
    mean: Vec<f32>,
    log_std: Vec<f32>,
    /// 1 where `log sigma` is inside its clamp (the gradient passes), else 0.
    inside: Vec<f32>,
    eps: Vec<f32>,
    tanh_u: Vec<f32>,
    action: Vec<f32>,
    log_prob: Vec<f32>,
}

/// One critic's buffers in an update: its pass, the gradient flowing back, scratch, and the
/// gradient at its input.
#[derive(Debug, Default, Clone)]
struct Lane {
    pass: Pass,
    d: Vec<f32>,
    scratch: Vec<f32>,
    d_input: Vec<f32>,
}

/// `work(k, critic k's params, critic k's lane)` for both critics (`params` holds critic 0's
/// `per` params, then critic 1's), on two threads when `parallel`. The critics share nothing, so
/// the results are the same either way.
fn per_critic<R: Send>(
    parallel: bool,
    params: &mut [Param],
    per: usize,
    lanes: &mut [Lane; 2],
    work: impl Fn(usize, &mut [Param], &mut Lane) -> R + Sync,
) -> [R; 2] {
    let (p0, p1) = params.split_at_mut(per);
    let [l0, l1] = lanes;
    if !parallel {
        return [work(0, p0, l0), work(1, p1, l1)];
    }
    std::thread::scope(|scope| {
        let other = scope.spawn(|| work(1, p1, l1));
        let first = work(0, p0, l0);
        // A panic on the other thread is a bug here, not an input: pass it on as one.
        [first, other.join().unwrap_or_else(|e| std::panic::resume_unwind(e))]
    })
}

/// The actor as flat buffers: what sampling needs (the update's actor, and the rollouts').
#[derive(Debug, Clone)]
pub struct Policy {
    params: Vec<Param>,
    trunk: Net,
    mean_head: Layer,
    log_std_head: Layer,
    mid: Vec<f32>,
    half: Vec<f32>,
    log_half_sum: f32,
    log_std_bounds: (f32, f32),
    act_dim: usize,
    /// The layers frozen at a precision, for acting only ([`Policy::acting`]).
    frozen: Option<FrozenActor>,
}

impl Policy {
    /// `actor`'s current values for acting only (the rollouts), its matmuls at `precision`.
    pub fn acting(actor: &Actor, precision: Precision) -> candle_core::Result<Policy> {
        let mut p = Policy::of(actor, None)?;
        let frozen = |l: Layer| {
            let (w, b) = (&p.params[l.w].value, &p.params[l.b].value);
            FrozenLayer::new(w, b, l.fan_in, l.fan_out, precision)
        };
        p.frozen = Some(FrozenActor {
            trunk: p.trunk.layers.iter().map(|&l| frozen(l)).collect(),
            mean_head: frozen(p.mean_head),
            log_std_head: frozen(p.log_std_head),
        });
        Ok(p)
    }

    /// `actor`'s current values, with the moments of `adam` when given (for the update) or
    /// none (for acting only).
    pub fn of(actor: &Actor, adam: Option<&Adam>) -> candle_core::Result<Policy> {
        let vars = actor.vars();
        let params = match adam {
            Some(adam) => Param::all(&vars, adam)?,
            None => vars
                .iter()
                .map(|v| Param::value_only(v.as_tensor()))
                .collect::<candle_core::Result<_>>()?,
        };
        let trunk: Vec<&crate::nn::Dense> = actor.trunk.layers.iter().collect();
        let n = trunk.len();
        let head = |i: usize, l: &crate::nn::Dense| {
            let (fan_in, fan_out) = l.dims();
            Layer { w: 2 * i, b: 2 * i + 1, fan_in, fan_out }
        };
        let mid: Vec<f32> = actor.low.iter().zip(&actor.high).map(|(l, h)| 0.5 * (l + h)).collect();
        let half: Vec<f32> =
            actor.low.iter().zip(&actor.high).map(|(l, h)| 0.5 * (h - l)).collect();
        let (lo, hi) = actor.log_std_bounds();
        Ok(Policy {
            params,
            trunk: Net::of(&layer_dims(&trunk), 0, true),
            mean_head: head(n, &actor.mean_head),
            log_std_head: head(n + 1, &actor.log_std_head),
            log_half_sum: half.iter().map(|h| h.ln()).sum(),
            mid,
            half,
            log_std_bounds: (lo as f32, hi as f32),
            act_dim: actor.act_dim(),
            frozen: None,
        })
    }

    /// Reparameterised samples for `obs` (`rows` rows) with the noise already in `s.eps` (drawn
    /// as [`super::actor::noise`] draws it), into `s`.
    fn sample_drawn(&self, obs: &[f32], rows: usize, s: &mut Sample) {
        forward(&self.params, &self.trunk, obs, rows, &mut s.trunk);
        let h = s.trunk.out();
        for (buf, head) in [(&mut s.mean, self.mean_head), (&mut s.log_std, self.log_std_head)] {
            buf.resize(rows * self.act_dim, 0.0);
            affine(buf, h, &self.params[head.w].value, &self.params[head.b].value, head);
        }
        self.squash(rows, s);
    }

    /// From the heads' outputs and the noise in `s`: `log sigma` clamped (and where it is
    /// inside), `u`, `tanh u`, the action and `log pi`.
    fn squash(&self, rows: usize, s: &mut Sample) {
        let a = self.act_dim;
        let (lo, hi) = self.log_std_bounds;
        let n = rows * a;
        for v in [&mut s.inside, &mut s.tanh_u, &mut s.action] {
            v.resize(n, 0.0);
        }
        s.log_prob.clear();
        s.log_prob.resize(rows, -self.log_half_sum);
        for i in 0..n {
            let j = i % a;
            let raw = s.log_std[i];
            s.inside[i] = if raw > lo && raw < hi { 1.0 } else { 0.0 };
            let log_std = raw.clamp(lo, hi);
            s.log_std[i] = log_std;
            let eps = s.eps[i];
            let u = s.mean[i] + log_std.exp() * eps;
            let th = u.tanh();
            s.tanh_u[i] = th;
            s.action[i] = self.mid[j] + th * self.half[j];
            let gaussian = -0.5 * eps * eps - log_std - HALF_LN_2PI;
            let log_det = 2.0 * (std::f32::consts::LN_2 - u - softplus(-2.0 * u));
            s.log_prob[i / a] += gaussian - log_det;
        }
    }

    /// Actions for `n` states (`obs` row-major), as [`Actor::act`] gives them: stochastic
    /// draws from `rng` (the same draws: row-major, chunk after chunk), or
    /// `mid + half tanh(mu(s))`. In chunks of rows whose activations stay in cache.
    pub fn act(&self, obs: &[f32], n: usize, stochastic: bool, rng: &mut SplitMix64) -> Vec<f32> {
        match stochastic {
            true => self.act_on(obs, n, rng, 1),
            false => self.act_chunks(obs, n, None),
        }
    }

    /// [`Self::act`]'s stochastic draws with the noise drawn first (the same draws), then the
    /// chunks shared by `threads` threads (1 or 2): whole chunks each, so the same bits on one
    /// thread or two.
    pub fn act_on(&self, obs: &[f32], n: usize, rng: &mut SplitMix64, threads: usize) -> Vec<f32> {
        let a = self.act_dim;
        let eps: Vec<f32> = (0..n * a).map(|_| standard_normal(rng)).collect();
        let chunks = n.div_ceil(ACT_ROWS);
        if threads < 2 || chunks < 2 {
            return self.act_chunks(obs, n, Some(&eps));
        }
        let left_rows = (chunks / 2) * ACT_ROWS;
        let d = obs.len() / n.max(1);
        let (o0, o1) = obs.split_at(left_rows * d);
        let (e0, e1) = eps.split_at(left_rows * a);
        let (mut first, second) = both(
            true,
            || self.act_chunks(o0, left_rows, Some(e0)),
            || self.act_chunks(o1, n - left_rows, Some(e1)),
        );
        first.extend_from_slice(&second);
        first
    }

    /// Actions for `n` states chunk after chunk: with `eps` (`n x act_dim` draws) stochastic,
    /// else the mean action; the forward passes by the frozen layers when the policy has them.
    fn act_chunks(&self, obs: &[f32], n: usize, eps: Option<&[f32]>) -> Vec<f32> {
        let (d, a) = (obs.len() / n.max(1), self.act_dim);
        let mut out = Vec::with_capacity(n * a);
        let mut s = Sample::default();
        let mut scratch = Scratch::default();
        for (c, chunk) in obs.chunks(ACT_ROWS * d.max(1)).enumerate() {
            let rows = chunk.len() / d.max(1);
            let heads = if eps.is_some() { 2 } else { 1 };
            match &self.frozen {
                Some(f) => {
                    let (mut h, mut next) = (std::mem::take(&mut s.trunk.x), Vec::new());
                    h.clear();
                    h.extend_from_slice(chunk);
                    for layer in &f.trunk {
                        layer.forward(&mut next, &h, rows, &mut scratch);
                        elementwise::relu(&mut next);
                        std::mem::swap(&mut h, &mut next);
                    }
                    f.mean_head.forward(&mut s.mean, &h, rows, &mut scratch);
                    if heads == 2 {
                        f.log_std_head.forward(&mut s.log_std, &h, rows, &mut scratch);
                    }
                    s.trunk.x = h;
                }
                None => {
                    forward(&self.params, &self.trunk, chunk, rows, &mut s.trunk);
                    let h = s.trunk.out();
                    let both = [(&mut s.mean, self.mean_head), (&mut s.log_std, self.log_std_head)];
                    for (buf, head) in both.into_iter().take(heads) {
                        buf.resize(rows * a, 0.0);
                        affine(
                            buf,
                            h,
                            &self.params[head.w].value,
                            &self.params[head.b].value,
                            head,
                        );
                    }
                }
            }
            match eps {
                // The action as `squash` forms it (the same operations), without what only the
                // update needs (`log pi`, the clamp's mask).
                Some(eps) => {
                    let (lo, hi) = self.log_std_bounds;
                    let eps = &eps[c * ACT_ROWS * a..][..rows * a];
                    let it = s.mean.iter().zip(&s.log_std).zip(eps).enumerate();
                    out.extend(it.map(|(i, ((m, raw), e))| {
                        let j = i % a;
                        let u = m + raw.clamp(lo, hi).exp() * e;
                        self.mid[j] + u.tanh() * self.half[j]
                    }));
                }
                None => out.extend(s.mean.iter().enumerate().map(|(i, m)| {
                    let j = i % a;
                    self.mid[j] + m.tanh() * self.half[j]
                })),
            }
        }
        out
    }
}

/// Rows [`Policy::act`] takes at once: their activations (256 floats a row a layer) stay in
/// cache.
const ACT_ROWS: usize = 1024;

/// The actor's layers frozen for acting at a precision ([`Policy::acting`]).
#[derive(Debug, Clone)]
struct FrozenActor {
    trunk: Vec<FrozenLayer>,
    mean_head: FrozenLayer,
    log_std_head: FrozenLayer,
}

/// SAC's variables and optimiser state as flat buffers, with the buffers of one update.
#[derive(Debug, Clone)]
pub struct FusedSac {
    policy: Policy,
    /// Both critics' params, critic 0's first (the order of their one optimiser).
    critics: Vec<Param>,
    /// One critic's layers (both have the same), as indices into its half of `critics`.
    critic_net: Net,
    /// Params per critic: critic 1's start here in `critics` and `targets`.
    per_critic: usize,
    /// Whether the two critics' passes run on two threads (the agent's `parallel_critics`).
    pub parallel: bool,
    /// The targets' values (same layout as `critics`; no moments).
    targets: Vec<Param>,
    log_alpha: Param,
    /// Adam's step counts: actor, critics, alpha.
    steps: [usize; 3],
    obs_dim: usize,
    target_entropy: f32,
    cfg: SacConfig,
    // Buffers of an update.
    sample: Sample,
    x: Vec<f32>,
    lanes: [Lane; 2],
    d_action: Vec<f32>,
    /// Behaviour cloning's gradient at the mean head's output, `[B, A]` (0 past D's rows).
    bc_mean: Vec<f32>,
    /// The behaviour-cloning weight (the agent's `bc_weight`).
    pub bc_weight: f32,
    /// The actor's loss in two halves of the batch, each its own sample and gradient.
    halves: [ActorHalf; 2],
}

/// One half of the batch in the actor's loss: its sample of `a~ | s`, the gradients it gives
/// the actor's params (summed half 0 then half 1, on one thread or two), and buffers.
#[derive(Debug, Clone, Default)]
struct ActorHalf {
    sample: Sample,
    grads: Vec<Vec<f32>>,
    d: Vec<f32>,
    scratch: Vec<f32>,
    d_heads: [Vec<f32>; 2],
}

fn layer_dims(layers: &[&crate::nn::Dense]) -> Vec<(usize, usize)> {
    layers.iter().map(|l| l.dims()).collect()
}

/// The gradient of the actor's loss from one half of the batch, into `h.grads` (set): from
/// `d_action` (`dL/da~` of the half's rows, from the critics) and `alpha log pi`'s own part
/// (`g_log_prob = alpha / B`) through the squashing, and `d_mu` (behaviour cloning's gradient
/// at the mean head's output, the half's rows), through the two heads and the trunk.
fn actor_half(
    policy: &Policy,
    h: &mut ActorHalf,
    (d_action, d_mu): (&[f32], &[f32]),
    g_log_prob: f32,
) {
    let ActorHalf { sample: s, grads, d, scratch, d_heads: [d_mean, d_log_std] } = h;
    let (rows, a) = (s.trunk.rows, policy.act_dim);
    grads.resize(policy.params.len(), Vec::new());
    for (g, p) in grads.iter_mut().zip(&policy.params) {
        g.clear();
        g.resize(p.value.len(), 0.0);
    }
    d_mean.resize(rows * a, 0.0);
    d_log_std.resize(rows * a, 0.0);
    for i in 0..rows * a {
        let (th, j) = (s.tanh_u[i], i % a);
        let g_u = d_action[i] * policy.half[j] * (1.0 - th * th) + g_log_prob * 2.0 * th;
        d_mean[i] = g_u + d_mu[i];
        d_log_std[i] = (g_u * s.log_std[i].exp() * s.eps[i] - g_log_prob) * s.inside[i];
    }
    let h_out = s.trunk.out();
    d.clear();
    d.resize(rows * policy.mean_head.fan_in, 0.0);
    for (k, (head, g)) in
        [(policy.mean_head, &*d_mean), (policy.log_std_head, &*d_log_std)].into_iter().enumerate()
    {
        weight_grad(&mut grads[head.w], h_out, g, rows, head);
        column_sums(&mut grads[head.b], g);
        input_grad(d, g, &policy.params[head.w].value, rows, head, k > 0);
    }
    let values: Vec<&[f32]> = policy.params.iter().map(|p| &p.value[..]).collect();
    let mut grads: Vec<&mut Vec<f32>> = grads.iter_mut().collect();
    backward_into(&values, Some(&mut grads), &policy.trunk, &s.trunk, (d, scratch), None);
}

impl FusedSac {
    /// The state of `sac`: its variables and its optimisers' moments and step counts.
    pub fn load(sac: &Sac) -> candle_core::Result<FusedSac> {
        let policy = Policy::of(&sac.actor, Some(&sac.optimisers.actor))?;
        let critic_vars: Vec<_> = sac.critics.iter().flat_map(|c| c.vars()).collect();
        let critics = Param::all(&critic_vars, &sac.optimisers.critics)?;
        let dims = |c: &super::critic::Critic| {
            let mut l: Vec<&crate::nn::Dense> = c.trunk.layers.iter().collect();
            l.push(&c.head);
            layer_dims(&l)
        };
        let per_critic = 2 * (sac.critics[0].trunk.layers.len() + 1);
        let layers = dims(&sac.critics[0]);
        if dims(&sac.critics[1]) != layers {
            return Err(candle_core::Error::Msg("twin critics of different shapes".into()));
        }
        let critic_net = Net::of(&layers, 0, false);
        let targets = sac
            .targets
            .iter()
            .flat_map(|c| c.vars())
            .map(|v| Param::value_only(v.as_tensor()))
            .collect::<candle_core::Result<Vec<_>>>()?;
        // One variable in, one param out (`Param::all` refuses a length mismatch): `remove(0)`
        // cannot panic.
        let log_alpha =
            Param::all(std::slice::from_ref(&sac.log_alpha), &sac.optimisers.alpha)?.remove(0);
        let cfg = sac.config().clone();
        let act_dim = sac.actor.act_dim();
        Ok(FusedSac {
            policy,
            critics,
            critic_net,
            per_critic,
            parallel: sac.parallel_critics,
            targets,
            log_alpha,
            steps: sac.optimiser_steps(),
            obs_dim: sac.critics[0].trunk.layers.first().map_or(0, |l| l.dims().0) - act_dim,
            target_entropy: sac.target_entropy() as f32,
            cfg,
            sample: Sample::default(),
            x: Vec::new(),
            lanes: [Lane::default(), Lane::default()],
            d_action: Vec::new(),
            bc_mean: Vec::new(),
            bc_weight: sac.bc_weight,
            halves: [ActorHalf::default(), ActorHalf::default()],
        })
    }

    /// The actor as the updates have left it.
    pub(super) fn policy(&self) -> &Policy {
        &self.policy
    }

    /// Writes every value, moment and step count back into `sac`.
    pub fn store(&self, sac: &mut Sac) -> candle_core::Result<()> {
        let critic_vars: Vec<_> = sac.critics.iter().flat_map(|c| c.vars()).collect();
        let actor_vars = sac.actor.vars();
        let o = &mut sac.optimisers;
        Param::store_all(&self.policy.params, &actor_vars, &mut o.actor, self.steps[0])?;
        Param::store_all(&self.critics, &critic_vars, &mut o.critics, self.steps[1])?;
        let alpha_var = [sac.log_alpha.clone()];
        Param::store_all(
            std::slice::from_ref(&self.log_alpha),
            &alpha_var,
            &mut o.alpha,
            self.steps[2],
        )?;
        for (var, p) in sac.targets.iter().flat_map(|c| c.vars()).zip(&self.targets) {
            let t = var.as_tensor();
            var.set(&candle_core::Tensor::from_slice(&p.value, t.shape().clone(), t.device())?)?;
        }
        Ok(())
    }

    /// `e^log_alpha`, clamped to `max_alpha` where the config sets one.
    fn used_alpha(&self) -> f32 {
        let alpha = self.log_alpha.value[0].exp();
        match self.cfg.max_alpha {
            Some(max) => alpha.clamp(0.0, max as f32),
            None => alpha,
        }
    }

    /// One update on `batch` at the optimisers' learning rates `[actor, critics, alpha]` (the
    /// actor's is the schedule's rate of this epoch); noise from `rng`.
    pub fn update(
        &mut self,
        batch: BatchRows<'_>,
        [actor_lr, critic_lr, alpha_lr]: [f64; 3],
        rng: &mut SplitMix64,
    ) -> UpdateMetrics {
        let (d, a) = (self.obs_dim, self.policy.act_dim);
        let n = batch.reward.len();
        let alpha = self.used_alpha();
        let inv_n = 1.0 / n as f32;

        // The update's two samples, `a' | s'` for the critics' targets and `a~ | s` for the
        // actor's loss (in two halves of the batch), are of the actor before this update: both
        // are drawn first, in the candle path's order (`a'`'s noise, then `a~`'s), then
        // computed at once, `a'` on one thread and the halves of `a~` on the other.
        let par = self.parallel;
        let rows_0 = n.div_ceil(2);
        self.sample.eps.clear();
        self.sample.eps.extend((0..n * a).map(|_| standard_normal(rng)));
        for (k, h) in self.halves.iter_mut().enumerate() {
            let rows = if k == 0 { rows_0 } else { n - rows_0 };
            h.sample.eps.clear();
            h.sample.eps.extend((0..rows * a).map(|_| standard_normal(rng)));
        }
        let (obs_0, obs_1) = batch.obs.split_at(rows_0 * d);
        let (policy, [h0, h1]) = (&self.policy, &mut self.halves);
        both(
            par,
            || policy.sample_drawn(batch.next_obs, n, &mut self.sample),
            || {
                policy.sample_drawn(obs_0, rows_0, &mut h0.sample);
                policy.sample_drawn(obs_1, n - rows_0, &mut h1.sample);
            },
        );

        // Critics: y = r + gamma (1 - done) (min_k Q'_k(s', a') - alpha log pi(a' | s')).
        concat(&mut self.x, batch.next_obs, &self.sample.action, d, a);
        let (net, x, per) = (&self.critic_net, &self.x, self.per_critic);
        per_critic(par, &mut self.targets, per, &mut self.lanes, |_, p, lane| {
            forward(p, net, x, n, &mut lane.pass);
        });
        let gamma = self.cfg.gamma as f32;
        let [t0, t1] = &self.lanes;
        let y: Vec<f32> = (0..n)
            .map(|i| {
                let q = t0.pass.out()[i].min(t1.pass.out()[i]);
                let soft = q - alpha * self.sample.log_prob[i];
                batch.reward[i] + gamma * (1.0 - batch.done[i]) * soft
            })
            .collect();
        concat(&mut self.x, batch.obs, batch.act, d, a);
        self.critics.iter_mut().for_each(|p| p.grad.fill(0.0));
        let (net, x, y) = (&self.critic_net, &self.x, &y);
        // Each critic: sum (Q - y)^2 and sum Q, and its gradient of mean (Q - y)^2.
        let fits = per_critic(par, &mut self.critics, per, &mut self.lanes, |_, p, lane| {
            forward(p, net, x, n, &mut lane.pass);
            let Lane { pass, d, scratch, .. } = lane;
            d.clear();
            let (mut sq, mut sum) = (0.0f64, 0.0f64);
            for (q, y) in pass.out().iter().zip(y) {
                sq += f64::from((q - y) * (q - y));
                sum += f64::from(*q);
                d.push(2.0 * (q - y) * inv_n);
            }
            backward(p, net, pass, d, scratch, true, None);
            (sq, sum)
        });
        let critic_loss = (fits[0].0 + fits[1].0) / n as f64;
        let q_mean = fits[0].1 / n as f64;
        self.steps[1] += 1;
        adam_step(&mut self.critics, self.steps[1], critic_lr);

        // Actor: mean(alpha log pi(a~ | s) - min_k Q_k(s, a~)) with the updated critics.
        let [h0, h1] = &self.halves;
        let actions = [&h0.sample.action[..], &h1.sample.action[..]].concat();
        let log_prob = [&h0.sample.log_prob[..], &h1.sample.log_prob[..]].concat();
        concat(&mut self.x, batch.obs, &actions, d, a);
        let (net, x) = (&self.critic_net, &self.x);
        per_critic(par, &mut self.critics, per, &mut self.lanes, |_, p, lane| {
            forward(p, net, x, n, &mut lane.pass);
        });
        let (q0, q1) = (self.lanes[0].pass.out(), self.lanes[1].pass.out());
        let mut actor_loss = 0.0f64;
        // The smaller critic takes the gradient (the first on a tie).
        let pick: Vec<usize> = (0..n).map(|i| usize::from(q1[i] < q0[i])).collect();
        let mut abs_q = 0.0f64;
        for i in 0..n {
            let q = q0[i].min(q1[i]);
            actor_loss += f64::from(alpha * log_prob[i] - q);
            abs_q += f64::from(q.abs());
        }
        let pick = &pick;
        // Each critic's gradient at its input for the rows it is the smaller on (none: skipped).
        per_critic(par, &mut self.critics, per, &mut self.lanes, |k, p, lane| {
            let Lane { pass, d, scratch, d_input } = lane;
            d_input.clear();
            if !pick.contains(&k) {
                return;
            }
            d.clear();
            d.extend(pick.iter().map(|&p| if p == k { -inv_n } else { 0.0 }));
            backward(p, net, pass, d, scratch, false, Some(d_input));
        });
        self.d_action.clear();
        self.d_action.resize(n * a, 0.0);
        for lane in self.lanes.iter().filter(|l| !l.d_input.is_empty()) {
            for (da, row) in self.d_action.chunks_exact_mut(a).zip(lane.d_input.chunks_exact(d + a))
            {
                da.iter_mut().zip(&row[d..]).for_each(|(g, x)| *g += x);
            }
        }
        // Behaviour cloning on D's rows: coef * mean (mid + half tanh(mu) - a_D)^2, on the
        // deterministic action (what evaluation runs; the spread stays SAC's), coef =
        // w mean|min Q| held fixed: its gradient at mu is coef * 2 (diff) / (k |A|) * half *
        // (1 - tanh^2 mu), for the half of the batch each row is in.
        self.bc_mean.clear();
        self.bc_mean.resize(n * a, 0.0);
        let bc = match (self.bc_weight, batch.behaviour.min(n)) {
            (w, k) if w > 0.0 && k > 0 => {
                let coef = w * (abs_q / n as f64) as f32;
                let scale = 2.0 * coef / (k * a) as f32;
                let means = self.halves[0].sample.mean.iter().chain(&self.halves[1].sample.mean);
                let policy = &self.policy;
                let mut gap = 0.0f64;
                for (i, ((g, mu), d)) in
                    self.bc_mean.iter_mut().zip(means).zip(batch.act).take(k * a).enumerate()
                {
                    let (j, th) = (i % a, mu.tanh());
                    let diff = policy.mid[j] + policy.half[j] * th - d;
                    gap += f64::from(diff * diff);
                    *g = scale * diff * policy.half[j] * (1.0 - th * th);
                }
                (gap / (k * a) as f64) as f32
            }
            _ => 0.0,
        };
        // Back through the actor, each half of the batch into its own gradient (on two threads
        // when `par`), summed half 0 then half 1: the same bits either way.
        let g_log_prob = alpha * inv_n;
        let (policy, (da_0, da_1)) = (&self.policy, self.d_action.split_at(rows_0 * a));
        let (bm_0, bm_1) = self.bc_mean.split_at(rows_0 * a);
        let [h0, h1] = &mut self.halves;
        both(
            par,
            || actor_half(policy, h0, (da_0, bm_0), g_log_prob),
            || actor_half(policy, h1, (da_1, bm_1), g_log_prob),
        );
        for (i, p) in self.policy.params.iter_mut().enumerate() {
            let (g0, g1) = (&self.halves[0].grads[i], &self.halves[1].grads[i]);
            p.grad.iter_mut().zip(g0.iter().zip(g1)).for_each(|(g, (a, b))| *g = a + b);
        }
        self.steps[0] += 1;
        adam_step(&mut self.policy.params, self.steps[0], actor_lr);

        // Alpha: minimise -log alpha (log pi + target entropy).
        let mean_log_prob = log_prob.iter().map(|&l| f64::from(l)).sum::<f64>() / n as f64;
        if self.cfg.auto_alpha {
            self.log_alpha.grad[0] = -((mean_log_prob + f64::from(self.target_entropy)) as f32);
            self.steps[2] += 1;
            adam_step(std::slice::from_mut(&mut self.log_alpha), self.steps[2], alpha_lr);
        }

        // Targets.
        let tau = self.cfg.tau as f32;
        for (t, o) in self.targets.iter_mut().zip(&self.critics) {
            t.value.iter_mut().zip(&o.value).for_each(|(t, o)| *t = *t * (1.0 - tau) + o * tau);
        }
        UpdateMetrics {
            critic_loss: critic_loss as f32,
            actor_loss: (actor_loss / n as f64) as f32,
            alpha: self.used_alpha(),
            entropy: -mean_log_prob as f32,
            q: q_mean as f32,
            bc,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ModelConfig;
    use crate::kernels::values;
    use crate::sac::replay::Batch;
    use candle_core::{Device, Tensor};

    /// A batch of random rows (some terminal), flat and as candle tensors.
    fn batch(n: usize, d: usize, a: usize) -> (Vec<Vec<f32>>, Batch) {
        let mut rng = SplitMix64::new(9);
        let mut draw = |k: usize| (0..k).map(|_| standard_normal(&mut rng)).collect::<Vec<f32>>();
        let (obs, act, reward, next_obs) = (draw(n * d), draw(n * a), draw(n), draw(n * d));
        let act: Vec<f32> = act.iter().map(|x| 0.9 * x.tanh()).collect();
        let done: Vec<f32> = (0..n).map(|i| f32::from(i % 7 == 0)).collect();
        let dev = Device::Cpu;
        let t = |v: &[f32], shape: &[usize]| Tensor::from_slice(v, shape, &dev).unwrap();
        let b = Batch {
            obs: t(&obs, &[n, d]),
            act: t(&act, &[n, a]),
            reward: t(&reward, &[n]),
            next_obs: t(&next_obs, &[n, d]),
            done: t(&done, &[n]),
            behaviour: 0,
        };
        (vec![obs, act, reward, next_obs, done], b)
    }

    fn rows(v: &[Vec<f32>]) -> BatchRows<'_> {
        BatchRows {
            obs: &v[0],
            act: &v[1],
            reward: &v[2],
            next_obs: &v[3],
            done: &v[4],
            behaviour: 0,
        }
    }

    fn close(what: &str, ours: f32, theirs: f32, tol: f32) {
        assert!(
            (ours - theirs).abs() <= tol * theirs.abs().max(1.0),
            "{what}: fused {ours}, candle {theirs}"
        );
    }

    /// Both paths from the same agent and the same noise stream, for a few updates: the same
    /// metrics and the same variables, optimiser moments and targets, to float rounding.
    fn fused_updates_are_the_candle_updates_with(bc_weight: f32, behaviour: usize) {
        let (d, a, n) = (5, 3, 64);
        let mut cfg = ModelConfig::default_preset().sac;
        cfg.hidden = vec![32, 24];
        // Rates large enough that the steps move the nets, so a wrong gradient shows.
        (cfg.actor_lr, cfg.critic_lr, cfg.alpha_lr) = (3e-3, 3e-3, 3e-2);
        // Bounds the fresh log-std head crosses on some rows, so the clamp's gradient shows.
        (cfg.log_std_min, cfg.log_std_max) = (-0.1, 0.1);
        let (low, high) = ([-1.0f32, -2.0, 0.0], [1.0f32, 2.0, 0.5]);
        let mut agents = [0, 1].map(|_| {
            let mut sac = Sac::new(d, &low, &high, &cfg, &mut SplitMix64::new(2)).unwrap();
            sac.bc_weight = bc_weight;
            sac
        });
        let (flat, mut b) = batch(n, d, a);
        b.behaviour = behaviour;
        let mut rngs = [SplitMix64::new(4), SplitMix64::new(4)];
        for step in 0..4 {
            let theirs = agents[0].update(&b, &mut rngs[0]).unwrap();
            let ours = agents[1]
                .update_rows(BatchRows { behaviour, ..rows(&flat) }, &mut rngs[1])
                .unwrap();
            assert_eq!(rngs[0].state(), rngs[1].state(), "the same draws");
            let what = |m: &str| format!("update {step}: {m}");
            close(&what("critic loss"), ours.critic_loss, theirs.critic_loss, 1e-4);
            close(&what("actor loss"), ours.actor_loss, theirs.actor_loss, 1e-4);
            close(&what("alpha"), ours.alpha, theirs.alpha, 1e-5);
            close(&what("entropy"), ours.entropy, theirs.entropy, 1e-4);
            close(&what("q"), ours.q, theirs.q, 1e-4);
            close(&what("bc"), ours.bc, theirs.bc, 1e-4);
            assert_eq!(ours.bc > 0.0, bc_weight > 0.0 && behaviour > 0, "{ours:?}");
        }
        assert!(agents[1].unsettled());
        agents[1].settle().unwrap();
        assert_eq!(agents[0].updates, agents[1].updates);
        assert_eq!(agents[0].optimiser_steps(), agents[1].optimiser_steps());
        let (t0, t1) = (agents[0].named_tensors(), agents[1].named_tensors());
        assert_eq!(t0.len(), t1.len(), "tensors");
        for ((name, x), (other, y)) in t0.iter().zip(&t1) {
            assert_eq!(name, other, "the same tensor on both sides");
            let (x, y) = (values(x).unwrap(), values(y).unwrap());
            assert_eq!(x.len(), y.len(), "{name}: lengths");
            let scale = x.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-3);
            for (i, (p, q)) in x.iter().zip(&y).enumerate() {
                assert!((p - q).abs() <= 1e-4 * scale, "{name}[{i}]: candle {p}, fused {q}");
            }
        }
    }

    #[test]
    fn fused_updates_are_the_candle_updates() {
        fused_updates_are_the_candle_updates_with(0.0, 0);
    }

    /// Behaviour cloning on the first 16 rows, at a weight where its gradient is of the
    /// critics' size, so a wrong one shows in the actor's weights.
    #[test]
    fn fused_updates_are_the_candle_updates_with_behaviour_cloning() {
        fused_updates_are_the_candle_updates_with(2.0, 16);
    }

    #[test]
    fn the_policy_acts_as_the_actor_with_the_same_draws() {
        let cfg = ModelConfig::default_preset().sac;
        let (low, high) = ([-1.0f32, -2.0, 0.0], [1.0f32, 2.0, 0.5]);
        let sac = Sac::new(5, &low, &high, &cfg, &mut SplitMix64::new(2)).unwrap();
        let policy = Policy::of(&sac.actor, None).unwrap();
        let obs: Vec<f32> = {
            let mut rng = SplitMix64::new(3);
            (0..2100 * 5).map(|_| 3.0 * standard_normal(&mut rng)).collect()
        };
        // 2,100 rows: three chunks of `act`, whose draws must follow one another as candle's.
        for stochastic in [false, true] {
            let (mut r1, mut r2) = (SplitMix64::new(7), SplitMix64::new(7));
            let theirs = sac.actor.act(&obs, 2100, stochastic, &mut r1).unwrap();
            let ours = policy.act(&obs, 2100, stochastic, &mut r2);
            assert_eq!(r1.state(), r2.state(), "the same draws");
            assert_eq!(ours.len(), theirs.len(), "actions");
            for (i, (x, y)) in ours.iter().zip(&theirs).enumerate() {
                close(&format!("stochastic {stochastic} action {i}"), *x, *y, 1e-5);
            }
        }
    }

    /// The rollouts' policy: frozen f32 layers act as the policy's own (the same draws), the
    /// same bits on two threads as on one, and bf16 within its rounding of f32.
    #[test]
    fn the_acting_policy_is_the_policy_on_one_thread_or_two_and_at_bf16_near_it() {
        let cfg = ModelConfig::default_preset().sac;
        let (low, high) = ([-1.0f32, -2.0, 0.0], [1.0f32, 2.0, 0.5]);
        let sac = Sac::new(5, &low, &high, &cfg, &mut SplitMix64::new(2)).unwrap();
        let obs: Vec<f32> = {
            let mut rng = SplitMix64::new(3);
            (0..3100 * 5).map(|_| 3.0 * standard_normal(&mut rng)).collect()
        };
        let n = 3100;
        let reference =
            Policy::of(&sac.actor, None).unwrap().act(&obs, n, true, &mut SplitMix64::new(7));
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for precision in [Precision::F32, Precision::Bf16] {
            let p = Policy::acting(&sac.actor, precision).unwrap();
            let runs = [1, 2].map(|threads| {
                let mut rng = SplitMix64::new(7);
                let out = p.act_on(&obs, n, &mut rng, threads);
                (out, rng.state())
            });
            assert_eq!(bits(&runs[0].0), bits(&runs[1].0), "{precision:?}: one thread or two");
            assert_eq!(runs[0].1, runs[1].1, "the same draws");
            if precision == Precision::F32 {
                assert_eq!(bits(&runs[0].0), bits(&reference), "f32: the policy's own numbers");
            } else {
                assert_ne!(bits(&runs[0].0), bits(&reference), "bf16 rounds: not f32's numbers");
            }
            assert_eq!(runs[0].0.len(), reference.len(), "actions");
            for (i, (x, y)) in runs[0].0.iter().zip(&reference).enumerate() {
                close(&format!("{precision:?} action {i}"), *x, *y, 3e-2);
            }
        }
    }

    /// With `parallel` the samples, the twin critics' passes and the actor's two halves run on
    /// two threads: the agent is the same bit for bit (an odd batch, so the halves differ).
    #[test]
    fn two_threads_give_the_same_agent_bit_for_bit() {
        let (d, a, n) = (5, 3, 63);
        let mut cfg = ModelConfig::default_preset().sac;
        cfg.hidden = vec![32, 24];
        let (low, high) = ([-1.0f32; 3], [1.0f32; 3]);
        let mut agents = [false, true].map(|parallel| {
            let mut sac = Sac::new(d, &low, &high, &cfg, &mut SplitMix64::new(2)).unwrap();
            sac.parallel_critics = parallel;
            sac
        });
        let (flat, _) = batch(n, d, a);
        for agent in &mut agents {
            let mut rng = SplitMix64::new(4);
            for _ in 0..3 {
                agent.update_rows(rows(&flat), &mut rng).unwrap();
            }
            agent.settle().unwrap();
        }
        let bits = |sac: &Sac| -> Vec<u32> {
            sac.named_tensors()
                .iter()
                .flat_map(|(_, t)| values(t).unwrap())
                .map(f32::to_bits)
                .collect()
        };
        assert_eq!(bits(&agents[0]), bits(&agents[1]), "weights, targets and Adam moments");
    }
}
