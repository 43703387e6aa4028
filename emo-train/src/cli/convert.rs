//! `emo-train convert` ([`emo_train::convert`]).

use std::path::{Path, PathBuf};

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

/// `--out` names the file being narrowed to bf16: its f32 weights would be gone.
#[derive(Debug, thiserror::Error)]
#[error(
    "{0}: --out is the file being converted; rounding to bf16 cannot be undone, so write the \
     bf16 copy to another path"
)]
struct NarrowedInPlace(PathBuf);

/// `--samples 0`: the change the conversion makes would be reported as 0, measured on nothing.
#[derive(Debug, thiserror::Error)]
#[error(
    "--samples 0: the answers of the two files are compared on --samples queries; give at least 1"
)]
struct NoSamples;

/// Whether `a` and `b` name one file (the same path, or two paths to one existing file).
fn same_file(a: &Path, b: &Path) -> bool {
    a == b || matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}

/// Converts, writes atomically, and prints what changed.
pub fn run(args: &ConvertArgs) -> Result<(), CliError> {
    let to = match args.weights {
        Weights::Bf16 => WeightType::Bf16,
        Weights::F32 => WeightType::F32,
    };
    if args.samples == 0 {
        return Err(NoSamples.into());
    }
    // Widening to f32 is exact, so only narrowing in place loses anything.
    if to == WeightType::Bf16 && same_file(&args.file, &args.out) {
        return Err(NarrowedInPlace(args.out.clone()).into());
    }
    let bytes = emo_train::read_emo(&args.file)?;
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
