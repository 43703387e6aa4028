//! The supervised view of a dataset: inputs `[s, a]`, targets `[delta s, y]`, the split.
//!
//! `y` is the reward, or in the known-reward mode the task's forward velocity, computed with
//! [`emo_core::Task::velocity`], the inverse of the reward rule the model file carries. Targets
//! are not normalised (as in MOPO's code); inputs are z-scored with statistics of the training
//! rows only, so the holdout measures generalisation honestly.

use emo_core::rng::Rng;
use emo_core::{SplitMix64, Task};

use crate::dataset::Dataset;

/// Inputs, targets and the split, row-major.
#[derive(Debug, Clone)]
pub struct TrainingData {
    /// State dimension `d`.
    pub obs_dim: usize,
    /// Action dimension.
    pub act_dim: usize,
    /// `[s, a]` per row.
    pub inputs: Vec<f32>,
    /// `[s' - s, y]` per row.
    pub targets: Vec<f32>,
    /// Rows to train on.
    pub train: Vec<usize>,
    /// Rows held out for early stopping.
    pub holdout: Vec<usize>,
    /// Mean of each input over the training rows.
    pub input_mean: Vec<f32>,
    /// Std of each input over the training rows (1 where it is below 1e-12).
    pub input_std: Vec<f32>,
}

impl TrainingData {
    /// Builds the view; `task` selects the known-reward mode.
    pub fn new(
        ds: &Dataset,
        task: Option<Task>,
        holdout_fraction: f64,
        holdout_max: usize,
        rng: &mut SplitMix64,
    ) -> Self {
        let (d, a, n) = (ds.obs_dim, ds.act_dim, ds.len());
        let mut inputs = Vec::with_capacity(n * (d + a));
        let mut targets = Vec::with_capacity(n * (d + 1));
        for i in 0..n {
            let (s, act, s2) = (ds.obs(i), ds.act(i), ds.next_obs(i));
            inputs.extend_from_slice(s);
            inputs.extend_from_slice(act);
            targets.extend(s2.iter().zip(s).map(|(x2, x)| x2 - x));
            let r = ds.rewards[i];
            targets.push(match task {
                Some(t) => t.velocity(r, act),
                None => r,
            });
        }
        let mut order: Vec<usize> = (0..n).collect();
        shuffle(&mut order, rng);
        let n_holdout = ((n as f64 * holdout_fraction).round() as usize)
            .min(holdout_max)
            .min(n.saturating_sub(1));
        let holdout = order[..n_holdout].to_vec();
        let train = order[n_holdout..].to_vec();
        let (input_mean, input_std) = column_stats(&inputs, d + a, &train);
        TrainingData {
            obs_dim: d,
            act_dim: a,
            inputs,
            targets,
            train,
            holdout,
            input_mean,
            input_std,
        }
    }

    /// Input width `d + act`.
    pub fn in_dim(&self) -> usize {
        self.obs_dim + self.act_dim
    }

    /// Output width `d + 1`.
    pub fn out_dim(&self) -> usize {
        self.obs_dim + 1
    }

    /// The inputs and targets of `rows`, row-major.
    pub fn gather(&self, rows: &[usize]) -> (Vec<f32>, Vec<f32>) {
        let (i, o) = (self.in_dim(), self.out_dim());
        let mut x = Vec::with_capacity(rows.len() * i);
        let mut y = Vec::with_capacity(rows.len() * o);
        for &r in rows {
            x.extend_from_slice(&self.inputs[r * i..(r + 1) * i]);
            y.extend_from_slice(&self.targets[r * o..(r + 1) * o]);
        }
        (x, y)
    }

    /// The state `s` of row `r`.
    pub fn state(&self, r: usize) -> &[f32] {
        let i = self.in_dim();
        &self.inputs[r * i..r * i + self.obs_dim]
    }
}

/// Fisher-Yates with the run's generator.
pub fn shuffle(xs: &mut [usize], rng: &mut SplitMix64) {
    for i in (1..xs.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        xs.swap(i, j);
    }
}

/// `n` rows drawn uniformly with replacement from `rows`.
pub fn sample_rows(rows: &[usize], n: usize, rng: &mut SplitMix64) -> Vec<usize> {
    (0..n).map(|_| rows[(rng.next_u64() % rows.len() as u64) as usize]).collect()
}

/// Per-column mean and std (population) over `rows`, in f64.
fn column_stats(x: &[f32], width: usize, rows: &[usize]) -> (Vec<f32>, Vec<f32>) {
    let mut sum = vec![0f64; width];
    let mut sq = vec![0f64; width];
    for &r in rows {
        for (k, &v) in x[r * width..(r + 1) * width].iter().enumerate() {
            sum[k] += f64::from(v);
            sq[k] += f64::from(v) * f64::from(v);
        }
    }
    let n = rows.len().max(1) as f64;
    let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
    let std = sq
        .iter()
        .zip(&mean)
        .map(|(s, m)| {
            let sd = (s / n - m * m).max(0.0).sqrt();
            if sd < 1e-12 {
                1.0
            } else {
                sd as f32
            }
        })
        .collect();
    (mean.iter().map(|&m| m as f32).collect(), std)
}
