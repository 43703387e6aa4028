//! Parity with Gymnasium 1.2.2 on MuJoCo 3.17.0: replays the episodes of
//! `shared/data/gym-v4-reference/*.json` (recorded by Gymnasium, not by this project) from their
//! initial state and checks every observation, reward, termination flag and forward velocity.
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use emo_env::mujoco::{MujocoEnv, Task};
use emo_env::Env;
use serde::Deserialize;

const TOL: f64 = 1e-6;

#[derive(Deserialize)]
struct Recording {
    env: String,
    mujoco: String,
    frame_skip: usize,
    dt: f64,
    episodes: Vec<Episode>,
}

#[derive(Deserialize)]
struct Episode {
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    init_obs: Vec<f64>,
    actions: Vec<Vec<f64>>,
    obs: Vec<Vec<f64>>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    x_velocity: Vec<f64>,
}

fn reference(file: &str) -> PathBuf {
    // The shared folder sits beside the checkout (../shared from the workspace root);
    // EMO_SHARED overrides.
    let shared = std::env::var_os("EMO_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"));
    shared.join("data/gym-v4-reference").join(file)
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn replay(task: Task, file: &str) {
    let path = reference(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let rec: Recording = serde_json::from_str(&text).unwrap();
    assert_eq!(rec.env, task.name());
    assert_eq!(rec.mujoco, "3.17.0");
    assert_eq!(rec.frame_skip, task.frame_skip());
    let mut env = MujocoEnv::new(task).unwrap();
    assert!((env.dt() - rec.dt).abs() < 1e-12, "dt {} vs {}", env.dt(), rec.dt);
    let mut worst = [0.0f64; 3];
    for (e, ep) in rec.episodes.iter().enumerate() {
        let obs0 = env.set_state(&ep.init_qpos, &ep.init_qvel).unwrap();
        assert!(max_abs_diff(&obs0, &ep.init_obs) <= TOL, "{file} episode {e}: initial obs");
        assert!(!ep.actions.is_empty());
        for (t, action) in ep.actions.iter().enumerate() {
            let step = env.step(action).unwrap();
            let d_obs = max_abs_diff(&step.obs, &ep.obs[t]);
            let d_rew = (step.reward - ep.rewards[t]).abs();
            let d_vel = (env.last_x_velocity() - ep.x_velocity[t]).abs();
            assert!(d_obs <= TOL, "{file} episode {e} step {t}: obs differs by {d_obs:e}");
            assert!(d_rew <= TOL, "{file} episode {e} step {t}: reward differs by {d_rew:e}");
            assert!(d_vel <= TOL, "{file} episode {e} step {t}: x_velocity differs by {d_vel:e}");
            assert_eq!(
                step.terminated, ep.terminated[t],
                "{file} episode {e} step {t}: terminated"
            );
            assert!(
                !step.truncated,
                "{file} episode {e} step {t}: recorded episodes are < 1000 steps"
            );
            worst = [worst[0].max(d_obs), worst[1].max(d_rew), worst[2].max(d_vel)];
        }
        // A recording stops at the end of its episode or at its length: if it terminated, the
        // last step is the only terminal one.
        let ends = ep.terminated.iter().filter(|&&t| t).count();
        assert!(ends == 0 || (ends == 1 && ep.terminated[ep.terminated.len() - 1]));
    }
    eprintln!(
        "{file}: worst |diff| obs {:e}, reward {:e}, x_velocity {:e}",
        worst[0], worst[1], worst[2]
    );
}

#[test]
fn halfcheetah_matches_gymnasium() {
    replay(Task::HalfCheetah, "halfcheetah.json");
}

#[test]
fn hopper_matches_gymnasium() {
    replay(Task::Hopper, "hopper.json");
}

#[test]
fn walker2d_matches_gymnasium() {
    replay(Task::Walker2d, "walker2d.json");
}
