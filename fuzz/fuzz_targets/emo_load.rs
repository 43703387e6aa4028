//! `emo_core::Model::load` on arbitrary bytes, with the CRC-32 resealed.
//!
//! A `.emo` file ends with a CRC-32 of everything before it, so nearly every random mutation
//! would stop at the checksum. The target recomputes the CRC over the (mutated) body and writes it
//! into the last 4 bytes before loading (`emo_fuzz::reseal_emo`), so mutations reach the
//! postcard decoder and validation. A file that loads is queried once per kernel the CPU
//! supports (`predict`, and `act` when it has a policy) on zero inputs of the right sizes:
//! errors are fine, panics are findings.
#![no_main]

use emo_core::{Kernel, Model};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut bytes = data.to_vec();
    emo_fuzz::reseal_emo(&mut bytes);
    let mut model = match Model::load(&bytes) {
        Ok(model) => model,
        Err(e) => {
            if emo_fuzz::verbose() {
                eprintln!("refused: {e}");
            }
            return;
        }
    };
    if emo_fuzz::verbose() {
        eprintln!(
            "loaded: obs {} act {} policy {}",
            model.obs_dim(),
            model.act_dim(),
            model.has_policy()
        );
    }
    let obs = vec![0.0f32; model.obs_dim()];
    let act = vec![0.0f32; model.act_dim()];
    let mut next_obs = vec![0.0f32; model.obs_dim()];
    let mut variance = vec![0.0f32; model.out_dim()];
    let mut action = vec![0.0f32; model.act_dim()];
    for kernel in Kernel::ALL {
        if !model.set_kernel(kernel) {
            continue;
        }
        let _ = model.predict(&obs, &act, &mut next_obs, &mut variance);
        if model.has_policy() {
            let _ = model.act(&obs, &mut action);
        }
    }
});
