//! The ensemble's warm-up with OfflineRL-Kit's joint stopping rule (`ensemble.stopping =
//! "joint"`; docs/decisions.md, "MOPO's differential").
//!
//! The members train together, one epoch each in turn (each its own initialisation, its own
//! shuffled order of the shared training rows, its own Adam). After an epoch, a member whose
//! holdout MSE beats its best by more than `min_improvement` (relative) keeps a snapshot; the
//! ensemble stops when no member has done so for `patience` epochs, or at `max_epochs`, and each
//! member is restored to its own best. Compared with stopping each member alone, one slow
//! improver keeps everyone training: on halfcheetah-medium the Kit's ensemble went past 278
//! epochs (holdout MSE 0.17) where members stopped alone after 23 to 53 (0.40 to 0.51), and the
//! policy learned only in the longer-trained model.
//!
//! After every epoch the whole ensemble is checkpointed at once (every member's network, Adam
//! moments, best snapshot and counters in one tensor file, see [`super::checkpoint`]), so a
//! killed run resumes at the epoch it was in, to the same bytes.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Tensor};
use emo_core::SplitMix64;
use serde::{Deserialize, Serialize};

use super::adam::Adam;
use super::checkpoint::{list_of, Checkpointer};
use super::data::{shuffle, TrainingData};
use super::network::GaussianNet;
use super::train::Observer;
use super::warm_up::{holdout_metrics, train_epoch};
use super::TrainError;
use crate::config::ModelConfig;

/// One member's progress, as checkpointed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Member {
    best_epoch: usize,
    best_mse: f32,
    order: Vec<usize>,
    rng: u64,
    adam_t: usize,
}

/// The ensemble's progress, as checkpointed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Progress {
    epochs: usize,
    since_improvement: usize,
    members: Vec<Member>,
}

/// What each member ended with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointOutcome {
    /// The member's best holdout MSE.
    pub holdout_mse: f32,
    /// The epoch of its best snapshot.
    pub best_epoch: usize,
}

fn put(tensors: &mut HashMap<String, Tensor>, prefix: &str, list: &[Tensor]) {
    for (i, t) in list.iter().enumerate() {
        tensors.insert(format!("{prefix}.{i}"), t.clone());
    }
}

/// Warms up `nets` together (each with the seed stream in `rngs`), checkpointing into
/// `checkpoint_base` (`ensemble.checkpoint*` beside it) and resuming from it when `resume`;
/// leaves every member at its best epoch. Returns each member's outcome, the epochs run, and
/// the checkpointer, for the caller to remove once the members are saved.
#[allow(clippy::too_many_arguments)] // one call site, ensemble.rs; the arguments are the run
pub fn joint_warm_up(
    nets: &[GaussianNet],
    mut rngs: Vec<SplitMix64>,
    data: &TrainingData,
    cfg: &ModelConfig,
    checkpoint_base: &Path,
    identity: &str,
    dataset_sha256: &str,
    resume: bool,
    observer: &mut dyn Observer,
) -> Result<(Vec<JointOutcome>, usize, Checkpointer), TrainError> {
    let w = &cfg.warm_up;
    let kind = super::export::rules(cfg).penalty.kind;
    let mut adams =
        nets.iter().map(|n| Adam::new(n.vars(), w.lr)).collect::<Result<Vec<_>, _>>()?;
    let mut best: Vec<Vec<Tensor>> = nets.iter().map(|n| n.snapshot()).collect::<Result<_, _>>()?;
    let mut progress = Progress {
        epochs: 0,
        since_improvement: 0,
        members: nets
            .iter()
            .map(|n| {
                Ok(Member {
                    best_epoch: 0,
                    best_mse: holdout_metrics(n, data, kind)?.mse,
                    order: data.train.clone(),
                    rng: 0,
                    adam_t: 0,
                })
            })
            .collect::<Result<_, TrainError>>()?,
    };
    let mut checkpoint = Checkpointer::new(checkpoint_base, identity, dataset_sha256);
    // A resume cuts the log back to the checkpoint, so the resumed run logs what an unkilled one does.
    checkpoint.track_metrics(observer.metrics_file(), resume);
    observer.phase("ensemble warm-up (epochs)", w.max_epochs as u64);
    if resume {
        if let Some((saved, tensors)) = checkpoint.load_tensors::<Progress>(&Device::Cpu)? {
            if saved.members.len() != nets.len() {
                return Err(TrainError::Checkpoint(format!(
                    "the ensemble checkpoint holds {} members, the run has {}",
                    saved.members.len(),
                    nets.len()
                )));
            }
            for (k, net) in nets.iter().enumerate() {
                let n = best[k].len();
                net.restore(&list_of(&tensors, &format!("m{k}.net"), n)?)?;
                best[k] = list_of(&tensors, &format!("m{k}.best"), n)?;
                let moments = adams[k].moments().0.len();
                adams[k].restore(
                    list_of(&tensors, &format!("m{k}.adam.m"), moments)?,
                    list_of(&tensors, &format!("m{k}.adam.v"), moments)?,
                    saved.members[k].adam_t,
                )?;
                rngs[k] = SplitMix64::new(saved.members[k].rng);
            }
            progress = saved;
            observer.resumed_at(progress.epochs as u64);
            observer.message(&format!(
                "resumed the ensemble's warm-up after epoch {}",
                progress.epochs
            ));
        }
    }
    while progress.epochs < w.max_epochs && progress.since_improvement < w.patience {
        progress.epochs += 1;
        let epoch = progress.epochs;
        let mut improved = 0;
        let mut record = Vec::new();
        let results =
            member_epochs(nets, &mut adams, &mut progress.members, &mut rngs, data, cfg, kind)
                .map_err(|e| e.in_epoch(epoch))?;
        for (k, (net, (nll, mse))) in nets.iter().zip(results).enumerate() {
            let m = &mut progress.members[k];
            if (m.best_mse - mse) / m.best_mse.max(f32::MIN_POSITIVE) > w.min_improvement as f32 {
                (m.best_mse, m.best_epoch) = (mse, epoch);
                best[k] = net.snapshot()?;
                improved += 1;
            }
            (m.rng, m.adam_t) = (rngs[k].state(), adams[k].t);
            record.push(serde_json::json!({"member": k, "train_nll": nll, "holdout_mse": mse, "best_epoch": m.best_epoch}));
        }
        progress.since_improvement = if improved > 0 { 0 } else { progress.since_improvement + 1 };
        observer.record(&serde_json::json!({
            "phase": "ensemble-warm-up", "epoch": epoch, "max_epochs": w.max_epochs, "improved": improved, "members": record,
        }));
        observer.advance(1);
        let mut tensors = HashMap::new();
        for (k, net) in nets.iter().enumerate() {
            put(&mut tensors, &format!("m{k}.net"), &net.snapshot()?);
            put(&mut tensors, &format!("m{k}.best"), &best[k]);
            let (m, v) = adams[k].moments();
            put(&mut tensors, &format!("m{k}.adam.m"), m);
            put(&mut tensors, &format!("m{k}.adam.v"), v);
        }
        checkpoint.save_tensors(&tensors, &progress)?;
    }
    for (net, b) in nets.iter().zip(&best) {
        net.restore(b)?;
    }
    observer.message(&format!(
        "ensemble warm-up: {} epochs ({}), best holdout MSE per member {:?}",
        progress.epochs,
        if progress.since_improvement >= w.patience { "no member improved" } else { "max_epochs" },
        progress.members.iter().map(|m| (m.best_mse * 1e4).round() / 1e4).collect::<Vec<_>>()
    ));
    let outcomes = progress
        .members
        .iter()
        .map(|m| JointOutcome { holdout_mse: m.best_mse, best_epoch: m.best_epoch })
        .collect();
    Ok((outcomes, progress.epochs, checkpoint))
}

/// One epoch of every member (shuffle its order, one pass, its holdout MSE), `cfg.threads`
/// members at a time on scoped threads; the members left over when the threads do not divide
/// them (7 on 2: 3 each, then one) train after, each batch's two halves on two threads (the
/// warm-up's own split, the same bits as one thread). Each member's work touches only its own
/// network, optimiser, order and stream, so the results are the same however the members are
/// spread. Returns each member's mean NLL and holdout MSE, in member order.
fn member_epochs(
    nets: &[GaussianNet],
    adams: &mut [Adam],
    members: &mut [Member],
    rngs: &mut [SplitMix64],
    data: &TrainingData,
    cfg: &ModelConfig,
    kind: emo_core::format::PenaltyKind,
) -> Result<Vec<(f64, f32)>, TrainError> {
    let one = |(((net, adam), m), rng): Job<'_>, parallel: bool| {
        shuffle(&mut m.order, rng);
        let nll = train_epoch(net, adam, data, &m.order, cfg, parallel)?;
        if let Some(c) = net.crossed_bounds()? {
            return Err(TrainError::crossed("a member", c));
        }
        Ok::<_, TrainError>((nll, holdout_metrics(net, data, kind)?.mse))
    };
    let mut jobs: Vec<Job<'_>> =
        nets.iter().zip(adams.iter_mut()).zip(members.iter_mut()).zip(rngs.iter_mut()).collect();
    let threads = cfg.threads.clamp(1, jobs.len().max(1));
    if threads == 1 {
        return jobs.into_iter().map(|job| one(job, false)).collect();
    }
    let spread = jobs.len() - jobs.len() % threads;
    let left_over = jobs.split_off(spread);
    let mut buckets: Vec<Vec<_>> = (0..threads).map(|_| Vec::new()).collect();
    for (k, job) in jobs.into_iter().enumerate() {
        buckets[k % threads].push((k, job));
    }
    let mut out: Vec<Option<Result<(f64, f32), TrainError>>> =
        (0..nets.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let one = &one;
        let handles: Vec<_> = buckets
            .into_iter()
            .map(|bucket| {
                scope.spawn(move || {
                    bucket.into_iter().map(|(k, job)| (k, one(job, false))).collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            match h.join() {
                Ok(results) => {
                    for (k, r) in results {
                        out[k] = Some(r);
                    }
                }
                Err(_) => {
                    out.iter_mut().filter(|o| o.is_none()).for_each(|o| {
                        *o = Some(Err(TrainError::Diverged(
                            "a member's training thread panicked".into(),
                        )))
                    });
                }
            }
        }
    });
    for (k, job) in left_over.into_iter().enumerate() {
        out[spread + k] = Some(one(job, true));
    }
    out.into_iter()
        .map(|o| o.unwrap_or_else(|| Err(TrainError::Diverged("a member was not trained".into()))))
        .collect()
}

/// One member's training state in [`member_epochs`].
type Job<'a> = (((&'a GaussianNet, &'a mut Adam), &'a mut Member), &'a mut SplitMix64);
