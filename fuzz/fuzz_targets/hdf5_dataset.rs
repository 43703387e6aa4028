//! emo-train's HDF5 readers (D4RL and Minari layouts, through the hdf5-reader crate) on
//! arbitrary bytes, through `Dataset::from_bytes`.
//!
//! The seeds are written with h5py's default format (superblock 0, version-1 object headers),
//! which has no checksums, so mutations reach the parsers directly; one seed uses the latest
//! format (checksummed metadata) for the version-2 structures' code paths. The load options are
//! picked from a hash of the input.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let options = emo_fuzz::load_options(data);
    emo_fuzz::load_and_check("fuzz.hdf5", data.to_vec(), &options);
});
