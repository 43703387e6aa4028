//! The pessimistic MDP of algorithm 3, batched, for policy learning.
//!
//! The networks run in candle on whole batches (b = 50,000 start states); what a predicted
//! step *means* — `u(s, a)`, the reward, `r - lambda u`, termination — is computed per row by
//! `emo_core::pessimistic_mdp`, the one definition the deployed model uses too (tested equal to
//! `emo_core::Model::predict` in `tests/policy.rs`).
//!
//! Two models: [`EmoMdp`], the paper's single Gaussian network, and [`EnsembleMdp`], the MOPO
//! baseline (a random elite's mean as the next state, or as OfflineRL-Kit's a draw from its
//! Gaussian; `u = max_k u_k` over the elites or, as the Kit's, over every member).

use candle_core::Device;
use emo_core::format::Rules;
use emo_core::pessimistic_mdp::{penalised_reward, reward, terminated, uncertainty, Step};
use emo_core::rng::{standard_normal, Rng};
use emo_core::SplitMix64;

use super::PolicyError;
use crate::config::Precision;
use crate::kernels::both;
use crate::model::network::GaussianNet;
use crate::model::predictor::Predictor;

/// How a step's forward passes run: their arithmetic, and how many threads share a batch (the
/// answers do not depend on the threads).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Forward {
    /// The matmuls' arithmetic.
    pub precision: Precision,
    /// Threads (1 or 2).
    pub threads: usize,
}

impl Default for Forward {
    /// f32 on one thread.
    fn default() -> Forward {
        Forward { precision: Precision::F32, threads: 1 }
    }
}

/// One batch of steps.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Transitions {
    /// `s'`, row-major.
    pub next_obs: Vec<f32>,
    /// `r(s, a) - lambda u(s, a)`: what SAC learns from.
    pub penalised_reward: Vec<f32>,
    /// `r(s, a)`.
    pub reward: Vec<f32>,
    /// `u(s, a)`.
    pub uncertainty: Vec<f32>,
    /// The termination rule on `s'`.
    pub done: Vec<bool>,
    /// Every value of the row is finite (rows that are not are dropped by the rollouts).
    pub finite: Vec<bool>,
}

impl Transitions {
    /// `other`'s rows after these.
    fn append(&mut self, mut other: Transitions) {
        self.next_obs.append(&mut other.next_obs);
        self.penalised_reward.append(&mut other.penalised_reward);
        self.reward.append(&mut other.reward);
        self.uncertainty.append(&mut other.uncertainty);
        self.done.append(&mut other.done);
        self.finite.append(&mut other.finite);
    }

    fn push(&mut self, next: &[f32], step: Step) {
        let finite = next.iter().all(|v| v.is_finite()) && step.penalised_reward.is_finite();
        self.next_obs.extend_from_slice(next);
        self.penalised_reward.push(step.penalised_reward);
        self.reward.push(step.reward);
        self.uncertainty.push(step.uncertainty);
        self.done.push(step.done || !finite);
        self.finite.push(finite);
    }
}

/// A learned MDP that steps batches.
pub trait LearnedMdp {
    /// State dimension.
    fn obs_dim(&self) -> usize;
    /// Action dimension.
    fn act_dim(&self) -> usize;
    /// One step for each row of `obs`/`act` (row-major), f32 on one thread.
    fn step(
        &self,
        obs: &[f32],
        act: &[f32],
        rng: &mut SplitMix64,
    ) -> candle_core::Result<Transitions> {
        self.step_with(obs, act, rng, Forward::default())
    }
    /// [`Self::step`] with the forward passes run as `how` says.
    fn step_with(
        &self,
        obs: &[f32],
        act: &[f32],
        rng: &mut SplitMix64,
        how: Forward,
    ) -> candle_core::Result<Transitions>;
    /// Weights and biases of the model(s).
    fn parameter_count(&self) -> usize;
    /// The rules of the MDP.
    fn rules(&self) -> &Rules;
}

/// Mean and log-variance rows of `net` (its current values) for `[s, a]`, by the fused
/// forward pass ([`Predictor`]) run as `how` says.
fn gaussian_rows(
    net: &GaussianNet,
    obs: &[f32],
    act: &[f32],
    (d, a): (usize, usize),
    how: Forward,
) -> candle_core::Result<(Vec<f32>, Vec<f32>)> {
    let n = obs.len() / d;
    let mut x = Vec::with_capacity(n * (d + a));
    for (s, act) in obs.chunks_exact(d).zip(act.chunks_exact(a)) {
        x.extend_from_slice(s);
        x.extend_from_slice(act);
    }
    Ok(Predictor::of(net, how.precision)?.predict(&x, how.threads))
}

/// The EMO model: one Gaussian network and the file's rules.
#[derive(Debug, Clone)]
pub struct EmoMdp {
    /// The network (a clone shares its variables: algorithm 4 trains it in place).
    pub net: GaussianNet,
    /// The rules, lambda included.
    pub rules: Rules,
    /// Sample the next state from the Gaussian instead of taking the mean.
    pub stochastic: bool,
    obs_dim: usize,
    act_dim: usize,
}

impl EmoMdp {
    /// The MDP of a network with `rules`.
    pub fn new(
        net: GaussianNet,
        rules: Rules,
        obs_dim: usize,
        act_dim: usize,
        stochastic: bool,
    ) -> EmoMdp {
        EmoMdp { net, rules, stochastic, obs_dim, act_dim }
    }

    /// The MDP of a `.emo` file's dynamics and rules.
    pub fn from_file(
        file: &emo_core::format::EmoFile<'_>,
        stochastic: bool,
    ) -> candle_core::Result<EmoMdp> {
        let d = &file.dynamics;
        Ok(EmoMdp::new(
            GaussianNet::from_file(d, &Device::Cpu)?,
            file.rules,
            usize::from(d.obs_dim),
            usize::from(d.act_dim),
            stochastic,
        ))
    }

    /// The MDP of a `.emo` file's dynamics and rules with lambda set to `lambda` (the file's
    /// own where `None`): what `emo-train policy --lambda` and the pipeline's variants learn in.
    pub fn with_lambda(
        file: &emo_core::format::EmoFile<'_>,
        lambda: Option<f32>,
        stochastic: bool,
    ) -> Result<EmoMdp, PolicyError> {
        let mut mdp = EmoMdp::from_file(file, stochastic)?;
        if let Some(l) = lambda {
            if !(l.is_finite() && l >= 0.0) {
                return Err(PolicyError::Shapes(format!("--lambda {l}: must be finite and >= 0")));
            }
            mdp.rules.penalty.lambda = l;
        }
        Ok(mdp)
    }
}

impl LearnedMdp for EmoMdp {
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn act_dim(&self) -> usize {
        self.act_dim
    }
    fn parameter_count(&self) -> usize {
        self.net.parameter_count()
    }
    fn rules(&self) -> &Rules {
        &self.rules
    }

    fn step_with(
        &self,
        obs: &[f32],
        act: &[f32],
        rng: &mut SplitMix64,
        how: Forward,
    ) -> candle_core::Result<Transitions> {
        let (d, a) = (self.obs_dim, self.act_dim);
        let (means, log_vars) = gaussian_rows(&self.net, obs, act, (d, a), how)?;
        let w = d + 1;
        // As emo_core::Model::sample: every output, the reward's included, is drawn; all the
        // draws first, in row order, so the rows can then be shared by threads.
        let noise: Vec<f32> = match self.stochastic {
            true => (0..means.len()).map(|_| standard_normal(rng)).collect(),
            false => Vec::new(),
        };
        Ok(by_rows(obs.len() / d, how.threads, |rows| {
            let mut out = Transitions::default();
            let (mut next, mut mean) = (vec![0.0f32; d], vec![0.0f32; w]);
            for i in rows {
                mean.copy_from_slice(&means[i * w..(i + 1) * w]);
                let lv = &log_vars[i * w..(i + 1) * w];
                if self.stochastic {
                    for ((m, &l), e) in mean.iter_mut().zip(lv).zip(&noise[i * w..]) {
                        *m += (0.5 * l).exp() * e;
                    }
                }
                for k in 0..d {
                    next[k] = obs[i * d + k] + mean[k];
                }
                let act_i = &act[i * a..(i + 1) * a];
                out.push(&next, Step::from_prediction(&self.rules, mean[d], lv, act_i, &next));
            }
            out
        }))
    }
}

/// `rows(range)` over `0..n` split in two halves on two threads when `threads >= 2` (in one
/// piece otherwise), the pieces' transitions joined in row order: the same rows either way.
fn by_rows(
    n: usize,
    threads: usize,
    rows: impl Fn(std::ops::Range<usize>) -> Transitions + Sync,
) -> Transitions {
    if threads < 2 || n < 2 {
        return rows(0..n);
    }
    let half = n / 2;
    let (mut first, second) = both(true, || rows(0..half), || rows(half..n));
    first.append(second);
    first
}

/// The MOPO baseline: an ensemble of Gaussian networks, a random elite's step, and the
/// largest member uncertainty as the penalty.
///
/// Every network runs once a step, whatever it serves: with OfflineRL-Kit's penalty over the
/// whole ensemble (`penalty_members = "all"`) the elites are among the members the penalty
/// reads, and their forward passes are shared rather than run twice (5 of the 7 members).
#[derive(Debug, Clone)]
pub struct EnsembleMdp {
    /// Every network a step runs; the penalty `max_k u_k` runs over all of them.
    members: Vec<GaussianNet>,
    /// The elites, as indices into `members`, best first: each step's next state and reward
    /// come from one, drawn uniformly.
    elites: Vec<usize>,
    /// Rules: the reward and termination rules, and lambda of `max_k u_k`.
    pub rules: Rules,
    /// Sample the next state and reward from the drawn elite's Gaussian instead of taking its
    /// mean (OfflineRL-Kit's MOPO samples).
    pub stochastic: bool,
    /// Parameters of every trained member (elites and the rest), for the comparison.
    pub trained_parameters: usize,
    obs_dim: usize,
    act_dim: usize,
}

impl EnsembleMdp {
    /// The MDP of `elites` with `rules`: the mean of a drawn elite, the penalty over the
    /// elites. At least one elite, or [`PolicyError::Shapes`].
    pub fn new(
        elites: Vec<GaussianNet>,
        rules: Rules,
        obs_dim: usize,
        act_dim: usize,
        trained_parameters: usize,
    ) -> Result<EnsembleMdp, PolicyError> {
        let every: Vec<usize> = (0..elites.len()).collect();
        EnsembleMdp::with_penalty_over_all(
            elites,
            every,
            rules,
            obs_dim,
            act_dim,
            trained_parameters,
        )
    }

    /// The MDP of a whole ensemble, `members`, whose elites are `elites` (indices into
    /// `members`, best first): a drawn elite's mean, the penalty over every member (the Kit's
    /// `np.amax` over the ensemble). At least one elite and every index a member, or
    /// [`PolicyError::Shapes`].
    pub fn with_penalty_over_all(
        members: Vec<GaussianNet>,
        elites: Vec<usize>,
        rules: Rules,
        obs_dim: usize,
        act_dim: usize,
        trained_parameters: usize,
    ) -> Result<EnsembleMdp, PolicyError> {
        if elites.is_empty() || elites.iter().any(|&k| k >= members.len()) {
            return Err(PolicyError::Shapes(format!(
                "an ensemble MDP needs at least one elite, each one of its {} members: elites {elites:?}",
                members.len()
            )));
        }
        Ok(EnsembleMdp {
            members,
            elites,
            rules,
            stochastic: false,
            trained_parameters,
            obs_dim,
            act_dim,
        })
    }

    /// The networks a step runs (elites and the penalty's members, each once).
    pub fn members(&self) -> &[GaussianNet] {
        &self.members
    }
}

impl LearnedMdp for EnsembleMdp {
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn act_dim(&self) -> usize {
        self.act_dim
    }
    fn parameter_count(&self) -> usize {
        self.trained_parameters
    }
    fn rules(&self) -> &Rules {
        &self.rules
    }

    fn step_with(
        &self,
        obs: &[f32],
        act: &[f32],
        rng: &mut SplitMix64,
        how: Forward,
    ) -> candle_core::Result<Transitions> {
        let (d, a) = (self.obs_dim, self.act_dim);
        let outputs = self
            .members
            .iter()
            .map(|m| gaussian_rows(m, obs, act, (d, a), how))
            .collect::<candle_core::Result<Vec<_>>>()?;
        let w = d + 1;
        // Each row's elite, then (stochastic) its draws, in row order as before, all first.
        let n = obs.len() / d;
        let (mut picks, mut noise) = (Vec::with_capacity(n), Vec::new());
        for _ in 0..n {
            // `new` made `elites` non-empty.
            picks.push(self.elites[(rng.next_u64() % self.elites.len() as u64) as usize]);
            if self.stochastic {
                noise.extend((0..w).map(|_| standard_normal(rng)));
            }
        }
        Ok(by_rows(n, how.threads, |rows| {
            let mut out = Transitions::default();
            let mut next = vec![0.0f32; d];
            let mut mean = vec![0.0f32; w];
            for i in rows {
                let pick = picks[i];
                mean.copy_from_slice(&outputs[pick].0[i * w..(i + 1) * w]);
                if self.stochastic {
                    // As OfflineRL-Kit's EnsembleDynamics.step: every output, the reward's
                    // included.
                    let lv = &outputs[pick].1[i * w..(i + 1) * w];
                    for ((m, &l), e) in mean.iter_mut().zip(lv).zip(&noise[i * w..]) {
                        *m += (0.5 * l).exp() * e;
                    }
                }
                for k in 0..d {
                    next[k] = obs[i * d + k] + mean[k];
                }
                let act_i = &act[i * a..(i + 1) * a];
                // MOPO's penalty: the largest member uncertainty, each u_k by emo-core's rule.
                let u = outputs
                    .iter()
                    .map(|(_, lv)| uncertainty(self.rules.penalty.kind, &lv[i * w..(i + 1) * w]))
                    .fold(f32::NEG_INFINITY, f32::max);
                let r = reward(self.rules.reward, mean[d], act_i);
                let step = Step {
                    reward: r,
                    uncertainty: u,
                    penalised_reward: penalised_reward(r, self.rules.penalty.lambda, u),
                    done: terminated(self.rules.termination, &next),
                };
                out.push(&next, step);
            }
            out
        }))
    }
}
