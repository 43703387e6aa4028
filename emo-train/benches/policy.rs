//! `cargo bench -p emo-train --bench policy`: the two costs of algorithm 5 at halfcheetah shapes
//! (obs 17, act 6): one SAC update (batch 256, 256-256 actor and critics, the default preset's
//! settings) and one pessimistic rollout step of a batch of 50,000 states (the policy's
//! stochastic actions, the 4 x 200 model's forward, emo-core's rules per row), each as the
//! policy stage runs it (the fused paths), and the SAC update by candle's ops too. One thread
//! unless named (the rollout step also at bf16: `[policy] rollout_precision`), mimalloc, as
//! the `emo-train` command runs.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use emo_core::random::RandomSpec;
use emo_core::rng::standard_normal;
use emo_core::SplitMix64;
use emo_train::config::{ModelConfig, Precision};
use emo_train::policy::mdp::{EmoMdp, Forward, LearnedMdp};
use emo_train::sac::fused::Policy;
use emo_train::sac::replay::Rows;
use emo_train::sac::{ReplayBuffer, Sac};

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn policy(c: &mut Criterion) {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let cfg = ModelConfig::default_preset();
    let (d, a) = (17, 6);
    let mut rng = SplitMix64::new(0);
    let mut sac = Sac::new(d, &[-1.0; 6], &[1.0; 6], &cfg.sac, &mut rng).expect("sac");
    let mut buffer = ReplayBuffer::new(d, a, 100_000);
    for _ in 0..10_000 {
        let s: Vec<f32> = (0..d).map(|_| standard_normal(&mut rng)).collect();
        let act: Vec<f32> = (0..a).map(|_| standard_normal(&mut rng).tanh()).collect();
        let s2: Vec<f32> = (0..d).map(|_| standard_normal(&mut rng)).collect();
        buffer.push(&s, &act, standard_normal(&mut rng), &s2, false);
    }
    let dev = sac.device();
    let mut g = c.benchmark_group("sac");
    g.throughput(Throughput::Elements(1));
    // The trainer's path: the fused update (sac::fused), settled as the learner settles.
    g.bench_function("update (batch 256, 256-256)", |b| {
        b.iter(|| {
            let mut rows = Rows::default();
            buffer.sample_into(256, &mut rng, &mut rows);
            sac.update_rows(rows.view(), &mut rng).expect("update")
        })
    });
    // `threads = 2`: the twin critics' passes on two threads (the same agent).
    sac.parallel_critics = true;
    g.bench_function("update (batch 256, 256-256), critics on 2 threads", |b| {
        b.iter(|| {
            let mut rows = Rows::default();
            buffer.sample_into(256, &mut rng, &mut rows);
            sac.update_rows(rows.view(), &mut rng).expect("update")
        })
    });
    sac.parallel_critics = false;
    sac.settle().expect("settle");
    // The candle path (a chain of ops with autograd), and with `threads = 2` its twin critics
    // on two threads.
    g.bench_function("candle update (batch 256, 256-256)", |b| {
        b.iter(|| {
            let batch = buffer.sample(256, &mut rng, &dev).expect("batch");
            sac.update(&batch, &mut rng).expect("update")
        })
    });
    sac.parallel_critics = true;
    g.bench_function("candle update (batch 256, 256-256), critics on 2 threads", |b| {
        b.iter(|| {
            let batch = buffer.sample(256, &mut rng, &dev).expect("batch");
            sac.update(&batch, &mut rng).expect("update")
        })
    });
    sac.parallel_critics = false;
    g.finish();

    let spec = RandomSpec::halfcheetah();
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(3, &mut scratch).expect("file");
    let mdp = EmoMdp::from_file(&file, false).expect("mdp");
    let n = 50_000;
    let states: Vec<f32> = (0..n * d).map(|_| standard_normal(&mut rng)).collect();
    let mut g = c.benchmark_group("pessimistic rollout step");
    g.sample_size(10);
    g.throughput(Throughput::Elements(n as u64));
    // As a rollout round acts: the actor copied once (sac::fused::Policy), then its draws and
    // the model's step; at each precision, on one thread and two (`threads = 2`).
    for precision in [Precision::F32, Precision::Bf16] {
        for threads in [1, 2] {
            let how = Forward { precision, threads };
            let name = match (precision, threads) {
                (Precision::F32, 1) => "batch 50000: policy actions + model step".to_string(),
                _ => format!(
                    "batch 50000: policy actions + model step, {precision:?}, {threads} threads"
                ),
            };
            g.bench_function(name, |b| {
                b.iter(|| {
                    let policy = Policy::acting(&sac.actor, precision).expect("policy");
                    let actions = policy.act_on(&states, n, &mut rng, threads);
                    mdp.step_with(&states, &actions, &mut rng, how).expect("step")
                })
            });
        }
    }
    g.bench_function("batch 50000: model step only", |b| {
        let actions: Vec<f32> = (0..n * a).map(|_| standard_normal(&mut rng).tanh()).collect();
        b.iter(|| mdp.step(&states, &actions, &mut rng).expect("step"))
    });
    g.finish();
}

criterion_group!(benches, policy);
criterion_main!(benches);
