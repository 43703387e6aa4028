//! NPZ archives (`np.savez`, and `np.savez_compressed`): a ZIP file with one `<key>.npy` member
//! per array. The ZIP container is the `zip` crate's (numpy writes ZIP64 headers, which a
//! hand-rolled reader would have to get right); the members are parsed by `npy`.

use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

use zip::result::ZipError;
use zip::ZipArchive;

use super::array::{KeySource, RawArray};
use super::budget::{buffer, Budget};
use super::npy::Need;
use super::{npy, DatasetError};

/// An open NPZ archive, read from bytes already in memory.
pub(super) struct NpzSource<'a> {
    file: PathBuf,
    archive: ZipArchive<Cursor<&'a [u8]>>,
    budget: Budget,
}

impl<'a> NpzSource<'a> {
    pub fn open(file: &Path, bytes: &'a [u8], budget: Budget) -> Result<Self, DatasetError> {
        let archive = ZipArchive::new(Cursor::new(bytes)).map_err(|e| zip_error(file, None, e))?;
        Ok(NpzSource { file: file.into(), archive, budget })
    }
}

/// Reads from `r` until `bytes` holds `n` bytes or `r` ends.
fn read_to(r: &mut impl Read, bytes: &mut Vec<u8>, n: usize) -> std::io::Result<()> {
    let want = n.saturating_sub(bytes.len()) as u64;
    r.take(want).read_to_end(bytes).map(|_| ())
}

impl KeySource for NpzSource<'_> {
    fn read(&mut self, key: &str) -> Result<Option<RawArray>, DatasetError> {
        let member = format!("{key}.npy");
        let mut entry = match self.archive.by_name(&member) {
            Ok(entry) => entry,
            Err(ZipError::FileNotFound) => return Ok(None),
            Err(e) => return Err(zip_error(&self.file, Some(key), e)),
        };
        // The member is inflated only as far as its NPY header says it reaches (the sizes in
        // the ZIP directory are not trusted), after that size is claimed from the budget: a
        // small archive can inflate to gigabytes. One byte more is read, so that a member
        // longer than its header says is refused by the parser, not cut silently.
        let io = |e| zip_error(&self.file, Some(key), ZipError::Io(e));
        let mut bytes = Vec::new();
        loop {
            match npy::needed(&self.file, key, &bytes)? {
                Need::More(n) => {
                    let before = bytes.len();
                    read_to(&mut entry, &mut bytes, n).map_err(io)?;
                    if bytes.len() == before {
                        break; // the member ends inside its header: parse says so
                    }
                }
                Need::Total(n) => {
                    self.budget.claim(&self.file, key, n as u64)?;
                    let mut whole = buffer(&self.file, key, n.saturating_add(1))?;
                    whole.extend_from_slice(&bytes);
                    read_to(&mut entry, &mut whole, n.saturating_add(1)).map_err(io)?;
                    bytes = whole;
                    break;
                }
            }
        }
        npy::parse(&self.file, key, &bytes).map(Some)
    }
}

fn zip_error(file: &Path, key: Option<&str>, source: ZipError) -> DatasetError {
    DatasetError::Zip { file: file.into(), key: key.map(Into::into), source: Box::new(source) }
}
