//! `emo-train`: the command-line front of the trainer.
//!
//! `pipeline` does the whole job (model, policy, evaluation, report); `model` and `policy` are
//! its two training stages on their own; `collect` makes D4RL-style datasets; `eval`,
//! `calibrate`, `dataset-info` and `inspect` look at what was made; `random-model` writes an
//! untrained file for trying bindings.

use emo_train::inspect;
use emo_train::model_command::{self, ModelArgs};

// candle allocates per operation; mimalloc made training steps 25-45 % faster than glibc here.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(name = "emo-train", version, about = "Train and inspect EMO models (entropy-regularised model-based offline RL)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train an EMO dynamics model (algorithm 2: warm-up, then regularisation) and export it.
    Model {
        /// The dataset: D4RL HDF5, Minari HDF5, or NPZ with D4RL key names.
        #[arg(long)]
        dataset: PathBuf,
        /// A TOML file of config values, layered over the preset.
        #[arg(long)]
        config: Option<PathBuf>,
        /// A shipped preset (default: the one named in the dataset's file name, else `default`).
        #[arg(long)]
        preset: Option<String>,
        /// The model file to write; the warm-up model, config, report and metrics go beside it.
        #[arg(long)]
        out: PathBuf,
        /// Overrides the config's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Skip rows with NaN or infinite values instead of refusing the dataset.
        #[arg(long)]
        drop_nonfinite: bool,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
        /// Continue a killed run from its checkpoint (same config and dataset).
        #[arg(long)]
        resume: bool,
    },
    /// Learn a SAC policy in the file's pessimistic MDP (algorithm 5) and write the file again
    /// with the policy in it.
    Policy {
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
        /// A shipped preset (default: the one named in the dataset's file name).
        #[arg(long)]
        preset: Option<String>,
        /// A TOML file of config values, layered over the preset.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Overrides the config's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Overrides the file's lambda.
        #[arg(long)]
        lambda: Option<f32>,
        /// Continue a killed run from its checkpoint.
        #[arg(long)]
        resume: bool,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
    },
    /// Dataset in, evaluated agent out: model, policy, evaluation in the real environment, and a
    /// report (JSON and Markdown), for one of the paper's methods or the MOPO baseline.
    Pipeline {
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
        #[arg(long, value_enum, default_value_t = emo_train::pipeline::Method::Emo)]
        method: emo_train::pipeline::Method,
        /// A shipped preset (default: the one named in the dataset's file name).
        #[arg(long)]
        preset: Option<String>,
        /// A TOML file of config values, layered over the preset.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Overrides the config's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Continue a killed run: finished stages are kept, a running one resumes.
        #[arg(long)]
        resume: bool,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
    },
    /// Run the file's deterministic policy in the real simulator; print and save mean and std
    /// of the return and of the D4RL normalised score.
    Eval {
        /// The .emo file with a policy.
        #[arg(long)]
        agent: PathBuf,
        /// HalfCheetah-v4, Hopper-v4, Walker2d-v4 (built with --features mujoco), Pendulum-v1.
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
    },
    /// Measure whether u(s, a) tracks the model's true one-step error, in and out of the data,
    /// with the real simulator (Spearman correlation, JSON and a PNG scatter plot).
    Calibrate {
        /// The .emo model.
        #[arg(long)]
        model: PathBuf,
        /// HalfCheetah-v4, Hopper-v4, Walker2d-v4 (built with --features mujoco).
        #[arg(long)]
        env: String,
        /// A dataset with infos/qpos and infos/qvel.
        #[arg(long)]
        dataset: PathBuf,
        /// Rows of the dataset to start from.
        #[arg(long, default_value_t = 1000)]
        samples: usize,
        /// Random-policy rollout horizon.
        #[arg(long, default_value_t = 5)]
        horizon: usize,
        /// Seed of the row choice and the random actions.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output prefix (default: the model's path without .emo).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Make a D4RL-layout HDF5 dataset the D4RL way: random actions, or online SAC policies
    /// (medium = stopped at a share of the expert return; medium-replay = its replay buffer).
    Collect {
        /// HalfCheetah-v4, Hopper-v4, Walker2d-v4 (built with --features mujoco), Pendulum-v1.
        #[arg(long)]
        env: String,
        /// random, medium, medium-replay, expert, medium-expert.
        #[arg(long, value_enum)]
        kind: emo_train::collect::Kind,
        /// Rows to write (medium-replay: at most this many).
        #[arg(long)]
        size: usize,
        /// The HDF5 file to write.
        #[arg(long)]
        out: PathBuf,
        /// Seed of the SAC run and of the episodes' resets.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// SAC's budget of environment steps.
        #[arg(long, default_value_t = 300_000)]
        train_steps: usize,
        /// Medium = the first evaluation reaching this share of the expert reference return.
        #[arg(long, default_value_t = 1.0 / 3.0)]
        medium_fraction: f64,
        /// Medium = the first evaluation reaching this return (instead of the share; for tasks
        /// without D4RL reference returns, e.g. Pendulum-v1).
        #[arg(long, allow_negative_numbers = true)]
        medium_return: Option<f64>,
        /// A TOML file with a [sac] table changing the SAC settings.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Continue a killed run from its checkpoint.
        #[arg(long)]
        resume: bool,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
    },
    /// Plot the learning curves of pipeline runs side by side (one line per report.json).
    Curves {
        /// The runs' report.json files.
        #[arg(required = true)]
        reports: Vec<PathBuf>,
        /// The PNG to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Print a dataset's size, episodes, returns and their D4RL normalised scores.
    DatasetInfo {
        /// The dataset: D4RL HDF5, Minari HDF5, or NPZ.
        file: PathBuf,
        /// Skip rows with NaN or infinite values instead of refusing the dataset.
        #[arg(long)]
        drop_nonfinite: bool,
    },
    /// Print a .emo file's shapes, rules, parameter counts and provenance, and one query.
    Inspect {
        /// The .emo file.
        file: PathBuf,
    },
    /// Write a .emo file with random weights and the paper's halfcheetah shapes (an untrained
    /// stand-in for testing controllers and bindings).
    RandomModel {
        /// Where to write it.
        #[arg(long)]
        out: PathBuf,
        /// Seed of the weights.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Leave the policy out.
        #[arg(long)]
        no_policy: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Model { dataset, config, preset, out, seed, drop_nonfinite, quiet, resume } => {
            let args = ModelArgs { dataset, config, preset, out, seed, drop_nonfinite, quiet, resume };
            model_command::run(&args).map_err(|e| e.to_string())
        }
        Command::Policy { model, dataset, env, out, preset, config, seed, lambda, resume, quiet } => {
            let args = emo_train::policy::command::PolicyArgs { model, dataset, env, out, preset, config, seed, lambda, resume, quiet };
            emo_train::policy::command::run(&args).map(|_| ()).map_err(|e| e.to_string())
        }
        Command::Pipeline { dataset, env, out, method, preset, config, seed, resume, quiet } => {
            let args = emo_train::pipeline::PipelineArgs { dataset, env, out, method, preset, config, seed, resume, quiet };
            emo_train::pipeline::run(&args).map(|_| ()).map_err(|e| e.to_string())
        }
        Command::Eval { agent, env, episodes, seed, out } => {
            emo_train::eval::run(&agent, &env, episodes, seed, out.as_deref()).map(|_| ()).map_err(|e| e.to_string())
        }
        Command::Calibrate { model, env, dataset, samples, horizon, seed, out } => {
            emo_train::calibrate::run(&model, &env, &dataset, samples, horizon, seed, out.as_deref()).map(|_| ()).map_err(|e| e.to_string())
        }
        Command::DatasetInfo { file, drop_nonfinite } => {
            emo_train::dataset_info::run(&file, drop_nonfinite).map_err(|e| e.to_string())
        }
        Command::Collect { env, kind, size, out, seed, train_steps, medium_fraction, medium_return, config, resume, quiet } => {
            let args = emo_train::collect::CollectArgs { env, kind, size, out, seed, train_steps, medium_fraction, medium_return, config, resume, quiet };
            emo_train::collect::run(&args).map(|_| ()).map_err(|e| e.to_string())
        }
        Command::Curves { reports, out } => emo_train::curve::compare(&reports, &out).map(|()| println!("wrote {}", out.display())).map_err(|e| e.to_string()),
        Command::Inspect { file } => inspect::run(&file).map_err(|e| e.to_string()),
        Command::RandomModel { out, seed, no_policy } => {
            inspect::random_model(&out, seed, no_policy).map_err(|e| e.to_string())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
