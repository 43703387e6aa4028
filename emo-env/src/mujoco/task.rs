//! What differs between HalfCheetah-v4, Hopper-v4 and Walker2d-v4: the MJCF file, frame skip,
//! observation, reward weights, health (termination) and reset noise. Values and rules are those
//! of Gymnasium 1.2.2's `half_cheetah_v4.py`, `hopper_v4.py` and `walker2d_v4.py`
//! (docs/reference.md section 3).

/// One of the three locomotion tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Task {
    HalfCheetah,
    Hopper,
    Walker2d,
}

/// How `reset` perturbs the initial state (scale `s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ResetNoise {
    /// HalfCheetah: qpos + U(-s, s), qvel + s N(0, 1).
    UniformNormal(f64),
    /// Hopper, Walker2d: qpos + U(-s, s), qvel + U(-s, s).
    Uniform(f64),
}

impl Task {
    pub const ALL: [Task; 3] = [Task::HalfCheetah, Task::Hopper, Task::Walker2d];

    pub fn name(self) -> &'static str {
        match self {
            Task::HalfCheetah => "HalfCheetah-v4",
            Task::Hopper => "Hopper-v4",
            Task::Walker2d => "Walker2d-v4",
        }
    }

    /// The task for a Gymnasium id (`Hopper-v4`) or a D4RL-style short name (`hopper`).
    pub fn from_name(name: &str) -> Option<Task> {
        let lower = name.to_ascii_lowercase();
        Task::ALL.into_iter().find(|t| {
            let full = t.name().to_ascii_lowercase();
            lower == full || lower == full.trim_end_matches("-v4")
        })
    }

    /// The MJCF file name in Gymnasium's assets folder.
    pub fn xml_file(self) -> &'static str {
        match self {
            Task::HalfCheetah => "half_cheetah.xml",
            Task::Hopper => "hopper.xml",
            Task::Walker2d => "walker2d.xml",
        }
    }

    pub fn frame_skip(self) -> usize {
        match self {
            Task::HalfCheetah => 5,
            Task::Hopper | Task::Walker2d => 4,
        }
    }

    /// `(nq, nv, nu)` the MJCF file must have.
    pub fn model_dims(self) -> (usize, usize, usize) {
        match self {
            Task::HalfCheetah => (9, 9, 6),
            Task::Hopper => (6, 6, 3),
            Task::Walker2d => (9, 9, 6),
        }
    }

    /// qpos without the root x, then qvel: nq - 1 + nv.
    pub fn obs_dim(self) -> usize {
        let (nq, nv, _) = self.model_dims();
        nq - 1 + nv
    }

    /// The observation clips qvel to +-10 (Hopper, Walker2d) or not (HalfCheetah).
    pub fn qvel_clip(self) -> Option<f64> {
        match self {
            Task::HalfCheetah => None,
            Task::Hopper | Task::Walker2d => Some(10.0),
        }
    }

    /// Weight of `sum a^2` in the cost.
    pub fn ctrl_cost_weight(self) -> f64 {
        match self {
            Task::HalfCheetah => 0.1,
            Task::Hopper | Task::Walker2d => 1e-3,
        }
    }

    /// Paid on every step in v4, the terminal one included (`terminate_when_unhealthy` is on, so
    /// `float(is_healthy or True) * 1.0`); v5 pays it only while healthy.
    pub fn healthy_reward(self) -> f64 {
        match self {
            Task::HalfCheetah => 0.0,
            Task::Hopper | Task::Walker2d => 1.0,
        }
    }

    pub fn reset_noise(self) -> ResetNoise {
        match self {
            Task::HalfCheetah => ResetNoise::UniformNormal(0.1),
            Task::Hopper | Task::Walker2d => ResetNoise::Uniform(5e-3),
        }
    }

    /// Gymnasium's `is_healthy` on the simulator state. Comparisons are written the way
    /// Gymnasium writes them, so a NaN anywhere makes the state unhealthy.
    pub fn is_healthy(self, qpos: &[f64], qvel: &[f64]) -> bool {
        let (z, angle) = (qpos[1], qpos[2]);
        match self {
            Task::HalfCheetah => true,
            Task::Hopper => {
                // state_vector()[2:]: qpos[2:] then all of qvel, each strictly within +-100.
                let state_ok = qpos[2..].iter().chain(qvel).all(|&s| -100.0 < s && s < 100.0);
                state_ok && 0.7 < z && z < f64::INFINITY && -0.2 < angle && angle < 0.2
            }
            Task::Walker2d => 0.8 < z && z < 2.0 && -1.0 < angle && angle < 1.0,
        }
    }

    /// `terminated`: HalfCheetah never; the others when unhealthy.
    pub fn terminated(self, qpos: &[f64], qvel: &[f64]) -> bool {
        !self.is_healthy(qpos, qvel)
    }

    /// `_get_obs`: qpos[1:] then qvel, clipped where the task clips it.
    pub fn observe(self, qpos: &[f64], qvel: &[f64], out: &mut Vec<f64>) {
        out.clear();
        out.extend_from_slice(&qpos[1..]);
        match self.qvel_clip() {
            Some(c) => out.extend(qvel.iter().map(|v| v.clamp(-c, c))),
            None => out.extend_from_slice(qvel),
        }
    }
}
