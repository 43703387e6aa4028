//! Writing outputs so that no reader ever sees half a file: temp file in the same folder,
//! flushed to disk, then renamed over the target.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// What can go wrong writing an output.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {source}")]
pub struct WriteError {
    /// The file being written.
    pub path: PathBuf,
    /// Why.
    pub source: std::io::Error,
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let err = |source| WriteError { path: path.to_path_buf(), source };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path.file_name().ok_or_else(|| err(std::io::Error::other("not a file path")))?;
    let tmp = dir.join(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(err)
}

/// Writes `value` as pretty JSON to `path` atomically. A value that cannot be serialised is an
/// error naming the file, never an empty or partial file.
pub fn write_json<T: serde::Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), WriteError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| WriteError {
        path: path.to_path_buf(),
        source: std::io::Error::other(format!("cannot serialise: {e}")),
    })?;
    write_atomic(path, text.as_bytes())
}

/// Creates the folder `file` goes into (and its parents), if it has one.
pub fn create_parent(file: &Path) -> Result<(), WriteError> {
    match file.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => {
            fs::create_dir_all(dir).map_err(|source| WriteError { path: dir.to_path_buf(), source })
        }
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_whole_files_and_leaves_no_temp_behind() {
        let dir = std::env::temp_dir().join(format!("emo-output-test-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.bin");
        write_atomic(&path, b"first").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 1, "only the target remains");
        let missing = dir.join("no-such-dir").join("y.bin");
        let e = write_atomic(&missing, b"z").unwrap_err();
        assert!(e.to_string().contains("no-such-dir"), "{e}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
