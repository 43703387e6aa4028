//! `emo-train eval`: the file's deterministic policy in the real simulator
//! ([`emo_train::evaluate_file`]).

use std::path::PathBuf;

use emo_train::{evaluate_file, write_json, AgentFiles};

use super::CliError;

/// `emo-train eval`'s arguments.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The .emo file with a policy.
    #[arg(long)]
    agent: PathBuf,
    /// HalfCheetah-v4, Hopper-v4, Walker2d-v4, Pendulum-v1.
    #[arg(long)]
    env: String,
    /// Episodes.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Seed of the first episode's reset (episode k uses seed + k).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the JSON report (default: beside the agent, NAME.eval.json).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs `emo-train eval`.
pub fn run(args: &EvalArgs) -> Result<(), CliError> {
    let report = evaluate_file(&args.agent, &args.env, args.episodes, args.seed)?;
    let score = match (report.score_mean, report.score_std) {
        (Some(m), Some(s)) => format!(", D4RL normalised score {m:.2} +- {s:.2}"),
        _ => String::new(),
    };
    println!(
        "{}: {} episodes, return {:.2} +- {:.2}{score}",
        report.env, report.episodes, report.return_mean, report.return_std
    );
    let out = args.out.clone().unwrap_or_else(|| AgentFiles::new(&args.agent).eval());
    write_json(&out, &report)?;
    println!("wrote {}", out.display());
    Ok(())
}
