//! Shared by emo-ffi's unit tests, integration tests and benchmark: the bytes of a random
//! halfcheetah-shaped model.

/// A random `.emo` file at the paper's halfcheetah shapes (obs 17, act 6, with a policy).
pub fn halfcheetah_bytes(seed: u64) -> Vec<u8> {
    let spec = emo_core::random::RandomSpec::halfcheetah();
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(seed, &mut scratch).expect("random file");
    let mut bytes = vec![0u8; file.encoded_len().expect("length")];
    file.encode(&mut bytes).expect("encode");
    bytes
}
