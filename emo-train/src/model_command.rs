//! `emo-train model`: dataset in, EMO dynamics model out, with everything beside it.
//!
//! For `--out DIR/name.emo` the run writes, each atomically:
//! `name.emo` (the EMO model), `name.warm-up.emo` (the NLL model after phase 1),
//! `name.config.toml` (the resolved config), `name.report.json` (phases, parameter count,
//! tables 4 and 5 for both models), and streams `name.metrics.jsonl` as it goes. While it runs
//! it keeps a checkpoint beside them (see [`crate::model::checkpoint`]); `--resume` continues a
//! killed run from it, and a finished run removes it.

use std::path::{Path, PathBuf};

use crate::config::{ConfigError, ModelConfig, PRESETS};
use crate::dataset::{Dataset, DatasetError, LoadOptions};
use crate::model::checkpoint::Checkpointer;
use crate::model::train::{train_with_checkpoints, Observer, TrainOutput};
use crate::model::TrainError;
use crate::observer::Console;
use crate::output::{write_atomic, WriteError};

/// What the command can fail on.
#[derive(Debug, thiserror::Error)]
pub enum ModelCommandError {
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
    /// The metrics file could not be created.
    #[error("cannot create {path}: {source}")]
    Metrics { path: PathBuf, source: std::io::Error },
}

/// The command's arguments.
#[derive(Debug, Clone)]
pub struct ModelArgs {
    /// The dataset file.
    pub dataset: PathBuf,
    /// A TOML file layered over the preset.
    pub config: Option<PathBuf>,
    /// A shipped preset; chosen from the dataset's file name when not given.
    pub preset: Option<String>,
    /// The model file to write.
    pub out: PathBuf,
    /// Overrides the config's seed.
    pub seed: Option<u64>,
    /// Skip rows with NaN or infinite values instead of refusing the file.
    pub drop_nonfinite: bool,
    /// No progress bars.
    pub quiet: bool,
    /// Continue from the checkpoint a killed run of the same config and dataset left.
    pub resume: bool,
}

/// The preset whose name the dataset's file name contains (the longest such), else `default`.
pub fn preset_for(dataset: &Path) -> &'static str {
    let name = dataset.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
    PRESETS
        .iter()
        .map(|(n, _)| *n)
        .filter(|n| n.contains('-') && name.contains(n))
        .max_by_key(|n| n.len())
        .unwrap_or("default")
}

/// The resolved config of a run.
pub fn resolve_config(args: &ModelArgs) -> Result<ModelConfig, ConfigError> {
    let preset = args.preset.clone().unwrap_or_else(|| preset_for(&args.dataset).to_string());
    let mut cfg = ModelConfig::preset(&preset)?;
    if let Some(path) = &args.config {
        cfg = cfg.with_file(path)?;
    }
    if let Some(seed) = args.seed {
        cfg.seed = seed;
    }
    Ok(cfg)
}

/// `out` with its extension replaced by `suffix`.
pub fn beside(out: &Path, suffix: &str) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "model".into());
    out.with_file_name(format!("{stem}{suffix}"))
}

/// Trains (resuming from a checkpoint when asked) and writes the model, the warm-up model and
/// the report beside `out`; removes the checkpoint once everything is written.
pub fn train_and_write(ds: &Dataset, cfg: &ModelConfig, out: &Path, resume: bool, observer: &mut dyn Observer) -> Result<TrainOutput, ModelCommandError> {
    let mut checkpoint = Checkpointer::new(out, &cfg.to_toml(), &ds.sha256);
    let trained = train_with_checkpoints(ds, cfg, observer, Some(&mut checkpoint), resume)?;
    write_atomic(&beside(out, ".warm-up.emo"), &trained.warm_up_model)?;
    write_atomic(out, &trained.model)?;
    let report = serde_json::to_string_pretty(&trained.report).unwrap_or_default();
    write_atomic(&beside(out, ".report.json"), report.as_bytes())?;
    checkpoint.remove();
    Ok(trained)
}

/// Runs the command.
pub fn run(args: &ModelArgs) -> Result<(), ModelCommandError> {
    let cfg = resolve_config(args)?;
    cfg.apply_threads();
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| WriteError { path: dir.to_path_buf(), source })?;
    }
    let ds = Dataset::load(&args.dataset, &LoadOptions { drop_nonfinite: args.drop_nonfinite, ..LoadOptions::default() })?;
    let metrics_path = beside(&args.out, ".metrics.jsonl");
    let mut console = Console::new(&metrics_path, args.quiet, args.resume).map_err(|source| ModelCommandError::Metrics { path: metrics_path.clone(), source })?;
    console.message(&format!("dataset: {}", ds.summary()));
    for w in &ds.warnings {
        console.message(&format!("warning: {w}"));
    }
    write_atomic(&beside(&args.out, ".config.toml"), cfg.to_toml().as_bytes())?;
    let out = train_and_write(&ds, &cfg, &args.out, args.resume, &mut console)?;
    drop(console);
    let r = &out.report;
    println!("parameters: {}", r.parameter_count);
    println!("                 mean u on D   rollouts h=2   rollouts h=5   ratio h5/D");
    for (name, d) in [("warm-up (NLL)", &r.warm_up_diagnostics), ("EMO", &r.diagnostics)] {
        println!(
            "{name:15} {:13.4} {:14.4} {:14.4} {:12.2}",
            d.mean_u_data, d.mean_u_rollouts_h2, d.mean_u_rollouts_h5, d.ood_ratio_h5
        );
    }
    println!("wrote {} (and {}, .config.toml, .report.json, .metrics.jsonl beside it)", args.out.display(), beside(&args.out, ".warm-up.emo").display());
    Ok(())
}
