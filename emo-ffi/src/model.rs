//! The model handle: load from memory or from a path, free, and the shape queries.
//!
//! A handle owns a copy of the file's bytes and the `emo_core::Model` validated over them, so a
//! query costs no parsing and the caller may drop its buffer right after loading. Loading is the
//! only call of the C ABI that allocates.

use core::ffi::c_char;
use core::mem::ManuallyDrop;
use core::ptr::NonNull;

use emo_core::Model;

use crate::guard::{guard, usable};
use crate::status::{emo_status, Failure};

/// A loaded, validated model: opaque, made by `emo_model_load` or `emo_model_load_file`, freed
/// by `emo_model_free`. Every query takes it as `const emo_model *`, and a `const` handle may be
/// shared by any number of threads at once (queries keep their working memory on the stack).
#[allow(non_camel_case_types)]
pub struct emo_model {
    /// Borrows `*bytes`. `'static` stands for "as long as this handle": `model()` hands it out
    /// only at the lifetime of `&self`, and `Drop` drops it before freeing the bytes.
    model: ManuallyDrop<Model<'static>>,
    /// The handle's own copy of the file, from `Box::into_raw`. Held as a raw pointer, not a
    /// `Box`, so that moving the handle never asserts unique ownership of memory `model` borrows.
    bytes: NonNull<[u8]>,
}

// SAFETY: the handle is the sole owner of `bytes` (never written after load) and `Model` is
// `Send + Sync` (it is plain borrowed data); the raw pointer only hides that from the compiler.
unsafe impl Send for emo_model {}
// SAFETY: as above; every query takes `&self` and works in its own stack buffers.
unsafe impl Sync for emo_model {}

impl emo_model {
    /// Copies `bytes` and validates the copy.
    pub(crate) fn new(bytes: Box<[u8]>) -> Result<Box<emo_model>, Failure> {
        let bytes = NonNull::from(Box::leak(bytes));
        // SAFETY: `bytes` came from a leaked Box: valid, initialised, never mutated, and freed
        // only in `Drop` (or just below), after every borrow of it made here is gone.
        let view: &'static [u8] = unsafe { bytes.as_ref() };
        match Model::load(view) {
            Ok(model) => Ok(Box::new(emo_model { model: ManuallyDrop::new(model), bytes })),
            Err(e) => {
                // SAFETY: `Model::load` failed, so nothing borrows `view` any more; this is the
                // Box leaked above, freed once.
                drop(unsafe { Box::from_raw(bytes.as_ptr()) });
                Err(e.into())
            }
        }
    }

    /// The validated model, borrowed for as long as the handle is.
    pub(crate) fn model(&self) -> &Model<'_> {
        &self.model
    }
}

impl Drop for emo_model {
    fn drop(&mut self) {
        // SAFETY: `model` is dropped exactly once, here, and never used after; then the bytes it
        // borrowed are freed, once, from the pointer `Box::leak` gave.
        unsafe {
            ManuallyDrop::drop(&mut self.model);
            drop(Box::from_raw(self.bytes.as_ptr()));
        }
    }
}

impl core::fmt::Debug for emo_model {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("emo_model").field("model", &*self.model).finish_non_exhaustive()
    }
}

/// The shapes of a model, from `emo_model_get_info`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[allow(non_camel_case_types)]
pub struct emo_model_info {
    /// State dimension `d`: the length of `obs` and `next_obs`.
    pub obs_dim: usize,
    /// Action dimension: the length of `act` and of the policy's action.
    pub act_dim: usize,
    /// Outputs of the dynamics network, `d + 1`: the length of `variance`.
    pub out_dim: usize,
    /// Whether the file holds a policy (`emo_model_act` answers `EMO_STATUS_NO_POLICY` if not).
    pub has_policy: bool,
}

/// Writes `model` to `*out` when loading succeeded.
fn publish(model: Box<emo_model>, out: *mut *mut emo_model) {
    // SAFETY: `out` was checked non-NULL by the caller; the C caller promises it is writable.
    unsafe { out.write(Box::into_raw(model)) };
}

/// Loads a `.emo` file from memory: copies the `len` bytes at `bytes` (the caller may free them
/// afterwards), validates them and writes a new handle to `*out`. Free it with `emo_model_free`.
///
/// On failure `*out` is left unchanged. `EMO_STATUS_TRUNCATED` for an empty buffer;
/// `EMO_STATUS_NULL_ARGUMENT` if `bytes` or `out` is NULL, even with `len == 0`.
///
/// # Safety
///
/// `bytes` must point to `len` readable bytes; `out` must be writable.
#[no_mangle]
pub unsafe extern "C" fn emo_model_load(
    bytes: *const u8,
    len: usize,
    out: *mut *mut emo_model,
) -> emo_status {
    guard(|| {
        usable(bytes, "bytes")?;
        usable(out, "out")?;
        // Before the copy: a wrong length (a whole mapped disk image) must cost no memory, and
        // an allocation that fails aborts the process, which no guard can catch.
        emo_core::format::check_file_len(len)?;
        // SAFETY: non-NULL, and the caller promises `len` readable bytes.
        let src = unsafe { core::slice::from_raw_parts(bytes, len) };
        publish(emo_model::new(src.into())?, out);
        Ok(())
    })
}

/// The length in bytes of the largest valid `.emo` file: both networks at every size limit of
/// this library, every optional part present, the provenance strings at their limit
/// (`emo_core::limits::MAX_FILE_LEN`). `emo_model_load_file` refuses a longer file with
/// `EMO_STATUS_TOO_LARGE` without reading it, and `emo_model_load` a longer buffer.
pub const EMO_MAX_FILE_LEN: usize = 16098819;

// cbindgen writes only literals into the header: the literal must be emo-core's value.
const _: () = assert!(EMO_MAX_FILE_LEN == emo_core::limits::MAX_FILE_LEN);

/// Loads a `.emo` file from the NUL-terminated `path` and writes a new handle to `*out`.
///
/// On failure `*out` is left unchanged: `EMO_STATUS_IO` when the file cannot be read (the
/// detail, `emo_last_error`, says why), `EMO_STATUS_TOO_LARGE` when it is longer than
/// `EMO_MAX_FILE_LEN` (checked before reading, and the read stops there if the file grows or is
/// a device that never ends), the codes of `emo_model_load` when it is not a model.
///
/// # Safety
///
/// `path` must be a NUL-terminated string; `out` must be writable.
#[no_mangle]
pub unsafe extern "C" fn emo_model_load_file(
    path: *const c_char,
    out: *mut *mut emo_model,
) -> emo_status {
    guard(|| {
        usable(path, "path")?;
        usable(out, "out")?;
        // SAFETY: non-NULL, and the caller promises a NUL-terminated string.
        let path = unsafe { core::ffi::CStr::from_ptr(path) };
        let bytes = read_bounded(os_path(path)?)?;
        publish(emo_model::new(bytes.into_boxed_slice())?, out);
        Ok(())
    })
}

/// The file at `path`, if it is no longer than `EMO_MAX_FILE_LEN`: a longer one is refused from
/// its size, before anything is read, so a wrong path (a disk image, a log) costs no memory.
fn read_bounded(path: &std::path::Path) -> Result<Vec<u8>, Failure> {
    use std::io::Read;
    let io = |error| Failure::Io { path: path.into(), error };
    let file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let max = EMO_MAX_FILE_LEN as u64;
    if len > max {
        return Err(Failure::TooLong { path: path.into(), len: Some(len) });
    }
    // The size may change after the check, and a device such as /dev/zero reports 0 and never
    // ends: the read itself stops one byte past the limit. `len <= max` fits in a usize.
    let mut bytes = Vec::with_capacity(len as usize);
    file.take(max + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() > EMO_MAX_FILE_LEN {
        return Err(Failure::TooLong { path: path.into(), len: None });
    }
    Ok(bytes)
}

#[cfg(unix)]
fn os_path(path: &core::ffi::CStr) -> Result<&std::path::Path, Failure> {
    use std::os::unix::ffi::OsStrExt;
    Ok(std::path::Path::new(std::ffi::OsStr::from_bytes(path.to_bytes())))
}

#[cfg(not(unix))]
fn os_path(path: &core::ffi::CStr) -> Result<&std::path::Path, Failure> {
    path.to_str().map(std::path::Path::new).map_err(|_| Failure::Path)
}

/// Frees a handle from `emo_model_load*`. NULL is allowed and does nothing.
///
/// # Safety
///
/// `model` must be NULL or a handle not yet freed, and no other thread may be using it.
#[no_mangle]
pub unsafe extern "C" fn emo_model_free(model: *mut emo_model) {
    if !model.is_null() {
        // Dropping frees two allocations and runs no user code: it cannot panic, so it needs no
        // guard. SAFETY: the caller hands back a pointer from `Box::into_raw`, once.
        drop(unsafe { Box::from_raw(model) });
    }
}

/// Writes the model's shapes to `*out`.
///
/// # Safety
///
/// `model` must be a live handle (or NULL); `out` must be writable (or NULL).
#[no_mangle]
pub unsafe extern "C" fn emo_model_get_info(
    model: *const emo_model,
    out: *mut emo_model_info,
) -> emo_status {
    guard(|| {
        // SAFETY: the caller promises a live handle or NULL.
        let model = unsafe { handle(model) }?;
        usable(out, "out")?;
        let info = emo_model_info {
            obs_dim: model.obs_dim(),
            act_dim: model.act_dim(),
            out_dim: model.out_dim(),
            has_policy: model.has_policy(),
        };
        // SAFETY: non-NULL, and the caller promises it is writable.
        unsafe { out.write(info) };
        Ok(())
    })
}

/// The model behind a handle pointer, or `Failure::Null`.
///
/// # Safety
///
/// `model` must be NULL or a live handle, not freed while the returned borrow lives.
pub(crate) unsafe fn handle<'a>(model: *const emo_model) -> Result<&'a Model<'a>, Failure> {
    usable(model, "model")?;
    // SAFETY: non-NULL, and the caller promises a live handle.
    Ok(unsafe { &*model }.model())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::halfcheetah_bytes;
    use core::ptr::null_mut;

    #[test]
    fn loads_reports_shapes_and_frees() {
        let bytes = halfcheetah_bytes(3);
        let mut h = null_mut();
        // SAFETY: valid buffer and out-pointer.
        assert_eq!(unsafe { emo_model_load(bytes.as_ptr(), bytes.len(), &mut h) }, emo_status::Ok);
        drop(bytes); // the handle holds its own copy
        let mut info = emo_model_info::default();
        // SAFETY: live handle, writable out.
        assert_eq!(unsafe { emo_model_get_info(h, &mut info) }, emo_status::Ok);
        assert_eq!(info, emo_model_info { obs_dim: 17, act_dim: 6, out_dim: 18, has_policy: true });
        // SAFETY: freed once; NULL is allowed.
        unsafe {
            emo_model_free(h);
            emo_model_free(null_mut());
        }
    }

    #[test]
    fn a_bad_file_leaves_out_unchanged() {
        let mut bytes = halfcheetah_bytes(3);
        let mid = bytes.len() / 2;
        bytes[mid] ^= 1;
        let sentinel = NonNull::<emo_model>::dangling().as_ptr();
        let mut h = sentinel;
        // SAFETY: valid buffer and out-pointer.
        assert_eq!(
            unsafe { emo_model_load(bytes.as_ptr(), bytes.len(), &mut h) },
            emo_status::Checksum
        );
        assert_eq!(h, sentinel);
    }
}
