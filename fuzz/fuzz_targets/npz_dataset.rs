//! emo-train's NPZ reader (ZIP container, `.npy` members, D4RL key names) on arbitrary bytes,
//! through `Dataset::from_bytes`.
//!
//! Every member's CRC-32 is recomputed and written back first (`emo_fuzz::reseal_zip`): the zip
//! crate checks it at the end of each member, so without resealing nearly every mutation of the
//! `.npy` data would stop there. The load options are picked from a hash of the input.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let options = emo_fuzz::load_options(data);
    let mut bytes = data.to_vec();
    emo_fuzz::reseal_zip(&mut bytes);
    emo_fuzz::load_and_check("fuzz.npz", bytes, &options);
});
