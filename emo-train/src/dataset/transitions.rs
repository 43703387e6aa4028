//! The transitions of a file in its own row order, as a layout reader assembled them, and the
//! last steps every layout shares: refuse or drop non-finite rows, drop the rows marked
//! unusable, keep episode ends where rows went missing, and pack what is left row-major.

use std::ops::Range;
use std::path::PathBuf;

use super::{finite, DatasetError, LoadOptions};

/// Where each transition's s' is.
#[derive(Debug)]
pub(super) enum Next {
    /// Stored: `next_observations`, or Minari's `observations[t + 1]` already split off.
    Given(Vec<f32>),
    /// Not stored: s' of row i is `observations[i + 1]` (only for rows marked `keep`).
    FromNextRow,
}

/// How file rows map back to keys, for error messages.
#[derive(Debug)]
pub(super) enum Origin {
    /// D4RL: row i of the transitions is row i of every key.
    Flat,
    /// Minari: episodes laid end to end; `(first transition row, group name)` in order.
    Episodes(Vec<(usize, String)>),
}

/// Which array a value came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Field {
    Obs,
    Act,
    Reward,
    NextObs,
    Qpos,
    Qvel,
}

/// A file's transitions before cleaning. Every per-row vector has `rows` rows.
#[derive(Debug)]
pub(super) struct Transitions {
    pub file: PathBuf,
    pub rows: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub observations: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next: Next,
    pub terminals: Vec<bool>,
    pub timeouts: Vec<bool>,
    pub qpos: Option<(usize, Vec<f64>)>,
    pub qvel: Option<(usize, Vec<f64>)>,
    /// Rows that can be used (false: s' cannot be rebuilt).
    pub keep: Vec<bool>,
    pub origin: Origin,
    pub warnings: Vec<String>,
}

/// The cleaned, packed transitions: what [`super::Dataset`] holds besides its file facts.
#[derive(Debug)]
pub(super) struct Packed {
    pub obs_dim: usize,
    pub act_dim: usize,
    pub observations: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_observations: Vec<f32>,
    pub terminals: Vec<bool>,
    pub timeouts: Vec<bool>,
    pub qpos: Option<(usize, Vec<f64>)>,
    pub qvel: Option<(usize, Vec<f64>)>,
    pub warnings: Vec<String>,
}

impl Transitions {
    /// s of row `i`.
    pub fn obs(&self, i: usize) -> &[f32] {
        &self.observations[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// s' of row `i`, for a row that is kept (`FromNextRow` rows need `i + 1 < rows`).
    pub fn next_obs(&self, i: usize) -> &[f32] {
        match &self.next {
            Next::Given(next) => &next[i * self.obs_dim..(i + 1) * self.obs_dim],
            Next::FromNextRow => self.obs(i + 1),
        }
    }

    /// Where the value of `field` for transition `row` is stored, as `(key, row in that key)`.
    pub fn locate(&self, row: usize, field: Field) -> (String, usize) {
        let name = match field {
            Field::Obs => "observations",
            Field::Act => "actions",
            Field::Reward => "rewards",
            Field::NextObs => match (&self.next, &self.origin) {
                (Next::Given(_), Origin::Flat) => "next_observations",
                _ => "observations",
            },
            Field::Qpos => "infos/qpos",
            Field::Qvel => "infos/qvel",
        };
        // s' read from observations sits one row further on.
        let shift = usize::from(field == Field::NextObs && name == "observations");
        match &self.origin {
            Origin::Flat => (name.into(), row + shift),
            Origin::Episodes(starts) => {
                let e = starts.partition_point(|&(start, _)| start <= row).saturating_sub(1);
                match starts.get(e) {
                    Some((start, group)) => (format!("{group}/{name}"), row - start + shift),
                    None => (name.into(), row + shift),
                }
            }
        }
    }

    /// Applies the shared cleaning and packs the kept rows.
    pub fn finish(mut self, options: &LoadOptions) -> Result<Packed, DatasetError> {
        let bad = finite::scan(&self);
        if let Some(&(first_row, field)) = bad.first() {
            let first_rows: Vec<usize> =
                bad.iter().take(finite::SHOWN_ROWS).map(|&(r, _)| r).collect();
            if !options.drop_nonfinite {
                let (key, key_row) = self.locate(first_row, field);
                return Err(DatasetError::NonFinite {
                    file: self.file,
                    count: bad.len(),
                    first_rows,
                    key,
                    key_row,
                });
            }
            for &(row, _) in &bad {
                self.keep[row] = false;
            }
            self.warnings.push(format!(
                "dropped {} rows holding NaN or infinity (first rows {first_rows:?})",
                bad.len()
            ));
        }

        // Where a kept row's successor in the same episode is gone, the episode now ends at the
        // kept row: mark it a timeout (a truncation: its s' is real and not terminal), so that
        // `episodes()` and anything that steps through the rows never joins two pieces.
        let mut cut = 0;
        for i in 0..self.rows.saturating_sub(1) {
            if self.keep[i] && !self.keep[i + 1] && !self.terminals[i] && !self.timeouts[i] {
                self.timeouts[i] = true;
                cut += 1;
            }
        }
        if cut > 0 {
            self.warnings.push(format!(
                "{cut} episodes end early because the rows after them were dropped: their last kept \
                 rows are marked as timeouts"
            ));
        }

        let runs = runs(&self.keep);
        let kept: usize = runs.iter().map(ExactSizeIterator::len).sum();
        if kept == 0 {
            return Err(DatasetError::Empty {
                file: self.file,
                reason: if self.rows == 0 && self.warnings.is_empty() {
                    "the file has no rows".into()
                } else if self.rows == 0 {
                    // A Minari file of empty episodes: what was skipped is the reason.
                    format!("the file has no rows ({})", self.warnings.join("; "))
                } else {
                    format!(
                        "none of its {} rows is usable ({})",
                        self.rows,
                        self.warnings.join("; ")
                    )
                },
            });
        }
        Ok(self.pack(&runs, kept))
    }

    /// Copies the kept rows, one contiguous run at a time (a slice copy per run, not per value).
    fn pack(self, runs: &[Range<usize>], kept: usize) -> Packed {
        let all = kept == self.rows;
        let take = |v: Vec<f32>, width: usize| -> Vec<f32> {
            if all {
                return v;
            }
            let mut out = Vec::with_capacity(kept * width);
            for r in runs {
                out.extend_from_slice(&v[r.start * width..r.end * width]);
            }
            out
        };
        let take_bool = |v: Vec<bool>| -> Vec<bool> {
            if all {
                return v;
            }
            runs.iter().flat_map(|r| v[r.clone()].iter().copied()).collect()
        };
        let take_f64 = |q: Option<(usize, Vec<f64>)>| {
            q.map(|(w, v)| {
                if all {
                    return (w, v);
                }
                let mut out = Vec::with_capacity(kept * w);
                for r in runs {
                    out.extend_from_slice(&v[r.start * w..r.end * w]);
                }
                (w, out)
            })
        };
        let d = self.obs_dim;
        let next_observations = match self.next {
            Next::Given(next) => take(next, d),
            Next::FromNextRow => {
                // Every kept row has a next row (see `boundaries::rebuildable`), so run r's
                // successors are rows r.start + 1 ..= r.end, all in range.
                let mut out = Vec::with_capacity(kept * d);
                for r in runs {
                    out.extend_from_slice(&self.observations[(r.start + 1) * d..(r.end + 1) * d]);
                }
                out
            }
        };
        Packed {
            obs_dim: d,
            act_dim: self.act_dim,
            observations: take(self.observations, d),
            actions: take(self.actions, self.act_dim),
            rewards: take(self.rewards, 1),
            next_observations,
            terminals: take_bool(self.terminals),
            timeouts: take_bool(self.timeouts),
            qpos: take_f64(self.qpos),
            qvel: take_f64(self.qvel),
            warnings: self.warnings,
        }
    }
}

/// The maximal runs of `true` in `keep`.
fn runs(keep: &[bool]) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &k) in keep.iter().enumerate() {
        match (k, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push(s..i);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push(s..keep.len());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_of_kept_rows() {
        assert_eq!(runs(&[true, true, false, true, false, false, true]), vec![0..2, 3..4, 6..7]);
        assert_eq!(runs(&[false, false]), Vec::<Range<usize>>::new());
    }

    #[test]
    fn locate_maps_minari_rows_to_episode_keys() {
        let t = Transitions {
            file: "m.hdf5".into(),
            rows: 5,
            obs_dim: 1,
            act_dim: 1,
            observations: vec![0.0; 5],
            actions: vec![0.0; 5],
            rewards: vec![0.0; 5],
            next: Next::Given(vec![0.0; 5]),
            terminals: vec![false; 5],
            timeouts: vec![false; 5],
            qpos: None,
            qvel: None,
            keep: vec![true; 5],
            origin: Origin::Episodes(vec![(0, "episode_0".into()), (3, "episode_1".into())]),
            warnings: vec![],
        };
        assert_eq!(t.locate(1, Field::Act), ("episode_0/actions".into(), 1));
        assert_eq!(t.locate(4, Field::NextObs), ("episode_1/observations".into(), 2));
        assert_eq!(t.locate(3, Field::Obs), ("episode_1/observations".into(), 0));
    }
}
