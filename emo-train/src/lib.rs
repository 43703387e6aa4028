//! `emo-train`: everything of EMO that needs a heap, threads or files: datasets, dynamics
//! training (warm-up, regularisation), policy learning in the pessimistic MDP, evaluation in
//! the real simulator, export to `.emo`. The `emo-train` command (`src/cli/`) is a thin front
//! over the functions re-exported here.
//!
//! The whole job, as the command's `pipeline` runs it:
//!
//! ```no_run
//! use emo_train::{run_pipeline, ConfigChoice, Method, PipelineRun, Quiet, RunFolder};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let run = PipelineRun::prepare(
//!     "runs/data/hopper-medium.hdf5".as_ref(), // preset chosen from the file name
//!     "Hopper-v4",
//!     Method::Emo,
//!     &ConfigChoice::default(),
//!     RunFolder::new("runs/hopper-medium"),
//!     false, // resume
//! )?;
//! let report = run_pipeline(&run, &mut Quiet)?;
//! println!("score {:?}", report.score());
//! # Ok(()) }
//! ```
//!
//! The parts, in the paper's order:
//! - [`dataset`]: D4RL, Minari and NPZ files in, one [`Dataset`];
//! - [`config`]: the one config struct of a run and its presets;
//! - [`model`]: algorithm 2 (section 3.2), [`train_model`]; the MOPO ensemble;
//! - [`policy`]: algorithm 5 (section 3.3) and algorithm 4, [`learn_policy`];
//! - [`sac`]: the SAC agent they share, online and offline;
//! - [`pipeline`]: model, policy, evaluation and report in one run folder, [`run_pipeline`];
//! - [`eval`], [`calibrate`]: the policy and the uncertainty against the real simulator;
//! - [`collect`]: D4RL-style datasets made with the real simulator.

pub mod calibrate;
pub mod collect;
pub mod config;
pub mod convert;
pub mod curve;
pub mod dataset;
pub mod eval;
pub mod files;
pub mod inspect;
pub mod kernels;
pub mod model;
pub mod nn;
pub mod observer;
pub mod output;
pub mod path_check;
pub mod pipeline;
pub mod plain_progress;
pub mod policy;
pub mod sac;
pub mod score;
pub mod sweep;

pub use calibrate::{calibrate, CalibrationReport, CalibrationSettings};
pub use collect::{collect, CollectSpec, Kind};
pub use config::{ConfigChoice, ConfigError, ModelConfig};
pub use dataset::{Dataset, DatasetError, LoadOptions};
pub use eval::{evaluate, evaluate_file, EvalError, EvalReport};
pub use files::{
    beside, load_emo, read_emo, AgentFiles, CollectFiles, EmoFileError, ModelFiles, RunFolder,
};
pub use model::run::{train_model, ModelRunError};
pub use model::train::{Observer, Quiet, TrainOutput, TrainReport};
pub use observer::Console;
pub use output::{write_atomic, write_json, WriteError};
pub use pipeline::{run_pipeline, Method, PipelineError, PipelineReport, PipelineRun};
pub use policy::mdp::{EmoMdp, EnsembleMdp, LearnedMdp};
pub use policy::{learn_policy, PolicyError, PolicyOutcome, PolicyReport, PolicyRun};

/// The Rust examples of docs/training.md, compiled and run as doc tests so that they stay true.
#[cfg(doctest)]
#[doc = include_str!("../../docs/training.md")]
struct TrainingDocDoctests;
