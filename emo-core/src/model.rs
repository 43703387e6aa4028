//! A loaded, validated model and its queries.
//!
//! [`Model`] can only be made by validating a file, so a query only checks its own arguments:
//! lengths (a wrong-sized buffer is an [`Error::ArgLength`], never a panic) and finiteness.
//! Every query works in stack buffers; nothing touches a heap.

use crate::error::{Arg, Error};
use crate::format::EmoFile;
use crate::kernel::Kernel;
use crate::limits::MAX_OUT;
use crate::network;
use crate::pessimistic_mdp::Step;
use crate::rng::{standard_normal, Rng};
use crate::validate::validate;

/// A validated `.emo` model, borrowing its weights from the bytes it was loaded from.
///
/// `Model` is `Sync`: one model may answer queries from many threads at once.
#[derive(Debug, Clone)]
pub struct Model<'a> {
    file: EmoFile<'a>,
    kernel: Kernel,
}

impl<'a> Model<'a> {
    /// Decodes and validates a `.emo` file, copying nothing.
    ///
    /// ```
    /// # fn main() -> Result<(), emo_core::Error> {
    /// # let spec = emo_core::random::RandomSpec::halfcheetah();
    /// # let mut scratch = vec![0u8; spec.scratch_len()];
    /// # let file = spec.build(1, &mut scratch)?;
    /// # let mut bytes = vec![0u8; file.encoded_len()?];
    /// # file.encode(&mut bytes)?;
    /// let model = emo_core::Model::load(&bytes)?;
    /// let obs = [0.0f32; 17];
    /// let act = [0.0f32; 6];
    /// let (mut next_obs, mut variance) = ([0.0f32; 17], [0.0f32; 18]);
    /// let step = model.predict(&obs, &act, &mut next_obs, &mut variance)?;
    /// println!("r = {}, u = {}, r~ = {}, done = {}", step.reward, step.uncertainty, step.penalised_reward, step.done);
    /// # Ok(()) }
    /// ```
    pub fn load(bytes: &'a [u8]) -> Result<Self, Error> {
        Self::from_file(EmoFile::decode(bytes)?)
    }

    /// Validates an already-decoded (or freshly built) file.
    pub fn from_file(file: EmoFile<'a>) -> Result<Self, Error> {
        validate(&file)?;
        Ok(Model { file, kernel: Kernel::detect() })
    }

    /// The file's contents.
    pub fn file(&self) -> &EmoFile<'a> {
        &self.file
    }

    /// State dimension `d`.
    pub fn obs_dim(&self) -> usize {
        usize::from(self.file.dynamics.obs_dim)
    }

    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        usize::from(self.file.dynamics.act_dim)
    }

    /// Outputs of the dynamics network, `d + 1`: the length of the variance buffer.
    pub fn out_dim(&self) -> usize {
        self.obs_dim() + 1
    }

    /// Whether the file holds a policy.
    pub fn has_policy(&self) -> bool {
        self.file.policy.is_some()
    }

    /// The forward kernel in use.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Switches kernels; refuses (returns `false`) one the CPU cannot run.
    pub fn set_kernel(&mut self, kernel: Kernel) -> bool {
        let ok = kernel.is_supported();
        if ok {
            self.kernel = kernel;
        }
        ok
    }

    /// One step of the pessimistic MDP from `(obs, act)`: writes the predicted next observation
    /// `s + delta s` (the mean, the paper's `T_mu`) into `next_obs` (length `d`) and the
    /// per-output variance `Sigma_i` into `variance` (length `d + 1`, the last for `y`), and
    /// returns reward, `u(s, a)`, penalised reward and done.
    pub fn predict(
        &self,
        obs: &[f32],
        act: &[f32],
        next_obs: &mut [f32],
        variance: &mut [f32],
    ) -> Result<Step, Error> {
        self.step(obs, act, next_obs, variance, None::<&mut NoRng>)
    }

    /// As [`Model::predict`], but `s'` and `y` are drawn from the Gaussian,
    /// `mu + sqrt(Sigma) * z`, with standard normals from `rng`. `u(s, a)` is the same as in
    /// `predict`: it depends on `Sigma`, not on the draw.
    pub fn sample<R: Rng>(
        &self,
        obs: &[f32],
        act: &[f32],
        rng: &mut R,
        next_obs: &mut [f32],
        variance: &mut [f32],
    ) -> Result<Step, Error> {
        self.step(obs, act, next_obs, variance, Some(rng))
    }

    /// The raw Gaussian of `[delta s, y]`: `mean` and the bounded `log_var`, each `d + 1`.
    /// For tests and for tools that compare networks; queries want [`Model::predict`].
    pub fn gaussian(
        &self,
        obs: &[f32],
        act: &[f32],
        mean: &mut [f32],
        log_var: &mut [f32],
    ) -> Result<(), Error> {
        self.check_inputs(obs, act)?;
        len(Arg::Mean, mean, self.out_dim())?;
        len(Arg::LogVar, log_var, self.out_dim())?;
        network::dynamics(self.kernel, &self.file.dynamics, obs, act, mean, log_var);
        if mean.iter().chain(log_var.iter()).any(|v| !v.is_finite()) {
            return Err(Error::NonFiniteOutput);
        }
        Ok(())
    }

    /// The policy's deterministic action `tanh(mu(obs))`, scaled to the action bounds, into
    /// `action` (length `act_dim`).
    pub fn act(&self, obs: &[f32], action: &mut [f32]) -> Result<(), Error> {
        let policy = self.file.policy.as_ref().ok_or(Error::NoPolicy)?;
        len(Arg::Obs, obs, self.obs_dim())?;
        len(Arg::Action, action, self.act_dim())?;
        finite(Arg::Obs, obs)?;
        network::policy(self.kernel, policy, obs, action);
        if action.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFiniteOutput);
        }
        Ok(())
    }

    fn check_inputs(&self, obs: &[f32], act: &[f32]) -> Result<(), Error> {
        len(Arg::Obs, obs, self.obs_dim())?;
        len(Arg::Act, act, self.act_dim())?;
        finite(Arg::Obs, obs)?;
        finite(Arg::Act, act)
    }

    fn step<R: Rng>(
        &self,
        obs: &[f32],
        act: &[f32],
        next_obs: &mut [f32],
        variance: &mut [f32],
        rng: Option<&mut R>,
    ) -> Result<Step, Error> {
        let d = self.obs_dim();
        len(Arg::NextObs, next_obs, d)?;
        len(Arg::Variance, variance, d + 1)?;
        let mut mean = [0.0f32; MAX_OUT];
        let mut log_var = [0.0f32; MAX_OUT];
        let (mean, log_var) = (&mut mean[..=d], &mut log_var[..=d]);
        self.gaussian(obs, act, mean, log_var)?;
        for (v, &lv) in variance.iter_mut().zip(log_var.iter()) {
            *v = libm::expf(lv);
        }
        if let Some(rng) = rng {
            for (m, &v) in mean.iter_mut().zip(variance.iter()) {
                *m += libm::sqrtf(v) * standard_normal(rng);
            }
        }
        for ((n, &s), &delta) in next_obs.iter_mut().zip(obs).zip(mean.iter()) {
            *n = s + delta;
        }
        Ok(Step::from_prediction(&self.file.rules, mean[d], log_var, act, next_obs))
    }
}

/// The `R` of a step with no sampling.
enum NoRng {}

impl Rng for NoRng {
    fn next_u64(&mut self) -> u64 {
        match *self {}
    }
}

fn len(arg: Arg, xs: &[f32], expected: usize) -> Result<(), Error> {
    if xs.len() == expected {
        Ok(())
    } else {
        Err(Error::ArgLength { arg, expected, found: xs.len() })
    }
}

fn finite(arg: Arg, xs: &[f32]) -> Result<(), Error> {
    match xs.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFiniteInput { arg, index }),
        None => Ok(()),
    }
}
