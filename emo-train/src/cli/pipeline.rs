//! `emo-train pipeline`: dataset in, evaluated agent out, in one command
//! ([`emo_train::run_pipeline`] has the stages and the files they write).

use std::path::PathBuf;

use emo_train::{run_pipeline, ConfigChoice, Method, PipelineRun, RunFolder};

use super::{console, shown, CliError, RunFlags};

/// `emo-train pipeline`'s arguments.
#[derive(clap::Args, Debug)]
pub struct PipelineArgs {
    /// The dataset.
    #[arg(long)]
    dataset: PathBuf,
    /// The environment to evaluate in.
    #[arg(long)]
    env: String,
    /// The output folder.
    #[arg(long)]
    out: PathBuf,
    /// emo, nll (lambda 0), nll-penalty, emo-informed (algorithm 4), mopo (ensemble).
    #[arg(long, value_enum, default_value_t = Method::Emo)]
    method: Method,
    #[command(flatten)]
    config: ConfigChoice,
    #[command(flatten)]
    flags: RunFlags,
}

/// Runs `emo-train pipeline`.
pub fn run(args: &PipelineArgs) -> Result<(), CliError> {
    let folder = RunFolder::new(&args.out);
    let run = PipelineRun::prepare(
        &args.dataset,
        &args.env,
        args.method,
        &args.config,
        folder,
        args.flags.resume,
    )?;
    let mut console = console(&run.folder.metrics(), args.flags)?;
    let report = run_pipeline(&run, &mut console)?;
    drop(console);
    println!(
        "{}: score {} (mean of the last {} evaluations); agent.emo in MuJoCo through emo-core: return {:.1} +- {:.1}, score {}",
        report.method(),
        shown(report.score(), 1),
        report.policy.score_last,
        report.final_eval.return_mean,
        report.final_eval.return_std,
        shown(report.final_eval.score_mean, 1)
    );
    let t = &report.policy.throughput;
    println!(
        "policy stage: {} SAC updates/s, {} rollout rows/s ({:.0} s in updates, {:.0} in rollouts, {:.0} in evaluations)",
        shown(t.updates_per_second(), 0),
        shown(t.rollout_rows_per_second(), 0),
        t.update_seconds,
        t.rollout_seconds,
        t.eval_seconds
    );
    println!("wrote {} (report: {})", report.agent.display(), run.folder.report_md().display());
    Ok(())
}
