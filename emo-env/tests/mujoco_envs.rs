//! The MuJoCo tasks beyond replay parity: spaces, seeding, reset noise, the 1000-step limit,
//! typed errors for bad actions and states, and a clear error for a bad model file.
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used)]

use emo_env::mujoco::{library_version, MujocoEnv, Task, MAX_EPISODE_STEPS};
use emo_env::{make, Env, EnvError};

#[test]
fn library_is_3_17_0() {
    assert_eq!(library_version(), 3017000);
}

#[test]
fn spaces_match_gymnasium() {
    for (name, obs, act, dt) in
        [("halfcheetah", 17, 6, 0.05), ("Hopper-v4", 11, 3, 0.008), ("walker2d", 17, 6, 0.008)]
    {
        let env = make(name).unwrap();
        assert_eq!((env.obs_dim(), env.act_dim()), (obs, act), "{name}");
        assert!((env.dt() - dt).abs() < 1e-12, "{name}");
        let (lo, hi) = env.action_bounds();
        assert!(lo.iter().all(|&l| l == -1.0) && hi.iter().all(|&h| h == 1.0), "{name}");
        assert!(env.obs_bounds().0.iter().all(|l| l.is_infinite()));
        assert_eq!(env.max_episode_steps(), 1000);
    }
}

#[test]
fn same_seed_same_reset_within_the_noise() {
    for task in Task::ALL {
        let mut a = MujocoEnv::new(task).unwrap();
        let mut b = MujocoEnv::new(task).unwrap();
        let first = a.reset(Some(7)).unwrap();
        assert_eq!(first, b.reset(Some(7)).unwrap());
        assert_ne!(first, a.reset(None).unwrap());
        assert_ne!(first, a.reset(Some(8)).unwrap());
        assert_eq!(first, a.reset(Some(7)).unwrap());
        // Stepping after equal resets stays equal (nothing of an earlier episode leaks in).
        let action = vec![0.3; a.act_dim()];
        b.step(&action).unwrap();
        b.reset(Some(7)).unwrap();
        assert_eq!(a.step(&action).unwrap(), b.step(&action).unwrap());
    }
}

#[test]
fn reset_noise_has_the_v4_scale() {
    // Hopper, Walker2d: every qpos and qvel within 5e-3 of the initial state. HalfCheetah: qpos
    // within 0.1; qvel is 0.1 N(0, 1), so its spread is about 0.1.
    for task in Task::ALL {
        let mut env = MujocoEnv::new(task).unwrap();
        env.reset(Some(0)).unwrap();
        let nv = env.state_dims().1;
        let q0 = env.init_state().0.to_vec();
        assert!(env.init_state().1.iter().all(|&v| v == 0.0));
        if task != Task::HalfCheetah {
            assert!((q0[1] - 1.25).abs() < 1e-12, "{task:?} stands at z = 1.25");
        }
        let mut qvel_sq = 0.0;
        let mut n = 0.0;
        for _ in 0..200 {
            env.reset(None).unwrap();
            let scale = if task == Task::HalfCheetah { 0.1 } else { 5e-3 };
            assert!(env.qpos().iter().zip(&q0).all(|(q, q0)| (q - q0).abs() < scale), "{task:?}");
            if task != Task::HalfCheetah {
                assert!(env.qvel().iter().all(|v| v.abs() < scale), "{task:?}");
            }
            qvel_sq += env.qvel().iter().map(|v| v * v).sum::<f64>();
            n += nv as f64;
        }
        if task == Task::HalfCheetah {
            let sd = (qvel_sq / n).sqrt();
            assert!((0.09..0.11).contains(&sd), "halfcheetah qvel noise sd {sd}");
        }
    }
}

#[test]
fn truncated_at_1000_steps() {
    // HalfCheetah never terminates, so it reaches the time limit with any actions.
    let mut env = make("HalfCheetah-v4").unwrap();
    env.reset(Some(1)).unwrap();
    for t in 1..=MAX_EPISODE_STEPS {
        let a = if t % 2 == 0 { 0.5 } else { -0.5 };
        let s = env.step(&[a; 6]).unwrap();
        assert!(!s.terminated);
        assert_eq!(s.truncated, t == MAX_EPISODE_STEPS, "step {t}");
    }
    assert!(matches!(env.step(&[0.0; 6]), Err(EnvError::NeedsReset { .. })));
    env.reset(None).unwrap();
    assert!(!env.step(&[0.0; 6]).unwrap().truncated);
}

#[test]
fn hopper_falls_and_then_needs_reset() {
    let mut env = make("hopper").unwrap();
    env.reset(Some(2)).unwrap();
    let mut steps = 0;
    loop {
        let s = env.step(&[1.0, -1.0, 1.0]).unwrap();
        steps += 1;
        // v4 pays the healthy reward on the terminal step too.
        if s.terminated {
            assert!(!s.truncated);
            break;
        }
        assert!(steps < 1000, "a hopper driven this hard falls long before the limit");
    }
    assert!(matches!(env.step(&[0.0; 3]), Err(EnvError::NeedsReset { env: "Hopper-v4" })));
}

#[test]
fn bad_actions_and_states_are_typed_errors() {
    let mut env = MujocoEnv::new(Task::Walker2d).unwrap();
    assert!(matches!(env.step(&[0.0; 6]), Err(EnvError::NeedsReset { .. })));
    env.reset(Some(5)).unwrap();
    let before = env.qpos().to_vec();
    assert_eq!(
        env.step(&[0.0; 3]),
        Err(EnvError::ActionLength { env: "Walker2d-v4", expected: 6, got: 3 })
    );
    let mut nan = [0.0; 6];
    nan[4] = f64::NAN;
    assert!(matches!(env.step(&nan), Err(EnvError::NonFiniteAction { index: 4, .. })));
    assert!(matches!(
        env.step(&[f64::NEG_INFINITY; 6]),
        Err(EnvError::NonFiniteAction { index: 0, .. })
    ));
    assert_eq!(env.qpos(), &before[..], "a refused action changes nothing");
    assert!(env.step(&[0.0; 6]).is_ok(), "and the episode goes on");
    assert!(matches!(
        env.set_state(&[0.0; 8], &[0.0; 9]),
        Err(EnvError::StateLength { what: "qpos", expected: 9, got: 8, .. })
    ));
    assert!(matches!(
        env.set_state(&[0.0; 9], &[f64::NAN; 9]),
        Err(EnvError::NonFiniteState { .. })
    ));
}

#[test]
fn bad_model_files_are_errors() {
    let dir = std::env::temp_dir().join(format!("emo-env-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("missing.xml");
    assert!(matches!(MujocoEnv::from_xml(Task::Hopper, &missing), Err(EnvError::Load { .. })));
    let broken = dir.join("broken.xml");
    std::fs::write(&broken, "<mujoco><worldbody><body></mujoco>").unwrap();
    let err = MujocoEnv::from_xml(Task::Hopper, &broken).unwrap_err();
    assert!(matches!(&err, EnvError::Load { message, .. } if !message.is_empty()), "{err}");
    // A valid file of another task: the shapes do not fit.
    let cheetah = emo_env::mujoco::assets_dir().join("half_cheetah.xml");
    assert!(matches!(
        MujocoEnv::from_xml(Task::Hopper, &cheetah),
        Err(EnvError::ModelShape { what: "nq", expected: 6, got: 9, .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A fatal MuJoCo error (here: a model whose arena is too small for a step's stack) is an
/// `EnvError`, and the process goes on: MuJoCo's default handler would call `exit()`, ending
/// this test binary and any training run. The env can be reset and used again afterwards.
#[test]
fn a_fatal_mujoco_error_is_an_error_value_not_an_exit() {
    let xml =
        std::fs::read_to_string(emo_env::mujoco::assets_dir().join("half_cheetah.xml")).unwrap();
    let tiny = xml.replacen("<compiler", "<size memory=\"6K\"/>\n  <compiler", 1);
    assert_ne!(tiny, xml, "the size element went in");
    let path = std::env::temp_dir().join(format!("emo-tiny-arena-{}.xml", std::process::id()));
    std::fs::write(&path, &tiny).unwrap();
    let result = MujocoEnv::from_xml(Task::HalfCheetah, &path).and_then(|mut env| {
        env.reset(Some(0))?;
        for _ in 0..10 {
            env.step(&[1.0; 6])?;
        }
        Ok(())
    });
    let e = result.expect_err("a 6 KB arena cannot hold a half_cheetah step");
    eprintln!("the error: {e}");
    assert!(matches!(e, EnvError::Simulation { .. } | EnvError::Load { .. }), "a typed error: {e}");
    assert!(e.to_string().to_lowercase().contains("mem") || e.to_string().contains("stack"), "{e}");
    std::fs::remove_file(&path).unwrap();
    // MuJoCo still works in this process.
    let mut env = make("HalfCheetah-v4").unwrap();
    env.reset(Some(1)).unwrap();
    env.step(&[0.0; 6]).unwrap();
}
