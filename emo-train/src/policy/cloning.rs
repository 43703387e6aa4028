//! Which of D's rows behaviour cloning clones (`[policy] bc_best_episodes`). The learner puts
//! those rows first among a batch's rows from D (`ReplayBuffer::sample_into_marked_first`).
//!
//! The actor's cloning term (`Sac::bc_weight`, TD3+BC's; not in the paper) pulls the
//! deterministic action towards D's actions on the batch's rows from D. On a medium file those
//! come from one policy, and their average is that policy. A replay buffer's episodes run from
//! a learning agent's first falls to its best walks, and their average is a mediocre policy:
//! so the term may clone only the rows of D's best episodes, ranked by return, while the
//! critics still learn from every row (%BC's filter, Chen et al. 2021, applied to the term).

use crate::dataset::Dataset;

/// Whether `share` is a share of episodes `bc_best_episodes` takes: in (0, 1] (NaN is not).
pub fn is_episode_share(share: f32) -> bool {
    share > 0.0 && share <= 1.0
}

/// The best `share` of `ds`'s episodes by return, each with its return: `ceil(share *
/// episodes)` of them, at least one (none of an empty D); ties go to the earlier episode.
fn best_episodes(ds: &Dataset, share: f32) -> Vec<(std::ops::Range<usize>, f64)> {
    let mut episodes: Vec<_> = ds
        .episodes()
        .into_iter()
        .map(|e| {
            let ret: f64 = ds.rewards[e.clone()].iter().map(|&r| f64::from(r)).sum();
            (e, ret)
        })
        .collect();
    // Best first; `total_cmp` orders every float, and the stable sort keeps ties in file order.
    episodes.sort_by(|a, b| b.1.total_cmp(&a.1));
    // At least one episode, and none of an empty D (where `clamp(1, 0)` would panic).
    let kept =
        ((f64::from(share) * episodes.len() as f64).ceil() as usize).max(1).min(episodes.len());
    episodes.truncate(kept);
    episodes
}

/// Per row of `ds`: whether it belongs to one of the best `share` of its episodes by return
/// (`ceil(share * episodes)` of them, at least one; ties go to the earlier episode). `share`
/// is in (0, 1] (the config's validation sees to it, by [`is_episode_share`]); 1 marks every
/// row.
pub fn best_episode_rows(ds: &Dataset, share: f32) -> Vec<bool> {
    let mut cloned = vec![false; ds.len()];
    for (e, _) in best_episodes(ds, share) {
        cloned[e].iter_mut().for_each(|c| *c = true);
    }
    cloned
}

/// What [`best_episode_rows`] clones, in numbers: what `emo-train dataset-info --best-episodes`
/// prints, so that a share can be read against the data before a run (on one walker2d
/// collection the best quarter was the slow, long episodes, on another fast ones that fell).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClonedEpisodes {
    /// Episodes kept.
    pub episodes: usize,
    /// Their rows.
    pub rows: usize,
    /// Their mean return.
    pub return_mean: f64,
    /// Their mean length.
    pub length_mean: f64,
    /// Their reward a step (total return over total rows): the gait's speed on the locomotion
    /// tasks.
    pub reward_per_step: f64,
}

/// [`ClonedEpisodes`] of `ds` at `share` (`None` for an empty `ds`).
pub fn cloned_episodes(ds: &Dataset, share: f32) -> Option<ClonedEpisodes> {
    let kept = best_episodes(ds, share);
    if kept.is_empty() {
        return None;
    }
    let rows: usize = kept.iter().map(|(e, _)| e.len()).sum();
    let total: f64 = kept.iter().map(|(_, ret)| ret).sum();
    Some(ClonedEpisodes {
        episodes: kept.len(),
        rows,
        return_mean: total / kept.len() as f64,
        length_mean: rows as f64 / kept.len() as f64,
        reward_per_step: total / rows as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four episodes of returns 3, 10, 1 and 6 (rows 0-1, 2-4, 5, 6-8; the last one has no
    /// end flag: the data ran out).
    fn dataset() -> Dataset {
        let rewards = vec![1.0, 2.0, 5.0, 2.5, 2.5, 1.0, 2.0, 2.0, 2.0];
        let zeros = vec![0.0; rewards.len()];
        let mut ds =
            Dataset::in_memory("cloning", (1, 1), zeros.clone(), zeros.clone(), rewards, zeros);
        (ds.terminals[1], ds.timeouts[4], ds.terminals[5]) = (true, true, true);
        ds
    }

    fn rows(flags: &[bool]) -> Vec<usize> {
        flags.iter().enumerate().filter(|(_, &f)| f).map(|(i, _)| i).collect()
    }

    #[test]
    fn the_best_episodes_rows_are_marked_and_no_others() {
        let ds = dataset();
        // 1 of 4 episodes: the return-10 one.
        assert_eq!(rows(&best_episode_rows(&ds, 0.25)), [2, 3, 4]);
        // ceil(0.3 * 4) = 2: returns 10 and 6 (the unterminated last episode counts).
        assert_eq!(rows(&best_episode_rows(&ds, 0.3)), [2, 3, 4, 6, 7, 8]);
        assert_eq!(rows(&best_episode_rows(&ds, 0.75)), [0, 1, 2, 3, 4, 6, 7, 8]);
        assert_eq!(rows(&best_episode_rows(&ds, 1.0)), (0..9).collect::<Vec<_>>());
        // At least one episode, however small the share.
        assert_eq!(rows(&best_episode_rows(&ds, 1e-6)), [2, 3, 4]);
    }

    #[test]
    fn the_cloned_episodes_summary_counts_the_marked_ones() {
        let ds = dataset();
        // ceil(0.3 * 4) = 2: returns 10 (3 rows) and 6 (3 rows).
        let c = cloned_episodes(&ds, 0.3).unwrap();
        assert_eq!((c.episodes, c.rows), (2, 6));
        assert_eq!((c.return_mean, c.length_mean), (8.0, 3.0));
        assert!((c.reward_per_step - 16.0 / 6.0).abs() < 1e-12);
        // Every episode: returns 3, 10, 1, 6 over 2, 3, 1, 3 rows.
        let all = cloned_episodes(&ds, 1.0).unwrap();
        assert_eq!((all.episodes, all.rows, all.return_mean), (4, 9, 5.0));
    }

    #[test]
    fn an_empty_dataset_marks_nothing() {
        let mut ds = dataset();
        for v in [&mut ds.observations, &mut ds.actions, &mut ds.rewards, &mut ds.next_observations]
        {
            v.clear();
        }
        (ds.terminals, ds.timeouts) = (vec![], vec![]);
        assert!(best_episode_rows(&ds, 0.25).is_empty());
        assert_eq!(cloned_episodes(&ds, 0.25), None);
    }

    #[test]
    fn ties_go_to_the_earlier_episode() {
        let mut ds = dataset();
        // Episodes 1 and 3 both return 10 now.
        ds.rewards[6..9].copy_from_slice(&[4.0, 3.0, 3.0]);
        assert_eq!(rows(&best_episode_rows(&ds, 0.25)), [2, 3, 4]);
        assert_eq!(rows(&best_episode_rows(&ds, 0.5)), [2, 3, 4, 6, 7, 8]);
    }
}
