//! `emo-train`: everything of EMO that needs a heap, threads or files: datasets, dynamics
//! training (warm-up, regularisation), export to `.emo`, and the `emo-train` command's parts.

pub mod calibrate;
pub mod collect;
pub mod config;
pub mod curve;
pub mod dataset;
pub mod dataset_info;
pub mod eval;
pub mod inspect;
pub mod model;
pub mod model_command;
pub mod observer;
pub mod output;
pub mod pipeline;
pub mod policy;
pub mod sac;
pub mod score;
