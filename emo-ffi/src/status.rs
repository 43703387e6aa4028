//! Status codes: one per kind of failure a C caller can act on, a static message for each, and
//! the mapping from `emo_core::Error` (and this crate's own failures) onto them.
//!
//! The codes are few and stable (adding one is not an ABI break; renumbering one is); the facts
//! of one failure (which argument, expected against found, the path) go to the thread's detail
//! string, see [`crate::detail`].

use core::ffi::c_char;
use core::fmt;

use emo_core::Error;

use crate::model::EMO_MAX_FILE_LEN;

/// What a call of the C ABI returns. `EMO_STATUS_OK` is 0; every other value is a failure, and
/// then no out-parameter was written, with one exception: `EMO_STATUS_NON_FINITE_OUTPUT` from
/// `emo_model_predict_batch` leaves the rows before the failing one written (see there).
#[allow(non_camel_case_types)]
#[repr(i32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum emo_status {
    /// Success.
    Ok = 0,
    /// A pointer argument was NULL.
    NullArgument = 1,
    /// A length argument does not match the model's dimension (or the row count of a batch).
    ArgLength = 2,
    /// An input (obs or act) holds a NaN or an infinity.
    NonFiniteInput = 3,
    /// An answer (the network's output, or the next observation, reward or penalised reward
    /// computed from it) overflowed for this finite input: far outside the training data.
    NonFiniteOutput = 4,
    /// `emo_model_act` on a file that holds no policy.
    NoPolicy = 5,
    /// The file could not be read (missing, unreadable, or a path that is not valid).
    Io = 6,
    /// The bytes end inside the fixed header (magic, version and checksum: empty included, and
    /// any strict prefix of the magic). A longer cut of a file fails its checksum instead.
    Truncated = 7,
    /// The bytes do not start with the `.emo` magic.
    BadMagic = 8,
    /// The file is of a format version this library does not read.
    UnsupportedVersion = 9,
    /// The CRC-32 does not match: the file is corrupt or was cut short.
    Checksum = 10,
    /// The body is not a valid encoding (bad bytes under a valid checksum, or trailing bytes).
    Malformed = 11,
    /// The file decodes but its parts do not fit together, or hold a NaN or a forbidden value.
    InvalidModel = 12,
    /// A dimension of the file exceeds what this library's fixed buffers hold, or the file is
    /// longer than `EMO_MAX_FILE_LEN`.
    TooLarge = 13,
    /// A bug in emo: a panic was caught at the C boundary. Please report it.
    Internal = 14,
    /// A pointer argument is not aligned for its type (a `float *` taken at an odd byte of a
    /// buffer, say): reading through it is undefined behaviour, so it is refused.
    MisalignedArgument = 15,
    /// Two array arguments share memory where the call would read one after writing the other
    /// (an output over an input or over another output). Only `next_obs == obs`, the very same
    /// array, is allowed: stepping in place.
    OverlappingArguments = 16,
}

/// Every code, in order: the table `emo_status_message` looks a C caller's code up in. Private,
/// so that cbindgen leaves it out of the header.
const ALL: [emo_status; 17] = [
    emo_status::Ok,
    emo_status::NullArgument,
    emo_status::ArgLength,
    emo_status::NonFiniteInput,
    emo_status::NonFiniteOutput,
    emo_status::NoPolicy,
    emo_status::Io,
    emo_status::Truncated,
    emo_status::BadMagic,
    emo_status::UnsupportedVersion,
    emo_status::Checksum,
    emo_status::Malformed,
    emo_status::InvalidModel,
    emo_status::TooLarge,
    emo_status::Internal,
    emo_status::MisalignedArgument,
    emo_status::OverlappingArguments,
];

impl emo_status {
    /// The code's message, NUL-terminated so it can be handed to C as it is.
    pub const fn message_z(self) -> &'static str {
        match self {
            emo_status::Ok => "ok\0",
            emo_status::NullArgument => "a pointer argument is NULL\0",
            emo_status::ArgLength => "a length does not match the model's dimension\0",
            emo_status::NonFiniteInput => "an input holds NaN or infinity\0",
            emo_status::NonFiniteOutput => {
                "an answer is not finite for this input (far out of distribution)\0"
            }
            emo_status::NoPolicy => "this .emo file holds no policy\0",
            emo_status::Io => "the file could not be read\0",
            emo_status::Truncated => "truncated .emo file (too short to hold a model)\0",
            emo_status::BadMagic => "not an .emo file (bad magic bytes)\0",
            emo_status::UnsupportedVersion => "unsupported .emo format version\0",
            emo_status::Checksum => "corrupt or truncated .emo file (CRC-32 mismatch)\0",
            emo_status::Malformed => "malformed .emo body\0",
            emo_status::InvalidModel => {
                "invalid model: its parts do not fit together or hold bad values\0"
            }
            emo_status::TooLarge => "the model is larger than this library supports\0",
            emo_status::Internal => "internal error in emo (a caught panic): please report it\0",
            emo_status::MisalignedArgument => "a pointer argument is not aligned for its type\0",
            emo_status::OverlappingArguments => "two array arguments overlap in memory\0",
        }
    }
}

impl From<&Error> for emo_status {
    fn from(e: &Error) -> Self {
        match e {
            Error::Truncated { .. } => emo_status::Truncated,
            Error::BadMagic { .. } => emo_status::BadMagic,
            Error::UnsupportedVersion { .. } => emo_status::UnsupportedVersion,
            Error::Checksum { .. } => emo_status::Checksum,
            Error::Malformed(_) | Error::TrailingBytes { .. } => emo_status::Malformed,
            Error::Shape { .. } | Error::NonFinite { .. } | Error::InvalidValue { .. } => {
                emo_status::InvalidModel
            }
            Error::TooLarge { .. } => emo_status::TooLarge,
            Error::ArgLength { .. } => emo_status::ArgLength,
            Error::NonFiniteInput { .. } => emo_status::NonFiniteInput,
            Error::NonFiniteOutput => emo_status::NonFiniteOutput,
            Error::NoPolicy => emo_status::NoPolicy,
            // Only encoding reports it, and the C ABI never encodes: reaching it is a bug.
            Error::BufferTooSmall { .. } => emo_status::Internal,
        }
    }
}

/// A failed call: its status code, and the facts for the detail string.
#[derive(Debug)]
pub(crate) enum Failure {
    /// A NULL pointer argument, by name.
    Null(&'static str),
    /// A pointer argument not aligned for its type, by name, with the alignment it needs.
    Misaligned { name: &'static str, align: usize },
    /// Two array arguments, by name, whose memory overlaps (`written` is an output).
    Overlap { written: &'static str, other: &'static str },
    /// `emo-core` refused.
    Core(Error),
    /// Row `row` of a batch failed (after the whole batch's inputs were checked).
    Row { row: usize, error: Error },
    /// `n` rows of a batch would not fit in the address space.
    Rows { n: usize, dim: usize },
    /// A path that cannot name a file here (not UTF-8 on a platform that needs it).
    #[cfg_attr(unix, allow(dead_code))]
    Path,
    /// Reading the file at `path` failed.
    Io { path: std::path::PathBuf, error: std::io::Error },
    /// The file at `path` is longer than any valid `.emo` file: `len` bytes by its size, or
    /// `None` when the read went past the limit (the file grew, or is a device).
    TooLong { path: std::path::PathBuf, len: Option<u64> },
    /// A panic was caught at the boundary.
    Panic,
}

impl Failure {
    pub(crate) fn status(&self) -> emo_status {
        match self {
            Failure::Null(_) => emo_status::NullArgument,
            Failure::Misaligned { .. } => emo_status::MisalignedArgument,
            Failure::Overlap { .. } => emo_status::OverlappingArguments,
            Failure::Core(e) | Failure::Row { error: e, .. } => e.into(),
            Failure::Rows { .. } => emo_status::ArgLength,
            Failure::Path | Failure::Io { .. } => emo_status::Io,
            Failure::TooLong { .. } => emo_status::TooLarge,
            Failure::Panic => emo_status::Internal,
        }
    }
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        Failure::Core(e)
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Failure::Null(arg) => write!(f, "argument `{arg}` is NULL"),
            Failure::Misaligned { name, align } => {
                write!(f, "argument `{name}` is not aligned to {align} bytes")
            }
            Failure::Overlap { written, other } => write!(
                f,
                "arguments `{written}` and `{other}` overlap in memory (only next_obs == obs, the \
                 same array, is allowed)"
            ),
            Failure::Core(e) => write!(f, "{e}"),
            Failure::Row { row, error } => write!(f, "row {row}: {error}"),
            Failure::Rows { n, dim } => {
                write!(f, "{n} rows of {dim} values overflow the address space")
            }
            Failure::Path => f.write_str("the path is not valid UTF-8"),
            // The reason first: a long path is what the detail's length limit cuts.
            Failure::Io { path, error } => write!(f, "{error}: cannot read {}", path.display()),
            Failure::TooLong { path, len: Some(len) } => write!(
                f,
                "longer than the largest valid .emo file (EMO_MAX_FILE_LEN, {EMO_MAX_FILE_LEN} \
                 bytes): {} is {len} bytes",
                path.display()
            ),
            Failure::TooLong { path, len: None } => write!(
                f,
                "longer than the largest valid .emo file (EMO_MAX_FILE_LEN, {EMO_MAX_FILE_LEN} \
                 bytes), read stopped there: {}",
                path.display()
            ),
            Failure::Panic => {
                f.write_str("a panic was caught at the C boundary (a bug in emo-ffi)")
            }
        }
    }
}

/// The static message of a status code, NUL-terminated; never NULL. Takes the code as an
/// `int32_t` so that any value a C caller passes is defined: an unknown one gets
/// `"unknown emo_status code"`.
#[no_mangle]
pub extern "C" fn emo_status_message(status: i32) -> *const c_char {
    let message = ALL
        .iter()
        .find(|s| **s as i32 == status)
        .map_or("unknown emo_status code\0", |s| s.message_z());
    message.as_ptr().cast()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_their_index_and_messages_distinct_and_nul_terminated() {
        for (i, s) in ALL.iter().enumerate() {
            assert_eq!(*s as i32, i as i32, "ALL is in code order");
            let m = s.message_z();
            assert!(m.ends_with('\0') && m.len() > 1 && !m[..m.len() - 1].contains('\0'));
            let others = ALL.iter().filter(|o| o.message_z() == m).count();
            assert_eq!(others, 1, "{s:?} shares its message");
        }
        // SAFETY: emo_status_message returns static NUL-terminated strings.
        let unknown = unsafe { core::ffi::CStr::from_ptr(emo_status_message(-7)) };
        assert_eq!(unknown.to_str().ok(), Some("unknown emo_status code"));
    }
}
