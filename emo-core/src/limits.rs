//! The sizes of the fixed buffers every query works in, and what follows from them: the largest
//! valid file.
//!
//! `emo-core` never allocates: activations live in stack arrays of these sizes, and a file that
//! needs more is refused at load ([`crate::Error::TooLarge`]) instead of overflowing at a query.
//! The values cover the paper's networks (4 x 200 dynamics, 256-256 actor) with room to spare and
//! keep a query's stack use under 8 KiB.

use crate::format::{CHECKSUM_LEN, HEADER_LEN};

/// Hidden layers in a trunk.
pub const MAX_LAYERS: usize = 8;
/// Width of any layer, inputs included.
pub const MAX_WIDTH: usize = 512;
/// State dimension `d`.
pub const MAX_OBS: usize = 128;
/// Action dimension.
pub const MAX_ACT: usize = 64;
/// Outputs of a dynamics head: `d + 1`.
pub const MAX_OUT: usize = MAX_OBS + 1;
/// Bytes of the four provenance strings together (trainer, dataset, SHA-256, config). A
/// trainer's resolved TOML config is a few KiB; the bound is what makes [`MAX_FILE_LEN`] exist.
pub const MAX_PROVENANCE: usize = 64 * 1024;

/// The length of the largest valid `.emo` file (about 16 MB): both networks at every limit
/// above, every optional part present, [`MAX_PROVENANCE`] bytes of provenance, every varint at
/// its longest. A reader can refuse anything longer without looking at it (`Model::load` does;
/// so does `emo_model_load_file` before reading a file); the tests build that largest file.
pub const MAX_FILE_LEN: usize = HEADER_LEN + body_len() + CHECKSUM_LEN;

/// Bytes of postcard's unsigned LEB128 varint of `n`.
const fn varint_len(n: usize) -> usize {
    let mut len = 1;
    let mut rest = n >> 7;
    while rest > 0 {
        len += 1;
        rest >>= 7;
    }
    len
}

/// An `F32s` of `n` values: the byte length, then the bytes.
const fn f32s_len(n: usize) -> usize {
    varint_len(4 * n) + 4 * n
}

const fn layer_len(fan_in: usize, fan_out: usize) -> usize {
    varint_len(fan_in) + varint_len(fan_out) + f32s_len(fan_in * fan_out) + f32s_len(fan_out)
}

/// [`MAX_LAYERS`] hidden layers of [`MAX_WIDTH`] fed `fan_in` inputs, with the count in front.
const fn trunk_len(fan_in: usize) -> usize {
    varint_len(MAX_LAYERS)
        + layer_len(fan_in, MAX_WIDTH)
        + (MAX_LAYERS - 1) * layer_len(MAX_WIDTH, MAX_WIDTH)
}

/// The longest postcard body, field by field as `format::EmoFile` declares them (an enum is its
/// variant index, one byte here, then its fields; an `Option` one byte, then its value).
const fn body_len() -> usize {
    let (inputs, outputs) = (MAX_OBS + MAX_ACT, MAX_OUT);
    let dynamics = varint_len(MAX_OBS)
        + varint_len(MAX_ACT)
        + 1 // activation
        + 2 * f32s_len(inputs)
        + trunk_len(inputs)
        + 2 * layer_len(MAX_WIDTH, outputs)
        + 2 * f32s_len(outputs);
    // Penalty kind and lambda; Velocity(task) is the longer reward rule, Generic { max_abs }
    // the longer termination rule.
    let rules = 1 + 4 + 2 + (1 + 4);
    let policy = 1 // Some
        + 1 // activation
        + 1 + 2 * f32s_len(MAX_OBS) // Some(obs_norm)
        + trunk_len(MAX_OBS)
        + layer_len(MAX_WIDTH, MAX_ACT)
        + 2 * f32s_len(MAX_ACT);
    // Four strings of at most MAX_PROVENANCE bytes together, and a u64 varint (10 bytes at most).
    let provenance = 4 * varint_len(MAX_PROVENANCE) + MAX_PROVENANCE + 10;
    dynamics + rules + policy + provenance
}
