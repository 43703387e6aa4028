//! `cargo bench -p emo-env [--features mujoco]`: environment steps per second, one thread, for
//! every task this build has. Actions are uniform in the bounds (drawn before timing), and an
//! episode that ends is reset inside the timed loop, as evaluation and data collection do.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use emo_env::{make, seeded, Env, KNOWN_ENVS};
use rand::Rng;

fn random_actions(env: &dyn Env, n: usize) -> Vec<Vec<f64>> {
    let mut rng = seeded(1);
    let (lo, hi) = env.action_bounds();
    (0..n).map(|_| lo.iter().zip(hi).map(|(&l, &h)| rng.random_range(l..h)).collect()).collect()
}

fn steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("env-step");
    group.throughput(Throughput::Elements(1));
    for name in KNOWN_ENVS {
        // Without the `mujoco` feature only Pendulum is there.
        let Ok(mut env) = make(name) else { continue };
        let actions = random_actions(env.as_ref(), 1024);
        env.reset(Some(0)).expect("reset");
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % actions.len();
                let step = env.step(black_box(&actions[i])).expect("valid action");
                if step.done() {
                    env.reset(None).expect("reset");
                }
                step.reward
            })
        });
    }
    group.finish();
}

criterion_group!(benches, steps);
criterion_main!(benches);
