//! `emo-train pipeline`: dataset in, evaluated agent out, in one command.
//!
//! The stages, each writing into `--out DIR` and skipped on `--resume` when its outputs exist
//! (a stage that was running continues from its checkpoint):
//! 1. the model: algorithm 2 (`model.emo`, `model.warm-up.emo`, `model.report.json`), or for
//!    `mopo` the ensemble (`ensemble/member-K.emo`);
//! 2. the policy: algorithm 5 in the method's MDP (`agent.emo`, `agent.curve.csv`/`.png`,
//!    `agent.policy.json`), or algorithm 4 for `emo-informed`;
//! 3. the final evaluation of `agent.emo` through `emo-core` in the real environment
//!    (`agent.eval.json`);
//! 4. the report: `report.json` and `report.md` (scores, diagnostics, curve, config, timings).
//!
//! The methods (the paper's table 2 and the baseline), on the same data with the same SAC:
//! `emo` (EMO model, lambda = `mdp.lambda`), `nll` (warm-up model, lambda 0), `nll-penalty`
//! (warm-up model, lambda = `mdp.lambda`), `emo-informed` (algorithm 4), `mopo` (ensemble,
//! lambda = `ensemble.lambda`, `u = max_k u_k`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::config::ConfigError;
use crate::curve::EvalPoint;
use crate::dataset::{Dataset, DatasetError, LoadOptions};
use crate::eval::{evaluate, EvalError, EvalReport};
use crate::model::ensemble::train_ensemble;
use crate::model::train::Observer;
use crate::model::TrainError;
use crate::model_command::{resolve_config, train_and_write, ModelArgs, ModelCommandError};
use crate::observer::Console;
use crate::output::{write_atomic, WriteError};
use crate::policy::informed::learn_informed;
use crate::policy::mdp::{EmoMdp, EnsembleMdp};
use crate::policy::{learn, PolicyError, PolicyReport};
use crate::sac::online::EVAL_SEED;

/// The methods `pipeline` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// EMO: the regularised model, lambda = `mdp.lambda`.
    Emo,
    /// NLL + SAC, lambda = 0: the warm-up model without a penalty.
    Nll,
    /// NLL + SAC, lambda != 0: the warm-up model's variance as the penalty.
    NllPenalty,
    /// Algorithm 4: regularisation explores with the current policy.
    EmoInformed,
    /// The MOPO baseline: an ensemble, `u = max_k u_k`.
    Mopo,
}

impl Method {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Emo => "emo",
            Method::Nll => "nll",
            Method::NllPenalty => "nll-penalty",
            Method::EmoInformed => "emo-informed",
            Method::Mopo => "mopo",
        }
    }
}

/// The command's arguments.
#[derive(Debug, Clone)]
pub struct PipelineArgs {
    /// The dataset.
    pub dataset: PathBuf,
    /// The environment to evaluate in.
    pub env: String,
    /// The output folder.
    pub out: PathBuf,
    /// The method.
    pub method: Method,
    /// A preset (default: from the dataset's file name).
    pub preset: Option<String>,
    /// A TOML file over the preset.
    pub config: Option<PathBuf>,
    /// Overrides the seed.
    pub seed: Option<u64>,
    /// Continue a killed run.
    pub resume: bool,
    /// No progress bars.
    pub quiet: bool,
}

/// What the pipeline can fail on.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Bad config.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Bad dataset.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The model stage failed.
    #[error(transparent)]
    Model(#[from] ModelCommandError),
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
    #[error("{path}: {reason}")]
    Output { path: PathBuf, reason: String },
    /// An output could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// The pipeline's report (`report.json`; `report.md` says the same for people).
#[derive(Debug, Clone, Serialize)]
pub struct PipelineReport {
    /// The method.
    pub method: Method,
    /// The dataset's summary line.
    pub dataset: String,
    /// The environment.
    pub env: String,
    /// lambda of the policy's MDP.
    pub lambda: f32,
    /// Mean of the last evaluations during training (normalised score where there is one).
    pub score: Option<f64>,
    /// The final evaluation of `agent.emo` through emo-core.
    pub final_eval: EvalReport,
    /// Dynamics parameters (all ensemble members for `mopo`).
    pub model_parameters: usize,
    /// Actor parameters.
    pub actor_parameters: usize,
    /// The model stage's report (tables 4 and 5), where it has one.
    pub model_report: Option<serde_json::Value>,
    /// Every evaluation during training.
    pub curve: Vec<EvalPoint>,
    /// Seconds spent in each stage by this process (a resumed stage counts from the resume).
    pub seconds_model: f64,
    /// ...
    pub seconds_policy: f64,
    /// ...
    pub seconds_total: f64,
    /// The resolved config, TOML.
    pub config: String,
    /// The agent file.
    pub agent: PathBuf,
}

fn read(path: &Path) -> Result<Vec<u8>, PipelineError> {
    std::fs::read(path).map_err(|e| PipelineError::Output { path: path.into(), reason: e.to_string() })
}

fn load_file<'b>(bytes: &'b [u8], path: &Path) -> Result<emo_core::Model<'b>, PipelineError> {
    emo_core::Model::load(bytes).map_err(|e| PipelineError::Output { path: path.into(), reason: e.to_string() })
}

/// Runs the pipeline.
pub fn run(args: &PipelineArgs) -> Result<PipelineReport, PipelineError> {
    let started = Instant::now();
    let model_args = ModelArgs {
        dataset: args.dataset.clone(),
        config: args.config.clone(),
        preset: args.preset.clone(),
        out: args.out.join("model.emo"),
        seed: args.seed,
        drop_nonfinite: false,
        quiet: args.quiet,
        resume: args.resume,
    };
    let mut cfg = resolve_config(&model_args)?;
    if matches!(args.method, Method::Nll | Method::NllPenalty | Method::EmoInformed) {
        // Only the warm-up model is used (algorithm 4 regularises during policy learning).
        cfg.regularise.iterations = 0;
    }
    cfg.apply_threads();
    std::fs::create_dir_all(&args.out).map_err(|source| WriteError { path: args.out.clone(), source })?;
    let ds = Dataset::load(&args.dataset, &LoadOptions::default())?;
    // Refuse a dataset of another environment before any training, not after the model stage.
    let probe = emo_env::make(&args.env).map_err(EvalError::from)?;
    if (probe.obs_dim(), probe.act_dim()) != (ds.obs_dim, ds.act_dim) {
        return Err(PipelineError::Output {
            path: args.dataset.clone(),
            reason: format!("obs {} act {}, but {} has obs {} act {}", ds.obs_dim, ds.act_dim, probe.name(), probe.obs_dim(), probe.act_dim()),
        });
    }
    drop(probe);
    let metrics = args.out.join("metrics.jsonl");
    let mut console = Console::new(&metrics, args.quiet, args.resume).map_err(|source| WriteError { path: metrics.clone(), source })?;
    console.message(&format!("pipeline {} on {}", args.method.name(), ds.summary()));
    write_atomic(&args.out.join("config.toml"), cfg.to_toml().as_bytes())?;

    // 1. The model.
    let model_path = args.out.join("model.emo");
    let warm_up_path = args.out.join("model.warm-up.emo");
    let t_model = Instant::now();
    let mut model_report = None;
    let mut ensemble = None;
    if args.method == Method::Mopo {
        let e = train_ensemble(&ds, &cfg, &args.out.join("ensemble"), args.resume, &mut console)?;
        console.message(&format!("ensemble: {} members, {} elites, {} parameters in all", e.members.len(), e.elites.len(), e.parameter_count));
        ensemble = Some(e);
    } else {
        let done = args.resume && model_path.exists() && warm_up_path.exists();
        if !done {
            train_and_write(&ds, &cfg, &model_path, args.resume, &mut console)?;
        } else {
            console.message("model stage: kept from the earlier run");
        }
        model_report = std::fs::read(args.out.join("model.report.json")).ok().and_then(|b| serde_json::from_slice(&b).ok());
    }
    let seconds_model = t_model.elapsed().as_secs_f64();

    // 2. The policy.
    let agent_path = args.out.join("agent.emo");
    let t_policy = Instant::now();
    let policy_report: PolicyReport = if args.resume && agent_path.exists() && args.out.join("agent.policy.json").exists() {
        console.message("policy stage: kept from the earlier run");
        let path = args.out.join("agent.policy.json");
        serde_json::from_slice(&read(&path)?).map_err(|e| PipelineError::Output { path, reason: e.to_string() })?
    } else {
        match args.method {
            Method::EmoInformed => {
                let warm = read(&warm_up_path)?;
                let (outcome, model) = learn_informed(&warm, &ds, &args.env, &cfg, &agent_path, args.resume, &mut console)?;
                write_atomic(&args.out.join("model.informed.emo"), &model)?;
                outcome.report
            }
            Method::Mopo => {
                let e = ensemble.as_ref().ok_or_else(|| PipelineError::Output { path: args.out.join("ensemble"), reason: "no ensemble".into() })?;
                let best = load_file(&e.elite_files[0], &args.out.join("ensemble"))?;
                let mut rules = best.file().rules;
                rules.penalty.lambda = cfg.ensemble.lambda;
                let mdp = EnsembleMdp::new(e.elites.clone(), rules, ds.obs_dim, ds.act_dim, e.parameter_count);
                learn(&mdp, best.file(), rules, &ds, &args.env, &cfg, "mopo", &agent_path, args.resume, &mut console)?.report
            }
            Method::Emo | Method::Nll | Method::NllPenalty => {
                let source = if args.method == Method::Emo { &model_path } else { &warm_up_path };
                let bytes = read(source)?;
                let model = load_file(&bytes, source)?;
                let mut rules = model.file().rules;
                rules.penalty.lambda = if args.method == Method::Nll { 0.0 } else { cfg.mdp.lambda };
                let mut mdp = EmoMdp::from_file(model.file(), cfg.policy.stochastic_model).map_err(PolicyError::from)?;
                mdp.rules = rules;
                learn(&mdp, model.file(), rules, &ds, &args.env, &cfg, args.method.name(), &agent_path, args.resume, &mut console)?.report
            }
        }
    };
    let seconds_policy = t_policy.elapsed().as_secs_f64();

    // 3. The final evaluation, through emo-core: what a deployment of agent.emo would do.
    let agent = read(&agent_path)?;
    let model = load_file(&agent, &agent_path)?;
    let mut env = emo_env::make(&args.env).map_err(EvalError::from)?;
    let final_eval = evaluate(&model, env.as_mut(), cfg.policy.eval_episodes, EVAL_SEED + 1_000_000)?;
    write_atomic(&args.out.join("agent.eval.json"), serde_json::to_string_pretty(&final_eval).unwrap_or_default().as_bytes())?;

    // 4. The report.
    let report = PipelineReport {
        method: args.method,
        dataset: ds.summary(),
        env: args.env.clone(),
        lambda: policy_report.lambda,
        score: policy_report.score,
        final_eval,
        model_parameters: policy_report.model_parameters,
        actor_parameters: policy_report.actor_parameters,
        model_report,
        curve: policy_report.curve.clone(),
        seconds_model,
        seconds_policy,
        seconds_total: started.elapsed().as_secs_f64(),
        config: cfg.to_toml(),
        agent: agent_path.clone(),
    };
    write_atomic(&args.out.join("report.json"), serde_json::to_string_pretty(&report).unwrap_or_default().as_bytes())?;
    write_atomic(&args.out.join("report.md"), markdown(&report, &policy_report).as_bytes())?;
    drop(console);
    let score = |s: Option<f64>| s.map(|v| format!("{v:.1}")).unwrap_or_else(|| "-".into());
    println!(
        "{}: score {} (mean of the last {} evaluations); agent.emo in MuJoCo through emo-core: return {:.1} +- {:.1}, score {}",
        args.method.name(),
        score(report.score),
        policy_report.score_last,
        report.final_eval.return_mean,
        report.final_eval.return_std,
        score(report.final_eval.score_mean)
    );
    println!("wrote {} (report: {})", agent_path.display(), args.out.join("report.md").display());
    Ok(report)
}

fn markdown(r: &PipelineReport, p: &PolicyReport) -> String {
    let opt = |s: Option<f64>| s.map(|v| format!("{v:.2}")).unwrap_or_else(|| "-".into());
    let mut md = format!("# emo pipeline: `{}`\n\n", r.method.name());
    md.push_str("| | |\n|---|---|\n");
    md.push_str(&format!("| dataset | {} |\n| environment | {} |\n| lambda | {} |\n", r.dataset, r.env, r.lambda));
    md.push_str(&format!("| score (mean of the last {} evaluations) | {} |\n", p.score_last, opt(r.score)));
    md.push_str(&format!(
        "| `agent.emo` through emo-core ({} episodes) | return {:.1} ± {:.1}, score {} ± {} |\n",
        r.final_eval.episodes,
        r.final_eval.return_mean,
        r.final_eval.return_std,
        opt(r.final_eval.score_mean),
        opt(r.final_eval.score_std)
    ));
    md.push_str(&format!("| parameters | dynamics {}, actor {} |\n", r.model_parameters, r.actor_parameters));
    md.push_str(&format!("| SAC | {} updates, {} epochs, {} rollout rounds |\n", p.updates, p.epochs, p.rounds));
    md.push_str(&format!("| wall clock | model {:.0} s, policy {:.0} s, total {:.0} s |\n\n", r.seconds_model, r.seconds_policy, r.seconds_total));
    if let Some(m) = &r.model_report {
        md.push_str("## Diagnostics (the paper's tables 4 and 5)\n\n| model | mean u on D | rollouts h=2 | rollouts h=5 | ratio h5/D |\n|---|---|---|---|---|\n");
        for (name, key) in [("warm-up (NLL)", "warm_up_diagnostics"), ("EMO", "diagnostics")] {
            if let Some(d) = m.get(key) {
                let g = |k: &str| d.get(k).and_then(serde_json::Value::as_f64).unwrap_or(f64::NAN);
                md.push_str(&format!("| {name} | {:.4} | {:.4} | {:.4} | {:.2} |\n", g("mean_u_data"), g("mean_u_rollouts_h2"), g("mean_u_rollouts_h5"), g("ood_ratio_h5")));
            }
        }
        md.push('\n');
    }
    if let Some(round) = &p.last_round {
        md.push_str(&format!(
            "Last rollout round: {} transitions, mean u {:.4}, mean r {:.3}, mean r - lambda u {:.3}, {:.0} % of branches alive at h.\n\n",
            round.transitions,
            round.mean_uncertainty,
            round.mean_reward,
            round.mean_penalised_reward,
            100.0 * round.alive
        ));
    }
    md.push_str("## Learning curve\n\n![learning curve](agent.curve.png)\n\n| updates | return | score |\n|---|---|---|\n");
    for pt in &r.curve {
        md.push_str(&format!("| {} | {:.1} ± {:.1} | {} |\n", pt.step, pt.return_mean, pt.return_std, opt(pt.score)));
    }
    md.push_str(&format!("\n## Config\n\n```toml\n{}```\n", r.config));
    md
}
