//! The query path of the C ABI allocates nothing: a counting global allocator sees no
//! allocation during many `emo_model_predict`, `emo_model_predict_batch` and `emo_model_act`
//! calls, successful and failing (a failure records its detail in a fixed buffer).

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use emo_ffi::{
    emo_model_act, emo_model_free, emo_model_load, emo_model_predict, emo_model_predict_batch,
    emo_status, emo_step,
};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, counting.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: forwarded.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn queries_allocate_nothing() {
    let bytes = common::halfcheetah_bytes(5);
    let mut h = std::ptr::null_mut();
    // SAFETY: a valid buffer and out-pointer.
    assert_eq!(unsafe { emo_model_load(bytes.as_ptr(), bytes.len(), &mut h) }, emo_status::Ok);
    let mut obs = [0.1f32; 34];
    let act = [0.2f32; 12];
    let (mut next, mut var, mut action, mut steps) =
        ([0.0f32; 34], [0.0f32; 36], [0.0f32; 6], [emo_step::default(); 2]);
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for i in 0..200 {
        obs[0] = if i % 10 == 9 { f32::NAN } else { i as f32 / 100.0 };
        let want = if i % 10 == 9 { emo_status::NonFiniteInput } else { emo_status::Ok };
        // SAFETY: a live handle and buffers of the lengths passed.
        unsafe {
            let p = next.as_mut_ptr();
            let v = var.as_mut_ptr();
            assert_eq!(
                emo_model_predict(
                    h,
                    obs.as_ptr(),
                    17,
                    act.as_ptr(),
                    6,
                    p,
                    17,
                    v,
                    18,
                    steps.as_mut_ptr()
                ),
                want
            );
            assert_eq!(
                emo_model_predict_batch(
                    h,
                    2,
                    obs.as_ptr(),
                    34,
                    act.as_ptr(),
                    12,
                    p,
                    34,
                    v,
                    36,
                    steps.as_mut_ptr()
                ),
                want
            );
            assert_eq!(emo_model_act(h, obs.as_ptr(), 17, action.as_mut_ptr(), 6), want);
            assert_eq!(
                emo_model_act(h, obs.as_ptr(), 16, action.as_mut_ptr(), 6),
                emo_status::ArgLength
            );
        }
    }
    let during = ALLOCATIONS.load(Ordering::SeqCst) - before;
    // SAFETY: loaded above, freed once.
    unsafe { emo_model_free(h) };
    assert_eq!(during, 0, "{during} allocations in the query path");
}
