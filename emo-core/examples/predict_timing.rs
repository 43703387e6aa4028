//! `cargo run --release -p emo-core --example predict_timing`: the time of one `predict` at the
//! paper's halfcheetah shapes, f32 weights (format version 1) against bf16 (version 2), for
//! every kernel this CPU runs.
//!
//! Each figure is the *minimum* over 3,000 batches of 20 queries, the two files interleaved
//! batch by batch: on a machine shared with other work (training runs in the background), a
//! median moves with the load, while the fastest batch is the one nothing interrupted. Use
//! `cargo bench -p emo-core` (criterion) on a quiet machine for the distribution.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Instant;

use emo_core::random::RandomSpec;
use emo_core::{Kernel, Model};

fn main() {
    let files = [
        ("f32", common::model_bytes(&RandomSpec::halfcheetah(), 1)),
        ("bf16", common::bf16_bytes(&RandomSpec::halfcheetah(), 1)),
    ];
    let (obs, act) = ([0.1f32; 17], [0.2f32; 6]);
    let (mut next, mut var) = ([0.0f32; 17], [0.0f32; 18]);
    for kernel in Kernel::ALL.into_iter().filter(|k| k.is_supported()) {
        let mut models: Vec<Model<'_>> =
            files.iter().map(|(_, b)| Model::load(b).expect("a random model loads")).collect();
        models.iter_mut().for_each(|m| {
            m.set_kernel(kernel);
        });
        let mut best = [f64::MAX; 2];
        for _ in 0..3000 {
            for (k, m) in models.iter().enumerate() {
                let t = Instant::now();
                for _ in 0..20 {
                    let _ =
                        black_box(m.predict(black_box(&obs), black_box(&act), &mut next, &mut var));
                }
                best[k] = best[k].min(t.elapsed().as_secs_f64() / 20.0);
            }
        }
        println!(
            "{kernel:?}: predict {:.2} us ({}), {:.2} us ({})",
            best[0] * 1e6,
            files[0].0,
            best[1] * 1e6,
            files[1].0
        );
    }
}
