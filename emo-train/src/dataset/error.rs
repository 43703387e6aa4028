//! Why a dataset file could not be loaded: one variant per kind of fault, each naming the file
//! and, where it applies, the key (an HDF5 dataset path such as `infos/qpos` or
//! `episode_3/actions`, or an NPZ member name), the row, and the expected against the found shape.

use std::path::{Path, PathBuf};

/// What [`Dataset::load`](super::Dataset::load) can fail on.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The file cannot be read at all.
    #[error("cannot read {}: {source}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// Neither an HDF5 file nor a ZIP (NPZ) archive.
    #[error("{}: not a dataset file this reader knows: {reason}", file.display())]
    UnknownFormat { file: PathBuf, reason: String },

    /// The HDF5 decoder refused the file (corrupt, truncated, or a feature it does not read).
    #[error("{}: HDF5 error{}: {source}", file.display(), at_key(key.as_deref()))]
    Hdf5 {
        file: PathBuf,
        key: Option<String>,
        #[source]
        source: Box<hdf5_reader::error::Error>,
    },

    /// The NPZ archive is not a readable ZIP file, or one member of it is not.
    #[error("{}: NPZ archive error{}: {source}", file.display(), at_key(key.as_deref()))]
    Zip {
        file: PathBuf,
        key: Option<String>,
        #[source]
        source: Box<zip::result::ZipError>,
    },

    /// An NPZ member is not a valid NPY array (bad magic, header or length).
    #[error("{}: '{key}' is not a valid NPY array: {reason}", file.display())]
    Npy { file: PathBuf, key: String, reason: String },

    /// An array is larger than this process can hold (its declared or inflated size is
    /// checked before it is read: a small compressed file can stand for gigabytes).
    #[error(
        "{}: '{key}' holds {bytes} bytes once read, more than a dataset may take here ({limit} bytes{}; LoadOptions::max_memory sets it)",
        file.display(), if *limit == 0 { ": the allocator refused" } else { "" }
    )]
    TooLarge { file: PathBuf, key: String, bytes: u64, limit: u64 },

    /// A key the layout needs is not in the file.
    #[error("{}: missing key '{key}'", file.display())]
    MissingKey { file: PathBuf, key: String },

    /// An array has the wrong number of dimensions or the wrong width.
    #[error("{}: '{key}' has shape {found:?}, expected {expected}", file.display())]
    Shape {
        file: PathBuf,
        key: String,
        /// In words, e.g. `[N, 17] (the width of observations)`.
        expected: String,
        found: Vec<usize>,
    },

    /// An array's row count disagrees with the array that fixes the number of transitions.
    #[error(
        "{}: '{key}' has {found} rows, expected {expected} (from {reference})",
        file.display()
    )]
    Length {
        file: PathBuf,
        key: String,
        expected: usize,
        found: usize,
        /// Where `expected` comes from, e.g. `observations` or `episode_3/observations minus one`.
        reference: String,
    },

    /// An array's element type cannot carry what the key means (e.g. strings as observations).
    #[error("{}: '{key}' holds {found}, expected {expected}", file.display())]
    Dtype { file: PathBuf, key: String, expected: &'static str, found: String },

    /// An element holds a value its key cannot mean: a flag other than 0 or 1, or a float64
    /// past float32's range (the trainer's type; narrowing would make it infinite).
    #[error(
        "{}: '{key}' holds {value} at row {row} (element {index}), expected {expected}",
        file.display()
    )]
    Value {
        file: PathBuf,
        key: String,
        /// The row (first index) of the element.
        row: usize,
        /// The element's index in the array, row-major.
        index: usize,
        /// The value as the file stores it.
        value: String,
        expected: &'static str,
    },

    /// Some transitions hold NaN or infinity and `drop_nonfinite` was not set.
    #[error(
        "{}: {count} rows hold non-finite values (first rows {first_rows:?}; the first is in \
         '{key}' at row {key_row}); set drop_nonfinite to skip them",
        file.display()
    )]
    NonFinite {
        file: PathBuf,
        /// How many transitions (rows of the loaded dataset before dropping) are affected.
        count: usize,
        /// The first few of them, as row numbers in the file's transition order.
        first_rows: Vec<usize>,
        /// Where the first bad value is stored, as the file names it.
        key: String,
        key_row: usize,
    },

    /// Nothing to train on: the file has no rows, or none are left after dropping.
    #[error("{}: no transitions: {reason}", file.display())]
    Empty { file: PathBuf, reason: String },

    /// The file uses a layout this reader does not handle (e.g. Minari dictionary observations).
    #[error("{}: '{key}': {reason}", file.display())]
    Unsupported { file: PathBuf, key: String, reason: String },
}

impl DatasetError {
    /// The file the error is about (every variant has one).
    pub fn file(&self) -> &Path {
        match self {
            DatasetError::Io { file, .. }
            | DatasetError::UnknownFormat { file, .. }
            | DatasetError::Hdf5 { file, .. }
            | DatasetError::Zip { file, .. }
            | DatasetError::Npy { file, .. }
            | DatasetError::TooLarge { file, .. }
            | DatasetError::MissingKey { file, .. }
            | DatasetError::Shape { file, .. }
            | DatasetError::Length { file, .. }
            | DatasetError::Dtype { file, .. }
            | DatasetError::Value { file, .. }
            | DatasetError::NonFinite { file, .. }
            | DatasetError::Empty { file, .. }
            | DatasetError::Unsupported { file, .. } => file,
        }
    }
}

fn at_key(key: Option<&str>) -> String {
    key.map(|k| format!(" in '{k}'")).unwrap_or_default()
}
