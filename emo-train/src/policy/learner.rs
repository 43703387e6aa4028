//! Algorithm 5: SAC on model rollouts in the pessimistic MDP.
//!
//! Every `rollout_every` updates, a round: `b` start states drawn from D, `h` steps with the
//! current policy's stochastic actions in the learned MDP, every live transition into the
//! model buffer (which keeps `retain_rounds` rounds: its capacity is `retain_rounds * b * h`),
//! branches ending where the rules say done or a prediction is not finite. Each update's batch
//! is drawn from the model buffer, with a `real_ratio` share from D. Every `eval_every` epochs
//! the deterministic policy runs in the real environment; the score is the mean of the last
//! `score_last` evaluations.

use candle_core::Device;
use emo_core::rng::Rng;
use emo_core::SplitMix64;
use emo_env::Env;
use serde::{Deserialize, Serialize};

use super::mdp::LearnedMdp;
use crate::config::{PolicyConfig, SacConfig};
use crate::curve::EvalPoint;
use crate::dataset::Dataset;
use crate::model::train::Observer;
use crate::sac::online::{evaluate_sac, OnlineError};
use crate::sac::replay::Rows;
use crate::sac::{ReplayBuffer, Sac, UpdateMetrics};

/// Where policy learning is, for reports and checkpoints.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// Epochs done.
    pub epoch: usize,
    /// Rollout rounds done.
    pub rounds: usize,
    /// The random stream.
    pub rng: u64,
    /// Evaluations.
    pub curve: Vec<EvalPoint>,
    /// Mean `u` and penalised reward of the last round's transitions.
    pub last_round: Option<RoundStats>,
    /// Algorithm 4's progress: alternation rounds and model steps done, the regulariser's
    /// Adam step count and pool refreshes.
    pub informed: Option<InformedProgress>,
}

/// Where algorithm 4's alternation is.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct InformedProgress {
    /// Alternation rounds done.
    pub rounds: usize,
    /// Regularisation steps done.
    pub model_steps: usize,
    /// The regulariser's Adam steps.
    pub adam_t: usize,
}

/// What one rollout round produced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RoundStats {
    /// Transitions added.
    pub transitions: usize,
    /// Mean `u(s, a)`.
    pub mean_uncertainty: f64,
    /// Mean `r - lambda u`.
    pub mean_penalised_reward: f64,
    /// Mean `r`.
    pub mean_reward: f64,
    /// Share of branches alive after the last step.
    pub alive: f64,
}

/// The learner: the agent, the model buffer, D's rows, and the state.
#[derive(Debug)]
pub struct Learner {
    /// The agent.
    pub sac: Sac,
    /// Model rollouts (the retention window).
    pub model_buffer: ReplayBuffer,
    /// D as transitions (start states, and the real-data share).
    pub real: ReplayBuffer,
    /// Progress.
    pub state: LearnerState,
    cfg: PolicyConfig,
    dev: Device,
}

impl Learner {
    /// A fresh agent for `ds`'s shapes and the action box `[low, high]`.
    pub fn new(
        ds: &Dataset,
        low: &[f32],
        high: &[f32],
        sac: &SacConfig,
        cfg: &PolicyConfig,
        seed: u64,
    ) -> candle_core::Result<Learner> {
        let (d, a) = (ds.obs_dim, ds.act_dim);
        let agent = Sac::new(d, low, high, sac, &mut SplitMix64::new(seed))?;
        let mut real = ReplayBuffer::new(d, a, ds.len());
        for i in 0..ds.len() {
            real.push(ds.obs(i), ds.act(i), ds.rewards[i], ds.next_obs(i), ds.terminals[i]);
        }
        let capacity = cfg.retain_rounds * cfg.rollout_starts * cfg.horizon;
        Ok(Learner {
            sac: agent,
            model_buffer: ReplayBuffer::new(d, a, capacity),
            real,
            state: LearnerState { rng: seed ^ 0x5ac0_5ac0, ..LearnerState::default() },
            cfg: cfg.clone(),
            dev: Device::Cpu,
        })
    }

    /// One rollout round in `mdp` with the current policy.
    pub fn rollout_round(
        &mut self,
        mdp: &dyn LearnedMdp,
        rng: &mut SplitMix64,
    ) -> Result<RoundStats, OnlineError> {
        let (d, a) = (mdp.obs_dim(), mdp.act_dim());
        let b = self.cfg.rollout_starts;
        let mut states = Vec::with_capacity(b * d);
        for _ in 0..b {
            let i = (rng.next_u64() % self.real.len() as u64) as usize;
            states.extend_from_slice(self.real.row(i).0);
        }
        let mut stats = RoundStats::default();
        let (mut u_sum, mut pr_sum, mut r_sum) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..self.cfg.horizon {
            let n = states.len() / d;
            if n == 0 {
                break;
            }
            let actions = self.sac.actor.act(&states, n, true, rng)?;
            let t = mdp.step(&states, &actions, rng)?;
            let mut alive = Vec::with_capacity(states.len());
            for i in 0..n {
                if !t.finite[i] {
                    continue;
                }
                let next = &t.next_obs[i * d..(i + 1) * d];
                self.model_buffer.push(
                    &states[i * d..(i + 1) * d],
                    &actions[i * a..(i + 1) * a],
                    t.penalised_reward[i],
                    next,
                    t.done[i],
                );
                stats.transitions += 1;
                u_sum += f64::from(t.uncertainty[i]);
                pr_sum += f64::from(t.penalised_reward[i]);
                r_sum += f64::from(t.reward[i]);
                if !t.done[i] {
                    alive.extend_from_slice(next);
                }
            }
            states = alive;
        }
        let n = stats.transitions.max(1) as f64;
        (stats.mean_uncertainty, stats.mean_penalised_reward, stats.mean_reward) =
            (u_sum / n, pr_sum / n, r_sum / n);
        stats.alive = (states.len() / d) as f64 / b as f64;
        self.state.rounds += 1;
        self.state.last_round = Some(stats);
        Ok(stats)
    }

    /// One SAC update on a batch from the model buffer (and D, at the real ratio).
    pub fn update(&mut self, rng: &mut SplitMix64) -> Result<UpdateMetrics, OnlineError> {
        let n = self.sac.batch_size();
        let n_real = (n as f64 * self.cfg.real_ratio).round() as usize;
        let mut rows = Rows::default();
        self.real.sample_into(n_real, rng, &mut rows);
        self.model_buffer.sample_into(n - n_real, rng, &mut rows);
        let (d, a) = self.real.dims();
        Ok(self.sac.update(&rows.into_batch(d, a, &self.dev)?, rng)?)
    }

    /// Runs epochs until `until` (at most `cfg.epochs`) in `mdp`, evaluating in `env`; `after`
    /// is called after every epoch (checkpoints go there).
    pub fn run_epochs(
        &mut self,
        until: usize,
        mdp: &dyn LearnedMdp,
        env: &mut dyn Env,
        observer: &mut dyn Observer,
        after: &mut dyn FnMut(&Learner) -> Result<(), OnlineError>,
    ) -> Result<(), OnlineError> {
        let mut rng = SplitMix64::new(self.state.rng);
        while self.state.epoch < until.min(self.cfg.epochs) {
            self.sac.schedule_actor_lr(self.state.epoch, self.cfg.epochs);
            let mut last = UpdateMetrics::default();
            for _ in 0..self.cfg.steps_per_epoch {
                if self.sac.updates.is_multiple_of(self.cfg.rollout_every)
                    || self.model_buffer.is_empty()
                {
                    self.rollout_round(mdp, &mut rng)?;
                }
                last = self.update(&mut rng)?;
                observer.advance(1);
            }
            self.state.epoch += 1;
            let mut record = serde_json::json!({"phase": "policy", "epoch": self.state.epoch, "updates": self.sac.updates, "sac": last, "round": self.state.last_round});
            if self.state.epoch.is_multiple_of(self.cfg.eval_every)
                || self.state.epoch == self.cfg.epochs
            {
                let point = evaluate_sac(&self.sac, env, self.cfg.eval_episodes, self.sac.updates)?;
                record["eval"] = serde_json::to_value(point).unwrap_or_default();
                observer.message(&format!(
                    "epoch {}: return {:.1} +- {:.1}{}",
                    self.state.epoch,
                    point.return_mean,
                    point.return_std,
                    point.score.map(|s| format!(", score {s:.1}")).unwrap_or_default()
                ));
                self.state.curve.push(point);
            }
            observer.record(&record);
            self.state.rng = rng.state();
            after(self)?;
        }
        Ok(())
    }
}
