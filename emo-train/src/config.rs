//! The configuration of a dynamics-model run: one plain struct, read from TOML, with presets
//! per dataset shipped in `emo-train/presets/`.
//!
//! Every value is visible here with the paper's name where it has one. A run writes the fully
//! resolved config beside its outputs (and into the `.emo` file's provenance), so a model can
//! always be traced back to exactly what made it.

use std::path::{Path, PathBuf};

pub use emo_core::format::PenaltyKind;
use emo_core::Task;
use serde::{Deserialize, Serialize};

/// What can go wrong reading a config or preset.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read config {path}: {source}")]
    Read { path: String, source: std::io::Error },
    /// The TOML does not parse, or names an unknown key.
    #[error("config {path}: {source}")]
    Parse { path: String, source: toml::de::Error },
    /// No preset of that name ships with emo-train.
    #[error("no preset named {name:?}; available: {available}")]
    UnknownPreset { name: String, available: String },
    /// A value is out of its range.
    #[error("config value {key} = {value}: {reason}")]
    Invalid { key: &'static str, value: String, reason: &'static str },
}

/// The most rows the policy stage's model buffer may hold (`retain_rounds * rollout_starts *
/// horizon`): about 17 GB at halfcheetah's shapes, 80 times MOPO's 1.25M.
const MAX_MODEL_BUFFER_ROWS: usize = 100_000_000;

/// The first of `counts` (config keys and their values) that is 0.
fn first_zero(counts: &[(&'static str, usize)]) -> Option<&'static str> {
    counts.iter().find(|(_, v)| *v == 0).map(|(key, _)| *key)
}

/// Whether the model's last output is the reward or the task's forward velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RewardMode {
    /// `y` is the reward (any dataset).
    Learned,
    /// `y` is the forward velocity and the reward is the task's formula (the paper's choice for
    /// MuJoCo; needs `task`).
    Known,
}

/// Which parameters the entropy term `L2` trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EntropyGradient {
    /// Every parameter `Sigma` depends on: the trunk and the log-variance head (the default).
    TrunkAndHead,
    /// The log-variance head only; the trunk learns from `L1` alone.
    HeadOnly,
}

/// The network of the spec: z-scored `[s, a]`, swish trunk, two heads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    /// Hidden widths (the paper: 4 x 200).
    pub hidden: Vec<usize>,
    /// `ln(Sigma_max)`: the fixed upper soft bound of every log-variance (appendix A.3).
    pub log_var_max: f32,
    /// Initial lower soft bound of every log-variance.
    pub log_var_min: f32,
    /// Learn the lower bound as MOPO does (loss term `bound_loss_weight * -sum(min)`); with a
    /// fixed `log_var_max` it is held at least one nat under it (docs/decisions.md).
    pub learn_log_var_min: bool,
    /// Learn the upper bound too (loss term `bound_loss_weight * sum(max)`), starting from
    /// `log_var_max`: MOPO's and OfflineRL-Kit's ensemble members do; EMO's `Sigma_max` is a
    /// fixed bound (appendix A.3), so off by default.
    #[serde(default)]
    pub learn_log_var_max: bool,
    /// Weight of the bound term.
    pub bound_loss_weight: f32,
    /// Weight decay `wd * 0.5 * sum W^2` of each layer: one per hidden layer, then the heads'.
    pub weight_decay: Vec<f32>,
    /// How the training objective reduces equation 2 over the `d + 1` outputs (left out of a
    /// written config when it is the default, so older identities still match).
    #[serde(default, skip_serializing_if = "NllReduction::is_sum")]
    pub nll_reduction: NllReduction,
}

/// The reduction of equation 2 over the outputs in the training objective. Only the balance
/// against the weight decay and the bound term changes (Adam does not see a common scale):
/// `mean` makes both `(d + 1) / 2` times stronger relative to the fit, 9 times at halfcheetah
/// shapes. The reported holdout NLL is always equation 2 as written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NllReduction {
    /// `0.5 * sum_i (lv_i + (mu_i - y_i)^2 / exp(lv_i))`: equation 2 of the paper.
    #[default]
    Sum,
    /// `mean_i (lv_i + (mu_i - y_i)^2 / exp(lv_i))`: MOPO's and OfflineRL-Kit's code (the
    /// weight decays of their recipe are set for this scale).
    Mean,
}

impl NllReduction {
    /// Whether this is the paper's reduction.
    pub fn is_sum(&self) -> bool {
        *self == NllReduction::Sum
    }

    /// The factor on equation 2 as written, for `outputs` outputs.
    pub fn factor(self, outputs: usize) -> f64 {
        match self {
            NllReduction::Sum => 1.0,
            NllReduction::Mean => 2.0 / outputs.max(1) as f64,
        }
    }
}

/// Warm-up: NLL on D (equation 2) with a holdout split and early stopping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WarmUpConfig {
    /// Learning rate of Adam.
    pub lr: f64,
    /// Batch size.
    pub batch_size: usize,
    /// Holdout share of the rows ...
    pub holdout_fraction: f64,
    /// ... but at most this many rows.
    pub holdout_max: usize,
    /// Stop after this many epochs without a relative improvement of the holdout MSE ...
    pub patience: usize,
    /// ... of at least this much.
    pub min_improvement: f64,
    /// K1, in epochs: the most the warm-up runs.
    pub max_epochs: usize,
}

/// Regularisation: `L1 + alpha * L2` (equations 3, 4) on D and model rollouts (algorithm 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegulariseConfig {
    /// K2: gradient steps.
    pub iterations: usize,
    /// alpha.
    pub alpha: f32,
    /// Learning rate of Adam (a fresh optimiser).
    pub lr: f64,
    /// Rows of D per step (for L1).
    pub batch_size: usize,
    /// Rollout inputs per step (for L2).
    pub rollout_batch_size: usize,
    /// b: rollouts started per refresh of the pool.
    pub rollout_starts: usize,
    /// h: rollout horizon.
    pub horizon: usize,
    /// Regenerate the rollout pool with the current model every this many steps.
    pub refresh_every: usize,
    /// Which parameters L2 trains.
    pub entropy_gradient: EntropyGradient,
    /// Log metrics every this many steps.
    pub log_every: usize,
    /// Weight of the mean anchor `L3` ([`crate::model::loss::mean_anchor`]; not in the paper,
    /// docs/decisions.md): on the rollout inputs, the mean is held at the warm-up model's, so
    /// `L2` raises the variance away from D without moving the predicted next state and reward.
    /// 0 (the default) is the paper's equation 4.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub mean_anchor: f32,
}

/// The pessimistic MDP written into the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MdpConfig {
    /// `u(s, a)`: `trace` or `det`.
    pub penalty: PenaltyKind,
    /// lambda.
    pub lambda: f32,
    /// What the last output means.
    pub reward: RewardMode,
    /// `halfcheetah`, `hopper`, `walker2d`, or `""` (written so in TOML) for a generic task.
    #[serde(with = "task_name")]
    pub task: Option<Task>,
    /// Generic tasks: a state component this large ends a rollout.
    pub generic_max_abs: f32,
}

/// The diagnostics of tables 4 and 5.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiagnosticsConfig {
    /// Samples of D, and rollout starts.
    pub samples: usize,
}

/// SAC (docs/reference.md section 6: the MOPO family's settings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden widths of the actor and of each critic (ReLU).
    pub hidden: Vec<usize>,
    /// Adam learning rate of the actor.
    pub actor_lr: f64,
    /// Adam learning rate of the critics.
    pub critic_lr: f64,
    /// Adam learning rate of `log alpha`.
    pub alpha_lr: f64,
    /// Discount.
    pub gamma: f64,
    /// Target network update rate.
    pub tau: f64,
    /// Batch size of an update.
    pub batch_size: usize,
    /// The entropy weight alpha at the start.
    pub initial_alpha: f64,
    /// Tune alpha towards the target entropy (else it stays at `initial_alpha`).
    pub auto_alpha: bool,
    /// Target entropy per action dimension: the target is `-target_entropy_scale * |A|`.
    pub target_entropy_scale: f64,
    /// Clamp of the actor's log-std, low end.
    pub log_std_min: f32,
    /// ... and high end.
    pub log_std_max: f32,
    /// The entropy weight used in the losses is `min(alpha, max_alpha)` (OfflineRL-Kit clamps
    /// it to 1); none: unclamped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_alpha: Option<f64>,
    /// The actor's learning rate over the policy epochs.
    #[serde(default)]
    pub actor_lr_schedule: LrSchedule,
}

/// How a learning rate changes over the epochs of policy learning.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LrSchedule {
    /// The configured rate throughout.
    #[default]
    Constant,
    /// `lr * (1 + cos(pi * epoch / epochs)) / 2` after each epoch, down to 0 at the last
    /// (PyTorch's `CosineAnnealingLR(optimiser, epochs)`, as OfflineRL-Kit's MOPO runs).
    Cosine,
}

impl LrSchedule {
    /// The rate for epoch `epoch` (0-based: the rate the epoch's updates use) of `epochs`.
    pub fn rate(self, base: f64, epoch: usize, epochs: usize) -> f64 {
        match self {
            LrSchedule::Constant => base,
            LrSchedule::Cosine => {
                let t = epoch.min(epochs) as f64 / epochs.max(1) as f64;
                base * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
            }
        }
    }
}

/// Algorithm 5: SAC in the pessimistic MDP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    /// Epochs of `steps_per_epoch` SAC updates.
    pub epochs: usize,
    /// SAC updates per epoch.
    pub steps_per_epoch: usize,
    /// A round of model rollouts every this many updates.
    pub rollout_every: usize,
    /// b: start states drawn from D per round.
    pub rollout_starts: usize,
    /// h: rollout horizon.
    pub horizon: usize,
    /// Rounds of rollouts the model buffer keeps (the retention window).
    pub retain_rounds: usize,
    /// Share of each batch drawn from D instead of the model buffer (paper 0, MOPO 0.05).
    pub real_ratio: f64,
    /// Sample the next state from the Gaussian instead of taking its mean.
    pub stochastic_model: bool,
    /// Evaluate the deterministic policy in the real environment every this many epochs.
    pub eval_every: usize,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Evaluations averaged into the reported score (the last ones).
    pub score_last: usize,
    /// Save a checkpoint every this many epochs.
    pub checkpoint_every: usize,
    /// The arithmetic of the rollouts' forward passes (the model's and the policy's; training
    /// steps are always f32). Left out of a written config when it is the default, so older
    /// identities still match.
    #[serde(default, skip_serializing_if = "Precision::is_f32")]
    pub rollout_precision: Precision,
    /// The data's box: a predicted next state outside D's range of states (per dimension,
    /// widened by `data_box_margin`) stops its rollout and is not stored, as a blow-up is not.
    /// Off (the default): only the task's own guard. The model is fitted only inside that
    /// range; a sharp model is confidently wrong outside it (docs/decisions.md, "The data's
    /// box").
    #[serde(default, skip_serializing_if = "is_false")]
    pub data_box: bool,
    /// How far the data's box reaches past D's range, in ranges on each side (0: D's own
    /// range). Only with `data_box`.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub data_box_margin: f32,
    /// A step out of the data's box ends its branch as a terminal state (stored with
    /// `done`: nothing is worth anything after it, as after a fall), where without it the step
    /// is cut (not stored, and the value after it is not learnt from). MOReL's HALT state, with
    /// `r - lambda u` on the step that leaves. Only with `data_box`.
    #[serde(default, skip_serializing_if = "is_false")]
    pub data_box_ends: bool,
    /// Behaviour cloning in the actor's loss (not in the paper; TD3+BC's term, docs/decisions.md,
    /// "An actor kept near D's actions"): `bc_weight * mean|Q| * mean (pi(s) - a_D)^2` over the
    /// batch's rows from D and their action dimensions, `pi(s)` the deterministic action
    /// `mid + half tanh(mu(s))` and `mean|Q|` the actor's own batch's, held fixed in the step. 0 (the default): SAC's loss alone. TD3+BC's `alpha = 2.5` is
    /// `bc_weight = 0.4`. Needs rows from D (`real_ratio > 0`).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub bc_weight: f32,
    /// Which of D's rows behaviour cloning clones: those of the best `bc_best_episodes` share
    /// of D's episodes, ranked by return (1, the default: every row). A replay buffer's
    /// episodes run from a learner's first falls to its best walks, and cloning them all pulls
    /// the actor to their average (docs/decisions.md, "An actor kept near D's actions"). The
    /// critics still learn from every row. In (0, 1]; below 1 only with `bc_weight > 0`.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub bc_best_episodes: f32,
}

fn one() -> f32 {
    1.0
}

fn is_one(x: &f32) -> bool {
    *x == 1.0
}

fn is_false(b: &bool) -> bool {
    !*b
}

/// Whether an optional weight is off (serde's skip rule: a field that is 0 is left out, so
/// configs and stamps written before the field existed stay the same).
pub(crate) fn is_zero(x: &f32) -> bool {
    *x == 0.0
}

/// The arithmetic of a forward pass (docs/training.md, "Precision").
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// f32 throughout: the same numbers as the training steps' forward pass.
    #[default]
    F32,
    /// Weights and inputs rounded to bf16, products summed in f32 (the AMX tiles where the CPU
    /// has them, else gemm on the rounded values): about 3.5x faster matmuls on such a CPU,
    /// outputs within about 0.5 % of f32's scale.
    Bf16,
}

impl Precision {
    /// Whether this is f32.
    pub fn is_f32(&self) -> bool {
        *self == Precision::F32
    }
}

/// Algorithm 4 (`emo-informed`): the regularisation explores with the current policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InformedConfig {
    /// Alternations of K3 model steps and K4 policy epochs, after which policy training goes
    /// on in the final model for the rest of `policy.epochs`.
    pub rounds: usize,
    /// K3: regularisation steps per round.
    pub model_steps: usize,
    /// K4: policy epochs per round.
    pub policy_epochs: usize,
}

/// The `mopo` baseline: an ensemble of Gaussian networks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnsembleConfig {
    /// Members trained (MOPO: 7).
    pub members: usize,
    /// Members kept by holdout MSE (MOPO: 5).
    pub elites: usize,
    /// lambda of MOPO's penalty `max_k ||sigma_k||`.
    pub lambda: f32,
    /// Which members the penalty's `max_k` runs over.
    #[serde(default)]
    pub penalty_members: PenaltyMembers,
    /// h of the `mopo` policy stage, where it differs from `policy.horizon` (the MOPO family's
    /// per-dataset rollout length).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<usize>,
    /// When the members' warm-up stops (left out of a written config when it is the default,
    /// so configs and checkpoint identities written before it existed still match).
    #[serde(default, skip_serializing_if = "EnsembleStopping::is_member")]
    pub stopping: EnsembleStopping,
}

/// When an ensemble's warm-up stops (`warm_up.patience`, `min_improvement` and `max_epochs`
/// apply to both rules).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EnsembleStopping {
    /// Each member is trained and early-stopped on its own, one after the other (MOPO's rule
    /// for one network).
    #[default]
    Member,
    /// The members train together, epoch by epoch, each keeping its own best snapshot, and stop
    /// when no member has improved for `patience` epochs (OfflineRL-Kit's
    /// `EnsembleDynamics.train`): on halfcheetah-medium this trains ten times longer.
    Joint,
}

impl EnsembleStopping {
    /// Whether this is the default, member-by-member rule.
    pub fn is_member(&self) -> bool {
        *self == EnsembleStopping::Member
    }
}

/// The members of MOPO's `max_k u_k`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PenaltyMembers {
    /// The elites (the members the next state is drawn from).
    #[default]
    Elites,
    /// Every trained member (OfflineRL-Kit: `np.amax` over the whole ensemble's outputs).
    All,
}

/// Online SAC on a real environment (the Pendulum check, and `collect`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OnlineConfig {
    /// Environment steps in all.
    pub steps: usize,
    /// Uniformly random actions for this many first steps.
    pub start_steps: usize,
    /// No updates before this many steps.
    pub update_after: usize,
    /// Updates per environment step.
    pub updates_per_step: usize,
    /// Replay buffer capacity.
    pub buffer_size: usize,
    /// Evaluate the deterministic policy every this many steps.
    pub eval_every: usize,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
}

impl OnlineConfig {
    /// Settings for `env` that this machine can afford: Pendulum learns in a few thousand steps,
    /// the MuJoCo tasks get SAC's usual schedule with the step budget left to the caller.
    pub fn for_env(env: &str, steps: usize) -> OnlineConfig {
        let pendulum = env.starts_with("Pendulum");
        OnlineConfig {
            steps,
            start_steps: if pendulum { 1000 } else { 10_000 },
            update_after: if pendulum { 500 } else { 5_000 },
            updates_per_step: 1,
            buffer_size: 1_000_000,
            eval_every: if pendulum { 1000 } else { 10_000 },
            eval_episodes: if pendulum { 5 } else { 3 },
        }
    }
}

/// A whole dynamics-model run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// The seed of everything random in the run.
    pub seed: u64,
    /// Threads for independent work: how many members of a jointly trained ensemble train at
    /// once, one core each, and, from 2, the twin critics of each SAC update fitted side by
    /// side (the same members and agent either way). candle's own operations run on one thread
    /// ([`ModelConfig::apply_threads`]).
    pub threads: usize,
    /// The network.
    pub network: NetworkConfig,
    /// Phase 1.
    pub warm_up: WarmUpConfig,
    /// Phase 2.
    pub regularise: RegulariseConfig,
    /// The MDP written into the file.
    pub mdp: MdpConfig,
    /// Tables 4 and 5.
    pub diagnostics: DiagnosticsConfig,
    /// SAC.
    pub sac: SacConfig,
    /// Algorithm 5.
    pub policy: PolicyConfig,
    /// Algorithm 4 (`emo-informed`).
    pub informed: InformedConfig,
    /// The `mopo` baseline.
    pub ensemble: EnsembleConfig,
}

/// The presets shipped in `emo-train/presets/`, compiled in so the binary needs no files.
pub const PRESETS: &[(&str, &str)] = &[
    ("default", include_str!("../presets/default.toml")),
    ("quickstart", include_str!("../presets/quickstart.toml")),
    ("halfcheetah-random", include_str!("../presets/halfcheetah-random.toml")),
    ("halfcheetah-medium", include_str!("../presets/halfcheetah-medium.toml")),
    ("halfcheetah-medium-replay", include_str!("../presets/halfcheetah-medium-replay.toml")),
    ("halfcheetah-medium-expert", include_str!("../presets/halfcheetah-medium-expert.toml")),
    ("hopper-random", include_str!("../presets/hopper-random.toml")),
    ("hopper-medium", include_str!("../presets/hopper-medium.toml")),
    ("hopper-medium-replay", include_str!("../presets/hopper-medium-replay.toml")),
    ("hopper-medium-expert", include_str!("../presets/hopper-medium-expert.toml")),
    ("walker2d-random", include_str!("../presets/walker2d-random.toml")),
    ("walker2d-medium", include_str!("../presets/walker2d-medium.toml")),
    ("walker2d-medium-replay", include_str!("../presets/walker2d-medium-replay.toml")),
    ("walker2d-medium-expert", include_str!("../presets/walker2d-medium-expert.toml")),
];

/// The method presets in `emo-train/presets/methods/`: what a method of the pipeline does
/// differently from the dataset's preset, layered over it (and under the user's `--config`).
/// `mopo` is OfflineRL-Kit's MOPO recipe.
pub const METHOD_PRESETS: &[(&str, &str)] =
    &[("mopo", include_str!("../presets/methods/mopo.toml"))];

impl ModelConfig {
    /// The `default` preset: the MOPO-family recipe on the paper's network.
    pub fn default_preset() -> ModelConfig {
        // The shipped default preset is tested to parse (config::tests).
        Self::preset("default")
            .unwrap_or_else(|e| panic!("the built-in default preset is broken: {e}"))
    }

    /// A shipped preset by name. A preset is a partial TOML layered over `default`.
    pub fn preset(name: &str) -> Result<ModelConfig, ConfigError> {
        let text = PRESETS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t).ok_or_else(|| {
            ConfigError::UnknownPreset {
                name: name.into(),
                available: PRESETS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
            }
        })?;
        let base = if name == "default" {
            toml::Table::new()
        } else {
            parse_table("preset default", PRESETS[0].1)?
        };
        let mut merged = base;
        merge(&mut merged, parse_table(&format!("preset {name}"), text)?);
        from_table(&format!("preset {name}"), merged)
    }

    /// `base` with the keys of a TOML file layered over it.
    pub fn with_file(self, path: &Path) -> Result<ModelConfig, ConfigError> {
        let (shown, text) = read_config_file(path)?;
        self.with_toml(&shown, &text)
    }

    /// `self` with the keys of `text` (named `source` in errors) layered over it.
    pub fn with_toml(self, source: &str, text: &str) -> Result<ModelConfig, ConfigError> {
        let mut merged = toml::Table::try_from(&self).map_err(|e| ConfigError::Invalid {
            key: "config",
            value: e.to_string(),
            reason: "cannot be represented as TOML",
        })?;
        merge(&mut merged, parse_table(source, text)?);
        from_table(source, merged)
    }

    /// `self` with the method preset `name` layered over it (see [`METHOD_PRESETS`]).
    pub fn with_method_preset(self, name: &str) -> Result<ModelConfig, ConfigError> {
        match METHOD_PRESETS.iter().find(|(n, _)| *n == name) {
            Some((_, text)) => self.with_toml(&format!("method preset {name}"), text),
            None => Ok(self),
        }
    }

    /// The part of the config the dynamics model depends on (seed, network, warm-up,
    /// regularisation, the MDP written into the file, diagnostics), as TOML: what a kept model
    /// stage must match. SAC and policy settings may change without retraining the model.
    pub fn model_identity(&self) -> String {
        #[derive(Serialize)]
        struct ModelPart<'a> {
            seed: u64,
            network: &'a NetworkConfig,
            warm_up: &'a WarmUpConfig,
            regularise: &'a RegulariseConfig,
            mdp: &'a MdpConfig,
            diagnostics: &'a DiagnosticsConfig,
        }
        let part = ModelPart {
            seed: self.seed,
            network: &self.network,
            warm_up: &self.warm_up,
            regularise: &self.regularise,
            mdp: &self.mdp,
            diagnostics: &self.diagnostics,
        };
        // Plain TOML values, as `to_toml`.
        toml::to_string(&part).unwrap_or_else(|e| format!("# not serialisable: {e}\n"))
    }

    /// The config a checkpoint must match to be resumed: this one without the warm-up's epoch
    /// cap, which only says where a warm-up stops (never how an epoch is trained), so a killed
    /// run can continue under a larger or smaller `warm_up.max_epochs`. Finished member files
    /// keep the cap in their recipe: a member that stopped at the cap is not the one a larger
    /// cap would give.
    pub fn without_epoch_cap(&self) -> ModelConfig {
        let mut c = self.clone();
        c.warm_up.max_epochs = 0; // masked, not a value any run trains with
        c
    }

    /// The config as TOML, as saved beside a run's outputs.
    pub fn to_toml(&self) -> String {
        // Every field is a plain TOML value, so serialisation cannot fail.
        toml::to_string(self).unwrap_or_else(|e| format!("# config could not be serialised: {e}\n"))
    }

    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let invalid = |key, value: String, reason| Err(ConfigError::Invalid { key, value, reason });
        let n = &self.network;
        if n.hidden.is_empty()
            || n.hidden.iter().any(|&w| w == 0 || w > emo_core::limits::MAX_WIDTH)
        {
            return invalid(
                "network.hidden",
                format!("{:?}", n.hidden),
                "needs 1 to 8 layers of 1 to 512 units",
            );
        }
        if n.hidden.len() > emo_core::limits::MAX_LAYERS {
            return invalid(
                "network.hidden",
                format!("{:?}", n.hidden),
                "needs 1 to 8 layers of 1 to 512 units",
            );
        }
        if n.weight_decay.len() != n.hidden.len() + 1 {
            return invalid(
                "network.weight_decay",
                format!("{:?}", n.weight_decay),
                "needs one value per hidden layer plus one for the heads",
            );
        }
        if !(n.log_var_min.is_finite() && n.log_var_max.is_finite())
            || n.log_var_min >= n.log_var_max
        {
            return invalid(
                "network.log_var_min",
                n.log_var_min.to_string(),
                "must be finite and below network.log_var_max",
            );
        }
        // One output at least: the widest models are checked where their size is known.
        self.check_log_var_bounds(1)?;
        let w = &self.warm_up;
        if let Some(key) = first_zero(&[
            ("warm_up.batch_size", w.batch_size),
            ("warm_up.max_epochs", w.max_epochs),
        ]) {
            return invalid(key, "0".into(), "must be > 0");
        }
        if !(0.0..1.0).contains(&w.holdout_fraction) {
            let f = w.holdout_fraction.to_string();
            return invalid("warm_up.holdout_fraction", f, "must be in [0, 1)");
        }
        let r = &self.regularise;
        if let Some(key) = first_zero(&[
            ("regularise.batch_size", r.batch_size),
            ("regularise.rollout_batch_size", r.rollout_batch_size),
            ("regularise.rollout_starts", r.rollout_starts),
            ("regularise.horizon", r.horizon),
            ("regularise.refresh_every", r.refresh_every),
            ("regularise.log_every", r.log_every),
        ]) {
            return invalid(key, "0".into(), "must be > 0");
        }
        if !r.alpha.is_finite() || r.alpha < 0.0 {
            return invalid("regularise.alpha", r.alpha.to_string(), "must be >= 0");
        }
        if !r.mean_anchor.is_finite() || r.mean_anchor < 0.0 {
            return invalid("regularise.mean_anchor", r.mean_anchor.to_string(), "must be >= 0");
        }
        if r.mean_anchor > 0.0 && r.entropy_gradient == EntropyGradient::HeadOnly {
            return invalid(
                "regularise.mean_anchor",
                r.mean_anchor.to_string(),
                "holds the mean against the trunk's share of L2, which entropy_gradient = \"head-only\" already keeps out: use one or the other",
            );
        }
        if !self.mdp.lambda.is_finite() || self.mdp.lambda < 0.0 {
            return invalid("mdp.lambda", self.mdp.lambda.to_string(), "must be >= 0");
        }
        if self.mdp.reward == RewardMode::Known && self.mdp.task.is_none() {
            return invalid("mdp.reward", "known".into(), "needs mdp.task");
        }
        let s = &self.sac;
        if s.hidden.is_empty()
            || s.hidden.iter().any(|&w| w == 0 || w > emo_core::limits::MAX_WIDTH)
            || s.hidden.len() > emo_core::limits::MAX_LAYERS
        {
            return invalid(
                "sac.hidden",
                format!("{:?}", s.hidden),
                "needs 1 to 8 layers of 1 to 512 units (the .emo policy's limits)",
            );
        }
        if s.batch_size == 0 {
            return invalid("sac.batch_size", "0".into(), "must be > 0");
        }
        if !(0.0..=1.0).contains(&s.gamma) {
            return invalid("sac.gamma", s.gamma.to_string(), "must be in [0, 1]");
        }
        // tau = 0 would never move the target critics from their initial weights.
        if !(s.tau > 0.0 && s.tau <= 1.0) {
            return invalid("sac.tau", s.tau.to_string(), "must be in (0, 1]");
        }
        if !(s.initial_alpha.is_finite() && s.initial_alpha > 0.0) {
            let v = s.initial_alpha.to_string();
            return invalid("sac.initial_alpha", v, "must be finite and > 0");
        }
        if !(s.log_std_min.is_finite()
            && s.log_std_max.is_finite()
            && s.log_std_min < s.log_std_max)
        {
            let v = s.log_std_min.to_string();
            return invalid("sac.log_std_min", v, "must be finite and below sac.log_std_max");
        }
        let p = &self.policy;
        if let Some(key) = first_zero(&[
            ("policy.epochs", p.epochs),
            ("policy.steps_per_epoch", p.steps_per_epoch),
            ("policy.rollout_every", p.rollout_every),
            ("policy.rollout_starts", p.rollout_starts),
            ("policy.horizon", p.horizon),
            ("policy.retain_rounds", p.retain_rounds),
            ("policy.eval_every", p.eval_every),
            ("policy.eval_episodes", p.eval_episodes),
            ("policy.score_last", p.score_last),
            ("policy.checkpoint_every", p.checkpoint_every),
        ]) {
            return invalid(key, "0".into(), "must be > 0");
        }
        // The model buffer holds retain_rounds rounds of rollout_starts x horizon rows.
        let rows =
            p.retain_rounds.checked_mul(p.rollout_starts).and_then(|r| r.checked_mul(p.horizon));
        if rows.is_none_or(|r| r > MAX_MODEL_BUFFER_ROWS) {
            let count = rows.map_or("past usize".to_string(), |r| r.to_string());
            return invalid(
                "policy.retain_rounds",
                format!("{} ({count} model rows with rollout_starts and horizon)", p.retain_rounds),
                "keeps retain_rounds * rollout_starts * horizon model rows: at most 100,000,000",
            );
        }
        let i = &self.informed;
        if let Some(key) = first_zero(&[
            ("informed.rounds", i.rounds),
            ("informed.model_steps", i.model_steps),
            ("informed.policy_epochs", i.policy_epochs),
        ]) {
            return invalid(key, "0".into(), "must be > 0");
        }
        if !(0.0..=1.0).contains(&p.real_ratio) {
            return invalid("policy.real_ratio", p.real_ratio.to_string(), "must be in [0, 1]");
        }
        let m = p.data_box_margin;
        if !(m.is_finite() && m >= 0.0) {
            return invalid("policy.data_box_margin", m.to_string(), "must be finite and >= 0");
        }
        if m > 0.0 && !p.data_box {
            return Err(margin_without_box(m.to_string()));
        }
        if !(p.bc_weight.is_finite() && p.bc_weight >= 0.0) {
            return invalid("policy.bc_weight", p.bc_weight.to_string(), "must be finite and >= 0");
        }
        if p.bc_weight > 0.0 && (p.real_ratio * self.sac.batch_size as f64).round() < 1.0 {
            return invalid(
                "policy.bc_weight",
                p.bc_weight.to_string(),
                "clones D's actions, but no batch row comes from D: set policy.real_ratio so that \
                 real_ratio * sac.batch_size >= 0.5",
            );
        }
        let share = p.bc_best_episodes;
        if !crate::policy::cloning::is_episode_share(share) {
            return invalid("policy.bc_best_episodes", share.to_string(), "must be in (0, 1]");
        }
        if share < 1.0 && p.bc_weight == 0.0 {
            return invalid(
                "policy.bc_best_episodes",
                share.to_string(),
                "chooses the rows behaviour cloning clones, but policy.bc_weight is 0: set it",
            );
        }
        if p.data_box_ends && !p.data_box {
            return invalid(
                "policy.data_box_ends",
                "true".into(),
                "ends branches at the data's box, which is off: set policy.data_box = true",
            );
        }
        let e = &self.ensemble;
        if e.members == 0
            || e.elites == 0
            || e.elites > e.members
            || !e.lambda.is_finite()
            || e.lambda < 0.0
        {
            return invalid(
                "ensemble",
                format!("{e:?}"),
                "needs 1 <= elites <= members and lambda >= 0",
            );
        }
        if self.ensemble.horizon == Some(0) {
            return invalid("ensemble.horizon", "0".into(), "must be >= 1");
        }
        if s.max_alpha.is_some_and(|m| !(m.is_finite() && m > 0.0)) {
            return invalid("sac.max_alpha", format!("{:?}", s.max_alpha), "must be > 0");
        }
        if self.threads == 0 {
            return invalid("threads", "0".into(), "must be >= 1");
        }
        self.validate_rates()
    }

    /// The learning rates, the stopping rule and the other real numbers `validate` does not
    /// range itself: TOML takes `nan` and `inf`, and a rate of 0 or below, a patience of 0 or a
    /// required improvement of 100 % would each run to the end and hand back an untrained or
    /// silently unchanged network (or fail later, naming no setting).
    fn validate_rates(&self) -> Result<(), ConfigError> {
        let invalid = |key, value: String, reason| Err(ConfigError::Invalid { key, value, reason });
        let (w, r, s) = (&self.warm_up, &self.regularise, &self.sac);
        for (key, v) in [
            ("warm_up.lr", w.lr),
            ("regularise.lr", r.lr),
            ("sac.actor_lr", s.actor_lr),
            ("sac.critic_lr", s.critic_lr),
            ("sac.alpha_lr", s.alpha_lr),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return invalid(key, v.to_string(), "must be finite and > 0");
            }
        }
        if w.patience == 0 {
            return invalid(
                "warm_up.patience",
                "0".into(),
                "must be > 0 (with 0 the warm-up would stop before its first epoch and export the \
                 untrained network; to train exactly max_epochs, set a patience of max_epochs)",
            );
        }
        if !(w.min_improvement.is_finite() && w.min_improvement < 1.0) {
            return invalid(
                "warm_up.min_improvement",
                w.min_improvement.to_string(),
                "must be finite and < 1 (a relative share: 0.01 is 1 %; no epoch can improve the \
                 holdout MSE by 100 % or more)",
            );
        }
        if !s.target_entropy_scale.is_finite() {
            let v = s.target_entropy_scale.to_string();
            return invalid("sac.target_entropy_scale", v, "must be finite");
        }
        let n = &self.network;
        if !(n.bound_loss_weight.is_finite() && n.bound_loss_weight >= 0.0) {
            let v = n.bound_loss_weight.to_string();
            return invalid("network.bound_loss_weight", v, "must be finite and >= 0");
        }
        if n.weight_decay.iter().any(|d| !(d.is_finite() && *d >= 0.0)) {
            let v = format!("{:?}", n.weight_decay);
            return invalid("network.weight_decay", v, "every value must be finite and >= 0");
        }
        let m = self.mdp.generic_max_abs;
        if !(m.is_finite() && m > 0.0) {
            return invalid("mdp.generic_max_abs", m.to_string(), "must be finite and > 0");
        }
        if self.diagnostics.samples == 0 {
            return invalid("diagnostics.samples", "0".into(), "must be > 0");
        }
        Ok(())
    }

    /// Sets `RAYON_NUM_THREADS` to 1 unless the user set it: candle's operations run on one
    /// thread each, and `threads` is spent on work that is independent (the members of a jointly
    /// trained ensemble). candle reads the variable once, at its first parallel op, and without
    /// it re-parses /proc/cpuinfo on every CPU matmul (toolchain notes): every command calls
    /// this before any tensor exists. Why not candle's own threads: at these sizes 2 were no
    /// faster than 1, and with them two members training side by side ran on one core's worth
    /// (0.66x the wall clock of one thread with them off, 1.11x with them on: docs/training.md).
    pub fn apply_threads(&self) {
        if std::env::var_os("RAYON_NUM_THREADS").is_none() {
            std::env::set_var("RAYON_NUM_THREADS", "1");
        }
    }

    /// Checks that the log-variance bounds keep the penalty finite for a model of `out_dim`
    /// outputs (`obs_dim + 1`): emo-core refuses a file whose `u(s, a)` could overflow f32
    /// (docs/format.md), so a config that would train one is refused before training.
    pub fn check_log_var_bounds(&self, out_dim: usize) -> Result<(), ConfigError> {
        let n = &self.network;
        let (min, max) = (vec![n.log_var_min; out_dim], vec![n.log_var_max; out_dim]);
        if emo_core::validate::log_var_bounds_ok(self.mdp.penalty, &min, &max) {
            return Ok(());
        }
        Err(ConfigError::Invalid {
            key: "network.log_var_max",
            value: format!(
                "{} (with {out_dim} outputs and the {:?} penalty)",
                n.log_var_max, self.mdp.penalty
            ),
            reason: "lets u(s, a) overflow f32: lower it (docs/format.md gives the rule)",
        })
    }

    /// The task, if any.
    pub fn task(&self) -> Option<Task> {
        self.mdp.task
    }

    /// The task whose reward formula the model's last output feeds, where the reward is known.
    pub fn known_reward_task(&self) -> Option<Task> {
        if self.mdp.reward == RewardMode::Known {
            self.mdp.task
        } else {
            None
        }
    }

    /// The config `collect` trains its behaviour SAC with: the default preset with online SAC's
    /// own learning rates (Haarnoja et al. 2018, 3e-4 for every part); the offline preset's
    /// slower actor rate is MOPO's choice for model data.
    pub fn collect_preset() -> ModelConfig {
        let mut cfg = ModelConfig::default_preset();
        (cfg.sac.actor_lr, cfg.sac.alpha_lr) = (3e-4, 3e-4);
        cfg
    }
}

/// `mdp.task` in TOML: a task's name, or `""` for a generic task (the form configs have always
/// had, so existing files still read).
mod task_name {
    use emo_core::Task;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(task: &Option<Task>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(task.map_or("", Task::name))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Task>, D::Error> {
        let name = String::deserialize(d)?;
        if name.is_empty() {
            return Ok(None);
        }
        Task::from_name(&name).map(Some).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "mdp.task {name:?}: must be halfcheetah, hopper, walker2d or empty"
            ))
        })
    }
}

/// Which config a run uses: a preset, a TOML file over it, a seed over both. The same flags on
/// every command that trains (`--preset`, `--config`, `--seed`).
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct ConfigChoice {
    /// A shipped preset (default: the one named in the dataset's file name, else `default`).
    #[arg(long)]
    pub preset: Option<String>,
    /// A TOML file of config values, layered over the preset.
    #[arg(long = "config")]
    pub file: Option<PathBuf>,
    /// Overrides the config's seed.
    #[arg(long)]
    pub seed: Option<u64>,
}

impl ConfigChoice {
    /// The resolved config of a run on `dataset`: the preset (given, or [`preset_for`] the
    /// dataset's file name), the file over it, the seed over both.
    pub fn resolve(&self, dataset: &Path) -> Result<ModelConfig, ConfigError> {
        self.resolve_for(dataset, None)
    }

    /// As [`ConfigChoice::resolve`], with the method preset `method` (where there is one)
    /// between the preset and the file.
    pub fn resolve_for(
        &self,
        dataset: &Path,
        method: Option<&str>,
    ) -> Result<ModelConfig, ConfigError> {
        let file = self.file.as_deref().map(read_config_file).transpose()?;
        self.resolve_with(dataset, method, file.as_ref().map(|(n, t)| (n.as_str(), t.as_str())))
    }

    /// As [`ConfigChoice::resolve_for`] with the file's text given, `(its name in errors,
    /// text)`, instead of read from `self.file` (a sweep checks each cell's config before it
    /// writes any). The one place the layers' order is written: the preset, the method preset,
    /// the file, the seed.
    pub fn resolve_with(
        &self,
        dataset: &Path,
        method: Option<&str>,
        file: Option<(&str, &str)>,
    ) -> Result<ModelConfig, ConfigError> {
        let preset = self.preset.clone().unwrap_or_else(|| preset_for(dataset).to_string());
        let mut cfg = ModelConfig::preset(&preset)?;
        if let Some(method) = method {
            cfg = cfg.with_method_preset(method)?;
        }
        if let Some((source, text)) = file {
            cfg = cfg.with_toml(source, text)?;
        }
        if let Some(seed) = self.seed {
            cfg.seed = seed;
        }
        Ok(cfg)
    }
}

/// A config file's name as errors show it, and its text.
fn read_config_file(path: &Path) -> Result<(String, String), ConfigError> {
    let shown = path.display().to_string();
    match std::fs::read_to_string(path) {
        Ok(text) => Ok((shown, text)),
        Err(source) => Err(ConfigError::Read { path: shown, source }),
    }
}

/// The preset whose name the dataset's file name contains (the longest such), else `default`.
pub fn preset_for(dataset: &Path) -> &'static str {
    let name = dataset.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
    PRESETS
        .iter()
        .map(|(n, _)| *n)
        .filter(|n| n.contains('-') && name.contains(n))
        .max_by_key(|n| n.len())
        .unwrap_or("default")
}

fn parse_table(path: &str, text: &str) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>().map_err(|source| ConfigError::Parse { path: path.into(), source })
}

/// The refusal of a `policy.data_box_margin` of `value` with the data's box off (in a config's
/// values, or in a file that does not name the box).
fn margin_without_box(value: String) -> ConfigError {
    ConfigError::Invalid {
        key: "policy.data_box_margin",
        value,
        reason: "widens the data's box, which is off: set policy.data_box = true",
    }
}

fn from_table(path: &str, table: toml::Table) -> Result<ModelConfig, ConfigError> {
    // A margin named where nothing names the box meant a box (before session 9 the margin
    // alone switched it on), even a margin of 0, which `validate` cannot tell from the
    // default. A box switched off by name with a margin > 0 is `validate`'s refusal.
    let policy = table.get("policy").and_then(toml::Value::as_table);
    let margin = policy.and_then(|p| p.get("data_box_margin"));
    let named = policy.is_some_and(|p| p.contains_key("data_box"));
    if let (Some(m), false) = (margin, named) {
        return Err(margin_without_box(m.to_string()));
    }
    let cfg: ModelConfig =
        table.try_into().map_err(|source| ConfigError::Parse { path: path.into(), source })?;
    cfg.validate()?;
    Ok(cfg)
}

/// Layers `over` onto `base`, table by table.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_parses_and_validates() {
        for (method, _) in METHOD_PRESETS {
            for (name, _) in PRESETS {
                ModelConfig::preset(name)
                    .and_then(|c| c.with_method_preset(method))
                    .unwrap_or_else(|e| panic!("{name} + {method}: {e}"));
            }
        }
        for (name, _) in PRESETS {
            let cfg = ModelConfig::preset(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            if name.contains('-') {
                let task = name.split('-').next().unwrap();
                assert_eq!(cfg.mdp.task.map(emo_core::Task::name), Some(task), "{name}");
            }
        }
    }

    #[test]
    fn a_file_overrides_single_keys_and_unknown_keys_are_refused() {
        let dir = std::env::temp_dir().join(format!("emo-config-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("c.toml");
        std::fs::write(&f, "seed = 9\n[regularise]\nalpha = 0.5\n").unwrap();
        let cfg = ModelConfig::default_preset().with_file(&f).unwrap();
        assert_eq!((cfg.seed, cfg.regularise.alpha), (9, 0.5));
        assert_eq!(cfg.warm_up, ModelConfig::default_preset().warm_up);
        std::fs::write(&f, "[regularise]\nalfa = 0.5\n").unwrap();
        let e = ModelConfig::default_preset().with_file(&f).unwrap_err().to_string();
        assert!(e.contains("alfa") && e.contains("c.toml"), "{e}");
        std::fs::write(&f, "[mdp]\nlambda = -1.0\n").unwrap();
        let e = ModelConfig::default_preset().with_file(&f).unwrap_err().to_string();
        assert!(e.contains("mdp.lambda"), "{e}");
        assert!(ModelConfig::preset("nope")
            .unwrap_err()
            .to_string()
            .contains("halfcheetah-medium"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn every_config_file_in_docs_runs_layers_over_the_default_preset() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/runs");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let layered = ModelConfig::default_preset().with_file(&path);
                layered.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                n += 1;
            }
        }
        assert!(n >= 10, "only {n} config files in {}", dir.display());
    }

    #[test]
    fn the_halfcheetah_presets_have_the_data_box_as_an_end_and_their_mopo_has_no_box() {
        // halfcheetah-medium since session 23, halfcheetah-medium-replay since session 25: lambda
        // 1.5 with the box as an end, each chosen on its own tuning file.
        for file in ["halfcheetah-medium-s2-100k.hdf5", "halfcheetah-medium-replay-s2-100k.hdf5"] {
            let data = Path::new("runs/data").join(file);
            let emo = ConfigChoice::default().resolve(&data).unwrap();
            assert!(emo.policy.data_box && emo.policy.data_box_margin == 0.0, "{file}");
            assert!(emo.policy.data_box_ends && emo.mdp.lambda == 1.5, "{file}");
            let mopo = ConfigChoice::default().resolve_for(&data, Some("mopo")).unwrap();
            assert!(!mopo.policy.data_box && !mopo.policy.data_box_ends, "{file}");
            // Written out and read back, the switch is kept (it is left out only when off).
            let text = toml::to_string(&emo).unwrap();
            assert!(text.contains("data_box = true"), "{text}");
            let read = ModelConfig::default_preset().with_toml("written", &text).unwrap();
            assert_eq!(read, emo);
            assert!(!toml::to_string(&mopo).unwrap().contains("data_box"));
        }
    }

    #[test]
    fn the_cosine_schedule_runs_from_the_rate_to_zero() {
        let c = LrSchedule::Cosine;
        assert_eq!(c.rate(1e-4, 0, 50), 1e-4);
        assert!((c.rate(1e-4, 25, 50) - 0.5e-4).abs() < 1e-18);
        assert!(c.rate(1e-4, 50, 50).abs() < 1e-18);
        assert!(c.rate(1e-4, 10, 50) > c.rate(1e-4, 11, 50));
        assert_eq!(LrSchedule::Constant.rate(3e-4, 49, 50), 3e-4);
    }

    #[test]
    fn the_mopo_method_preset_is_the_kit_recipe_and_a_file_still_wins() {
        let dir = std::env::temp_dir().join(format!("emo-config-mopo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let data = dir.join("walker2d-medium-replay-s1.hdf5");
        let cfg = ConfigChoice::default().resolve_for(&data, Some("mopo")).unwrap();
        assert_eq!((cfg.ensemble.members, cfg.ensemble.elites), (7, 5));
        assert_eq!(cfg.ensemble.penalty_members, PenaltyMembers::All);
        assert_eq!((cfg.policy.real_ratio, cfg.policy.stochastic_model), (0.05, true));
        assert_eq!((cfg.sac.max_alpha, cfg.sac.actor_lr_schedule), (Some(1.0), LrSchedule::Cosine));
        assert_eq!(cfg.mdp.reward, RewardMode::Learned);
        assert!(cfg.network.learn_log_var_max);
        assert!(!cfg.policy.data_box, "the Kit has no data's box");
        assert_eq!(cfg.policy.bc_weight, 0.0, "nor behaviour cloning");
        assert_eq!(cfg.policy.bc_best_episodes, 1.0, "nor a choice of rows to clone");
        assert_eq!(cfg.sac.gamma, 0.99, "the Kit's discount, whatever the dataset preset's");
        // The dataset preset's MOPO values: walker2d-medium-replay is h 1, lambda 2.5.
        assert_eq!((cfg.ensemble.horizon, cfg.ensemble.lambda), (Some(1), 2.5));
        // Without the method, the dataset preset alone (EMO's recipe, chosen in session 12).
        let emo = ConfigChoice::default().resolve(&data).unwrap();
        assert_eq!((emo.policy.real_ratio, emo.sac.max_alpha), (0.05, Some(1.0)));
        assert_eq!((emo.policy.bc_weight, emo.mdp.lambda), (2.5, 1.0));
        assert_eq!(emo.policy.bc_best_episodes, 0.25, "D's best quarter of episodes (session 13)");
        assert_eq!(emo.policy.horizon, 1, "one-step branches (session 17)");
        // walker2d-medium's EMO discount is 0.995 (session 16); MOPO keeps the Kit's 0.99.
        let walker = dir.join("walker2d-medium-s3-100k.hdf5");
        assert_eq!(ConfigChoice::default().resolve(&walker).unwrap().sac.gamma, 0.995);
        assert_eq!(
            ConfigChoice::default().resolve_for(&walker, Some("mopo")).unwrap().sac.gamma,
            0.99
        );
        // hopper-medium-replay's too (session 28).
        let hopper = dir.join("hopper-medium-replay-s2-100k.hdf5");
        let (emo, mopo) = (
            ConfigChoice::default().resolve(&hopper).unwrap(),
            ConfigChoice::default().resolve_for(&hopper, Some("mopo")).unwrap(),
        );
        assert_eq!((emo.sac.gamma, mopo.sac.gamma), (0.995, 0.99));
        // Its EMO lambda is session 31's 2.0; MOPO keeps the Kit's 2.5.
        assert_eq!((emo.mdp.lambda, mopo.ensemble.lambda), (2.0, 2.5));
        // A --config file goes over the method preset.
        let f = dir.join("c.toml");
        std::fs::write(&f, "[policy]\nreal_ratio = 0.0\n").unwrap();
        let choice = ConfigChoice { file: Some(f), ..ConfigChoice::default() };
        assert_eq!(choice.resolve_for(&data, Some("mopo")).unwrap().policy.real_ratio, 0.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn each_out_of_range_value_is_refused_by_its_own_key() {
        let base = ModelConfig::default_preset();
        let refused = |text: &str| base.clone().with_toml("c.toml", text).unwrap_err().to_string();
        for (text, want) in [
            ("[sac]\ngamma = 1.5\n", "sac.gamma = 1.5: must be in [0, 1]"),
            ("[sac]\ntau = -0.1\n", "sac.tau = -0.1: must be in (0, 1]"),
            ("[sac]\ntau = 0.0\n", "sac.tau = 0: must be in (0, 1]"),
            ("[informed]\nrounds = 0\n", "informed.rounds = 0: must be > 0"),
            ("[informed]\nmodel_steps = 0\n", "informed.model_steps = 0: must be > 0"),
            ("[informed]\npolicy_epochs = 0\n", "informed.policy_epochs = 0: must be > 0"),
            (
                "[policy]\nretain_rounds = 9223372036854775807\n",
                "(past usize model rows with rollout_starts and horizon): keeps retain_rounds",
            ),
            (
                "[policy]\nretain_rounds = 1000\nrollout_starts = 50000\nhorizon = 5\n",
                "policy.retain_rounds = 1000 (250000000 model rows",
            ),
            ("[sac]\nbatch_size = 0\n", "sac.batch_size = 0: must be > 0"),
            ("[sac]\ninitial_alpha = 0.0\n", "sac.initial_alpha = 0: must be finite and > 0"),
            ("[sac]\nlog_std_min = 3.0\n", "sac.log_std_min = 3: must be finite and below"),
            ("[policy]\nepochs = 0\n", "policy.epochs = 0: must be > 0"),
            ("[policy]\ncheckpoint_every = 0\n", "policy.checkpoint_every = 0: must be > 0"),
            ("[warm_up]\nmax_epochs = 0\n", "warm_up.max_epochs = 0: must be > 0"),
            ("[warm_up]\nholdout_fraction = 1.0\n", "warm_up.holdout_fraction = 1: must be in"),
            ("[regularise]\nrefresh_every = 0\n", "regularise.refresh_every = 0: must be > 0"),
            ("[warm_up]\nlr = nan\n", "warm_up.lr = NaN: must be finite and > 0"),
            ("[warm_up]\nlr = -0.001\n", "warm_up.lr = -0.001: must be finite and > 0"),
            ("[regularise]\nlr = 0.0\n", "regularise.lr = 0: must be finite and > 0"),
            ("[sac]\nactor_lr = inf\n", "sac.actor_lr = inf: must be finite and > 0"),
            ("[sac]\ncritic_lr = 0.0\n", "sac.critic_lr = 0: must be finite and > 0"),
            ("[sac]\nalpha_lr = -1.0\n", "sac.alpha_lr = -1: must be finite and > 0"),
            ("[sac]\ntarget_entropy_scale = nan\n", "sac.target_entropy_scale = NaN: must be"),
            ("[warm_up]\npatience = 0\n", "warm_up.patience = 0: must be > 0"),
            ("[warm_up]\nmin_improvement = 1.0\n", "warm_up.min_improvement = 1: must be finite"),
            ("[warm_up]\nmin_improvement = nan\n", "warm_up.min_improvement = NaN: must be"),
            ("[network]\nbound_loss_weight = -1.0\n", "network.bound_loss_weight = -1: must be"),
            (
                "[network]\nweight_decay = [0.0, 0.0, 0.0, 0.0, nan]\n",
                "network.weight_decay = [0.0, 0.0, 0.0, 0.0, NaN]: every value must be finite",
            ),
            ("[mdp]\ngeneric_max_abs = 0.0\n", "mdp.generic_max_abs = 0: must be finite and > 0"),
            ("[diagnostics]\nsamples = 0\n", "diagnostics.samples = 0: must be > 0"),
        ] {
            let e = refused(text);
            assert!(e.contains(want), "{text:?}: {e}");
        }
    }

    #[test]
    fn a_negative_or_nan_data_box_margin_or_one_without_the_box_is_refused_by_name() {
        let mut cfg = ModelConfig::default_preset();
        cfg.policy.data_box = true;
        for bad in [-0.5f32, f32::NAN, f32::INFINITY] {
            cfg.policy.data_box_margin = bad;
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains("policy.data_box_margin"), "{e}");
        }
        cfg.policy.data_box_margin = 0.5;
        assert!(cfg.validate().is_ok());
        // A margin with the box off would do nothing: refused, naming the switch, in a
        // config's values and in a file, even at a margin of 0 (the pre-switch meaning).
        cfg.policy.data_box = false;
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("policy.data_box = true"), "{e}");
        let base = ModelConfig::default_preset();
        let e = base.clone().with_toml("c.toml", "[policy]\ndata_box_margin = 0.0\n");
        assert!(e.unwrap_err().to_string().contains("policy.data_box = true"));
        let on = base.with_toml("c.toml", "[policy]\ndata_box = true\ndata_box_margin = 0.0\n");
        assert!(on.unwrap().policy.data_box);
    }

    #[test]
    fn a_bad_bc_weight_or_one_without_rows_from_d_is_refused_by_name() {
        let mut cfg = ModelConfig::default_preset();
        cfg.policy.real_ratio = 0.05;
        for bad in [-0.1f32, f32::NAN, f32::INFINITY] {
            cfg.policy.bc_weight = bad;
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains("policy.bc_weight") && e.contains("finite"), "{e}");
        }
        cfg.policy.bc_weight = 0.4;
        assert!(cfg.validate().is_ok());
        // Nothing to clone when no batch row is D's: refused, naming the ratio to set.
        for ratio in [0.0, 0.4 / cfg.sac.batch_size as f64] {
            cfg.policy.real_ratio = ratio;
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains("policy.bc_weight") && e.contains("policy.real_ratio"), "{e}");
        }
        // Off is the default, and a config without the key still reads and writes the same.
        let base = ModelConfig::default_preset();
        assert_eq!(base.policy.bc_weight, 0.0);
        assert!(!base.to_toml().contains("bc_weight"));
        let on = base.with_toml("c.toml", "[policy]\nreal_ratio = 0.05\nbc_weight = 0.4\n");
        assert_eq!(on.unwrap().policy.bc_weight, 0.4);
    }

    #[test]
    fn a_bad_share_of_cloned_episodes_or_one_without_cloning_is_refused_by_name() {
        let mut cfg = ModelConfig::default_preset();
        cfg.policy.real_ratio = 0.05;
        cfg.policy.bc_weight = 2.5;
        for bad in [0.0f32, -0.5, 1.5, f32::NAN, f32::INFINITY] {
            cfg.policy.bc_best_episodes = bad;
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains("policy.bc_best_episodes") && e.contains("(0, 1]"), "{e}");
        }
        cfg.policy.bc_best_episodes = 0.25;
        assert!(cfg.validate().is_ok());
        cfg.policy.bc_weight = 0.0;
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("policy.bc_best_episodes") && e.contains("policy.bc_weight"), "{e}");
        // Every row is the default, and a config without the key reads and writes the same.
        let base = ModelConfig::default_preset();
        assert_eq!(base.policy.bc_best_episodes, 1.0);
        assert!(!base.to_toml().contains("bc_best_episodes"));
        let toml = "[policy]\nreal_ratio = 0.05\nbc_weight = 2.5\nbc_best_episodes = 0.25\n";
        assert_eq!(base.with_toml("c.toml", toml).unwrap().policy.bc_best_episodes, 0.25);
    }

    #[test]
    fn log_variance_bounds_that_let_the_penalty_overflow_are_refused() {
        // The file: log_var_max 100 gives u = inf in f32. Refused in the config.
        let dir = std::env::temp_dir().join(format!("emo-config-lv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("c.toml");
        std::fs::write(&f, "[network]\nlog_var_max = 100.0\n").unwrap();
        let e = ModelConfig::default_preset().with_file(&f).unwrap_err().to_string();
        assert!(e.contains("network.log_var_max") && e.contains("overflow"), "{e}");
        // The det penalty overflows sooner, with the width: 10 is fine for one output and not
        // for halfcheetah's 18 (0.5 * 18 * 10 > ln f32::MAX).
        let mut cfg = ModelConfig::default_preset();
        (cfg.mdp.penalty, cfg.network.log_var_max) = (PenaltyKind::Det, 10.0);
        assert!(cfg.check_log_var_bounds(1).is_ok());
        assert!(cfg.check_log_var_bounds(18).is_err());
        assert!(ModelConfig::default_preset().check_log_var_bounds(18).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn toml_round_trip_is_exact() {
        let cfg = ModelConfig::preset("hopper-medium").unwrap();
        let back: ModelConfig = toml::from_str(&cfg.to_toml()).unwrap();
        assert_eq!(back, cfg);
    }
}
