//! Arrays as a container (HDF5 or NPZ) stores them, before a layout gives them meaning: a shape
//! and typed elements, converted here to what a [`Dataset`](super::Dataset) holds (`f32`
//! transitions, `f64` simulator state, `bool` flags), with the shape checks that every layout
//! shares. Also [`KeySource`], the one call a layout needs from a container.

use std::path::Path;

use super::DatasetError;

/// One array read from a file: its key, its shape (row-major) and its elements.
#[derive(Debug)]
pub(super) struct RawArray {
    pub key: String,
    pub shape: Vec<usize>,
    pub elements: Elements,
}

/// Elements in the widest Rust type of their class. Integers are widened to 64 bits: only flags
/// (`terminals`, `timeouts`) are ever integers in these files, and they must be 0 or 1.
#[derive(Debug)]
pub(super) enum Elements {
    F32(Vec<f32>),
    F64(Vec<f64>),
    /// numpy `bool` (one byte, tested `!= 0`, as numpy reads it).
    Bool(Vec<bool>),
    /// Signed integers, and HDF5 enums on them (h5py writes `bool` as an enum on int8).
    Int(Vec<i64>),
    UInt(Vec<u64>),
}

impl Elements {
    fn describe(&self) -> &'static str {
        match self {
            Elements::F32(_) => "float32",
            Elements::F64(_) => "float64",
            Elements::Bool(_) => "bool",
            Elements::Int(_) => "signed integers",
            Elements::UInt(_) => "unsigned integers",
        }
    }
}

/// A container that maps keys (`observations`, `infos/qpos`, `episode_0/actions`) to arrays.
pub(super) trait KeySource {
    /// The array under `key`, or `None` when the file has no such key.
    fn read(&mut self, key: &str) -> Result<Option<RawArray>, DatasetError>;
}

/// Reads `key`, which the layout cannot do without.
pub(super) fn required(
    file: &Path,
    source: &mut dyn KeySource,
    key: &str,
) -> Result<RawArray, DatasetError> {
    source.read(key)?.ok_or_else(|| DatasetError::MissingKey { file: file.into(), key: key.into() })
}

impl RawArray {
    /// Checks a 2-D shape `[rows, width]` with `rows` (if given) and `width` (if given) fixed,
    /// and returns `(rows, width)`. `what` says in words where a fixed width comes from.
    pub fn matrix(
        &self,
        file: &Path,
        rows: Option<(usize, &str)>,
        width: Option<(usize, &str)>,
    ) -> Result<(usize, usize), DatasetError> {
        let shape_error = || DatasetError::Shape {
            file: file.into(),
            key: self.key.clone(),
            expected: match width {
                Some((w, from)) => format!("[N, {w}] (the width of {from})"),
                None => "a 2-D array [N, width] with width >= 1".into(),
            },
            found: self.shape.clone(),
        };
        let &[n, w] = self.shape.as_slice() else {
            return Err(shape_error());
        };
        if w == 0 || width.is_some_and(|(expected, _)| expected != w) {
            return Err(shape_error());
        }
        self.check_rows(file, n, rows)?;
        Ok((n, w))
    }

    /// Checks a 1-D shape `[N]` or a column `[N, 1]` (D4RL stores rewards both ways) and
    /// returns `N`.
    pub fn column(&self, file: &Path, rows: Option<(usize, &str)>) -> Result<usize, DatasetError> {
        let n = match self.shape.as_slice() {
            &[n] | &[n, 1] => n,
            _ => {
                return Err(DatasetError::Shape {
                    file: file.into(),
                    key: self.key.clone(),
                    expected: "[N] or [N, 1]".into(),
                    found: self.shape.clone(),
                })
            }
        };
        self.check_rows(file, n, rows)?;
        Ok(n)
    }

    fn check_rows(
        &self,
        file: &Path,
        found: usize,
        rows: Option<(usize, &str)>,
    ) -> Result<(), DatasetError> {
        match rows {
            Some((expected, reference)) if expected != found => Err(DatasetError::Length {
                file: file.into(),
                key: self.key.clone(),
                expected,
                found,
                reference: reference.into(),
            }),
            _ => Ok(()),
        }
    }

    /// The elements as `f32` (observations, actions, rewards). float64 files are narrowed: the
    /// trainer works in `f32`, and D4RL's own loader casts the same way. A finite float64 past
    /// float32's range is refused: narrowed it would be infinite, and reported (or dropped) as a
    /// non-finite value the file does not hold.
    pub fn into_f32(self, file: &Path) -> Result<Vec<f32>, DatasetError> {
        match self.elements {
            Elements::F32(v) => Ok(v),
            Elements::F64(v) => {
                let past = |x: &f64| x.is_finite() && x.abs() > f64::from(f32::MAX);
                if let Some(i) = v.iter().position(past) {
                    let value = v[i].to_string();
                    let expected = "a value within float32's range (|x| <= 3.4e38)";
                    return Err(value_error(file, &self.key, &self.shape, (i, value), expected));
                }
                Ok(v.into_iter().map(|x| x as f32).collect())
            }
            other => Err(dtype_error(file, self.key, "float32 or float64", other.describe())),
        }
    }

    /// The elements as `f64` (simulator state, which MuJoCo keeps in double precision).
    pub fn into_f64(self, file: &Path) -> Result<Vec<f64>, DatasetError> {
        match self.elements {
            Elements::F32(v) => Ok(v.into_iter().map(f64::from).collect()),
            Elements::F64(v) => Ok(v),
            other => Err(dtype_error(file, self.key, "float32 or float64", other.describe())),
        }
    }

    /// The elements as flags. Accepts bools, integers (h5py's bool enum, older files' uint8)
    /// and floats (some D4RL v0 files store 0.0 / 1.0), each 0 or 1: any other value (0.5, 2,
    /// NaN) is refused, naming its row, rather than read as true (it would end an episode).
    pub fn into_bool(self, file: &Path) -> Result<Vec<bool>, DatasetError> {
        let flags: Result<Vec<bool>, (usize, String)> = match &self.elements {
            Elements::Bool(v) => Ok(v.clone()),
            Elements::Int(v) => flags(v, |&x| (x == 0 || x == 1).then_some(x == 1)),
            Elements::UInt(v) => flags(v, |&x| (x <= 1).then_some(x == 1)),
            Elements::F32(v) => flags(v, |&x| (x == 0.0 || x == 1.0).then_some(x == 1.0)),
            Elements::F64(v) => flags(v, |&x| (x == 0.0 || x == 1.0).then_some(x == 1.0)),
        };
        flags.map_err(|bad| value_error(file, &self.key, &self.shape, bad, "a flag, 0 or 1"))
    }
}

/// [`DatasetError::Value`] for the element `(index, value)` of `key`, its row from `shape`.
fn value_error(
    file: &Path,
    key: &str,
    shape: &[usize],
    (index, value): (usize, String),
    expected: &'static str,
) -> DatasetError {
    let per_row: usize = shape.iter().skip(1).product();
    DatasetError::Value {
        file: file.into(),
        key: key.into(),
        row: index / per_row.max(1),
        index,
        value,
        expected,
    }
}

/// Each element as a flag by `flag`, or the first that is none, with its index and value.
fn flags<T: ToString>(
    v: &[T],
    flag: impl Fn(&T) -> Option<bool>,
) -> Result<Vec<bool>, (usize, String)> {
    v.iter().enumerate().map(|(i, x)| flag(x).ok_or_else(|| (i, x.to_string()))).collect()
}

pub(super) fn dtype_error(
    file: &Path,
    key: String,
    expected: &'static str,
    found: impl Into<String>,
) -> DatasetError {
    DatasetError::Dtype { file: file.into(), key, expected, found: found.into() }
}

/// Byte order of stored numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Endian {
    Little,
    Big,
}

/// The numeric classes both containers store, with their width in bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Numeric {
    Float(usize),
    Int(usize),
    UInt(usize),
    Bool,
}

/// Decodes `bytes` as a run of `numeric` values in `endian` order. `None` when the width is one
/// this reader does not decode (e.g. float16); the caller turns that into a typed error. The
/// length must be a multiple of the width (the callers check it against the shape first).
pub(super) fn decode(bytes: &[u8], numeric: Numeric, endian: Endian) -> Option<Elements> {
    // One pass with a fixed-width array per element: the compiler turns these loops into
    // straight copies (or byte swaps), which keeps a 1M-row file at memory speed.
    macro_rules! run {
        ($ty:ty, $n:literal) => {
            bytes
                .chunks_exact($n)
                .map(|c| {
                    let mut a = [0u8; $n];
                    a.copy_from_slice(c);
                    match endian {
                        Endian::Little => <$ty>::from_le_bytes(a),
                        Endian::Big => <$ty>::from_be_bytes(a),
                    }
                })
                .collect::<Vec<$ty>>()
        };
    }
    Some(match numeric {
        Numeric::Float(4) => Elements::F32(run!(f32, 4)),
        Numeric::Float(8) => Elements::F64(run!(f64, 8)),
        Numeric::Bool => Elements::Bool(bytes.iter().map(|&b| b != 0).collect()),
        Numeric::Int(1) => Elements::Int(bytes.iter().map(|&b| i64::from(b as i8)).collect()),
        Numeric::Int(2) => Elements::Int(run!(i16, 2).into_iter().map(i64::from).collect()),
        Numeric::Int(4) => Elements::Int(run!(i32, 4).into_iter().map(i64::from).collect()),
        Numeric::Int(8) => Elements::Int(run!(i64, 8)),
        Numeric::UInt(1) => Elements::UInt(bytes.iter().map(|&b| u64::from(b)).collect()),
        Numeric::UInt(2) => Elements::UInt(run!(u16, 2).into_iter().map(u64::from).collect()),
        Numeric::UInt(4) => Elements::UInt(run!(u32, 4).into_iter().map(u64::from).collect()),
        Numeric::UInt(8) => Elements::UInt(run!(u64, 8)),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_both_byte_orders() {
        let le = 1.5f32.to_le_bytes();
        let be = 1.5f32.to_be_bytes();
        let Some(Elements::F32(a)) = decode(&le, Numeric::Float(4), Endian::Little) else {
            panic!("not f32")
        };
        let Some(Elements::F32(b)) = decode(&be, Numeric::Float(4), Endian::Big) else {
            panic!("not f32")
        };
        assert_eq!((a, b), (vec![1.5], vec![1.5]));
        let Some(Elements::Int(i)) = decode(&[0xff, 0x01], Numeric::Int(1), Endian::Little) else {
            panic!("not int")
        };
        assert_eq!(i, vec![-1, 1]);
        assert!(decode(&[0, 0], Numeric::Float(2), Endian::Little).is_none());
    }

    #[test]
    fn shapes_are_checked() {
        let file = Path::new("f.npz");
        let a = RawArray {
            key: "rewards".into(),
            shape: vec![5, 1],
            elements: Elements::F32(vec![0.0; 5]),
        };
        assert_eq!(a.column(file, Some((5, "observations"))).unwrap(), 5);
        assert!(matches!(
            a.column(file, Some((4, "observations"))),
            Err(DatasetError::Length { expected: 4, found: 5, .. })
        ));
        let m = RawArray {
            key: "obs".into(),
            shape: vec![5, 3],
            elements: Elements::F32(vec![0.0; 15]),
        };
        assert_eq!(m.matrix(file, None, None).unwrap(), (5, 3));
        assert!(matches!(m.matrix(file, None, Some((4, "x"))), Err(DatasetError::Shape { .. })));
        let flat =
            RawArray { key: "obs".into(), shape: vec![5], elements: Elements::F32(vec![0.0; 5]) };
        assert!(matches!(flat.matrix(file, None, None), Err(DatasetError::Shape { .. })));
    }
}
