//! `emo-train dataset-info`: a dataset's size, episodes, returns and normalised scores
//! ([`emo_train::dataset::describe`]).

use std::path::PathBuf;

use emo_train::{Dataset, LoadOptions};

use super::CliError;

/// `emo-train dataset-info`'s arguments.
#[derive(clap::Args, Debug)]
pub struct DatasetInfoArgs {
    /// The dataset: D4RL HDF5, Minari HDF5, or NPZ.
    file: PathBuf,
    /// Skip rows with NaN or infinite values instead of refusing the dataset.
    #[arg(long)]
    drop_nonfinite: bool,
}

/// Runs `emo-train dataset-info`.
pub fn run(args: &DatasetInfoArgs) -> Result<(), CliError> {
    let ds = Dataset::load(
        &args.file,
        &LoadOptions { drop_nonfinite: args.drop_nonfinite, ..LoadOptions::default() },
    )?;
    print!("{}", emo_train::dataset::describe(&ds));
    Ok(())
}
