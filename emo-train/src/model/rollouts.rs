//! Algorithm 1: model rollouts with an exploration policy `pi_e`.
//!
//! `b` start states are drawn from the training rows; for `h` steps the policy picks actions
//! and the current model's *mean* gives the next state (the paper's `T_mu`). Branches end where
//! the termination rule of the model file says so (`emo_core::pessimistic_mdp::terminated`,
//! the one definition) or where the prediction is not finite. What the regularisation needs is
//! the visited inputs `(s_j, a_j)`: the pool `L2` is computed on.

use candle_core::Tensor;
use emo_core::format::TerminationRule;
use emo_core::rng::{uniform_open0, Rng};
use emo_core::SplitMix64;

use super::data::{sample_rows, TrainingData};
use super::network::GaussianNet;

/// `pi_e`: actions for a batch of states.
pub trait ExplorationPolicy {
    /// Writes one action per state (`states` row-major, `obs_dim` wide) into `actions`.
    fn actions(
        &mut self,
        states: &[f32],
        obs_dim: usize,
        actions: &mut [f32],
        rng: &mut SplitMix64,
    ) -> candle_core::Result<()>;
}

/// The paper's default `pi_e`: uniform in the action box.
#[derive(Debug, Clone)]
pub struct UniformPolicy {
    /// Lower bound per action dimension.
    pub low: Vec<f32>,
    /// Upper bound per action dimension.
    pub high: Vec<f32>,
}

impl UniformPolicy {
    /// The box `[-1, 1]^act_dim` of the D4RL MuJoCo tasks.
    pub fn unit_box(act_dim: usize) -> Self {
        UniformPolicy { low: vec![-1.0; act_dim], high: vec![1.0; act_dim] }
    }
}

impl ExplorationPolicy for UniformPolicy {
    fn actions(
        &mut self,
        _states: &[f32],
        _obs_dim: usize,
        actions: &mut [f32],
        rng: &mut SplitMix64,
    ) -> candle_core::Result<()> {
        let a = self.low.len();
        for (k, x) in actions.iter_mut().enumerate() {
            let (lo, hi) = (self.low[k % a], self.high[k % a]);
            *x = lo + (hi - lo) * uniform_open0(rng);
        }
        Ok(())
    }
}

/// Algorithm 4's `pi_e`: the current SAC policy's stochastic actions.
impl ExplorationPolicy for crate::sac::actor::Actor {
    fn actions(
        &mut self,
        states: &[f32],
        obs_dim: usize,
        actions: &mut [f32],
        rng: &mut SplitMix64,
    ) -> candle_core::Result<()> {
        let n = states.len() / obs_dim.max(1);
        actions.copy_from_slice(&self.act(states, n, true, rng)?);
        Ok(())
    }
}

/// The inputs `(s, a)` visited by a batch of rollouts, row-major, `in_dim` wide.
#[derive(Debug, Clone, Default)]
pub struct RolloutPool {
    /// `[s, a]` per visited step.
    pub inputs: Vec<f32>,
    /// Rows in `inputs`.
    pub rows: usize,
    /// Branches still alive after each step.
    pub alive: Vec<usize>,
}

/// Runs `starts` rollouts of `horizon` steps with `policy` in the current model.
pub fn rollouts(
    net: &GaussianNet,
    data: &TrainingData,
    starts: usize,
    horizon: usize,
    policy: &mut dyn ExplorationPolicy,
    termination: TerminationRule,
    rng: &mut SplitMix64,
) -> candle_core::Result<RolloutPool> {
    let (d, a) = (data.obs_dim, data.act_dim);
    let dev = net.input_mean.device();
    let mut states: Vec<f32> = sample_rows(&data.train, starts, rng)
        .iter()
        .flat_map(|&r| data.state(r).to_vec())
        .collect();
    let mut pool = RolloutPool::default();
    for _ in 0..horizon {
        let n = states.len() / d;
        if n == 0 {
            break;
        }
        let mut actions = vec![0.0f32; n * a];
        policy.actions(&states, d, &mut actions, rng)?;
        let mut x = Vec::with_capacity(n * (d + a));
        for i in 0..n {
            x.extend_from_slice(&states[i * d..(i + 1) * d]);
            x.extend_from_slice(&actions[i * a..(i + 1) * a]);
        }
        let (mean, _) = net.forward(&Tensor::from_slice(&x, (n, d + a), dev)?)?;
        let mean = mean.flatten_all()?.to_vec1::<f32>()?;
        pool.inputs.extend_from_slice(&x);
        pool.rows += n;
        let mut next = Vec::with_capacity(states.len());
        for i in 0..n {
            let s2: Vec<f32> = (0..d).map(|k| states[i * d + k] + mean[i * (d + 1) + k]).collect();
            if s2.iter().all(|v| v.is_finite())
                && !emo_core::pessimistic_mdp::terminated(termination, &s2)
            {
                next.extend_from_slice(&s2);
            }
        }
        states = next;
        pool.alive.push(states.len() / d);
    }
    Ok(pool)
}

/// `n` rows drawn uniformly from the pool, row-major.
pub fn sample_pool(pool: &RolloutPool, in_dim: usize, n: usize, rng: &mut SplitMix64) -> Vec<f32> {
    let mut x = Vec::with_capacity(n * in_dim);
    for _ in 0..n {
        let r = (rng.next_u64() % pool.rows as u64) as usize;
        x.extend_from_slice(&pool.inputs[r * in_dim..(r + 1) * in_dim]);
    }
    x
}
