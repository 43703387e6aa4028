//! The D4RL normalised score: `100 * (return - random) / (expert - random)`, with the reference
//! returns of D4RL's `infos.py` (v2 reuses v0's; docs/reference.md section 1).

use emo_core::format::{RewardRule, Rules, TerminationRule};
use emo_core::Task;

/// `(random, expert)` reference returns of a task.
pub const fn reference_returns(task: Task) -> (f64, f64) {
    match task {
        Task::HalfCheetah => (-280.178953, 12135.0),
        Task::Hopper => (-20.272305, 3234.3),
        Task::Walker2d => (1.629008, 4592.3),
    }
}

/// The normalised score of an undiscounted episode return.
pub fn normalised_score(task: Task, episode_return: f64) -> f64 {
    let (lo, hi) = reference_returns(task);
    100.0 * (episode_return - lo) / (hi - lo)
}

/// The task a file name names (`walker2d-medium-s1.hdf5`: walker2d), whatever its shapes.
pub fn task_named(file_name: &str) -> Option<Task> {
    let name = file_name.to_lowercase();
    Task::ALL.into_iter().find(|t| name.contains(t.name()))
}

/// The task a dataset file is of: named in its file name, else implied by unambiguous shapes
/// (hopper is the only task with obs 11, act 3).
pub fn task_of(file_name: &str, obs_dim: usize, act_dim: usize) -> Option<Task> {
    task_named(file_name)
        .filter(|t| (t.obs_dim(), t.act_dim()) == (obs_dim, act_dim))
        .or_else(|| (obs_dim, act_dim).eq(&(11, 3)).then_some(Task::Hopper))
}

/// A model, agent or config made for one task, used with another task's environment.
/// halfcheetah and walker2d share their shapes (obs 17, act 6), so shape checks let a walker2d
/// agent run in HalfCheetah: it would learn or score nonsense without a word.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("made for {}, but {env} is {}", .made_for.name(), self.env_is())]
pub struct WrongTask {
    /// The task the file's rules (or the config's `mdp.task`) name.
    pub made_for: Task,
    /// The environment's name.
    pub env: String,
    /// The environment's task, if it is one.
    pub env_task: Option<Task>,
}

impl WrongTask {
    /// What the environment is: its task's name, or "no D4RL task".
    pub fn env_is(&self) -> &'static str {
        self.env_task.map_or("no D4RL task", Task::name)
    }
}

/// The task `rules` were made for: their termination's, else their reward's; none for a
/// generic file (a learned reward and the generic termination).
pub fn task_of_rules(rules: &Rules) -> Option<Task> {
    match (rules.termination, rules.reward) {
        (TerminationRule::Task(t), _) | (_, RewardRule::Velocity(t)) => Some(t),
        (TerminationRule::Generic { .. }, RewardRule::Learned) => None,
    }
}

/// Refuses `made_for` (a task, or none for a generic model) with an environment of another
/// task: the one rule `eval`, `policy`, `calibrate`, `pipeline` and `collect` check before they
/// start.
pub fn check_task(made_for: Option<Task>, env: &dyn emo_env::Env) -> Result<(), WrongTask> {
    mismatch(made_for, env.name(), env.obs_dim(), env.act_dim())
}

/// [`check_task`] for a file's rules ([`task_of_rules`]).
pub fn check_rules(rules: &Rules, env: &dyn emo_env::Env) -> Result<(), WrongTask> {
    check_task(task_of_rules(rules), env)
}

/// [`check_task`] for a dataset file by the task its file name names ([`task_named`]; none
/// named, nothing to refuse): `collect` checks its output so, `calibrate` its input.
pub fn check_file_name(path: &std::path::Path, env: &dyn emo_env::Env) -> Result<(), WrongTask> {
    let name = path.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
    check_task(task_named(&name), env)
}

/// [`check_task`] on an environment's name and shapes.
fn mismatch(
    made_for: Option<Task>,
    env: &str,
    obs_dim: usize,
    act_dim: usize,
) -> Result<(), WrongTask> {
    let env_task = task_of(env, obs_dim, act_dim);
    match made_for {
        Some(t) if env_task != Some(t) => Err(WrongTask { made_for: t, env: env.into(), env_task }),
        _ => Ok(()),
    }
}

/// Mean and (population) standard deviation.
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len().max(1) as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_returns_score_0_and_100() {
        for t in Task::ALL {
            let (lo, hi) = reference_returns(t);
            assert!(normalised_score(t, lo).abs() < 1e-12);
            assert!((normalised_score(t, hi) - 100.0).abs() < 1e-12);
        }
        // Hand-computed points from D4RL's infos.py values (docs/reference.md section 1), one a
        // task, so a wrong reference return fails here and not only in a score much later:
        // halfcheetah 4000 -> 100 * 4280.178953 / 12415.178953,
        // hopper 1000 -> 100 * 1020.272305 / 3254.572305,
        // walker2d 2000 -> 100 * 1998.370992 / 4590.670992.
        assert!((normalised_score(Task::HalfCheetah, 4000.0) - 34.475_9).abs() < 1e-3);
        assert!((normalised_score(Task::Hopper, 1000.0) - 31.348_9).abs() < 1e-3);
        assert!((normalised_score(Task::Walker2d, 2000.0) - 43.531_1).abs() < 1e-3);
    }

    #[test]
    fn a_task_s_file_is_refused_with_another_task_s_environment() {
        use emo_core::format::{Penalty, PenaltyKind};
        let rules = |reward, termination| Rules {
            penalty: Penalty { kind: PenaltyKind::Trace, lambda: 1.0 },
            reward,
            termination,
        };
        let walker =
            rules(RewardRule::Velocity(Task::Walker2d), TerminationRule::Task(Task::Walker2d));
        let generic = rules(RewardRule::Learned, TerminationRule::Generic { max_abs: 100.0 });
        assert_eq!(task_of_rules(&walker), Some(Task::Walker2d));
        assert_eq!(task_of_rules(&generic), None);
        let reward_only = rules(
            RewardRule::Velocity(Task::HalfCheetah),
            TerminationRule::Generic { max_abs: 100.0 },
        );
        assert_eq!(task_of_rules(&reward_only), Some(Task::HalfCheetah));

        assert_eq!(mismatch(Some(Task::Walker2d), "Walker2d-v4", 17, 6), Ok(()));
        let e = mismatch(Some(Task::Walker2d), "HalfCheetah-v4", 17, 6).unwrap_err();
        assert_eq!(e.env_task, Some(Task::HalfCheetah));
        assert_eq!(e.to_string(), "made for walker2d, but HalfCheetah-v4 is halfcheetah");
        let e = mismatch(Some(Task::Hopper), "Pendulum-v1", 3, 1).unwrap_err();
        assert_eq!(e.to_string(), "made for hopper, but Pendulum-v1 is no D4RL task");
        assert_eq!(mismatch(None, "HalfCheetah-v4", 17, 6), Ok(()), "a generic file runs anywhere");
    }

    #[test]
    fn tasks_come_from_the_name_or_unambiguous_shapes() {
        assert_eq!(task_of("walker2d-medium-v2.hdf5", 17, 6), Some(Task::Walker2d));
        assert_eq!(task_of("data.hdf5", 11, 3), Some(Task::Hopper));
        assert_eq!(task_of("data.hdf5", 17, 6), None);
        assert_eq!(
            task_of("hopper-wrong.hdf5", 17, 6),
            None,
            "a name that contradicts the shapes is not trusted"
        );
    }
}
