//! The one error type of `emo-core`.
//!
//! Every variant carries the facts a user needs to fix the input: which part of the file or which
//! argument, what was expected and what was found. `emo-ffi` maps each variant to a status code,
//! so variants are few and stable; the detail lives in their fields.

use core::fmt;

/// Where in a `.emo` file a problem was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The input normalisation of the dynamics network.
    InputNorm,
    /// Hidden layer `n` (from 0) of the dynamics trunk.
    Trunk(u8),
    /// The mean head of the dynamics network.
    MeanHead,
    /// The log-variance head of the dynamics network.
    LogVarHead,
    /// The soft-clamp bounds of the log-variance.
    LogVarBounds,
    /// The penalty (kind and lambda).
    Penalty,
    /// The reward or termination rule.
    Rules,
    /// The observation normalisation of the policy.
    PolicyNorm,
    /// Hidden layer `n` (from 0) of the policy trunk.
    PolicyTrunk(u8),
    /// The mean head of the policy.
    PolicyHead,
    /// The action bounds of the policy.
    ActionBounds,
    /// The provenance strings.
    Provenance,
    /// The file as a whole (its length).
    File,
}

impl fmt::Display for Part {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Part::InputNorm => f.write_str("dynamics input normalisation"),
            Part::Trunk(n) => write!(f, "dynamics trunk layer {n}"),
            Part::MeanHead => f.write_str("dynamics mean head"),
            Part::LogVarHead => f.write_str("dynamics log-variance head"),
            Part::LogVarBounds => f.write_str("log-variance bounds"),
            Part::Penalty => f.write_str("penalty"),
            Part::Rules => f.write_str("reward/termination rules"),
            Part::PolicyNorm => f.write_str("policy observation normalisation"),
            Part::PolicyTrunk(n) => write!(f, "policy trunk layer {n}"),
            Part::PolicyHead => f.write_str("policy mean head"),
            Part::ActionBounds => f.write_str("policy action bounds"),
            Part::Provenance => f.write_str("provenance"),
            Part::File => f.write_str(".emo file"),
        }
    }
}

/// An argument of a query.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arg {
    /// The observation passed in.
    Obs,
    /// The action passed in.
    Act,
    /// The buffer for the predicted next observation.
    NextObs,
    /// The buffer for the per-output variance.
    Variance,
    /// The buffer for the policy's action.
    Action,
    /// The buffer for the Gaussian's mean.
    Mean,
    /// The buffer for the Gaussian's log-variance.
    LogVar,
}

impl fmt::Display for Arg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Arg::Obs => "obs",
            Arg::Act => "act",
            Arg::NextObs => "next_obs buffer",
            Arg::Variance => "variance buffer",
            Arg::Action => "action buffer",
            Arg::Mean => "mean buffer",
            Arg::LogVar => "log-variance buffer",
        })
    }
}

/// Everything that can go wrong in `emo-core`.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// The bytes end before the fixed header (magic, version) and checksum.
    Truncated {
        /// Bytes the smallest valid file needs.
        needed: usize,
        /// Bytes given.
        found: usize,
    },
    /// The bytes do not start with the `.emo` magic.
    BadMagic {
        /// The first bytes found (zero-padded when fewer).
        found: [u8; 8],
    },
    /// The file is of a format version this library does not read.
    UnsupportedVersion {
        /// The version in the file.
        found: u16,
        /// The newest version this library reads (it reads every one from 1).
        supported: u16,
    },
    /// The checksum over the file does not match: the file is corrupt or truncated.
    Checksum {
        /// The CRC-32 stored in the file's last four bytes.
        stored: u32,
        /// The CRC-32 of the bytes before it.
        computed: u32,
    },
    /// The body is not a valid postcard encoding of the format's types.
    Malformed(postcard::Error),
    /// Bytes left over after the body.
    TrailingBytes {
        /// How many.
        count: usize,
    },
    /// A dimension in the file disagrees with another.
    Shape {
        /// Where.
        part: Part,
        /// What (`"weight"`, `"fan_in"`, ...).
        what: &'static str,
        /// The size the rest of the file implies.
        expected: usize,
        /// The size found.
        found: usize,
    },
    /// A dimension exceeds what the fixed-size buffers of this library hold.
    TooLarge {
        /// Where.
        part: Part,
        /// What.
        what: &'static str,
        /// The largest value supported.
        max: usize,
        /// The value found.
        found: usize,
    },
    /// A weight or statistic is NaN or infinite.
    NonFinite {
        /// Where.
        part: Part,
        /// Which array.
        what: &'static str,
        /// The first bad index in that array.
        index: usize,
    },
    /// A value is finite but not allowed (a zero std, min above max, a negative lambda, ...).
    InvalidValue {
        /// Where.
        part: Part,
        /// Why.
        reason: &'static str,
    },
    /// A query argument or caller buffer has the wrong length.
    ArgLength {
        /// Which argument.
        arg: Arg,
        /// The length the model needs.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// A query input is NaN or infinite.
    NonFiniteInput {
        /// Which argument.
        arg: Arg,
        /// The first bad index.
        index: usize,
    },
    /// An answer overflowed f32 for this finite input: the network's output, or the step's
    /// arithmetic on it (`s + delta s`, a velocity reward of a huge action, `lambda * u`). The
    /// input lies far outside anything the model was trained on.
    NonFiniteOutput,
    /// `act` was called on a file that holds no policy.
    NoPolicy,
    /// The caller's buffer is too small to encode the file into.
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        found: usize,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Truncated { needed, found } => {
                write!(f, "truncated .emo file: {found} bytes, at least {needed} needed")
            }
            Error::BadMagic { found } => write!(f, "not an .emo file: first bytes are {found:02x?}"),
            Error::UnsupportedVersion { found, supported } => {
                write!(f, ".emo format version {found} is not supported (this library reads versions 1 to {supported})")
            }
            Error::Checksum { stored, computed } => write!(
                f,
                "corrupt or truncated .emo file: stored CRC-32 {stored:#010x}, computed {computed:#010x}"
            ),
            Error::Malformed(e) => write!(f, "malformed .emo body: {e}"),
            Error::TrailingBytes { count } => write!(f, "{count} unexpected bytes after the .emo body"),
            Error::Shape { part, what, expected, found } => {
                write!(f, "{part}: {what} has size {found}, expected {expected}")
            }
            Error::TooLarge { part, what, max, found } => {
                write!(f, "{part}: {what} is {found}, larger than the supported {max}")
            }
            Error::NonFinite { part, what, index } => {
                write!(f, "{part}: {what}[{index}] is not finite")
            }
            Error::InvalidValue { part, reason } => write!(f, "{part}: {reason}"),
            Error::ArgLength { arg, expected, found } => {
                write!(f, "{arg} has length {found}, the model needs {expected}")
            }
            Error::NonFiniteInput { arg, index } => write!(f, "{arg}[{index}] is not finite"),
            Error::NonFiniteOutput => {
                f.write_str("an answer overflowed f32 for this input (far out of distribution)")
            }
            Error::NoPolicy => f.write_str("this .emo file holds no policy"),
            Error::BufferTooSmall { needed, found } => {
                write!(f, "buffer of {found} bytes is too small, {needed} needed")
            }
        }
    }
}

impl core::error::Error for Error {}

impl From<postcard::Error> for Error {
    fn from(e: postcard::Error) -> Self {
        Error::Malformed(e)
    }
}
