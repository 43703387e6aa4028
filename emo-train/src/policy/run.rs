//! One policy run: a [`Learner`] in a learned MDP for `policy.epochs` epochs, checkpointed,
//! then the agent file (model + policy), the learning curve (CSV, PNG) and a JSON report,
//! each written atomically ([`AgentFiles`]). `emo-train policy` and the pipeline's policy stage
//! are [`learn_policy`].

use std::path::PathBuf;
use std::time::Instant;

use emo_core::format::{EmoFile, Rules};
use serde::Serialize;

use super::checkpoint;
use super::export::{with_policy, PolicyExportError};
use super::learner::{Learner, RoundStats, Throughput};
use super::mdp::LearnedMdp;
use super::on_data::{on_data, OnData};
use crate::config::{ConfigError, ModelConfig};
use crate::curve::{final_score, plot_curves, write_csv, CurveError, EvalPoint};
use crate::dataset::{Dataset, DatasetError};
use crate::files::{AgentFiles, EmoFileError};
use crate::model::checkpoint::Checkpointer;
use crate::model::train::Observer;
use crate::model::TrainError;
use crate::output::{write_atomic, write_json, WriteError};
use crate::pipeline::Method;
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
    /// The model file cannot be read, or is not a valid `.emo` file.
    #[error(transparent)]
    File(#[from] EmoFileError),
    /// A model file made by a stage of this run is not valid.
    #[error("{path}: {source}")]
    Model { path: PathBuf, source: emo_core::Error },
    /// Shapes do not agree.
    #[error("{0}")]
    Shapes(String),
    /// The model's rules are another task's than the environment's.
    #[error("the model's rules were {0}")]
    WrongTask(crate::score::WrongTask),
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
    /// The method whose MDP the policy learned in; none for `emo-train policy`, which learns in
    /// whatever MDP its model file carries.
    pub method: Option<Method>,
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
    /// The best `score_last` consecutive evaluations (absent in reports written before it was
    /// measured, or where the curve is shorter): `score` against it says what the end of the run
    /// kept of its best.
    #[serde(default)]
    pub best_window: Option<crate::curve::Window>,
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
    /// Where this process's time went: SAC updates, rollout rounds, evaluations (reports
    /// written before it existed read as zeros).
    #[serde(default)]
    pub throughput: Throughput,
    /// The MDP on D's own steps before learning ([`OnData`]; absent in reports written before
    /// it was measured).
    #[serde(default)]
    pub on_data: Option<OnData>,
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
pub fn check_shapes(
    ds: &Dataset,
    mdp: &dyn LearnedMdp,
    env: &dyn emo_env::Env,
) -> Result<(), PolicyError> {
    let shapes =
        [(ds.obs_dim, ds.act_dim), (mdp.obs_dim(), mdp.act_dim()), (env.obs_dim(), env.act_dim())];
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
pub fn new_learner(
    ds: &Dataset,
    env: &dyn emo_env::Env,
    cfg: &ModelConfig,
) -> candle_core::Result<Learner> {
    let (low, high) = env.action_bounds();
    let (low, high): (Vec<f32>, Vec<f32>) =
        (low.iter().map(|&v| v as f32).collect(), high.iter().map(|&v| v as f32).collect());
    let mut learner = Learner::new(ds, &low, &high, &cfg.sac, &cfg.policy, cfg.seed)?;
    // Two threads or more: the twin critics fit side by side (the same agent, bit for bit).
    learner.sac.parallel_critics = cfg.threads >= 2;
    learner.rollout_threads = cfg.threads.min(2);
    Ok(learner)
}

/// One policy run: everything it learns in and writes to.
#[derive(Clone, Copy)]
pub struct PolicyRun<'a> {
    /// The pessimistic MDP the policy learns in.
    pub mdp: &'a dyn LearnedMdp,
    /// The file whose dynamics the agent file carries.
    pub model: &'a EmoFile<'a>,
    /// The MDP's rules (lambda, reward, termination), written into the agent file.
    pub rules: Rules,
    /// The dataset: rollout start states and the real-data share of each batch.
    pub dataset: &'a Dataset,
    /// The environment the policy is evaluated in.
    pub env: &'a str,
    /// SAC, algorithm 5, the seed.
    pub config: &'a ModelConfig,
    /// The method whose MDP this is (none for `emo-train policy`).
    pub method: Option<Method>,
    /// The SHA-256 of the model file(s) the MDP was made from: a checkpoint of another model
    /// is not resumed.
    pub model_sha256: &'a str,
    /// Where the agent and its curve and report go.
    pub files: &'a AgentFiles,
    /// Continue from the checkpoint a killed run of the same method, config and dataset left.
    pub resume: bool,
}

impl std::fmt::Debug for PolicyRun<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PolicyRun")
            .field("method", &Method::label(self.method))
            .field("lambda", &self.rules.penalty.lambda)
            .field("dataset", &self.dataset.path)
            .field("model_sha256", &self.model_sha256)
            .field("env", &self.env)
            .field("files", &self.files)
            .field("resume", &self.resume)
            .finish_non_exhaustive()
    }
}

impl PolicyRun<'_> {
    /// What the run's checkpoint must match ([`checkpoint_identity`]).
    pub fn identity(&self) -> String {
        checkpoint_identity(self.method, self.env, self.config, self.model_sha256, self.rules)
    }
}

/// What a policy checkpoint must match to be resumed: the method, the environment, the model
/// the MDP is made of, the MDP's rules (lambda: `--lambda` changes the MDP, not the model
/// file), and the whole config.
pub fn checkpoint_identity(
    method: Option<Method>,
    env: &str,
    cfg: &ModelConfig,
    model_sha256: &str,
    rules: Rules,
) -> String {
    format!(
        "policy {} {env}\nmodel {model_sha256}\nrules {rules:?}\n{}",
        Method::label(method),
        cfg.to_toml()
    )
}

/// The run's environment, after the checks a run is refused by before it writes anything: the
/// environment exists, the dataset, the MDP and it agree on shapes, and the MDP's rules are its
/// task's. (`emo-train policy` calls it before it opens the curve beside `--out`, which a run
/// truncates: a refused run must not erase an earlier run's.)
pub fn check_run(run: &PolicyRun<'_>) -> Result<Box<dyn emo_env::Env>, PolicyError> {
    let env = emo_env::make(run.env)?;
    check_shapes(run.dataset, run.mdp, env.as_ref())?;
    crate::score::check_rules(&run.rules, env.as_ref()).map_err(PolicyError::WrongTask)?;
    Ok(env)
}

/// A warning when the model was trained on other data than the rollouts start from (by the
/// file's SHA-256, which the model records). Not a refusal: a model may be used on purpose with
/// other data of its task (more start states, a held-out collection), and shapes alone cannot
/// tell a mistake (halfcheetah and walker2d both have 17 observations and 6 actions), so the
/// user is told which data each side is.
pub fn other_data(model: &EmoFile<'_>, dataset: &Dataset) -> Option<String> {
    let p = &model.provenance;
    if p.dataset_sha256.is_empty() || p.dataset_sha256 == dataset.sha256 {
        return None;
    }
    let short = |sha: &str| sha.get(..12).unwrap_or(sha).to_string();
    Some(format!(
        "warning: the model was trained on {} (sha256 {}), and the rollouts start from the rows of \
         {} (sha256 {}): other data than the model's own",
        p.dataset,
        short(p.dataset_sha256),
        dataset.path.display(),
        short(&dataset.sha256)
    ))
}

/// Learns a policy in `run.mdp` and writes the agent to `run.files` with its curve and report.
pub fn learn_policy(
    run: &PolicyRun<'_>,
    observer: &mut dyn Observer,
) -> Result<PolicyOutcome, PolicyError> {
    let started = Instant::now();
    let cfg = run.config;
    let mut env = check_run(run)?;
    if let Some(warning) = other_data(run.model, run.dataset) {
        observer.message(&warning);
    }
    let mut learner = new_learner(run.dataset, env.as_ref(), cfg)?;
    // Before the hours of SAC: whether this lambda, with this model's u, pays SAC to fall.
    let on_data = on_data(run.mdp, run.dataset, cfg.seed)?;
    if let Some(m) = &on_data {
        observer.message(&m.describe(run.rules.penalty.lambda));
    }
    let mut ckpt = Checkpointer::new(&run.files.agent, &run.identity(), &run.dataset.sha256);
    ckpt.track_metrics(observer.metrics_file(), run.resume);
    if run.resume && checkpoint::restore(&mut ckpt, &mut learner)?.is_some() {
        observer.message(&format!("resumed policy learning after epoch {}", learner.state.epoch));
    }
    let p = &cfg.policy;
    observer.message(&format!(
        "SAC in the pessimistic MDP ({}, lambda {}): {} epochs x {} updates, rollouts b = {} h = {} every {} updates",
        Method::label(run.method),
        run.rules.penalty.lambda,
        p.epochs,
        p.steps_per_epoch,
        p.rollout_starts,
        p.horizon,
        p.rollout_every
    ));
    observer.phase("policy (SAC updates)", (p.epochs * p.steps_per_epoch) as u64);
    observer.resumed_at((learner.state.epoch * p.steps_per_epoch) as u64);
    let every = p.checkpoint_every;
    learner.run_epochs(p.epochs, run.mdp, env.as_mut(), observer, &mut |l| {
        if l.state.epoch % every == 0 && l.state.epoch < cfg.policy.epochs {
            checkpoint::save(&mut ckpt, l, &[]).map_err(|e| OnlineError::Hook(e.to_string()))?;
        }
        Ok(())
    })?;
    finish(run, &learner, started, &mut ckpt, on_data)
}

/// Writes the agent, curve and report of a finished learner and removes its checkpoint.
pub fn finish(
    run: &PolicyRun<'_>,
    learner: &Learner,
    started: Instant,
    ckpt: &mut Checkpointer,
    on_data: Option<OnData>,
) -> Result<PolicyOutcome, PolicyError> {
    let cfg = run.config;
    let agent = with_policy(run.model, run.rules, Some(&learner.sac.actor), &cfg.to_toml())?;
    let curve = learner.state.curve.clone();
    let score_name =
        if curve.iter().any(|p| p.score.is_some()) { "D4RL normalised score" } else { "return" };
    write_csv(&curve, &run.files.curve_csv())?;
    plot_curves(
        &[(Method::label(run.method).to_string(), curve.clone())],
        score_name,
        &run.files.curve_png(),
    )?;
    let report = PolicyReport {
        env: run.env.into(),
        method: run.method,
        lambda: run.rules.penalty.lambda,
        updates: learner.sac.updates,
        epochs: learner.state.epoch,
        rounds: learner.state.rounds,
        score: final_score(&curve, cfg.policy.score_last),
        score_last: cfg.policy.score_last,
        best_window: crate::curve::best_window(&curve, cfg.policy.score_last),
        curve,
        last_round: learner.state.last_round,
        model_parameters: run.mdp.parameter_count(),
        actor_parameters: learner.sac.actor.deployed_parameter_count(),
        wall_seconds: started.elapsed().as_secs_f64(),
        throughput: learner.throughput,
        on_data,
    };
    write_atomic(&run.files.agent, &agent)?;
    write_json(&run.files.report(), &report)?;
    ckpt.remove();
    Ok(PolicyOutcome { agent, report })
}

#[cfg(test)]
mod tests {
    use super::*;
    use emo_core::random::RandomSpec;

    fn dataset(sha256: &str) -> Dataset {
        let (obs, act) = (vec![0.0; 17], vec![0.0; 6]);
        let path = "runs/data/walker2d-medium.hdf5";
        let ds = Dataset::in_memory(path, (17, 6), obs.clone(), act, vec![0.0], obs);
        Dataset { sha256: sha256.into(), ..ds }
    }

    #[test]
    fn a_model_used_with_other_data_than_its_own_is_warned_about() {
        let spec = RandomSpec::halfcheetah();
        let mut scratch = vec![0u8; spec.scratch_len()];
        let mut file = spec.build(1, &mut scratch).unwrap();
        let own = "fe1d5b587f6f0000000000000000000000000000000000000000000000000000";
        file.provenance.dataset = "halfcheetah-medium.hdf5";
        file.provenance.dataset_sha256 = own;
        assert_eq!(other_data(&file, &dataset(own)), None);
        let other = "0ab341d7ed6f1111111111111111111111111111111111111111111111111111";
        let w = other_data(&file, &dataset(other)).unwrap();
        assert!(w.contains("trained on halfcheetah-medium.hdf5 (sha256 fe1d5b587f6f)"), "{w}");
        assert!(w.contains("rows of runs/data/walker2d-medium.hdf5 (sha256 0ab341d7ed6f)"), "{w}");
        // A file that records no dataset (a random model) is not warned about.
        file.provenance.dataset_sha256 = "";
        assert_eq!(other_data(&file, &dataset(other)), None);
    }
}
