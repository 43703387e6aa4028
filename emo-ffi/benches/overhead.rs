//! `cargo bench -p emo-ffi`: the cost of the C ABI over calling `emo-core` directly, at the
//! paper's halfcheetah shapes. Each pair runs the same query on the same model and inputs, once
//! as `Model::predict` / `Model::act` and once through the `extern "C"` functions, called through
//! a C function pointer as a C host would (so nothing is inlined across the boundary). The
//! issue's target: the C path within 5 % of the direct one.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use emo_core::Model;
use emo_ffi::{
    emo_model, emo_model_act, emo_model_load, emo_model_predict, emo_model_predict_batch,
    emo_status, emo_step,
};

type Predict = unsafe extern "C" fn(
    *const emo_model,
    *const f32,
    usize,
    *const f32,
    usize,
    *mut f32,
    usize,
    *mut f32,
    usize,
    *mut emo_step,
) -> emo_status;
type Act = unsafe extern "C" fn(*const emo_model, *const f32, usize, *mut f32, usize) -> emo_status;

/// Rows of the batch comparison.
const ROWS: usize = 256;

fn overhead(c: &mut Criterion) {
    let bytes = common::halfcheetah_bytes(1);
    let model = Model::load(&bytes).expect("random model loads");
    let mut handle = std::ptr::null_mut();
    // SAFETY: a valid buffer and out-pointer.
    let status = unsafe { emo_model_load(bytes.as_ptr(), bytes.len(), &mut handle) };
    assert_eq!(status, emo_status::Ok);
    let obs: Vec<f32> = (0..17 * ROWS).map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0).collect();
    let act: Vec<f32> = (0..6 * ROWS).map(|i| ((i * 53 % 97) as f32 / 48.0) - 1.0).collect();
    let (mut next, mut var, mut action) =
        (vec![0.0f32; 17 * ROWS], vec![0.0f32; 18 * ROWS], [0.0f32; 6]);
    let mut steps = vec![emo_step::default(); ROWS];
    let predict: Predict = black_box(emo_model_predict);
    let act_c: Act = black_box(emo_model_act);

    let mut group = c.benchmark_group("predict/halfcheetah");
    group.bench_function("emo-core", |b| {
        b.iter(|| {
            model.predict(
                black_box(&obs[..17]),
                black_box(&act[..6]),
                &mut next[..17],
                &mut var[..18],
            )
        })
    });
    group.bench_function("C ABI", |b| {
        b.iter(|| {
            // SAFETY: a live handle and buffers of the lengths passed.
            unsafe {
                predict(
                    handle,
                    black_box(obs.as_ptr()),
                    17,
                    black_box(act.as_ptr()),
                    6,
                    next.as_mut_ptr(),
                    17,
                    var.as_mut_ptr(),
                    18,
                    &mut steps[0],
                )
            }
        })
    });
    group.finish();

    let mut group = c.benchmark_group("act/halfcheetah");
    group.bench_function("emo-core", |b| b.iter(|| model.act(black_box(&obs[..17]), &mut action)));
    group.bench_function("C ABI", |b| {
        // SAFETY: a live handle and buffers of the lengths passed.
        b.iter(|| unsafe { act_c(handle, black_box(obs.as_ptr()), 17, action.as_mut_ptr(), 6) })
    });
    group.finish();

    let mut group = c.benchmark_group("predict_batch_256/halfcheetah");
    group.bench_function("emo-core loop", |b| {
        b.iter(|| {
            for r in 0..ROWS {
                let _ = model.predict(
                    black_box(&obs[r * 17..][..17]),
                    black_box(&act[r * 6..][..6]),
                    &mut next[r * 17..][..17],
                    &mut var[r * 18..][..18],
                );
            }
        })
    });
    group.bench_function("C ABI batch", |b| {
        b.iter(|| {
            // SAFETY: a live handle and buffers of the lengths passed.
            unsafe {
                emo_model_predict_batch(
                    handle,
                    ROWS,
                    black_box(obs.as_ptr()),
                    obs.len(),
                    black_box(act.as_ptr()),
                    act.len(),
                    next.as_mut_ptr(),
                    next.len(),
                    var.as_mut_ptr(),
                    var.len(),
                    steps.as_mut_ptr(),
                )
            }
        })
    });
    group.finish();
    // SAFETY: loaded above, freed once.
    unsafe { emo_ffi::emo_model_free(handle) };
}

criterion_group!(benches, overhead);
criterion_main!(benches);
