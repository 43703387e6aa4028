//! The EMO dynamics model (section 3.2): one Gaussian network, trained by algorithm 2.
//!
//! - [`data`]: inputs `[s, a]`, targets `[delta s, y]`, the holdout split, z-scoring statistics;
//! - [`network`]: the network of the spec in candle;
//! - [`loss`]: equations 2 (NLL) and 3 (entropy), weight decay, the bound term;
//! - [`adam`]: the optimiser, with state that can be checkpointed;
//! - [`fused`]: the same losses' gradient step written out by hand, the path training takes;
//! - [`warm_up`]: phase 1, NLL with early stopping;
//! - [`rollouts`]: algorithm 1, model rollouts with an exploration policy;
//! - [`regularise`]: phase 2, `L1 + alpha * L2`;
//! - [`export`]: to a `.emo` file; [`diagnostics`]: tables 4 and 5;
//! - [`train`]: the whole of algorithm 2; [`run`]: that with its files, as `emo-train model`
//!   and the pipeline run it;
//! - [`ensemble`]: the MOPO baseline's ensemble, trained the same way.

pub mod adam;
pub mod checkpoint;
pub mod data;
pub mod diagnostics;
pub mod ensemble;
pub mod export;
pub mod fused;
pub mod joint_warm_up;
pub mod loss;
pub mod network;
pub mod predictor;
pub mod regularise;
pub mod rollouts;
pub mod run;
pub mod train;
pub mod warm_up;

/// Gradient steps this process took in a phase, and the seconds they took (not checkpointed:
/// a resumed phase counts from its resume), for the reports' throughput.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepRate {
    /// Steps taken here.
    pub steps: usize,
    /// Seconds they took (the phase's loop, holdout checks and checkpoints included).
    pub seconds: f64,
}

impl StepRate {
    /// The rate from `start` with `steps` taken since.
    pub fn since(start: std::time::Instant, steps: usize) -> StepRate {
        StepRate { steps, seconds: start.elapsed().as_secs_f64() }
    }

    /// Steps a second, where any were timed.
    pub fn per_second(&self) -> Option<f64> {
        (self.seconds > 0.0 && self.steps > 0).then(|| self.steps as f64 / self.seconds)
    }
}

/// What training can fail on.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A tensor operation failed (a shape bug, or out of memory).
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// The dataset does not fit the configuration.
    #[error("dataset {path}: {reason}")]
    Data { path: String, reason: String },
    /// The trained network could not be written as a valid `.emo` file.
    #[error("exported model is invalid: {0}")]
    Export(#[from] emo_core::Error),
    /// A checkpoint cannot be written, read, or does not belong to this run.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// Training diverged.
    #[error("training diverged: {0}")]
    Diverged(String),
}

impl TrainError {
    /// The refusal of a network whose learned log-variance bounds crossed (`who` names it).
    pub fn crossed(who: &str, (i, max, min): (usize, f32, f32)) -> TrainError {
        TrainError::Diverged(format!(
            "{who}: the learned log-variance bounds crossed at output {i} (max {max:.2} <= min {min:.2}); \
             the bound term (network.bound_loss_weight) is too strong against this fit (network.nll_reduction)"
        ))
    }

    /// A divergence said to have happened in warm-up epoch `epoch` (other errors as they are).
    pub fn in_epoch(self, epoch: usize) -> TrainError {
        match self {
            TrainError::Diverged(what) => {
                TrainError::Diverged(format!("warm-up epoch {epoch}: {what}"))
            }
            other => other,
        }
    }
}
