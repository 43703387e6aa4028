//! NPZ archives (`np.savez`, and `np.savez_compressed`): a ZIP file with one `<key>.npy` member
//! per array. The ZIP container is the `zip` crate's (numpy writes ZIP64 headers, which a
//! hand-rolled reader would have to get right); the members are parsed by `npy`.

use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

use zip::result::ZipError;
use zip::ZipArchive;

use super::array::{KeySource, RawArray};
use super::{npy, DatasetError};

/// An open NPZ archive, read from bytes already in memory.
pub(super) struct NpzSource<'a> {
    file: PathBuf,
    archive: ZipArchive<Cursor<&'a [u8]>>,
}

impl<'a> NpzSource<'a> {
    pub fn open(file: &Path, bytes: &'a [u8]) -> Result<Self, DatasetError> {
        let archive = ZipArchive::new(Cursor::new(bytes)).map_err(|e| zip_error(file, None, e))?;
        Ok(NpzSource { file: file.into(), archive })
    }
}

impl KeySource for NpzSource<'_> {
    fn read(&mut self, key: &str) -> Result<Option<RawArray>, DatasetError> {
        let member = format!("{key}.npy");
        let mut entry = match self.archive.by_name(&member) {
            Ok(entry) => entry,
            Err(ZipError::FileNotFound) => return Ok(None),
            Err(e) => return Err(zip_error(&self.file, Some(key), e)),
        };
        // The declared size is only a hint (a corrupt archive may lie); the read below stops at
        // the member's real end, and the CRC is checked by the zip crate when it gets there.
        let hint = usize::try_from(entry.size()).unwrap_or(0).min(1 << 30);
        let mut bytes = Vec::with_capacity(hint);
        entry
            .read_to_end(&mut bytes)
            .map_err(|e| zip_error(&self.file, Some(key), ZipError::Io(e)))?;
        npy::parse(&self.file, key, &bytes).map(Some)
    }
}

fn zip_error(file: &Path, key: Option<&str>, source: ZipError) -> DatasetError {
    DatasetError::Zip { file: file.into(), key: key.map(Into::into), source: Box::new(source) }
}
