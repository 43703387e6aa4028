//! Algorithm 4 (`emo-informed`): the regularisation explores with the current policy.
//!
//! After the warm-up, `informed.rounds` times: K3 regularisation steps whose rollout pool is
//! drawn with the current SAC policy as `pi_e` (instead of uniform actions), then K4 policy
//! epochs in the model as it is now. Policy learning then goes on in the final model until
//! `policy.epochs`. The network is trained in place: the MDP the learner rolls out in holds a
//! clone of it, which shares its variables. Checkpoints are taken after every policy epoch
//! (network, regulariser and learner together), so `--resume` continues inside a round.

use std::collections::HashMap;
use std::time::Instant;

use candle_core::{Device, Tensor};
use emo_core::SplitMix64;

use super::checkpoint;
use super::mdp::EmoMdp;
use super::run::{
    check_shapes, checkpoint_identity, finish, new_learner, PolicyError, PolicyOutcome, PolicyRun,
};
use crate::config::ModelConfig;
use crate::dataset::Dataset;
use crate::files::AgentFiles;
use crate::model::checkpoint::Checkpointer;

use crate::model::export::{export, rules as config_rules, Provenance};
use crate::model::network::GaussianNet;
use crate::model::regularise::{Regulariser, Target};
use crate::model::train::{purpose, stream, training_data, Observer};
use crate::model::TrainError;
use crate::pipeline::Method;
use crate::sac::online::OnlineError;

/// Runs algorithm 4 from the warm-up model `warm_up_model`; returns the agent (whose dynamics
/// are the final, policy-informed model) and the final model file.
pub fn learn_informed(
    warm_up_model: &[u8],
    ds: &Dataset,
    env_name: &str,
    cfg: &ModelConfig,
    files: &AgentFiles,
    resume: bool,
    observer: &mut dyn Observer,
) -> Result<(PolicyOutcome, Vec<u8>), PolicyError> {
    let started = Instant::now();
    let dev = Device::Cpu;
    let file = emo_core::Model::load(warm_up_model)
        .map_err(|source| PolicyError::Model { path: files.agent.clone(), source })?;
    let mut net = GaussianNet::from_file(&file.file().dynamics, &dev)?;
    net.learn_log_var_min = cfg.network.learn_log_var_min;
    // The same split as the warm-up (same stream), so L1 sees the rows the warm-up did.
    let data = training_data(ds, cfg);
    let rules = config_rules(cfg);
    let mdp = EmoMdp::new(net.clone(), rules, ds.obs_dim, ds.act_dim, cfg.policy.stochastic_model);
    let mut env = emo_env::make(env_name)?;
    check_shapes(ds, &mdp, env.as_ref())?;
    let mut learner = new_learner(ds, env.as_ref(), cfg)?;
    // `net` is the warm-up model until a checkpoint is restored into it below.
    let mut reg = Regulariser::new(&net, &net, cfg)?;
    let warm_sha = crate::dataset::sha256_hex(warm_up_model);
    let identity = checkpoint_identity(Some(Method::EmoInformed), env_name, cfg, &warm_sha, rules);
    let mut ckpt = Checkpointer::new(&files.agent, &identity, &ds.sha256);
    ckpt.track_metrics(observer.metrics_file(), resume);
    if resume {
        if let Some(tensors) = checkpoint::restore(&mut ckpt, &mut learner)? {
            let list = |p: &str| {
                (0..)
                    .map_while(|i| tensors.get(&format!("{p}.{i}")).cloned())
                    .collect::<Vec<Tensor>>()
            };
            net.restore(&list("informed.net"))?;
            let progress = learner.state.informed.unwrap_or_default();
            reg.adam_mut().restore(
                list("informed.adam.m"),
                list("informed.adam.v"),
                progress.adam_t,
            )?;
            reg.report.iterations = progress.model_steps;
            observer.message(&format!(
                "resumed algorithm 4 after epoch {} (round {})",
                learner.state.epoch, progress.rounds
            ));
        }
    }
    // Each round's K3 block draws from its own stream, derived from the run's seed and the
    // round alone: a resumed run (whose checkpoint holds no stream) draws what an unbroken one
    // does. (Chaining each round's stream from the last one's end reset it on a resume.)
    let base = stream(cfg.seed, purpose::REGULARISE).state();
    let inf = cfg.informed.clone();
    let p = &cfg.policy;
    observer.phase("emo-informed (SAC updates)", (p.epochs * p.steps_per_epoch) as u64);
    observer.resumed_at((learner.state.epoch * p.steps_per_epoch) as u64);
    let every = p.checkpoint_every;
    let save = |ckpt: &mut Checkpointer,
                l: &super::learner::Learner,
                net: &GaussianNet,
                reg: &Regulariser|
     -> Result<(), TrainError> {
        let mut extra: HashMap<String, Tensor> = HashMap::new();
        for (i, t) in net.snapshot()?.into_iter().enumerate() {
            extra.insert(format!("informed.net.{i}"), t);
        }
        let (m, v) = reg.adam().moments();
        for (i, (m, v)) in m.iter().zip(v).enumerate() {
            extra.insert(format!("informed.adam.m.{i}"), m.clone());
            extra.insert(format!("informed.adam.v.{i}"), v.clone());
        }
        checkpoint::save(ckpt, l, &extra.into_iter().collect::<Vec<_>>())
    };
    loop {
        let mut progress = learner.state.informed.unwrap_or_default();
        if progress.rounds >= inf.rounds {
            break;
        }
        // The K3 block of this round, unless a resumed run already did it.
        let round_model_end = (progress.rounds + 1) * inf.model_steps;
        if progress.model_steps < round_model_end {
            let mut pi_e = learner.sac.actor.clone();
            let mut step_rng = SplitMix64::new(base ^ progress.rounds as u64);
            for it in progress.model_steps..round_model_end {
                reg.step(
                    it,
                    Target { net: &net, data: &data, cfg },
                    &mut pi_e,
                    &mut step_rng,
                    &mut crate::model::train::Quiet,
                )?;
            }
            reg.settle(&net)?;
            progress.model_steps = round_model_end;
            progress.adam_t = reg.adam().t;
            learner.state.informed = Some(progress);
        }
        let until = (progress.rounds + 1) * inf.policy_epochs;
        learner.run_epochs(until, &mdp, env.as_mut(), observer, &mut |l| {
            if l.state.epoch % every == 0 {
                save(&mut ckpt, l, &net, &reg).map_err(|e| OnlineError::Hook(e.to_string()))?;
            }
            Ok(())
        })?;
        progress.rounds += 1;
        learner.state.informed = Some(progress);
        if learner.state.epoch >= p.epochs {
            break;
        }
    }
    learner.run_epochs(p.epochs, &mdp, env.as_mut(), observer, &mut |l| {
        if l.state.epoch % every == 0 && l.state.epoch < cfg.policy.epochs {
            save(&mut ckpt, l, &net, &reg).map_err(|e| OnlineError::Hook(e.to_string()))?;
        }
        Ok(())
    })?;
    let model = export(&net, cfg, &Provenance::of(ds, cfg))?;
    let outcome = {
        let loaded = emo_core::Model::load(&model)
            .map_err(|source| PolicyError::Model { path: files.agent.clone(), source })?;
        // The run as the policy stage sees it, with the final model.
        let run = PolicyRun {
            mdp: &mdp,
            model: loaded.file(),
            rules,
            dataset: ds,
            env: env_name,
            config: cfg,
            method: Some(Method::EmoInformed),
            model_sha256: &warm_sha,
            files,
            resume,
        };
        // The model changed as the policy learned: the report measures the final one on D.
        let on_data = super::on_data::on_data(&mdp, ds, cfg.seed)?;
        finish(&run, &learner, started, &mut ckpt, on_data)?
    };
    Ok((outcome, model))
}
