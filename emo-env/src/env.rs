//! The `Env` trait: the one interface that training, evaluation and calibration drive, whatever
//! simulates behind it (pure Rust Pendulum, or MuJoCo). Gymnasium's semantics: `reset` starts an
//! episode (seeding the environment's generator when a seed is given), `step` returns the next
//! observation, the reward, and the two separate end flags (`terminated`: the task's own end;
//! `truncated`: the time limit).

use crate::EnvError;

/// What one `step` returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the action.
    pub obs: Vec<f64>,
    pub reward: f64,
    /// The task ended by itself (a hopper fell); the value of the next state is zero.
    pub terminated: bool,
    /// The time limit ended the episode; the next state still has a value (bootstrap from it).
    pub truncated: bool,
}

impl Step {
    /// Either flag: the episode is over and `reset` comes next.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A Gymnasium-style environment with a box action space.
pub trait Env: std::fmt::Debug + Send {
    /// The Gymnasium id, e.g. `"Hopper-v4"`.
    fn name(&self) -> &'static str;
    fn obs_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    /// Per-dimension action bounds `(low, high)`, each `act_dim` long.
    fn action_bounds(&self) -> (&[f64], &[f64]);
    /// Per-dimension observation bounds `(low, high)`, each `obs_dim` long (infinite where
    /// Gymnasium's box is unbounded).
    fn obs_bounds(&self) -> (&[f64], &[f64]);
    /// Steps after which `step` reports `truncated` (Gymnasium's `TimeLimit`).
    fn max_episode_steps(&self) -> usize;
    /// Simulated seconds per `step`.
    fn dt(&self) -> f64;
    /// Starts an episode from a noisy initial state. With `Some(seed)` the generator is seeded
    /// afresh (the same seed gives the same state); with `None` it continues its stream, which was
    /// seeded from 0 at construction.
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError>;
    /// Applies one action. Errors (nothing changes) on a wrong length, a non-finite value, or
    /// when no episode is running.
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError>;
    /// Sizes of the simulator state `(nq, nv)` that `set_state` takes.
    fn state_dims(&self) -> (usize, usize);
    /// The simulator state now, `(qpos, qvel)` (what D4RL files keep as `infos/qpos`,
    /// `infos/qvel`, and `set_state` takes back).
    fn state(&self) -> (Vec<f64>, Vec<f64>);
    /// Puts the simulator in the given state, starts an episode there (step counter at zero)
    /// and returns its observation. Used to replay data and to check a model against the truth.
    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError>;
}

/// Checks an action's length and finiteness; shared by every environment.
pub(crate) fn check_action(
    env: &'static str,
    expected: usize,
    action: &[f64],
) -> Result<(), EnvError> {
    if action.len() != expected {
        return Err(EnvError::ActionLength { env, expected, got: action.len() });
    }
    match action.iter().position(|a| !a.is_finite()) {
        Some(index) => Err(EnvError::NonFiniteAction { env, index, value: action[index] }),
        None => Ok(()),
    }
}

/// Checks one part of a state handed to `set_state`.
pub(crate) fn check_state(
    env: &'static str,
    what: &'static str,
    expected: usize,
    values: &[f64],
) -> Result<(), EnvError> {
    if values.len() != expected {
        return Err(EnvError::StateLength { env, what, expected, got: values.len() });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(EnvError::NonFiniteState { env, what, index, value: values[index] }),
        None => Ok(()),
    }
}
