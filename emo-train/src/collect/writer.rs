//! D4RL-layout HDF5 output: the rows of a collected dataset, and the file they become.
//!
//! Keys and types as docs/reference.md section 2 gives them (and as `emo_train::dataset`
//! reads them): `observations`, `next_observations`, `actions`, `rewards` (float32),
//! `terminals`, `timeouts` (h5py's bool: an enum on int8), `infos/qpos`, `infos/qvel`
//! (float64), gzip-chunked like the D4RL files. Written with `hdf5-writer` (pure Rust) into
//! memory, then atomically to disk.

use std::path::Path;

use hdf5_writer::{
    ByteOrder, DatasetBuilder, Datatype, EnumMember, FilterDescription, Hdf5Builder, FILTER_DEFLATE,
};
use serde::{Deserialize, Serialize};

use crate::output::{write_atomic, WriteError};

/// Rows of a D4RL dataset, row-major.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct D4rlRows {
    /// State dimension.
    pub obs_dim: usize,
    /// Action dimension.
    pub act_dim: usize,
    /// `qpos` length.
    pub nq: usize,
    /// `qvel` length.
    pub nv: usize,
    /// `s`.
    pub observations: Vec<f32>,
    /// `a`.
    pub actions: Vec<f32>,
    /// `r`.
    pub rewards: Vec<f32>,
    /// `s'`.
    pub next_observations: Vec<f32>,
    /// The task ended at `s'`.
    pub terminals: Vec<bool>,
    /// The time limit (or the end of the data) ended the episode at `s'`.
    pub timeouts: Vec<bool>,
    /// The simulator state at `s`.
    pub qpos: Vec<f64>,
    /// ... and its velocities.
    pub qvel: Vec<f64>,
}

/// One transition with the simulator state it started from.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    /// `s`.
    pub obs: &'a [f32],
    /// `a`.
    pub act: &'a [f32],
    /// `r`.
    pub reward: f32,
    /// `s'`.
    pub next_obs: &'a [f32],
    /// Terminated.
    pub terminal: bool,
    /// Truncated.
    pub timeout: bool,
    /// `qpos` at `s`.
    pub qpos: &'a [f64],
    /// `qvel` at `s`.
    pub qvel: &'a [f64],
}

impl D4rlRows {
    /// No rows yet, for these sizes.
    pub fn new(obs_dim: usize, act_dim: usize, nq: usize, nv: usize) -> D4rlRows {
        D4rlRows { obs_dim, act_dim, nq, nv, ..D4rlRows::default() }
    }

    /// Rows held.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Adds a row.
    pub fn push(&mut self, row: Row<'_>) {
        self.observations.extend_from_slice(row.obs);
        self.actions.extend_from_slice(row.act);
        self.rewards.push(row.reward);
        self.next_observations.extend_from_slice(row.next_obs);
        self.terminals.push(row.terminal);
        self.timeouts.push(row.timeout);
        self.qpos.extend_from_slice(row.qpos);
        self.qvel.extend_from_slice(row.qvel);
    }

    /// Marks the last row as an episode end where it is none: the data stops there, and a
    /// reader must not join it to anything after.
    pub fn close_last_episode(&mut self) {
        if let (Some(t), Some(&term)) = (self.timeouts.last_mut(), self.terminals.last()) {
            *t |= !term;
        }
    }

    /// Appends all of `other` (same sizes).
    pub fn extend(&mut self, other: &D4rlRows) {
        self.observations.extend_from_slice(&other.observations);
        self.actions.extend_from_slice(&other.actions);
        self.rewards.extend_from_slice(&other.rewards);
        self.next_observations.extend_from_slice(&other.next_observations);
        self.terminals.extend_from_slice(&other.terminals);
        self.timeouts.extend_from_slice(&other.timeouts);
        self.qpos.extend_from_slice(&other.qpos);
        self.qvel.extend_from_slice(&other.qvel);
    }

    /// At most `n` rows from the end, starting where an episode starts (what a replay buffer of
    /// capacity `n` would hold, without a cut episode at its front), the last row closed as an
    /// episode end. Where even the last episode is longer than `n`, its last `n` rows.
    ///
    /// Why the end: a medium-replay file is the buffer of a SAC run up to the medium policy, and
    /// where that run took more steps than the file may hold, the steps nearest the medium
    /// policy are the ones a capped buffer keeps (the first `n` would lose them).
    pub fn last_episodes(&self, n: usize) -> D4rlRows {
        let len = self.len();
        let earliest = len.saturating_sub(n);
        // Episode starts: row 0 and every row after an end.
        let start = (earliest..len)
            .find(|&i| i == 0 || self.terminals[i - 1] || self.timeouts[i - 1])
            .unwrap_or(earliest);
        let rows = |v: &[f32], w: usize| v[start * w..].to_vec();
        let mut out = D4rlRows {
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            nq: self.nq,
            nv: self.nv,
            observations: rows(&self.observations, self.obs_dim),
            actions: rows(&self.actions, self.act_dim),
            rewards: self.rewards[start..].to_vec(),
            next_observations: rows(&self.next_observations, self.obs_dim),
            terminals: self.terminals[start..].to_vec(),
            timeouts: self.timeouts[start..].to_vec(),
            qpos: self.qpos[start * self.nq..].to_vec(),
            qvel: self.qvel[start * self.nv..].to_vec(),
        };
        out.close_last_episode();
        out
    }
}

/// What writing the file can fail on.
#[derive(Debug, thiserror::Error)]
pub enum WriteD4rlError {
    /// The HDF5 encoder refused the layout.
    #[error("cannot encode {path} as HDF5: {reason}")]
    Encode { path: String, reason: String },
    /// The file could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

fn chunked(d: DatasetBuilder, shape: &[u64]) -> DatasetBuilder {
    // About 64k rows per chunk, whole rows, gzip level 4 (D4RL's files are gzip-chunked too).
    let mut chunk = shape.to_vec();
    chunk[0] = shape[0].clamp(1, 65_536);
    d.chunked(chunk).filter(FilterDescription {
        id: FILTER_DEFLATE,
        name: None,
        client_data: vec![4],
    })
}

fn floats<T: hdf5_writer::H5WriteElement>(
    name: &str,
    rows: usize,
    width: Option<usize>,
    v: &[T],
) -> Result<DatasetBuilder, String> {
    let shape: Vec<u64> = match width {
        Some(w) => vec![rows as u64, w as u64],
        None => vec![rows as u64],
    };
    Ok(chunked(
        DatasetBuilder::typed_data(name, shape.clone(), v).map_err(|e| e.to_string())?,
        &shape,
    ))
}

fn bools(name: &str, v: &[bool]) -> DatasetBuilder {
    // h5py's numpy bool: an enum {FALSE = 0, TRUE = 1} on int8.
    let int8 = Datatype::FixedPoint { size: 1, signed: true, byte_order: ByteOrder::LittleEndian };
    let members = vec![
        EnumMember { name: "FALSE".into(), value: vec![0] },
        EnumMember { name: "TRUE".into(), value: vec![1] },
    ];
    let shape = [v.len() as u64];
    let d =
        DatasetBuilder::new(name, Datatype::Enum { base: Box::new(int8), members }, shape.to_vec())
            .raw_data(v.iter().map(|&b| u8::from(b)).collect::<Vec<_>>());
    chunked(d, &shape)
}

/// Writes `rows` to `path` as a D4RL-layout HDF5 file, atomically.
pub fn write_d4rl(rows: &D4rlRows, path: &Path) -> Result<(), WriteD4rlError> {
    let n = rows.len();
    let encode = || -> Result<Vec<u8>, String> {
        let datasets = [
            floats("observations", n, Some(rows.obs_dim), &rows.observations)?,
            floats("next_observations", n, Some(rows.obs_dim), &rows.next_observations)?,
            floats("actions", n, Some(rows.act_dim), &rows.actions)?,
            floats("rewards", n, None, &rows.rewards)?,
            bools("terminals", &rows.terminals),
            bools("timeouts", &rows.timeouts),
            floats("infos/qpos", n, Some(rows.nq), &rows.qpos)?,
            floats("infos/qvel", n, Some(rows.nv), &rows.qvel)?,
        ];
        let plan = datasets
            .into_iter()
            .fold(Hdf5Builder::new(), Hdf5Builder::dataset)
            .into_plan()
            .map_err(|e| e.to_string())?;
        plan.encode(hdf5_writer::WriteOptions::default()).map_err(|e| e.to_string())
    };
    let bytes = encode()
        .map_err(|reason| WriteD4rlError::Encode { path: path.display().to_string(), reason })?;
    write_atomic(path, &bytes)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows of 1-d states numbered by their index, episodes ending at `ends` (terminal where the
    /// index is even, a timeout where odd).
    fn rows(len: usize, ends: &[usize]) -> D4rlRows {
        let mut out = D4rlRows::new(1, 1, 1, 1);
        for i in 0..len {
            let (x, q) = ([i as f32], [i as f64]);
            let end = ends.contains(&i);
            out.push(Row {
                obs: &x,
                act: &x,
                reward: i as f32,
                next_obs: &x,
                terminal: end && i % 2 == 0,
                timeout: end && i % 2 == 1,
                qpos: &q,
                qvel: &q,
            });
        }
        out
    }

    #[test]
    fn the_last_rows_start_at_an_episode_start() {
        // Episodes 0..=9, 10..=24, 25..=39, 40..=49 (the last still running).
        let all = rows(50, &[9, 24, 39]);
        let kept = all.last_episodes(30);
        // 50 - 30 = 20 is inside the second episode: the file starts at the third, row 25.
        assert_eq!(kept.len(), 25);
        assert_eq!(kept.observations[0], 25.0);
        assert_eq!((kept.qpos[0], kept.qvel[24]), (25.0, 49.0));
        assert_eq!(kept.rewards.last(), Some(&49.0));
        // The running episode is closed with a timeout; the earlier ends are kept as they were.
        assert!(kept.timeouts[24] && !kept.terminals[24]);
        assert!(kept.timeouts[14] && !kept.terminals[14], "row 39's timeout");
        // Exactly at a start: the 25 rows from 25 on.
        assert_eq!(all.last_episodes(25).len(), 25);
        assert_eq!(all.last_episodes(26).observations[0], 25.0);
    }

    #[test]
    fn a_buffer_within_the_cap_is_kept_whole_and_a_long_last_episode_is_cut() {
        let all = rows(50, &[9, 24, 39]);
        let whole = all.last_episodes(80);
        assert_eq!((whole.len(), whole.observations[0]), (50, 0.0));
        assert_eq!(whole.terminals, all.terminals, "the ends are kept as they were");
        // No start among the last 8 rows: the last 8 rows of the last episode.
        let cut = all.last_episodes(8);
        assert_eq!((cut.len(), cut.observations[0]), (8, 42.0));
        assert!(cut.timeouts[7]);
    }
}
