//! The `emo-train` command: one file per subcommand, each a `clap::Args` payload and a `run`
//! that turns it into the library's typed inputs, calls one library function, and prints.
//!
//! Nothing here trains or evaluates: that is the library's (`emo_train::train_model`,
//! `learn_policy`, `run_pipeline`, `evaluate_file`, `calibrate`, `collect`).

mod calibrate;
mod collect;
mod convert;
mod curves;
mod dataset_info;
mod eval;
mod inspect;
mod model;
mod pipeline;
mod policy;
mod sweep;
mod table;

use clap::{Args, Parser, Subcommand};

/// The command line.
#[derive(Parser, Debug)]
#[command(
    name = "emo-train",
    version,
    about = "Train and inspect EMO models (entropy-regularised model-based offline RL)"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train an EMO dynamics model (algorithm 2: warm-up, then regularisation) and export it.
    Model(model::ModelArgs),
    /// Learn a SAC policy in the file's pessimistic MDP (algorithm 5) and write the file again
    /// with the policy in it.
    Policy(policy::PolicyArgs),
    /// Dataset in, evaluated agent out: model, policy, evaluation in the real environment, and a
    /// report (JSON and Markdown), for one of the paper's methods or the MOPO baseline.
    Pipeline(pipeline::PipelineArgs),
    /// Run the file's deterministic policy in the real simulator; print and save mean and std
    /// of the return and of the D4RL normalised score.
    Eval(eval::EvalArgs),
    /// Measure whether u(s, a) tracks the model's true one-step error, in and out of the data,
    /// with the real simulator (Spearman correlation, JSON and a PNG scatter plot).
    Calibrate(calibrate::CalibrateArgs),
    /// Make a D4RL-layout HDF5 dataset the D4RL way: random actions, or online SAC policies
    /// (medium = stopped at a share of the expert return; medium-replay = its replay buffer).
    Collect(collect::CollectArgs),
    /// A grid of pipeline runs (datasets x methods x seeds x config overrides), --jobs N at a
    /// time here or as a Slurm job array; started again, it resumes.
    Sweep(sweep::SweepArgs),
    /// A sweep's results as the paper's table 1: mean ± standard error over seeds (Markdown,
    /// CSV, PNG).
    Table(table::TableArgs),
    /// Plot the learning curves of pipeline runs side by side (one line per report.json).
    Curves(curves::CurvesArgs),
    /// Print a dataset's size, episodes, returns and their D4RL normalised scores.
    DatasetInfo(dataset_info::DatasetInfoArgs),
    /// Print a .emo file's shapes, rules, parameter counts and provenance, and one query.
    Inspect(inspect::InspectArgs),
    /// Rewrite a .emo file with its weights in bf16 (format version 2: half the weights' bytes,
    /// a faster query) or back in f32, and print how much the answers move.
    Convert(convert::ConvertArgs),
    /// Write a .emo file with random weights and the paper's halfcheetah shapes (an untrained
    /// stand-in for testing controllers and bindings).
    RandomModel(inspect::RandomModelArgs),
}

/// The flags of every long run.
#[derive(Args, Debug, Clone, Copy)]
pub struct RunFlags {
    /// Continue a killed run: finished stages are kept, a running one resumes from its
    /// checkpoint (same config and dataset).
    #[arg(long)]
    pub resume: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// An error of any command, as the user sees it.
pub type CliError = Box<dyn std::error::Error>;

impl Cli {
    /// Runs the chosen command.
    pub fn run(self) -> Result<(), CliError> {
        match self.command {
            Command::Model(args) => model::run(&args),
            Command::Policy(args) => policy::run(&args),
            Command::Pipeline(args) => pipeline::run(&args),
            Command::Eval(args) => eval::run(&args),
            Command::Calibrate(args) => calibrate::run(&args),
            Command::Collect(args) => collect::run(&args),
            Command::Sweep(args) => sweep::run(&args),
            Command::Table(args) => table::run(&args),
            Command::Curves(args) => curves::run(&args),
            Command::DatasetInfo(args) => dataset_info::run(&args),
            Command::Inspect(args) => inspect::run(&args),
            Command::RandomModel(args) => inspect::random_model(&args),
            Command::Convert(args) => convert::run(&args),
        }
    }
}

/// A metrics log and progress bars for a run whose metrics go to `path`.
fn console(
    path: &std::path::Path,
    flags: RunFlags,
) -> Result<emo_train::Console, emo_train::WriteError> {
    emo_train::Console::new(path, flags.quiet, flags.resume)
        .map_err(|source| emo_train::WriteError { path: path.into(), source })
}

/// A score for printing: one decimal, or `-` where there is none.
fn shown(score: Option<f64>, decimals: usize) -> String {
    score.map(|v| format!("{v:.decimals$}")).unwrap_or_else(|| "-".into())
}
