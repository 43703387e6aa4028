//! `emo-train eval`: the file's deterministic policy in the real simulator.
//!
//! Episode `k` resets with seed `seed + k`, runs `tanh(mu(s))` (scaled to the action bounds, as
//! `emo_core::Model::act` defines it) until termination or the time limit, and records the
//! undiscounted return. For the D4RL tasks the returns are also given as normalised scores.

use std::path::{Path, PathBuf};

use emo_env::{Env, EnvError};
use serde::{Deserialize, Serialize};

use crate::files::{load_emo, read_emo, EmoFileError};
use crate::path_check::{PathCheck, PathChecker};
use crate::score::{check_rules, mean_std, normalised_score, task_of, WrongTask};

/// What evaluation can fail on.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The agent file cannot be read, or is not a valid `.emo` file.
    #[error(transparent)]
    File(#[from] EmoFileError),
    /// A policy query failed (an observation the network overflows on).
    #[error("policy query failed: {0}")]
    Query(emo_core::Error),
    /// The trainer's own policy network failed.
    #[error("policy network failed: {0}")]
    Network(#[from] candle_core::Error),
    /// The file holds no policy.
    #[error("{path} holds no policy: train one with `emo-train policy` first")]
    NoPolicy { path: PathBuf },
    /// The environment cannot be made or stepped.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The file's rules are another task's than the environment's.
    #[error("{path}: its rules were {source}")]
    WrongTask { path: PathBuf, source: WrongTask },
    /// An evaluation of no episodes.
    #[error("0 episodes: an evaluation needs at least one")]
    NoEpisodes,
    /// The file's shapes are not the environment's.
    #[error("{path}: the model has obs {model_obs} act {model_act}, {env} has obs {env_obs} act {env_act}")]
    Shapes {
        path: PathBuf,
        env: String,
        model_obs: usize,
        model_act: usize,
        env_obs: usize,
        env_act: usize,
    },
}

/// The result of an evaluation, as saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// The environment.
    pub env: String,
    /// Episodes run.
    pub episodes: usize,
    /// The first seed.
    pub seed: u64,
    /// Each episode's return.
    pub returns: Vec<f64>,
    /// Each episode's length.
    pub lengths: Vec<usize>,
    /// Mean return.
    pub return_mean: f64,
    /// Std of the returns.
    pub return_std: f64,
    /// Mean D4RL normalised score (D4RL tasks only).
    pub score_mean: Option<f64>,
    /// Its std.
    pub score_std: Option<f64>,
    /// The file's model along the policy's path (`eval --model-check`; none otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_check: Option<PathCheck>,
}

/// Runs `episodes` episodes of `model`'s policy in `env`.
pub fn evaluate(
    model: &emo_core::Model<'_>,
    env: &mut dyn Env,
    episodes: usize,
    seed: u64,
) -> Result<EvalReport, EvalError> {
    run_episodes(env, episodes, seed, &mut |s, a| model.act(s, a).map_err(EvalError::Query))
}

/// A deterministic policy: an observation in, the action written into the second slice.
pub type DeterministicPolicy<'p> = dyn FnMut(&[f32], &mut [f32]) -> Result<(), EvalError> + 'p;

/// Runs `episodes` episodes of any deterministic `policy` (observation in, action out) in
/// `env`: episode `k` resets with seed `seed + k`.
pub fn run_episodes(
    env: &mut dyn Env,
    episodes: usize,
    seed: u64,
    policy: &mut DeterministicPolicy<'_>,
) -> Result<EvalReport, EvalError> {
    run_episodes_observed(env, episodes, seed, policy, &mut |_| Ok(()))
}

/// What [`run_episodes_observed`] shows its observer.
#[derive(Debug)]
pub enum Seen<'s> {
    /// A step: the observation, the action, and the simulator's answer.
    Step { obs: &'s [f32], act: &'s [f32], step: &'s emo_env::Step },
    /// The episode ended (after its last `Step`).
    End { terminated: bool },
}

/// As [`run_episodes`], showing `observer` every step and every episode's end.
pub fn run_episodes_observed(
    env: &mut dyn Env,
    episodes: usize,
    seed: u64,
    policy: &mut DeterministicPolicy<'_>,
    observer: &mut dyn FnMut(Seen<'_>) -> Result<(), EvalError>,
) -> Result<EvalReport, EvalError> {
    if episodes == 0 {
        return Err(EvalError::NoEpisodes);
    }
    let (mut returns, mut lengths) = (Vec::new(), Vec::new());
    let mut action = vec![0.0f32; env.act_dim()];
    for k in 0..episodes {
        // Seeds wrap at 2^64: `--seed 18446744073709551615` runs its second episode from 0.
        let mut obs = env.reset(Some(seed.wrapping_add(k as u64)))?;
        let (mut ret, mut len) = (0.0, 0);
        loop {
            let s: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
            policy(&s, &mut action)?;
            let a: Vec<f64> = action.iter().map(|&v| f64::from(v)).collect();
            let step = env.step(&a)?;
            observer(Seen::Step { obs: &s, act: &action, step: &step })?;
            ret += step.reward;
            len += 1;
            if step.done() {
                observer(Seen::End { terminated: step.terminated })?;
                break;
            }
            obs = step.obs;
        }
        returns.push(ret);
        lengths.push(len);
    }
    let (return_mean, return_std) = mean_std(&returns);
    let scores: Option<Vec<f64>> = task_of(env.name(), env.obs_dim(), env.act_dim())
        .map(|t| returns.iter().map(|&r| normalised_score(t, r)).collect());
    let (score_mean, score_std) = match &scores {
        Some(s) => {
            let (m, sd) = mean_std(s);
            (Some(m), Some(sd))
        }
        None => (None, None),
    };
    Ok(EvalReport {
        env: env.name().into(),
        episodes,
        seed,
        returns,
        lengths,
        return_mean,
        return_std,
        score_mean,
        score_std,
        model_check: None,
    })
}

/// The policy of the agent file at `agent` evaluated in `env_name` (as [`evaluate`]), after
/// checking that the file has a policy and the environment's shapes; with `model_check`, the
/// file's model is also asked for every real step ([`crate::path_check`]).
pub fn evaluate_file(
    agent: &Path,
    env_name: &str,
    episodes: usize,
    seed: u64,
    model_check: bool,
) -> Result<EvalReport, EvalError> {
    let bytes = read_emo(agent)?;
    let model = load_emo(&bytes, agent)?;
    if !model.has_policy() {
        return Err(EvalError::NoPolicy { path: agent.into() });
    }
    let mut env = emo_env::make(env_name)?;
    if (env.obs_dim(), env.act_dim()) != (model.obs_dim(), model.act_dim()) {
        return Err(EvalError::Shapes {
            path: agent.into(),
            env: env.name().into(),
            model_obs: model.obs_dim(),
            model_act: model.act_dim(),
            env_obs: env.obs_dim(),
            env_act: env.act_dim(),
        });
    }
    check_rules(&model.file().rules, env.as_ref())
        .map_err(|source| EvalError::WrongTask { path: agent.into(), source })?;
    if !model_check {
        return evaluate(&model, env.as_mut(), episodes, seed);
    }
    let mut checker = PathChecker::new(&model);
    let mut report = run_episodes_observed(
        env.as_mut(),
        episodes,
        seed,
        &mut |s, a| model.act(s, a).map_err(EvalError::Query),
        &mut |seen| match seen {
            Seen::Step { obs, act, step } => checker.step(obs, act, &step.obs, step.reward),
            Seen::End { terminated } => {
                checker.end(terminated);
                Ok(())
            }
        },
    )?;
    report.model_check = Some(checker.finish());
    Ok(report)
}
