//! `emo-core`: inference for EMO (entropy-regularised model-based offline RL) models, with no
//! `std`, no heap and no copy of the weights.
//!
//! A `.emo` file holds one Gaussian dynamics network, the rules of the pessimistic MDP built on
//! it (the penalty `u(s, a)` and lambda, the reward rule, the termination rule) and optionally a
//! policy. [`Model::load`] validates a file in place, borrowing it; then
//!
//! - [`Model::predict`] answers one step of the pessimistic MDP: next state `s + delta s`,
//!   reward, per-output variance, `u(s, a)`, the penalised reward `r - lambda * u`, done;
//! - [`Model::sample`] draws the next state from the Gaussian with the caller's [`Rng`];
//! - [`Model::act`] gives the policy's deterministic action `tanh(mu(s))` in the action bounds;
//! - [`Model::typed`] gives the same queries on `nalgebra` fixed-size vectors.
//!
//! Every query works in stack buffers of the sizes in [`limits`], checks its arguments and
//! returns an [`Error`] instead of panicking.
//!
//! | paper | here |
//! |---|---|
//! | network of section 3.2 / 4.1: trunk, mean head, log-variance head | [`format::Dynamics`], [`network`] |
//! | `u(s, a) = sqrt(tr Sigma)` (3.3), `sqrt(det Sigma)` (alg. 3) | [`pessimistic_mdp::uncertainty`] |
//! | `r~ = r - lambda u` (alg. 3) | [`pessimistic_mdp::penalised_reward`] |
//! | reward from predicted velocity (4.1) | [`Task::reward`] |
//! | termination in model rollouts | [`Task::terminated`], [`pessimistic_mdp::terminated`] |
#![no_std]
#![warn(missing_docs)]
// Keep the crate honest about needing nothing beyond `core`.
#![warn(clippy::std_instead_of_core, clippy::alloc_instead_of_core)]

pub mod error;
pub mod format;
mod kernel;
pub mod limits;
mod model;
pub mod network;
pub mod pessimistic_mdp;
pub mod random;
pub mod rng;
pub mod task;
mod typed;
pub mod validate;

pub use error::{Arg, Error, Part};
pub use format::EmoFile;
pub use kernel::Kernel;
pub use model::Model;
pub use pessimistic_mdp::Step;
pub use rng::{Rng, SplitMix64};
pub use task::Task;
pub use typed::{Prediction, Typed};

/// The README's Rust examples, compiled and run as doc tests so that they stay true.
#[cfg(doctest)]
#[doc = include_str!("../../README.md")]
struct ReadmeDoctests;

/// This crate's version, as in its `Cargo.toml`.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
