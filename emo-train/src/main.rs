//! `emo-train`: the command-line front of the trainer.
//!
//! Today it inspects `.emo` files and writes random (untrained) ones for trying the inference
//! stack; the training, evaluation and pipeline commands come with their issues.

use emo_train::inspect;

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
        Command::Inspect { file } => inspect::run(&file),
        Command::RandomModel { out, seed, no_policy } => inspect::random_model(&out, seed, no_policy),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
