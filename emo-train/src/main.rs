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
    // Rust ignores SIGPIPE, so a reader that closes the pipe early (`emo-train table D | head`)
    // would make the next `println!` panic. A command-line tool ends quietly instead, as C tools
    // do: the default action. Files are written before anything is printed, so nothing is lost.
    // SAFETY: called first thing in main, before any thread exists; `signal` with SIG_DFL
    // installs no handler code.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    match cli::Cli::parse().run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
