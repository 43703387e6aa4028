//! Online SAC on Pendulum-v1 (pure Rust, no MuJoCo): the check that the SAC of this crate
//! learns at all, independent of any model. The bar: a mean return >= -300.

use emo_core::SplitMix64;
use emo_train::config::{ModelConfig, OnlineConfig};
use emo_train::model::train::Quiet;
use emo_train::sac::online::{train_online, Control, OnlineRun, OnlineState};
use emo_train::sac::{ReplayBuffer, Sac};

#[test]
fn sac_learns_pendulum() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let mut env = emo_env::make("Pendulum-v1").unwrap();
    let mut eval_env = emo_env::make("Pendulum-v1").unwrap();
    let mut sac_cfg = ModelConfig::default_preset().sac;
    // Pendulum's usual SAC settings: one learning rate, smaller networks (the default 256-256
    // learns as well, at twice the time).
    sac_cfg.hidden = vec![64, 64];
    sac_cfg.actor_lr = 1e-3;
    sac_cfg.critic_lr = 1e-3;
    sac_cfg.alpha_lr = 1e-3;
    sac_cfg.batch_size = 128;
    let (low, high) = env.action_bounds();
    let (low, high): (Vec<f32>, Vec<f32>) =
        (low.iter().map(|&v| v as f32).collect(), high.iter().map(|&v| v as f32).collect());
    let mut sac = Sac::new(env.obs_dim(), &low, &high, &sac_cfg, &mut SplitMix64::new(1)).unwrap();
    let mut cfg = OnlineConfig::for_env("Pendulum-v1", 8000);
    cfg.eval_every = 1000;
    let mut buffer = ReplayBuffer::new(env.obs_dim(), env.act_dim(), cfg.buffer_size);
    let mut state = OnlineState { rng: 7, ..OnlineState::default() };
    let mut best = f64::NEG_INFINITY;
    let mut hook = |s: &OnlineState, _: &Sac, _: &ReplayBuffer, _: Option<&_>, _| {
        if let Some(p) = s.curve.last() {
            best = best.max(p.return_mean);
        }
        // Two evaluations in a row at the bar end the run early.
        let n = s.curve.len();
        let done = n >= 2 && s.curve[n - 2..].iter().all(|p| p.return_mean >= -300.0);
        Ok(if done { Control::Stop } else { Control::Continue })
    };
    let run = OnlineRun {
        env: env.as_mut(),
        eval_env: eval_env.as_mut(),
        sac: &mut sac,
        buffer: &mut buffer,
        cfg: &cfg,
        seed: 0,
        state: &mut state,
        record: None,
    };
    train_online(run, &mut Quiet, &mut hook).unwrap();
    let curve: Vec<(usize, i64)> =
        state.curve.iter().map(|p| (p.step, p.return_mean as i64)).collect();
    eprintln!("curve: {curve:?}");
    let last = state.curve.last().unwrap();
    assert!(
        last.return_mean >= -300.0,
        "final evaluation {:.1} < -300; curve {curve:?}",
        last.return_mean
    );
    // It learned: the random-policy start is around -1200.
    assert!(state.curve[0].return_mean < last.return_mean, "{curve:?}");
    assert_eq!(buffer.len(), state.step.min(cfg.buffer_size));
}
