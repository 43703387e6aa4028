//! `cargo bench -p emo-core`: one `predict` at the paper's halfcheetah shapes (obs 17, act 6,
//! 4 x 200 swish, two heads of 18) and one `act` (17 -> 256 -> 256 -> 6 ReLU), for every
//! kernel the CPU runs, from a version 1 file (`f32` weights) and a version 2 file (bf16).

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use emo_core::random::RandomSpec;
use emo_core::{Kernel, Model};

fn inference(c: &mut Criterion) {
    let f32_file = common::model_bytes(&RandomSpec::halfcheetah(), 1);
    let bf16_file = common::bf16_bytes(&RandomSpec::halfcheetah(), 1);
    let mut rng = common::TestRng::new(1);
    let obs: Vec<f32> = (0..17).map(|_| rng.uniform()).collect();
    let act: Vec<f32> = (0..6).map(|_| rng.uniform()).collect();
    let (mut next, mut var, mut action) = ([0.0f32; 17], [0.0f32; 18], [0.0f32; 6]);
    // Interleaved per kernel, so that load from elsewhere on the machine hits both alike.
    for kernel in Kernel::ALL.into_iter().filter(|k| k.is_supported()) {
        for (weights, bytes) in [("f32", &f32_file), ("bf16", &bf16_file)] {
            let mut model = Model::load(bytes).expect("random model loads");
            model.set_kernel(kernel);
            c.bench_function(&format!("predict/halfcheetah/{weights}/{kernel:?}"), |b| {
                b.iter(|| model.predict(black_box(&obs), black_box(&act), &mut next, &mut var))
            });
            c.bench_function(&format!("act/halfcheetah/{weights}/{kernel:?}"), |b| {
                b.iter(|| model.act(black_box(&obs), &mut action))
            });
        }
    }
    c.bench_function("load/halfcheetah", |b| {
        b.iter(|| Model::load(black_box(&f32_file)).map(|m| m.obs_dim()))
    });
}

criterion_group!(benches, inference);
criterion_main!(benches);
