//! `emo-train policy`: a model file and its dataset in, the same file with a SAC policy out.
//!
//! The MDP is the model file's: its dynamics and rules (`--lambda` overrides lambda). The
//! config (SAC, algorithm 5) resolves as `model`'s does: the preset named by the dataset's file
//! name (or `--preset`), a `--config` file over it, `--seed`.

use std::path::PathBuf;

use super::learn::{learn, PolicyError, PolicyOutcome};
use super::mdp::EmoMdp;
use crate::dataset::{Dataset, LoadOptions};
use crate::model_command::{beside, resolve_config, ModelArgs};
use crate::observer::Console;
use crate::output::{write_atomic, WriteError};

/// The command's arguments.
#[derive(Debug, Clone)]
pub struct PolicyArgs {
    /// The `.emo` model.
    pub model: PathBuf,
    /// The dataset (start states; the real-data share).
    pub dataset: PathBuf,
    /// The environment to evaluate in.
    pub env: String,
    /// The agent file to write.
    pub out: PathBuf,
    /// A preset.
    pub preset: Option<String>,
    /// A TOML file over it.
    pub config: Option<PathBuf>,
    /// Overrides the seed.
    pub seed: Option<u64>,
    /// Overrides the file's lambda.
    pub lambda: Option<f32>,
    /// Continue a killed run.
    pub resume: bool,
    /// No progress bars.
    pub quiet: bool,
}

/// Runs the command.
pub fn run(args: &PolicyArgs) -> Result<PolicyOutcome, PolicyError> {
    let margs = ModelArgs {
        dataset: args.dataset.clone(),
        config: args.config.clone(),
        preset: args.preset.clone(),
        out: args.out.clone(),
        seed: args.seed,
        drop_nonfinite: false,
        quiet: args.quiet,
        resume: args.resume,
    };
    let cfg = resolve_config(&margs)?;
    cfg.apply_threads();
    if let Some(l) = args.lambda {
        if !(l.is_finite() && l >= 0.0) {
            return Err(PolicyError::Shapes(format!("--lambda {l}: must be finite and >= 0")));
        }
    }
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| WriteError { path: dir.into(), source })?;
    }
    let bytes = std::fs::read(&args.model).map_err(|source| PolicyError::Read { path: args.model.clone(), source })?;
    let model = emo_core::Model::load(&bytes).map_err(|source| PolicyError::Model { path: args.model.clone(), source })?;
    let ds = Dataset::load(&args.dataset, &LoadOptions::default())?;
    let mut rules = model.file().rules;
    if let Some(l) = args.lambda {
        rules.penalty.lambda = l;
    }
    let mut mdp = EmoMdp::from_file(model.file(), cfg.policy.stochastic_model)?;
    mdp.rules = rules;
    let metrics = beside(&args.out, ".metrics.jsonl");
    let mut console = Console::new(&metrics, args.quiet, args.resume).map_err(|source| WriteError { path: metrics.clone(), source })?;
    write_atomic(&beside(&args.out, ".config.toml"), cfg.to_toml().as_bytes())?;
    let outcome = learn(&mdp, model.file(), rules, &ds, &args.env, &cfg, "policy", &args.out, args.resume, &mut console)?;
    drop(console);
    let r = &outcome.report;
    println!(
        "{}: {} updates; score {} (mean of the last {} evaluations)",
        r.env,
        r.updates,
        r.score.map(|s| format!("{s:.2}")).unwrap_or_else(|| "-".into()),
        r.score_last
    );
    println!("wrote {} (curve, report and config beside it)", args.out.display());
    Ok(outcome)
}
