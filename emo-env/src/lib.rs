//! Environments for EMO behind one [`Env`] trait, with Gymnasium's semantics.
//!
//! - [`Pendulum`] (`Pendulum-v1`), pure Rust: always built, for tests of SAC and the pipeline
//!   that must run in seconds.
//! - `HalfCheetah-v4`, `Hopper-v4`, `Walker2d-v4` on MuJoCo 3.17.0 (feature `mujoco`, after
//!   `scripts/setup-mujoco.sh`): the definitions D4RL's data was made with. A test replays episodes
//!   recorded with Gymnasium 1.2.2 and matches every observation, reward and flag to 1e-6.
//!
//! ```
//! use emo_env::{make, Env};
//! # fn main() -> Result<(), emo_env::EnvError> {
//! let mut env = make("Pendulum-v1")?;
//! let obs = env.reset(Some(7))?;
//! let step = env.step(&[0.5])?;
//! assert_eq!((obs.len(), step.obs.len()), (3, 3));
//! assert!(env.step(&[0.5, 0.1]).is_err()); // wrong length: an error, never a panic
//! # Ok(()) }
//! ```
//!
//! Speed (`cargo bench -p emo-env --features mujoco`; one thread, uniform random actions, resets
//! included; a loaded 2-core Xeon, docs/environments.md): Pendulum-v1 55 ns a step (18 M/s),
//! HalfCheetah-v4 32 us (31,600/s), Hopper-v4 75 us (13,400/s), Walker2d-v4 82 us (12,300/s).
//!
//! MuJoCo comes through this crate's own thin bindings (`mujoco` module docs say why, not
//! mujoco-rs). Dependents that link it and build binaries add the library folder to their rpath
//! from `DEP_MUJOCO_LIB_DIR` in their build script (docs/environments.md).
//!
//! Seeding: a seed names one initial state on every platform (ChaCha8), but not the state that
//! Gymnasium's numpy generator gives for the same seed; code that needs Gymnasium's exact start
//! passes it to [`Env::set_state`].

mod env;
mod error;
mod pendulum;
mod rng;

#[cfg(feature = "mujoco")]
pub mod mujoco;

pub use env::{Env, Step};
pub use error::EnvError;
pub use pendulum::{angle_normalize, Pendulum};
pub use rng::{seeded, EnvRng};

/// Every name [`make`] knows, with or without the `mujoco` feature.
pub const KNOWN_ENVS: [&str; 4] = ["Pendulum-v1", "HalfCheetah-v4", "Hopper-v4", "Walker2d-v4"];

/// The environment of a Gymnasium id (`Hopper-v4`) or short name (`hopper`, `pendulum`).
pub fn make(name: &str) -> Result<Box<dyn Env>, EnvError> {
    let lower = name.to_ascii_lowercase();
    if lower == "pendulum-v1" || lower == "pendulum" {
        return Ok(Box::new(Pendulum::new()));
    }
    make_mujoco(name)
}

#[cfg(feature = "mujoco")]
fn make_mujoco(name: &str) -> Result<Box<dyn Env>, EnvError> {
    let task =
        mujoco::Task::from_name(name).ok_or_else(|| EnvError::UnknownEnv(name.to_string()))?;
    Ok(Box::new(mujoco::MujocoEnv::new(task)?))
}

#[cfg(not(feature = "mujoco"))]
fn make_mujoco(name: &str) -> Result<Box<dyn Env>, EnvError> {
    let lower = name.to_ascii_lowercase();
    KNOWN_ENVS[1..]
        .iter()
        .find(|known| {
            let known = known.to_ascii_lowercase();
            lower == known || lower == known.trim_end_matches("-v4")
        })
        .map_or_else(
            || Err(EnvError::UnknownEnv(name.to_string())),
            |known| Err(EnvError::NeedsMujoco(known)),
        )
}
