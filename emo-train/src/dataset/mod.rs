//! Offline RL datasets in memory: D4RL HDF5 files, Minari HDF5 files and NPZ archives with the
//! D4RL key names, read into one row-major table of transitions (s, a, r, s', terminal,
//! timeout) with the file's SHA-256 for provenance.
//!
//! ```no_run
//! use emo_train::dataset::{Dataset, LoadOptions};
//! # fn main() -> Result<(), emo_train::dataset::DatasetError> {
//! let data = Dataset::load("hopper-medium-v2.hdf5".as_ref(), &LoadOptions::default())?;
//! println!("{}", data.summary());
//! for episode in data.episodes() {
//!     let first = data.obs(episode.start);
//! #   let _ = first;
//! }
//! # Ok(()) }
//! ```
//!
//! Files: `detect` picks the container, `hdf5` and `npz` (with `npy`) read arrays,
//! `d4rl` and `minari` give the arrays their meaning, `boundaries` holds the episode-end
//! rules, `transitions` and `finite` do the shared cleaning and packing; `describe` is the
//! summary `emo-train dataset-info` prints.

mod array;
mod boundaries;
mod budget;
mod d4rl;
mod describe;
mod detect;
mod error;
mod finite;
mod hdf5;
mod minari;
mod npy;
mod npz;
mod transitions;

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

pub use boundaries::D4RL_MAX_EPISODE_STEPS;
pub use describe::{behaviour, describe, Behaviour};
pub use error::DatasetError;

/// The layout a dataset was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// D4RL keys (`observations`, `actions`, ...) in an HDF5 file.
    D4rlHdf5,
    /// Minari: one `episode_{id}` group per episode in an HDF5 file.
    MinariHdf5,
    /// D4RL keys in an `np.savez` archive.
    Npz,
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Format::D4rlHdf5 => "D4RL HDF5",
            Format::MinariHdf5 => "Minari HDF5",
            Format::Npz => "NPZ",
        })
    }
}

/// How to load.
#[derive(Default, Clone, Debug)]
pub struct LoadOptions {
    /// Skip transitions holding NaN or infinity (with a warning) instead of refusing the file.
    pub drop_nonfinite: bool,
    /// The episode limit used to place timeouts in a D4RL file without `next_observations`:
    /// every limit-th step since an episode end when the file has no `timeouts`, and in an
    /// episode that runs past it when it has; `None` is [`D4RL_MAX_EPISODE_STEPS`] (1000).
    /// Ignored when the file has `next_observations`.
    pub max_episode_steps: Option<usize>,
    /// The most memory reading the file's arrays may take (about four times what they hold);
    /// `None`: what this process may use (the memory the system has available, within its
    /// address-space limit). An array is checked against it before it is inflated or copied.
    pub max_memory: Option<u64>,
}

/// One offline dataset of transitions, row-major, in memory.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// The file it was read from.
    pub path: PathBuf,
    /// Hex SHA-256 of the file's bytes.
    pub sha256: String,
    pub format: Format,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// `len() * obs_dim`.
    pub observations: Vec<f32>,
    /// `len() * act_dim`.
    pub actions: Vec<f32>,
    /// `len()`.
    pub rewards: Vec<f32>,
    /// `len() * obs_dim`.
    pub next_observations: Vec<f32>,
    /// `len()`: true environment termination.
    pub terminals: Vec<bool>,
    /// `len()`: time limit or truncation. From the file's `timeouts` (Minari: `truncations`).
    /// A D4RL file without them gets inferred ones, reported in `warnings`: where
    /// `next_observations` differs from the next row's `observations` when the file has
    /// `next_observations`, else every [`LoadOptions::max_episode_steps`]-th step (1000) since
    /// the last episode end; a file with `timeouts` but no `next_observations` gets one in any
    /// episode that runs past that limit. Also set on a kept row whose successor was dropped, so that an
    /// episode never runs across missing rows.
    pub timeouts: Vec<bool>,
    /// `(nq, len() * nq)` from `infos/qpos` when present (D4RL layouts).
    pub qpos: Option<(usize, Vec<f64>)>,
    /// `(nv, len() * nv)` from `infos/qvel` when present (D4RL layouts).
    pub qvel: Option<(usize, Vec<f64>)>,
    /// What was repaired, inferred or dropped, for the user to see.
    pub warnings: Vec<String>,
}

impl Dataset {
    /// A dataset held in memory for unit tests: the given rows, no episode ends, no simulator
    /// states, no SHA-256; each test sets what else it needs.
    #[cfg(test)]
    pub(crate) fn in_memory(
        path: &str,
        (obs_dim, act_dim): (usize, usize),
        observations: Vec<f32>,
        actions: Vec<f32>,
        rewards: Vec<f32>,
        next_observations: Vec<f32>,
    ) -> Dataset {
        let n = rewards.len();
        Dataset {
            path: path.into(),
            sha256: String::new(),
            format: Format::D4rlHdf5,
            obs_dim,
            act_dim,
            observations,
            actions,
            rewards,
            next_observations,
            terminals: vec![false; n],
            timeouts: vec![false; n],
            qpos: None,
            qvel: None,
            warnings: vec![],
        }
    }

    /// Reads `path`; the format comes from the file's content (see the module `detect`).
    pub fn load(path: &Path, options: &LoadOptions) -> Result<Dataset, DatasetError> {
        let bytes =
            std::fs::read(path).map_err(|source| DatasetError::Io { file: path.into(), source })?;
        Dataset::read(path, bytes, options)
    }

    /// As [`Dataset::load`], from the bytes of a file already in memory; `file_name` names it
    /// in errors and in [`Dataset::path`].
    pub fn from_bytes(
        file_name: &str,
        bytes: Vec<u8>,
        options: &LoadOptions,
    ) -> Result<Dataset, DatasetError> {
        Dataset::read(Path::new(file_name), bytes, options)
    }

    fn read(path: &Path, bytes: Vec<u8>, options: &LoadOptions) -> Result<Dataset, DatasetError> {
        let sha256 = sha256_hex(&bytes);
        let budget = budget::Budget::new(options.max_memory);
        let (format, transitions) = match detect::sniff(path, &bytes)? {
            detect::Container::Zip => {
                let mut source = npz::NpzSource::open(path, &bytes, budget)?;
                (Format::Npz, d4rl::assemble(path, &mut source, options)?)
            }
            detect::Container::Hdf5 => {
                // The bytes move into the decoder: no second copy of a large file.
                let mut source = hdf5::Hdf5Source::open(path, bytes, budget)?;
                if !source.root_has_dataset("observations")?
                    && minari::is_minari(&source.root_groups()?)
                {
                    (Format::MinariHdf5, minari::assemble(&mut source)?)
                } else {
                    (Format::D4rlHdf5, d4rl::assemble(path, &mut source, options)?)
                }
            }
        };
        let p = transitions.finish(options)?;
        Ok(Dataset {
            path: path.into(),
            sha256,
            format,
            obs_dim: p.obs_dim,
            act_dim: p.act_dim,
            observations: p.observations,
            actions: p.actions,
            rewards: p.rewards,
            next_observations: p.next_observations,
            terminals: p.terminals,
            timeouts: p.timeouts,
            qpos: p.qpos,
            qvel: p.qvel,
            warnings: p.warnings,
        })
    }

    /// The number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether there are no transitions (never, for a loaded dataset: empty files are refused).
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// s of transition `i`. Panics if `i >= len()`, as slice indexing does.
    pub fn obs(&self, i: usize) -> &[f32] {
        &self.observations[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// a of transition `i`. Panics if `i >= len()`.
    pub fn act(&self, i: usize) -> &[f32] {
        &self.actions[i * self.act_dim..(i + 1) * self.act_dim]
    }

    /// s' of transition `i`. Panics if `i >= len()`.
    pub fn next_obs(&self, i: usize) -> &[f32] {
        &self.next_observations[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// Row ranges of episodes: an episode ends at a row with terminals or timeouts set, or at
    /// the end of the data.
    pub fn episodes(&self) -> Vec<Range<usize>> {
        let mut out = Vec::new();
        let mut start = 0;
        for (i, (&terminal, &timeout)) in self.terminals.iter().zip(&self.timeouts).enumerate() {
            if terminal || timeout {
                out.push(start..i + 1);
                start = i + 1;
            }
        }
        if start < self.len() {
            out.push(start..self.len());
        }
        out
    }

    /// One line for logs: file, format, rows, episodes, dims, terminal and timeout counts,
    /// simulator state, warnings.
    pub fn summary(&self) -> String {
        let count = |v: &[bool]| v.iter().filter(|&&x| x).count();
        let state = match (&self.qpos, &self.qvel) {
            (Some((nq, _)), Some((nv, _))) => format!(", qpos {nq} qvel {nv}"),
            (Some((nq, _)), None) => format!(", qpos {nq}"),
            (None, Some((nv, _))) => format!(", qvel {nv}"),
            (None, None) => String::new(),
        };
        format!(
            "{}: {}, {} rows, {} episodes ({} terminals, {} timeouts), obs {} act {}{state}, \
             {} warnings, sha256 {}",
            self.path.display(),
            self.format,
            self.len(),
            self.episodes().len(),
            count(&self.terminals),
            count(&self.timeouts),
            self.obs_dim,
            self.act_dim,
            self.warnings.len(),
            self.sha256.get(..12).unwrap_or(&self.sha256),
        )
    }
}

/// The SHA-256 of `bytes` in lower-case hex: a dataset's, a checkpoint's, a model file's.
pub fn sha256_hex(bytes: &[u8]) -> String {
    const HEX: &[u8; 16] = b"0123456789abcdef";
    Sha256::digest(bytes)
        .iter()
        .flat_map(|b| [HEX[usize::from(b >> 4)], HEX[usize::from(b & 0xf)]])
        .map(char::from)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_of_abc() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
