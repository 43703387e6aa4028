//! `emo-train calibrate`: does `u(s, a)` track the model's true error?
//! ([`emo_train::calibrate`]).

use std::path::PathBuf;

use emo_train::calibrate::{calibrate, plot_scatter, CalibrationSettings};
use emo_train::{beside, write_json, Dataset, LoadOptions};

use super::CliError;

/// `emo-train calibrate`'s arguments.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// The .emo model.
    #[arg(long)]
    model: PathBuf,
    /// HalfCheetah-v4, Hopper-v4, Walker2d-v4.
    #[arg(long)]
    env: String,
    /// A dataset with infos/qpos and infos/qvel.
    #[arg(long)]
    dataset: PathBuf,
    #[command(flatten)]
    settings: CalibrationSettings,
    /// Output prefix (default: the model's path without .emo).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs `emo-train calibrate`: measures, prints, writes `PREFIX.calibration.json` and `.png`.
pub fn run(args: &CalibrateArgs) -> Result<(), CliError> {
    let bytes = emo_train::read_emo(&args.model)?;
    let model = emo_train::load_emo(&bytes, &args.model)?;
    let ds = Dataset::load(&args.dataset, &LoadOptions::default())?;
    let mut env = emo_env::make(&args.env)?;
    let (report, pairs) = calibrate(&model, env.as_mut(), &ds, &args.settings)?;
    // Written before anything is printed (a reader that closes the pipe early ends the process).
    let base = args.out.clone().unwrap_or_else(|| beside(&args.model, ""));
    let json = base.with_file_name(format!(
        "{}.calibration.json",
        base.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    ));
    let png = json.with_extension("png");
    write_json(&json, &report)?;
    plot_scatter(&pairs, args.settings.horizon, &png)?;
    println!(
        "{}: Spearman(u, true error) over {} pairs: {:.3}",
        report.env,
        pairs.len(),
        report.spearman
    );
    println!(
        "group              pairs    mean u   mean error   Spearman   model r    true r   |r error|  corr(r)"
    );
    for g in &report.groups {
        let name =
            if g.group == 0 { "data".to_string() } else { format!("rollout step {}", g.group) };
        println!(
            "{name:16} {:7} {:9.4} {:12.4} {:10.3} {:9.3} {:9.3} {:10.3} {:8.3}",
            g.n,
            g.mean_u,
            g.mean_error,
            g.spearman,
            g.mean_reward,
            g.mean_true_reward,
            g.mean_reward_error,
            g.reward_correlation
        );
    }
    if report.replay_max_abs_diff > 1e-5 {
        println!(
            "note: the simulator's next observations differ from the dataset's by up to {:.2e}",
            report.replay_max_abs_diff
        );
    }
    println!("wrote {} and {}", json.display(), png.display());
    Ok(())
}
