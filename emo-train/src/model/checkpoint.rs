//! Checkpoints of a dynamics run, so that a killed run resumes where it was, to the same bytes.
//!
//! A checkpoint is written after every warm-up epoch and at every rollout-pool refresh of the
//! regularisation (the points where resuming needs nothing but the network, the optimiser's
//! moments, the counters and the random stream: the pool is regenerated from those). It is two
//! files beside the output: `name.checkpoint-<generation>.safetensors` (tensors) and
//! `name.checkpoint.json` (counters, random state, and which tensor file is current), `name`
//! the output's stem (a collect's: its whole file name, see [`Checkpointer::named_by_file`]). The
//! tensor file is written first and flushed to disk, then the JSON (which holds the tensor
//! file's SHA-256) atomically, then every other tensor file of the run is removed: a kill at
//! any point leaves a consistent pair, and a tensor file that is not the one the JSON names (damaged,
//! cut short, swapped) is refused. The JSON may name only a file of this run beside it. A
//! checkpoint of another config or dataset is refused, with the first difference, not silently
//! resumed.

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
    tensors_sha256: String,
    /// The length of the run's metrics file when this was saved.
    metrics_len: Option<u64>,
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
    metrics: Option<PathBuf>,
    /// Where an emo-train before [`Checkpointer::named_by_file`] checkpointed this run.
    legacy: Option<PathBuf>,
    /// The checkpoint resumed was at `legacy`: its JSON's bytes and the tensor file it named,
    /// which go once this run's own are written (the JSON only if it is still those bytes).
    legacy_loaded: Option<ReadJson>,
}

/// A checkpoint's JSON as read: its bytes and what they hold.
type ReadJson = (Vec<u8>, Meta);

/// A loaded checkpoint.
#[derive(Debug)]
pub struct Restored {
    /// The counters.
    pub saved: Saved,
    /// Network variables, Adam moments and (warm-up) the best snapshot.
    tensors: HashMap<String, Tensor>,
}

/// The tensors `prefix.0`, `prefix.1`, ... of a checkpoint: exactly `count` of them, else an
/// error (a list cut short must not restore a prefix).
pub fn list_of(tensors: &Tensors, prefix: &str, count: usize) -> Result<Vec<Tensor>, TrainError> {
    let found = (0..).take_while(|i| tensors.contains_key(&format!("{prefix}.{i}"))).count();
    if found != count {
        return Err(TrainError::Checkpoint(format!(
            "the checkpoint holds {found} tensors {prefix}.*, the run needs {count}"
        )));
    }
    Ok((0..count).filter_map(|i| tensors.get(&format!("{prefix}.{i}")).cloned()).collect())
}

impl Restored {
    /// Puts the network and the optimiser back; returns the best snapshot (warm-up only).
    pub fn apply(
        &self,
        net: &GaussianNet,
        adam: &mut Adam,
        adam_t: usize,
    ) -> Result<Vec<Tensor>, TrainError> {
        let n = net.snapshot()?.len();
        net.restore(&list_of(&self.tensors, "net", n)?)?;
        let moments = adam.moments().0.len();
        adam.restore(
            list_of(&self.tensors, "adam.m", moments)?,
            list_of(&self.tensors, "adam.v", moments)?,
            adam_t,
        )?;
        // The warm-up saves its best snapshot with every checkpoint; the regularisation none.
        match self.saved {
            Saved::WarmUp { .. } => list_of(&self.tensors, "best", n),
            Saved::Regularise { .. } => Ok(Vec::new()),
        }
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
            metrics: None,
            legacy: None,
            legacy_loaded: None,
        }
    }

    /// Checkpoints of a run whose output is not an `.emo` file (`collect`'s `.hdf5`), named by
    /// the output's whole file name (`x.hdf5.checkpoint.json`). Named by the stem, they met
    /// those of a `model --out x.emo` in the same folder: each run took the other's checkpoint
    /// for its own (refused on resume as another run's) and removed the other's tensor files.
    /// A checkpoint of this run that an emo-train before wrote under the stem's name is still
    /// resumed (and its files go with this run's first checkpoint); another run's there is
    /// left alone.
    pub fn named_by_file(out: &Path, config: &str, dataset_sha256: &str) -> Checkpointer {
        let stem_named = Checkpointer::new(out, config, dataset_sha256);
        let name = out
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "run".into());
        Checkpointer {
            base: out.with_file_name(format!("{name}.checkpoint")),
            legacy: Some(stem_named.base.clone()),
            ..stem_named
        }
    }

    fn meta_path(&self) -> PathBuf {
        meta_of(&self.base)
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
        // On disk before the JSON names it; hashed as written, so a load can tell it is that.
        let io = |e: std::io::Error| TrainError::Checkpoint(format!("{}: {e}", file.display()));
        std::fs::File::open(&file).and_then(|f| f.sync_all()).map_err(io)?;
        let bytes = std::fs::read(&file).map_err(io)?;
        let meta = Meta {
            config: self.config.clone(),
            dataset_sha256: self.dataset_sha256.clone(),
            generation: self.generation,
            tensors: file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            tensors_sha256: crate::dataset::sha256_hex(&bytes),
            metrics_len: self
                .metrics
                .as_ref()
                .and_then(|p| std::fs::metadata(p).ok())
                .map(|m| m.len()),
            saved: serde_json::to_value(saved)
                .map_err(|e| TrainError::Checkpoint(e.to_string()))?,
        };
        let json = serde_json::to_vec(&meta).map_err(|e| TrainError::Checkpoint(e.to_string()))?;
        write_atomic(&self.meta_path(), &json)
            .map_err(|e| TrainError::Checkpoint(e.to_string()))?;
        remove_tensor_files_but(&self.base, Some(&file));
        self.remove_legacy();
        Ok(())
    }

    /// Removes the stem-named checkpoint this run resumed from, once it has its own: its
    /// JSON and start mark only while the JSON is the one resumed (a `model --out x.emo`
    /// started since writes its own there), and the one tensor file that JSON named.
    fn remove_legacy(&mut self) {
        let (Some((bytes, meta)), Some(legacy)) = (self.legacy_loaded.take(), &self.legacy) else {
            return;
        };
        // Only while it is still the file resumed: a model run's first checkpoint has the
        // same name (`x.checkpoint-1.safetensors`).
        let tensors = legacy.with_file_name(&meta.tensors);
        if std::fs::read(&tensors)
            .is_ok_and(|t| crate::dataset::sha256_hex(&t) == meta.tensors_sha256)
        {
            let _ = std::fs::remove_file(&tensors);
        }
        if std::fs::read(meta_of(legacy)).is_ok_and(|now| now == bytes) {
            let _ = std::fs::remove_file(meta_of(legacy));
            let _ = std::fs::remove_file(legacy.with_extension("checkpoint.start"));
        }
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
        if let Some(legacy) = self.legacy.clone() {
            if !self.meta_path().exists() && meta_of(&legacy).exists() {
                let own = std::mem::replace(&mut self.base, legacy);
                let found = self.load_at::<S>(dev);
                self.base = own;
                if let Ok(Some((saved, tensors, json))) = found {
                    // The JSON as it was resumed from, not read again: what goes with this
                    // run's first checkpoint is exactly what it continued.
                    self.legacy_loaded = Some(json);
                    return Ok(Some((saved, tensors)));
                }
                // Another run's, whose output has this stem (`x.emo`'s): left to it.
                self.legacy = None;
            }
        }
        Ok(self.load_at(dev)?.map(|(saved, tensors, _)| (saved, tensors)))
    }

    /// [`Checkpointer::load_tensors`] of the checkpoint at `self.base`, with its JSON's bytes
    /// as read and what they hold.
    fn load_at<S: serde::de::DeserializeOwned>(
        &mut self,
        dev: &Device,
    ) -> Result<Option<(S, Tensors, ReadJson)>, TrainError> {
        let path = self.meta_path();
        let text = match std::fs::read(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                // No checkpoint: the stage starts over, so what its killed attempt logged goes.
                let mark = std::fs::read_to_string(self.start_mark_path()).ok();
                if let (Some(path), Some(len)) = (&self.metrics, mark.and_then(|m| m.parse().ok()))
                {
                    crate::observer::truncate_metrics(path, len)
                        .map_err(|e| TrainError::Checkpoint(format!("{}: {e}", path.display())))?;
                }
                return Ok(None);
            }
            Err(e) => return Err(TrainError::Checkpoint(format!("{}: {e}", path.display()))),
        };
        let mut meta: Meta = serde_json::from_slice(&text)
            .map_err(|e| TrainError::Checkpoint(format!("{}: {e}", path.display())))?;
        let refuse = |what: String| {
            TrainError::Checkpoint(format!(
                "{} belongs to another run ({what}); remove it or run without --resume",
                path.display()
            ))
        };
        if meta.dataset_sha256 != self.dataset_sha256 {
            return Err(refuse(format!(
                "another dataset: {} there, {} now",
                short(&meta.dataset_sha256),
                short(&self.dataset_sha256)
            )));
        }
        if meta.config != self.config {
            return Err(refuse(format!(
                "another config: {}",
                first_difference(&meta.config, &self.config)
            )));
        }
        let saved: S = serde_json::from_value(std::mem::take(&mut meta.saved))
            .map_err(|e| TrainError::Checkpoint(format!("{}: {e}", path.display())))?;
        // Only a tensor file of this run, beside the JSON: a name with a folder in it, or of
        // another stem, is refused rather than followed.
        let stem =
            self.base.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let plain =
            Path::new(&meta.tensors).file_name().is_some_and(|n| n == meta.tensors.as_str());
        if !plain || !meta.tensors.starts_with(&format!("{stem}-")) {
            return Err(TrainError::Checkpoint(format!(
                "{}: names the tensor file {:?}, not one of this run's",
                path.display(),
                meta.tensors
            )));
        }
        let file = self.base.with_file_name(&meta.tensors);
        let bytes = std::fs::read(&file)
            .map_err(|e| TrainError::Checkpoint(format!("{}: {e}", file.display())))?;
        if crate::dataset::sha256_hex(&bytes) != meta.tensors_sha256 {
            return Err(TrainError::Checkpoint(format!(
                "{}: not the tensor file {} was written with (damaged or replaced); remove the checkpoint or run without --resume",
                file.display(),
                path.display()
            )));
        }
        let tensors = candle_core::safetensors::load_buffer(&bytes, dev)?;
        // What the killed run logged after this checkpoint is logged again by the resumed one.
        if let (Some(path), Some(len)) = (&self.metrics, meta.metrics_len) {
            crate::observer::truncate_metrics(path, len)
                .map_err(|e| TrainError::Checkpoint(format!("{}: {e}", path.display())))?;
        }
        self.generation = meta.generation;
        Ok(Some((saved, tensors, (text, meta))))
    }

    /// Notes the run's metrics file (an observer's [`Observer::metrics_file`]), at the start of
    /// the stage: each checkpoint records its length, and a resume cuts it back to that. The
    /// length at the start of the stage is kept too (`NAME.checkpoint.start`, unless a resumed
    /// stage already has one), for a stage killed before its first checkpoint: resumed, it
    /// starts over, and cuts the log back to where the stage began.
    ///
    /// [`Observer::metrics_file`]: super::train::Observer::metrics_file
    pub fn track_metrics(&mut self, path: Option<&Path>, resume: bool) {
        self.metrics = path.map(Path::to_path_buf);
        let Some(len) =
            self.metrics.as_ref().and_then(|p| std::fs::metadata(p).ok()).map(|m| m.len())
        else {
            return;
        };
        if !(resume && self.start_mark_path().exists()) {
            // A lost mark only means a resumed log may repeat lines; not worth failing a run.
            let _ = write_atomic(&self.start_mark_path(), len.to_string().as_bytes());
        }
    }

    fn start_mark_path(&self) -> PathBuf {
        self.base.with_extension("checkpoint.start")
    }

    /// The config identity this checkpointer was made with (what a resume must match).
    pub fn identity(&self) -> &str {
        &self.config
    }

    /// Removes the checkpoint files once the run is complete.
    pub fn remove(&mut self) {
        let _ = std::fs::remove_file(self.meta_path());
        let _ = std::fs::remove_file(self.start_mark_path());
        let _ = std::fs::remove_file(self.warm_up_model_path());
        remove_tensor_files_but(&self.base, None);
        self.remove_legacy();
    }
}

/// The JSON of the checkpoint at `base` (`NAME.checkpoint` beside the output).
fn meta_of(base: &Path) -> PathBuf {
    base.with_extension("checkpoint.json")
}

/// Removes the checkpoint tensor files of the checkpoint at `base`
/// (`NAME.checkpoint-<generation>.safetensors` beside the output) but `keep`: the one before
/// the newest, and any a kill between a checkpoint's JSON and that removal left, or an earlier
/// run into the same folder did.
fn remove_tensor_files_but(base: &Path, keep: Option<&Path>) {
    let Some(stem) = base.file_stem() else { return };
    let prefix = format!("{}.checkpoint-", stem.to_string_lossy());
    let dir = crate::output::folder_of(base);
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let generation = name
            .to_str()
            .and_then(|n| n.strip_prefix(&prefix))
            .and_then(|rest| rest.strip_suffix(".safetensors"));
        let ours =
            generation.is_some_and(|g| !g.is_empty() && g.bytes().all(|b| b.is_ascii_digit()));
        if ours && keep.is_none_or(|k| k.file_name() != Some(name.as_os_str())) {
            // A file left is only disk space; not worth failing a run.
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// The first 12 hex digits of a hash, for messages.
fn short(sha: &str) -> &str {
    sha.get(..12).unwrap_or(sha)
}

/// The first line where two identities differ, for a refusal that says what changed.
pub fn first_difference(then: &str, now: &str) -> String {
    let (a, b): (Vec<&str>, Vec<&str>) = (then.lines().collect(), now.lines().collect());
    let i = a.iter().zip(&b).position(|(x, y)| x != y).unwrap_or(a.len().min(b.len()));
    let at = |v: &[&str]| v.get(i).map_or("(nothing)".to_string(), |l| format!("{l:?}"));
    format!("line {} of its identity: {} there, {} now", i + 1, at(&a), at(&b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(name: &str) -> (PathBuf, Checkpointer, Tensors) {
        let dir = std::env::temp_dir().join(format!("emo-ckpt-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("run.emo");
        let mut c = Checkpointer::new(&out, "identity\nseed = 1\n", "abc");
        let dev = Device::Cpu;
        let tensors: Tensors = (0..3)
            .map(|i| (format!("net.{i}"), Tensor::full(i as f32, (2, 2), &dev).unwrap()))
            .collect();
        c.save_tensors(&tensors, &7u32).unwrap();
        (dir, Checkpointer::new(&out, "identity\nseed = 1\n", "abc"), tensors)
    }

    fn meta(dir: &Path) -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join("run.checkpoint.json")).unwrap()).unwrap()
    }

    #[test]
    fn a_checkpoint_round_trips_and_its_lists_are_exact() {
        let (dir, mut c, _) = setup("round-trip");
        let (saved, tensors) = c.load_tensors::<u32>(&Device::Cpu).unwrap().unwrap();
        assert_eq!(saved, 7);
        assert_eq!(list_of(&tensors, "net", 3).unwrap().len(), 3);
        // A list shorter or longer than the run needs is refused, never restored in part.
        let e = list_of(&tensors, "net", 4).unwrap_err().to_string();
        assert!(e.contains("3 tensors net.*") && e.contains("needs 4"), "{e}");
        assert!(list_of(&tensors, "net", 2).is_err());
        assert!(list_of(&tensors, "best", 3).is_err(), "a missing list is noticed");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A checkpoint leaves one tensor file of its run: the one before it, one a kill left
    /// between a JSON and that removal, and an earlier run's in the same folder all go; other
    /// runs' files stay. The run's end removes the last one.
    #[test]
    fn a_checkpoint_leaves_one_tensor_file_of_its_run() {
        let (dir, mut c, tensors) = setup("leftovers");
        let names = |dir: &Path| {
            let mut n: Vec<String> = std::fs::read_dir(dir)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".safetensors"))
                .collect();
            n.sort();
            n
        };
        let others = ["other.checkpoint-3.safetensors", "run.checkpoint-x.safetensors"];
        for f in
            ["run.checkpoint-36.safetensors", "run.checkpoint-0.safetensors"].iter().chain(&others)
        {
            std::fs::write(dir.join(f), b"left").unwrap();
        }
        c.load_tensors::<u32>(&Device::Cpu).unwrap().unwrap();
        c.save_tensors(&tensors, &8u32).unwrap();
        let mut want = vec!["run.checkpoint-2.safetensors".to_string()];
        want.extend(others.iter().map(|s| s.to_string()));
        want.sort();
        assert_eq!(names(&dir), want);
        c.remove();
        let mut want: Vec<String> = others.iter().map(|s| s.to_string()).collect();
        want.sort();
        assert_eq!(names(&dir), want);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// `collect --out x.hdf5` and `model --out x.emo` in one folder: named by the file, their
    /// checkpoints never meet (named by the stem, each took the other's for its own and removed
    /// the other's tensor files). A stem-named checkpoint of the collect, from an emo-train
    /// before, is resumed and goes with its first checkpoint; the model's is left alone.
    #[test]
    fn checkpoints_named_by_file_never_meet_a_stems() {
        let dir = std::env::temp_dir().join(format!("emo-ckpt-by-file-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let dev = Device::Cpu;
        let tensors = |v: f32| -> Tensors {
            [("net.0".to_string(), Tensor::full(v, (2, 2), &dev).unwrap())].into_iter().collect()
        };
        let value = |t: &Tensors| t["net.0"].flatten_all().unwrap().to_vec1::<f32>().unwrap()[0];
        let (data, model) = (dir.join("x.hdf5"), dir.join("x.emo"));
        let collect = |()| Checkpointer::named_by_file(&data, "collect\n", "");
        let modelling = |()| Checkpointer::new(&model, "model\n", "abc");
        // Both at once: each saves twice and finds its own.
        let (mut c, mut m) = (collect(()), modelling(()));
        for v in [1.0, 2.0] {
            c.save_tensors(&tensors(v), &1u32).unwrap();
            m.save_tensors(&tensors(10.0 * v), &2u32).unwrap();
        }
        let (_, t) = collect(()).load_tensors::<u32>(&dev).unwrap().unwrap();
        assert_eq!(value(&t), 2.0);
        let (_, t) = modelling(()).load_tensors::<u32>(&dev).unwrap().unwrap();
        assert_eq!(value(&t), 20.0);
        assert!(
            dir.join("x.hdf5.checkpoint.json").exists() && dir.join("x.checkpoint.json").exists()
        );
        // The collect ends: the model's checkpoint stays.
        collect(()).remove();
        assert!(!dir.join("x.hdf5.checkpoint.json").exists());
        let (_, t) = modelling(()).load_tensors::<u32>(&dev).unwrap().unwrap();
        assert_eq!(value(&t), 20.0);
        // The stem's checkpoint is the model's: the collect does not take it, nor remove it.
        assert!(collect(()).load_tensors::<u32>(&dev).unwrap().is_none());
        let mut fresh = collect(());
        fresh.load_tensors::<u32>(&dev).unwrap();
        fresh.save_tensors(&tensors(3.0), &1u32).unwrap();
        fresh.remove();
        let (_, t) = modelling(()).load_tensors::<u32>(&dev).unwrap().unwrap();
        assert_eq!(value(&t), 20.0);
        // A stem-named checkpoint of the collect itself (an emo-train before): resumed.
        m.remove();
        let mut old = Checkpointer::new(&data, "collect\n", "");
        old.save_tensors(&tensors(4.0), &5u32).unwrap();
        let mut resumed = collect(());
        let (saved, t) = resumed.load_tensors::<u32>(&dev).unwrap().unwrap();
        assert_eq!((saved, value(&t)), (5, 4.0));
        assert!(dir.join("x.checkpoint.json").exists(), "removed before a checkpoint of its own");
        resumed.save_tensors(&tensors(5.0), &6u32).unwrap();
        assert!(!dir.join("x.checkpoint.json").exists(), "the stem-named checkpoint stayed");
        // Resumed the same way, with a model run started in between: its files stay (its
        // first tensor file has the old checkpoint's name).
        let mut old = Checkpointer::new(&data, "collect\n", "");
        let mut again = collect(());
        again.remove();
        old.save_tensors(&tensors(4.0), &5u32).unwrap();
        let (saved, _) = again.load_tensors::<u32>(&dev).unwrap().unwrap();
        assert_eq!(saved, 5);
        let mut started = modelling(());
        started.save_tensors(&tensors(30.0), &2u32).unwrap();
        again.save_tensors(&tensors(5.0), &6u32).unwrap();
        let (_, t) = modelling(()).load_tensors::<u32>(&dev).unwrap().unwrap();
        assert_eq!(value(&t), 30.0);
        started.remove();
        let left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".safetensors"))
            .collect();
        assert_eq!(left, ["x.hdf5.checkpoint-2.safetensors"]);
        let (saved, t) = collect(()).load_tensors::<u32>(&dev).unwrap().unwrap();
        assert_eq!((saved, value(&t)), (6, 5.0));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_damaged_or_swapped_tensor_file_is_refused() {
        let (dir, mut c, _) = setup("damaged");
        let file = dir.join(meta(&dir)["tensors"].as_str().unwrap());
        let mut bytes = std::fs::read(&file).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0x40; // a flipped bit in the last tensor's data: still parses
        std::fs::write(&file, &bytes).unwrap();
        let e = c.load_tensors::<u32>(&Device::Cpu).unwrap_err().to_string();
        assert!(e.contains("damaged or replaced"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_json_may_name_only_a_tensor_file_of_this_run_beside_it() {
        let (dir, mut c, _) = setup("confined");
        for name in ["../elsewhere.safetensors", "/etc/passwd", "other.checkpoint-1.safetensors"] {
            let mut m = meta(&dir);
            m["tensors"] = serde_json::Value::String(name.into());
            std::fs::write(dir.join("run.checkpoint.json"), m.to_string()).unwrap();
            let e = c.load_tensors::<u32>(&Device::Cpu).unwrap_err().to_string();
            assert!(e.contains("not one of this run's"), "{name}: {e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn another_runs_checkpoint_is_refused_with_what_differs() {
        let (dir, _, _) = setup("other");
        let mut c = Checkpointer::new(&dir.join("run.emo"), "identity\nseed = 2\n", "abc");
        let e = c.load_tensors::<u32>(&Device::Cpu).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("seed = 1") && e.contains("seed = 2"), "{e}");
        let mut c = Checkpointer::new(&dir.join("run.emo"), "identity\nseed = 1\n", "abd");
        let e = c.load_tensors::<u32>(&Device::Cpu).unwrap_err().to_string();
        assert!(e.contains("another dataset: abc there, abd now"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
