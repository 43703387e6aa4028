//! `MujocoEnv`: one of the three tasks on a MuJoCo simulator, behind the `Env` trait, with
//! Gymnasium v4's reset, step and `TimeLimit(1000)`.

use std::path::{Path, PathBuf};

use rand::Rng;
use rand_distr::StandardNormal;

use super::sim::Sim;
use super::task::{ResetNoise, Task};
use crate::env::{check_action, check_state};
use crate::rng::{seeded, EnvRng};
use crate::{Env, EnvError, Step};

/// Gymnasium registers every v4 locomotion task with `max_episode_steps=1000`.
pub const MAX_EPISODE_STEPS: usize = 1000;

/// The folder that `scripts/setup-mujoco.sh` filled with Gymnasium's MJCF files, as the build saw
/// it. `EMO_MUJOCO_ASSETS` at run time overrides it (a moved checkout, an installed binary).
pub fn assets_dir() -> PathBuf {
    std::env::var_os("EMO_MUJOCO_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("EMO_MUJOCO_ASSETS")))
}

/// A Gymnasium v4 locomotion task on MuJoCo.
#[derive(Debug)]
pub struct MujocoEnv {
    task: Task,
    sim: Sim,
    rng: EnvRng,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    act_low: Vec<f64>,
    act_high: Vec<f64>,
    obs_low: Vec<f64>,
    obs_high: Vec<f64>,
    dt: f64,
    elapsed: usize,
    running: bool,
    last_x_velocity: f64,
    obs_buf: Vec<f64>,
}

impl MujocoEnv {
    /// The task with Gymnasium's MJCF file from [`assets_dir`].
    pub fn new(task: Task) -> Result<Self, EnvError> {
        Self::from_xml(task, &assets_dir().join(task.xml_file()))
    }

    /// The task with the given MJCF file, which must have the task's nq, nv and nu.
    pub fn from_xml(task: Task, xml: &Path) -> Result<Self, EnvError> {
        let sim = Sim::load(xml)?;
        let (nq, nv, nu) = task.model_dims();
        for (what, expected, got) in
            [("nq", nq, sim.nq()), ("nv", nv, sim.nv()), ("nu", nu, sim.nu())]
        {
            if got != expected {
                return Err(EnvError::ModelShape { env: task.name(), what, expected, got });
            }
        }
        // Gymnasium's action space is the actuators' ctrlrange, taken as float32.
        let (act_low, act_high) = (0..nu)
            .filter_map(|i| sim.ctrl_range(i))
            .map(|(lo, hi)| (f64::from(lo as f32), f64::from(hi as f32)))
            .unzip();
        let obs_dim = task.obs_dim();
        Ok(Self {
            task,
            // Gymnasium keeps the state right after MjData's creation (qpos0, zero velocity).
            init_qpos: sim.qpos().to_vec(),
            init_qvel: sim.qvel().to_vec(),
            dt: sim.timestep() * task.frame_skip() as f64,
            sim,
            rng: seeded(0),
            act_low,
            act_high,
            obs_low: vec![f64::NEG_INFINITY; obs_dim],
            obs_high: vec![f64::INFINITY; obs_dim],
            elapsed: 0,
            running: false,
            last_x_velocity: 0.0,
            obs_buf: Vec::with_capacity(obs_dim),
        })
    }

    pub fn task(&self) -> Task {
        self.task
    }

    /// The forward velocity of the last step, `(x after - x before) / dt` (Gymnasium's
    /// `info["x_velocity"]`).
    pub fn last_x_velocity(&self) -> f64 {
        self.last_x_velocity
    }

    /// The state every reset perturbs: the model's `qpos0` and zero velocity (Gymnasium's
    /// `init_qpos`, `init_qvel`).
    pub fn init_state(&self) -> (&[f64], &[f64]) {
        (&self.init_qpos, &self.init_qvel)
    }

    /// The full simulator state, qpos then qvel (Gymnasium's `state_vector`).
    pub fn qpos(&self) -> &[f64] {
        self.sim.qpos()
    }
    pub fn qvel(&self) -> &[f64] {
        self.sim.qvel()
    }

    fn observe(&mut self) -> Vec<f64> {
        self.task.observe(self.sim.qpos(), self.sim.qvel(), &mut self.obs_buf);
        self.obs_buf.clone()
    }

    /// Gymnasium's `reset`: `mj_resetData`, then (in `set_state`) qpos and qvel, `mj_forward`.
    fn start_at(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        self.running = false;
        self.sim.reset_data()?;
        self.sim.qpos_mut().copy_from_slice(qpos);
        self.sim.qvel_mut().copy_from_slice(qvel);
        self.sim.forward()?;
        self.elapsed = 0;
        self.running = true;
        Ok(self.observe())
    }
}

impl Env for MujocoEnv {
    fn name(&self) -> &'static str {
        self.task.name()
    }
    fn obs_dim(&self) -> usize {
        self.task.obs_dim()
    }
    fn act_dim(&self) -> usize {
        self.sim.nu()
    }
    fn action_bounds(&self) -> (&[f64], &[f64]) {
        (&self.act_low, &self.act_high)
    }
    fn obs_bounds(&self) -> (&[f64], &[f64]) {
        (&self.obs_low, &self.obs_high)
    }
    fn max_episode_steps(&self) -> usize {
        MAX_EPISODE_STEPS
    }
    fn dt(&self) -> f64 {
        self.dt
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        if let Some(seed) = seed {
            self.rng = seeded(seed);
        }
        // qpos noise is drawn first, then qvel, as in `reset_model`.
        let rng = &mut self.rng;
        let (qpos, qvel): (Vec<f64>, Vec<f64>) = match self.task.reset_noise() {
            ResetNoise::UniformNormal(s) => (
                self.init_qpos.iter().map(|q| q + rng.random_range(-s..s)).collect(),
                self.init_qvel
                    .iter()
                    .map(|v| v + s * rng.sample::<f64, _>(StandardNormal))
                    .collect(),
            ),
            ResetNoise::Uniform(s) => (
                self.init_qpos.iter().map(|q| q + rng.random_range(-s..s)).collect(),
                self.init_qvel.iter().map(|v| v + rng.random_range(-s..s)).collect(),
            ),
        };
        self.start_at(&qpos, &qvel)
    }

    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let name = self.task.name();
        check_action(name, self.sim.nu(), action)?;
        if !self.running {
            return Err(EnvError::NeedsReset { env: name });
        }
        let x_before = self.sim.qpos()[0];
        // Unclipped, as Gymnasium passes it: MuJoCo clamps ctrl to ctrlrange itself, while the
        // control cost below sees the action as given.
        self.sim.ctrl_mut().copy_from_slice(action);
        // A fatal MuJoCo error ends the episode: the data is only usable again after a reset.
        self.running = false;
        self.sim.step(self.task.frame_skip())?;
        let x_velocity = (self.sim.qpos()[0] - x_before) / self.dt;
        self.last_x_velocity = x_velocity;
        let ctrl_cost = self.task.ctrl_cost_weight() * action.iter().map(|a| a * a).sum::<f64>();
        let reward = x_velocity + self.task.healthy_reward() - ctrl_cost;
        let terminated = self.task.terminated(self.sim.qpos(), self.sim.qvel());
        self.elapsed += 1;
        let truncated = self.elapsed >= MAX_EPISODE_STEPS;
        self.running = !(terminated || truncated);
        Ok(Step { obs: self.observe(), reward, terminated, truncated })
    }

    fn state_dims(&self) -> (usize, usize) {
        (self.sim.nq(), self.sim.nv())
    }

    /// Like an episode start from a recorded state: `mj_resetData` first (so nothing from the
    /// previous episode, the solver's warm start included, carries over), then qpos, qvel and
    /// `mj_forward`, as Gymnasium's `reset` does around `set_state`.
    fn state(&self) -> (Vec<f64>, Vec<f64>) {
        (self.sim.qpos().to_vec(), self.sim.qvel().to_vec())
    }

    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>, EnvError> {
        let name = self.task.name();
        check_state(name, "qpos", self.sim.nq(), qpos)?;
        check_state(name, "qvel", self.sim.nv(), qvel)?;
        self.start_at(qpos, qvel)
    }
}
