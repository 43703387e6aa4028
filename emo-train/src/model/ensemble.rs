//! The `mopo` baseline's model: an ensemble of the same Gaussian networks, each warmed up
//! (equation 2) from its own initialisation on the same split, the `elites` with the lowest
//! holdout MSE kept (MOPO's recipe, docs/reference.md section 5). No regularisation: MOPO's
//! uncertainty is the disagreement-free `max_k ||sigma_k||` of the elites.
//!
//! Each finished member is written as `member-K.emo` in the ensemble's folder (with its
//! holdout MSE, recipe and the file's sha256 in `member-K.json`), so a killed run resumes at the
//! member it was training; a member of another recipe (dataset, seed, network, warm-up), or
//! whose file is not the one its report hashed, is trained again.

use std::path::{Path, PathBuf};

use candle_core::Device;
use serde::{Deserialize, Serialize};

use super::export::{export, Provenance};
use super::joint_warm_up::joint_warm_up;
use super::network::GaussianNet;
use super::train::{checked_training_data, purpose, stream, Observer};
use super::warm_up::warm_up;
use super::TrainError;
use crate::config::{EnsembleStopping, ModelConfig};
use crate::dataset::{sha256_hex, Dataset};
use crate::output::{write_atomic, write_json};

/// One trained member.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MemberReport {
    /// Its index.
    pub index: usize,
    /// Its holdout MSE after the warm-up.
    pub holdout_mse: f32,
    /// Warm-up epochs.
    pub epochs: usize,
    /// What the member depends on (dataset hash, seed, network and warm-up settings): a member
    /// of another recipe is retrained, not reused, by a resumed run.
    pub recipe: String,
    /// The sha256 of its `.emo` (hex), so that a resumed run keeps the file this report
    /// describes (its holdout MSE picks the elites), not another one copied or left over in its
    /// place. Absent in the reports of emo-train before it (those are kept on the recipe alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sha256: Option<String>,
}

/// The recipe string of the members of `cfg` on `ds`.
pub fn recipe(ds: &Dataset, cfg: &ModelConfig) -> String {
    let mut r = format!(
        "{} seed {} {:?} {:?} {:?} {}",
        ds.sha256,
        cfg.seed,
        cfg.network,
        cfg.warm_up,
        cfg.mdp.reward,
        cfg.mdp.task.map_or("", emo_core::Task::name)
    );
    // Members trained jointly depend on how many trained together (member-by-member recipes
    // keep their old form, so their files stay valid).
    if cfg.ensemble.stopping == EnsembleStopping::Joint {
        r.push_str(&format!(" joint of {}", cfg.ensemble.members));
    }
    r
}

/// The trained ensemble.
#[derive(Debug)]
pub struct Ensemble {
    /// The elites' files (same order).
    pub elite_files: Vec<Vec<u8>>,
    /// Every member's network, in member order (MOPO's penalty may run over all of them).
    pub all: Vec<GaussianNet>,
    /// The elites as indices into `all`, best first.
    pub elite_members: Vec<usize>,
    /// Every member.
    pub members: Vec<MemberReport>,
    /// Weights and biases of all members together.
    pub parameter_count: usize,
}

/// Trains (or, with `resume`, finishes) the ensemble of `cfg.ensemble` on `ds`, writing the
/// members into `dir`.
pub fn train_ensemble(
    ds: &Dataset,
    cfg: &ModelConfig,
    dir: &Path,
    resume: bool,
    observer: &mut dyn Observer,
) -> Result<Ensemble, TrainError> {
    let dev = Device::Cpu;
    let e = &cfg.ensemble;
    let data = checked_training_data(ds, cfg)?;
    std::fs::create_dir_all(dir)
        .map_err(|err| TrainError::Checkpoint(format!("{}: {err}", dir.display())))?;
    let (mut members, mut files) = (Vec::new(), Vec::new());
    if e.stopping == EnsembleStopping::Joint {
        (members, files) = train_jointly(ds, cfg, &data, dir, resume, observer)?;
    }
    for k in members.len()..e.members {
        if let Some((report, bytes)) = resume.then(|| kept_member(ds, cfg, dir, k)).flatten() {
            observer.message(&format!(
                "member {k}: kept from the earlier run (holdout MSE {:.5})",
                report.holdout_mse
            ));
            members.push(report);
            files.push(bytes);
            continue;
        }
        let seed = cfg.seed.wrapping_add(1000 * (k as u64 + 1));
        let net = GaussianNet::new(&cfg.network, &data, &mut stream(seed, purpose::INIT), &dev)?;
        let warm =
            warm_up(&net, &data, cfg, &mut stream(seed, purpose::WARM_UP), observer, None, None)?;
        let report = MemberReport {
            index: k,
            holdout_mse: warm.best_holdout_mse,
            epochs: warm.epochs,
            recipe: recipe(ds, cfg),
            sha256: None,
        };
        let (report, bytes) = save_member(dir, &net, ds, cfg, report)?;
        observer.message(&format!(
            "member {k}: holdout MSE {:.5} after {} epochs",
            report.holdout_mse, report.epochs
        ));
        members.push(report);
        files.push(bytes);
    }
    // Every member as the policy stage sees it: read back from its file, once (a kept member
    // has no network in memory, and a trained one is used as exported).
    let all = files
        .iter()
        .map(|b| Ok(GaussianNet::from_file(&emo_core::Model::load(b)?.file().dynamics, &dev)?))
        .collect::<Result<Vec<_>, TrainError>>()?;
    let parameter_count = all.iter().map(GaussianNet::parameter_count).sum();
    let mut order: Vec<usize> = (0..members.len()).collect();
    order.sort_by(|&a, &b| members[a].holdout_mse.total_cmp(&members[b].holdout_mse));
    order.truncate(e.elites);
    let elite_files = order.iter().map(|&i| files[i].clone()).collect();
    Ok(Ensemble { elite_files, all, elite_members: order, members, parameter_count })
}

impl Ensemble {
    /// The elites' networks, best first: clones of members of `all`, sharing their variables
    /// (nothing trains them after the warm-up).
    pub fn elites(&self) -> Vec<GaussianNet> {
        self.elite_members.iter().map(|&i| self.all[i].clone()).collect()
    }
}

/// Member `k` of an earlier run in `dir`, when its file and report are there, its recipe is
/// this run's, and the file is the one its report hashed (where the report has a hash).
fn kept_member(
    ds: &Dataset,
    cfg: &ModelConfig,
    dir: &Path,
    k: usize,
) -> Option<(MemberReport, Vec<u8>)> {
    let (file, report) = member_files(dir, k);
    let report: MemberReport = serde_json::from_slice(&std::fs::read(report).ok()?).ok()?;
    (report.recipe == recipe(ds, cfg)).then_some(())?;
    let bytes = std::fs::read(file).ok()?;
    report.sha256.as_ref().is_none_or(|h| *h == sha256_hex(&bytes)).then_some(())?;
    Some((report, bytes))
}

/// The members of a jointly trained run kept on resume: every member of this recipe, or none
/// (they trained together; a part of them is not this run's ensemble).
fn kept_members(ds: &Dataset, cfg: &ModelConfig, dir: &Path) -> Option<Members> {
    (0..cfg.ensemble.members)
        .map(|k| kept_member(ds, cfg, dir, k))
        .collect::<Option<Vec<_>>>()
        .map(|kept| kept.into_iter().unzip())
}

/// Finished members: their reports and their files' bytes.
type Members = (Vec<MemberReport>, Vec<Vec<u8>>);

/// The ensemble trained with the joint stopping rule ([`joint_warm_up`]); with `resume`, a
/// finished ensemble of this recipe is kept, and an unfinished one continues from its
/// checkpoint.
fn train_jointly(
    ds: &Dataset,
    cfg: &ModelConfig,
    data: &super::data::TrainingData,
    dir: &Path,
    resume: bool,
    observer: &mut dyn Observer,
) -> Result<Members, TrainError> {
    let dev = Device::Cpu;
    let e = &cfg.ensemble;
    if let Some((reports, files)) = resume.then(|| kept_members(ds, cfg, dir)).flatten() {
        observer.message(&format!("ensemble: {} members kept from the earlier run", reports.len()));
        return Ok((reports, files));
    }
    let seeds: Vec<u64> =
        (0..e.members).map(|k| cfg.seed.wrapping_add(1000 * (k as u64 + 1))).collect();
    let nets = seeds
        .iter()
        .map(|&s| GaussianNet::new(&cfg.network, data, &mut stream(s, purpose::INIT), &dev))
        .collect::<candle_core::Result<Vec<_>>>()?;
    let rngs = seeds.iter().map(|&s| stream(s, purpose::WARM_UP)).collect();
    let base = dir.join("ensemble.emo");
    let (outcomes, epochs, mut checkpoint) = joint_warm_up(
        &nets,
        rngs,
        data,
        cfg,
        &base,
        &recipe(ds, &cfg.without_epoch_cap()),
        &ds.sha256,
        resume,
        observer,
    )?;
    let (mut reports, mut files) = (Vec::new(), Vec::new());
    for (k, (net, o)) in nets.iter().zip(&outcomes).enumerate() {
        let report = MemberReport {
            index: k,
            holdout_mse: o.holdout_mse,
            epochs,
            recipe: recipe(ds, cfg),
            sha256: None,
        };
        let (report, bytes) = save_member(dir, net, ds, cfg, report)?;
        files.push(bytes);
        observer.message(&format!(
            "member {k}: holdout MSE {:.5} (best at epoch {} of {epochs})",
            o.holdout_mse, o.best_epoch
        ));
        reports.push(report);
    }
    // Only now that every member is on disk.
    checkpoint.remove();
    Ok((reports, files))
}

/// The file names of member `k` in an ensemble folder: the model and its report.
pub fn member_files(dir: &Path, k: usize) -> (PathBuf, PathBuf) {
    (dir.join(format!("member-{k}.emo")), dir.join(format!("member-{k}.json")))
}

/// Writes one finished member of `cfg`'s ensemble on `ds` into `dir` (its `.emo`, lambda the
/// ensemble's, and `report` with the file's sha256), atomically, the report last; returns the
/// report as written and the model's bytes. A resumed run keeps a member written here when
/// its recipe is the run's and its file is the one the report hashed.
pub fn save_member(
    dir: &Path,
    net: &GaussianNet,
    ds: &Dataset,
    cfg: &ModelConfig,
    report: MemberReport,
) -> Result<(MemberReport, Vec<u8>), TrainError> {
    let mut member_cfg = cfg.clone();
    member_cfg.mdp.lambda = cfg.ensemble.lambda;
    let bytes = export(net, &member_cfg, &Provenance::of(ds, &member_cfg))?;
    let report = MemberReport { sha256: Some(sha256_hex(&bytes)), ..report };
    let (file, report_path) = member_files(dir, report.index);
    write_atomic(&file, &bytes).map_err(|err| TrainError::Checkpoint(err.to_string()))?;
    write_json(&report_path, &report).map_err(|err| TrainError::Checkpoint(err.to_string()))?;
    Ok((report, bytes))
}
