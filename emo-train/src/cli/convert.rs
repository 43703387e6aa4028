//! `emo-train convert` ([`emo_train::convert`]).

use std::path::PathBuf;

use emo_core::format::WeightType;
use emo_train::write_atomic;

use super::CliError;

/// The weight types a file can be written in.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Weights {
    /// bfloat16: format version 2, half the weights' bytes, a faster query.
    Bf16,
    /// f32: format version 1 (exact from a bf16 file).
    F32,
}

/// `emo-train convert`'s arguments.
#[derive(clap::Args, Debug)]
pub struct ConvertArgs {
    /// The .emo file to convert.
    file: PathBuf,
    /// The weight type to write.
    #[arg(long, value_enum)]
    weights: Weights,
    /// Where to write the converted file.
    #[arg(long)]
    out: PathBuf,
    /// Queries on which the two files' answers are compared.
    #[arg(long, default_value_t = 1000)]
    samples: usize,
    /// Seed of those queries' inputs.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Converts, writes atomically, and prints what changed.
pub fn run(args: &ConvertArgs) -> Result<(), CliError> {
    let bytes = emo_train::read_emo(&args.file)?;
    let to = match args.weights {
        Weights::Bf16 => WeightType::Bf16,
        Weights::F32 => WeightType::F32,
    };
    let c = emo_train::convert::convert(&bytes, to, args.samples, args.seed)
        .map_err(|source| emo_train::EmoFileError::Invalid { path: args.file.clone(), source })?;
    write_atomic(&args.out, &c.bytes)?;
    let a = &c.accuracy;
    println!(
        "wrote {} (.emo version {}, {} bytes; {} had {} bytes)",
        args.out.display(),
        c.version,
        c.bytes.len(),
        args.file.display(),
        bytes.len()
    );
    println!(
        "largest relative change over {} queries around the input statistics: next state {:.2e}, \
         log-variance {:.2e}, u {:.2e}, reward {:.2e}, action {}",
        a.samples,
        a.next_obs,
        a.log_var,
        a.uncertainty,
        a.reward,
        a.action.map_or_else(|| "- (no policy)".into(), |e| format!("{e:.2e}"))
    );
    Ok(())
}
