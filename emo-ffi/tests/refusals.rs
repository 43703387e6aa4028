//! What the C ABI refuses beyond wrong arguments: files and buffers longer than any valid one
//! (refused without being read or copied into memory) and answers that overflow f32 (`EMO_STATUS_NON_FINITE_OUTPUT`
//! from `emo_model_predict`, `emo_model_predict_batch` and `emo_model_act`, with nothing written).

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::ffi::CString;
use std::sync::atomic::{AtomicUsize, Ordering};

use emo_ffi::{
    emo_last_error, emo_model, emo_model_act, emo_model_free, emo_model_load, emo_model_load_file,
    emo_model_predict, emo_model_predict_batch, emo_status, emo_step,
};

/// Records the largest allocation, to show that a refused file was never read into memory.
struct Largest;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only records sizes.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::SeqCst);
        // SAFETY: forwarded.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::SeqCst);
        // SAFETY: forwarded.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Largest = Largest;

fn last_error() -> String {
    // SAFETY: a NUL-terminated string valid until the next failure on this thread.
    unsafe { std::ffi::CStr::from_ptr(emo_last_error()) }.to_string_lossy().into_owned()
}

fn load_file(path: &std::path::Path) -> (emo_status, *mut emo_model) {
    let c = CString::new(path.as_os_str().as_encoded_bytes()).expect("no NUL in the path");
    let sentinel = std::ptr::NonNull::<emo_model>::dangling().as_ptr();
    let mut h = sentinel;
    // SAFETY: a NUL-terminated path and a writable out-pointer.
    let s = unsafe { emo_model_load_file(c.as_ptr(), &mut h) };
    assert!(s != emo_status::Ok || h != sentinel);
    (s, if h == sentinel { std::ptr::null_mut() } else { h })
}

fn load(bytes: &[u8]) -> *mut emo_model {
    let mut h = std::ptr::null_mut();
    // SAFETY: a valid buffer and out-pointer.
    assert_eq!(unsafe { emo_model_load(bytes.as_ptr(), bytes.len(), &mut h) }, emo_status::Ok);
    h
}

#[test]
fn a_file_longer_than_the_largest_valid_one_is_refused_unread() {
    let max = emo_ffi::EMO_MAX_FILE_LEN;
    let path = std::env::temp_dir().join(format!("emo-ffi-too-long-{}.emo", std::process::id()));
    // Sparse: no disk space, and reading it would still allocate its whole length.
    let file = std::fs::File::create(&path).expect("create a temporary file");
    file.set_len(max as u64 + 1).expect("extend it");
    drop(file);
    LARGEST.store(0, Ordering::SeqCst);
    let (s, h) = load_file(&path);
    let largest = LARGEST.load(Ordering::SeqCst);
    let detail = last_error();
    let _ = std::fs::remove_file(&path);
    assert_eq!(s, emo_status::TooLarge, "{detail}");
    assert!(h.is_null(), "a handle was written");
    assert!(
        detail.contains(&(max + 1).to_string()) && detail.contains(&max.to_string()),
        "{detail}"
    );
    assert!(largest < 1 << 20, "{largest} bytes allocated: the file was read");
}

#[test]
fn a_buffer_longer_than_the_largest_valid_file_is_refused_uncopied() {
    let max = emo_ffi::EMO_MAX_FILE_LEN;
    // From the system allocator directly, so that the buffer itself is not recorded.
    let layout = Layout::from_size_align(max + 1, 1).expect("a valid layout");
    // SAFETY: a non-zero size.
    let buf = unsafe { System.alloc_zeroed(layout) };
    assert!(!buf.is_null(), "cannot allocate the test's buffer");
    LARGEST.store(0, Ordering::SeqCst);
    let sentinel = std::ptr::NonNull::<emo_model>::dangling().as_ptr();
    let mut h = sentinel;
    // SAFETY: `max + 1` readable bytes and a writable out-pointer.
    let s = unsafe { emo_model_load(buf, max + 1, &mut h) };
    let largest = LARGEST.load(Ordering::SeqCst);
    // SAFETY: allocated above with this layout.
    unsafe { System.dealloc(buf, layout) };
    let detail = last_error();
    assert_eq!(s, emo_status::TooLarge, "{detail}");
    assert_eq!(h, sentinel, "a handle was written");
    let want = format!("length in bytes is {}, larger than the supported {max}", max + 1);
    assert!(detail.contains(&want), "{detail}");
    assert!(largest < 1 << 20, "{largest} bytes allocated: the buffer was copied");
}

#[cfg(unix)]
#[test]
fn an_endless_device_is_refused_after_the_largest_valid_length() {
    // /dev/zero reports a length of 0 and never ends: the read itself must stop.
    let (s, h) = load_file(std::path::Path::new("/dev/zero"));
    assert_eq!(s, emo_status::TooLarge, "{}", last_error());
    assert!(h.is_null());
    assert!(last_error().contains("/dev/zero"), "{}", last_error());
}

#[test]
fn an_overflowing_action_is_non_finite_output_and_writes_nothing() {
    let h = load(&common::act_overflow_bytes(3));
    let mut action = [7.0f32; 6];
    let obs = common::ACT_OVERFLOW_OBS;
    // SAFETY: a live handle and buffers of the lengths passed.
    let s = unsafe { emo_model_act(h, obs.as_ptr(), 17, action.as_mut_ptr(), 6) };
    assert_eq!(s, emo_status::NonFiniteOutput, "{}", last_error());
    assert_eq!(action, [7.0; 6]);
    // SAFETY: as above.
    let s = unsafe { emo_model_act(h, [0.0f32; 17].as_ptr(), 17, action.as_mut_ptr(), 6) };
    assert_eq!(s, emo_status::Ok, "an ordinary observation answers");
    // SAFETY: loaded above, freed once.
    unsafe { emo_model_free(h) };
}

#[test]
fn an_overflowing_reward_is_non_finite_output_and_a_batch_stops_at_its_row() {
    let h = load(&common::halfcheetah_bytes(3));
    let obs = [0.1f32; 34];
    let mut act = [0.1f32; 12];
    act[6..].copy_from_slice(&common::REWARD_OVERFLOW_ACT);
    let (mut next, mut var) = ([7.0f32; 34], [7.0f32; 36]);
    let mut steps = [emo_step { reward: 7.0, ..emo_step::default() }; 2];
    // SAFETY: a live handle and buffers of the lengths passed.
    let s = unsafe {
        emo_model_predict(
            h,
            obs.as_ptr(),
            17,
            act[6..].as_ptr(),
            6,
            next.as_mut_ptr(),
            17,
            var.as_mut_ptr(),
            18,
            steps.as_mut_ptr(),
        )
    };
    assert_eq!(s, emo_status::NonFiniteOutput, "{}", last_error());
    assert!(next == [7.0; 34] && var == [7.0; 36] && steps[0].reward == 7.0, "written");
    // Row 0 is ordinary and written; row 1 overflows and is not.
    // SAFETY: as above.
    let s = unsafe {
        emo_model_predict_batch(
            h,
            2,
            obs.as_ptr(),
            34,
            act.as_ptr(),
            12,
            next.as_mut_ptr(),
            34,
            var.as_mut_ptr(),
            36,
            steps.as_mut_ptr(),
        )
    };
    assert_eq!(s, emo_status::NonFiniteOutput);
    assert!(last_error().starts_with("row 1:"), "{}", last_error());
    assert!(next[..17].iter().all(|v| *v != 7.0));
    assert!(steps[0].reward.is_finite() && steps[0].reward != 7.0, "row 0's step was written");
    assert!(next[17..] == [7.0; 17] && var[18..] == [7.0; 18] && steps[1].reward == 7.0);
    // SAFETY: loaded above, freed once.
    unsafe { emo_model_free(h) };
}

/// `emo_model_predict_batch` on raw pointers into one buffer, `(obs, act, next_obs, variance,
/// steps)` at the given float offsets of `buf` (steps as `emo_step`s over the floats).
fn batch_at(h: *const emo_model, n: usize, buf: &mut [f32], at: [usize; 5]) -> emo_status {
    let p = buf.as_mut_ptr();
    let [o, a, x, v, s] = at;
    assert!(s + n * 4 <= buf.len() && v + n * 18 <= buf.len() && x + n * 17 <= buf.len());
    assert!(o + n * 17 <= buf.len() && a + n * 6 <= buf.len());
    // SAFETY: every span lies inside `buf` (asserted above); emo_step is four 4-byte fields
    // (3 f32 and a bool padded), aligned to 4 as f32 is.
    unsafe {
        emo_model_predict_batch(
            h,
            n,
            p.add(o),
            n * 17,
            p.add(a),
            n * 6,
            p.add(x),
            n * 17,
            p.add(v),
            n * 18,
            p.add(s).cast::<emo_step>(),
        )
    }
}

#[test]
fn overlapping_arrays_are_refused_by_name_and_stepping_in_place_is_allowed() {
    assert_eq!(std::mem::size_of::<emo_step>(), 16);
    let h = load(&common::halfcheetah_bytes(3));
    // Two rows: obs at 0..34, act at 40..52, next_obs at 60..94, variance at 100..136, steps at
    // 140..148 (as floats): disjoint, the reference answers.
    let fresh = || -> Vec<f32> { (0..200).map(|i| (i % 13) as f32 * 0.05 - 0.3).collect() };
    let mut reference = fresh();
    assert_eq!(batch_at(h, 2, &mut reference, [0, 40, 60, 100, 140]), emo_status::Ok);
    for (at, written, other) in [
        ([0, 40, 60, 60, 140], "next_obs", "variance"),
        ([0, 40, 1, 100, 140], "next_obs", "obs"), // next_obs one float past obs: not in place
        ([0, 40, 60, 100, 30], "steps", "obs"),
        ([0, 40, 60, 20, 140], "variance", "obs"),
        ([0, 40, 45, 100, 140], "next_obs", "act"),
        ([0, 40, 60, 100, 130], "variance", "steps"),
    ] {
        let mut buf = fresh();
        let s = batch_at(h, 2, &mut buf, at);
        assert_eq!(s, emo_status::OverlappingArguments, "{at:?}: {}", last_error());
        let detail = last_error();
        assert!(detail.contains(&format!("`{written}`")) && detail.contains(&format!("`{other}`")));
        assert_eq!(buf, fresh(), "{at:?}: written on a refusal");
    }
    // In place: next_obs is obs, and the answers are the disjoint run's.
    let mut buf = fresh();
    assert_eq!(batch_at(h, 2, &mut buf, [0, 40, 0, 100, 140]), emo_status::Ok, "{}", last_error());
    assert_eq!(buf[..34], reference[60..94], "next observations");
    assert_eq!(buf[100..148], reference[100..148], "variances and steps");
    // An empty batch touches nothing, so its pointers may be anywhere (here all the same).
    let mut buf = fresh();
    assert_eq!(batch_at(h, 0, &mut buf, [0, 0, 0, 0, 0]), emo_status::Ok);
    // SAFETY: loaded above, freed once.
    unsafe { emo_model_free(h) };
}
