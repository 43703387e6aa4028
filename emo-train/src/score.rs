//! The D4RL normalised score: `100 * (return - random) / (expert - random)`, with the reference
//! returns of D4RL's `infos.py` (v2 reuses v0's; docs/reference.md section 1).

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

/// The task a dataset file is of: named in its file name, else implied by unambiguous shapes
/// (hopper is the only task with obs 11, act 3).
pub fn task_of(file_name: &str, obs_dim: usize, act_dim: usize) -> Option<Task> {
    let name = file_name.to_lowercase();
    Task::ALL
        .into_iter()
        .find(|t| name.contains(t.name()))
        .filter(|t| (t.obs_dim(), t.act_dim()) == (obs_dim, act_dim))
        .or_else(|| (obs_dim, act_dim).eq(&(11, 3)).then_some(Task::Hopper))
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
        // A hand-computed point: halfcheetah return 4000 -> 100 * 4280.178953 / 12415.178953.
        assert!((normalised_score(Task::HalfCheetah, 4000.0) - 34.475_9).abs() < 1e-3);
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
