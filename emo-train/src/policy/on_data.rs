//! The pessimistic MDP on the data's own steps, checked before policy learning starts.
//!
//! Where episodes can end (hopper's and walker2d's termination rules), `r - lambda u` below 0
//! on the data makes ending an episode worth as much as living: SAC then learns to fall, and no
//! amount of training recovers it (walker2d-medium-s1 at lambda 2.5, docs/results.md). Whether
//! that happens depends on lambda *and* on the model's `u` on D, which differs by a factor of 10
//! between tasks (0.14 on hopper-medium, 1.25 on walker2d-medium), so no lambda is safe for
//! every model. This module measures it on a sample of D's own `(s, a)` and says so before the
//! hours of SAC, with the lambda below which living is worth more.

use emo_core::SplitMix64;
use serde::{Deserialize, Serialize};

use super::learner::ends_episodes;
use super::mdp::LearnedMdp;
use crate::dataset::Dataset;

/// At most this many rows of D are stepped: evenly spaced, enough for a mean to two digits.
pub const SAMPLE_ROWS: usize = 5_000;

/// Means of the MDP's step on D's own `(s, a)` rows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OnData {
    /// Rows stepped.
    pub rows: usize,
    /// Mean `r(s, a)` (the MDP's reward rule, not the file's rewards).
    pub reward: f64,
    /// Mean `u(s, a)`.
    pub uncertainty: f64,
    /// Mean `r(s, a) - lambda u(s, a)`.
    pub penalised_reward: f64,
    /// Whether the MDP's termination rule can end an episode (a task's rule other than
    /// halfcheetah's, which never does).
    pub ends_episodes: bool,
}

impl OnData {
    /// The lambda at which the mean penalised reward on D is 0: `mean r / mean u` (none where
    /// `u` is 0 or the reward is not positive, as no lambda then makes living pay).
    pub fn break_even_lambda(&self) -> Option<f64> {
        (self.uncertainty > 0.0 && self.reward > 0.0).then(|| self.reward / self.uncertainty)
    }

    /// Whether SAC is paid to end episodes: the task can end them and living on D's own steps
    /// earns less than 0.
    pub fn pays_to_end_episodes(&self) -> bool {
        self.ends_episodes && self.penalised_reward < 0.0
    }

    /// One line for the log; a warning where [`Self::pays_to_end_episodes`].
    pub fn describe(&self, lambda: f32) -> String {
        let mut line = format!(
            "the pessimistic MDP on D's own steps ({} rows): r {:.3}, u {:.3}, r - lambda u {:.3} (lambda {lambda})",
            self.rows, self.reward, self.uncertainty, self.penalised_reward
        );
        if self.pays_to_end_episodes() {
            line.push_str(
                "\nwarning: below 0 where episodes can end, ending one early pays as well as \
                 living, and SAC tends to learn to fall",
            );
            match self.break_even_lambda() {
                Some(l) => line.push_str(&format!("; lambda below {l:.2} keeps living worth more")),
                None => line.push_str("; the reward on D is not positive at any lambda"),
            }
        }
        line
    }
}

/// Steps `mdp` on up to [`SAMPLE_ROWS`] evenly spaced rows of `ds` and averages what it says.
/// `None` for an empty dataset.
pub fn on_data(
    mdp: &dyn LearnedMdp,
    ds: &Dataset,
    seed: u64,
) -> candle_core::Result<Option<OnData>> {
    let n = ds.len();
    if n == 0 {
        return Ok(None);
    }
    let rows = n.min(SAMPLE_ROWS);
    let mut obs = Vec::with_capacity(rows * ds.obs_dim);
    let mut act = Vec::with_capacity(rows * ds.act_dim);
    for k in 0..rows {
        // Evenly spaced over the whole file, so every part of the collection is in the sample.
        let i = k * n / rows;
        obs.extend_from_slice(ds.obs(i));
        act.extend_from_slice(ds.act(i));
    }
    let step = mdp.step(&obs, &act, &mut SplitMix64::new(seed))?;
    let kept: Vec<usize> = (0..rows).filter(|&i| step.finite[i]).collect();
    if kept.is_empty() {
        return Ok(None);
    }
    let mean = |v: &[f32]| kept.iter().map(|&i| f64::from(v[i])).sum::<f64>() / kept.len() as f64;
    Ok(Some(OnData {
        rows: kept.len(),
        reward: mean(&step.reward),
        uncertainty: mean(&step.uncertainty),
        penalised_reward: mean(&step.penalised_reward),
        ends_episodes: ends_episodes(mdp.rules().termination),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::mdp::{Forward, Transitions};
    use emo_core::format::{Penalty, PenaltyKind, RewardRule, Rules, TerminationRule};
    use emo_core::Task;

    /// r = obs[0], u = 1, lambda 2; a row with obs[0] = 7 is not finite.
    struct Linear(Rules);

    impl LearnedMdp for Linear {
        fn obs_dim(&self) -> usize {
            1
        }
        fn act_dim(&self) -> usize {
            1
        }
        fn step_with(
            &self,
            obs: &[f32],
            _act: &[f32],
            _rng: &mut SplitMix64,
            _how: Forward,
        ) -> candle_core::Result<Transitions> {
            let finite: Vec<bool> = obs.iter().map(|&x| x != 7.0).collect();
            let reward: Vec<f32> =
                obs.iter().map(|&x| if x == 7.0 { f32::NAN } else { x }).collect();
            Ok(Transitions {
                next_obs: obs.to_vec(),
                penalised_reward: reward.iter().map(|r| r - 2.0).collect(),
                uncertainty: vec![1.0; obs.len()],
                reward,
                done: finite.iter().map(|f| !f).collect(),
                finite,
            })
        }
        fn parameter_count(&self) -> usize {
            0
        }
        fn rules(&self) -> &Rules {
            &self.0
        }
    }

    fn dataset(obs: Vec<f32>) -> Dataset {
        let n = obs.len();
        Dataset::in_memory("on-data", (1, 1), obs.clone(), vec![0.0; n], vec![0.0; n], obs)
    }

    fn rules(task: Task) -> Rules {
        Rules {
            penalty: Penalty { kind: PenaltyKind::Trace, lambda: 2.0 },
            reward: RewardRule::Learned,
            termination: TerminationRule::Task(task),
        }
    }

    #[test]
    fn the_means_are_over_evenly_spaced_finite_rows_with_the_rules_termination() {
        // 0, 1, ..., 9 with 7 not finite: the mean of the other nine is 38 / 9.
        let ds = dataset((0..10).map(|i| i as f32).collect());
        let m = on_data(&Linear(rules(Task::Hopper)), &ds, 1).unwrap().unwrap();
        assert_eq!(m.rows, 9);
        assert!((m.reward - 38.0 / 9.0).abs() < 1e-9, "{m:?}");
        assert!((m.penalised_reward - (38.0 / 9.0 - 2.0)).abs() < 1e-9, "{m:?}");
        assert_eq!(m.uncertainty, 1.0);
        assert!(m.ends_episodes);
        let cheetah = on_data(&Linear(rules(Task::HalfCheetah)), &ds, 1).unwrap().unwrap();
        assert!(!cheetah.ends_episodes);
        // A file twice the sample: every second row, over all of it (a prefix's mean would be
        // half as large).
        let big = dataset((0..2 * SAMPLE_ROWS).map(|i| i as f32 + 10.0).collect());
        let m = on_data(&Linear(rules(Task::Hopper)), &big, 1).unwrap().unwrap();
        assert_eq!(m.rows, SAMPLE_ROWS);
        let want =
            (0..SAMPLE_ROWS).map(|k| (2 * k) as f64 + 10.0).sum::<f64>() / SAMPLE_ROWS as f64;
        assert!((m.reward - want).abs() < 1e-6, "{} vs {want}", m.reward);
        assert!(on_data(&Linear(rules(Task::Hopper)), &dataset(vec![]), 1).unwrap().is_none());
    }

    fn measured(reward: f64, uncertainty: f64, lambda: f64, ends_episodes: bool) -> OnData {
        OnData {
            rows: 100,
            reward,
            uncertainty,
            penalised_reward: reward - lambda * uncertainty,
            ends_episodes,
        }
    }

    #[test]
    fn walker2d_at_lambda_2_5_is_warned_with_the_break_even_lambda() {
        // Session 10's walker2d-medium-s1 model: r 2.13, u 1.25 on D.
        let m = measured(2.13, 1.25, 2.5, true);
        assert!(m.pays_to_end_episodes());
        assert!((m.break_even_lambda().unwrap() - 1.704).abs() < 1e-3);
        let line = m.describe(2.5);
        assert!(line.contains("warning:"), "{line}");
        assert!(line.contains("lambda below 1.70"), "{line}");
    }

    #[test]
    fn a_positive_penalised_reward_or_a_task_that_never_ends_is_not_warned() {
        assert!(!measured(2.13, 1.25, 1.0, true).pays_to_end_episodes());
        // halfcheetah: nothing ends, so a negative r - lambda u only shifts every value.
        let cheetah = measured(2.0, 1.15, 2.5, false);
        assert!(!cheetah.pays_to_end_episodes());
        assert!(!cheetah.describe(2.5).contains("warning"));
    }

    #[test]
    fn no_break_even_lambda_without_a_positive_reward_or_any_uncertainty() {
        assert_eq!(measured(-1.0, 1.0, 1.0, true).break_even_lambda(), None);
        assert_eq!(measured(1.0, 0.0, 1.0, true).break_even_lambda(), None);
        let line = measured(-1.0, 1.0, 1.0, true).describe(1.0);
        assert!(line.contains("not positive at any lambda"), "{line}");
    }
}
