//! Shared by emo-ffi's unit tests, integration tests, benchmark and the C tests' fixture
//! (`examples/fixture.rs`): the bytes of random halfcheetah-shaped models.
#![allow(dead_code)] // each user takes what it needs

use emo_core::format::{EmoFile, F32s};
use emo_core::random::RandomSpec;

/// A random `.emo` file at the paper's halfcheetah shapes (obs 17, act 6, with a policy).
pub fn halfcheetah_bytes(seed: u64) -> Vec<u8> {
    edited_bytes(&RandomSpec::halfcheetah(), seed, |_| {})
}

/// A random file of `spec` after `edit` changed it.
pub fn edited_bytes(
    spec: &RandomSpec<'_>,
    seed: u64,
    edit: impl FnOnce(&mut EmoFile<'_>),
) -> Vec<u8> {
    let mut scratch = vec![0u8; spec.scratch_len()];
    let mut file = spec.build(seed, &mut scratch).expect("random file");
    edit(&mut file);
    let mut bytes = vec![0u8; file.encoded_len().expect("length")];
    file.encode(&mut bytes).expect("encode");
    bytes
}

/// The observation on which [`act_overflow_bytes`]'s policy answers NaN.
pub const ACT_OVERFLOW_OBS: [f32; 17] = {
    let mut obs = [0.0f32; 17];
    obs[0] = 1e30;
    obs[1] = 1e30;
    obs
};

/// A halfcheetah model whose linear policy (no hidden layer: the head reads the z-scored
/// observation) turns [`ACT_OVERFLOW_OBS`] into `inf - inf = NaN` in action 2, which `tanh`
/// keeps: `emo_model_act` must answer `EMO_STATUS_NON_FINITE_OUTPUT`. Ordinary observations
/// give ordinary actions.
pub fn act_overflow_bytes(seed: u64) -> Vec<u8> {
    let spec = RandomSpec { policy_hidden: Some(&[]), ..RandomSpec::halfcheetah() };
    edited_bytes(&spec, seed, |f| {
        if let Some(p) = f.policy.as_mut() {
            let mut w: Vec<f32> = p.mean_head.weight.iter().collect();
            // Rows 0 and 1 (obs 0 and 1), column 2 (action 2): 1e30 * 1e10 overflows.
            (w[2], w[6 + 2]) = (1e10, -1e10);
            let bytes: Vec<u8> = w.iter().flat_map(|v| v.to_le_bytes()).collect();
            p.mean_head.weight = F32s::from_le_bytes(Box::leak(bytes.into_boxed_slice())).into();
        }
    })
}

/// An action whose velocity reward `y - 0.1 |a|^2` overflows (`|a|^2` is infinite) on
/// [`halfcheetah_bytes`]'s models, while their network stays finite.
pub const REWARD_OVERFLOW_ACT: [f32; 6] = [2e19; 6];
