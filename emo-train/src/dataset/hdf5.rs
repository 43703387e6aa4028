//! HDF5 files (D4RL and Minari layouts) through `hdf5-reader` 0.12: pure Rust, read-only, no
//! system library; it reads gzip-chunked datasets and both the old (h5py default) and the
//! newest (`libver="latest"`) file formats. Arrays are taken as raw bytes and decoded here, so
//! float32/float64, integer flags and h5py's bool (an HDF5 enum on int8) all go one way.
//!
//! Writing (`collect`'s D4RL-layout output, `crate::collect::writer`): `hdf5-writer` 0.12, the sibling crate
//! of this reader (same `hdf5-core` types). It writes chunked + deflate datasets, groups by
//! path (`infos/qpos`) and enum types (h5py's bool), and its output is checked against libhdf5
//! by its authors; the tests here use it to build bad files. `hdf5-pure` 0.47 also writes, but
//! it does not read files written with `libver="latest"`, so it would be the weaker single
//! choice; `hdf5-metno` needs the C library.

use std::collections::hash_map::Entry;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use hdf5_reader::{Datatype, Hdf5File};

use super::array::{decode, dtype_error, Endian, KeySource, Numeric, RawArray};
use super::budget::Budget;
use super::DatasetError;

/// An open HDF5 file, with the member listings of the groups visited so far.
pub(super) struct Hdf5Source {
    file: PathBuf,
    h5: Hdf5File,
    /// group path ("" for the root) -> (child groups, child datasets). Minari files have one
    /// group per episode; listing each once keeps lookups from re-walking the root.
    listings: HashMap<String, (Vec<String>, Vec<String>)>,
    /// What the arrays read may take.
    budget: Budget,
}

/// What a name in a group is.
#[derive(Debug, PartialEq, Eq)]
enum Member {
    Group,
    Dataset,
    Absent,
}

impl Hdf5Source {
    /// Opens the file from its bytes (already read for the checksum; no second read).
    pub fn open(file: &Path, bytes: Vec<u8>, budget: Budget) -> Result<Self, DatasetError> {
        let h5 = Hdf5File::from_vec(bytes).map_err(|e| hdf5_error(file, None, e))?;
        Ok(Hdf5Source { file: file.into(), h5, listings: HashMap::new(), budget })
    }

    pub fn file(&self) -> &Path {
        &self.file
    }

    /// The groups directly under the root.
    pub fn root_groups(&mut self) -> Result<Vec<String>, DatasetError> {
        Ok(self.listing("")?.0.clone())
    }

    /// Whether the root holds a dataset called `name`.
    pub fn root_has_dataset(&mut self, name: &str) -> Result<bool, DatasetError> {
        Ok(self.member("", name)? == Member::Dataset)
    }

    fn listing(&mut self, group: &str) -> Result<&(Vec<String>, Vec<String>), DatasetError> {
        match self.listings.entry(group.to_string()) {
            Entry::Occupied(cached) => Ok(cached.into_mut()),
            Entry::Vacant(slot) => {
                let key = (!group.is_empty()).then(|| group.to_string());
                let g = if group.is_empty() { self.h5.root_group() } else { self.h5.group(group) }
                    .map_err(|e| hdf5_error(&self.file, key.clone(), e))?;
                let names = g.member_names().map_err(|e| hdf5_error(&self.file, key, e))?;
                Ok(slot.insert(names))
            }
        }
    }

    fn member(&mut self, group: &str, name: &str) -> Result<Member, DatasetError> {
        let (groups, datasets) = self.listing(group)?;
        Ok(if datasets.iter().any(|d| d == name) {
            Member::Dataset
        } else if groups.iter().any(|g| g == name) {
            Member::Group
        } else {
            Member::Absent
        })
    }
}

impl KeySource for Hdf5Source {
    fn read(&mut self, key: &str) -> Result<Option<RawArray>, DatasetError> {
        // Walk the path one group at a time, so that an absent key is `None` (the layouts decide
        // whether that is an error) and not a decoder error.
        let parts: Vec<&str> = key.split('/').filter(|p| !p.is_empty()).collect();
        let Some((name, parents)) = parts.split_last() else {
            return Ok(None);
        };
        let mut group = String::new();
        for part in parents {
            if self.member(&group, part)? != Member::Group {
                return Ok(None);
            }
            if !group.is_empty() {
                group.push('/');
            }
            group.push_str(part);
        }
        match self.member(&group, name)? {
            Member::Absent => Ok(None),
            Member::Group => Err(DatasetError::Unsupported {
                file: self.file.clone(),
                key: key.into(),
                reason: "is a group, not an array (dictionary observation or action spaces are not read)"
                    .into(),
            }),
            Member::Dataset => {
                let ds = self.h5.dataset(key).map_err(|e| hdf5_error(&self.file, Some(key.into()), e))?;
                read_array(&self.file, key, &ds, &mut self.budget).map(Some)
            }
        }
    }
}

/// Reads a whole dataset and decodes it by its datatype.
fn read_array(
    file: &Path,
    key: &str,
    ds: &hdf5_reader::Dataset,
    budget: &mut Budget,
) -> Result<RawArray, DatasetError> {
    let dtype = ds.dtype();
    // float16 is numeric but not read (no D4RL or Minari file stores it): the error says so.
    let refused = || {
        let expected = "float32 or float64 (float16 is not read), integers or bools";
        dtype_error(file, key.into(), expected, describe(dtype))
    };
    let (numeric, endian, width) = numeric_of(dtype).ok_or_else(refused)?;
    let shape =
        ds.shape().iter().map(|&d| usize::try_from(d)).collect::<Result<Vec<_>, _>>().map_err(
            |_| DatasetError::Unsupported {
                file: file.into(),
                key: key.into(),
                reason: format!("shape {:?} does not fit in memory", ds.shape()),
            },
        )?;
    // The declared size is claimed before the (possibly gzip-compressed) chunks are inflated.
    let stored = shape.iter().try_fold(width as u64, |acc, &d| acc.checked_mul(d as u64));
    budget.claim(file, key, stored.unwrap_or(u64::MAX))?;
    let count: usize = shape.iter().product();
    let raw = ds.read_raw_bytes().map_err(|e| hdf5_error(file, Some(key.into()), e))?;
    if Some(raw.len()) != count.checked_mul(width) {
        return Err(DatasetError::Unsupported {
            file: file.into(),
            key: key.into(),
            reason: format!("{} bytes decoded for {count} elements of {width} bytes", raw.len()),
        });
    }
    let elements = decode(&raw, numeric, endian).ok_or_else(refused)?;
    Ok(RawArray { key: key.into(), shape, elements })
}

/// The numeric class, byte order and element width of a datatype, when it is one these files use.
fn numeric_of(dtype: &Datatype) -> Option<(Numeric, Endian, usize)> {
    let endian = |o: &hdf5_reader::ByteOrder| match o {
        hdf5_reader::ByteOrder::BigEndian => Endian::Big,
        _ => Endian::Little,
    };
    match dtype {
        Datatype::FloatingPoint { size, byte_order } => {
            Some((Numeric::Float(usize::from(*size)), endian(byte_order), usize::from(*size)))
        }
        Datatype::FixedPoint { size, signed, byte_order } => {
            let w = usize::from(*size);
            Some((if *signed { Numeric::Int(w) } else { Numeric::UInt(w) }, endian(byte_order), w))
        }
        // h5py stores numpy bool as an enum {FALSE = 0, TRUE = 1} on int8: decode the base
        // integers, which the flag conversion tests `!= 0`.
        Datatype::Enum { base, .. } => match base.as_ref() {
            Datatype::FixedPoint { .. } => numeric_of(base),
            _ => None,
        },
        Datatype::Bitfield { size, byte_order } => {
            Some((Numeric::UInt(usize::from(*size)), endian(byte_order), usize::from(*size)))
        }
        _ => None,
    }
}

fn describe(dtype: &Datatype) -> String {
    match dtype {
        Datatype::FloatingPoint { size, .. } => format!("float{}", u32::from(*size) * 8),
        Datatype::FixedPoint { size, signed, .. } => {
            format!("{}int{}", if *signed { "" } else { "u" }, u32::from(*size) * 8)
        }
        Datatype::String { .. } => "strings".into(),
        Datatype::Compound { .. } => "a compound type".into(),
        Datatype::Array { .. } => "an array type".into(),
        Datatype::Enum { .. } => "an enum".into(),
        Datatype::VarLen { .. } => "variable-length data".into(),
        Datatype::Opaque { .. } => "opaque data".into(),
        Datatype::Reference { .. } => "references".into(),
        Datatype::Bitfield { .. } => "a bitfield".into(),
    }
}

fn hdf5_error(file: &Path, key: Option<String>, source: hdf5_reader::error::Error) -> DatasetError {
    DatasetError::Hdf5 { file: file.into(), key, source: Box::new(source) }
}
