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

/// Writes `bytes` to `path` atomically: a temp file of an unpredictable name created anew in
/// the same folder (never following a link someone left there), flushed to disk, renamed over
/// the target, then the folder itself flushed so that the rename survives a crash.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let err = |source| WriteError { path: path.to_path_buf(), source };
    let dir = folder_of(path);
    let name = path.file_name().ok_or_else(|| err(std::io::Error::other("not a file path")))?;
    let (tmp, mut f) = create_temp(dir, &name.to_string_lossy(), "").map_err(err)?;
    let result = (|| {
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        fs::rename(&tmp, path)?;
        sync_dir(dir)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(err)
}

/// The folder `path` is in (`.` for a bare name).
pub fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// A new file `.NAME.tmp-<pid>-<n>SUFFIX` in `dir`, opened with `create_new` (so an existing
/// file or link of that name is never opened); `n` comes from the clock and a counter. The
/// suffix keeps an extension a writer chooses its format by (`.png`).
pub fn create_temp(dir: &Path, name: &str, suffix: &str) -> std::io::Result<(PathBuf, fs::File)> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::from(d.subsec_nanos()) ^ d.as_secs().rotate_left(32));
    for attempt in 0..16u64 {
        let n = nanos
            ^ COUNTER.fetch_add(1, Ordering::Relaxed).wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ attempt;
        let tmp = dir.join(format!(".{name}.tmp-{}-{n:016x}{suffix}", std::process::id()));
        match fs::OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    Err(std::io::Error::other("no free temp file name after 16 tries"))
}

/// Flushes a folder's entries (a rename in it) to disk. Where folders cannot be opened for
/// that (not Unix), it does nothing.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        fs::File::open(dir)?.sync_all()
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        Ok(())
    }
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
        // A link planted where a predictable temp name would be (`.x.bin.tmp-<pid>`, what an
        // earlier version used) is never followed: the temp file is created new, elsewhere.
        #[cfg(unix)]
        {
            let victim = dir.join("victim");
            fs::write(&victim, b"keep").unwrap();
            let planted = dir.join(format!(".x.bin.tmp-{}", std::process::id()));
            std::os::unix::fs::symlink(&victim, &planted).unwrap();
            write_atomic(&path, b"third").unwrap();
            assert_eq!(fs::read(&victim).unwrap(), b"keep");
            assert_eq!(fs::read(&path).unwrap(), b"third");
            fs::remove_file(&planted).unwrap();
            fs::remove_file(&victim).unwrap();
        }
        let missing = dir.join("no-such-dir").join("y.bin");
        let e = write_atomic(&missing, b"z").unwrap_err();
        assert!(e.to_string().contains("no-such-dir"), "{e}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
