//! `emo-train pipeline`: dataset in, evaluated agent out, in one run folder ([`RunFolder`]).
//!
//! The stages, each writing into the folder and kept on `--resume` when its outputs exist (a
//! stage that was running continues from its checkpoint):
//! 1. [`model_stage`]: algorithm 2 (`model.emo`, `model.warm-up.emo`, `model.report.json`), or
//!    for `mopo` the ensemble (`ensemble/member-K.emo`);
//! 2. [`policy_stage`]: algorithm 5 in the method's MDP (`agent.emo`, `agent.curve.csv`/`.png`,
//!    `agent.policy.json`), or algorithm 4 for `emo-informed`;
//! 3. [`final_evaluation`]: `agent.emo` through `emo-core` in the real environment
//!    (`agent.eval.json`);
//! 4. the report: `report.json` and `report.md` ([`report`]).
//!
//! The methods ([`Method`], the paper's table 2 and the baseline), on the same data with the
//! same SAC: `emo` (EMO model, lambda = `mdp.lambda`), `nll` (warm-up model, lambda 0),
//! `nll-penalty` (warm-up model, lambda = `mdp.lambda`), `emo-informed` (algorithm 4), `mopo`
//! (ensemble, lambda = `ensemble.lambda`, `u = max_k u_k`).

mod method;
pub mod report;

use std::path::{Path, PathBuf};
use std::time::Instant;

pub use method::Method;
pub use report::PipelineReport;

use crate::config::{ConfigChoice, ConfigError, ModelConfig, PenaltyMembers};
use crate::dataset::{Dataset, DatasetError, LoadOptions};
use crate::eval::{evaluate, EvalError, EvalReport};
use crate::files::{load_emo, read_emo, EmoFileError, RunFolder, Stamp};
use crate::model::ensemble::{train_ensemble, Ensemble};
use crate::model::run::{train_model, ModelRunError};
use crate::model::train::{Observer, TrainReport};
use crate::model::TrainError;
use crate::output::{write_atomic, write_json, WriteError};
use crate::policy::informed::learn_informed;
use crate::policy::mdp::{EmoMdp, EnsembleMdp};
use crate::policy::{learn_policy, PolicyError, PolicyReport, PolicyRun};
use crate::sac::online::EVAL_SEED;

/// What the pipeline can fail on.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Bad config.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Bad dataset.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The dataset is not of the environment's shapes.
    #[error("{path}: obs {obs} act {act}, but {env} has obs {env_obs} act {env_act}")]
    WrongEnvironment {
        path: PathBuf,
        obs: usize,
        act: usize,
        env: String,
        env_obs: usize,
        env_act: usize,
    },
    /// The config's `mdp.task` (from the dataset's preset) is another task's than the
    /// environment's.
    #[error("{path}: the config (its mdp.task, from the preset) was {source}")]
    WrongTask { path: PathBuf, source: crate::score::WrongTask },
    /// The model stage failed.
    #[error(transparent)]
    Model(#[from] ModelRunError),
    /// The ensemble failed.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// The policy stage failed.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// The final evaluation failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// A stage's output cannot be read back.
    #[error(transparent)]
    File(#[from] EmoFileError),
    /// `--resume` found a finished stage made for another run: it is not kept, and not
    /// silently redone over the old outputs either.
    #[error(
        "{}: the {stage} stage there was made with another {what}; run without --resume, or into another --out folder",
        file.display()
    )]
    Stale { stage: &'static str, file: PathBuf, what: String },
    /// A kept stage's report cannot be read back.
    #[error("{path}: {reason}")]
    Report { path: PathBuf, reason: String },
    /// An output could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// One pipeline run: everything it trains on and writes to.
#[derive(Debug)]
pub struct PipelineRun {
    /// The dataset.
    pub dataset: Dataset,
    /// The environment the policy is evaluated in.
    pub env: String,
    /// The resolved config (for the NLL variants and algorithm 4, with the regularisation off).
    pub config: ModelConfig,
    /// The method.
    pub method: Method,
    /// Where everything goes.
    pub folder: RunFolder,
    /// Keep finished stages and continue a running one from its checkpoint.
    pub resume: bool,
}

impl PipelineRun {
    /// Resolves the config, creates the folder and loads the dataset, refusing a dataset of
    /// another environment before any training rather than after the model stage.
    pub fn prepare(
        dataset: &Path,
        env: &str,
        method: Method,
        config: &ConfigChoice,
        folder: RunFolder,
        resume: bool,
    ) -> Result<PipelineRun, PipelineError> {
        let mut cfg = config.resolve_for(dataset, Some(method.name()))?;
        if method.warm_up_only() {
            cfg.regularise.iterations = 0;
        }
        if let (Method::Mopo, Some(h)) = (method, cfg.ensemble.horizon) {
            cfg.policy.horizon = h;
        }
        cfg.apply_threads();
        let ds = Dataset::load(dataset, &LoadOptions::default())?;
        let probe = emo_env::make(env).map_err(EvalError::from)?;
        if (probe.obs_dim(), probe.act_dim()) != (ds.obs_dim, ds.act_dim) {
            return Err(PipelineError::WrongEnvironment {
                path: dataset.into(),
                obs: ds.obs_dim,
                act: ds.act_dim,
                env: probe.name().into(),
                env_obs: probe.obs_dim(),
                env_act: probe.act_dim(),
            });
        }
        crate::score::check_task(cfg.mdp.task, probe.as_ref())
            .map_err(|source| PipelineError::WrongTask { path: dataset.into(), source })?;
        // Only now the folder: a refused run leaves nothing behind.
        std::fs::create_dir_all(&folder.dir)
            .map_err(|source| WriteError { path: folder.dir.clone(), source })?;
        Ok(PipelineRun { dataset: ds, env: env.into(), config: cfg, method, folder, resume })
    }
}

/// What the model stage leaves for the policy stage.
#[derive(Debug)]
pub enum ModelStage {
    /// Algorithm 2's models are in the folder; its report.
    Single(TrainReport),
    /// The MOPO ensemble.
    Ensemble(Ensemble),
}

/// Runs the pipeline: the model, the policy, the final evaluation and the report.
pub fn run_pipeline(
    run: &PipelineRun,
    observer: &mut dyn Observer,
) -> Result<PipelineReport, PipelineError> {
    let started = Instant::now();
    observer.message(&format!("pipeline {} on {}", run.method, run.dataset.summary()));
    write_atomic(&run.folder.config(), run.config.to_toml().as_bytes())?;
    let t_model = Instant::now();
    let model = model_stage(run, observer)?;
    let seconds_model = t_model.elapsed().as_secs_f64();
    let t_policy = Instant::now();
    let policy = policy_stage(run, &model, observer)?;
    let seconds_policy = t_policy.elapsed().as_secs_f64();
    let final_eval = final_evaluation(run)?;
    let report = PipelineReport {
        dataset: run.dataset.summary(),
        policy,
        final_eval,
        model_report: match model {
            ModelStage::Single(r) => Some(r),
            ModelStage::Ensemble(_) => None,
        },
        seconds_model,
        seconds_policy,
        seconds_total: started.elapsed().as_secs_f64(),
        config: run.config.to_toml(),
        agent: run.folder.agent().agent,
    };
    write_json(&run.folder.report_json(), &report)?;
    write_atomic(&run.folder.report_md(), report::markdown(&report).as_bytes())?;
    Ok(report)
}

/// Stage 1: algorithm 2's model (the warm-up only for the NLL variants and algorithm 4), or the
/// MOPO ensemble (whose members check their own recipe). A finished model is kept on resume
/// when its stamp says it was made of this dataset and this model config; otherwise the run is
/// refused, naming what differs.
pub fn model_stage(
    run: &PipelineRun,
    observer: &mut dyn Observer,
) -> Result<ModelStage, PipelineError> {
    let (ds, cfg) = (&run.dataset, &run.config);
    if run.method == Method::Mopo {
        let e = train_ensemble(ds, cfg, &run.folder.ensemble(), run.resume, observer)?;
        observer.message(&format!(
            "ensemble: {} members, {} elites, {} parameters in all",
            e.members.len(),
            e.elite_members.len(),
            e.parameter_count
        ));
        return Ok(ModelStage::Ensemble(e));
    }
    let files = run.folder.model();
    let stamp = Stamp::of([
        ("stage", "model".to_string()),
        ("dataset", ds.sha256.clone()),
        ("model config", cfg.model_identity()),
    ]);
    if keep_stage(run, "model", &files.model, files.finished(), &stamp, observer)? {
        return Ok(ModelStage::Single(read_report(&files.report())?));
    }
    let trained = train_model(ds, cfg, &files, run.resume, observer)?;
    stamp.write(&files.model)?;
    Ok(ModelStage::Single(trained.report))
}

/// Whether the finished `stage` whose main file is `main` is kept: on resume, when its stamp
/// says it was made for this run (another stamp is refused, naming what differs). Otherwise it
/// is about to run, and its stamp and the run's `report.json` are removed first: nothing vouches
/// for its outputs while they are replaced (a stamp is written after its outputs), and a table
/// or a sweep does not take the folder for a finished run. Outputs without a stamp (a run
/// stopped between the two) are run again, from the stage's checkpoint where there is one.
fn keep_stage(
    run: &PipelineRun,
    stage: &'static str,
    main: &Path,
    finished: bool,
    stamp: &Stamp,
    observer: &mut dyn Observer,
) -> Result<bool, PipelineError> {
    if run.resume && finished {
        if stamp.check(main).map_err(|what| stale(stage, main, what))? {
            observer.message(&format!("{stage} stage: kept from the earlier run"));
            return Ok(true);
        }
        observer.message(
            "a stage's outputs are there without their stamp (a run stopped while writing them): \
             the stage runs again, from its checkpoint where there is one",
        );
    }
    Stamp::remove(main)?;
    crate::files::remove_if_there(&run.folder.report_json())?;
    Ok(false)
}

/// The report a kept stage wrote, read back with serde: an unreadable one is an error.
fn read_report<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, PipelineError> {
    let bad = |reason: String| PipelineError::Report { path: path.into(), reason };
    let text = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
    serde_json::from_slice(&text).map_err(|e| bad(e.to_string()))
}

/// The refusal of a kept stage made for another run.
fn stale(stage: &'static str, main: &Path, what: String) -> PipelineError {
    PipelineError::Stale { stage, file: main.into(), what }
}

/// The model file(s) the method's MDP is made of, and their SHA-256.
fn mdp_source(run: &PipelineRun, model: &ModelStage) -> Result<(Vec<u8>, String), PipelineError> {
    let files = run.folder.model();
    let bytes = match (run.method, model) {
        (Method::Mopo, ModelStage::Ensemble(e)) => e.elite_files.concat(),
        (Method::Emo, _) => read_emo(&files.model)?,
        _ => read_emo(&files.warm_up())?,
    };
    let sha = crate::dataset::sha256_hex(&bytes);
    Ok((bytes, sha))
}

/// Stage 2: SAC in the method's pessimistic MDP (algorithm 5; algorithm 4 for `emo-informed`).
/// A finished policy is kept on resume when its stamp says it was learned for this dataset,
/// method, environment, config and model; otherwise the run is refused, naming what differs.
pub fn policy_stage(
    run: &PipelineRun,
    model: &ModelStage,
    observer: &mut dyn Observer,
) -> Result<PolicyReport, PipelineError> {
    let (ds, cfg, files) = (&run.dataset, &run.config, run.folder.agent());
    let (source, model_sha) = mdp_source(run, model)?;
    let stamp = Stamp::of([
        ("stage", "policy".to_string()),
        ("dataset", ds.sha256.clone()),
        ("method", run.method.name().to_string()),
        ("env", run.env.clone()),
        ("config", cfg.to_toml()),
        ("model", model_sha.clone()),
    ]);
    if keep_stage(run, "policy", &files.agent, files.finished(), &stamp, observer)? {
        return read_report(&files.report());
    }
    let policy_run = |mdp, model, rules| PolicyRun {
        mdp,
        model,
        rules,
        dataset: ds,
        env: &run.env,
        config: cfg,
        method: Some(run.method),
        model_sha256: &model_sha,
        files: &files,
        resume: run.resume,
    };
    let outcome = match (run.method, model) {
        (Method::EmoInformed, _) => {
            let (outcome, model) =
                learn_informed(&source, ds, &run.env, cfg, &files, run.resume, observer)?;
            write_atomic(&run.folder.informed_model(), &model)?;
            outcome
        }
        (Method::Mopo, ModelStage::Ensemble(e)) => {
            let best = load_emo(&e.elite_files[0], &run.folder.ensemble())?;
            // The rules of this run's config, not those written in the members' files: a
            // resume keeps members by their recipe (what training them depended on), which
            // the penalty's kind and the generic termination bound are not part of.
            let mut rules = crate::model::export::rules(cfg);
            rules.penalty.lambda = cfg.ensemble.lambda;
            let (obs, act, params) = (ds.obs_dim, ds.act_dim, e.parameter_count);
            let mut mdp = match cfg.ensemble.penalty_members {
                PenaltyMembers::All => {
                    let elites = e.elite_members.clone();
                    EnsembleMdp::with_penalty_over_all(
                        e.all.clone(),
                        elites,
                        rules,
                        obs,
                        act,
                        params,
                    )
                }
                PenaltyMembers::Elites => EnsembleMdp::new(e.elites(), rules, obs, act, params),
            }?;
            mdp.stochastic = cfg.policy.stochastic_model;
            learn_policy(&policy_run(&mdp, best.file(), rules), observer)?
        }
        (Method::Mopo, ModelStage::Single(_)) => {
            return Err(PipelineError::Report {
                path: run.folder.ensemble(),
                reason: "the mopo model stage left no ensemble".into(),
            });
        }
        (method, _) => {
            let path = if method == Method::Emo {
                run.folder.model().model
            } else {
                run.folder.model().warm_up()
            };
            let model = load_emo(&source, &path)?;
            let lambda = if method == Method::Nll { 0.0 } else { cfg.mdp.lambda };
            let mdp = EmoMdp::with_lambda(model.file(), Some(lambda), cfg.policy.stochastic_model)?;
            learn_policy(&policy_run(&mdp, model.file(), mdp.rules), observer)?
        }
    };
    stamp.write(&files.agent)?;
    Ok(outcome.report)
}

/// Stage 3: `agent.emo` through emo-core in the real environment, what a deployment of the file
/// would do (`agent.eval.json`).
pub fn final_evaluation(run: &PipelineRun) -> Result<EvalReport, PipelineError> {
    let files = run.folder.agent();
    let agent = read_emo(&files.agent)?;
    let model = load_emo(&agent, &files.agent)?;
    let mut env = emo_env::make(&run.env).map_err(EvalError::from)?;
    let final_eval =
        evaluate(&model, env.as_mut(), run.config.policy.eval_episodes, EVAL_SEED + 1_000_000)?;
    write_json(&files.eval(), &final_eval)?;
    Ok(final_eval)
}
