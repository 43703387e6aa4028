//! `emo-train inspect` and `emo-train random-model` ([`emo_train::inspect`]).

use std::path::PathBuf;

use emo_train::inspect::{describe, query_at_input_mean, random_file};
use emo_train::write_atomic;

use super::CliError;

/// `emo-train inspect`'s arguments.
#[derive(clap::Args, Debug)]
pub struct InspectArgs {
    /// The .emo file.
    file: PathBuf,
}

/// `emo-train random-model`'s arguments.
#[derive(clap::Args, Debug)]
pub struct RandomModelArgs {
    /// Where to write it.
    #[arg(long)]
    out: PathBuf,
    /// Seed of the weights.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Leave the policy out.
    #[arg(long)]
    no_policy: bool,
}

/// Prints what the file holds and the answer to one query at the input mean.
pub fn run(args: &InspectArgs) -> Result<(), CliError> {
    let bytes = emo_train::read_emo(&args.file)?;
    let model = emo_train::load_emo(&bytes, &args.file)?;
    print!("{}", describe(&args.file, bytes.len(), &model));
    let step = query_at_input_mean(&model)
        .map_err(|source| emo_train::EmoFileError::Invalid { path: args.file.clone(), source })?;
    println!(
        "query at the input mean: reward {:.4}, u(s,a) {:.4}, penalised reward {:.4}, done {}",
        step.reward, step.uncertainty, step.penalised_reward, step.done
    );
    Ok(())
}

/// Writes a random halfcheetah-shaped file.
pub fn random_model(args: &RandomModelArgs) -> Result<(), CliError> {
    let bytes = random_file(args.seed, args.no_policy)
        .map_err(|source| emo_train::EmoFileError::Invalid { path: args.out.clone(), source })?;
    write_atomic(&args.out, &bytes)?;
    println!(
        "wrote {} ({} bytes, random weights, seed {})",
        args.out.display(),
        bytes.len(),
        args.seed
    );
    Ok(())
}
