//! `emo-train collect`: D4RL-layout HDF5 datasets made the D4RL way ([`emo_train::collect`]).

use std::path::PathBuf;

use emo_train::collect::{collect, CollectSpec};
use emo_train::{CollectFiles, ModelConfig};

use super::{console, CliError, RunFlags};

/// `emo-train collect`'s arguments.
#[derive(clap::Args, Debug)]
pub struct CollectArgs {
    #[command(flatten)]
    spec: CollectSpec,
    /// A TOML file with a [sac] table changing the SAC settings.
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    flags: RunFlags,
}

/// Runs `emo-train collect`.
pub fn run(args: &CollectArgs) -> Result<(), CliError> {
    args.spec.validate()?;
    let mut cfg = ModelConfig::collect_preset();
    if let Some(path) = &args.config {
        cfg = cfg.with_file(path)?;
    }
    cfg.apply_threads();
    emo_train::output::create_parent(&args.spec.out)?;
    let files = CollectFiles::new(&args.spec.out);
    if args.flags.resume {
        if let Some(old) = files.adopt_stem_named_metrics()? {
            eprintln!(
                "moved the collection's log {} to {}",
                old.display(),
                files.metrics().display()
            );
        }
    }
    let mut console = console(&files.metrics(), args.flags)?;
    let written = collect(&args.spec, &cfg, args.flags.resume, &mut console)?;
    drop(console);
    println!(
        "wrote {} ({} rows, {} episodes, mean reward {:.3})",
        args.spec.out.display(),
        written.rows,
        written.episodes,
        written.mean_reward
    );
    Ok(())
}
