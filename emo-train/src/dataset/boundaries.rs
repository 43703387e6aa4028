//! Where episodes end when a D4RL file does not say so itself, and which rows' next state can
//! be rebuilt from the following row. Pure functions over flags and observations.
//!
//! The rules, from what each kind of file lets one know:
//! - `timeouts` present: trusted as they are, except that without `next_observations` an
//!   episode longer than `max_episode_steps` (1000) gets a timeout every 1000 steps: nothing
//!   else could show a reset the file left unmarked, and no gym-mujoco episode runs longer.
//! - no `timeouts`, `next_observations` present: the data says exactly where an episode was cut.
//!   Within an episode, s' of row i *is* s of row i + 1 (the same simulator state written
//!   twice), so a non-terminal row whose s' differs from the next row's s ends its episode.
//!   (A reset landing bit-for-bit on the old s' is not a practical worry for continuous states.)
//! - neither: nothing in the rows marks a time limit (halfcheetah's state jumps as much between
//!   steps as across a reset, so no continuity test is reliable). The one thing known is how
//!   the data was made: gym-mujoco episodes stop at `max_episode_steps` (1000). So every
//!   1000th step counted since the last episode end is a timeout, which is what D4RL's own
//!   `qlearning_dataset` does for files without `timeouts` (`episode_step ==
//!   env._max_episode_steps - 1`). A file whose episodes were cut otherwise cannot be split
//!   right by any rule; the loader says which rule it used in the dataset's warnings.

/// The default episode limit of the gym-mujoco tasks D4RL was recorded on.
pub const D4RL_MAX_EPISODE_STEPS: usize = 1000;

/// Timeouts inferred from `next_observations`: row i (not terminal, not the last row) ends its
/// episode where `next[i] != obs[i + 1]` (exact comparison: the two are copies of one state).
pub(super) fn timeouts_from_next(
    obs: &[f32],
    next: &[f32],
    dim: usize,
    terminals: &[bool],
) -> Vec<bool> {
    let n = terminals.len();
    (0..n)
        .map(|i| {
            i + 1 < n
                && !terminals[i]
                && next[i * dim..(i + 1) * dim] != obs[(i + 1) * dim..(i + 2) * dim]
        })
        .collect()
}

/// Timeouts by the step limit: the `limit`-th row of an episode (rows counted from the last
/// terminal or timeout) is a timeout. `limit` 0 means no limit.
pub(super) fn timeouts_from_step_limit(terminals: &[bool], limit: usize) -> Vec<bool> {
    let mut steps = 0;
    terminals
        .iter()
        .map(|&terminal| {
            steps += 1;
            let timeout = !terminal && limit > 0 && steps == limit;
            if terminal || timeout {
                steps = 0;
            }
            timeout
        })
        .collect()
}

/// Rows whose s' is `observations[i + 1]`: not the last row, and not an episode end (after a
/// terminal or a timeout the next row is the reset state of a new episode).
pub(super) fn rebuildable(terminals: &[bool], timeouts: &[bool]) -> Vec<bool> {
    let n = terminals.len();
    (0..n).map(|i| i + 1 < n && !terminals[i] && !timeouts[i]).collect()
}

/// Rows inside an episode (no end marked, not the last row) whose s' is not the next row's s:
/// a sign that the file's `timeouts` miss some episode ends, reported, not repaired.
pub(super) fn unmarked_breaks(
    obs: &[f32],
    next: &[f32],
    dim: usize,
    terminals: &[bool],
    timeouts: &[bool],
) -> usize {
    let n = terminals.len();
    (0..n.saturating_sub(1))
        .filter(|&i| {
            !terminals[i]
                && !timeouts[i]
                && next[i * dim..(i + 1) * dim] != obs[(i + 1) * dim..(i + 2) * dim]
        })
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_limit_counts_from_the_last_end() {
        let mut terminals = vec![false; 12];
        terminals[2] = true; // episode 0..=2 ends by termination
        let t = timeouts_from_step_limit(&terminals, 4);
        // Episode 3..=6 hits the limit at its 4th row, then 7..=10, then 11 runs to the end.
        let at: Vec<usize> = (0..12).filter(|&i| t[i]).collect();
        assert_eq!(at, vec![6, 10]);
        assert!(timeouts_from_step_limit(&terminals, 0).iter().all(|&x| !x));
        // A terminal on the limit row is a terminal, not a timeout.
        assert_eq!(
            timeouts_from_step_limit(&[false, true, false, false], 2),
            vec![false, false, false, true]
        );
    }

    #[test]
    fn next_observation_breaks_are_episode_ends() {
        // obs dim 1: rows 0,1,2 | 3,4 ; next of row 2 is 2.5 (not obs[3] = 10).
        let obs = [0.0, 1.0, 2.0, 10.0, 11.0];
        let next = [1.0, 2.0, 2.5, 11.0, 12.0];
        let terminals = [false; 5];
        assert_eq!(
            timeouts_from_next(&obs, &next, 1, &terminals),
            vec![false, false, true, false, false]
        );
        let timeouts = [false, false, true, false, false];
        assert_eq!(unmarked_breaks(&obs, &next, 1, &terminals, &timeouts), 0);
        assert_eq!(unmarked_breaks(&obs, &next, 1, &terminals, &[false; 5]), 1);
        // A terminal row's s' differs too, but it is already an end.
        let terminals = [false, false, true, false, false];
        assert_eq!(timeouts_from_next(&obs, &next, 1, &terminals), vec![false; 5]);
    }

    #[test]
    fn no_rebuild_across_an_end_or_past_the_last_row() {
        let terminals = [false, true, false, false];
        let timeouts = [false, false, true, false];
        assert_eq!(rebuildable(&terminals, &timeouts), vec![true, false, false, false]);
    }
}
