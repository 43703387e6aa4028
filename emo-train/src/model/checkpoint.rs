//! Checkpoints of a dynamics run, so that a killed run resumes where it was, to the same bytes.
//!
//! A checkpoint is written after every warm-up epoch and at every rollout-pool refresh of the
//! regularisation (the points where resuming needs nothing but the network, the optimiser's
//! moments, the counters and the random stream: the pool is regenerated from those). It is two
//! files beside the output: `name.checkpoint-<generation>.safetensors` (tensors) and
//! `name.checkpoint.json` (counters, random state, and which tensor file is current). The
//! tensor file is written first, then the JSON atomically, then the previous tensor file is
//! removed: a kill at any point leaves a consistent pair. A checkpoint of another config or
//! dataset is refused, not silently resumed.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::adam::Adam;
use super::diagnostics::Diagnostics;
use super::network::GaussianNet;
use super::warm_up::WarmUpReport;
use super::TrainError;
use crate::output::write_atomic;

/// Where a phase was when it was saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Saved {
    /// After a warm-up epoch.
    WarmUp {
        /// Epochs done.
        epochs: usize,
        /// Best epoch so far.
        best_epoch: usize,
        /// Epochs since it.
        since_best: usize,
        /// Its holdout MSE.
        best_mse: f32,
        /// The training-row order the next epoch shuffles.
        order: Vec<usize>,
        /// The warm-up stream.
        rng: u64,
        /// Adam's step count.
        adam_t: usize,
    },
    /// At a pool refresh of the regularisation (before regenerating it).
    Regularise {
        /// The finished warm-up.
        warm_up: WarmUpReport,
        /// The warm-up model's diagnostics.
        warm_up_diagnostics: Diagnostics,
        /// Steps done.
        step: usize,
        /// Pools generated.
        refreshes: usize,
        /// The regularisation stream.
        rng: u64,
        /// Adam's step count.
        adam_t: usize,
    },
}

#[derive(Debug, Serialize, Deserialize)]
struct Meta {
    config: String,
    dataset_sha256: String,
    generation: u64,
    tensors: String,
    saved: serde_json::Value,
}

/// Named tensors, as a checkpoint holds them.
pub type Tensors = HashMap<String, Tensor>;

/// Saves and finds the checkpoints of one run.
#[derive(Debug)]
pub struct Checkpointer {
    base: PathBuf,
    config: String,
    dataset_sha256: String,
    generation: u64,
    previous: Option<PathBuf>,
}

/// A loaded checkpoint.
#[derive(Debug)]
pub struct Restored {
    /// The counters.
    pub saved: Saved,
    /// Network variables, Adam moments and (warm-up) the best snapshot.
    tensors: HashMap<String, Tensor>,
}

fn list(tensors: &HashMap<String, Tensor>, prefix: &str) -> Vec<Tensor> {
    (0..).map_while(|i| tensors.get(&format!("{prefix}.{i}")).cloned()).collect()
}

impl Restored {
    /// Puts the network and the optimiser back; returns the best snapshot (warm-up only).
    pub fn apply(
        &self,
        net: &GaussianNet,
        adam: &mut Adam,
        adam_t: usize,
    ) -> Result<Vec<Tensor>, TrainError> {
        let vars = list(&self.tensors, "net");
        if vars.len() != net.snapshot()?.len() {
            return Err(TrainError::Checkpoint("checkpoint does not match the network".into()));
        }
        net.restore(&vars)?;
        adam.restore(list(&self.tensors, "adam.m"), list(&self.tensors, "adam.v"), adam_t)?;
        Ok(list(&self.tensors, "best"))
    }
}

impl Checkpointer {
    /// Checkpoints of the run writing `out`, for this config and dataset.
    pub fn new(out: &Path, config: &str, dataset_sha256: &str) -> Checkpointer {
        let stem = out
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "model".into());
        Checkpointer {
            base: out.with_file_name(format!("{stem}.checkpoint")),
            config: config.into(),
            dataset_sha256: dataset_sha256.into(),
            generation: 0,
            previous: None,
        }
    }

    fn meta_path(&self) -> PathBuf {
        self.base.with_extension("checkpoint.json")
    }

    /// The model after warm-up, kept beside the checkpoint for a resumed regularisation.
    pub fn warm_up_model_path(&self) -> PathBuf {
        self.base.with_extension("checkpoint.warm-up.emo")
    }

    /// Saves the network, the optimiser, an optional best snapshot and the counters.
    pub fn save(
        &mut self,
        net: &GaussianNet,
        adam: &Adam,
        best: &[Tensor],
        saved: Saved,
    ) -> Result<(), TrainError> {
        let mut tensors: HashMap<String, Tensor> = HashMap::new();
        for (i, t) in net.snapshot()?.into_iter().enumerate() {
            tensors.insert(format!("net.{i}"), t);
        }
        let (m, v) = adam.moments();
        for (i, (m, v)) in m.iter().zip(v).enumerate() {
            tensors.insert(format!("adam.m.{i}"), m.clone());
            tensors.insert(format!("adam.v.{i}"), v.clone());
        }
        for (i, t) in best.iter().enumerate() {
            tensors.insert(format!("best.{i}"), t.clone());
        }
        self.save_tensors(&tensors, &saved)
    }

    /// Saves any named tensors with any serialisable counters: the one checkpoint mechanism,
    /// which the policy and collect runs use too.
    pub fn save_tensors<S: Serialize>(
        &mut self,
        tensors: &HashMap<String, Tensor>,
        saved: &S,
    ) -> Result<(), TrainError> {
        self.generation += 1;
        let file = self.base.with_extension(format!("checkpoint-{}.safetensors", self.generation));
        candle_core::safetensors::save(tensors, &file)?;
        let meta = Meta {
            config: self.config.clone(),
            dataset_sha256: self.dataset_sha256.clone(),
            generation: self.generation,
            tensors: file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            saved: serde_json::to_value(saved)
                .map_err(|e| TrainError::Checkpoint(e.to_string()))?,
        };
        let json = serde_json::to_vec(&meta).map_err(|e| TrainError::Checkpoint(e.to_string()))?;
        write_atomic(&self.meta_path(), &json)
            .map_err(|e| TrainError::Checkpoint(e.to_string()))?;
        if let Some(old) = self.previous.replace(file) {
            let _ = std::fs::remove_file(old);
        }
        Ok(())
    }

    /// The checkpoint of this run, if one exists; one of another config or dataset is an error.
    pub fn load(&mut self, dev: &Device) -> Result<Option<Restored>, TrainError> {
        Ok(self.load_tensors(dev)?.map(|(saved, tensors)| Restored { saved, tensors }))
    }

    /// The counters and tensors [`Checkpointer::save_tensors`] wrote, if a checkpoint exists.
    pub fn load_tensors<S: serde::de::DeserializeOwned>(
        &mut self,
        dev: &Device,
    ) -> Result<Option<(S, Tensors)>, TrainError> {
        let path = self.meta_path();
        let text = match std::fs::read(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(TrainError::Checkpoint(format!("{}: {e}", path.display()))),
        };
        let meta: Meta = serde_json::from_slice(&text)
            .map_err(|e| TrainError::Checkpoint(format!("{}: {e}", path.display())))?;
        if meta.config != self.config || meta.dataset_sha256 != self.dataset_sha256 {
            return Err(TrainError::Checkpoint(format!(
                "{} belongs to a run with another config or dataset; remove it or run without --resume",
                path.display()
            )));
        }
        let saved: S = serde_json::from_value(meta.saved)
            .map_err(|e| TrainError::Checkpoint(format!("{}: {e}", path.display())))?;
        let file = self.base.with_file_name(&meta.tensors);
        let tensors = candle_core::safetensors::load(&file, dev)?;
        self.generation = meta.generation;
        self.previous = Some(file);
        Ok(Some((saved, tensors)))
    }

    /// Removes the checkpoint files once the run is complete.
    pub fn remove(&mut self) {
        let _ = std::fs::remove_file(self.meta_path());
        let _ = std::fs::remove_file(self.warm_up_model_path());
        if let Some(old) = self.previous.take() {
            let _ = std::fs::remove_file(old);
        }
    }
}
