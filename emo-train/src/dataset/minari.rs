//! The Minari layout: one HDF5 group `episode_{id}` per episode, holding `observations` (T + 1
//! rows: the reset state, then the state after each step), `actions`, `rewards`,
//! `terminations` and `truncations` (T rows). Flattened here into transitions in episode-id
//! order: s = observations[t], s' = observations[t + 1], terminals = terminations,
//! timeouts = truncations.

use super::array::required;
use super::hdf5::Hdf5Source;
use super::transitions::{Next, Origin, Transitions};
use super::DatasetError;

/// The id of a group named `episode_{id}`.
fn episode_id(name: &str) -> Option<u64> {
    name.strip_prefix("episode_")?.parse().ok()
}

/// Whether the root's groups look like Minari episodes.
pub(super) fn is_minari(root_groups: &[String]) -> bool {
    root_groups.iter().any(|g| episode_id(g).is_some())
}

/// Reads every episode group and lays the episodes end to end.
pub(super) fn assemble(source: &mut Hdf5Source) -> Result<Transitions, DatasetError> {
    let file = source.file().to_path_buf();
    // Numeric order: the file lists groups by name, where episode_10 sorts before episode_2.
    let mut episodes: Vec<(u64, String)> = source
        .root_groups()?
        .into_iter()
        .filter_map(|g| episode_id(&g).map(|id| (id, g)))
        .collect();
    episodes.sort();

    let mut dims: Option<(usize, usize, String)> = None; // obs, act, and the episode that set them
    let mut observations = Vec::new();
    let mut next = Vec::new();
    let mut actions = Vec::new();
    let mut rewards = Vec::new();
    let mut terminals = Vec::new();
    let mut timeouts = Vec::new();
    let mut starts = Vec::with_capacity(episodes.len());
    let (mut empty, mut unended, mut early_ends) = (0, 0, 0);

    for (_, group) in &episodes {
        let key = |name: &str| format!("{group}/{name}");
        let obs = required(&file, source, &key("observations"))?;
        // Widths are fixed by the first episode; later ones must agree.
        let (obs_width, act_width) = match &dims {
            Some((d, a, from)) => {
                (Some((*d, format!("{from}/observations"))), Some((*a, format!("{from}/actions"))))
            }
            None => (None, None),
        };
        let (t1, obs_dim) =
            obs.matrix(&file, None, obs_width.as_ref().map(|(d, from)| (*d, from.as_str())))?;
        if t1 == 0 {
            return Err(DatasetError::Shape {
                file: file.clone(),
                key: key("observations"),
                expected: "[T + 1, width] with at least the reset state".into(),
                found: obs.shape.clone(),
            });
        }
        let steps = t1 - 1;
        let reference = format!("{group}/observations minus one");
        let rows = Some((steps, reference.as_str()));

        let act = required(&file, source, &key("actions"))?;
        let (_, act_dim) =
            act.matrix(&file, rows, act_width.as_ref().map(|(a, from)| (*a, from.as_str())))?;
        let rew = required(&file, source, &key("rewards"))?;
        rew.column(&file, rows)?;
        let term = required(&file, source, &key("terminations"))?;
        term.column(&file, rows)?;
        let trunc = required(&file, source, &key("truncations"))?;
        trunc.column(&file, rows)?;

        if dims.is_none() {
            dims = Some((obs_dim, act_dim, group.clone()));
        }
        if steps == 0 {
            empty += 1;
            continue;
        }
        let obs = obs.into_f32(&file)?;
        starts.push((rewards.len(), group.clone()));
        observations.extend_from_slice(&obs[..steps * obs_dim]);
        next.extend_from_slice(&obs[obs_dim..]);
        actions.extend(act.into_f32(&file)?);
        rewards.extend(rew.into_f32(&file)?);
        let mut term = term.into_bool(&file)?;
        let mut trunc = trunc.into_bool(&file)?;
        early_ends +=
            term[..steps - 1].iter().zip(&trunc[..steps - 1]).filter(|(a, b)| **a || **b).count();
        // An episode group always ends its episode; when the file marks neither flag on the
        // last step (recording stopped mid-episode), call it a truncation so the next group's
        // reset state is never taken for a continuation.
        if !term[steps - 1] && !trunc[steps - 1] {
            trunc[steps - 1] = true;
            unended += 1;
        }
        terminals.append(&mut term);
        timeouts.append(&mut trunc);
    }

    let Some((obs_dim, act_dim, _)) = dims else {
        return Err(DatasetError::MissingKey { file, key: "episode_0/observations".into() });
    };
    let mut warnings = Vec::new();
    if empty > 0 {
        warnings.push(format!("{empty} episodes with no steps skipped"));
    }
    if unended > 0 {
        warnings.push(format!(
            "{unended} episodes end with neither terminations nor truncations set: their last steps \
             are marked as timeouts"
        ));
    }
    if early_ends > 0 {
        warnings.push(format!(
            "{early_ends} terminations or truncations before the last step of their episode; each \
             starts a new episode"
        ));
    }
    let rows = rewards.len();
    Ok(Transitions {
        file,
        rows,
        obs_dim,
        act_dim,
        observations,
        actions,
        rewards,
        next: Next::Given(next),
        terminals,
        timeouts,
        qpos: None,
        qvel: None,
        keep: vec![true; rows],
        origin: Origin::Episodes(starts),
        warnings,
    })
}
