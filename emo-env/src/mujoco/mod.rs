//! The MuJoCo tasks (feature `mujoco`): raw bindings (`ffi`), a safe simulator owner (`sim`), the
//! per-task rules (`task`) and the `Env` implementation (`env`).
//!
//! Own thin bindings rather than mujoco-rs: the tasks need nine C functions and six struct
//! fields; mujoco-rs 7.0.0+mj-3.17.0 needs Rust 1.95 while this workspace promises 1.89, and its
//! safe API and pre-generated bindings are far more than that. Field offsets are the risky part of
//! hand-written bindings, so none are hand-written: a C shim compiled against the headers that
//! ship with the library reads them, and `Sim::load` refuses a library whose `mj_version` differs
//! from those headers'.

mod env;
mod ffi;
mod sim;
mod task;

pub use env::{assets_dir, MujocoEnv, MAX_EPISODE_STEPS};
pub use sim::library_version;
pub use task::{ResetNoise, Task};
