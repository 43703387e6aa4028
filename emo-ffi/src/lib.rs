//! `emo-ffi`: the C ABI over `emo-core`, declared in the generated `include/emo.h`.
//!
//! No logic of its own: each call checks its arguments (NULL pointers, lengths) and hands the
//! work to `emo-core`. The conventions (after rustls-ffi and wasmtime's C API) are those of
//! `docs/ffi.md`: opaque handles, a status code from every call and a static message for each
//! code, a per-thread detail string, out-parameters written only on success, no allocation in a
//! query, no panic crossing into C, and `const` handles shared freely between threads.
//!
//! | module | what |
//! |---|---|
//! | [`status`] | `emo_status`, its messages, the mapping from `emo_core::Error` |
//! | [`detail`] | `emo_last_error`: the facts of the last failure on this thread |
//! | [`model`] | `emo_model` handles: load, free, info |
//! | [`query`] | `emo_model_predict`, `emo_model_predict_batch`, `emo_model_act` |

use core::ffi::c_char;

pub mod detail;
mod guard;
pub mod model;
pub mod query;
pub mod status;

pub use detail::emo_last_error;
pub use model::{
    emo_model, emo_model_free, emo_model_get_info, emo_model_info, emo_model_load,
    emo_model_load_file, EMO_MAX_FILE_LEN,
};
pub use query::{emo_model_act, emo_model_predict, emo_model_predict_batch, emo_step};
pub use status::{emo_status, emo_status_message};

/// The ABI version: raised whenever a signature or a struct layout of the C ABI changes, so a
/// host can refuse a library it was not built against (compare with `emo_abi_version()`).
pub const EMO_ABI_VERSION: u32 = 1;

/// The library's version, `"MAJOR.MINOR.PATCH"`, NUL-terminated, static.
#[no_mangle]
pub extern "C" fn emo_version() -> *const c_char {
    VERSION_Z.as_ptr().cast()
}

/// `EMO_ABI_VERSION` of the library actually linked: a host compares it with the
/// `EMO_ABI_VERSION` of the header it was compiled with.
#[no_mangle]
pub extern "C" fn emo_abi_version() -> u32 {
    EMO_ABI_VERSION
}

#[cfg(test)]
#[path = "../tests/common/mod.rs"]
mod common;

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
