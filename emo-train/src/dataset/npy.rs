//! The NPY array format (numpy's `.npy`, the members of an `.npz`): a magic string, a version,
//! a header that is a Python dict literal (`descr`, `fortran_order`, `shape`), then the raw
//! elements. Numeric and bool dtypes only; Fortran-ordered 2-D arrays are transposed to
//! row-major. Format reference: numpy's `numpy/lib/format.py`.

use std::path::Path;

use super::array::{decode, dtype_error, Elements, Endian, Numeric, RawArray};
use super::DatasetError;

const MAGIC: &[u8] = b"\x93NUMPY";

/// The longest NPY header read: numpy writes well under 1 KB (its format allows 4 GB, which
/// a reader that trusted it would have to allocate).
const MAX_HEADER: usize = 1 << 16;

/// How much of an NPY member a reader needs, from the bytes it has so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Need {
    /// At least this many bytes, to read the header.
    More(usize),
    /// The whole member is this many bytes (header and data), by its header's shape.
    Total(usize),
}

/// What [`parse`] will need of a member that starts with `prefix`: so that a reader can claim
/// the array's size before it inflates or copies it. Errors are [`parse`]'s, early.
pub(super) fn needed(file: &Path, key: &str, prefix: &[u8]) -> Result<Need, DatasetError> {
    let bad = |reason: String| DatasetError::Npy { file: file.into(), key: key.into(), reason };
    if prefix.len() < 12 {
        return Ok(Need::More(12));
    }
    if &prefix[..6] != MAGIC {
        return Err(bad("no NPY magic (\\x93NUMPY) at the start".into()));
    }
    let (header_len, header_start) = match prefix[6] {
        1 => (usize::from(u16::from_le_bytes([prefix[8], prefix[9]])), 10),
        2 | 3 => {
            let n = u32::from_le_bytes([prefix[8], prefix[9], prefix[10], prefix[11]]);
            (usize::try_from(n).unwrap_or(usize::MAX), 12)
        }
        v => return Err(bad(format!("unsupported NPY version {v}"))),
    };
    if header_len > MAX_HEADER {
        return Err(bad(format!("header of {header_len} bytes (at most {MAX_HEADER} are read)")));
    }
    let data_start = header_start + header_len;
    if prefix.len() < data_start {
        return Ok(Need::More(data_start));
    }
    let header = std::str::from_utf8(&prefix[header_start..data_start])
        .map_err(|_| bad("header is not text".into()))?;
    let Header { descr, shape, .. } = Header::parse(header).map_err(bad)?;
    let width = parse_descr(&descr).map_or(1, |(numeric, _)| match numeric {
        Numeric::Float(w) | Numeric::Int(w) | Numeric::UInt(w) => w,
        Numeric::Bool => 1,
    });
    let data = shape
        .iter()
        .try_fold(width, |acc, &d| acc.checked_mul(d))
        .and_then(|n| n.checked_add(data_start))
        .ok_or_else(|| bad(format!("shape {shape:?} overflows")))?;
    Ok(Need::Total(data))
}

/// What an NPY member may hold, as an error says it (float16 is numeric but not read: no D4RL
/// or Minari file stores it, so the error says so rather than call it non-numeric).
const NPY_DTYPES: &str = "float32 or float64 (float16 is not read), integers or bool";

/// Parses one NPY file held in `bytes`, naming it `key` in errors.
pub(super) fn parse(file: &Path, key: &str, bytes: &[u8]) -> Result<RawArray, DatasetError> {
    let bad = |reason: String| DatasetError::Npy { file: file.into(), key: key.into(), reason };
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(bad("no NPY magic (\\x93NUMPY) at the start".into()));
    }
    // Version 1.0 has a 2-byte header length; 2.0 and 3.0 (utf-8 header) a 4-byte one.
    let (header_len, header_start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => {
            let n = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (usize::try_from(n).map_err(|_| bad("header too long".into()))?, 12)
        }
        2 | 3 => return Err(bad("truncated: the 4-byte header length runs past the end".into())),
        v => return Err(bad(format!("unsupported NPY version {v}"))),
    };
    let data_start = header_start + header_len;
    let header = bytes
        .get(header_start..data_start)
        .ok_or_else(|| bad(format!("header of {header_len} bytes runs past the end")))?;
    let header = std::str::from_utf8(header).map_err(|_| bad("header is not text".into()))?;
    let Header { descr, fortran_order, shape } = Header::parse(header).map_err(bad)?;

    let (numeric, endian) = parse_descr(&descr)
        .ok_or_else(|| dtype_error(file, key.into(), NPY_DTYPES, format!("numpy dtype {descr}")))?;
    let width = match numeric {
        Numeric::Float(w) | Numeric::Int(w) | Numeric::UInt(w) => w,
        Numeric::Bool => 1,
    };
    let count = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| bad(format!("shape {shape:?} overflows")))?;
    let expected =
        count.checked_mul(width).ok_or_else(|| bad(format!("shape {shape:?} overflows")))?;
    let data = &bytes[data_start.min(bytes.len())..];
    if data.len() != expected {
        return Err(bad(format!(
            "shape {shape:?} of {descr} needs {expected} data bytes, the member has {}",
            data.len()
        )));
    }
    let elements = decode(data, numeric, endian)
        .ok_or_else(|| dtype_error(file, key.into(), NPY_DTYPES, format!("numpy dtype {descr}")))?;
    let elements = match (fortran_order, shape.as_slice()) {
        (false, _) | (true, [] | [_]) => elements,
        (true, &[rows, cols]) => transpose(elements, rows, cols),
        (true, _) => {
            return Err(bad(format!(
                "Fortran-ordered array of shape {shape:?} (only 1-D and 2-D are read)"
            )))
        }
    };
    Ok(RawArray { key: key.into(), shape, elements })
}

/// The three entries of an NPY header.
#[derive(Debug, PartialEq)]
struct Header {
    descr: String,
    fortran_order: bool,
    shape: Vec<usize>,
}

impl Header {
    /// Reads `{'descr': '<f4', 'fortran_order': False, 'shape': (4000, 17), }`. Not a general
    /// Python parser: numpy writes exactly this form (structured dtypes, whose `descr` is a
    /// list, are refused).
    fn parse(text: &str) -> Result<Header, String> {
        let value_after = |name: &str| -> Result<&str, String> {
            let at = text
                .find(&format!("'{name}'"))
                .ok_or_else(|| format!("header has no '{name}': {text:?}"))?;
            let rest = &text[at + name.len() + 2..];
            let rest = rest.trim_start();
            rest.strip_prefix(':')
                .map(str::trim_start)
                .ok_or_else(|| format!("no ':' after '{name}' in {text:?}"))
        };
        let descr = value_after("descr")?;
        let descr = descr
            .strip_prefix('\'')
            .and_then(|d| d.split('\'').next())
            .ok_or_else(|| {
                format!(
                    "descr is not a simple dtype string (structured arrays are not read): {text:?}"
                )
            })?
            .to_string();
        let fortran = value_after("fortran_order")?;
        let fortran_order = if fortran.starts_with("True") {
            true
        } else if fortran.starts_with("False") {
            false
        } else {
            return Err(format!("fortran_order is neither True nor False: {text:?}"));
        };
        let shape = value_after("shape")?;
        let inner = shape
            .strip_prefix('(')
            .and_then(|s| s.split(')').next())
            .ok_or_else(|| format!("shape is not a tuple: {text:?}"))?;
        let shape = inner
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.trim_end_matches('L')
                    .parse::<usize>()
                    .map_err(|_| format!("bad dimension {s:?} in shape"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Header { descr, fortran_order, shape })
    }
}

/// `<f4`, `>f8`, `|b1`, `<i8`, `|u1`, ... -> class, width and byte order.
fn parse_descr(descr: &str) -> Option<(Numeric, Endian)> {
    let mut chars = descr.chars();
    let order = chars.next()?;
    let kind = chars.next()?;
    let width: usize = chars.as_str().parse().ok()?;
    let endian = match order {
        '<' | '|' => Endian::Little,
        '>' => Endian::Big,
        // '=' is the writer's native order; numpy writes '<' or '>' explicitly, but accept it
        // for hand-made files.
        '=' if cfg!(target_endian = "big") => Endian::Big,
        '=' => Endian::Little,
        _ => return None,
    };
    let numeric = match (kind, width) {
        ('f', _) => Numeric::Float(width),
        ('i', _) => Numeric::Int(width),
        ('u', _) => Numeric::UInt(width),
        ('b', 1) => Numeric::Bool,
        _ => return None,
    };
    Some((numeric, endian))
}

/// Column-major `rows x cols` to row-major.
fn transpose(elements: Elements, rows: usize, cols: usize) -> Elements {
    fn t<T: Copy>(v: Vec<T>, rows: usize, cols: usize) -> Vec<T> {
        // Element (r, c) sits at c * rows + r in Fortran order.
        (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (r, c)))
            .map(|(r, c)| v[c * rows + r])
            .collect()
    }
    match elements {
        Elements::F32(v) => Elements::F32(t(v, rows, cols)),
        Elements::F64(v) => Elements::F64(t(v, rows, cols)),
        Elements::Bool(v) => Elements::Bool(t(v, rows, cols)),
        Elements::Int(v) => Elements::Int(t(v, rows, cols)),
        Elements::UInt(v) => Elements::UInt(t(v, rows, cols)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(header: &str, data: &[u8]) -> Vec<u8> {
        let mut h = header.to_string();
        while !(10 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        let mut out = MAGIC.to_vec();
        out.extend([1, 0]);
        out.extend(u16::try_from(h.len()).unwrap().to_le_bytes());
        out.extend(h.as_bytes());
        out.extend(data);
        out
    }

    #[test]
    fn header_forms_numpy_writes() {
        let h = Header::parse("{'descr': '<f4', 'fortran_order': False, 'shape': (4000, 17), }")
            .unwrap();
        assert_eq!(h, Header { descr: "<f4".into(), fortran_order: false, shape: vec![4000, 17] });
        assert_eq!(
            Header::parse("{'descr': '|b1', 'fortran_order': False, 'shape': (5,), }")
                .unwrap()
                .shape,
            vec![5]
        );
        assert_eq!(
            Header::parse("{'descr': '<f8', 'fortran_order': True, 'shape': (), }").unwrap().shape,
            Vec::<usize>::new()
        );
        assert!(Header::parse(
            "{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (2,), }"
        )
        .is_err());
    }

    #[test]
    fn fortran_order_is_transposed() {
        // [[1, 2, 3], [4, 5, 6]] stored column by column.
        let data: Vec<u8> =
            [1.0f64, 4.0, 2.0, 5.0, 3.0, 6.0].iter().flat_map(|x| x.to_le_bytes()).collect();
        let a = parse(
            Path::new("x.npz"),
            "a",
            &npy("{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }", &data),
        )
        .unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        let Elements::F64(v) = a.elements else { panic!("not f64") };
        assert_eq!(v, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    }

    #[test]
    fn big_endian_and_short_data() {
        let data: Vec<u8> = [1.0f32, -2.0].iter().flat_map(|x| x.to_be_bytes()).collect();
        let a = parse(
            Path::new("x.npz"),
            "a",
            &npy("{'descr': '>f4', 'fortran_order': False, 'shape': (2,), }", &data),
        )
        .unwrap();
        let Elements::F32(v) = a.elements else { panic!("not f32") };
        assert_eq!(v, vec![1.0, -2.0]);
        let err = parse(
            Path::new("x.npz"),
            "a",
            &npy("{'descr': '>f4', 'fortran_order': False, 'shape': (3,), }", &data),
        )
        .unwrap_err();
        assert!(err.to_string().contains("needs 12 data bytes, the member has 8"), "{err}");
        let err = parse(
            Path::new("x.npz"),
            "a",
            &npy("{'descr': '<c8', 'fortran_order': False, 'shape': (1,), }", &data),
        )
        .unwrap_err();
        assert!(matches!(err, DatasetError::Dtype { .. }), "{err}");
    }
}
