//! Policy learning in the pessimistic MDP (section 3.3, algorithm 5; algorithm 4).
//!
//! - [`mdp`]: the learned MDP, batched (EMO's single network; the MOPO ensemble);
//! - [`learner`]: the [`learner::Learner`]: rollout rounds into the model buffer, SAC updates,
//!   evaluations;
//! - [`checkpoint`]: the learner's checkpoints;
//! - [`cloning`]: which of D's rows behaviour cloning clones;
//! - [`export`]: the policy into the `.emo` file;
//! - [`on_data`]: the pessimistic MDP on D's own steps, and the warning where it pays to fall;
//! - [`run`]: one policy run with its outputs ([`learn_policy`]), as `emo-train policy` and the
//!   pipeline run it;
//! - [`informed`]: algorithm 4, the regularisation exploring with the current policy.

pub mod checkpoint;
pub mod cloning;
pub mod export;
pub mod informed;
pub mod learner;
pub mod mdp;
pub mod on_data;
pub mod run;

pub use run::{check_run, learn_policy, PolicyError, PolicyOutcome, PolicyReport, PolicyRun};
