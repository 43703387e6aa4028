//! Soft actor-critic (Haarnoja et al.), the RL algorithm the paper runs in its pessimistic MDP.
//!
//! - [`actor`]: the tanh-Gaussian policy, and its export into a `.emo` file;
//! - [`critic`]: a Q network; the agent holds two and their target copies;
//! - [`agent`]: one SAC update (twin critics, target networks, automatic entropy tuning);
//! - [`fused`]: the same update written out by hand, the path the policy stage takes;
//! - [`replay`]: the replay buffer (online data, model rollouts, dataset rows);
//! - [`online`]: SAC on a real environment, for Pendulum and for `collect`.
//!
//! The settings are the MOPO family's (docs/reference.md section 6) and live in
//! [`crate::config::SacConfig`]. Every draw comes from a caller's [`emo_core::SplitMix64`], so a
//! run is reproducible from its seed.

pub mod actor;
pub mod agent;
pub mod critic;
pub mod fused;
pub mod online;
pub mod replay;

pub use agent::{Sac, UpdateMetrics};
pub use replay::{Batch, ReplayBuffer};
