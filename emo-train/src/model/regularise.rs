//! Phase 2 of algorithm 2: `L = L1 + alpha * L2` (equation 4) for K2 steps.
//!
//! Each step draws a batch of D for `L1` (equation 2, keeping the model accurate on the data)
//! and a batch of rollout inputs for `L2` (equation 3, raising the entropy away from the data).
//! The rollout pool is regenerated with the current model every `refresh_every` steps (the
//! model moves as it trains, and algorithm 1 uses the current one); between refreshes the
//! batches are drawn from the same pool, which keeps a step's cost at one forward and backward
//! pass instead of `h` extra forwards.
//!
//! With `mean_anchor > 0` the rollout pass also holds the mean at the warm-up model's
//! prediction (`L3`, [`super::loss::mean_anchor`]; not in the paper): the warm-up model is
//! frozen into a [`Predictor`] when phase 2 starts, and each step predicts its rollout batch.

use candle_core::Tensor;
use emo_core::format::PenaltyKind;
use emo_core::SplitMix64;
use serde::Serialize;

use super::adam::Adam;
use super::checkpoint::{Checkpointer, Restored, Saved};
use super::data::{sample_rows, TrainingData};
use super::diagnostics::Diagnostics;
use super::export::rules;
use super::fused::{Anchor, FusedNet, RolloutTerms};
use super::loss;
use super::network::GaussianNet;
use super::predictor::Predictor;
use super::rollouts::{rollouts, sample_pool, ExplorationPolicy, RolloutPool, UniformPolicy};
use super::train::Observer;
use super::warm_up::WarmUpReport;
use super::warm_up::{holdout_metrics, mean_u, predict_rows, HoldoutMetrics};
use super::TrainError;
use crate::config::{EntropyGradient, ModelConfig, Precision};

/// What the regularisation did.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct RegulariseReport {
    /// Gradient steps.
    pub iterations: usize,
    /// Rollout pools generated.
    pub refreshes: usize,
    /// `L1` of the last logged step.
    pub last_l1: f32,
    /// `L2` of the last logged step.
    pub last_l2: f32,
    /// The mean anchor's `L3` of the last logged step (0 without one).
    #[serde(default, skip_serializing_if = "crate::config::is_zero")]
    pub last_anchor: f32,
    /// Holdout MSE at the end.
    pub holdout_mse: f32,
    /// Steps a second in this process (absent, as zero, in reports written before it was).
    #[serde(default)]
    pub rate: super::StepRate,
}

/// Mean `u(s, a)` over rows of `x`, with emo-core's definition of `u`.
pub fn mean_uncertainty(
    net: &GaussianNet,
    x: &[f32],
    in_dim: usize,
    kind: PenaltyKind,
) -> candle_core::Result<f64> {
    let (_, lv) = predict_rows(net, x, in_dim)?;
    mean_u(&lv, kind)
}

/// `L2` on rollout inputs `x`; with [`EntropyGradient::HeadOnly`] the hidden activation is
/// detached, so the gradient reaches the log-variance head (and its learned bound) only.
pub fn rollout_entropy(
    net: &GaussianNet,
    x: &Tensor,
    gradient: EntropyGradient,
) -> candle_core::Result<Tensor> {
    let h = net.hidden(x)?;
    let h = match gradient {
        EntropyGradient::TrunkAndHead => h,
        EntropyGradient::HeadOnly => h.detach(),
    };
    loss::entropy(&net.log_var(&h)?)
}

/// What phase 2 trains: the network, on the training rows of `data`, as `cfg` says.
#[derive(Debug, Clone, Copy)]
pub struct Target<'a> {
    /// The network, trained in place.
    pub net: &'a GaussianNet,
    /// D's training rows (for L1) and the start states of the rollouts.
    pub data: &'a TrainingData,
    /// `regularise`, `network`, `mdp`.
    pub cfg: &'a ModelConfig,
}

/// The state of phase 2 between steps: the optimiser, the current rollout pool, the report.
/// [`regularise`] runs all K2 steps with the uniform `pi_e`; algorithm 4 (`emo-informed`)
/// calls [`Regulariser::step`] in blocks of K3 with the current policy as `pi_e`.
///
/// Steps are taken on a [`FusedNet`]; the network's variables and the optimiser are brought up
/// to date ([`Regulariser::settle`]) before a pool refresh, a logged step, and after the last
/// step and the step before each refresh point, so everything that reads them between steps
/// (the checkpoint of a refresh point, the holdout checks, the export) sees every step. A caller
/// that stops elsewhere calls `settle` itself.
#[derive(Debug)]
pub struct Regulariser {
    adam: Adam,
    fused: Option<FusedNet>,
    pool: RolloutPool,
    /// The warm-up model, frozen, where the config has a mean anchor.
    anchor: Option<Predictor>,
    /// What has been done so far.
    pub report: RegulariseReport,
}

impl Regulariser {
    /// A fresh optimiser over `net`'s variables; `warm_up` is the model phase 2 starts from
    /// (the mean anchor's targets, read only where `cfg` has one).
    pub fn new(
        net: &GaussianNet,
        warm_up: &GaussianNet,
        cfg: &ModelConfig,
    ) -> Result<Regulariser, TrainError> {
        let anchored = cfg.regularise.mean_anchor > 0.0;
        Ok(Regulariser {
            adam: Adam::new(net.vars(), cfg.regularise.lr)?,
            fused: None,
            pool: RolloutPool::default(),
            anchor: anchored.then(|| Predictor::of(warm_up, Precision::F32)).transpose()?,
            report: RegulariseReport {
                iterations: 0,
                refreshes: 0,
                last_l1: 0.0,
                last_l2: 0.0,
                last_anchor: 0.0,
                holdout_mse: 0.0,
                rate: super::StepRate::default(),
            },
        })
    }

    /// The optimiser (for a checkpoint), as of the last [`Regulariser::settle`].
    pub fn adam(&self) -> &Adam {
        debug_assert!(self.fused.is_none(), "steps taken since the last settle");
        &self.adam
    }

    /// The optimiser (to restore a checkpoint); steps not yet settled are dropped.
    pub fn adam_mut(&mut self) -> &mut Adam {
        self.fused = None;
        &mut self.adam
    }

    /// Writes the steps taken since the last call into `net`'s variables and the optimiser.
    pub fn settle(&mut self, net: &GaussianNet) -> Result<(), TrainError> {
        if let Some(fused) = self.fused.take() {
            fused.store(net, &mut self.adam)?;
        }
        Ok(())
    }

    /// Step `it` of phase 2 on `target`: regenerates the pool with `policy` when `it` is a
    /// refresh point, then one gradient step of `L1 + alpha L2`.
    pub fn step(
        &mut self,
        it: usize,
        target: Target<'_>,
        policy: &mut dyn ExplorationPolicy,
        rng: &mut SplitMix64,
        observer: &mut dyn Observer,
    ) -> Result<(), TrainError> {
        let Target { net, data, cfg } = target;
        let r = &cfg.regularise;
        let rules = rules(cfg);
        let in_dim = data.in_dim();
        if it.is_multiple_of(r.refresh_every) || self.pool.rows == 0 {
            self.settle(net)?;
            self.pool =
                rollouts(net, data, r.rollout_starts, r.horizon, policy, rules.termination, rng)?;
            self.report.refreshes += 1;
            if self.pool.rows == 0 {
                return Err(TrainError::Diverged(format!(
                    "step {it}: every rollout terminated at once"
                )));
            }
        }
        let rows = sample_rows(&data.train, r.batch_size, rng);
        let (x, y) = data.gather(&rows);
        let xp = sample_pool(&self.pool, in_dim, r.rollout_batch_size, rng);
        let fused = match &mut self.fused {
            Some(f) => f,
            None => self.fused.insert(FusedNet::load(net, &self.adam, &cfg.network.weight_decay)?),
        };
        let factor = cfg.network.nll_reduction.factor(data.out_dim()) as f32;
        let head_only = r.entropy_gradient == EntropyGradient::HeadOnly;
        let warm = self.anchor.as_ref().map(|p| p.predict(&xp, 1));
        let anchor =
            warm.as_ref().map(|(mean, log_var)| Anchor { weight: r.mean_anchor, mean, log_var });
        let terms = RolloutTerms { x: &xp, alpha: r.alpha, head_only, anchor };
        // With two threads or more, the NLL's pass and the rollouts' run at once (the same
        // gradient bit for bit).
        let (l1, rollout) =
            fused.set_regularise_gradient((&x, &y, factor), terms, cfg.threads >= 2);
        let (l2, l3) = (rollout.l2, rollout.anchor);
        fused.add_penalties(cfg.network.bound_loss_weight);
        fused.adam_step();
        self.report.iterations += 1;
        let logged = (it + 1).is_multiple_of(r.log_every) || it + 1 == r.iterations;
        if logged || (it + 1).is_multiple_of(r.refresh_every) {
            self.settle(net)?;
        }
        if logged {
            if !(l1.is_finite() && l2.is_finite() && l3.is_finite()) {
                return Err(TrainError::Diverged(format!(
                    "regularise step {}: L1 {l1}, L2 {l2}, L3 {l3}",
                    it + 1
                )));
            }
            let HoldoutMetrics { mse, nll, mean_u: u_data } =
                holdout_metrics(net, data, rules.penalty.kind)?;
            let u_pool = mean_uncertainty(
                net,
                &sample_pool(&self.pool, in_dim, 1000, rng),
                in_dim,
                rules.penalty.kind,
            )?;
            (self.report.last_l1, self.report.last_l2) = (l1, l2);
            (self.report.last_anchor, self.report.holdout_mse) = (l3, mse);
            let mut line = serde_json::json!({
                "phase": "regularise", "step": it + 1, "steps": r.iterations, "l1": l1, "l2": l2, "holdout_mse": mse, "holdout_nll": nll,
                "mean_u_data": u_data, "mean_u_rollouts": u_pool, "pool_rows": self.pool.rows,
            });
            if self.anchor.is_some() {
                line["l3"] = serde_json::json!(l3);
            }
            observer.record(&line);
        }
        observer.advance(1);
        Ok(())
    }
}

/// Runs phase 2 on `target`, whose network starts as (or, resumed, was) the model `warm_up`.
pub fn regularise(
    target: Target<'_>,
    warm_up: &GaussianNet,
    rng: &mut SplitMix64,
    observer: &mut dyn Observer,
    checkpoint: Option<(&mut Checkpointer, &WarmUpReport, &Diagnostics)>,
    resume: Option<&Restored>,
) -> Result<RegulariseReport, TrainError> {
    let Target { net, data, cfg } = target;
    let r = &cfg.regularise;
    let mut policy = UniformPolicy::unit_box(data.act_dim);
    let mut reg = Regulariser::new(net, warm_up, cfg)?;
    let mut checkpoint = checkpoint;
    observer.phase("regularise (steps)", r.iterations as u64);
    let mut first = 0;
    if let Some(restored) = resume {
        if let Saved::Regularise { step, refreshes, rng: state, adam_t, .. } = &restored.saved {
            restored.apply(net, &mut reg.adam, *adam_t)?;
            (first, reg.report.refreshes, reg.report.iterations) = (*step, *refreshes, *step);
            *rng = SplitMix64::new(*state);
            observer.resumed_at(first as u64);
            observer.message(&format!("resumed the regularisation at step {first}"));
        }
    }
    let started = std::time::Instant::now();
    for it in first..r.iterations {
        if it % r.refresh_every == 0 {
            // A resumed run starts here with the saved state, and regenerates the same pool.
            if let Some((c, warm_up, warm_up_diagnostics)) = checkpoint.as_mut() {
                if it != first || resume.is_none() {
                    let saved = Saved::Regularise {
                        warm_up: (*warm_up).clone(),
                        warm_up_diagnostics: (*warm_up_diagnostics).clone(),
                        step: it,
                        refreshes: reg.report.refreshes,
                        rng: rng.state(),
                        adam_t: reg.adam.t,
                    };
                    c.save(net, &reg.adam, &[], saved)?;
                }
            }
        }
        reg.step(it, Target { net, data, cfg }, &mut policy, rng, observer)?;
    }
    reg.report.rate = super::StepRate::since(started, r.iterations.saturating_sub(first));
    Ok(reg.report)
}
