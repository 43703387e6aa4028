//! A typed view of a model for fixed-size `nalgebra` vectors.
//!
//! Firmware usually knows its dimensions at compile time. [`Model::typed`] checks them against
//! the file once; after that a query cannot be given a wrong-sized buffer, because the types
//! carry the sizes (`SVector<f32, D>`), and the answers come back by value on the stack.

use nalgebra::SVector;

use crate::error::{Arg, Error};
use crate::limits::MAX_OUT;
use crate::model::Model;
use crate::pessimistic_mdp::Step;
use crate::rng::Rng;

/// A model whose state and action sizes are `D` and `A`.
#[derive(Debug, Clone, Copy)]
pub struct Typed<'m, 'a, const D: usize, const A: usize> {
    model: &'m Model<'a>,
}

/// A predicted step, by value.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction<const D: usize> {
    /// `s + delta s`.
    pub next_obs: SVector<f32, D>,
    /// `Sigma_i` of the state outputs.
    pub state_variance: SVector<f32, D>,
    /// `Sigma` of the reward (or velocity) output.
    pub reward_variance: f32,
    /// Reward, uncertainty, penalised reward, done.
    pub step: Step,
}

impl<'a> Model<'a> {
    /// A typed view; `D` and `A` must equal the file's dimensions.
    ///
    /// ```
    /// # fn main() -> Result<(), emo_core::Error> {
    /// # let spec = emo_core::random::RandomSpec::halfcheetah();
    /// # let mut scratch = vec![0u8; spec.scratch_len()];
    /// # let file = spec.build(1, &mut scratch)?;
    /// # let mut bytes = vec![0u8; file.encoded_len()?];
    /// # file.encode(&mut bytes)?;
    /// let model = emo_core::Model::load(&bytes)?;
    /// let cheetah = model.typed::<17, 6>()?;
    /// let p = cheetah.predict(&nalgebra::SVector::zeros(), &nalgebra::SVector::zeros())?;
    /// let a = cheetah.act(&p.next_obs)?;
    /// assert!(a.iter().all(|x| x.abs() <= 1.0));
    /// # Ok(()) }
    /// ```
    pub fn typed<const D: usize, const A: usize>(&self) -> Result<Typed<'_, 'a, D, A>, Error> {
        if D != self.obs_dim() {
            return Err(Error::ArgLength { arg: Arg::Obs, expected: self.obs_dim(), found: D });
        }
        if A != self.act_dim() {
            return Err(Error::ArgLength { arg: Arg::Act, expected: self.act_dim(), found: A });
        }
        Ok(Typed { model: self })
    }
}

impl<const D: usize, const A: usize> Typed<'_, '_, D, A> {
    /// [`Model::predict`].
    pub fn predict(
        &self,
        obs: &SVector<f32, D>,
        act: &SVector<f32, A>,
    ) -> Result<Prediction<D>, Error> {
        let mut next_obs = SVector::<f32, D>::zeros();
        let mut variance = [0.0f32; MAX_OUT];
        let step = self.model.predict(
            obs.as_slice(),
            act.as_slice(),
            next_obs.as_mut_slice(),
            &mut variance[..=D],
        )?;
        Ok(Self::prediction(next_obs, &variance, step))
    }

    /// [`Model::sample`].
    pub fn sample<R: Rng>(
        &self,
        obs: &SVector<f32, D>,
        act: &SVector<f32, A>,
        rng: &mut R,
    ) -> Result<Prediction<D>, Error> {
        let mut next_obs = SVector::<f32, D>::zeros();
        let mut variance = [0.0f32; MAX_OUT];
        let step = self.model.sample(
            obs.as_slice(),
            act.as_slice(),
            rng,
            next_obs.as_mut_slice(),
            &mut variance[..=D],
        )?;
        Ok(Self::prediction(next_obs, &variance, step))
    }

    /// [`Model::act`].
    pub fn act(&self, obs: &SVector<f32, D>) -> Result<SVector<f32, A>, Error> {
        let mut action = SVector::<f32, A>::zeros();
        self.model.act(obs.as_slice(), action.as_mut_slice())?;
        Ok(action)
    }

    fn prediction(
        next_obs: SVector<f32, D>,
        variance: &[f32; MAX_OUT],
        step: Step,
    ) -> Prediction<D> {
        Prediction {
            next_obs,
            state_variance: SVector::from_fn(|i, _| variance[i]),
            reward_variance: variance[D],
            step,
        }
    }
}
