//! Phase 1 of algorithm 2: the Gaussian NLL (equation 2) on D, early-stopped on the holdout.
//!
//! An epoch is one pass over the shuffled training rows. After each, the holdout MSE of the
//! mean decides: an epoch that improves the best by more than `min_improvement` (relative) is
//! kept as a snapshot; after `patience` epochs without one, training stops and the best
//! snapshot is restored (MOPO's rule).

use candle_core::{Device, Tensor};
use emo_core::format::PenaltyKind;
use emo_core::SplitMix64;
use serde::Serialize;

use super::adam::Adam;
use super::checkpoint::{Checkpointer, Restored, Saved};
use super::data::{shuffle, TrainingData};
use super::fused::FusedNet;
use super::loss;
use super::network::GaussianNet;
use super::train::Observer;
use super::TrainError;
use crate::config::ModelConfig;

/// What the warm-up did.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct WarmUpReport {
    /// Epochs run.
    pub epochs: usize,
    /// The epoch whose snapshot was kept (from 1).
    pub best_epoch: usize,
    /// Its holdout MSE.
    pub best_holdout_mse: f32,
    /// Whether early stopping ended it (else `max_epochs` did).
    pub stopped_early: bool,
    /// Gradient steps taken.
    pub steps: usize,
    /// Steps a second in this process (absent, as zero, in reports written before it was).
    #[serde(default)]
    pub rate: super::StepRate,
    /// Outputs of the kept network whose learned lower bound is held one nat under the fixed `Sigma_max`
    /// (`network.log_var_max`): the data wants more variance there than the cap allows.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub held_bounds: Vec<usize>,
}

/// Mean and log-variance for `x` (row-major, `in_dim` wide) in chunks, without gradients.
pub fn predict_rows(
    net: &GaussianNet,
    x: &[f32],
    in_dim: usize,
) -> candle_core::Result<(Tensor, Tensor)> {
    let rows = x.len() / in_dim;
    let dev = net.input_mean.device();
    let mut means = Vec::new();
    let mut lvs = Vec::new();
    for start in (0..rows).step_by(4096) {
        let n = (rows - start).min(4096);
        let t = Tensor::from_slice(&x[start * in_dim..(start + n) * in_dim], (n, in_dim), dev)?;
        let (m, lv) = net.forward(&t)?;
        means.push(m.detach());
        lvs.push(lv.detach());
    }
    Ok((Tensor::cat(&means, 0)?, Tensor::cat(&lvs, 0)?))
}

/// How the model does on the held-out rows.
#[derive(Debug, Clone, Copy)]
pub struct HoldoutMetrics {
    /// MSE of the mean (the early-stopping measure).
    pub mse: f32,
    /// Equation 2.
    pub nll: f32,
    /// Mean `u(s, a)`, with emo-core's definition of `u`.
    pub mean_u: f64,
}

/// The metrics on the holdout (on the training rows when nothing is held out).
pub fn holdout_metrics(
    net: &GaussianNet,
    data: &TrainingData,
    kind: PenaltyKind,
) -> candle_core::Result<HoldoutMetrics> {
    let rows = if data.holdout.is_empty() { &data.train } else { &data.holdout };
    let (x, y) = data.gather(rows);
    let (mean, lv) = predict_rows(net, &x, data.in_dim())?;
    let target = Tensor::from_slice(&y, (rows.len(), data.out_dim()), &Device::Cpu)?;
    Ok(HoldoutMetrics {
        mse: loss::mse(&mean, &target)?,
        nll: loss::nll(&mean, &lv, &target)?.to_scalar::<f32>()?,
        mean_u: mean_u(&lv, kind)?,
    })
}

/// Mean `u(s, a)` over the rows of a bounded log-variance `[B, d + 1]`, with emo-core's `u`.
pub fn mean_u(log_var: &Tensor, kind: PenaltyKind) -> candle_core::Result<f64> {
    let rows = log_var.to_vec2::<f32>()?;
    let sum: f64 =
        rows.iter().map(|r| f64::from(emo_core::pessimistic_mdp::uncertainty(kind, r))).sum();
    Ok(sum / rows.len().max(1) as f64)
}

/// The loss of one batch of D: equation 2 (reduced over the outputs as `network.nll_reduction`
/// says) plus weight decay and the bound term; returns it and equation 2 as written.
pub fn data_loss(
    net: &GaussianNet,
    data: &TrainingData,
    rows: &[usize],
    cfg: &ModelConfig,
) -> candle_core::Result<(Tensor, Tensor)> {
    let (x, y) = data.gather(rows);
    let dev = net.input_mean.device();
    let x = Tensor::from_slice(&x, (rows.len(), data.in_dim()), dev)?;
    let y = Tensor::from_slice(&y, (rows.len(), data.out_dim()), dev)?;
    let (mean, lv) = net.forward(&x)?;
    let l1 = loss::nll(&mean, &lv, &y)?;
    let fit = (&l1 * cfg.network.nll_reduction.factor(data.out_dim()))?;
    let total = ((fit + loss::weight_decay(net, &cfg.network.weight_decay)?)?
        + loss::bounds(net, cfg.network.bound_loss_weight)?)?;
    Ok((total, l1))
}

/// One pass over the training rows in `order`, one Adam step a batch; returns the mean NLL
/// (equation 2) of the batches. A non-finite NLL stops it as [`TrainError::Diverged`].
///
/// The steps are [`FusedNet`]'s (the gradient of [`data_loss`] written out by hand), each
/// batch's two halves on two threads with `parallel` (the same bits either way), stored back
/// into `net` and `adam` at the end of the pass.
pub fn train_epoch(
    net: &GaussianNet,
    adam: &mut Adam,
    data: &TrainingData,
    order: &[usize],
    cfg: &ModelConfig,
    parallel: bool,
) -> Result<f64, TrainError> {
    let mut fused = FusedNet::load(net, adam, &cfg.network.weight_decay)?;
    let factor = cfg.network.nll_reduction.factor(data.out_dim()) as f32;
    let mut sum_l1 = 0.0f64;
    let batches = order.chunks(cfg.warm_up.batch_size);
    let n_batches = batches.len().max(1);
    for rows in batches {
        let (x, y) = data.gather(rows);
        let l1 = fused.set_nll_gradient(&x, &y, factor, parallel);
        if !l1.is_finite() {
            return Err(TrainError::Diverged(format!("NLL is {l1}")));
        }
        sum_l1 += f64::from(l1);
        fused.add_penalties(cfg.network.bound_loss_weight);
        fused.adam_step();
    }
    fused.store(net, adam)?;
    Ok(sum_l1 / n_batches as f64)
}

/// Runs phase 1 on `net`, leaving it at the best holdout epoch.
pub fn warm_up(
    net: &GaussianNet,
    data: &TrainingData,
    cfg: &ModelConfig,
    rng: &mut SplitMix64,
    observer: &mut dyn Observer,
    mut checkpoint: Option<&mut Checkpointer>,
    resume: Option<&Restored>,
) -> Result<WarmUpReport, TrainError> {
    let w = &cfg.warm_up;
    let mut adam = Adam::new(net.vars(), w.lr)?;
    let mut order = data.train.clone();
    let kind = super::export::rules(cfg).penalty.kind;
    let mut best_mse = holdout_metrics(net, data, kind)?.mse;
    let mut best = net.snapshot()?;
    let (mut best_epoch, mut since_best, mut epochs) = (0, 0, 0);
    observer.phase("warm-up (epochs)", w.max_epochs as u64);
    if let Some(restored) = resume {
        if let Saved::WarmUp {
            epochs: e,
            best_epoch: b,
            since_best: s,
            best_mse: m,
            order: o,
            rng: r,
            adam_t,
        } = &restored.saved
        {
            best = restored.apply(net, &mut adam, *adam_t)?;
            (epochs, best_epoch, since_best, best_mse, order) = (*e, *b, *s, *m, o.clone());
            *rng = SplitMix64::new(*r);
            observer.resumed_at(epochs as u64);
            observer.message(&format!("resumed the warm-up after epoch {epochs}"));
        }
    }
    let (started, first_step) = (std::time::Instant::now(), adam.t);
    let mut reported_held = Vec::new();
    while epochs < w.max_epochs && since_best < w.patience {
        epochs += 1;
        shuffle(&mut order, rng);
        let train_nll = train_epoch(net, &mut adam, data, &order, cfg, cfg.threads >= 2)
            .map_err(|e| e.in_epoch(epochs))?;
        if let Some(c) = net.crossed_bounds()? {
            return Err(TrainError::crossed("the network", c).in_epoch(epochs));
        }
        let held = net.held_bounds()?;
        if !held.is_empty() && held != reported_held {
            observer.message(&format!(
                "warm-up epoch {epochs}: the log-variance bounds of outputs {held:?} are held \
                 apart at network.log_var_max (ln Sigma_max): the data wants more variance there \
                 than the cap allows, and those outputs' variance stays at the cap"
            ));
        }
        reported_held = held;
        let HoldoutMetrics { mse, nll, mean_u } = holdout_metrics(net, data, kind)?;
        let improved =
            (best_mse - mse) / best_mse.max(f32::MIN_POSITIVE) > w.min_improvement as f32;
        if improved {
            best_mse = mse;
            best = net.snapshot()?;
            best_epoch = epochs;
            since_best = 0;
        } else {
            since_best += 1;
        }
        observer.record(&serde_json::json!({
            "phase": "warm-up", "epoch": epochs, "max_epochs": w.max_epochs, "train_nll": train_nll,
            "holdout_mse": mse, "holdout_nll": nll, "mean_u_data": mean_u, "best_epoch": best_epoch,
        }));
        observer.advance(1);
        if let Some(c) = checkpoint.as_deref_mut() {
            let saved = Saved::WarmUp {
                epochs,
                best_epoch,
                since_best,
                best_mse,
                order: order.clone(),
                rng: rng.state(),
                adam_t: adam.t,
            };
            c.save(net, &adam, &best, saved)?;
        }
    }
    net.restore(&best)?;
    let stopped_early = since_best >= w.patience;
    observer.message(&format!(
        "warm-up: {epochs} epochs ({}), best holdout MSE {best_mse:.5} at epoch {best_epoch}",
        if stopped_early { "early stop" } else { "max_epochs" }
    ));
    Ok(WarmUpReport {
        epochs,
        best_epoch,
        best_holdout_mse: best_mse,
        stopped_early,
        steps: adam.t,
        rate: super::StepRate::since(started, adam.t - first_step),
        held_bounds: net.held_bounds()?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NllReduction;
    use crate::model::fused::BOUND_GAP;
    use crate::model::train::stream;
    use emo_core::rng::standard_normal;

    /// 64 rows of 3 state and 1 action dimensions, standard normal inputs, targets of standard
    /// deviation `noise`, the last `holdout` rows held out.
    fn noise(noise: f32, holdout: usize) -> TrainingData {
        let (d, a, n) = (3, 1, 64);
        let mut rng = stream(0, 9);
        let inputs = (0..n * (d + a)).map(|_| standard_normal(&mut rng)).collect();
        let targets = (0..n * (d + 1)).map(|_| noise * standard_normal(&mut rng)).collect();
        TrainingData {
            obs_dim: d,
            act_dim: a,
            inputs,
            targets,
            train: (0..n - holdout).collect(),
            holdout: (n - holdout..n).collect(),
            input_mean: vec![0.0; d + a],
            input_std: vec![1.0; d + a],
        }
    }

    /// A one-layer network with log-variance bounds `(min, max)`, learned as `learn` says, and
    /// a bound term that swamps the fit: it pulls the bounds together at Adam's rate a step.
    /// 50 epochs of batches of 8, no early stop.
    fn bounds_config((min, max): (f32, f32), learn: (bool, bool)) -> ModelConfig {
        let mut cfg = ModelConfig::preset("default").unwrap();
        cfg.network.hidden = vec![8];
        (cfg.network.log_var_min, cfg.network.log_var_max) = (min, max);
        (cfg.network.learn_log_var_min, cfg.network.learn_log_var_max) = learn;
        cfg.network.bound_loss_weight = 100.0;
        (cfg.warm_up.batch_size, cfg.warm_up.max_epochs, cfg.warm_up.patience) = (8, 50, 100);
        cfg
    }

    #[test]
    fn learned_bounds_driven_together_are_held_apart_and_the_warm_up_ends() {
        // Both bounds learned, 0.05 apart, and a bound term 100 times the usual: until session
        // 19 they crossed here and the warm-up stopped with an error; now they are held
        // LEARNED_BOUND_GAP apart (the MOPO members' hopper-medium case) and the file is valid.
        let data = noise(0.3, 0);
        let cfg = bounds_config((-0.05, 0.0), (true, true));
        let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &Device::Cpu).unwrap();
        let quiet = &mut crate::model::train::Quiet;
        warm_up(&net, &data, &cfg, &mut stream(2, 2), quiet, None, None).unwrap();
        assert_eq!(net.crossed_bounds().unwrap(), None);
        let (max, min) = net.bound_values().unwrap();
        let gap = crate::model::fused::LEARNED_BOUND_GAP;
        for (k, (hi, lo)) in max.iter().zip(&min).enumerate() {
            assert!(hi - lo >= gap * (1.0 - 1e-4), "output {k}: min {lo}, max {hi}");
        }
        assert!(emo_core::validate::log_var_bounds_ok(cfg.mdp.penalty, &min, &max));
    }

    #[test]
    fn a_learned_lower_bound_is_held_under_a_fixed_cap_the_data_exceeds() {
        // Noise of variance 9 on every output, under a fixed cap of variance 1 (`log_var_max`
        // 0): the fit and the bound term both push the learned lower bound up, past the cap
        // unless it is held (collection seed 2's halfcheetah-medium did this on one output).
        let data = noise(3.0, 8);
        let mut cfg = bounds_config((-1.2, 0.0), (true, false));
        // Every epoch counts as a gain, so the network kept is the last one; Adam moves the
        // bound at most 1e-3 a step, 0.35 in the 350 steps, from 0.2 short of the hold.
        cfg.warm_up.min_improvement = -1.0;
        let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &Device::Cpu).unwrap();
        struct Messages(Vec<String>);
        impl Observer for Messages {
            fn message(&mut self, text: &str) {
                self.0.push(text.to_string());
            }
        }
        let mut log = Messages(Vec::new());
        let report = warm_up(&net, &data, &cfg, &mut stream(2, 2), &mut log, None, None).unwrap();
        assert_eq!(report.epochs, 50);
        assert_eq!(report.held_bounds, vec![0, 1, 2, 3]);
        let min = net.log_var_min.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        for m in min {
            assert!((m - (0.0 - BOUND_GAP)).abs() < 1e-6, "{m}");
        }
        assert!(log.0.iter().any(|m| m.contains("held apart")), "{:?}", log.0);
    }

    #[test]
    fn the_mean_reduction_scales_the_fit_and_nothing_else() {
        let (d, a, n) = (5, 2, 32);
        let mut rng = stream(0, 9);
        let data = TrainingData {
            obs_dim: d,
            act_dim: a,
            inputs: (0..n * (d + a)).map(|_| standard_normal(&mut rng)).collect(),
            targets: (0..n * (d + 1)).map(|_| 0.3 * standard_normal(&mut rng)).collect(),
            train: (0..n).collect(),
            holdout: vec![],
            input_mean: vec![0.0; d + a],
            input_std: vec![1.0; d + a],
        };
        let mut cfg = ModelConfig::preset("default").unwrap();
        cfg.network.hidden = vec![8];
        let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &Device::Cpu).unwrap();
        let rows: Vec<usize> = (0..n).collect();
        let (sum_total, l1) = data_loss(&net, &data, &rows, &cfg).unwrap();
        cfg.network.nll_reduction = NllReduction::Mean;
        let (mean_total, l1_again) = data_loss(&net, &data, &rows, &cfg).unwrap();
        let (s, m, l1) = (
            sum_total.to_scalar::<f32>().unwrap(),
            mean_total.to_scalar::<f32>().unwrap(),
            l1.to_scalar::<f32>().unwrap(),
        );
        assert_eq!(l1, l1_again.to_scalar::<f32>().unwrap(), "equation 2 as written either way");
        // total = factor * L1 + the rest: the rest is the same, the fit is 2 / (d + 1) of it.
        let rest = s - l1;
        assert!(
            (m - (l1 * 2.0 / (d + 1) as f32 + rest)).abs() <= 1e-5 * s.abs().max(1.0),
            "{m} vs {s}"
        );
    }
}
