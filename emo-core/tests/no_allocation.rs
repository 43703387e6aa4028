//! A counting global allocator shows that queries never touch the heap.
//!
//! One test in its own binary, so no other test's allocations land in the count.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use emo_core::random::RandomSpec;
use emo_core::{Model, SplitMix64};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: the caller's contract is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    f();
    ALLOCATIONS.load(Ordering::SeqCst) - before
}

#[test]
fn load_predict_sample_and_act_allocate_nothing() {
    // The counter counts: a Vec allocates.
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 64]))) >= 1);

    let bytes = common::model_bytes(&RandomSpec::halfcheetah(), 3);
    let obs = [0.3f32; 17];
    let act = [-0.2f32; 6];
    let (mut next, mut var, mut action) = ([0.0f32; 17], [0.0f32; 18], [0.0f32; 6]);
    let mut rng = SplitMix64::new(1);
    let mut sum = 0.0f32;
    let kernels = common::kernels_to_test();
    let n = allocations_during(|| {
        let model = Model::load(&bytes).expect("loads");
        for &kernel in &kernels {
            let mut model = model.clone();
            assert!(model.set_kernel(kernel));
            for _ in 0..100 {
                sum += model
                    .predict(&obs, &act, &mut next, &mut var)
                    .expect("predict")
                    .penalised_reward;
                sum +=
                    model.sample(&obs, &act, &mut rng, &mut next, &mut var).expect("sample").reward;
                model.act(&obs, &mut action).expect("act");
                sum += action[0];
                let typed = model.typed::<17, 6>().expect("typed");
                sum += typed
                    .predict(&obs.into(), &act.into())
                    .expect("typed predict")
                    .step
                    .uncertainty;
            }
            // Errors allocate nothing either.
            assert!(model.predict(&obs[..3], &act, &mut next, &mut var).is_err());
        }
    });
    assert!(sum.is_finite());
    assert_eq!(n, 0, "{n} heap allocations in load and queries");
}
