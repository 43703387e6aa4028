//! Pendulum-v1 against numbers worked out by hand from Gymnasium's formulas, and the behaviour
//! every environment shares: seeding, the time limit, typed errors for bad actions.
#![allow(clippy::unwrap_used)]

use std::f64::consts::PI;

use emo_env::{angle_normalize, make, Env, EnvError, Pendulum};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12
}

#[test]
fn steps_match_hand_derived_values() {
    let mut env = Pendulum::new();
    env.set_state(&[0.5], &[0.2]).unwrap();
    // Step 1, u = 1, from th = 0.5, thdot = 0.2 (g = 10, m = l = 1, dt = 0.05):
    //   cost    = 0.5^2 + 0.1 * 0.2^2 + 0.001 * 1^2 = 0.25 + 0.004 + 0.001 = 0.255
    //   thdot'  = 0.2 + (3*10/2 * sin 0.5 + 3 * 1) * 0.05 = 0.2 + (7.19138308 + 3) * 0.05 = 0.70956915
    //   th'     = 0.5 + 0.70956915 * 0.05 = 0.53547846
    let s = env.step(&[1.0]).unwrap();
    assert!(close(s.reward, -0.255));
    let (th, thdot) = env.state();
    assert!(close(thdot, 0.2 + (15.0 * 0.5f64.sin() + 3.0) * 0.05));
    assert!(close(thdot, 0.709_569_153_953_152_3));
    assert!(close(th, 0.535_478_457_697_657_7));
    assert!(close(s.obs[0], th.cos()) && close(s.obs[1], th.sin()) && close(s.obs[2], thdot));
    // Step 2: u = 5 is clipped to 2, in the dynamics and in the cost (0.001 * 4).
    let s = env.step(&[5.0]).unwrap();
    assert!(close(s.reward, -(th * th + 0.1 * thdot * thdot + 0.004)));
    assert!(close(env.state().1, 1.392_258_591_356_052_3));
    // Step 3: u = -0.3.
    let s = env.step(&[-0.3]).unwrap();
    assert!(close(s.reward, -0.560_063_985_463_313_3));
    assert!(close(env.state().0, 0.693_785_713_337_061_2));
    assert!(!s.terminated && !s.truncated);
}

#[test]
fn cost_normalises_the_angle_and_speed_is_clipped() {
    let mut env = Pendulum::new();
    // th = 4 rad is 4 - 2 pi = -2.283 rad from upright: cost 2.283^2, not 16.
    env.set_state(&[4.0], &[0.0]).unwrap();
    let s = env.step(&[0.0]).unwrap();
    assert!(close(s.reward, -(4.0 - 2.0 * PI).powi(2)));
    // thdot' = 7.9 + (15 sin(pi/2) + 3 * 2) * 0.05 = 8.95, clipped to 8.
    env.set_state(&[PI / 2.0], &[7.9]).unwrap();
    env.step(&[2.0]).unwrap();
    assert_eq!(env.state().1, 8.0);
    assert!(close(env.state().0, PI / 2.0 + 8.0 * 0.05));
    assert!(close(angle_normalize(PI), -PI) && close(angle_normalize(-PI - 0.1), PI - 0.1));
}

#[test]
fn reset_is_uniform_in_the_documented_box() {
    let mut env = Pendulum::new();
    env.reset(Some(1)).unwrap();
    for _ in 0..2000 {
        let obs = env.reset(None).unwrap();
        let (th, thdot) = env.state();
        assert!((-PI..PI).contains(&th) && (-1.0..1.0).contains(&thdot));
        assert!(close(obs[0], th.cos()) && close(obs[1], th.sin()) && obs[2] == thdot);
    }
}

#[test]
fn same_seed_same_reset_and_none_continues_the_stream() {
    let mut a = Pendulum::new();
    let mut b = Pendulum::new();
    let first = a.reset(Some(42)).unwrap();
    assert_eq!(first, b.reset(Some(42)).unwrap());
    let second = a.reset(None).unwrap();
    assert_ne!(first, second);
    assert_eq!(second, b.reset(None).unwrap());
    assert_ne!(first, a.reset(Some(43)).unwrap());
    assert_eq!(first, a.reset(Some(42)).unwrap());
}

#[test]
fn truncated_at_200_then_needs_reset() {
    let mut env = make("Pendulum-v1").unwrap();
    assert_eq!(env.max_episode_steps(), 200);
    env.reset(Some(0)).unwrap();
    for t in 1..=200 {
        let s = env.step(&[0.0]).unwrap();
        assert_eq!(s.truncated, t == 200, "step {t}");
        assert!(!s.terminated);
    }
    assert!(matches!(env.step(&[0.0]), Err(EnvError::NeedsReset { .. })));
    env.reset(None).unwrap();
    assert!(env.step(&[0.0]).is_ok());
}

#[test]
fn bad_actions_are_typed_errors() {
    let mut env = Pendulum::new();
    assert!(matches!(env.step(&[0.0]), Err(EnvError::NeedsReset { .. })));
    env.reset(Some(3)).unwrap();
    let before = env.state();
    assert_eq!(
        env.step(&[0.0, 1.0]),
        Err(EnvError::ActionLength { env: "Pendulum-v1", expected: 1, got: 2 })
    );
    assert!(matches!(env.step(&[]), Err(EnvError::ActionLength { got: 0, .. })));
    assert!(matches!(env.step(&[f64::NAN]), Err(EnvError::NonFiniteAction { index: 0, .. })));
    assert!(matches!(env.step(&[f64::INFINITY]), Err(EnvError::NonFiniteAction { .. })));
    assert_eq!(env.state(), before, "a refused action changes nothing");
    assert!(matches!(env.set_state(&[0.0, 1.0], &[0.0]), Err(EnvError::StateLength { .. })));
    assert!(matches!(env.set_state(&[0.0], &[f64::NAN]), Err(EnvError::NonFiniteState { .. })));
    let message = EnvError::ActionLength { env: "Pendulum-v1", expected: 1, got: 2 }.to_string();
    assert!(message.contains("2 values") && message.contains("has 1"), "{message}");
}

#[test]
fn spaces_and_names() {
    let env = make("pendulum").unwrap();
    assert_eq!((env.name(), env.obs_dim(), env.act_dim()), ("Pendulum-v1", 3, 1));
    assert_eq!(env.action_bounds(), (&[-2.0][..], &[2.0][..]));
    assert_eq!(env.obs_bounds().1, &[1.0, 1.0, 8.0]);
    assert_eq!(env.dt(), 0.05);
    assert!(matches!(make("CartPole-v1"), Err(EnvError::UnknownEnv(_))));
    #[cfg(not(feature = "mujoco"))]
    assert!(matches!(make("hopper"), Err(EnvError::NeedsMujoco("Hopper-v4"))));
}
