//! Imports an OfflineRL-Kit dynamics ensemble as the members of a `pipeline --method mopo` run,
//! so that our policy stage can learn in the Kit's model (the differential of issue 10: which
//! stage makes the difference).
//!
//! ```text
//! runs/anchor/venv/bin/python scripts/differential/kit_dynamics_export.py \
//!     --model-dir KIT_RUN/model --out runs/diff/kit-dynamics
//! cargo run --release --example import_kit_ensemble -- --kit runs/diff/kit-dynamics \
//!     --dataset D.hdf5 --config docs/runs/kit-50.toml --seed 1 --out runs/diff/RUN
//! emo-train pipeline --dataset D.hdf5 --env HalfCheetah-v4 --method mopo \
//!     --config docs/runs/kit-50.toml --seed 1 --out runs/diff/RUN --resume
//! ```
//!
//! Each member is written exactly as a trained one would be (`save_member`, with the recipe of
//! the run's config), with its holdout MSE measured on the run's own split, so the resumed
//! pipeline keeps the members, picks the elites by its own rule, and trains only the policy.

use std::path::PathBuf;

use candle_core::{Device, Tensor, Var};
use clap::Parser;
use emo_train::model::ensemble::{recipe, save_member, MemberReport};
use emo_train::model::network::GaussianNet;
use emo_train::model::train::checked_training_data;
use emo_train::model::warm_up::holdout_metrics;
use emo_train::nn::{Activation, Dense, Mlp};
use emo_train::{ConfigChoice, Dataset, LoadOptions, Method, RunFolder};
use serde::Deserialize;

/// The arguments.
#[derive(Parser, Debug)]
struct Args {
    /// The folder `kit_dynamics_export.py` wrote (index.json, weights.f32).
    #[arg(long)]
    kit: PathBuf,
    /// The dataset the Kit trained on.
    #[arg(long)]
    dataset: PathBuf,
    #[command(flatten)]
    config: ConfigChoice,
    /// The pipeline run folder to write `ensemble/` into.
    #[arg(long)]
    out: PathBuf,
}

/// Where one array lies in `weights.f32`.
#[derive(Deserialize, Debug)]
struct Array {
    offset: usize,
    shape: Vec<usize>,
}

#[derive(Deserialize, Debug)]
struct Layer {
    w: Array,
    b: Array,
}

#[derive(Deserialize, Debug)]
struct Member {
    trunk: Vec<Layer>,
    mean_head: Layer,
    log_var_head: Layer,
}

#[derive(Deserialize, Debug)]
struct Index {
    elites: Vec<usize>,
    input_mean: Array,
    input_std: Array,
    log_var_max: Array,
    log_var_min: Array,
    member: Vec<Member>,
}

type Failure = Box<dyn std::error::Error>;

/// The values of `a`, checked against the blob's length.
fn values(blob: &[u8], a: &Array) -> Result<Vec<f32>, Failure> {
    let n: usize = a.shape.iter().product();
    let bytes = blob
        .get(a.offset..a.offset + 4 * n)
        .ok_or_else(|| format!("weights.f32: {n} values at byte {} run past its end", a.offset))?;
    Ok(bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

fn dense(blob: &[u8], l: &Layer, dev: &Device) -> Result<Dense, Failure> {
    let [fan_in, fan_out] = l.w.shape[..] else {
        return Err(format!("a weight of shape {:?}: expected [fan_in, fan_out]", l.w.shape).into());
    };
    if l.b.shape.iter().product::<usize>() != fan_out {
        return Err(format!("a bias of shape {:?} for {fan_out} outputs", l.b.shape).into());
    }
    Ok(Dense::from_values(&values(blob, &l.w)?, &values(blob, &l.b)?, fan_in, fan_out, dev)?)
}

fn main() -> Result<(), Failure> {
    let args = Args::parse();
    let index: Index = serde_json::from_slice(&std::fs::read(args.kit.join("index.json"))?)?;
    let blob = std::fs::read(args.kit.join("weights.f32"))?;
    let cfg = args.config.resolve_for(&args.dataset, Some(Method::Mopo.name()))?;
    let ds = Dataset::load(&args.dataset, &LoadOptions::default())?;
    let data = checked_training_data(&ds, &cfg)?;
    let (n_in, n_out) = (data.in_dim(), data.out_dim());
    let dev = Device::Cpu;
    let row = |a: &Array, n: usize, what: &str| -> Result<Tensor, Failure> {
        let v = values(&blob, a)?;
        if v.len() != n {
            return Err(format!("{what}: {} values, the dataset needs {n}", v.len()).into());
        }
        Ok(Tensor::from_vec(v, (1, n), &dev)?)
    };
    let (mean, std) =
        (row(&index.input_mean, n_in, "input mean")?, row(&index.input_std, n_in, "input std")?);
    let (max, min) = (
        row(&index.log_var_max, n_out, "max log-variance")?,
        row(&index.log_var_min, n_out, "min log-variance")?,
    );
    let dir = RunFolder::new(&args.out).ensemble();
    std::fs::create_dir_all(&dir)?;
    let kind = emo_train::model::export::rules(&cfg).penalty.kind;
    for (k, m) in index.member.iter().enumerate() {
        let layers =
            m.trunk.iter().map(|l| dense(&blob, l, &dev)).collect::<Result<Vec<_>, _>>()?;
        let net = GaussianNet {
            trunk: Mlp::from_layers(layers, Activation::Swish),
            mean_head: dense(&blob, &m.mean_head, &dev)?,
            log_var_head: dense(&blob, &m.log_var_head, &dev)?,
            log_var_min: Var::from_tensor(&min)?,
            log_var_max: Var::from_tensor(&max)?,
            input_mean: mean.clone(),
            input_std: std.clone(),
            learn_log_var_min: false,
            learn_log_var_max: false,
        };
        let mse = holdout_metrics(&net, &data, kind)?.mse;
        let report = MemberReport {
            index: k,
            holdout_mse: mse,
            epochs: 0,
            recipe: recipe(&ds, &cfg),
            sha256: None,
        };
        save_member(&dir, &net, &ds, &cfg, report)?;
        println!(
            "member {k}: holdout MSE {mse:.5} on this run's split{}",
            if index.elites.contains(&k) { " (a Kit elite)" } else { "" }
        );
    }
    println!("wrote {} members into {}", index.member.len(), dir.display());
    Ok(())
}
