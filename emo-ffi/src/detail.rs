//! The detail of the last failure on this thread (`emo_last_error`): the status code says what
//! kind of failure, this says which argument or byte, expected against found.
//!
//! A fixed buffer per thread, so recording a failure allocates nothing and threads sharing a
//! model never see each other's failures. A success leaves it as it was (as `errno` does): a
//! query that succeeds touches no thread-local at all.

use core::cell::RefCell;
use core::ffi::c_char;
use core::fmt::{self, Write};

/// Bytes of detail kept, NUL included; longer messages are cut at a character boundary.
const DETAIL_LEN: usize = 256;

struct Detail {
    buf: [u8; DETAIL_LEN],
    len: usize,
    /// A character did not fit: nothing more is written, so the detail is a prefix of the
    /// message (a later, shorter piece of the same message must not follow the cut).
    full: bool,
}

impl Write for Detail {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        for c in s.chars() {
            let mut utf8 = [0u8; 4];
            let bytes = c.encode_utf8(&mut utf8).as_bytes();
            // Keep one byte for the NUL, and never split a character.
            if self.full || self.len + bytes.len() >= DETAIL_LEN {
                self.full = true;
                break;
            }
            self.buf[self.len..self.len + bytes.len()].copy_from_slice(bytes);
            self.len += bytes.len();
        }
        Ok(())
    }
}

thread_local! {
    static DETAIL: RefCell<Detail> = const { RefCell::new(Detail { buf: [0; DETAIL_LEN], len: 0, full: false }) };
}

/// Records `what` as this thread's last failure.
pub(crate) fn record(what: &dyn fmt::Display) {
    // try_with / try_borrow_mut: during thread teardown, or re-entered from a Display impl,
    // the detail is dropped rather than panicking.
    let _ = DETAIL.try_with(|d| {
        if let Ok(mut d) = d.try_borrow_mut() {
            (d.len, d.full) = (0, false);
            let _ = write!(d, "{what}");
            let end = d.len;
            d.buf[end] = 0;
        }
    });
}

/// The detail of the last failed call on the calling thread, NUL-terminated (`""` when none
/// failed yet): e.g. `"obs has length 16, the model needs 17"`. The pointer stays valid until the
/// next failing call on the same thread; successful calls leave it unchanged.
#[no_mangle]
pub extern "C" fn emo_last_error() -> *const c_char {
    // Only the buffer's address is taken here (no borrow outlives this call); the buffer lives
    // as long as the thread. During thread teardown there is none: an empty static string.
    DETAIL.try_with(|d| d.as_ptr().cast_const()).map_or(c"".as_ptr(), |d: *const Detail| {
        // SAFETY: `d` points to this thread's live `Detail`; taking a field's address reads
        // nothing.
        unsafe { core::ptr::addr_of!((*d).buf) }.cast()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn last() -> String {
        // SAFETY: emo_last_error returns a NUL-terminated string valid until the next failure.
        unsafe { core::ffi::CStr::from_ptr(emo_last_error()) }.to_string_lossy().into_owned()
    }

    #[test]
    fn records_and_truncates_on_a_char_boundary() {
        assert_eq!(last(), "", "nothing failed on this thread yet");
        record(&"obs is bad");
        assert_eq!(last(), "obs is bad");
        let long = "é".repeat(300);
        record(&long);
        let got = last();
        assert!(got.len() < DETAIL_LEN && got.chars().all(|c| c == 'é') && !got.is_empty());
        // A message in pieces, cut inside the first: what is kept is a prefix of the whole
        // message, not the first piece's start followed by a later, shorter piece.
        let (head, tail) = ("a".repeat(254) + "é", ": tail");
        record(&format_args!("{head}{tail}"));
        let whole = format!("{head}{tail}");
        let got = last();
        assert!(whole.starts_with(&got), "{got:?} is not a prefix of the message");
        assert_eq!(got.len(), 254, "cut before the character that does not fit");
        // After a cut, the next record starts empty again.
        record(&"short");
        assert_eq!(last(), "short");
    }

    #[test]
    fn threads_do_not_share_it() {
        record(&"main");
        // The other thread only reports; the assertions run here, where a failure fails the
        // test (a panic inside a spawned thread would only be an `Err` from `join`).
        let other = std::thread::spawn(|| {
            let fresh = last();
            record(&"other");
            (fresh, last())
        });
        let (fresh, after) = match other.join() {
            Ok(seen) => seen,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        assert_eq!(fresh, "", "a new thread starts with no detail");
        assert_eq!(after, "other");
        assert_eq!(last(), "main", "another thread's failure is not this one's");
    }
}
