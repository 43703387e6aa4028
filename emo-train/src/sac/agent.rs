//! One SAC agent: the actor, twin critics with target copies, `log alpha`, and their optimisers.
//!
//! [`Sac::update`] is one gradient step of each part, in the usual order: the critics towards
//! `r + gamma (1 - done) (min_k Q'_k(s', a') - alpha log pi(a' | s'))` with `a' ~ pi(s')`; the
//! actor towards `min_k Q_k(s, a~) - alpha log pi(a~ | s)`; alpha towards the target entropy;
//! then the targets move by `tau`.

use candle_core::{Device, Tensor, Var};
use emo_core::SplitMix64;
use serde::Serialize;

use super::actor::{noise, Actor};
use super::critic::Critic;
use super::fused::{BatchRows, FusedSac};
use super::replay::Batch;
use crate::config::SacConfig;
use crate::model::adam::Adam;

/// What an update measured.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct UpdateMetrics {
    /// Mean squared TD error of both critics, summed.
    pub critic_loss: f32,
    /// `mean(alpha log pi - min Q)`.
    pub actor_loss: f32,
    /// The entropy weight after the update.
    pub alpha: f32,
    /// `-mean(log pi)`, an estimate of the policy's entropy.
    pub entropy: f32,
    /// Mean `Q_1(s, a)` of the batch.
    pub q: f32,
    /// The behaviour-cloning gap `mean (pi(s) - a_D)^2` (deterministic actions) over the batch's rows from D and their
    /// action dimensions (0 when [`Sac::bc_weight`] is 0 or no row is D's).
    pub bc: f32,
}

/// SAC's optimisers, one per loss.
#[derive(Debug)]
pub struct Optimisers {
    /// The actor's, on `alpha log pi - min Q`.
    pub actor: Adam,
    /// Both critics', on the sum of their TD errors.
    pub critics: Adam,
    /// `log alpha`'s, towards the target entropy.
    pub alpha: Adam,
}

impl Optimisers {
    /// The three in checkpoint order: checkpoints name them `adam0` (actor), `adam1`
    /// (critics), `adam2` (alpha).
    fn in_order(&self) -> [&Adam; 3] {
        [&self.actor, &self.critics, &self.alpha]
    }

    fn in_order_mut(&mut self) -> [&mut Adam; 3] {
        [&mut self.actor, &mut self.critics, &mut self.alpha]
    }
}

/// The agent.
#[derive(Debug)]
pub struct Sac {
    /// The policy.
    pub actor: Actor,
    /// The twin critics.
    pub critics: [Critic; 2],
    /// Their targets.
    pub targets: [Critic; 2],
    /// `log alpha`, `[1]`.
    pub log_alpha: Var,
    /// The three optimisers.
    pub optimisers: Optimisers,
    /// Updates done.
    pub updates: usize,
    /// Whether each update fits the twin critics on two threads at once (the run's `threads`
    /// of 2 or more): the same gradients, bit for bit, as one after the other (tested).
    pub parallel_critics: bool,
    /// The weight of behaviour cloning in the actor's loss, `bc_weight * mean|min Q| *
    /// mean (pi(s) - a_D)^2` over the batch's rows from D (`pi(s)` deterministic) (`policy.bc_weight`; 0: SAC's loss).
    pub bc_weight: f32,
    /// The fused path's state since the last [`Sac::settle`] ([`Sac::update_rows`]).
    fused: Option<FusedSac>,
    target_entropy: f64,
    cfg: SacConfig,
}

impl Sac {
    /// A fresh agent for states of `obs_dim` and actions in `[low, high]`.
    pub fn new(
        obs_dim: usize,
        low: &[f32],
        high: &[f32],
        cfg: &SacConfig,
        rng: &mut SplitMix64,
    ) -> candle_core::Result<Sac> {
        let dev = Device::Cpu;
        let act_dim = low.len();
        let actor = Actor::new(
            obs_dim,
            low,
            high,
            &cfg.hidden,
            (cfg.log_std_min, cfg.log_std_max),
            rng,
            &dev,
        )?;
        let critics = [
            Critic::new(obs_dim + act_dim, &cfg.hidden, rng, &dev)?,
            Critic::new(obs_dim + act_dim, &cfg.hidden, rng, &dev)?,
        ];
        let targets = [critics[0].deep_copy()?, critics[1].deep_copy()?];
        let log_alpha =
            Var::from_tensor(&Tensor::from_vec(vec![cfg.initial_alpha.ln() as f32], 1, &dev)?)?;
        let critic_vars = critics.iter().flat_map(Critic::vars).collect();
        let optimisers = Optimisers {
            actor: Adam::new(actor.vars(), cfg.actor_lr)?,
            critics: Adam::new(critic_vars, cfg.critic_lr)?,
            alpha: Adam::new(vec![log_alpha.clone()], cfg.alpha_lr)?,
        };
        Ok(Sac {
            actor,
            critics,
            targets,
            log_alpha,
            optimisers,
            updates: 0,
            parallel_critics: false,
            bc_weight: 0.0,
            fused: None,
            target_entropy: -cfg.target_entropy_scale * act_dim as f64,
            cfg: cfg.clone(),
        })
    }

    /// The entropy weight alpha, as the losses use it (`min(e^log_alpha, max_alpha)`).
    pub fn alpha(&self) -> candle_core::Result<f32> {
        self.used_alpha()?.squeeze(0)?.to_scalar::<f32>()
    }

    /// `e^log_alpha`, clamped to `max_alpha` where the config sets one, detached: `[1]`.
    fn used_alpha(&self) -> candle_core::Result<Tensor> {
        let alpha = self.log_alpha.as_tensor().exp()?.detach();
        match self.cfg.max_alpha {
            Some(max) => alpha.clamp(0.0, max),
            None => Ok(alpha),
        }
    }

    /// Sets the actor's learning rate for policy epoch `epoch` of `epochs` by the config's
    /// schedule (a resumed run computes the same rate from the epoch count).
    pub fn schedule_actor_lr(&mut self, epoch: usize, epochs: usize) {
        self.optimisers.actor.lr =
            self.cfg.actor_lr_schedule.rate(self.cfg.actor_lr, epoch, epochs);
    }

    fn min_q(critics: &[Critic; 2], x: &Tensor) -> candle_core::Result<Tensor> {
        critics[0].forward(x)?.minimum(&critics[1].forward(x)?)
    }

    /// The agent's settings.
    pub fn config(&self) -> &SacConfig {
        &self.cfg
    }

    /// The entropy target of alpha's loss, `-scale |A|`.
    pub fn target_entropy(&self) -> f64 {
        self.target_entropy
    }

    /// One update on `rows` by the fused path ([`super::fused`]): the same update as
    /// [`Sac::update`], without a graph. Its steps reach the agent's variables (`actor`,
    /// `critics`, ..., the optimisers) at the next [`Sac::settle`].
    pub fn update_rows(
        &mut self,
        rows: BatchRows<'_>,
        rng: &mut SplitMix64,
    ) -> candle_core::Result<UpdateMetrics> {
        if self.fused.is_none() {
            self.fused = Some(FusedSac::load(self)?);
        }
        let o = &self.optimisers;
        let lrs = [o.actor.lr, o.critics.lr, o.alpha.lr];
        let Some(fused) = self.fused.as_mut() else {
            return Err(candle_core::Error::Msg("the fused state was not loaded".into()));
        };
        fused.parallel = self.parallel_critics;
        fused.bc_weight = self.bc_weight;
        let metrics = fused.update(rows, lrs, rng);
        self.updates += 1;
        Ok(metrics)
    }

    /// Writes the steps of [`Sac::update_rows`] since the last call into the agent's variables
    /// and optimisers: before anything reads them (acting, evaluation, checkpoints, export).
    pub fn settle(&mut self) -> candle_core::Result<()> {
        if let Some(fused) = self.fused.take() {
            fused.store(self)?;
        }
        Ok(())
    }

    /// Actions for `n` states (row-major) from the actor as it is now, the steps of
    /// [`Sac::update_rows`] not yet settled included: the same draws and numbers as
    /// [`super::actor::Actor::act`] on a settled agent (tested in `sac::fused`).
    pub fn act(
        &self,
        obs: &[f32],
        n: usize,
        stochastic: bool,
        rng: &mut SplitMix64,
    ) -> candle_core::Result<Vec<f32>> {
        match &self.fused {
            Some(fused) => Ok(fused.policy().act(obs, n, stochastic, rng)),
            None => self.actor.act(obs, n, stochastic, rng),
        }
    }

    /// Whether steps of [`Sac::update_rows`] are waiting for [`Sac::settle`].
    pub fn unsettled(&self) -> bool {
        self.fused.is_some()
    }

    /// One update on `batch`, by a chain of candle ops (settling the fused path first).
    pub fn update(
        &mut self,
        batch: &Batch,
        rng: &mut SplitMix64,
    ) -> candle_core::Result<UpdateMetrics> {
        self.settle()?;
        let n = batch.reward.dims1()?;
        let a = self.actor.act_dim();
        let dev = batch.obs.device().clone();
        let alpha = self.used_alpha()?;

        // Critics.
        let next = self.actor.sample(&batch.next_obs, &noise(n, a, rng, &dev)?)?;
        let x_next = Tensor::cat(&[&batch.next_obs, &next.action], 1)?;
        let soft_next =
            (Self::min_q(&self.targets, &x_next)? - next.log_prob.broadcast_mul(&alpha)?)?;
        let not_done = batch.done.affine(-1.0, 1.0)?;
        let y = (&batch.reward + (soft_next * not_done)?.affine(self.cfg.gamma, 0.0)?)?.detach();
        let x = Tensor::cat(&[&batch.obs, &batch.act], 1)?;
        let (q1, critic_loss) = self.critic_step(&x, &y)?;

        // Actor: its gradient reaches the critics' weights too, but only the actor's optimiser
        // steps on it.
        let new = self.actor.sample(&batch.obs, &noise(n, a, rng, &dev)?)?;
        let q_new = Self::min_q(&self.critics, &Tensor::cat(&[&batch.obs, &new.action], 1)?)?;
        let actor_loss = (new.log_prob.broadcast_mul(&alpha)? - &q_new)?.mean_all()?;
        // Behaviour cloning on D's rows (the first `batch.behaviour`): their deterministic
        // actions against D's, weighted by the batch's mean |min Q| held fixed.
        let k = batch.behaviour.min(n);
        let (loss, bc) = if self.bc_weight > 0.0 && k > 0 {
            let det = self.actor.deterministic(&batch.obs.narrow(0, 0, k)?)?;
            let gap = (det - batch.act.narrow(0, 0, k)?)?.sqr()?.mean_all()?;
            let coef = q_new.abs()?.mean_all()?.detach().affine(f64::from(self.bc_weight), 0.0)?;
            ((&actor_loss + (&gap * coef)?)?, gap.to_scalar::<f32>()?)
        } else {
            (actor_loss.clone(), 0.0)
        };
        let grads = loss.backward()?;
        self.optimisers.actor.step(&grads)?;

        // Alpha: minimise -log_alpha * (log pi + target entropy).
        let log_prob = new.log_prob.detach();
        if self.cfg.auto_alpha {
            let gap = log_prob.affine(1.0, self.target_entropy)?.mean_all()?;
            let alpha_loss = (self.log_alpha.as_tensor().squeeze(0)? * gap)?.neg()?;
            self.optimisers.alpha.backward_step(&alpha_loss)?;
        }

        // Targets.
        let tau = self.cfg.tau;
        for (target, online) in self.targets.iter().zip(&self.critics) {
            for (t, o) in target.vars().iter().zip(online.vars()) {
                t.set(&((t.as_tensor() * (1.0 - tau))? + (o.as_tensor().detach() * tau)?)?)?;
            }
        }
        self.updates += 1;
        Ok(UpdateMetrics {
            critic_loss: critic_loss.to_scalar::<f32>()?,
            actor_loss: actor_loss.to_scalar::<f32>()?,
            alpha: self.alpha()?,
            entropy: -log_prob.mean_all()?.to_scalar::<f32>()?,
            q: q1.mean_all()?.to_scalar::<f32>()?,
            bc,
        })
    }

    /// The critics' squared errors against `y` and one Adam step on their sum; returns `Q_1` and
    /// the summed loss. Each critic's gradient is its own loss's alone, so with
    /// `parallel_critics` the two are computed on two threads and put together for the one
    /// optimiser (its moments and checkpoint stay as they are).
    fn critic_step(&mut self, x: &Tensor, y: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let fit = |critic: &Critic| -> candle_core::Result<(Tensor, Tensor)> {
            let q = critic.forward(x)?;
            let loss = (&q - y)?.sqr()?.mean_all()?;
            Ok((q, loss))
        };
        if !self.parallel_critics {
            let ((q1, l1), (_, l2)) = (fit(&self.critics[0])?, fit(&self.critics[1])?);
            let loss = (l1 + l2)?;
            self.optimisers.critics.backward_step(&loss)?;
            return Ok((q1, loss));
        }
        let with_grads = |critic: &Critic| {
            fit(critic).and_then(|(q, loss)| {
                let grads = loss.backward()?;
                Ok((q, loss, grads))
            })
        };
        let (first, second) = std::thread::scope(|scope| {
            let other = scope.spawn(|| with_grads(&self.critics[1]));
            let first = with_grads(&self.critics[0]);
            // A panic on the other thread is a bug here, not an input: pass it on as one.
            let second = other.join().unwrap_or_else(|e| std::panic::resume_unwind(e));
            (first, second)
        });
        let ((q1, l1, mut grads), (_, l2, grads2)) = (first?, second?);
        for var in self.critics[1].vars() {
            if let Some(g) = grads2.get(&var) {
                grads.insert(&var, g.clone());
            }
        }
        self.optimisers.critics.step(&grads)?;
        Ok((q1, (l1 + l2)?))
    }

    /// The networks' variables by name, in the order checkpoints store them.
    fn groups(&self) -> [(&'static str, Vec<Var>); 5] {
        [
            ("actor", self.actor.vars()),
            ("critic0", self.critics[0].vars()),
            ("critic1", self.critics[1].vars()),
            ("target0", self.targets[0].vars()),
            ("target1", self.targets[1].vars()),
        ]
    }

    /// Every variable of the agent, named, for a checkpoint (optimiser moments included), as of
    /// the last [`Sac::settle`].
    pub fn named_tensors(&self) -> Vec<(String, Tensor)> {
        debug_assert!(self.fused.is_none(), "fused steps not settled");
        let mut out = Vec::new();
        for (name, vars) in self.groups() {
            out.extend(
                vars.iter()
                    .enumerate()
                    .map(|(i, v)| (format!("{name}.{i}"), v.as_tensor().clone())),
            );
        }
        out.push(("log_alpha".into(), self.log_alpha.as_tensor().clone()));
        for (k, opt) in self.optimisers.in_order().into_iter().enumerate() {
            let (m, v) = opt.moments();
            out.extend(m.iter().enumerate().map(|(i, t)| (format!("adam{k}.m.{i}"), t.clone())));
            out.extend(v.iter().enumerate().map(|(i, t)| (format!("adam{k}.v.{i}"), t.clone())));
        }
        out
    }

    /// Optimiser step counts, for a checkpoint.
    pub fn optimiser_steps(&self) -> [usize; 3] {
        self.optimisers.in_order().map(|o| o.t)
    }

    /// Restores what [`Sac::named_tensors`] and [`Sac::optimiser_steps`] saved.
    pub fn restore(
        &mut self,
        tensors: &std::collections::HashMap<String, Tensor>,
        steps: [usize; 3],
        updates: usize,
    ) -> candle_core::Result<()> {
        self.fused = None;
        let get = |name: String| {
            tensors
                .get(&name)
                .cloned()
                .ok_or_else(|| candle_core::Error::Msg(format!("checkpoint lacks {name}")))
        };
        for (name, vars) in self.groups() {
            for (i, v) in vars.iter().enumerate() {
                v.set(&get(format!("{name}.{i}"))?)?;
            }
        }
        self.log_alpha.set(&get("log_alpha".into())?)?;
        for (k, opt) in self.optimisers.in_order_mut().into_iter().enumerate() {
            let count = opt.moments().0.len();
            let m = (0..count)
                .map(|i| get(format!("adam{k}.m.{i}")))
                .collect::<candle_core::Result<Vec<_>>>()?;
            let v = (0..count)
                .map(|i| get(format!("adam{k}.v.{i}")))
                .collect::<candle_core::Result<Vec<_>>>()?;
            opt.restore(m, v, steps[k])?;
        }
        self.updates = updates;
        Ok(())
    }

    /// The device the agent lives on.
    pub fn device(&self) -> Device {
        self.log_alpha.as_tensor().device().clone()
    }

    /// The configured batch size.
    pub fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ModelConfig;

    #[test]
    fn max_alpha_clamps_the_alpha_the_losses_use() {
        let mut cfg = ModelConfig::default_preset().sac;
        cfg.initial_alpha = 3.0;
        let (low, high) = ([-1.0f32; 2], [1.0f32; 2]);
        let sac = Sac::new(4, &low, &high, &cfg, &mut SplitMix64::new(1)).unwrap();
        assert!((sac.alpha().unwrap() - 3.0).abs() < 1e-5, "unclamped by default");
        cfg.max_alpha = Some(1.0);
        let sac = Sac::new(4, &low, &high, &cfg, &mut SplitMix64::new(1)).unwrap();
        assert!((sac.alpha().unwrap() - 1.0).abs() < 1e-6, "clamped to max_alpha");
    }

    #[test]
    fn parallel_critics_give_the_same_agent_bit_for_bit() {
        let cfg = ModelConfig::default_preset().sac;
        let (low, high) = ([-1.0f32; 3], [1.0f32; 3]);
        let dev = Device::Cpu;
        let mut data = SplitMix64::new(9);
        let mut draw = |rows: usize, cols: usize| {
            let v: Vec<f32> =
                (0..rows * cols).map(|_| emo_core::rng::standard_normal(&mut data)).collect();
            Tensor::from_vec(v, (rows, cols), &dev).unwrap()
        };
        let batch = Batch {
            obs: draw(64, 5),
            act: draw(64, 3).tanh().unwrap(),
            reward: draw(64, 1).squeeze(1).unwrap(),
            next_obs: draw(64, 5),
            done: Tensor::zeros(64, candle_core::DType::F32, &dev).unwrap(),
            behaviour: 0,
        };
        let mut agents = [false, true].map(|parallel| {
            let mut sac = Sac::new(5, &low, &high, &cfg, &mut SplitMix64::new(2)).unwrap();
            sac.parallel_critics = parallel;
            sac
        });
        let mut rngs = [SplitMix64::new(4), SplitMix64::new(4)];
        for _ in 0..3 {
            let m: Vec<UpdateMetrics> = agents
                .iter_mut()
                .zip(&mut rngs)
                .map(|(a, r)| a.update(&batch, r).unwrap())
                .collect();
            assert_eq!(m[0].critic_loss.to_bits(), m[1].critic_loss.to_bits());
            assert_eq!(m[0].actor_loss.to_bits(), m[1].actor_loss.to_bits());
        }
        let bits = |sac: &Sac| -> Vec<u32> {
            sac.named_tensors()
                .iter()
                .flat_map(|(_, t)| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
                .map(f32::to_bits)
                .collect()
        };
        assert_eq!(bits(&agents[0]), bits(&agents[1]), "weights, targets and Adam moments");
    }

    /// The behaviour-cloning term does what it is for: on a batch of D's rows whose actions
    /// are a fixed function of the state, it brings the deterministic policy's actions to
    /// them, where SAC alone (rewards about 5 with noise) does not.
    #[test]
    fn behaviour_cloning_draws_the_actions_to_the_data() {
        let mut cfg = ModelConfig::default_preset().sac;
        cfg.hidden = vec![32, 32];
        let (d, a, n) = (4, 2, 128);
        let (low, high) = ([-1.0f32; 2], [1.0f32; 2]);
        let mut data = SplitMix64::new(5);
        let mut draw = |k: usize| -> Vec<f32> {
            (0..k).map(|_| emo_core::rng::standard_normal(&mut data)).collect()
        };
        let obs = draw(n * d);
        // D's actions: 0.8 tanh of a fixed mix of the state.
        let act: Vec<f32> = obs
            .chunks_exact(d)
            .flat_map(|s| [0.8 * (s[0] - s[1]).tanh(), 0.8 * (0.5 * s[2] + s[3]).tanh()])
            .collect();
        // Rewards about 5, so that `mean|Q|`, the term's scale, grows within the test.
        let reward: Vec<f32> = draw(n).iter().map(|r| 5.0 + r).collect();
        let (next_obs, done) = (draw(n * d), vec![0.0f32; n]);
        let gap = |sac: &Sac| {
            let pi = sac.act(&obs, n, false, &mut SplitMix64::new(0)).unwrap();
            pi.iter().zip(&act).map(|(p, q)| (p - q) * (p - q)).sum::<f32>() / (n * a) as f32
        };
        let mut gaps = Vec::new();
        for weight in [0.0, 5.0] {
            let mut sac = Sac::new(d, &low, &high, &cfg, &mut SplitMix64::new(2)).unwrap();
            sac.bc_weight = weight;
            let start = gap(&sac);
            let rows = super::BatchRows {
                obs: &obs,
                act: &act,
                reward: &reward,
                next_obs: &next_obs,
                done: &done,
                behaviour: n,
            };
            let mut rng = SplitMix64::new(3);
            let mut last = UpdateMetrics::default();
            for _ in 0..400 {
                last = sac.update_rows(rows, &mut rng).unwrap();
            }
            assert_eq!(last.bc > 0.0, weight > 0.0, "the gap is measured only when cloning");
            gaps.push((start, gap(&sac)));
        }
        let [(start, sac_alone), (_, cloned)] = [gaps[0], gaps[1]];
        // Here (AMD EPYC): 0.343 at the start, 0.273 after SAC alone, 0.043 with cloning.
        assert!(cloned < 0.3 * start, "cloning: {start} -> {cloned}");
        assert!(cloned < 0.35 * sac_alone, "cloning {cloned} against SAC alone {sac_alone}");
    }

    #[test]
    fn the_actor_rate_follows_the_schedule() {
        let mut cfg = ModelConfig::default_preset().sac;
        cfg.actor_lr_schedule = crate::config::LrSchedule::Cosine;
        let (low, high) = ([-1.0f32; 2], [1.0f32; 2]);
        let mut sac = Sac::new(4, &low, &high, &cfg, &mut SplitMix64::new(1)).unwrap();
        sac.schedule_actor_lr(5, 10);
        assert!((sac.optimisers.actor.lr - cfg.actor_lr / 2.0).abs() < 1e-15);
        assert_eq!(sac.optimisers.critics.lr, cfg.critic_lr, "only the actor's rate moves");
    }
}
