//! The paper's tables 4 and 5 for a trained model: mean `u(s, a)` over samples of D and over
//! random-policy rollouts of horizon 2 and 5, in the training penalty and, always, in
//! `sqrt(det Sigma)`, the measure the paper's tables are printed in (table 5's D column equals
//! table 4's `sqrt(det Sigma)`), so runs trained with either penalty compare with the paper.
//!
//! Computed with `emo-core` on the exported file, so the numbers describe the model as it is
//! deployed. A rollout starts at a state of D, takes uniform random actions in the action box,
//! follows the predicted mean and stops where the termination rule says; its mean is over
//! every step it took (the first step's state is in D, its action is not).

use emo_core::pessimistic_mdp::log_sqrt_det;
use emo_core::rng::uniform_open0;
use emo_core::{Model, SplitMix64};
use serde::{Deserialize, Deserializer, Serialize};

use super::data::{sample_rows, TrainingData};
use super::TrainError;
use crate::config::ModelConfig;

/// Tables 4 and 5 for one model.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Diagnostics {
    /// Mean `u` over samples of D (table 4's column).
    #[serde(deserialize_with = "null_as_nan")]
    pub mean_u_data: f64,
    /// Mean `u` over random-policy rollouts of horizon 2 (table 5).
    #[serde(deserialize_with = "null_as_nan")]
    pub mean_u_rollouts_h2: f64,
    /// Mean `u` over random-policy rollouts of horizon 5 (table 5).
    #[serde(deserialize_with = "null_as_nan")]
    pub mean_u_rollouts_h5: f64,
    /// `mean_u_rollouts_h5 / mean_u_data`: how much more uncertain the model is away from D.
    #[serde(deserialize_with = "null_as_nan")]
    pub ood_ratio_h5: f64,
    /// Samples of D and rollout starts used.
    pub samples: usize,
    /// The same three means in `sqrt(det Sigma)` over all `d + 1` outputs, whatever the
    /// training penalty (absent, as zeros, in reports written before it was measured).
    #[serde(default)]
    pub sqrt_det: SqrtDet,
}

/// Tables 4 and 5 in `sqrt(det Sigma)`, averaged in f64 (`sqrt(det Sigma)` of 18 small
/// variances can be below f32's range, so each step's value is `exp` of
/// [`log_sqrt_det`] taken in f64).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct SqrtDet {
    /// Mean over samples of D.
    #[serde(deserialize_with = "null_as_nan")]
    pub data: f64,
    /// Mean over random-policy rollouts of horizon 2.
    #[serde(deserialize_with = "null_as_nan")]
    pub rollouts_h2: f64,
    /// Mean over random-policy rollouts of horizon 5.
    #[serde(deserialize_with = "null_as_nan")]
    pub rollouts_h5: f64,
    /// `rollouts_h5 / data`.
    #[serde(deserialize_with = "null_as_nan")]
    pub ood_ratio_h5: f64,
}

/// A mean or ratio that is not a finite number is written by serde_json as `null` (a ratio
/// over a `u` of 0 on D: under the det penalty emo-core's f32 product of 18 small variances can
/// underflow to 0). Read back as NaN, so a report holding one is still read, by a resumed run
/// and by `table`, and says NaN where it was written, rather than failing as not a number.
fn null_as_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl Diagnostics {
    /// One line for the user.
    pub fn summary(&self) -> String {
        let d = &self.sqrt_det;
        format!(
            "mean u: data {:.4}, rollouts h=2 {:.4}, h=5 {:.4} (OOD/data ratio {:.2}); \
             sqrt(det Sigma): {:.3e}, {:.3e}, {:.3e} (ratio {:.2})",
            self.mean_u_data,
            self.mean_u_rollouts_h2,
            self.mean_u_rollouts_h5,
            self.ood_ratio_h5,
            d.data,
            d.rollouts_h2,
            d.rollouts_h5,
            d.ood_ratio_h5
        )
    }
}

/// Running sums of `u` and `sqrt(det Sigma)` over predicted steps.
#[derive(Default)]
struct Means {
    u: f64,
    sqrt_det: f64,
    count: usize,
    log_var: Vec<f32>,
}

impl Means {
    fn add(&mut self, u: f32, variance: &[f32]) {
        self.log_var.clear();
        self.log_var.extend(variance.iter().map(|v| v.ln()));
        self.u += f64::from(u);
        self.sqrt_det += f64::from(log_sqrt_det(&self.log_var)).exp();
        self.count += 1;
    }

    fn mean(&self) -> (f64, f64) {
        let n = self.count.max(1) as f64;
        (self.u / n, self.sqrt_det / n)
    }
}

/// Measures the model in `bytes` on `data`.
pub fn diagnostics(
    bytes: &[u8],
    data: &TrainingData,
    cfg: &ModelConfig,
    rng: &mut SplitMix64,
) -> Result<Diagnostics, TrainError> {
    let model = Model::load(bytes)?;
    let n = cfg.diagnostics.samples;
    let (d, a) = (data.obs_dim, data.act_dim);
    let (mut next, mut var) = (vec![0.0f32; d], vec![0.0f32; d + 1]);
    let rows = sample_rows(&data.train, n, rng);
    let mut on_data = Means::default();
    for &r in &rows {
        let x = &data.inputs[r * (d + a)..(r + 1) * (d + a)];
        let step = model.predict(&x[..d], &x[d..], &mut next, &mut var)?;
        on_data.add(step.uncertainty, &var);
    }
    let mut rollout_mean = |horizon: usize| -> Result<(f64, f64), TrainError> {
        let mut means = Means::default();
        let mut act = vec![0.0f32; a];
        for &r in &sample_rows(&data.train, n, rng) {
            let mut s = data.state(r).to_vec();
            for _ in 0..horizon {
                act.iter_mut().for_each(|x| *x = 2.0 * uniform_open0(rng) - 1.0);
                let step = match model.predict(&s, &act, &mut next, &mut var) {
                    Ok(step) => step,
                    // A rollout that left every scale the network can represent has ended.
                    Err(emo_core::Error::NonFiniteOutput) => break,
                    Err(e) => return Err(e.into()),
                };
                means.add(step.uncertainty, &var);
                if step.done {
                    break;
                }
                s.copy_from_slice(&next);
            }
        }
        Ok(means.mean())
    };
    let (u_data, det_data) = on_data.mean();
    let (u_h2, det_h2) = rollout_mean(2)?;
    let (u_h5, det_h5) = rollout_mean(5)?;
    Ok(Diagnostics {
        mean_u_data: u_data,
        mean_u_rollouts_h2: u_h2,
        mean_u_rollouts_h5: u_h5,
        ood_ratio_h5: u_h5 / u_data,
        samples: n,
        sqrt_det: SqrtDet {
            data: det_data,
            rollouts_h2: det_h2,
            rollouts_h5: det_h5,
            ood_ratio_h5: det_h5 / det_data,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ratio_over_a_u_of_zero_is_written_and_read_back_as_nan() {
        let d = Diagnostics {
            mean_u_data: 0.0,
            mean_u_rollouts_h2: 0.5,
            mean_u_rollouts_h5: 1.0,
            ood_ratio_h5: 1.0 / 0.0,
            samples: 3,
            sqrt_det: SqrtDet {
                data: 0.0,
                rollouts_h2: 0.0,
                rollouts_h5: 0.0,
                ood_ratio_h5: f64::NAN,
            },
        };
        let text = serde_json::to_string(&d).unwrap();
        assert!(text.contains("\"ood_ratio_h5\":null"), "{text}");
        let back: Diagnostics = serde_json::from_str(&text).unwrap();
        assert!(back.ood_ratio_h5.is_nan() && back.sqrt_det.ood_ratio_h5.is_nan());
        assert_eq!((back.mean_u_data, back.mean_u_rollouts_h5, back.samples), (0.0, 1.0, 3));
        assert!(back.summary().contains("ratio NaN"), "{}", back.summary());
    }
}
