//! The three MuJoCo tasks of D4RL: their reward and termination rules, defined once.
//!
//! These are Gymnasium's v4 definitions, which D4RL's data was made with
//! (docs/reference.md, sections 3 and 4). The trainer computes its velocity
//! targets with [`Task::velocity`] and the learned MDP turns predictions back into rewards with
//! [`Task::reward`]: one formula, two directions, no second copy anywhere.

use serde::{Deserialize, Serialize};

/// A D4RL MuJoCo locomotion task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Task {
    /// HalfCheetah-v4: obs 17, act 6, never terminates.
    HalfCheetah,
    /// Hopper-v4: obs 11, act 3.
    Hopper,
    /// Walker2d-v4: obs 17, act 6.
    Walker2d,
}

impl Task {
    /// Every task, in a fixed order.
    pub const ALL: [Task; 3] = [Task::HalfCheetah, Task::Hopper, Task::Walker2d];

    /// The lower-case name used in dataset names and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Task::HalfCheetah => "halfcheetah",
            Task::Hopper => "hopper",
            Task::Walker2d => "walker2d",
        }
    }

    /// Parses [`Task::name`].
    pub fn from_name(name: &str) -> Option<Task> {
        Task::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Observation size.
    pub const fn obs_dim(self) -> usize {
        match self {
            Task::HalfCheetah | Task::Walker2d => 17,
            Task::Hopper => 11,
        }
    }

    /// Action size.
    pub const fn act_dim(self) -> usize {
        match self {
            Task::HalfCheetah | Task::Walker2d => 6,
            Task::Hopper => 3,
        }
    }

    /// The weight `c` of the control cost `c * |a|^2`.
    pub const fn ctrl_cost_weight(self) -> f32 {
        match self {
            Task::HalfCheetah => 0.1,
            Task::Hopper | Task::Walker2d => 1e-3,
        }
    }

    /// The reward paid on every step (v4 pays it on the terminal step too).
    pub const fn healthy_reward(self) -> f32 {
        match self {
            Task::HalfCheetah => 0.0,
            Task::Hopper | Task::Walker2d => 1.0,
        }
    }

    /// The reward of a step with forward velocity `v` and action `a`:
    /// `v - c * |a|^2 + healthy_reward`.
    pub fn reward(self, velocity: f32, act: &[f32]) -> f32 {
        velocity - self.ctrl_cost(act) + self.healthy_reward()
    }

    /// The inverse of [`Task::reward`]: the forward velocity of a step that paid `reward`.
    pub fn velocity(self, reward: f32, act: &[f32]) -> f32 {
        reward + self.ctrl_cost(act) - self.healthy_reward()
    }

    fn ctrl_cost(self, act: &[f32]) -> f32 {
        self.ctrl_cost_weight() * act.iter().map(|a| a * a).sum::<f32>()
    }

    /// Whether the real task ends episodes on its own: hopper and walker2d fall; halfcheetah
    /// never ends (Gymnasium's v4 has no terminal state), so its [`Task::terminated`] is only a
    /// guard against a model that blew up, and policy learning treats it as a cut, not an end
    /// with no future (`emo-train`'s rollouts).
    pub fn ends_episodes(self) -> bool {
        !matches!(self, Task::HalfCheetah)
    }

    /// Whether the episode ends in `next_obs` (the model-rollout form of the v4 rules).
    ///
    /// Every comparison is written so that NaN makes the state unhealthy.
    /// - hopper: healthy while every `|obs[1..]| < 100`, `height > 0.7` and `|angle| < 0.2`.
    ///   (MOPO's code tests `abs(x < 100)`, one-sided by a misplaced `abs`; Gymnasium tests both
    ///   sides, and so do we.)
    /// - walker2d: healthy while every `|obs| < 100`, `0.8 < height < 2.0`, `-1 < angle < 1`.
    /// - halfcheetah: ends only on a blow-up, some `|obs| >= 100` or a non-finite value.
    pub fn terminated(self, next_obs: &[f32]) -> bool {
        let height = next_obs.first().copied().unwrap_or(f32::NAN);
        let angle = next_obs.get(1).copied().unwrap_or(f32::NAN);
        let healthy = match self {
            Task::HalfCheetah => all_below(next_obs, 100.0),
            Task::Hopper => {
                all_below(next_obs.get(1..).unwrap_or(&[]), 100.0)
                    && height.is_finite()
                    && height > 0.7
                    && angle.abs() < 0.2
            }
            Task::Walker2d => {
                all_below(next_obs, 100.0)
                    && height > 0.8
                    && height < 2.0
                    && angle > -1.0
                    && angle < 1.0
            }
        };
        !healthy
    }
}

/// Every `|x_i| < limit` (false on NaN).
pub(crate) fn all_below(xs: &[f32], limit: f32) -> bool {
    xs.iter().all(|x| x.abs() < limit)
}
