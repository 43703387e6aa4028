//! Policy learning in the pessimistic MDP (section 3.3, algorithm 5), and the `policy` command.
//!
//! - [`mdp`]: the learned MDP, batched (EMO's single network; the MOPO ensemble);
//! - [`learner`]: rollout rounds into the model buffer, SAC updates, evaluations;
//! - [`checkpoint`]: the learner's checkpoints;
//! - [`export`]: the policy into the `.emo` file;
//! - [`learn`]: one policy run with its outputs, as `policy` and `pipeline` run it.

pub mod checkpoint;
pub mod command;
pub mod export;
pub mod informed;
pub mod learn;
pub mod learner;
pub mod mdp;

pub use learn::{learn, PolicyError, PolicyOutcome, PolicyReport};
