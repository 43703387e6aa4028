//! One policy run: a [`Learner`] in a learned MDP for `policy.epochs` epochs, checkpointed,
//! then the agent file (model + policy), the learning curve (CSV, PNG) and a JSON report,
//! each written atomically beside `out`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use emo_core::format::{EmoFile, Rules};
use serde::Serialize;

use super::checkpoint;
use super::export::{with_policy, PolicyExportError};
use super::learner::{Learner, RoundStats};
use super::mdp::LearnedMdp;
use crate::config::{ConfigError, ModelConfig};
use crate::curve::{final_score, plot, write_csv, CurveError, EvalPoint};
use crate::dataset::{Dataset, DatasetError};
use crate::model::checkpoint::Checkpointer;
use crate::model::train::Observer;
use crate::model::TrainError;
use crate::model_command::beside;
use crate::output::{write_atomic, WriteError};
use crate::sac::online::OnlineError;

/// What policy learning can fail on.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// Bad config.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Bad dataset.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The model file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    /// The model file is not a valid `.emo` file.
    #[error("{path}: {source}")]
    Model { path: PathBuf, source: emo_core::Error },
    /// Shapes do not agree.
    #[error("{0}")]
    Shapes(String),
    /// The environment cannot be made.
    #[error(transparent)]
    Env(#[from] emo_env::EnvError),
    /// SAC, a rollout or an evaluation failed.
    #[error(transparent)]
    Online(#[from] OnlineError),
    /// A checkpoint or the model training failed.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// The agent could not be exported.
    #[error(transparent)]
    Export(#[from] PolicyExportError),
    /// The curve could not be written.
    #[error(transparent)]
    Curve(#[from] CurveError),
    /// An output could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

impl From<candle_core::Error> for PolicyError {
    fn from(e: candle_core::Error) -> Self {
        PolicyError::Online(OnlineError::Candle(e))
    }
}

/// What a policy run reports (saved as `NAME.policy.json`).
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct PolicyReport {
    /// The environment evaluated in.
    pub env: String,
    /// The method's name (`emo`, `nll`, ...).
    pub method: String,
    /// lambda of the MDP the policy learned in.
    pub lambda: f32,
    /// SAC updates.
    pub updates: usize,
    /// Epochs.
    pub epochs: usize,
    /// Rollout rounds.
    pub rounds: usize,
    /// The mean of the last `score_last` evaluations: normalised score where the task has one,
    /// else the return.
    pub score: Option<f64>,
    /// How many evaluations `score` averages.
    pub score_last: usize,
    /// Every evaluation.
    pub curve: Vec<EvalPoint>,
    /// The last rollout round's statistics.
    pub last_round: Option<RoundStats>,
    /// Weights and biases of the dynamics model(s).
    pub model_parameters: usize,
    /// Weights and biases of the actor.
    pub actor_parameters: usize,
    /// Wall-clock seconds of this process's part of the run.
    pub wall_seconds: f64,
}

/// The agent file and the report.
#[derive(Debug)]
pub struct PolicyOutcome {
    /// The `.emo` file with the policy.
    pub agent: Vec<u8>,
    /// The report.
    pub report: PolicyReport,
}

/// Checks that the dataset, the model and the environment have one shape.
pub fn check_shapes(ds: &Dataset, mdp: &dyn LearnedMdp, env: &dyn emo_env::Env) -> Result<(), PolicyError> {
    let shapes = [(ds.obs_dim, ds.act_dim), (mdp.obs_dim(), mdp.act_dim()), (env.obs_dim(), env.act_dim())];
    if shapes.iter().any(|s| *s != shapes[0]) {
        return Err(PolicyError::Shapes(format!(
            "shapes differ: dataset {} obs {} act {}, model obs {} act {}, {} obs {} act {}",
            ds.path.display(),
            ds.obs_dim,
            ds.act_dim,
            mdp.obs_dim(),
            mdp.act_dim(),
            env.name(),
            env.obs_dim(),
            env.act_dim()
        )));
    }
    Ok(())
}

/// A fresh learner for `ds` and `env`'s action box.
pub fn new_learner(ds: &Dataset, env: &dyn emo_env::Env, cfg: &ModelConfig) -> candle_core::Result<Learner> {
    let (low, high) = env.action_bounds();
    let (low, high): (Vec<f32>, Vec<f32>) = (low.iter().map(|&v| v as f32).collect(), high.iter().map(|&v| v as f32).collect());
    Learner::new(ds, &low, &high, &cfg.sac, &cfg.policy, cfg.seed)
}

/// Learns a policy in `mdp` (whose rules are `rules`; `model` is the file whose dynamics the
/// agent file carries) and writes the agent to `out` with its curve and report beside it.
#[allow(clippy::too_many_arguments)]
pub fn learn(
    mdp: &dyn LearnedMdp,
    model: &EmoFile<'_>,
    rules: Rules,
    ds: &Dataset,
    env_name: &str,
    cfg: &ModelConfig,
    method: &str,
    out: &Path,
    resume: bool,
    observer: &mut dyn Observer,
) -> Result<PolicyOutcome, PolicyError> {
    let started = Instant::now();
    let mut env = emo_env::make(env_name)?;
    check_shapes(ds, mdp, env.as_ref())?;
    let mut learner = new_learner(ds, env.as_ref(), cfg)?;
    let identity = format!("policy {method} {env_name}\n{}", cfg.to_toml());
    let mut ckpt = Checkpointer::new(out, &identity, &ds.sha256);
    if resume && checkpoint::restore(&mut ckpt, &mut learner)?.is_some() {
        observer.message(&format!("resumed policy learning after epoch {}", learner.state.epoch));
    }
    let p = &cfg.policy;
    observer.message(&format!(
        "SAC in the pessimistic MDP ({method}, lambda {}): {} epochs x {} updates, rollouts b = {} h = {} every {} updates",
        rules.penalty.lambda, p.epochs, p.steps_per_epoch, p.rollout_starts, p.horizon, p.rollout_every
    ));
    observer.phase("policy (SAC updates)", (p.epochs * p.steps_per_epoch) as u64);
    observer.advance((learner.state.epoch * p.steps_per_epoch) as u64);
    let every = p.checkpoint_every;
    learner.run_epochs(p.epochs, mdp, env.as_mut(), observer, &mut |l| {
        if l.state.epoch % every == 0 && l.state.epoch < cfg.policy.epochs {
            checkpoint::save(&mut ckpt, l, &[]).map_err(|e| OnlineError::Hook(e.to_string()))?;
        }
        Ok(())
    })?;
    finish(&learner, mdp, model, rules, env_name, cfg, method, out, started, &mut ckpt)
}

/// Writes the agent, curve and report of a finished learner and removes its checkpoint.
#[allow(clippy::too_many_arguments)]
pub fn finish(
    learner: &Learner,
    mdp: &dyn LearnedMdp,
    model: &EmoFile<'_>,
    rules: Rules,
    env_name: &str,
    cfg: &ModelConfig,
    method: &str,
    out: &Path,
    started: Instant,
    ckpt: &mut Checkpointer,
) -> Result<PolicyOutcome, PolicyError> {
    let agent = with_policy(model, rules, Some(&learner.sac.actor), &cfg.to_toml())?;
    let curve = learner.state.curve.clone();
    let score_name = if curve.iter().any(|p| p.score.is_some()) { "D4RL normalised score" } else { "return" };
    write_csv(&curve, &beside(out, ".curve.csv"))?;
    plot(&[(method.to_string(), curve.clone())], score_name, &beside(out, ".curve.png"))?;
    let actor_parameters = learner.sac.actor.vars().iter().map(|v| v.elem_count()).sum::<usize>() - {
        let (i, o) = learner.sac.actor.log_std_head.dims();
        i * o + o
    };
    let report = PolicyReport {
        env: env_name.into(),
        method: method.into(),
        lambda: rules.penalty.lambda,
        updates: learner.sac.updates,
        epochs: learner.state.epoch,
        rounds: learner.state.rounds,
        score: final_score(&curve, cfg.policy.score_last),
        score_last: cfg.policy.score_last,
        curve,
        last_round: learner.state.last_round,
        model_parameters: mdp.parameter_count(),
        actor_parameters,
        wall_seconds: started.elapsed().as_secs_f64(),
    };
    write_atomic(out, &agent)?;
    write_atomic(&beside(out, ".policy.json"), serde_json::to_string_pretty(&report).unwrap_or_default().as_bytes())?;
    ckpt.remove();
    Ok(PolicyOutcome { agent, report })
}
