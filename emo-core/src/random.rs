//! Random models: for tests, benchmarks, demos and examples, where no trained file is at hand.
//!
//! [`RandomSpec::build`] fills a caller's byte buffer with random little-endian weights and
//! returns an [`EmoFile`] borrowing them, so it works without a heap too. The weights are
//! `N(0, 1 / fan_in)`, biases and statistics small and random: the outputs are of order one for
//! inputs of order one, as a trained network's are. An untrained model predicts nothing useful.
//!
//! ```
//! use emo_core::random::RandomSpec;
//! # fn main() -> Result<(), emo_core::Error> {
//! let spec = RandomSpec::halfcheetah();
//! let mut scratch = vec![0u8; spec.scratch_len()];
//! let file = spec.build(7, &mut scratch)?;
//! let mut bytes = vec![0u8; file.encoded_len()?];
//! file.encode(&mut bytes)?;
//! let model = emo_core::Model::load(&bytes)?;
//! assert_eq!(model.obs_dim(), 17);
//! # Ok(()) }
//! ```

use crate::error::{Error, Part};
use crate::format::{
    Activation, Dynamics, EmoFile, F32s, Layer, Normalisation, Penalty, PenaltyKind, Policy,
    Provenance, RewardRule, Rules, TerminationRule,
};
use crate::limits::MAX_LAYERS;
use crate::rng::{standard_normal, uniform_open0, SplitMix64};
use crate::task::Task;

/// The shapes and rules of a random model.
#[derive(Debug, Clone, Copy)]
pub struct RandomSpec<'a> {
    /// State dimension.
    pub obs_dim: u16,
    /// Action dimension.
    pub act_dim: u16,
    /// Widths of the dynamics trunk's hidden layers.
    pub hidden: &'a [u32],
    /// Widths of the policy's hidden layers, or no policy.
    pub policy_hidden: Option<&'a [u32]>,
    /// Penalty, reward and termination.
    pub rules: Rules,
}

impl RandomSpec<'static> {
    /// The paper's halfcheetah shapes: obs 17, act 6, 4 x 200 swish dynamics, a 256-256 ReLU
    /// policy, velocity reward, trace penalty with lambda 1.
    pub const fn halfcheetah() -> Self {
        RandomSpec {
            obs_dim: 17,
            act_dim: 6,
            hidden: &[200, 200, 200, 200],
            policy_hidden: Some(&[256, 256]),
            rules: Rules {
                penalty: Penalty { kind: PenaltyKind::Trace, lambda: 1.0 },
                reward: RewardRule::Velocity(Task::HalfCheetah),
                termination: TerminationRule::Task(Task::HalfCheetah),
            },
        }
    }

    /// Walker2d's shapes and rules at the paper's network sizes: obs 17 and act 6 as
    /// halfcheetah's, so only the rules tell the two apart.
    pub const fn walker2d() -> Self {
        let mut spec = RandomSpec::halfcheetah();
        spec.rules.reward = RewardRule::Velocity(Task::Walker2d);
        spec.rules.termination = TerminationRule::Task(Task::Walker2d);
        spec
    }
}

/// The widest layer a [`RandomSpec`] builds: far past what a file may hold (`MAX_WIDTH`), and
/// small enough that its sizes cannot overflow.
pub const SPEC_MAX_WIDTH: usize = 1 << 16;

impl<'a> RandomSpec<'a> {
    /// The layer counts within what a file may hold, and widths within [`SPEC_MAX_WIDTH`], so
    /// that no size computed from them overflows (a larger spec is refused here, before any
    /// is), naming the trunk and layer. Widths past `MAX_WIDTH` build: a file a loader must
    /// refuse as too large is one thing a random spec is for.
    fn check_limits(&self) -> Result<(), Error> {
        let trunks = [(self.hidden, Part::Trunk as fn(u8) -> Part)]
            .into_iter()
            .chain(self.policy_hidden.map(|p| (p, Part::PolicyTrunk as fn(u8) -> Part)));
        for (widths, part) in trunks {
            if widths.len() > MAX_LAYERS {
                let found = widths.len();
                return Err(Error::TooLarge {
                    part: part(0),
                    what: "layer count",
                    max: MAX_LAYERS,
                    found,
                });
            }
            for (k, &w) in widths.iter().enumerate() {
                if w as usize > SPEC_MAX_WIDTH {
                    // k < MAX_LAYERS (checked above), so it fits a u8.
                    let part = part(k as u8);
                    return Err(Error::TooLarge {
                        part,
                        what: "width",
                        max: SPEC_MAX_WIDTH,
                        found: w as usize,
                    });
                }
            }
        }
        Ok(())
    }

    fn dynamics_layers(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let n_in = usize::from(self.obs_dim) + usize::from(self.act_dim);
        chain(n_in, self.hidden)
    }

    fn policy_layers(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        chain(usize::from(self.obs_dim), self.policy_hidden.unwrap_or(&[]))
    }

    /// Bytes of scratch [`RandomSpec::build`] needs (`usize::MAX` for a spec too large to
    /// build, which [`RandomSpec::build`] refuses as such).
    pub fn scratch_len(&self) -> usize {
        match self.check_limits() {
            Ok(()) => self.scratch_len_within_limits(),
            Err(_) => usize::MAX,
        }
    }

    /// [`RandomSpec::scratch_len`] of a spec [`RandomSpec::check_limits`] accepted.
    fn scratch_len_within_limits(&self) -> usize {
        // Within the limits no sum below reaches 2^40 floats (widths <= 2^16, <= 8 layers).
        let (obs, act) = (usize::from(self.obs_dim), usize::from(self.act_dim));
        let layer = |(i, o): (usize, usize)| i * o + o;
        let hidden_out = self.hidden.last().map_or(obs + act, |&w| w as usize);
        let mut floats = 2 * (obs + act) + self.dynamics_layers().map(layer).sum::<usize>();
        floats += 2 * layer((hidden_out, obs + 1)) + 2 * (obs + 1);
        if let Some(ph) = self.policy_hidden {
            let policy_out = ph.last().map_or(obs, |&w| w as usize);
            floats += 2 * obs
                + self.policy_layers().map(layer).sum::<usize>()
                + layer((policy_out, act))
                + 2 * act;
        }
        4 * floats
    }

    /// A random file with weights drawn from `seed`, borrowing `scratch` (at least
    /// [`RandomSpec::scratch_len`] bytes; fewer is [`Error::BufferTooSmall`]).
    pub fn build<'s>(&self, seed: u64, scratch: &'s mut [u8]) -> Result<EmoFile<'s>, Error> {
        self.check_limits()?;
        let needed = self.scratch_len_within_limits();
        if scratch.len() < needed {
            return Err(Error::BufferTooSmall { needed, found: scratch.len() });
        }
        let mut arena = Arena { rest: scratch, rng: SplitMix64::new(seed) };
        let (obs, act) = (usize::from(self.obs_dim), usize::from(self.act_dim));
        let mut trunk = heapless::Vec::new();
        for (i, o) in self.dynamics_layers() {
            // Length checked against MAX_LAYERS above.
            let _ = trunk.push(arena.layer(i, o));
        }
        let hidden_out = self.hidden.last().map_or(obs + act, |&w| w as usize);
        let dynamics = Dynamics {
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            activation: Activation::Swish,
            input_norm: arena.normalisation(obs + act),
            trunk,
            mean_head: arena.layer(hidden_out, obs + 1),
            log_var_head: arena.layer(hidden_out, obs + 1),
            log_var_min: arena.fill(obs + 1, |_| -10.0),
            log_var_max: arena.fill(obs + 1, |_| 0.5),
        };
        let policy = match self.policy_hidden {
            None => None,
            Some(ph) => {
                let obs_norm = Some(arena.normalisation(obs));
                let mut trunk = heapless::Vec::new();
                for (i, o) in self.policy_layers() {
                    let _ = trunk.push(arena.layer(i, o));
                }
                let policy_out = ph.last().map_or(obs, |&w| w as usize);
                Some(Policy {
                    activation: Activation::Relu,
                    obs_norm,
                    trunk,
                    mean_head: arena.layer(policy_out, act),
                    action_low: arena.fill(act, |_| -1.0),
                    action_high: arena.fill(act, |_| 1.0),
                })
            }
        };
        Ok(EmoFile {
            dynamics,
            rules: self.rules,
            policy,
            provenance: Provenance {
                trainer: "emo-core random",
                dataset: "",
                dataset_sha256: "",
                seed,
                config: "",
            },
        })
    }
}

/// `(fan_in, fan_out)` of each layer of a chain fed `n_in` inputs.
fn chain(n_in: usize, widths: &[u32]) -> impl Iterator<Item = (usize, usize)> + '_ {
    let ins = core::iter::once(n_in).chain(widths.iter().map(|&w| w as usize));
    ins.zip(widths.iter().map(|&w| w as usize))
}

/// Hands out filled slices of the scratch buffer.
struct Arena<'s> {
    rest: &'s mut [u8],
    rng: SplitMix64,
}

impl<'s> Arena<'s> {
    fn fill(&mut self, n: usize, mut f: impl FnMut(&mut SplitMix64) -> f32) -> F32s<'s> {
        // `build` checked that the scratch holds every array, so the split is in bounds.
        let rest = core::mem::take(&mut self.rest);
        let (head, tail) = rest.split_at_mut(4 * n);
        for chunk in head.as_chunks_mut::<4>().0 {
            *chunk = f(&mut self.rng).to_le_bytes();
        }
        self.rest = tail;
        F32s::from_le_bytes(head)
    }

    fn layer(&mut self, fan_in: usize, fan_out: usize) -> Layer<'s> {
        let scale = 1.0 / libm::sqrtf(fan_in as f32);
        Layer {
            fan_in: fan_in as u32,
            fan_out: fan_out as u32,
            weight: self.fill(fan_in * fan_out, |r| scale * standard_normal(r)).into(),
            bias: self.fill(fan_out, |r| 0.1 * standard_normal(r)),
        }
    }

    fn normalisation(&mut self, n: usize) -> Normalisation<'s> {
        Normalisation {
            mean: self.fill(n, |r| 0.5 * standard_normal(r)),
            std: self.fill(n, |r| 0.5 + uniform_open0(r)),
        }
    }
}
