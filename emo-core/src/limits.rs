//! The sizes of the fixed buffers every query works in.
//!
//! `emo-core` never allocates: activations live in stack arrays of these sizes, and a file that
//! needs more is refused at load ([`crate::Error::TooLarge`]) instead of overflowing at a query.
//! The values cover the paper's networks (4 x 200 dynamics, 256-256 actor) with room to spare and
//! keep a query's stack use under 8 KiB.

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
