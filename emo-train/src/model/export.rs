//! From the candle network to a `.emo` file, with the rules and provenance of the run.
//!
//! The network already keeps `[fan_in][fan_out]` weights, the file's layout, so each array is
//! a little-endian copy. The encoded file is loaded back with `emo-core` before it is returned:
//! a model that would not load is an error here, not on a robot.

use emo_core::format::{
    Activation, Dynamics, EmoFile, F32s, Layer, Normalisation, Penalty,
    Provenance as FileProvenance, RewardRule, Rules, TerminationRule,
};

use super::network::GaussianNet;
use super::TrainError;
use crate::config::{ModelConfig, RewardMode};
use crate::dataset::Dataset;
use crate::nn::Dense;

/// Where a model came from.
#[derive(Debug, Clone)]
pub struct Provenance {
    /// The dataset's file name.
    pub dataset: String,
    /// Its SHA-256.
    pub dataset_sha256: String,
    /// The resolved config, TOML.
    pub config: String,
    /// The seed.
    pub seed: u64,
}

impl Provenance {
    /// The provenance of a run of `cfg` on `ds`.
    pub fn of(ds: &Dataset, cfg: &ModelConfig) -> Provenance {
        Provenance {
            dataset: ds
                .path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            dataset_sha256: ds.sha256.clone(),
            config: cfg.to_toml(),
            seed: cfg.seed,
        }
    }
}

/// The pessimistic MDP's rules as the config sets them: the one place config becomes rules.
pub fn rules(cfg: &ModelConfig) -> Rules {
    let task = cfg.task();
    Rules {
        penalty: Penalty { kind: cfg.mdp.penalty, lambda: cfg.mdp.lambda },
        reward: match (cfg.mdp.reward, task) {
            (RewardMode::Known, Some(t)) => RewardRule::Velocity(t),
            _ => RewardRule::Learned,
        },
        termination: match task {
            Some(t) => TerminationRule::Task(t),
            None => TerminationRule::Generic { max_abs: cfg.mdp.generic_max_abs },
        },
    }
}

/// Little-endian bytes of `values`.
pub fn le_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn tensor_bytes(t: &candle_core::Tensor) -> candle_core::Result<Vec<u8>> {
    Ok(le_bytes(&t.flatten_all()?.to_vec1::<f32>()?))
}

/// The owned bytes of one dense layer.
pub(crate) struct LayerBytes {
    fan_in: u32,
    fan_out: u32,
    w: Vec<u8>,
    b: Vec<u8>,
}

impl LayerBytes {
    pub(crate) fn of(l: &Dense) -> candle_core::Result<Self> {
        let (fan_in, fan_out) = l.w.as_tensor().dims2()?;
        Ok(LayerBytes {
            fan_in: fan_in as u32,
            fan_out: fan_out as u32,
            w: tensor_bytes(l.w.as_tensor())?,
            b: tensor_bytes(l.b.as_tensor())?,
        })
    }

    pub(crate) fn layer(&self) -> Layer<'_> {
        Layer {
            fan_in: self.fan_in,
            fan_out: self.fan_out,
            weight: F32s::from_le_bytes(&self.w).into(),
            bias: F32s::from_le_bytes(&self.b),
        }
    }
}

/// Encodes `net` with the rules and provenance of the run; the result loads in `emo-core`.
pub fn export(
    net: &GaussianNet,
    cfg: &ModelConfig,
    provenance: &Provenance,
) -> Result<Vec<u8>, TrainError> {
    let trunk: Vec<LayerBytes> =
        net.trunk.layers.iter().map(LayerBytes::of).collect::<candle_core::Result<_>>()?;
    let mean_head = LayerBytes::of(&net.mean_head)?;
    let log_var_head = LayerBytes::of(&net.log_var_head)?;
    let (in_mean, in_std) = (tensor_bytes(&net.input_mean)?, tensor_bytes(&net.input_std)?);
    let (lv_min, lv_max) =
        (tensor_bytes(net.log_var_min.as_tensor())?, tensor_bytes(net.log_var_max.as_tensor())?);
    let obs_dim = mean_head.fan_out as usize - 1;
    let act_dim = in_mean.len() / 4 - obs_dim;
    let mut layers = heapless::Vec::new();
    for l in &trunk {
        layers.push(l.layer()).map_err(|_| emo_core::Error::TooLarge {
            part: emo_core::Part::Trunk(emo_core::limits::MAX_LAYERS as u8),
            what: "layer count",
            max: emo_core::limits::MAX_LAYERS,
            found: trunk.len(),
        })?;
    }
    let trainer = format!("emo-train {}", env!("CARGO_PKG_VERSION"));
    let file = EmoFile {
        dynamics: Dynamics {
            obs_dim: obs_dim as u16,
            act_dim: act_dim as u16,
            activation: Activation::Swish,
            input_norm: Normalisation {
                mean: F32s::from_le_bytes(&in_mean),
                std: F32s::from_le_bytes(&in_std),
            },
            trunk: layers,
            mean_head: mean_head.layer(),
            log_var_head: log_var_head.layer(),
            log_var_min: F32s::from_le_bytes(&lv_min),
            log_var_max: F32s::from_le_bytes(&lv_max),
        },
        rules: rules(cfg),
        policy: None,
        provenance: FileProvenance {
            trainer: &trainer,
            dataset: &provenance.dataset,
            dataset_sha256: &provenance.dataset_sha256,
            seed: provenance.seed,
            config: &provenance.config,
        },
    };
    let mut bytes = vec![0u8; file.encoded_len()?];
    file.encode(&mut bytes)?;
    emo_core::Model::load(&bytes)?;
    Ok(bytes)
}
