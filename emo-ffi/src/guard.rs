//! The boundary every `extern "C"` body runs inside: a panic is caught and becomes
//! `EMO_STATUS_INTERNAL` (unwinding into C is undefined behaviour), and a failure is recorded as
//! the thread's detail before its code is returned.

use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::detail;
use crate::status::{emo_status, Failure};

/// Runs `body`, turning its result into a status code.
///
/// `AssertUnwindSafe` is sound here: after a caught panic the caller gets an error code, and the
/// only state a body can leave half-written is caller memory the contract says is unspecified on
/// failure (out-parameters are written last, from finished values).
pub(crate) fn guard(body: impl FnOnce() -> Result<(), Failure>) -> emo_status {
    let failure = match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => return emo_status::Ok,
        Ok(Err(failure)) => failure,
        Err(_) => Failure::Panic,
    };
    detail::record(&failure);
    failure.status()
}

/// `Err(Failure::Null(name))` when `ptr` is NULL, `Err(Failure::Misaligned)` when it is not
/// aligned for `T`: a slice or a write through either is undefined behaviour (and a debug
/// build's precondition check aborts the process there, past any `catch_unwind`).
pub(crate) fn usable<T>(ptr: *const T, name: &'static str) -> Result<(), Failure> {
    if ptr.is_null() {
        Err(Failure::Null(name))
    } else if !ptr.is_aligned() {
        Err(Failure::Misaligned { name, align: align_of::<T>() })
    } else {
        Ok(())
    }
}
