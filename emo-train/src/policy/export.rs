//! The policy into the `.emo` file: the model file's dynamics and provenance stay, the actor's
//! trunk and mean head become `EmoFile::policy` (ReLU, no observation z-scoring, the action
//! box), and the rules are those the policy was trained under (lambda included).
//!
//! The result is loaded back with `emo-core` before it is returned, so a file that would not
//! load never leaves the trainer.

use emo_core::format::{Activation, EmoFile, F32s, Layer, Policy, Rules};

use crate::model::export::{le_bytes, LayerBytes};
use crate::sac::actor::Actor;

/// Encodes `file` (a model's) with `rules` and, when given, `actor` as its policy.
pub fn with_policy(
    file: &EmoFile<'_>,
    rules: Rules,
    actor: Option<&Actor>,
    config: &str,
) -> Result<Vec<u8>, PolicyExportError> {
    let trunk: Vec<LayerBytes> = match actor {
        Some(a) => a.trunk.layers.iter().map(LayerBytes::of).collect::<candle_core::Result<_>>()?,
        None => Vec::new(),
    };
    let mean_head = actor.map(|a| LayerBytes::of(&a.mean_head)).transpose()?;
    let (low, high) = actor.map(|a| (le_bytes(&a.low), le_bytes(&a.high))).unwrap_or_default();
    let mut layers: heapless::Vec<Layer<'_>, { emo_core::limits::MAX_LAYERS }> =
        heapless::Vec::new();
    for l in &trunk {
        layers.push(l.layer()).map_err(|_| PolicyExportError::TooDeep(trunk.len()))?;
    }
    let policy = mean_head.as_ref().map(|head| Policy {
        activation: Activation::Relu,
        obs_norm: None,
        trunk: layers,
        mean_head: head.layer(),
        action_low: F32s::from_le_bytes(&low),
        action_high: F32s::from_le_bytes(&high),
    });
    let mut out = file.clone();
    out.rules = rules;
    out.policy = policy;
    out.provenance.config = config;
    let mut bytes = vec![0u8; out.encoded_len()?];
    out.encode(&mut bytes)?;
    emo_core::Model::load(&bytes)?;
    Ok(bytes)
}

/// What export can fail on.
#[derive(Debug, thiserror::Error)]
pub enum PolicyExportError {
    /// A tensor could not be read.
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// The encoded file does not validate.
    #[error("exported file is invalid: {0}")]
    Invalid(#[from] emo_core::Error),
    /// More hidden layers than the format holds.
    #[error("the actor has {0} hidden layers; a .emo policy holds at most {max}", max = emo_core::limits::MAX_LAYERS)]
    TooDeep(usize),
}
