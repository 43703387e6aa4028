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

/// Per-column mean and std (population) over `rows`, in f64, the variance from the deviations
/// (two passes: `E[x^2] - E[x]^2` cancels to a spurious ~1e-9 on a constant column of 0.1).
/// A column whose spread is within float32's rounding of its mean is constant and gets std 1:
/// dividing by a std of rounding noise would turn any other value of it into ~1e5 as an input.
fn column_stats(x: &[f32], width: usize, rows: &[usize]) -> (Vec<f32>, Vec<f32>) {
    let n = rows.len().max(1) as f64;
    let mut sum = vec![0f64; width];
    for &r in rows {
        for (s, &v) in sum.iter_mut().zip(&x[r * width..(r + 1) * width]) {
            *s += f64::from(v);
        }
    }
    let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
    let mut sq = vec![0f64; width];
    for &r in rows {
        for ((s, &v), m) in sq.iter_mut().zip(&x[r * width..(r + 1) * width]).zip(&mean) {
            *s += (f64::from(v) - m).powi(2);
        }
    }
    let std = sq
        .iter()
        .zip(&mean)
        .map(|(s, m)| {
            let sd = (s / n).sqrt();
            // f32's epsilon is 1.2e-7: a spread of a few of its units is rounding, not data.
            if sd <= CONSTANT_SPREAD * m.abs().max(1.0) {
                1.0
            } else {
                sd as f32
            }
        })
        .collect();
    (mean.iter().map(|&m| m as f32).collect(), std)
}

/// The relative spread (of `max(|mean|, 1)`) at or below which a column counts as constant.
const CONSTANT_SPREAD: f64 = 1e-6;

#[cfg(test)]
mod tests {
    use super::column_stats;

    #[test]
    fn a_constant_column_gets_std_1_and_others_their_population_std() {
        // One-pass E[x^2] - E[x]^2 gave a std of 6e-9 for 1,000 rows of 0.1.
        let rows: Vec<usize> = (0..1000).collect();
        let x: Vec<f32> = (0..1000).flat_map(|i| [0.1, 3.3, i as f32]).collect();
        let (mean, std) = column_stats(&x, 3, &rows);
        assert_eq!((std[0], std[1]), (1.0, 1.0));
        assert!((mean[0] - 0.1).abs() < 1e-7 && (mean[1] - 3.3).abs() < 1e-6);
        // 0..999: mean 499.5, population variance (n^2 - 1) / 12.
        let expected = ((1000.0f64 * 1000.0 - 1.0) / 12.0).sqrt() as f32;
        assert_eq!((mean[2], std[2]), (499.5, expected));
        // Only the rows asked for: a column that varies elsewhere is constant on them.
        let (_, std) = column_stats(&x, 3, &[5, 5, 5]);
        assert_eq!(std[2], 1.0);
    }
}
