//! A loaded, validated model and its queries.
//!
//! [`Model`] can only be made by validating a file, so a query only checks its own arguments:
//! lengths (a wrong-sized buffer is an [`Error::ArgLength`], never a panic) and finiteness.
//! Every query works in stack buffers; nothing touches a heap. Every answer is checked before
//! it is handed out: a value that overflowed f32 (a finite input far out of distribution, a
//! huge action in the velocity reward, `lambda * u`) is [`Error::NonFiniteOutput`], never an
//! `Ok` holding an infinity or NaN, and a query that fails writes none of its output buffers.

use crate::error::{Arg, Error};
use crate::format::EmoFile;
use crate::kernel::Kernel;
use crate::limits::{MAX_ACT, MAX_OBS, MAX_OUT};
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
    ///
    /// Every one of these is finite, or the answer is [`Error::NonFiniteOutput`]; on any error
    /// neither buffer is written.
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
    /// For tests and for tools that compare networks; queries want [`Model::predict`]. Written
    /// only when every value is finite.
    pub fn gaussian(
        &self,
        obs: &[f32],
        act: &[f32],
        mean: &mut [f32],
        log_var: &mut [f32],
    ) -> Result<(), Error> {
        self.check_inputs(obs, act)?;
        let out = self.out_dim();
        len(Arg::Mean, mean, out)?;
        len(Arg::LogVar, log_var, out)?;
        let (mut m, mut lv) = ([0.0f32; MAX_OUT], [0.0f32; MAX_OUT]);
        self.network(obs, act, &mut m[..out], &mut lv[..out])?;
        mean.copy_from_slice(&m[..out]);
        log_var.copy_from_slice(&lv[..out]);
        Ok(())
    }

    /// The policy's deterministic action `tanh(mu(obs))`, scaled to the action bounds, into
    /// `action` (length `act_dim`); [`Error::NonFiniteOutput`] if the network answers NaN, and
    /// then `action` is not written.
    pub fn act(&self, obs: &[f32], action: &mut [f32]) -> Result<(), Error> {
        let policy = self.file.policy.as_ref().ok_or(Error::NoPolicy)?;
        len(Arg::Obs, obs, self.obs_dim())?;
        len(Arg::Action, action, self.act_dim())?;
        finite(Arg::Obs, obs)?;
        let mut out = [0.0f32; MAX_ACT];
        let out = &mut out[..action.len()];
        network::policy(self.kernel, policy, obs, out);
        // tanh keeps an overflowed mean in the bounds, but not a NaN (inf - inf in the head).
        if !all_finite(out) {
            return Err(Error::NonFiniteOutput);
        }
        action.copy_from_slice(out);
        Ok(())
    }

    fn check_inputs(&self, obs: &[f32], act: &[f32]) -> Result<(), Error> {
        len(Arg::Obs, obs, self.obs_dim())?;
        len(Arg::Act, act, self.act_dim())?;
        finite(Arg::Obs, obs)?;
        finite(Arg::Act, act)
    }

    /// The dynamics network into `mean` and `log_var` (the caller checked every length and
    /// input), refusing a non-finite output.
    fn network(
        &self,
        obs: &[f32],
        act: &[f32],
        mean: &mut [f32],
        log_var: &mut [f32],
    ) -> Result<(), Error> {
        network::dynamics(self.kernel, &self.file.dynamics, obs, act, mean, log_var);
        if all_finite(mean) && all_finite(log_var) {
            Ok(())
        } else {
            Err(Error::NonFiniteOutput)
        }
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
        self.check_inputs(obs, act)?;
        let (mut mean, mut log_var) = ([0.0f32; MAX_OUT], [0.0f32; MAX_OUT]);
        let (mean, log_var) = (&mut mean[..=d], &mut log_var[..=d]);
        self.network(obs, act, mean, log_var)?;
        // Computed in stack buffers and copied out only once every answer is known finite.
        let (mut var, mut next) = ([0.0f32; MAX_OUT], [0.0f32; MAX_OBS]);
        let (var, next) = (&mut var[..=d], &mut next[..d]);
        for (v, &lv) in var.iter_mut().zip(log_var.iter()) {
            *v = libm::expf(lv);
        }
        if let Some(rng) = rng {
            for (m, &v) in mean.iter_mut().zip(var.iter()) {
                *m += libm::sqrtf(v) * standard_normal(rng);
            }
        }
        for ((n, &s), &delta) in next.iter_mut().zip(obs).zip(mean.iter()) {
            *n = s + delta;
        }
        let step = Step::from_prediction(&self.file.rules, mean[d], log_var, act, next);
        // Validation keeps the variances and u finite; s + delta, a velocity reward of a huge
        // action and lambda * u can still overflow.
        let scalars = [step.reward, step.uncertainty, step.penalised_reward];
        if !(all_finite(var) && all_finite(next) && all_finite(&scalars)) {
            return Err(Error::NonFiniteOutput);
        }
        next_obs.copy_from_slice(next);
        variance.copy_from_slice(var);
        Ok(step)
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

/// Whether every value is finite.
#[inline]
fn all_finite(xs: &[f32]) -> bool {
    xs.iter().all(|v| v.is_finite())
}

fn finite(arg: Arg, xs: &[f32]) -> Result<(), Error> {
    match xs.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFiniteInput { arg, index }),
        None => Ok(()),
    }
}
