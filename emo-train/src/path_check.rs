//! `emo-train eval --model-check`: the file's model along its own policy's path in the real
//! simulator (beyond the paper).
//!
//! A policy learnt in a model's MDP earns what the model promises along the states the policy
//! itself visits. `calibrate` measures the model near D and along random actions; this measures
//! it where it matters for the policy: at every real step of the policy's evaluation episodes,
//! the model is asked for the same `(s, a)` and its answer is set against MuJoCo's. Per episode:
//! the return the model's MDP would give those steps (`sum r - lambda u`, and `sum r`), the
//! model's one-step error and `u`, and, where the episode ended by a fall, whether the model's
//! termination rule said so on its own prediction of that step, and how `u` stood in the last
//! steps before it. A model that does not see the fall coming, with a `u` that does not rise
//! before it, is one the policy can exploit.
//!
//! A model that does see the fall can still be given one: SAC raises the *discounted* sum,
//! and at the run's gamma a fast gait that falls can be worth as much as a slower one that
//! never does, where the 1,000-step return tells them apart by a factor of several
//! (docs/results.md, "walker2d: why an agent that the model sees fall still falls"). So each
//! episode also says what its path is worth to the critic at its first state,
//! `sum_t gamma^t (r - lambda u)`, at the gamma the file's policy was trained with.

use emo_core::Model;
use serde::{Deserialize, Serialize};

use crate::eval::EvalError;

/// How many steps before a fall count as "before the fall" in [`EpisodeCheck::u_before_fall`].
pub const BEFORE_FALL: usize = 10;

/// The model along one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeCheck {
    /// Steps.
    pub length: usize,
    /// The simulator's return.
    pub true_return: f64,
    /// `sum r(s, a)` of the model at the same steps.
    pub model_return: f64,
    /// `sum r(s, a) - lambda u(s, a)`: what the policy was trained to raise.
    pub penalised_return: f64,
    /// `sum_t gamma^t (r(s_t, a_t) - lambda u(s_t, a_t))` from the first step, at
    /// [`PathCheck::gamma`]: what this path is worth at its start in the model's MDP (SAC's
    /// entropy term left out). `None` when the file does not say its gamma.
    #[serde(default)]
    pub discounted_penalised_return: Option<f64>,
    /// Mean `u(s, a)` over the steps.
    pub mean_u: f64,
    /// Mean `|| predicted s' - true s' ||` over the steps.
    pub mean_error: f64,
    /// Whether the episode ended by the task's termination (a fall), not the time limit.
    pub fell: bool,
    /// Where it fell: whether the model's rule on its own prediction of the last step said
    /// `done`. `None` when it did not fall.
    pub fall_predicted: Option<bool>,
    /// Steps before the last on which the model said `done` where the simulator went on.
    pub false_ends: usize,
    /// Where it fell: mean `u` over the last [`BEFORE_FALL`] steps.
    pub u_before_fall: Option<f64>,
}

/// The model along every episode, and their means.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathCheck {
    /// The MDP's lambda (the file's rules).
    pub lambda: f64,
    /// The discount the file's policy was trained with (`sac.gamma` of the configuration in its
    /// provenance); `None` when the file does not say (one not written by `emo-train`).
    #[serde(default)]
    pub gamma: Option<f64>,
    /// Each episode.
    pub episodes: Vec<EpisodeCheck>,
    /// Mean model reward a step over all steps.
    pub model_reward_per_step: f64,
    /// Mean simulator reward a step over all steps.
    pub true_reward_per_step: f64,
    /// Mean `u` over all steps.
    pub mean_u: f64,
    /// Mean one-step error over all steps.
    pub mean_error: f64,
    /// Of the episodes that fell, the share whose fall the model's rule predicted (`None`:
    /// none fell).
    pub falls_predicted: Option<f64>,
}

/// One step's figures, as they come.
#[derive(Debug, Clone, Copy)]
struct StepCheck {
    model_reward: f64,
    penalised: f64,
    true_reward: f64,
    u: f64,
    error: f64,
    model_done: bool,
}

/// Gathers [`PathCheck`] step by step: [`PathChecker::step`] after each real step,
/// [`PathChecker::end`] at each episode's end.
#[derive(Debug)]
pub struct PathChecker<'m, 'f> {
    model: &'m Model<'f>,
    lambda: f64,
    gamma: Option<f64>,
    next: Vec<f32>,
    variance: Vec<f32>,
    current: Vec<StepCheck>,
    episodes: Vec<EpisodeCheck>,
}

impl<'m, 'f> PathChecker<'m, 'f> {
    /// A checker of `model` (its rules give lambda, its provenance gamma).
    pub fn new(model: &'m Model<'f>) -> PathChecker<'m, 'f> {
        let d = model.obs_dim();
        PathChecker {
            model,
            lambda: f64::from(model.file().rules.penalty.lambda),
            gamma: trained_gamma(model.file().provenance.config),
            next: vec![0.0; d],
            variance: vec![0.0; d + 1],
            current: Vec::new(),
            episodes: Vec::new(),
        }
    }

    /// The model's answer for the real step `(obs, act) -> (true_next, true_reward)`.
    pub fn step(
        &mut self,
        obs: &[f32],
        act: &[f32],
        true_next: &[f64],
        true_reward: f64,
    ) -> Result<(), EvalError> {
        let step = self
            .model
            .predict(obs, act, &mut self.next, &mut self.variance)
            .map_err(EvalError::Query)?;
        let error = self
            .next
            .iter()
            .zip(true_next)
            .map(|(p, t)| (f64::from(*p) - t).powi(2))
            .sum::<f64>()
            .sqrt();
        let s = StepCheck {
            model_reward: f64::from(step.reward),
            penalised: f64::from(step.penalised_reward),
            true_reward,
            u: f64::from(step.uncertainty),
            error,
            model_done: step.done,
        };
        self.current.push(s);
        Ok(())
    }

    /// Closes the episode whose steps came since the last call; `fell`: it ended by the task's
    /// termination.
    pub fn end(&mut self, fell: bool) {
        let steps = std::mem::take(&mut self.current);
        let n = steps.len().max(1) as f64;
        let sum = |f: fn(&StepCheck) -> f64| steps.iter().map(f).sum::<f64>();
        let last = steps.last().map(|s| s.model_done);
        let tail = &steps[steps.len().saturating_sub(BEFORE_FALL)..];
        let before = steps.len().saturating_sub(1);
        self.episodes.push(EpisodeCheck {
            length: steps.len(),
            true_return: sum(|s| s.true_reward),
            model_return: sum(|s| s.model_reward),
            penalised_return: sum(|s| s.penalised),
            discounted_penalised_return: self.gamma.map(|g| discounted(&steps, g)),
            mean_u: sum(|s| s.u) / n,
            mean_error: sum(|s| s.error) / n,
            fell,
            fall_predicted: if fell { last } else { None },
            false_ends: steps[..before].iter().filter(|s| s.model_done).count(),
            u_before_fall: (fell && !tail.is_empty())
                .then(|| tail.iter().map(|s| s.u).sum::<f64>() / tail.len() as f64),
        });
    }

    /// The figures of every closed episode, and their means over all steps (each episode's
    /// weighted by its length).
    pub fn finish(self) -> PathCheck {
        let e = &self.episodes;
        let n = e.iter().map(|e| e.length).sum::<usize>().max(1) as f64;
        let per_step = |f: fn(&EpisodeCheck) -> f64| e.iter().map(f).sum::<f64>() / n;
        let falls: Vec<bool> = e.iter().filter_map(|e| e.fall_predicted).collect();
        PathCheck {
            lambda: self.lambda,
            gamma: self.gamma,
            model_reward_per_step: per_step(|e| e.model_return),
            true_reward_per_step: per_step(|e| e.true_return),
            mean_u: per_step(|e| e.mean_u * e.length as f64),
            mean_error: per_step(|e| e.mean_error * e.length as f64),
            falls_predicted: (!falls.is_empty())
                .then(|| falls.iter().filter(|&&p| p).count() as f64 / falls.len() as f64),
            episodes: self.episodes,
        }
    }
}

/// `sum_t gamma^t (r_t - lambda u_t)` over the steps, from the first.
fn discounted(steps: &[StepCheck], gamma: f64) -> f64 {
    let mut weight = 1.0;
    let mut sum = 0.0;
    for s in steps {
        sum += weight * s.penalised;
        weight *= gamma;
    }
    sum
}

/// `sac.gamma` of a resolved training configuration (TOML), where it is one in (0, 1).
/// Anything else (no configuration, one from another program, a gamma out of range) is
/// `None`: the check then leaves the discounted figures out rather than guess a discount.
pub fn trained_gamma(config: &str) -> Option<f64> {
    let table: toml::Table = toml::from_str(config).ok()?;
    let gamma = table.get("sac")?.get("gamma")?.as_float()?;
    (gamma > 0.0 && gamma < 1.0).then_some(gamma)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gamma_is_read_from_the_training_configuration_only_where_it_is_one() {
        assert_eq!(trained_gamma("[sac]\ngamma = 0.995\n"), Some(0.995));
        assert_eq!(trained_gamma("seed = 1\n[sac]\nhidden = [256, 256]\ngamma = 0.9"), Some(0.9));
        for no in [
            "",
            "not toml [",
            "[sac]\nhidden = [8]",
            "[sac]\ngamma = 1.0",
            "[sac]\ngamma = \"0.9\"",
            "gamma = 0.9",
        ] {
            assert_eq!(trained_gamma(no), None, "{no:?}");
        }
    }

    #[test]
    fn a_path_is_worth_its_discounted_penalised_rewards() {
        let step = |penalised| StepCheck {
            model_reward: 0.0,
            penalised,
            true_reward: 0.0,
            u: 0.0,
            error: 0.0,
            model_done: false,
        };
        let steps = [step(1.0), step(2.0), step(-4.0)];
        assert!((discounted(&steps, 0.5) - (1.0 + 1.0 - 1.0)).abs() < 1e-12);
        assert_eq!(discounted(&[], 0.9), 0.0);
        // A constant r for T steps: r (1 - gamma^T) / (1 - gamma).
        let long = vec![step(2.77); 265];
        let closed = 2.77 * (1.0 - 0.99f64.powi(265)) / 0.01;
        assert!((discounted(&long, 0.99) - closed).abs() < 1e-9 * closed);
    }
}
