//! The D4RL layout (one array per key, one row per transition; docs/reference.md section 2),
//! from HDF5 or NPZ alike: validates the shapes, converts to `f32`, and settles the two things
//! a file may leave out: `next_observations` (rebuilt from the next row, never across an episode
//! end) and `timeouts` (inferred by the rules in `boundaries`).

use std::path::Path;

use super::array::{required, KeySource};
use super::boundaries::{self, D4RL_MAX_EPISODE_STEPS};
use super::transitions::{Next, Origin, Transitions};
use super::{DatasetError, LoadOptions};

/// Reads every D4RL key from `source` and assembles the file's transitions.
pub(super) fn assemble(
    file: &Path,
    source: &mut dyn KeySource,
    options: &LoadOptions,
) -> Result<Transitions, DatasetError> {
    let obs = required(file, source, "observations")?;
    let (n, obs_dim) = obs.matrix(file, None, None)?;
    if n == 0 {
        return Err(DatasetError::Empty {
            file: file.into(),
            reason: "'observations' has no rows".into(),
        });
    }
    let rows = Some((n, "observations"));
    let observations = obs.into_f32(file)?;

    let act = required(file, source, "actions")?;
    let (_, act_dim) = act.matrix(file, rows, None)?;
    let actions = act.into_f32(file)?;

    let rew = required(file, source, "rewards")?;
    rew.column(file, rows)?;
    let rewards = rew.into_f32(file)?;

    let term = required(file, source, "terminals")?;
    term.column(file, rows)?;
    let terminals = term.into_bool(file)?;

    let timeouts = match source.read("timeouts")? {
        Some(t) => {
            t.column(file, rows)?;
            Some(t.into_bool(file)?)
        }
        None => None,
    };

    let next = match source.read("next_observations")? {
        Some(next) => {
            next.matrix(file, rows, Some((obs_dim, "observations")))?;
            Next::Given(next.into_f32(file)?)
        }
        None => Next::FromNextRow,
    };

    let mut state = |key: &str| -> Result<Option<(usize, Vec<f64>)>, DatasetError> {
        match source.read(key)? {
            Some(a) => {
                let (_, width) = a.matrix(file, rows, None)?;
                Ok(Some((width, a.into_f64(file)?)))
            }
            None => Ok(None),
        }
    };
    let qpos = state("infos/qpos")?;
    let qvel = state("infos/qvel")?;

    let mut warnings = Vec::new();
    let limit = options.max_episode_steps.unwrap_or(D4RL_MAX_EPISODE_STEPS);
    let timeouts = match (timeouts, &next) {
        (Some(timeouts), Next::Given(next)) => {
            let breaks =
                boundaries::unmarked_breaks(&observations, next, obs_dim, &terminals, &timeouts);
            if breaks > 0 {
                warnings.push(format!(
                    "{breaks} rows have next_observations != observations of the next row but no terminal \
                     or timeout; kept as the file marks them"
                ));
            }
            timeouts
        }
        (Some(mut timeouts), Next::FromNextRow) => {
            // Without s' nothing shows a reset the file's timeouts miss (D4RL's hopper-medium-v1
            // has none marked over 1M rows), and a missed one makes a row's s' the next
            // episode's start. An episode past the time limit cannot be one: end it there.
            let ends: Vec<bool> = terminals.iter().zip(&timeouts).map(|(a, b)| *a || *b).collect();
            let missed = boundaries::timeouts_from_step_limit(&ends, limit);
            let n_missed = count(&missed);
            if n_missed > 0 {
                warnings.push(format!(
                    "{n_missed} episodes run past {limit} steps with no terminal or timeout and \
                     no 'next_observations' to show where they were reset: a timeout inferred \
                     every {limit} steps in them (LoadOptions::max_episode_steps sets the limit)"
                ));
                timeouts.iter_mut().zip(&missed).for_each(|(t, m)| *t |= m);
            }
            timeouts
        }
        (None, Next::Given(next)) => {
            let t = boundaries::timeouts_from_next(&observations, next, obs_dim, &terminals);
            warnings.push(format!(
                "no 'timeouts' key: {} episode ends inferred where next_observations differs from the \
                 next row's observations",
                count(&t)
            ));
            t
        }
        (None, Next::FromNextRow) => {
            let t = boundaries::timeouts_from_step_limit(&terminals, limit);
            warnings.push(format!(
                "neither 'timeouts' nor 'next_observations': {} timeouts inferred, one every {limit} \
                 steps counted since the last episode end",
                count(&t)
            ));
            t
        }
    };

    let keep = match next {
        Next::Given(_) => vec![true; n],
        Next::FromNextRow => {
            let keep = boundaries::rebuildable(&terminals, &timeouts);
            let ends = (0..n - 1).filter(|&i| terminals[i] || timeouts[i]).count();
            warnings.push(format!(
                "no 'next_observations': s' rebuilt from the next row; dropped {} rows whose s' is \
                 unknown ({ends} episode ends, and the last row)",
                n - count(&keep)
            ));
            keep
        }
    };

    Ok(Transitions {
        file: file.into(),
        rows: n,
        obs_dim,
        act_dim,
        observations,
        actions,
        rewards,
        next,
        terminals,
        timeouts,
        qpos,
        qvel,
        keep,
        origin: Origin::Flat,
        warnings,
    })
}

fn count(flags: &[bool]) -> usize {
    flags.iter().filter(|&&f| f).count()
}
