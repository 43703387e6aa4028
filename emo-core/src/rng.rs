//! The caller-supplied randomness of a sampled step.
//!
//! `emo-core` owns no random state: a sampled step takes any [`Rng`], so firmware can feed its
//! hardware RNG and a simulator its seeded generator. [`SplitMix64`] is a small, fast default.

/// A source of uniformly random 64-bit words.
pub trait Rng {
    /// The next word.
    fn next_u64(&mut self) -> u64;
}

impl<F: FnMut() -> u64> Rng for F {
    fn next_u64(&mut self) -> u64 {
        self()
    }
}

/// SplitMix64 (Steele, Lea and Flood 2014): one `u64` of state, passes BigCrush.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub const fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    /// The whole state: `SplitMix64::new(g.state())` continues exactly where `g` is, which is
    /// how a checkpointed run resumes its random stream.
    pub const fn state(&self) -> u64 {
        self.state
    }
}

impl Rng for SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

/// A uniform `f32` in `(0, 1]` from the top 24 bits (never 0, so `ln` is finite).
pub fn uniform_open0(rng: &mut impl Rng) -> f32 {
    ((rng.next_u64() >> 40) + 1) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// A standard normal `f32` (Box-Muller).
pub fn standard_normal(rng: &mut impl Rng) -> f32 {
    let u1 = uniform_open0(rng);
    let u2 = uniform_open0(rng);
    libm::sqrtf(-2.0 * libm::logf(u1)) * libm::cosf(core::f32::consts::TAU * u2)
}
