//! `emo-train curves`: pipeline runs' learning curves side by side ([`emo_train::curve`]).

use std::path::PathBuf;

use super::CliError;

/// `emo-train curves`'s arguments.
#[derive(clap::Args, Debug)]
pub struct CurvesArgs {
    /// The runs' report.json files.
    #[arg(required = true)]
    reports: Vec<PathBuf>,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `emo-train curves`.
pub fn run(args: &CurvesArgs) -> Result<(), CliError> {
    emo_train::curve::plot_runs(&args.reports, &args.out)?;
    println!("wrote {}", args.out.display());
    Ok(())
}
