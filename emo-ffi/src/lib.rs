//! `emo-ffi`: the C ABI over `emo-core`.
//!
//! So far this crate holds only the version calls; the model handles, queries, status codes and
//! the generated `include/emo.h` are the work of the C ABI issue. It builds as a static and a
//! shared library already, so that the C side's build can be laid down against it.

use core::ffi::c_char;

/// The ABI version: raised whenever a signature or a struct layout of the C ABI changes, so a
/// host can refuse a library it was not built against.
pub const EMO_ABI_VERSION: u32 = 1;

/// The library's version, `"MAJOR.MINOR.PATCH"`, NUL-terminated, static.
#[no_mangle]
pub extern "C" fn emo_version() -> *const c_char {
    VERSION_Z.as_ptr().cast()
}

/// [`EMO_ABI_VERSION`] of the library actually linked.
#[no_mangle]
pub extern "C" fn emo_abi_version() -> u32 {
    EMO_ABI_VERSION
}

const VERSION_Z: &str = concat!(env!("CARGO_PKG_VERSION"), "\0");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn version_is_the_crates_and_nul_terminated() {
        // SAFETY: emo_version returns a pointer to a static NUL-terminated string.
        let v = unsafe { core::ffi::CStr::from_ptr(emo_version()) };
        assert_eq!(v.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
        assert_eq!(v.to_str().unwrap(), emo_core::VERSION, "emo-ffi and emo-core ship together");
        assert_eq!(emo_abi_version(), EMO_ABI_VERSION);
    }
}
