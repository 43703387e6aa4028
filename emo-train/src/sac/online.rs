//! SAC on a real environment: act, store, update, evaluate.
//!
//! The first `start_steps` actions are uniform in the action box; after that the actor's
//! stochastic action. Every step adds the transition (with `terminated`, not the time limit, as
//! the end of the task) and, after `update_after`, does `updates_per_step` updates. Every
//! `eval_every` steps a separate environment runs the deterministic policy. The caller's hook
//! sees every episode end (where a checkpoint fits: a resumed run starts a fresh episode) and
//! every evaluation (where it can stop the run: `collect` stops its medium policy there).

use emo_core::rng::uniform_open0;
use emo_core::SplitMix64;
use emo_env::Env;
use serde::{Deserialize, Serialize};

use super::agent::Sac;
use super::fused::Policy;
use super::replay::{ReplayBuffer, Rows};
use crate::collect::writer::{D4rlRows, Row};
use crate::config::OnlineConfig;
use crate::curve::EvalPoint;
use crate::eval::{run_episodes, EvalError};
use crate::model::train::Observer;
use crate::score::{normalised_score, task_of};

/// Seeds of the evaluation episodes: fixed, and apart from the training episodes' seeds.
pub const EVAL_SEED: u64 = 1 << 32;

/// Where an online run is: all a resumed run needs besides the agent and the buffer.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OnlineState {
    /// Environment steps done.
    pub step: usize,
    /// Episodes started (episode `k` resets with seed `seed + k`).
    pub episode: usize,
    /// The run's random stream.
    pub rng: u64,
    /// Evaluations so far.
    pub curve: Vec<EvalPoint>,
    /// Returns of the finished training episodes.
    pub episode_returns: Vec<f64>,
}

/// What the hook is told.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// An episode ended and the next has not started.
    EpisodeEnd,
    /// An evaluation was added to the curve.
    Evaluated,
}

/// What the hook answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Go on.
    Continue,
    /// End the run now.
    Stop,
}

/// What an online run can fail on.
#[derive(Debug, thiserror::Error)]
pub enum OnlineError {
    /// A tensor operation failed.
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] emo_env::EnvError),
    /// The evaluation failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The hook failed (a checkpoint could not be written).
    #[error("{0}")]
    Hook(String),
}

/// The hook's type: `(state, agent, buffer, recorded rows, event) -> Control`.
pub type Hook<'h> = dyn FnMut(
        &OnlineState,
        &Sac,
        &ReplayBuffer,
        Option<&D4rlRows>,
        Event,
    ) -> Result<Control, OnlineError>
    + 'h;

/// The deterministic policy of `sac` evaluated in `env`: one point of a learning curve.
pub fn evaluate_sac(
    sac: &Sac,
    env: &mut dyn Env,
    episodes: usize,
    step: usize,
) -> Result<EvalPoint, OnlineError> {
    let mut rng = SplitMix64::new(0);
    let policy = Policy::of(&sac.actor, None)?;
    let report = run_episodes(env, episodes, EVAL_SEED, &mut |s, a| {
        a.copy_from_slice(&policy.act(s, 1, false, &mut rng));
        Ok(())
    })?;
    let score = task_of(env.name(), env.obs_dim(), env.act_dim())
        .map(|t| normalised_score(t, report.return_mean));
    Ok(EvalPoint { step, return_mean: report.return_mean, return_std: report.return_std, score })
}

/// What an online run works on: the environments, the agent and its buffer, where it is.
#[derive(Debug)]
pub struct OnlineRun<'a> {
    /// The environment the agent learns in.
    pub env: &'a mut dyn Env,
    /// A second one for the evaluations.
    pub eval_env: &'a mut dyn Env,
    /// The agent.
    pub sac: &'a mut Sac,
    /// Its replay buffer.
    pub buffer: &'a mut ReplayBuffer,
    /// The schedule.
    pub cfg: &'a OnlineConfig,
    /// Episode `k` resets with seed `seed + k`.
    pub seed: u64,
    /// Where the run is (a fresh state starts it).
    pub state: &'a mut OnlineState,
    /// Every step is also recorded here, with its simulator state, when given (`collect`'s
    /// replay data).
    pub record: Option<&'a mut D4rlRows>,
}

/// Runs (or continues, from `run.state`) online SAC until `run.cfg.steps` or the hook stops it.
pub fn train_online(
    run: OnlineRun<'_>,
    observer: &mut dyn Observer,
    hook: &mut Hook<'_>,
) -> Result<(), OnlineError> {
    let OnlineRun { env, eval_env, sac, buffer, cfg, seed, state, mut record } = run;
    let mut rng = SplitMix64::new(state.rng);
    let (low, high) = (sac.actor.low.clone(), sac.actor.high.clone());
    let mut obs = to_f32(&env.reset(Some(seed.wrapping_add(state.episode as u64)))?);
    state.episode += 1;
    let mut ret = 0.0;
    observer.phase("online SAC (env steps)", cfg.steps as u64);
    observer.resumed_at(state.step as u64);
    while state.step < cfg.steps {
        let action: Vec<f32> = if state.step < cfg.start_steps {
            low.iter().zip(&high).map(|(l, h)| l + (h - l) * uniform_open0(&mut rng)).collect()
        } else {
            sac.act(&obs, 1, true, &mut rng)?
        };
        let before = record.is_some().then(|| env.state());
        let step = env.step(&action.iter().map(|&a| f64::from(a)).collect::<Vec<_>>())?;
        let next = to_f32(&step.obs);
        buffer.push(&obs, &action, step.reward as f32, &next, step.terminated);
        if let (Some(rows), Some((qpos, qvel))) = (record.as_deref_mut(), before) {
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
        }
        ret += step.reward;
        state.step += 1;
        observer.advance(1);
        if state.step > cfg.update_after {
            for _ in 0..cfg.updates_per_step {
                // The fused update (the policy stage's), its steps settled into the agent
                // before an evaluation or the hook reads it.
                let mut rows = Rows::default();
                buffer.sample_into(sac.batch_size(), &mut rng, &mut rows);
                let m = sac.update_rows(rows.view(), &mut rng)?;
                if sac.updates.is_multiple_of(1000) {
                    observer.record(&serde_json::json!({"phase": "online", "step": state.step, "update": sac.updates, "metrics": m}));
                }
            }
        }
        let mut stop = false;
        if state.step.is_multiple_of(cfg.eval_every) {
            sac.settle()?;
            let point = evaluate_sac(sac, eval_env, cfg.eval_episodes, state.step)?;
            observer.record(&serde_json::json!({"phase": "online-eval", "point": point}));
            observer.message(&format!(
                "step {}: return {:.1} +- {:.1}",
                state.step, point.return_mean, point.return_std
            ));
            state.curve.push(point);
            state.rng = rng.state();
            stop = hook(state, sac, buffer, record.as_deref(), Event::Evaluated)? == Control::Stop;
        }
        if step.done() || stop || state.step == cfg.steps {
            sac.settle()?;
            state.episode_returns.push(ret);
            ret = 0.0;
            state.rng = rng.state();
            if stop
                || hook(state, sac, buffer, record.as_deref(), Event::EpisodeEnd)? == Control::Stop
            {
                return Ok(());
            }
            if state.step < cfg.steps {
                obs = to_f32(&env.reset(Some(seed.wrapping_add(state.episode as u64)))?);
                state.episode += 1;
            }
        } else {
            obs = next;
        }
    }
    sac.settle()?;
    Ok(())
}

/// `f64` observations as the networks' `f32`.
pub fn to_f32(x: &[f64]) -> Vec<f32> {
    x.iter().map(|&v| v as f32).collect()
}
