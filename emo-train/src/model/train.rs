//! Algorithm 2 end to end: warm-up, export of the NLL model, regularisation, export of the EMO
//! model, and the diagnostics of both.
//!
//! Randomness comes from the config's seed through separate streams (initialisation, split,
//! warm-up batches, regularisation batches and rollouts, diagnostics), so changing one phase's
//! draws does not shift another's, and the same seed on the same machine gives the same bytes.

use candle_core::Device;
use emo_core::SplitMix64;
use serde::Serialize;

use super::checkpoint::{Checkpointer, Restored, Saved};
use super::data::TrainingData;
use super::diagnostics::{diagnostics, Diagnostics};
use super::export::{export, Provenance};
use super::network::GaussianNet;
use super::regularise::{regularise, RegulariseReport, Target};
use super::warm_up::{warm_up, WarmUpReport};
use super::TrainError;
use crate::config::ModelConfig;
use crate::dataset::Dataset;
use crate::output::write_atomic;

/// Where a long run reports how it is going (progress bars, metrics files); every method
/// defaults to doing nothing.
pub trait Observer {
    /// A phase of `total` units begins.
    fn phase(&mut self, _name: &str, _total: u64) {}
    /// `n` units of the current phase are done.
    fn advance(&mut self, _n: u64) {}
    /// A resumed run takes over a phase with `done` units finished by the run it resumes:
    /// the position moves as by [`Observer::advance`], but none of that work took time here
    /// (a rate or time left counts only what this process does).
    fn resumed_at(&mut self, done: u64) {
        self.advance(done);
    }
    /// One metrics record (a JSON object), for the metrics file.
    fn record(&mut self, _record: &serde_json::Value) {}
    /// A line for the user.
    fn message(&mut self, _text: &str) {}
    /// The metrics file the records go to, if any: checkpoints note its length, so that a
    /// resumed run cuts off what the killed run logged after its last checkpoint.
    fn metrics_file(&self) -> Option<&std::path::Path> {
        None
    }
}

/// An observer that ignores everything.
#[derive(Debug, Default)]
pub struct Quiet;

impl Observer for Quiet {}

/// A seeded generator for one purpose of the run.
pub fn stream(seed: u64, purpose: u64) -> SplitMix64 {
    SplitMix64::new(seed ^ purpose.wrapping_mul(0xd1b5_4a32_d192_ed03))
}

/// The streams.
pub mod purpose {
    /// Network initialisation.
    pub const INIT: u64 = 1;
    /// Holdout split.
    pub const SPLIT: u64 = 2;
    /// Warm-up batches.
    pub const WARM_UP: u64 = 3;
    /// Regularisation batches and rollouts.
    pub const REGULARISE: u64 = 4;
    /// Diagnostics.
    pub const DIAGNOSTICS: u64 = 5;
}

/// Everything a run produces.
#[derive(Debug)]
pub struct TrainOutput {
    /// The warm-up (NLL-only) model as a `.emo` file: the paper's `NLL + SAC` baselines use it.
    pub warm_up_model: Vec<u8>,
    /// The regularised (EMO) model as a `.emo` file.
    pub model: Vec<u8>,
    /// The summary of both phases and both models' diagnostics.
    pub report: TrainReport,
}

/// What a run measured, saved as JSON beside the model.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct TrainReport {
    /// Weights and biases of the dynamics network (the paper: about 0.34M for its model).
    pub parameter_count: usize,
    /// Rows used for training and held out.
    pub train_rows: usize,
    /// Rows held out.
    pub holdout_rows: usize,
    /// Phase 1.
    pub warm_up: WarmUpReport,
    /// Phase 2.
    pub regularise: RegulariseReport,
    /// Tables 4 and 5 for the warm-up model.
    pub warm_up_diagnostics: Diagnostics,
    /// Tables 4 and 5 for the EMO model.
    pub diagnostics: Diagnostics,
}

/// The run's training rows and holdout of `ds`: the split every phase of a run (and algorithm
/// 4, and each ensemble member) shares, from the config's seed.
pub fn training_data(ds: &Dataset, cfg: &ModelConfig) -> TrainingData {
    TrainingData::new(
        ds,
        cfg.known_reward_task(),
        cfg.warm_up.holdout_fraction,
        cfg.warm_up.holdout_max,
        &mut stream(cfg.seed, purpose::SPLIT),
    )
}

/// [`training_data`], refused where the data is wider than a `.emo` file holds, there is
/// nothing to train on, the config's log-variance bounds would let the penalty of a model of
/// this width overflow, or the config's task has other shapes than the data (`emo-train model`
/// checks it before its first write).
pub fn checked_training_data(ds: &Dataset, cfg: &ModelConfig) -> Result<TrainingData, TrainError> {
    let refuse = |reason: String| TrainError::Data { path: ds.path.display().to_string(), reason };
    // Checked before any work: emo-core's fixed buffers set these limits, and a wider model
    // would train to the end and then fail to export.
    use emo_core::limits::{MAX_ACT, MAX_OBS};
    if ds.obs_dim > MAX_OBS || ds.act_dim > MAX_ACT {
        return Err(refuse(format!(
            "obs {} act {}: a .emo model holds at most {MAX_OBS} observation and {MAX_ACT} \
             action dimensions (emo-core's fixed buffers, docs/format.md)",
            ds.obs_dim, ds.act_dim
        )));
    }
    let data = training_data(ds, cfg);
    if data.train.is_empty() {
        return Err(refuse("no rows to train on".into()));
    }
    cfg.check_log_var_bounds(data.out_dim()).map_err(|e| refuse(e.to_string()))?;
    if let Some(task) = cfg.task() {
        if (task.obs_dim(), task.act_dim()) != (data.obs_dim, data.act_dim) {
            return Err(refuse(format!(
                "obs {} act {} do not match task {} (obs {} act {}): choose a preset or mdp.task for this dataset",
                data.obs_dim,
                data.act_dim,
                task.name(),
                task.obs_dim(),
                task.act_dim()
            )));
        }
    }
    Ok(data)
}

/// Trains the EMO dynamics model of `cfg` on `ds`.
pub fn train(
    ds: &Dataset,
    cfg: &ModelConfig,
    observer: &mut dyn Observer,
) -> Result<TrainOutput, TrainError> {
    train_with_checkpoints(ds, cfg, observer, None, false)
}

/// As [`train`], saving checkpoints with `checkpoint` and, with `resume`, continuing from the
/// last one (a run with none starts from the beginning).
pub fn train_with_checkpoints(
    ds: &Dataset,
    cfg: &ModelConfig,
    observer: &mut dyn Observer,
    mut checkpoint: Option<&mut Checkpointer>,
    resume: bool,
) -> Result<TrainOutput, TrainError> {
    let dev = Device::Cpu;
    let data = checked_training_data(ds, cfg)?;
    let net = GaussianNet::new(&cfg.network, &data, &mut stream(cfg.seed, purpose::INIT), &dev)?;
    let parameter_count = net.parameter_count();
    observer.message(&format!(
        "dynamics network: {} -> {:?} -> 2 x {}: {parameter_count} parameters; {} training rows, {} held out",
        data.in_dim(),
        cfg.network.hidden,
        data.out_dim(),
        data.train.len(),
        data.holdout.len()
    ));
    let provenance = Provenance::of(ds, cfg);
    let restored = match (&mut checkpoint, resume) {
        (Some(c), true) => c.load(&dev)?,
        _ => None,
    };

    let (warm, warm_up_model, warm_up_diagnostics) = match &restored {
        Some(Restored {
            saved: Saved::Regularise { warm_up, warm_up_diagnostics, .. }, ..
        }) => {
            let path = checkpoint.as_ref().map(|c| c.warm_up_model_path()).unwrap_or_default();
            let bytes = std::fs::read(&path)
                .map_err(|e| TrainError::Checkpoint(format!("{}: {e}", path.display())))?;
            observer.message("resuming after the warm-up");
            (warm_up.clone(), bytes, warm_up_diagnostics.clone())
        }
        _ => {
            let warm = warm_up(
                &net,
                &data,
                cfg,
                &mut stream(cfg.seed, purpose::WARM_UP),
                observer,
                checkpoint.as_deref_mut(),
                restored.as_ref(),
            )?;
            let bytes = export(&net, cfg, &provenance)?;
            let diag =
                diagnostics(&bytes, &data, cfg, &mut stream(cfg.seed, purpose::DIAGNOSTICS))?;
            if let Some(c) = checkpoint.as_deref_mut() {
                write_atomic(&c.warm_up_model_path(), &bytes)
                    .map_err(|e| TrainError::Checkpoint(e.to_string()))?;
            }
            (warm, bytes, diag)
        }
    };
    observer.message(&format!("warm-up model: {}", warm_up_diagnostics.summary()));

    let reg_resume = restored.as_ref().filter(|r| matches!(r.saved, Saved::Regularise { .. }));
    // The warm-up model as its file has it: on a resumed run `net` is the checkpoint's.
    let warm_up_net =
        GaussianNet::from_file(&emo_core::Model::load(&warm_up_model)?.file().dynamics, &dev)?;
    let reg = regularise(
        Target { net: &net, data: &data, cfg },
        &warm_up_net,
        &mut stream(cfg.seed, purpose::REGULARISE),
        observer,
        checkpoint.map(|c| (c, &warm, &warm_up_diagnostics)),
        reg_resume,
    )?;
    let model = export(&net, cfg, &provenance)?;
    let diagnostics = diagnostics(&model, &data, cfg, &mut stream(cfg.seed, purpose::DIAGNOSTICS))?;
    observer.message(&format!("EMO model:     {}", diagnostics.summary()));

    Ok(TrainOutput {
        warm_up_model,
        model,
        report: TrainReport {
            parameter_count,
            train_rows: data.train.len(),
            holdout_rows: data.holdout.len(),
            warm_up: warm,
            regularise: reg,
            warm_up_diagnostics,
            diagnostics,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dataset(obs_dim: usize, act_dim: usize, rows: usize) -> Dataset {
        let (obs, act) = (vec![0.5; rows * obs_dim], vec![0.1; rows * act_dim]);
        let next = vec![0.6; rows * obs_dim];
        Dataset::in_memory("wide.hdf5", (obs_dim, act_dim), obs, act, vec![1.0; rows], next)
    }

    #[test]
    fn data_wider_than_a_model_file_holds_is_refused_before_training() {
        let cfg = ModelConfig::default_preset();
        for (obs, act) in [(129, 3), (17, 65)] {
            let e = checked_training_data(&dataset(obs, act, 20), &cfg).unwrap_err().to_string();
            assert!(e.contains("wide.hdf5"), "{e}");
            assert!(
                e.contains(&format!("obs {obs} act {act}: a .emo model holds at most 128")),
                "{e}"
            );
        }
        // The widest data a file holds is accepted.
        assert!(checked_training_data(&dataset(128, 64, 20), &cfg).is_ok());
    }
}
