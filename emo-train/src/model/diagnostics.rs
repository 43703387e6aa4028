//! The paper's tables 4 and 5 for a trained model: mean `u(s, a)` over samples of D and over
//! random-policy rollouts of horizon 2 and 5.
//!
//! Computed with `emo-core` on the exported file, so the numbers describe the model as it is
//! deployed. A rollout starts at a state of D, takes uniform random actions in the action box,
//! follows the predicted mean and stops where the termination rule says; its mean is over
//! every step it took (the first step's state is in D, its action is not).

use emo_core::rng::uniform_open0;
use emo_core::{Model, SplitMix64};
use serde::Serialize;

use super::data::{sample_rows, TrainingData};
use super::TrainError;
use crate::config::ModelConfig;

/// Tables 4 and 5 for one model.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Diagnostics {
    /// Mean `u` over samples of D (table 4's column).
    pub mean_u_data: f64,
    /// Mean `u` over random-policy rollouts of horizon 2 (table 5).
    pub mean_u_rollouts_h2: f64,
    /// Mean `u` over random-policy rollouts of horizon 5 (table 5).
    pub mean_u_rollouts_h5: f64,
    /// `mean_u_rollouts_h5 / mean_u_data`: how much more uncertain the model is away from D.
    pub ood_ratio_h5: f64,
    /// Samples of D and rollout starts used.
    pub samples: usize,
}

impl Diagnostics {
    /// One line for the user.
    pub fn summary(&self) -> String {
        format!(
            "mean u: data {:.4}, rollouts h=2 {:.4}, h=5 {:.4} (OOD/data ratio {:.2})",
            self.mean_u_data, self.mean_u_rollouts_h2, self.mean_u_rollouts_h5, self.ood_ratio_h5
        )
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
    let mut sum = 0.0f64;
    for &r in &rows {
        let x = &data.inputs[r * (d + a)..(r + 1) * (d + a)];
        sum += f64::from(model.predict(&x[..d], &x[d..], &mut next, &mut var)?.uncertainty);
    }
    let mean_u_data = sum / n.max(1) as f64;
    let mut rollout_mean = |horizon: usize| -> Result<f64, TrainError> {
        let (mut sum, mut count) = (0.0f64, 0usize);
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
                sum += f64::from(step.uncertainty);
                count += 1;
                if step.done {
                    break;
                }
                s.copy_from_slice(&next);
            }
        }
        Ok(sum / count.max(1) as f64)
    };
    let h2 = rollout_mean(2)?;
    let h5 = rollout_mean(5)?;
    Ok(Diagnostics {
        mean_u_data,
        mean_u_rollouts_h2: h2,
        mean_u_rollouts_h5: h5,
        ood_ratio_h5: h5 / mean_u_data,
        samples: n,
    })
}
