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
    /// Also describe the best SHARE of the episodes by return, the rows `[policy]
    /// bc_best_episodes = SHARE` clones (in (0, 1]), beside all of them.
    #[arg(long, value_name = "SHARE")]
    best_episodes: Option<f32>,
}

/// Runs `emo-train dataset-info`.
pub fn run(args: &DatasetInfoArgs) -> Result<(), CliError> {
    let ds = Dataset::load(
        &args.file,
        &LoadOptions { drop_nonfinite: args.drop_nonfinite, ..LoadOptions::default() },
    )?;
    print!("{}", emo_train::dataset::describe(&ds));
    if let Some(share) = args.best_episodes {
        if !emo_train::policy::cloning::is_episode_share(share) {
            return Err(format!("--best-episodes {share}: must be in (0, 1]").into());
        }
        let line = |what: &str, c: &emo_train::policy::cloning::ClonedEpisodes| {
            println!(
                "{what}: {} episodes, {} rows, return mean {:.2}, length mean {:.1}, reward a step {:.3}",
                c.episodes, c.rows, c.return_mean, c.length_mean, c.reward_per_step
            )
        };
        use emo_train::policy::cloning::cloned_episodes;
        if let (Some(best), Some(all)) = (cloned_episodes(&ds, share), cloned_episodes(&ds, 1.0)) {
            line(&format!("the best {share} of episodes by return (what bc_best_episodes = {share} clones)"), &best);
            line("all episodes", &all);
        }
    }
    Ok(())
}
