//! The environments' random generator. Gymnasium draws reset noise from numpy's PCG64; matching
//! its exact stream would mean re-implementing numpy's SeedSequence and ziggurat, and nothing
//! here needs that (parity tests start from recorded states). What matters is that a seed names
//! one initial state on every platform and release: ChaCha8 has a fixed, documented stream.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The generator every environment owns.
pub type EnvRng = ChaCha8Rng;

/// A generator seeded from a `u64` (Gymnasium's `reset(seed=...)`).
pub fn seeded(seed: u64) -> EnvRng {
    ChaCha8Rng::seed_from_u64(seed)
}
