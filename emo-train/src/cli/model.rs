//! `emo-train model`: dataset in, EMO dynamics model out, with everything beside it.
//!
//! For `--out DIR/name.emo` the run writes, each atomically: `name.emo` (the EMO model),
//! `name.warm-up.emo` (the NLL model after phase 1), `name.config.toml` (the resolved config),
//! `name.report.json` (phases, parameter count, tables 4 and 5 for both models), and streams
//! `name.metrics.jsonl` as it goes ([`emo_train::ModelFiles`]).

use std::path::PathBuf;

use emo_train::{
    train_model, write_atomic, ConfigChoice, Dataset, LoadOptions, ModelFiles, Observer,
};

use super::{console, CliError, RunFlags};

/// `emo-train model`'s arguments.
#[derive(clap::Args, Debug)]
pub struct ModelArgs {
    /// The dataset: D4RL HDF5, Minari HDF5, or NPZ with D4RL key names.
    #[arg(long)]
    dataset: PathBuf,
    /// The model file to write; the warm-up model, config, report and metrics go beside it.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    config: ConfigChoice,
    /// Skip rows with NaN or infinite values instead of refusing the dataset.
    #[arg(long)]
    drop_nonfinite: bool,
    #[command(flatten)]
    flags: RunFlags,
}

/// Runs `emo-train model`.
pub fn run(args: &ModelArgs) -> Result<(), CliError> {
    let cfg = args.config.resolve(&args.dataset)?;
    cfg.apply_threads();
    let files = ModelFiles::new(&args.out);
    let ds = Dataset::load(
        &args.dataset,
        &LoadOptions { drop_nonfinite: args.drop_nonfinite, ..LoadOptions::default() },
    )?;
    // Refused before the first write (a new run truncates the curve beside --out).
    emo_train::model::train::checked_training_data(&ds, &cfg)?;
    emo_train::output::create_parent(&files.model)?;
    let mut console = console(&files.metrics(), args.flags)?;
    console.message(&format!("dataset: {}", ds.summary()));
    for w in &ds.warnings {
        console.message(&format!("warning: {w}"));
    }
    write_atomic(&files.config(), cfg.to_toml().as_bytes())?;
    let out = train_model(&ds, &cfg, &files, args.flags.resume, &mut console)?;
    drop(console);
    let r = &out.report;
    println!("parameters: {}", r.parameter_count);
    println!("                 mean u on D   rollouts h=2   rollouts h=5   ratio h5/D");
    for (name, d) in [("warm-up (NLL)", &r.warm_up_diagnostics), ("EMO", &r.diagnostics)] {
        println!(
            "{name:15} {:13.4} {:14.4} {:14.4} {:12.2}",
            d.mean_u_data, d.mean_u_rollouts_h2, d.mean_u_rollouts_h5, d.ood_ratio_h5
        );
    }
    println!("sqrt(det Sigma)   on D        rollouts h=2   rollouts h=5   ratio h5/D");
    for (name, d) in [("warm-up (NLL)", &r.warm_up_diagnostics), ("EMO", &r.diagnostics)] {
        let sd = &d.sqrt_det;
        println!(
            "{name:15} {:13.3e} {:14.3e} {:14.3e} {:12.2}",
            sd.data, sd.rollouts_h2, sd.rollouts_h5, sd.ood_ratio_h5
        );
    }
    println!(
        "wrote {} (and {}, .config.toml, .report.json, .metrics.jsonl beside it)",
        files.model.display(),
        files.warm_up().display()
    );
    Ok(())
}
