//! `emo-train calibrate`: does `u(s, a)` track the model's true error? (beyond the paper)
//!
//! The paper claims `u` bounds the model's error away from the data; Yu et al. (2021) found
//! ensemble variance often does not track true error. With the real simulator this is measured:
//! - **in the data**: rows of D whose `infos/qpos` and `infos/qvel` give the simulator state:
//!   set it, step the row's action, compare the true next observation with the prediction;
//! - **out of the data**: from such states, random-policy rollouts in the real simulator for
//!   horizon 1..5: at each step `k` the pair `(s_k, a_k)` is `k - 1` random steps away from D.
//!
//! The error of a pair is the Euclidean norm of predicted minus true next observation. Reported:
//! mean `u` and mean error per group, and the Spearman rank correlation between `u` and the
//! error, as JSON and as a PNG scatter plot. Beside them, the reward: the model's `r(s, a)`
//! (learned, or the task's rule on the predicted velocity) against the simulator's, per group,
//! with their Pearson correlation. A model whose reward does not follow the action away from
//! the data gives the policy nothing to learn from but the penalty.

use std::path::{Path, PathBuf};

use emo_core::rng::{uniform_open0, Rng};
use emo_core::{Model, SplitMix64};
use emo_env::{Env, EnvError};
use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, DatasetError};
use crate::output::WriteError;

/// What calibration can fail on.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// A model query failed (a state the network overflows on).
    #[error("model query failed: {0}")]
    Query(emo_core::Error),
    /// The dataset cannot be read.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The dataset holds no simulator states.
    #[error("{path} has no infos/qpos and infos/qvel: its (s, a) pairs cannot be replayed in the simulator")]
    NoStates { path: PathBuf },
    /// Shapes disagree.
    #[error("{what}")]
    Shapes { what: String },
    /// The model's rules are another task's than the environment's.
    #[error("the model's rules were {0}")]
    WrongTask(#[from] crate::score::WrongTask),
    /// The dataset's file name names another task than the environment's (halfcheetah and
    /// walker2d share their state sizes, so the shapes alone let one's states into the other).
    #[error("{path}: the dataset's file name says it was {source}")]
    DatasetTask { path: PathBuf, source: crate::score::WrongTask },
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// An output cannot be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The plot cannot be drawn.
    #[error("cannot draw {path}: {reason}")]
    Plot { path: PathBuf, reason: String },
    /// A setting that would measure nothing.
    #[error("calibrate: {what} is 0, and needs to be at least 1 (nothing would be measured)")]
    Nothing { what: &'static str },
}

/// One measured pair.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Pair {
    /// 0 for rows of D, `k` for the `k`-th step of a random rollout from D (`k - 1` steps away).
    pub group: usize,
    /// `u(s, a)`.
    pub u: f64,
    /// `|| predicted s' - true s' ||`.
    pub error: f64,
    /// The model's `r(s, a)`.
    pub reward: f64,
    /// The simulator's reward.
    pub true_reward: f64,
}

/// The figures of one group of pairs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GroupStats {
    /// 0: the data; k: rollout step k.
    pub group: usize,
    /// Pairs.
    pub n: usize,
    /// Mean `u`.
    pub mean_u: f64,
    /// Mean true error.
    pub mean_error: f64,
    /// Spearman correlation of `u` and error within the group.
    pub spearman: f64,
    /// Mean model reward.
    pub mean_reward: f64,
    /// Mean simulator reward.
    pub mean_true_reward: f64,
    /// Mean `|model reward - simulator reward|`.
    pub mean_reward_error: f64,
    /// Pearson correlation of the model's and the simulator's reward within the group.
    pub reward_correlation: f64,
}

/// The report, as saved.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CalibrationReport {
    /// The environment.
    pub env: String,
    /// Spearman correlation of `u` and error over every pair.
    pub spearman: f64,
    /// Group 0 (the data), then rollout steps 1..=horizon.
    pub groups: Vec<GroupStats>,
    /// Largest difference between the dataset's own next observation and the simulator's on
    /// the replayed rows: 0 when the dataset was made with this simulator and environment.
    pub replay_max_abs_diff: f64,
}

/// Ranks (1-based, ties averaged).
pub fn ranks(xs: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..xs.len()).collect();
    idx.sort_by(|&a, &b| xs[a].total_cmp(&xs[b]));
    let mut r = vec![0.0; xs.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && xs[idx[j + 1]] == xs[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation (Pearson's on the ranks); NaN for fewer than 2 pairs or no spread.
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    pearson(&ranks(x), &ranks(y))
}

/// Pearson's correlation; NaN for fewer than 2 pairs or no spread.
pub fn pearson(rx: &[f64], ry: &[f64]) -> f64 {
    let n = rx.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let cov: f64 = rx.iter().zip(ry).map(|(a, b)| (a - mx) * (b - my)).sum();
    let vx: f64 = rx.iter().map(|a| (a - mx).powi(2)).sum();
    let vy: f64 = ry.iter().map(|b| (b - my).powi(2)).sum();
    cov / (vx * vy).sqrt()
}

fn f32s(x: &[f64]) -> Vec<f32> {
    x.iter().map(|&v| v as f32).collect()
}

/// How much to measure (the `emo-train calibrate` flags of the same names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::Args)]
pub struct CalibrationSettings {
    /// Rows of the dataset to start from.
    #[arg(long, default_value_t = 1000)]
    pub samples: usize,
    /// Random-policy rollout horizon.
    #[arg(long, default_value_t = 5)]
    pub horizon: usize,
    /// Seed of the row choice and the random actions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        CalibrationSettings { samples: 1000, horizon: 5, seed: 0 }
    }
}

/// Measures `model` in `env` from `settings.samples` rows of `ds`, with random rollouts of
/// `settings.horizon` steps.
pub fn calibrate(
    model: &Model<'_>,
    env: &mut dyn Env,
    ds: &Dataset,
    settings: &CalibrationSettings,
) -> Result<(CalibrationReport, Vec<Pair>), CalibrateError> {
    let CalibrationSettings { samples, horizon, seed } = *settings;
    for (what, n) in [("--samples", samples), ("--horizon", horizon)] {
        if n == 0 {
            return Err(CalibrateError::Nothing { what });
        }
    }
    let (Some((nq, qpos)), Some((nv, qvel))) = (&ds.qpos, &ds.qvel) else {
        return Err(CalibrateError::NoStates { path: ds.path.clone() });
    };
    if (*nq, *nv) != env.state_dims()
        || (model.obs_dim(), model.act_dim()) != (env.obs_dim(), env.act_dim())
    {
        return Err(CalibrateError::Shapes {
            what: format!(
                "model obs {} act {}, dataset qpos {nq} qvel {nv}, {} obs {} act {} with qpos/qvel {:?}",
                model.obs_dim(),
                model.act_dim(),
                env.name(),
                env.obs_dim(),
                env.act_dim(),
                env.state_dims()
            ),
        });
    }
    crate::score::check_rules(&model.file().rules, env)?;
    crate::score::check_file_name(&ds.path, env)
        .map_err(|source| CalibrateError::DatasetTask { path: ds.path.clone(), source })?;
    let d = model.obs_dim();
    let (mut next, mut var) = (vec![0.0f32; d], vec![0.0f32; d + 1]);
    let mut rng = SplitMix64::new(seed);
    let mut pairs = Vec::new();
    let mut replay_max_abs_diff = 0.0f64;
    let (low, high) = {
        let (l, h) = env.action_bounds();
        (l.to_vec(), h.to_vec())
    };
    let mut measure = |obs: &[f64],
                       act: &[f64],
                       truth: &emo_env::Step,
                       group: usize|
     -> Result<Pair, CalibrateError> {
        let step = model
            .predict(&f32s(obs), &f32s(act), &mut next, &mut var)
            .map_err(CalibrateError::Query)?;
        let error = next
            .iter()
            .zip(&truth.obs)
            .map(|(p, t)| (f64::from(*p) - t).powi(2))
            .sum::<f64>()
            .sqrt();
        Ok(Pair {
            group,
            u: f64::from(step.uncertainty),
            error,
            reward: f64::from(step.reward),
            true_reward: truth.reward,
        })
    };
    for _ in 0..samples {
        let i = (rng.next_u64() % ds.len() as u64) as usize;
        let obs = env.set_state(&qpos[i * nq..(i + 1) * nq], &qvel[i * nv..(i + 1) * nv])?;
        let act: Vec<f64> = ds.act(i).iter().map(|&v| f64::from(v)).collect();
        let truth = env.step(&act)?;
        for (t, s2) in truth.obs.iter().zip(ds.next_obs(i)) {
            replay_max_abs_diff = replay_max_abs_diff.max((t - f64::from(*s2)).abs());
        }
        pairs.push(measure(&obs, &act, &truth, 0)?);
        // Out of the data: random actions from the same real state.
        let mut s = env.set_state(&qpos[i * nq..(i + 1) * nq], &qvel[i * nv..(i + 1) * nv])?;
        for k in 1..=horizon {
            let act: Vec<f64> = low
                .iter()
                .zip(&high)
                .map(|(lo, hi)| lo + (hi - lo) * f64::from(uniform_open0(&mut rng)))
                .collect();
            let truth = env.step(&act)?;
            pairs.push(measure(&s, &act, &truth, k)?);
            if truth.done() {
                break;
            }
            s = truth.obs;
        }
    }
    let stats = |group: usize| {
        let g: Vec<&Pair> = pairs.iter().filter(|p| p.group == group).collect();
        let n = g.len().max(1) as f64;
        let (u, e): (Vec<f64>, Vec<f64>) = g.iter().map(|p| (p.u, p.error)).unzip();
        let (r, t): (Vec<f64>, Vec<f64>) = g.iter().map(|p| (p.reward, p.true_reward)).unzip();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / n;
        GroupStats {
            group,
            n: g.len(),
            mean_u: mean(&u),
            mean_error: mean(&e),
            spearman: spearman(&u, &e),
            mean_reward: mean(&r),
            mean_true_reward: mean(&t),
            mean_reward_error: g.iter().map(|p| (p.reward - p.true_reward).abs()).sum::<f64>() / n,
            reward_correlation: pearson(&r, &t),
        }
    };
    let groups = (0..=horizon).map(stats).collect();
    let (u, e): (Vec<f64>, Vec<f64>) = pairs.iter().map(|p| (p.u, p.error)).unzip();
    Ok((
        CalibrationReport {
            env: env.name().into(),
            spearman: spearman(&u, &e),
            groups,
            replay_max_abs_diff,
        },
        pairs,
    ))
}

/// The scatter plot of `u` against the true error, log-log, one colour per group.
pub fn plot_scatter(pairs: &[Pair], horizon: usize, path: &Path) -> Result<(), CalibrateError> {
    use plotters::prelude::*;
    let err = |e: &dyn std::fmt::Display| CalibrateError::Plot {
        path: path.into(),
        reason: e.to_string(),
    };
    let tiny = 1e-6;
    let (umin, umax) =
        pairs.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.u.max(tiny)), b.max(p.u)));
    let (emin, emax) = pairs
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.error.max(tiny)), b.max(p.error)));
    crate::curve::write_png(path, (900, 700), &err, |root, labelled| {
        let mut builder = ChartBuilder::on(root);
        builder.margin(20);
        if labelled {
            builder
                .caption("u(s, a) against the true one-step error", ("sans-serif", 24))
                .x_label_area_size(50)
                .y_label_area_size(70);
        }
        let mut chart = builder
            .build_cartesian_2d(
                (umin * 0.9..umax * 1.1).log_scale(),
                (emin * 0.9..emax * 1.1).log_scale(),
            )
            .map_err(|e| err(&e))?;
        let mut mesh = chart.configure_mesh();
        if labelled {
            mesh.x_desc("u(s, a)")
                .y_desc("|| predicted s' - true s' ||")
                .x_label_formatter(&|v| format!("{v:.3}"))
                .y_label_formatter(&|v| format!("{v:.3}"));
        } else {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw().map_err(|e| err(&e))?;
        for g in 0..=horizon {
            let colour = Palette99::pick(g).to_rgba();
            let series =
                chart
                    .draw_series(pairs.iter().filter(|p| p.group == g).map(|p| {
                        Circle::new((p.u.max(tiny), p.error.max(tiny)), 2, colour.filled())
                    }))
                    .map_err(|e| err(&e))?;
            if labelled {
                let name = if g == 0 { "data".to_string() } else { format!("rollout step {g}") };
                series.label(name).legend(move |(x, y)| Circle::new((x, y), 4, colour.filled()));
            }
        }
        if labelled {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(&e))?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spearman_of_known_rankings() {
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[10.0, 20.0, 30.0, 40.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        // Monotone but not linear: still 1.
        assert!((spearman(&[1.0, 2.0, 3.0], &[1.0, 100.0, 1e6]) - 1.0).abs() < 1e-12);
        // Ties share the average rank: x ranks 1.5 1.5 3, y ranks 1 2 3 -> r = sqrt(3)/2.
        assert!((spearman(&[5.0, 5.0, 7.0], &[1.0, 2.0, 3.0]) - 0.75f64.sqrt()).abs() < 1e-12);
        assert_eq!(ranks(&[3.0, 1.0, 2.0, 1.0]), vec![4.0, 1.5, 3.0, 1.5]);
    }
}
