//! A dataset's size, episodes and returns, and the returns' normalised scores: the behaviour
//! policy's level, to read a policy's score against (`emo-train dataset-info FILE`).

use std::fmt::Write as _;

use crate::dataset::Dataset;
use crate::score::{mean_std, normalised_score, task_of};

/// The behaviour policy's level: what a learned policy's score is read against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Behaviour {
    /// Mean return of the dataset's episodes.
    pub return_mean: f64,
    /// Their mean D4RL normalised score, where the file name names a D4RL task.
    pub score: Option<f64>,
}

/// Each episode's return.
fn episode_returns(ds: &Dataset) -> Vec<f64> {
    ds.episodes()
        .iter()
        .map(|r| ds.rewards[r.clone()].iter().map(|&x| f64::from(x)).sum())
        .collect()
}

/// The behaviour policy's level in `ds`.
pub fn behaviour(ds: &Dataset) -> Behaviour {
    let returns = episode_returns(ds);
    let name = ds.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let score = task_of(&name, ds.obs_dim, ds.act_dim).map(|task| {
        mean_std(&returns.iter().map(|&r| normalised_score(task, r)).collect::<Vec<_>>()).0
    });
    Behaviour { return_mean: mean_std(&returns).0, score }
}

/// The report, as printed.
pub fn describe(ds: &Dataset) -> String {
    let mut s = String::new();
    let episodes = ds.episodes();
    let returns = episode_returns(ds);
    let lengths: Vec<f64> = episodes.iter().map(|r| r.len() as f64).collect();
    let (mean, std) = mean_std(&returns);
    let (len_mean, _) = mean_std(&lengths);
    let min = returns.iter().copied().fold(f64::INFINITY, f64::min);
    let max = returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    // Writing into a String cannot fail.
    let _ = writeln!(s, "{}", ds.summary());
    let _ = writeln!(
        s,
        "episodes: {} (mean length {len_mean:.1}); return mean {mean:.2} std {std:.2} min {min:.2} max {max:.2}",
        episodes.len()
    );
    let name = ds.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    match task_of(&name, ds.obs_dim, ds.act_dim) {
        Some(task) => {
            let scores: Vec<f64> = returns.iter().map(|&r| normalised_score(task, r)).collect();
            let (m, sd) = mean_std(&scores);
            let _ = writeln!(
                s,
                "{} normalised score of the episodes: mean {m:.2} std {sd:.2} (an episode cut short by the data scores low)",
                task.name()
            );
        }
        None => {
            let _ = writeln!(s, "normalised score: unknown task (name the task in the file name)");
        }
    }
    for w in &ds.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::LoadOptions;
    use std::path::Path;

    #[test]
    fn hopper_fixture_report_has_its_episodes_and_scores() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/hopper-random-5k.hdf5");
        let ds = Dataset::load(&path, &LoadOptions::default()).unwrap();
        let text = describe(&ds);
        assert!(text.contains("episodes: 231"), "{text}");
        assert!(text.contains("hopper normalised score of the episodes"), "{text}");
        // Returns summed independently.
        let total: f64 = ds.rewards.iter().map(|&r| f64::from(r)).sum();
        let mean = total / 231.0;
        assert!(text.contains(&format!("return mean {mean:.2}")), "{text} vs {mean}");
    }
}
