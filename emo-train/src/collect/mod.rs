//! `emo-train collect`: D4RL-style datasets made the D4RL way, in the project's own MuJoCo.
//!
//! - `random`: uniform actions in the action box;
//! - `medium`: online SAC stopped at the first evaluation whose return reaches
//!   `medium_fraction` (default 1/3) of the task's expert reference return, then `size` rows of
//!   that policy's stochastic actions;
//! - `medium-replay`: that run's replay buffer up to the stop, with simulator states (where it
//!   holds more than `size` rows, the last whole episodes within `size`, as a replay buffer of
//!   that capacity would);
//! - `expert`: online SAC for the whole step budget, then `size` rows of its stochastic actions;
//! - `medium-expert`: `size / 2` medium rows then `size / 2` expert rows, from one SAC run.
//!
//! Episodes reset with seeds `seed + k`. Rows keep `infos/qpos` and `infos/qvel` (the state
//! before the step) so `calibrate` can replay them; the last row is closed as a timeout where
//! the data cuts an episode. Training checkpoints at episode ends (every `checkpoint_every`
//! episodes), and `--resume` continues after a kill, in SAC and in the data generation that
//! follows (which is redone from the last checkpoint: it takes seconds).

pub mod writer;

use std::collections::HashMap;
use std::path::PathBuf;

use candle_core::{DType, Device, Tensor};
use emo_core::rng::uniform_open0;
use emo_core::SplitMix64;
use emo_env::{Env, EnvError};
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, ModelConfig, OnlineConfig};
use crate::model::checkpoint::Checkpointer;
use crate::model::train::Observer;
use crate::model::TrainError;
use crate::sac::online::{
    to_f32, train_online, Control, Event, OnlineError, OnlineRun, OnlineState,
};
use crate::sac::{ReplayBuffer, Sac};
use crate::score::{reference_returns, task_of};
use writer::{write_d4rl, D4rlRows, Row, WriteD4rlError};

/// The kinds of D4RL dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// Uniform random actions.
    Random,
    /// An early-stopped SAC policy.
    Medium,
    /// The replay buffer of the medium run.
    MediumReplay,
    /// A fully trained SAC policy.
    Expert,
    /// Medium then expert rows.
    MediumExpert,
}

impl Kind {
    fn needs_medium(self) -> bool {
        matches!(self, Kind::Medium | Kind::MediumReplay | Kind::MediumExpert)
    }
}

/// What to collect: the `emo-train collect` flags that say which dataset (the command adds the
/// SAC config file and the run flags).
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct CollectSpec {
    /// HalfCheetah-v4, Hopper-v4, Walker2d-v4, Pendulum-v1.
    #[arg(long)]
    pub env: String,
    /// random, medium, medium-replay, expert, medium-expert.
    #[arg(long, value_enum)]
    pub kind: Kind,
    /// Rows to write (medium-replay: at most this many, the buffer's last whole episodes).
    #[arg(long)]
    pub size: usize,
    /// The HDF5 file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the SAC run and of the episodes' resets.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// SAC's budget of environment steps (expert data wants 1M+).
    #[arg(long, default_value_t = 300_000)]
    pub train_steps: usize,
    /// Medium = the first evaluation reaching this share of the expert reference return.
    #[arg(long, default_value_t = 1.0 / 3.0)]
    pub medium_fraction: f64,
    /// Medium = the first evaluation reaching this return (instead of the share; for tasks
    /// without D4RL reference returns, e.g. Pendulum-v1).
    #[arg(long, allow_negative_numbers = true)]
    pub medium_return: Option<f64>,
}

impl CollectSpec {
    /// Checks the spec before anything is written: the size and share, the environment, and
    /// that the output's file name does not name another task ([`check_name`]). A refused
    /// collection leaves no file and no folder behind (and an earlier run's curve beside the
    /// same output is not truncated).
    pub fn validate(&self) -> Result<(), CollectError> {
        let env = emo_env::make(&self.env)?;
        check_extension(&self.out)?;
        check_name(&self.out, env.as_ref())?;
        if self.size == 0 {
            return Err(CollectError::Invalid("--size must be at least 1".into()));
        }
        if !(self.medium_fraction > 0.0 && self.medium_fraction < 1.0) {
            return Err(CollectError::Invalid(format!(
                "--medium-fraction {} must be in (0, 1)",
                self.medium_fraction
            )));
        }
        match self.medium_return {
            Some(r) if !r.is_finite() => {
                // NaN is never reached and inf never either: the whole budget would run and
                // its last policy be written as the medium one.
                return Err(CollectError::Invalid(format!(
                    "--medium-return {r} must be a finite return"
                )));
            }
            Some(_) if !self.kind.needs_medium() => {
                return Err(CollectError::Invalid(format!(
                    "--medium-return is for the kinds with a medium policy (medium, \
                     medium-replay, medium-expert), not {}",
                    clap::ValueEnum::to_possible_value(&self.kind)
                        .map_or_else(|| format!("{:?}", self.kind), |v| v.get_name().to_string())
                )));
            }
            _ => {}
        }
        // Below one evaluation the behaviour SAC is never evaluated (the medium kinds choose
        // their policy by its evaluations) and has hardly begun to update: every kind but
        // random would be written from an untrained policy. The schedule is the environment's
        // (by its own name: `--env pendulum` is Pendulum-v1's), as the run will use it.
        let online = OnlineConfig::for_env(env.name(), self.train_steps);
        if self.kind != Kind::Random && self.train_steps < online.eval_every {
            return Err(CollectError::Invalid(format!(
                "--train-steps {} is under one evaluation of the behaviour SAC ({} steps on {}): \
                 its rows would come from an untrained policy",
                self.train_steps,
                online.eval_every,
                env.name()
            )));
        }
        Ok(())
    }
}

/// What a finished collection wrote.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collected {
    /// Rows.
    pub rows: usize,
    /// Episodes ended in the data (terminal or timeout rows).
    pub episodes: usize,
    /// Mean reward of a row.
    pub mean_reward: f64,
}

/// What `collect` can fail on.
#[derive(Debug, thiserror::Error)]
pub enum CollectError {
    /// Bad config.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// Training failed.
    #[error(transparent)]
    Online(#[from] OnlineError),
    /// A checkpoint failed.
    #[error(transparent)]
    Checkpoint(#[from] TrainError),
    /// The file could not be written.
    #[error(transparent)]
    Write(#[from] WriteD4rlError),
    /// An argument is out of range.
    #[error("{0}")]
    Invalid(String),
}

impl From<candle_core::Error> for CollectError {
    fn from(e: candle_core::Error) -> Self {
        CollectError::Online(OnlineError::Candle(e))
    }
}

/// A behaviour policy: an observation and the run's stream in, an action out.
pub type BehaviourPolicy<'p> =
    dyn FnMut(&[f32], &mut SplitMix64) -> Result<Vec<f32>, CollectError> + 'p;

/// `size` rows of `policy` in `env`, episodes reset with `seed + k`.
pub fn generate(
    env: &mut dyn Env,
    size: usize,
    seed: u64,
    policy: &mut BehaviourPolicy<'_>,
    rng: &mut SplitMix64,
    observer: &mut dyn Observer,
) -> Result<D4rlRows, CollectError> {
    let (nq, nv) = env.state_dims();
    let mut rows = D4rlRows::new(env.obs_dim(), env.act_dim(), nq, nv);
    let mut episode = 0u64;
    observer.phase("generating rows", size as u64);
    while rows.len() < size {
        let mut obs = to_f32(&env.reset(Some(seed.wrapping_add(episode)))?);
        episode += 1;
        loop {
            let action = policy(&obs, rng)?;
            let (qpos, qvel) = env.state();
            let step = env.step(&action.iter().map(|&a| f64::from(a)).collect::<Vec<_>>())?;
            let next = to_f32(&step.obs);
            rows.push(Row {
                obs: &obs,
                act: &action,
                reward: step.reward as f32,
                next_obs: &next,
                terminal: step.terminated,
                timeout: step.truncated,
                qpos: &qpos,
                qvel: &qvel,
            });
            observer.advance(1);
            if step.done() || rows.len() == size {
                break;
            }
            obs = next;
        }
    }
    rows.close_last_episode();
    Ok(rows)
}

/// Uniform actions in the box.
fn random_policy(
    low: Vec<f32>,
    high: Vec<f32>,
) -> impl FnMut(&[f32], &mut SplitMix64) -> Result<Vec<f32>, CollectError> {
    move |_, rng| Ok(low.iter().zip(&high).map(|(l, h)| l + (h - l) * uniform_open0(rng)).collect())
}

/// Where a SAC collection run is, saved at episode ends.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Progress {
    online: OnlineState,
    sac_steps: [usize; 3],
    sac_updates: usize,
    buffer_head: usize,
    /// The medium policy's rows, once made.
    medium_done: bool,
    /// The return the medium policy reached.
    medium_return: Option<f64>,
}

fn rows_to_tensors(
    rows: &D4rlRows,
    prefix: &str,
    dev: &Device,
    out: &mut HashMap<String, Tensor>,
) -> candle_core::Result<()> {
    let b = |v: &[bool]| v.iter().map(|&x| u8::from(x)).collect::<Vec<u8>>();
    out.insert(
        format!("{prefix}.observations"),
        Tensor::from_slice(&rows.observations, rows.observations.len(), dev)?,
    );
    out.insert(
        format!("{prefix}.actions"),
        Tensor::from_slice(&rows.actions, rows.actions.len(), dev)?,
    );
    out.insert(
        format!("{prefix}.rewards"),
        Tensor::from_slice(&rows.rewards, rows.rewards.len(), dev)?,
    );
    out.insert(
        format!("{prefix}.next_observations"),
        Tensor::from_slice(&rows.next_observations, rows.next_observations.len(), dev)?,
    );
    out.insert(
        format!("{prefix}.terminals"),
        Tensor::from_vec(b(&rows.terminals), rows.terminals.len(), dev)?,
    );
    out.insert(
        format!("{prefix}.timeouts"),
        Tensor::from_vec(b(&rows.timeouts), rows.timeouts.len(), dev)?,
    );
    out.insert(format!("{prefix}.qpos"), Tensor::from_slice(&rows.qpos, rows.qpos.len(), dev)?);
    out.insert(format!("{prefix}.qvel"), Tensor::from_slice(&rows.qvel, rows.qvel.len(), dev)?);
    Ok(())
}

fn rows_from_tensors(
    t: &HashMap<String, Tensor>,
    prefix: &str,
    like: &D4rlRows,
) -> candle_core::Result<D4rlRows> {
    let get = |k: &str| {
        t.get(&format!("{prefix}.{k}"))
            .cloned()
            .ok_or_else(|| candle_core::Error::Msg(format!("checkpoint lacks {prefix}.{k}")))
    };
    let f32s = |k: &str| get(k)?.to_vec1::<f32>();
    let f64s = |k: &str| get(k)?.to_dtype(DType::F64)?.to_vec1::<f64>();
    let bools = |k: &str| {
        Ok::<_, candle_core::Error>(get(k)?.to_vec1::<u8>()?.into_iter().map(|x| x != 0).collect())
    };
    Ok(D4rlRows {
        observations: f32s("observations")?,
        actions: f32s("actions")?,
        rewards: f32s("rewards")?,
        next_observations: f32s("next_observations")?,
        terminals: bools("terminals")?,
        timeouts: bools("timeouts")?,
        qpos: f64s("qpos")?,
        qvel: f64s("qvel")?,
        ..D4rlRows::new(like.obs_dim, like.act_dim, like.nq, like.nv)
    })
}

/// Episodes between checkpoints.
const CHECKPOINT_EVERY: usize = 10;

/// Collects the dataset `spec` names and writes it to `spec.out`; SAC (for every kind but
/// random) learns with `cfg.sac`, and continues from its checkpoint with `resume`.
pub fn collect(
    spec: &CollectSpec,
    cfg: &ModelConfig,
    resume: bool,
    observer: &mut dyn Observer,
) -> Result<Collected, CollectError> {
    spec.validate()?;
    let mut env = emo_env::make(&spec.env)?;
    let mut data_env = emo_env::make(&spec.env)?;
    let (low, high) = env.action_bounds();
    let (low, high): (Vec<f32>, Vec<f32>) =
        (low.iter().map(|&v| v as f32).collect(), high.iter().map(|&v| v as f32).collect());
    let data_seed = spec.seed.wrapping_add(1 << 40);
    let mut rng = SplitMix64::new(spec.seed ^ 0x00c0_11ec7);

    // The behaviour SAC's checkpoint stays until the file is written: a failed write (a full
    // disk, a refused size) is resumed without training the SAC again.
    let (rows, mut checkpoint) = if spec.kind == Kind::Random {
        let rows = generate(
            data_env.as_mut(),
            spec.size,
            data_seed,
            &mut random_policy(low, high),
            &mut rng,
            observer,
        )?;
        (rows, None)
    } else {
        let behaviour = Behaviour { spec, cfg, resume, low, high, data_seed };
        let (rows, checkpoint) =
            collect_with_sac(&behaviour, env.as_mut(), data_env.as_mut(), observer)?;
        (rows, Some(checkpoint))
    };
    write_d4rl(&rows, &spec.out)?;
    if let Some(c) = checkpoint.as_mut() {
        c.remove();
    }
    let episodes = rows.terminals.iter().zip(&rows.timeouts).filter(|(t, o)| **t || **o).count();
    let mean_reward =
        rows.rewards.iter().map(|&r| f64::from(r)).sum::<f64>() / rows.len().max(1) as f64;
    Ok(Collected { rows: rows.len(), episodes, mean_reward })
}

/// Refuses an output that does not end in `.hdf5` or `.h5`: the run's side files are named by
/// the output's whole file name ([`crate::files::CollectFiles`]), and without an extension
/// `d/x`'s would be `d/x.metrics.jsonl` and `d/x.checkpoint.json`, a `model --out d/x.emo`'s.
fn check_extension(out: &std::path::Path) -> Result<(), CollectError> {
    let ext = out.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("hdf5" | "h5") => Ok(()),
        _ => Err(CollectError::Invalid(format!(
            "{}: --out must name an HDF5 file, ending in .hdf5 or .h5 (its log and checkpoint are named after it, and without the extension they would be a model's `{}.emo`'s)",
            out.display(),
            out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
        ))),
    }
}

/// Refuses an output whose file name names another task than `env`'s: the presets are chosen
/// by a dataset's file name, so HalfCheetah rows written as `walker2d-medium.hdf5` would later
/// be trained as walker2d (a pipeline would refuse the pair, but the file would stay misnamed).
fn check_name(out: &std::path::Path, env: &dyn Env) -> Result<(), CollectError> {
    crate::score::check_file_name(out, env).map_err(|e| {
        CollectError::Invalid(format!(
            "{}: the file name is {}'s (presets are chosen by a dataset's file name), but {} is {}",
            out.display(),
            e.made_for.name(),
            e.env,
            e.env_is()
        ))
    })
}

/// A SAC-made collection: what it is, how SAC learns, the action box, the data's seed.
struct Behaviour<'a> {
    spec: &'a CollectSpec,
    cfg: &'a ModelConfig,
    resume: bool,
    low: Vec<f32>,
    high: Vec<f32>,
    data_seed: u64,
}

/// The rows of a SAC-made collection, and the SAC run's checkpoint, for the caller to remove
/// once the rows are written.
fn collect_with_sac(
    b: &Behaviour<'_>,
    env: &mut dyn Env,
    data_env: &mut dyn Env,
    console: &mut dyn Observer,
) -> Result<(D4rlRows, Checkpointer), CollectError> {
    let Behaviour { spec: args, cfg, resume, ref low, ref high, data_seed } = *b;
    let dev = Device::Cpu;
    let task = task_of(env.name(), env.obs_dim(), env.act_dim());
    let threshold = match (args.medium_return, task, args.kind.needs_medium()) {
        (_, _, false) => None,
        (Some(r), _, true) => Some(r),
        (None, Some(t), true) => Some(args.medium_fraction * reference_returns(t).1),
        (None, None, true) => {
            return Err(CollectError::Invalid(format!(
                "{}: no D4RL expert return to take a share of; give --medium-return",
                env.name()
            )))
        }
    };
    let online_cfg = OnlineConfig::for_env(env.name(), args.train_steps);
    let mut eval_env = emo_env::make(&args.env)?;
    let mut sac = Sac::new(env.obs_dim(), low, high, &cfg.sac, &mut SplitMix64::new(args.seed))?;
    let (nq, nv) = env.state_dims();
    let empty = D4rlRows::new(env.obs_dim(), env.act_dim(), nq, nv);
    let mut buffer = ReplayBuffer::new(env.obs_dim(), env.act_dim(), online_cfg.buffer_size);
    let mut replay_rows = (args.kind == Kind::MediumReplay).then(|| empty.clone());
    let mut medium_rows: Option<D4rlRows> = None;
    let mut progress = Progress {
        online: OnlineState { rng: args.seed, ..OnlineState::default() },
        sac_steps: [0; 3],
        sac_updates: 0,
        buffer_head: 0,
        medium_done: false,
        medium_return: None,
    };
    let identity = format!(
        "collect {} {:?} size {} seed {} steps {} fraction {} return {:?}\n{}",
        args.env,
        args.kind,
        args.size,
        args.seed,
        args.train_steps,
        args.medium_fraction,
        args.medium_return,
        toml::to_string(&cfg.sac).unwrap_or_default()
    );
    let mut checkpoint = Checkpointer::named_by_file(&args.out, &identity, "");
    checkpoint.track_metrics(console.metrics_file(), resume);
    if resume {
        if let Some((saved, tensors)) = checkpoint.load_tensors::<Progress>(&dev)? {
            sac.restore(&tensors, saved.sac_steps, saved.sac_updates)?;
            buffer
                .restore_tensors("buffer", &tensors, saved.buffer_head)
                .map_err(|e| TrainError::Checkpoint(e.to_string()))?;
            if replay_rows.is_some() {
                replay_rows = Some(rows_from_tensors(&tensors, "replay", &empty)?);
            }
            if saved.medium_done && args.kind == Kind::MediumExpert {
                medium_rows = Some(rows_from_tensors(&tensors, "medium", &empty)?);
            }
            console.message(&format!(
                "resumed at step {} (episode {})",
                saved.online.step, saved.online.episode
            ));
            progress = saved;
        }
    }
    let medium_size = if args.kind == Kind::MediumExpert { args.size / 2 } else { args.size };
    let mut episodes_since = 0usize;
    let mut state = progress.online.clone();
    let mut stop_reason: Option<String> = None;
    let train =
        state.step < online_cfg.steps && !(progress.medium_done && args.kind != Kind::MediumExpert);
    {
        let mut hook = |s: &OnlineState,
                        sac: &Sac,
                        buf: &ReplayBuffer,
                        recorded: Option<&D4rlRows>,
                        event: Event|
         -> Result<Control, OnlineError> {
            match event {
                Event::Evaluated => {
                    let reached = match (threshold, s.curve.last()) {
                        (Some(t), Some(p)) if !progress.medium_done => p.return_mean >= t,
                        _ => false,
                    };
                    if reached {
                        let ret = s.curve.last().map(|p| p.return_mean);
                        progress.medium_done = true;
                        progress.medium_return = ret;
                        stop_reason = Some(format!(
                            "medium policy at step {}: return {:.1}",
                            s.step,
                            ret.unwrap_or_default()
                        ));
                        if args.kind == Kind::MediumExpert {
                            let mut policy =
                                |o: &[f32], r: &mut SplitMix64| Ok(sac.actor.act(o, 1, true, r)?);
                            let mut rng = SplitMix64::new(data_seed);
                            medium_rows = Some(
                                generate(
                                    data_env,
                                    medium_size,
                                    data_seed,
                                    &mut policy,
                                    &mut rng,
                                    &mut crate::model::train::Quiet,
                                )
                                .map_err(|e| OnlineError::Hook(e.to_string()))?,
                            );
                            return Ok(Control::Continue);
                        }
                        return Ok(Control::Stop);
                    }
                    Ok(Control::Continue)
                }
                Event::EpisodeEnd => {
                    episodes_since += 1;
                    if episodes_since >= CHECKPOINT_EVERY {
                        episodes_since = 0;
                        let mut tensors = HashMap::new();
                        let mut save = || -> Result<(), TrainError> {
                            for (k, t) in sac.named_tensors() {
                                tensors.insert(k, t);
                            }
                            let head = buf.to_tensors("buffer", &mut tensors, &dev)?;
                            if let Some(r) = recorded {
                                rows_to_tensors(r, "replay", &dev, &mut tensors)?;
                            }
                            if let Some(r) = &medium_rows {
                                rows_to_tensors(r, "medium", &dev, &mut tensors)?;
                            }
                            let p = Progress {
                                online: s.clone(),
                                sac_steps: sac.optimiser_steps(),
                                sac_updates: sac.updates,
                                buffer_head: head,
                                ..progress.clone()
                            };
                            checkpoint.save_tensors(&tensors, &p)
                        };
                        save().map_err(|e| OnlineError::Hook(e.to_string()))?;
                    }
                    Ok(Control::Continue)
                }
            }
        };
        if train {
            let run = OnlineRun {
                env,
                eval_env: eval_env.as_mut(),
                sac: &mut sac,
                buffer: &mut buffer,
                cfg: &online_cfg,
                seed: args.seed,
                state: &mut state,
                record: replay_rows.as_mut(),
            };
            train_online(run, console, &mut hook)?;
        }
    }
    if let Some(reason) = &stop_reason {
        console.message(reason);
    }
    if threshold.is_some() && !progress.medium_done {
        console.message(&format!(
            "warning: SAC did not reach {:.0} (medium) in {} steps; the final policy (last evaluation {:.1}) stands in for it",
            threshold.unwrap_or_default(),
            args.train_steps,
            state.curve.last().map(|p| p.return_mean).unwrap_or(f64::NAN)
        ));
    }
    crate::curve::write_csv(&state.curve, &crate::files::CollectFiles::new(&args.out).sac_curve())
        .map_err(|e| CollectError::Invalid(e.to_string()))?;
    let mut policy = |o: &[f32], r: &mut SplitMix64| Ok(sac.actor.act(o, 1, true, r)?);
    let rows = match args.kind {
        Kind::Random => {
            return Err(CollectError::Invalid("random data is made without SAC".into()))
        }
        Kind::MediumReplay => replay_rows.unwrap_or(empty).last_episodes(args.size),
        Kind::Medium => generate(
            data_env,
            args.size,
            data_seed,
            &mut policy,
            &mut SplitMix64::new(data_seed),
            console,
        )?,
        Kind::Expert => generate(
            data_env,
            args.size,
            data_seed,
            &mut policy,
            &mut SplitMix64::new(data_seed),
            console,
        )?,
        Kind::MediumExpert => {
            let mut rows = match medium_rows {
                Some(m) => m,
                None => generate(
                    data_env,
                    medium_size,
                    data_seed,
                    &mut policy,
                    &mut SplitMix64::new(data_seed),
                    console,
                )?,
            };
            let expert_seed = data_seed.wrapping_add(1 << 20);
            rows.extend(&generate(
                data_env,
                args.size - medium_size,
                expert_seed,
                &mut policy,
                &mut SplitMix64::new(expert_seed),
                console,
            )?);
            rows
        }
    };
    Ok((rows, checkpoint))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: Kind, size: usize, train_steps: usize) -> CollectSpec {
        CollectSpec {
            env: "Pendulum-v1".into(),
            kind,
            size,
            out: std::env::temp_dir().join("pendulum-collect-spec.hdf5"),
            seed: 0,
            train_steps,
            medium_fraction: 1.0 / 3.0,
            medium_return: None,
        }
    }

    #[test]
    fn a_behaviour_sac_too_short_to_be_evaluated_is_refused_before_anything_runs() {
        // Pendulum's SAC is evaluated every 1,000 steps.
        for kind in [Kind::Medium, Kind::MediumReplay, Kind::Expert, Kind::MediumExpert] {
            for steps in [0, 999] {
                let e = spec(kind, 100, steps).validate().unwrap_err().to_string();
                assert!(e.contains(&format!("--train-steps {steps}")) && e.contains("1000"), "{e}");
            }
            spec(kind, 100, 1000).validate().unwrap();
        }
        // Random rows train nothing: the flag is not read.
        spec(Kind::Random, 100, 0).validate().unwrap();
        let e = spec(Kind::Random, 0, 0).validate().unwrap_err().to_string();
        assert!(e.contains("--size"), "{e}");
    }

    #[test]
    fn the_schedule_checked_is_the_environments_by_its_own_name() {
        // `make` takes "pendulum" for Pendulum-v1, whose SAC is evaluated every 1,000 steps
        // (MuJoCo's every 10,000): the check used the flag's text and refused it.
        let spec = CollectSpec { env: "pendulum".into(), ..spec(Kind::Medium, 100, 1000) };
        spec.validate().unwrap();
    }

    #[test]
    fn a_medium_return_that_cannot_be_reached_or_is_not_read_is_refused() {
        for r in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let spec = CollectSpec { medium_return: Some(r), ..spec(Kind::Medium, 100, 1000) };
            let e = spec.validate().unwrap_err().to_string();
            assert!(e.contains("--medium-return") && e.contains("finite"), "{e}");
        }
        for kind in [Kind::Random, Kind::Expert] {
            let spec = CollectSpec { medium_return: Some(-300.0), ..spec(kind, 100, 1000) };
            let e = spec.validate().unwrap_err().to_string();
            assert!(e.contains("not random") || e.contains("not expert"), "{e}");
        }
        let spec =
            CollectSpec { medium_return: Some(-300.0), ..spec(Kind::MediumReplay, 100, 1000) };
        spec.validate().unwrap();
    }

    #[test]
    fn seeds_at_the_end_of_u64_wrap_instead_of_overflowing() {
        // Episode k of a collection resets with seed + k; at u64::MAX that overflowed (a panic
        // in a debug build) on the second episode. Pendulum's episodes are 200 steps.
        let rows = generate(
            emo_env::make("Pendulum-v1").unwrap().as_mut(),
            201,
            u64::MAX,
            &mut |_, _| Ok(vec![0.0]),
            &mut SplitMix64::new(0),
            &mut crate::model::train::Quiet,
        )
        .unwrap();
        assert_eq!(rows.len(), 201);
    }
}
