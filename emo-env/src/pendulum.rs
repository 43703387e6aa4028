//! Pendulum-v1 (Gymnasium classic control) in pure Rust: a torque-limited pendulum to swing up and
//! hold upright. Small and fast, so SAC and the pipeline can be tested in seconds without MuJoCo.
//!
//! Gymnasium 1.2.2's definition, term for term: state (th, thdot); the action is clipped to
//! [-2, 2]; cost = norm(th)^2 + 0.1 thdot^2 + 0.001 u^2 on the state *before* the step, with
//! norm(x) = ((x + pi) mod 2 pi) - pi; thdot' = clip(thdot + (3 g / 2 l sin th + 3 / (m l^2) u) dt,
//! +-8); th' = th + thdot' dt; g = 10, m = l = 1, dt = 0.05; obs (cos th, sin th, thdot); reset
//! uniform in [-pi, pi] x [-1, 1]; never terminates; truncated after 200 steps. One deliberate
//! difference: Gymnasium returns the observation as float32, this returns it unrounded.

use std::f64::consts::PI;

use rand::Rng;

use crate::env::{check_action, check_state};
use crate::rng::{seeded, EnvRng};
use crate::{Env, EnvError, Step};

const NAME: &str = "Pendulum-v1";
const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f64 = 2.0;
const DT: f64 = 0.05;
const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;
const MAX_STEPS: usize = 200;

const ACT_LOW: [f64; 1] = [-MAX_TORQUE];
const ACT_HIGH: [f64; 1] = [MAX_TORQUE];
const OBS_LOW: [f64; 3] = [-1.0, -1.0, -MAX_SPEED];
const OBS_HIGH: [f64; 3] = [1.0, 1.0, MAX_SPEED];

/// Gymnasium's `angle_normalize`: into [-pi, pi), with Python's floored modulo.
pub fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

/// Pendulum-v1.
#[derive(Debug, Clone)]
pub struct Pendulum {
    th: f64,
    thdot: f64,
    rng: EnvRng,
    elapsed: usize,
    running: bool,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    pub fn new() -> Self {
        Self { th: 0.0, thdot: 0.0, rng: seeded(0), elapsed: 0, running: false }
    }

    fn obs(&self) -> Vec<f64> {
        vec![self.th.cos(), self.th.sin(), self.thdot]
    }

    /// The state (th, thdot).
    pub fn state(&self) -> (f64, f64) {
        (self.th, self.thdot)
    }
}

impl Env for Pendulum {
    fn name(&self) -> &'static str {
        NAME
    }
    fn obs_dim(&self) -> usize {
        3
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn action_bounds(&self) -> (&[f64], &[f64]) {
        (&ACT_LOW, &ACT_HIGH)
    }
    fn obs_bounds(&self) -> (&[f64], &[f64]) {
        (&OBS_LOW, &OBS_HIGH)
    }
    fn max_episode_steps(&self) -> usize {
        MAX_STEPS
    }
    fn dt(&self) -> f64 {
        DT
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        if let Some(seed) = seed {
            self.rng = seeded(seed);
        }
        self.th = self.rng.random_range(-PI..PI);
        self.thdot = self.rng.random_range(-1.0..1.0);
        self.elapsed = 0;
        self.running = true;
        Ok(self.obs())
    }

    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        check_action(NAME, 1, action)?;
        if !self.running {
            return Err(EnvError::NeedsReset { env: NAME });
        }
        let u = action[0].clamp(-MAX_TORQUE, MAX_TORQUE);
        let (th, thdot) = (self.th, self.thdot);
        let cost = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + 0.001 * u * u;
        let thdot_new = (thdot + (3.0 * G / (2.0 * L) * th.sin() + 3.0 / (M * L * L) * u) * DT)
            .clamp(-MAX_SPEED, MAX_SPEED);
        self.th = th + thdot_new * DT;
        self.thdot = thdot_new;
        self.elapsed += 1;
        let truncated = self.elapsed >= MAX_STEPS;
        self.running = !truncated;
        Ok(Step { obs: self.obs(), reward: -cost, terminated: false, truncated })
    }

    fn state_dims(&self) -> (usize, usize) {
        (1, 1)
    }

    fn state(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![self.th], vec![self.thdot])
    }

    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        check_state(NAME, "qpos", 1, qpos)?;
        check_state(NAME, "qvel", 1, qvel)?;
        self.th = qpos[0];
        self.thdot = qvel[0];
        self.elapsed = 0;
        self.running = true;
        Ok(self.obs())
    }
}
