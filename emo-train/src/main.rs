//! `emo-train`: the command-line front of the trainer (the commands are in `cli/`).
//!
//! `pipeline` does the whole job (model, policy, evaluation, report); `model` and `policy` are
//! its two training stages on their own; `collect` makes D4RL-style datasets; `eval`,
//! `calibrate`, `dataset-info` and `inspect` look at what was made; `random-model` writes an
//! untrained file for trying bindings.

mod cli;

use std::process::ExitCode;

use clap::Parser;

// candle allocates per operation; mimalloc made training steps 25-45 % faster than glibc here.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    match cli::Cli::parse().run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
