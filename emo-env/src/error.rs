//! The one error type of the crate: everything a caller can get wrong, or the simulator can refuse,
//! comes back as a variant here; no call panics on bad input.

use thiserror::Error;

/// What went wrong in an environment call.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum EnvError {
    /// The action slice has the wrong length.
    #[error("{env}: action has {got} values, the action space has {expected}")]
    ActionLength { env: &'static str, expected: usize, got: usize },
    /// An action value is NaN or infinite (MuJoCo would silently reset the simulation on it).
    #[error("{env}: action value {index} is not finite ({value})")]
    NonFiniteAction { env: &'static str, index: usize, value: f64 },
    /// `qpos` or `qvel` handed to `set_state` has the wrong length.
    #[error("{env}: {what} has {got} values, the model has {expected}")]
    StateLength { env: &'static str, what: &'static str, expected: usize, got: usize },
    /// A state value handed to `set_state` is NaN or infinite.
    #[error("{env}: {what}[{index}] is not finite ({value})")]
    NonFiniteState { env: &'static str, what: &'static str, index: usize, value: f64 },
    /// `step` before the first `reset`, or after the episode ended (terminated or truncated).
    #[error("{env}: step needs a reset first (none yet, or the episode has ended)")]
    NeedsReset { env: &'static str },
    /// No environment of that name.
    #[error("unknown environment {0:?} (known: {known})", known = crate::KNOWN_ENVS.join(", "))]
    UnknownEnv(String),
    /// The environment exists but this build lacks it (the `mujoco` feature is off).
    #[error("{0} needs emo-env's `mujoco` feature (and scripts/setup-mujoco.sh)")]
    NeedsMujoco(&'static str),
    /// MuJoCo refused to load the model file.
    #[error("MuJoCo could not load {path}: {message}")]
    Load { path: String, message: String },
    /// MuJoCo raised a fatal error in a simulation call (its default handler would have ended
    /// the process).
    #[error(
        "MuJoCo failed in {call}: {message} (the episode is over: reset before stepping again)"
    )]
    Simulation { call: &'static str, message: String },
    /// The libmujoco found at run time is not the one the crate was built against.
    #[error("libmujoco is version {found}, emo-env was built for {expected}")]
    Version { expected: i32, found: i32 },
    /// The loaded model does not have the shape the task expects (a wrong or edited MJCF file).
    #[error("{env}: the model has {what} = {got}, the task needs {expected}")]
    ModelShape { env: &'static str, what: &'static str, expected: usize, got: usize },
}
