//! The pessimistic MDP of algorithm 3: penalty, reward and termination, defined once.
//!
//! `u(s, a)` is computed from the bounded log-variance of all `d + 1` outputs (reward included,
//! as MOPO does); the penalised reward is `r~ = r - lambda * u`. The trainer's batched rollouts
//! are tested against these functions, so the MDP a policy is trained in is the one it is
//! deployed with.

use crate::format::{PenaltyKind, RewardRule, Rules, TerminationRule};
use crate::task::all_below;

/// `u(s, a)` from the log-variance of every output.
///
/// - trace: `sqrt(sum_i exp(lv_i))`
/// - det: `sqrt(prod_i exp(lv_i)) = exp(0.5 * sum_i lv_i)`, in log space so it neither
///   underflows nor overflows before the final `exp`.
pub fn uncertainty(kind: PenaltyKind, log_var: &[f32]) -> f32 {
    match kind {
        PenaltyKind::Trace => libm::sqrtf(log_var.iter().map(|&lv| libm::expf(lv)).sum::<f32>()),
        PenaltyKind::Det => libm::expf(log_sqrt_det(log_var)),
    }
}

/// `ln sqrt(det Sigma) = 0.5 * sum_i lv_i`, the det penalty before its `exp`: what a report
/// averages in f64 where `sqrt(det Sigma)` of many small variances is below f32's range.
pub fn log_sqrt_det(log_var: &[f32]) -> f32 {
    0.5 * log_var.iter().sum::<f32>()
}

/// `r~ = r - lambda * u`.
pub fn penalised_reward(reward: f32, lambda: f32, uncertainty: f32) -> f32 {
    reward - lambda * uncertainty
}

/// The reward of a predicted step whose last mean output is `y`.
pub fn reward(rule: RewardRule, y: f32, act: &[f32]) -> f32 {
    match rule {
        RewardRule::Learned => y,
        RewardRule::Velocity(task) => task.reward(y, act),
    }
}

/// Whether a predicted step ends the episode.
pub fn terminated(rule: TerminationRule, next_obs: &[f32]) -> bool {
    match rule {
        TerminationRule::Task(task) => task.terminated(next_obs),
        TerminationRule::Generic { max_abs } => !all_below(next_obs, max_abs),
    }
}

/// One step of the pessimistic MDP, the part that is not a vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// `r(s, a)`: the learned reward, or the task's reward of the predicted velocity.
    pub reward: f32,
    /// `u(s, a)`.
    pub uncertainty: f32,
    /// `r(s, a) - lambda * u(s, a)`.
    pub penalised_reward: f32,
    /// The termination rule on the next observation.
    pub done: bool,
}

impl Step {
    /// Applies `rules` to a predicted step: `y` is the last mean output, `log_var` the bounded
    /// log-variance of every output, `next_obs` the next observation.
    pub fn from_prediction(
        rules: &Rules,
        y: f32,
        log_var: &[f32],
        act: &[f32],
        next_obs: &[f32],
    ) -> Step {
        let reward = reward(rules.reward, y, act);
        let uncertainty = uncertainty(rules.penalty.kind, log_var);
        Step {
            reward,
            uncertainty,
            penalised_reward: penalised_reward(reward, rules.penalty.lambda, uncertainty),
            done: terminated(rules.termination, next_obs),
        }
    }
}
