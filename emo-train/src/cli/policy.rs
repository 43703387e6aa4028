//! `emo-train policy`: a model file and its dataset in, the same file with a SAC policy out.
//!
//! The MDP is the model file's: its dynamics and rules (`--lambda` overrides lambda). The
//! config (SAC, algorithm 5) resolves as `model`'s does: the preset named by the dataset's file
//! name (or `--preset`), a `--config` file over it, `--seed`.

use std::path::PathBuf;

use emo_train::policy::{check_run, learn_policy, PolicyRun};
use emo_train::{write_atomic, AgentFiles, ConfigChoice, Dataset, EmoMdp, LoadOptions};

use super::{console, shown, CliError, RunFlags};

/// `emo-train policy`'s arguments.
#[derive(clap::Args, Debug)]
pub struct PolicyArgs {
    /// The .emo model.
    #[arg(long)]
    model: PathBuf,
    /// The dataset it was trained on (rollout start states).
    #[arg(long)]
    dataset: PathBuf,
    /// The environment to evaluate in: HalfCheetah-v4, Hopper-v4, Walker2d-v4, Pendulum-v1.
    #[arg(long)]
    env: String,
    /// The agent file to write (model + policy).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    config: ConfigChoice,
    /// Overrides the file's lambda.
    #[arg(long)]
    lambda: Option<f32>,
    #[command(flatten)]
    flags: RunFlags,
}

/// Runs `emo-train policy`.
pub fn run(args: &PolicyArgs) -> Result<(), CliError> {
    let cfg = args.config.resolve(&args.dataset)?;
    cfg.apply_threads();
    let files = AgentFiles::new(&args.out);
    let bytes = emo_train::read_emo(&args.model)?;
    let model = emo_train::load_emo(&bytes, &args.model)?;
    let ds = Dataset::load(&args.dataset, &LoadOptions::default())?;
    let mdp = EmoMdp::with_lambda(model.file(), args.lambda, cfg.policy.stochastic_model)?;
    let run = PolicyRun {
        mdp: &mdp,
        model: model.file(),
        rules: mdp.rules,
        dataset: &ds,
        env: &args.env,
        config: &cfg,
        method: None,
        model_sha256: &emo_train::dataset::sha256_hex(&bytes),
        files: &files,
        resume: args.flags.resume,
    };
    // Every refusal before the first write: the curve beside --out is truncated by a new run.
    check_run(&run)?;
    emo_train::output::create_parent(&files.agent)?;
    let mut console = console(&files.metrics(), args.flags)?;
    write_atomic(&files.config(), cfg.to_toml().as_bytes())?;
    let outcome = learn_policy(&run, &mut console)?;
    drop(console);
    let r = &outcome.report;
    println!(
        "{}: {} updates; score {} (mean of the last {} evaluations)",
        r.env,
        r.updates,
        shown(r.score, 2),
        r.score_last
    );
    println!("wrote {} (curve, report and config beside it)", run.files.agent.display());
    Ok(())
}
