//! The two places a task's rules live, held to each other: `emo_env::mujoco::Task` (the simulator,
//! Gymnasium v4's definitions on MuJoCo's f64 state) and `emo_core::Task` (the pessimistic MDP's
//! rules on the model's f32 observations, docs/reference.md section 4). They are two rules on
//! purpose, one on the state and one on what the model predicts, but their shared constants and
//! their verdict on any state an observation shows faithfully must agree; the one place they
//! cannot is pinned below.
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use emo_core::Task as Mdp;
use emo_core::{Rng, SplitMix64};
use emo_env::mujoco::Task as Sim;

const TASKS: [(Sim, Mdp); 3] = [
    (Sim::HalfCheetah, Mdp::HalfCheetah),
    (Sim::Hopper, Mdp::Hopper),
    (Sim::Walker2d, Mdp::Walker2d),
];

#[test]
fn the_shared_constants_agree() {
    for (sim, mdp) in TASKS {
        let (_, _, nu) = sim.model_dims();
        assert_eq!((sim.obs_dim(), nu), (mdp.obs_dim(), mdp.act_dim()), "{sim:?}");
        // The MDP's weight is the simulator's rounded to f32 (1e-3 is not exact in either).
        assert_eq!(sim.ctrl_cost_weight() as f32, mdp.ctrl_cost_weight(), "{sim:?}");
        assert_eq!(sim.healthy_reward() as f32, mdp.healthy_reward(), "{sim:?}");
    }
}

/// A uniform draw in `[lo, hi)`.
fn uniform(rng: &mut SplitMix64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn on_states_an_observation_shows_both_rules_end_the_same_episodes() {
    // Heights and angles drawn across each task's healthy bounds (hopper z > 0.7, |angle| <
    // 0.2; walker2d 0.8 < z < 2, |angle| < 1), joints and velocities inside the observation's
    // clip (10), so that nothing the simulator tests is hidden from the observation. Values
    // within 1e-6 of a bound are skipped: the MDP compares their f32 rounding.
    let bounds = [0.7, 0.8, 2.0, -0.2, 0.2, -1.0, 1.0];
    let near_a_bound = |x: f64| bounds.iter().any(|b| (x - b).abs() < 1e-6);
    let mut rng = SplitMix64::new(21);
    for (sim, mdp) in TASKS {
        let (nq, nv, _) = sim.model_dims();
        let (mut ended, mut checked) = (0, 0);
        for _ in 0..20_000 {
            let mut qpos: Vec<f64> = (0..nq).map(|_| uniform(&mut rng, -1.5, 1.5)).collect();
            qpos[1] = uniform(&mut rng, 0.5, 2.3);
            let qvel: Vec<f64> = (0..nv).map(|_| uniform(&mut rng, -9.5, 9.5)).collect();
            if near_a_bound(qpos[1]) || near_a_bound(qpos[2]) {
                continue;
            }
            let mut obs = Vec::new();
            sim.observe(&qpos, &qvel, &mut obs);
            let obs: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
            let (real, model) = (sim.terminated(&qpos, &qvel), mdp.terminated(&obs));
            assert_eq!(real, model, "{sim:?} at qpos {qpos:?} qvel {qvel:?}");
            ended += usize::from(real);
            checked += 1;
        }
        // The draws reach both sides of the bounds (halfcheetah never ends).
        if sim != Sim::HalfCheetah {
            assert!(
                ended > checked / 10 && ended < checked * 9 / 10,
                "{sim:?}: {ended} of {checked}"
            );
        }
    }
}

#[test]
fn a_hopper_velocity_past_100_ends_the_real_episode_and_not_the_models() {
    // Gymnasium's hopper is unhealthy when any of qpos[2:] and qvel leaves +-100, but its
    // observation clips qvel to +-10: no rule on observations can see that fall. This is the
    // one disagreement, documented in docs/environments.md; if either side changes, so must
    // the documentation.
    let (nq, nv, _) = Sim::Hopper.model_dims();
    let mut qpos = vec![0.0; nq];
    qpos[1] = 1.25;
    let mut qvel = vec![0.0; nv];
    qvel[3] = 150.0;
    let mut obs = Vec::new();
    Sim::Hopper.observe(&qpos, &qvel, &mut obs);
    let obs: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
    assert!(Sim::Hopper.terminated(&qpos, &qvel));
    assert!(!Mdp::Hopper.terminated(&obs));
    assert_eq!(obs[nq - 1 + 3], 10.0, "the observation shows the clipped velocity");
}
