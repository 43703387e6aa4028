//! One dynamics-model run with its files: algorithm 2 ([`super::train`]), checkpointed beside
//! the model, then the EMO model, the warm-up model and the report written atomically
//! ([`ModelFiles`]). `emo-train model` and the pipeline's model stage are this function.

use super::checkpoint::Checkpointer;
use super::train::{train_with_checkpoints, Observer, TrainOutput};
use super::TrainError;
use crate::config::{ConfigError, ModelConfig};
use crate::dataset::{Dataset, DatasetError};
use crate::files::ModelFiles;
use crate::output::{write_atomic, write_json, WriteError};

/// What a model run can fail on.
#[derive(Debug, thiserror::Error)]
pub enum ModelRunError {
    /// Bad config or preset.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Bad dataset.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// Training failed.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// An output could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Trains the EMO model of `cfg` on `ds` (continuing from the checkpoint a killed run of the
/// same config and dataset left, with `resume`) and writes `files`: the model, the warm-up
/// model and the report. The checkpoint is removed once everything is written.
pub fn train_model(
    ds: &Dataset,
    cfg: &ModelConfig,
    files: &ModelFiles,
    resume: bool,
    observer: &mut dyn Observer,
) -> Result<TrainOutput, ModelRunError> {
    let mut checkpoint =
        Checkpointer::new(&files.model, &cfg.without_epoch_cap().to_toml(), &ds.sha256);
    checkpoint.track_metrics(observer.metrics_file(), resume);
    let trained = train_with_checkpoints(ds, cfg, observer, Some(&mut checkpoint), resume)?;
    write_atomic(&files.warm_up(), &trained.warm_up_model)?;
    write_atomic(&files.model, &trained.model)?;
    write_json(&files.report(), &trained.report)?;
    checkpoint.remove();
    Ok(trained)
}
