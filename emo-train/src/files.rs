//! The names of a run's files, in one place: a stage is given one of these types and never
//! builds a path of its own, so every command writes the same names for the same things.
//!
//! - [`ModelFiles`]: `emo-train model --out NAME.emo` and the pipeline's `model.*`;
//! - [`AgentFiles`]: `emo-train policy --out NAME.emo` and the pipeline's `agent.*`;
//! - [`RunFolder`]: the pipeline's folder, holding both and the run's own files;
//! - [`CollectFiles`]: `emo-train collect --out NAME.hdf5`'s side files, named by the whole
//!   file name (`NAME.hdf5.metrics.jsonl`) so that they never meet a `NAME.emo`'s.

use std::path::{Path, PathBuf};

/// What reading a `.emo` file can fail on.
#[derive(Debug, thiserror::Error)]
pub enum EmoFileError {
    /// The file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    /// The file is not a valid `.emo` file.
    #[error("{path}: {source}")]
    Invalid { path: PathBuf, source: emo_core::Error },
}

/// The bytes of the `.emo` file at `path`.
pub fn read_emo(path: &Path) -> Result<Vec<u8>, EmoFileError> {
    std::fs::read(path).map_err(|source| EmoFileError::Read { path: path.into(), source })
}

/// `bytes` (read from `path`) as a validated model.
pub fn load_emo<'b>(bytes: &'b [u8], path: &Path) -> Result<emo_core::Model<'b>, EmoFileError> {
    emo_core::Model::load(bytes)
        .map_err(|source| EmoFileError::Invalid { path: path.into(), source })
}

/// What made a finished stage, written beside its main file (`NAME.stamp.json`): a resumed run
/// keeps the stage only when what it is asked now is the same, and otherwise says what differs.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Stamp(pub std::collections::BTreeMap<String, String>);

impl Stamp {
    /// A stamp of `fields` (name, value).
    pub fn of<'a>(fields: impl IntoIterator<Item = (&'a str, String)>) -> Stamp {
        Stamp(fields.into_iter().map(|(k, v)| (k.to_string(), v)).collect())
    }

    /// Where the stamp of the stage whose main file is `main` goes.
    pub fn path(main: &Path) -> PathBuf {
        beside(main, ".stamp.json")
    }

    /// Writes the stamp of `main`'s stage.
    pub fn write(&self, main: &Path) -> Result<(), crate::output::WriteError> {
        crate::output::write_json(&Stamp::path(main), self)
    }

    /// Removes the stamp of `main`'s stage (none there is fine): done before a stage runs, so
    /// that no stamp vouches for outputs while they are being replaced.
    pub fn remove(main: &Path) -> Result<(), crate::output::WriteError> {
        remove_if_there(&Stamp::path(main))
    }

    /// `Ok(true)` when `main`'s stage was made as this stamp says, `Ok(false)` when it has no
    /// stamp; else the names of what differs (or why the stamp cannot be read). One read, so a
    /// stamp is judged as it was found.
    pub fn check(&self, main: &Path) -> Result<bool, String> {
        let path = Stamp::path(main);
        let text = match std::fs::read(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(false),
            Err(e) => return Err(format!("{}: {e}", path.display())),
        };
        let then: Stamp =
            serde_json::from_slice(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        let keys: std::collections::BTreeSet<&String> =
            then.0.keys().chain(self.0.keys()).collect();
        let differ: Vec<&str> = keys
            .into_iter()
            .filter(|k| then.0.get(*k) != self.0.get(*k))
            .map(String::as_str)
            .collect();
        if differ.is_empty() {
            Ok(true)
        } else {
            Err(differ.join(", "))
        }
    }
}

/// Removes `path` where it is; a missing file is fine.
pub fn remove_if_there(path: &Path) -> Result<(), crate::output::WriteError> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(crate::output::WriteError { path: path.into(), source: e })
        }
        _ => Ok(()),
    }
}

/// `out` with its extension replaced by `suffix` (`runs/x.emo`, `.report.json` ->
/// `runs/x.report.json`).
pub fn beside(out: &Path, suffix: &str) -> PathBuf {
    let stem =
        out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "model".into());
    out.with_file_name(format!("{stem}{suffix}"))
}

/// The files of one dynamics-model run (algorithm 2), named after the model file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelFiles {
    /// The EMO model, `NAME.emo`.
    pub model: PathBuf,
}

impl ModelFiles {
    /// The files of a run writing `model`.
    pub fn new(model: impl Into<PathBuf>) -> ModelFiles {
        ModelFiles { model: model.into() }
    }

    /// The NLL model after phase 1, `NAME.warm-up.emo`.
    pub fn warm_up(&self) -> PathBuf {
        beside(&self.model, ".warm-up.emo")
    }

    /// The run's [`TrainReport`](crate::model::train::TrainReport), `NAME.report.json`.
    pub fn report(&self) -> PathBuf {
        beside(&self.model, ".report.json")
    }

    /// The resolved config, `NAME.config.toml`.
    pub fn config(&self) -> PathBuf {
        beside(&self.model, ".config.toml")
    }

    /// The metrics log, `NAME.metrics.jsonl`.
    pub fn metrics(&self) -> PathBuf {
        beside(&self.model, ".metrics.jsonl")
    }

    /// Whether a finished run's outputs are all there.
    pub fn finished(&self) -> bool {
        self.model.exists() && self.warm_up().exists() && self.report().exists()
    }
}

/// The files of one policy run (algorithm 5), named after the agent file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AgentFiles {
    /// The agent, `NAME.emo`: the model with the policy in it.
    pub agent: PathBuf,
}

impl AgentFiles {
    /// The files of a run writing `agent`.
    pub fn new(agent: impl Into<PathBuf>) -> AgentFiles {
        AgentFiles { agent: agent.into() }
    }

    /// The learning curve as CSV, `NAME.curve.csv`.
    pub fn curve_csv(&self) -> PathBuf {
        beside(&self.agent, ".curve.csv")
    }

    /// The learning curve as a plot, `NAME.curve.png`.
    pub fn curve_png(&self) -> PathBuf {
        beside(&self.agent, ".curve.png")
    }

    /// The run's [`PolicyReport`](crate::policy::PolicyReport), `NAME.policy.json`.
    pub fn report(&self) -> PathBuf {
        beside(&self.agent, ".policy.json")
    }

    /// The resolved config, `NAME.config.toml`.
    pub fn config(&self) -> PathBuf {
        beside(&self.agent, ".config.toml")
    }

    /// The metrics log, `NAME.metrics.jsonl`.
    pub fn metrics(&self) -> PathBuf {
        beside(&self.agent, ".metrics.jsonl")
    }

    /// The policy stage's final evaluation, `NAME.eval.json`.
    pub fn eval(&self) -> PathBuf {
        beside(&self.agent, ".eval.json")
    }

    /// What `emo-train eval` writes by default, `NAME.eval-sSEED-nEPISODES.json`: named by its
    /// settings, so that a later evaluation never overwrites the run's own final one (or one
    /// made with other settings).
    pub fn extra_eval(&self, episodes: usize, seed: u64) -> PathBuf {
        beside(&self.agent, &format!(".eval-s{seed}-n{episodes}.json"))
    }

    /// Whether a finished run's outputs are all there.
    pub fn finished(&self) -> bool {
        self.agent.exists() && self.report().exists()
    }
}

/// The files of one `collect` run beside its dataset, named by the dataset's whole file name:
/// `x.hdf5.metrics.jsonl`, `x.hdf5.sac-curve.csv` (and its checkpoint, `x.hdf5.checkpoint.json`,
/// [`Checkpointer::named_by_file`]). Named by the stem, as before, the log was `x.metrics.jsonl`,
/// the very name of a `model --out x.emo` in the same folder: that run truncated the
/// collection's log, and a resumed collect then cut the model's log to its own checkpoint's
/// length.
///
/// [`Checkpointer::named_by_file`]: crate::model::checkpoint::Checkpointer::named_by_file
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CollectFiles {
    /// The dataset, `NAME.hdf5` (`collect` refuses a name without `.hdf5` or `.h5`: without
    /// an extension its side files would again be a `NAME.emo`'s).
    pub data: PathBuf,
}

impl CollectFiles {
    /// The files of a run writing `data`.
    pub fn new(data: impl Into<PathBuf>) -> CollectFiles {
        CollectFiles { data: data.into() }
    }

    fn named(&self, suffix: &str) -> PathBuf {
        let name = self
            .data
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "data".into());
        self.data.with_file_name(format!("{name}{suffix}"))
    }

    /// The metrics log (the behaviour SAC's updates and evaluations), `NAME.hdf5.metrics.jsonl`.
    pub fn metrics(&self) -> PathBuf {
        self.named(".metrics.jsonl")
    }

    /// The behaviour SAC's learning curve, `NAME.hdf5.sac-curve.csv`.
    pub fn sac_curve(&self) -> PathBuf {
        self.named(".sac-curve.csv")
    }

    /// For a resumed collect: a log an emo-train before this naming left under the stem's name
    /// (`NAME.metrics.jsonl`) is moved to [`CollectFiles::metrics`], so the resume cuts and
    /// continues it. Only when there is none there yet, a checkpoint to resume is beside it
    /// (the run's own or its stem-named one), and it is a collection's log (its first line an
    /// online SAC record): a model's or an agent's log there is left alone. Returns where it
    /// was moved from.
    pub fn adopt_stem_named_metrics(&self) -> Result<Option<PathBuf>, crate::output::WriteError> {
        let (old, new) = (beside(&self.data, ".metrics.jsonl"), self.metrics());
        let checkpointed = self.named(".checkpoint.json").exists()
            || beside(&self.data, ".checkpoint.json").exists();
        if old == new || new.exists() || !checkpointed || !is_collect_log(&old) {
            return Ok(None);
        }
        std::fs::rename(&old, &new)
            .map_err(|source| crate::output::WriteError { path: old.clone(), source })?;
        Ok(Some(old))
    }
}

/// Whether the file at `path` is a collect's metrics log: its first line a record of the
/// online SAC (`"phase":"online"` or `"online-eval"`), which no model or policy stage writes.
fn is_collect_log(path: &Path) -> bool {
    use std::io::BufRead;
    let Ok(file) = std::fs::File::open(path) else { return false };
    let mut first = String::new();
    if std::io::BufReader::new(file).read_line(&mut first).is_err() {
        return false;
    }
    serde_json::from_str::<serde_json::Value>(&first).is_ok_and(|v| {
        v.get("phase").and_then(|p| p.as_str()).is_some_and(|p| p == "online" || p == "online-eval")
    })
}

/// A pipeline's output folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunFolder {
    /// The folder.
    pub dir: PathBuf,
}

impl RunFolder {
    /// The folder `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> RunFolder {
        RunFolder { dir: dir.into() }
    }

    /// The model stage's files: `model.emo`, `model.warm-up.emo`, `model.report.json`.
    pub fn model(&self) -> ModelFiles {
        ModelFiles::new(self.dir.join("model.emo"))
    }

    /// The MOPO ensemble's members, `ensemble/`.
    pub fn ensemble(&self) -> PathBuf {
        self.dir.join("ensemble")
    }

    /// Algorithm 4's final model, `model.informed.emo`.
    pub fn informed_model(&self) -> PathBuf {
        self.dir.join("model.informed.emo")
    }

    /// The policy stage's files: `agent.emo`, `agent.curve.csv`, `agent.policy.json`, ...
    pub fn agent(&self) -> AgentFiles {
        AgentFiles::new(self.dir.join("agent.emo"))
    }

    /// The resolved config of the run, `config.toml`.
    pub fn config(&self) -> PathBuf {
        self.dir.join("config.toml")
    }

    /// The metrics log of every stage, `metrics.jsonl`.
    pub fn metrics(&self) -> PathBuf {
        self.dir.join("metrics.jsonl")
    }

    /// The report, `report.json`.
    pub fn report_json(&self) -> PathBuf {
        self.dir.join("report.json")
    }

    /// The report for people, `report.md`.
    pub fn report_md(&self) -> PathBuf {
        self.dir.join("report.md")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_derived_from_the_main_file() {
        let m = ModelFiles::new("runs/x/hopper.emo");
        assert_eq!(m.warm_up(), Path::new("runs/x/hopper.warm-up.emo"));
        assert_eq!(m.report(), Path::new("runs/x/hopper.report.json"));
        let run = RunFolder::new("runs/r");
        assert_eq!(run.model().model, Path::new("runs/r/model.emo"));
        assert_eq!(run.agent().report(), Path::new("runs/r/agent.policy.json"));
        assert_eq!(run.agent().eval(), Path::new("runs/r/agent.eval.json"));
        assert_eq!(run.agent().extra_eval(20, 1000), Path::new("runs/r/agent.eval-s1000-n20.json"));
        assert_eq!(beside(Path::new("a.emo"), ""), Path::new("a"));
        // A collection's side files never take a model's names in the same folder.
        let c = CollectFiles::new("d/x.hdf5");
        assert_eq!(c.metrics(), Path::new("d/x.hdf5.metrics.jsonl"));
        assert_eq!(c.sac_curve(), Path::new("d/x.hdf5.sac-curve.csv"));
        assert_ne!(c.metrics(), ModelFiles::new("d/x.emo").metrics());
    }

    #[test]
    fn a_resumed_collect_adopts_only_its_own_stem_named_log() {
        let dir = std::env::temp_dir().join(format!("emo-collect-files-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let c = CollectFiles::new(dir.join("x.hdf5"));
        let old = dir.join("x.metrics.jsonl");
        let online = "{\"phase\":\"online\",\"step\":1000}\n";
        // A model's log under the stem's name, a checkpoint beside it: left where it is.
        std::fs::write(&old, "{\"phase\":\"warm-up\",\"epoch\":1}\n").unwrap();
        std::fs::write(dir.join("x.hdf5.checkpoint.json"), "{}").unwrap();
        assert_eq!(c.adopt_stem_named_metrics().unwrap(), None);
        assert!(old.exists() && !c.metrics().exists());
        // A collection's log without a checkpoint to resume: left too.
        std::fs::write(&old, online).unwrap();
        std::fs::remove_file(dir.join("x.hdf5.checkpoint.json")).unwrap();
        assert_eq!(c.adopt_stem_named_metrics().unwrap(), None);
        // With the stem-named checkpoint of an emo-train before: moved, bytes and all.
        std::fs::write(dir.join("x.checkpoint.json"), "{}").unwrap();
        assert_eq!(c.adopt_stem_named_metrics().unwrap(), Some(old.clone()));
        assert!(!old.exists());
        assert_eq!(std::fs::read_to_string(c.metrics()).unwrap(), online);
        // Never over a log already under the new name.
        std::fs::write(&old, online).unwrap();
        assert_eq!(c.adopt_stem_named_metrics().unwrap(), None);
        assert!(old.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
