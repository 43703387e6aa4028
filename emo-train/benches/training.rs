//! `cargo bench -p emo-train --bench training`: one warm-up step and one regularisation step at
//! halfcheetah shapes (obs 17, act 6, 4 x 200 swish, heads of 18, batch 256), and the parts of a
//! step (forward, backward, Adam) to show where the time goes. One thread, mimalloc, as the
//! `emo-train` command runs.

use candle_core::{Device, Tensor};
use criterion::{criterion_group, criterion_main, Criterion};
use emo_core::format::TerminationRule;
use emo_core::rng::standard_normal;
use emo_train::config::{EntropyGradient, ModelConfig};
use emo_train::model::adam::Adam;
use emo_train::model::data::{sample_rows, TrainingData};
use emo_train::model::network::GaussianNet;
use emo_train::model::regularise::rollout_entropy;
use emo_train::model::rollouts::{rollouts, UniformPolicy};
use emo_train::model::train::stream;
use emo_train::model::warm_up::data_loss;

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// 20,000 synthetic rows of halfcheetah shapes.
fn data() -> TrainingData {
    let (d, a, n) = (17, 6, 20_000);
    let mut rng = stream(0, 9);
    let inputs: Vec<f32> = (0..n * (d + a)).map(|_| standard_normal(&mut rng)).collect();
    let targets: Vec<f32> = (0..n * (d + 1)).map(|_| 0.1 * standard_normal(&mut rng)).collect();
    TrainingData {
        obs_dim: d,
        act_dim: a,
        inputs,
        targets,
        train: (0..n).collect(),
        holdout: vec![],
        input_mean: vec![0.0; d + a],
        input_std: vec![1.0; d + a],
    }
}

fn training(c: &mut Criterion) {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let cfg = ModelConfig::preset("halfcheetah-random").expect("preset");
    let data = data();
    let dev = Device::Cpu;
    let net = GaussianNet::new(&cfg.network, &data, &mut stream(0, 1), &dev).expect("net");
    let mut adam = Adam::new(net.vars(), 1e-3).expect("adam");
    let mut rng = stream(0, 3);
    let rows = sample_rows(&data.train, 256, &mut rng);
    let pool = rollouts(
        &net,
        &data,
        2000,
        5,
        &mut UniformPolicy::unit_box(6),
        TerminationRule::Generic { max_abs: 1e6 },
        &mut rng,
    )
    .expect("rollouts");
    let xp = Tensor::from_slice(&pool.inputs[..256 * 23], (256, 23), &dev).expect("pool batch");

    c.bench_function("warm_up_step/batch256", |b| {
        b.iter(|| {
            let (total, _) = data_loss(&net, &data, &rows, &cfg).expect("loss");
            adam.backward_step(&total).expect("step");
        })
    });
    c.bench_function("regularise_step/batch256+256", |b| {
        b.iter(|| {
            let (total, _) = data_loss(&net, &data, &rows, &cfg).expect("loss");
            let l2 = rollout_entropy(&net, &xp, EntropyGradient::TrunkAndHead).expect("l2");
            adam.backward_step(&(total + (l2 * 0.1).expect("scale")).expect("sum")).expect("step");
        })
    });
    c.bench_function("parts/forward_loss", |b| {
        b.iter(|| data_loss(&net, &data, &rows, &cfg).expect("loss"))
    });
    c.bench_function("parts/forward_backward", |b| {
        b.iter(|| {
            data_loss(&net, &data, &rows, &cfg).expect("loss").0.backward().expect("backward")
        })
    });
    let grads = data_loss(&net, &data, &rows, &cfg).expect("loss").0.backward().expect("backward");
    c.bench_function("parts/adam_step", |b| b.iter(|| adam.step(&grads).expect("step")));
    c.bench_function("parts/rollouts_b2000_h5", |b| {
        b.iter(|| {
            rollouts(
                &net,
                &data,
                2000,
                5,
                &mut UniformPolicy::unit_box(6),
                TerminationRule::Generic { max_abs: 1e6 },
                &mut rng,
            )
        })
    });
}

/// The 7-member ensemble's training step (MOPO's sizes, batch 256 each), member by member as
/// the trainer runs it (a batched layout was slower in candle: docs/results.md).
fn ensemble(c: &mut Criterion) {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let cfg = ModelConfig::preset("halfcheetah-random").expect("preset");
    let data = data();
    let dev = Device::Cpu;
    let nets: Vec<GaussianNet> = (0..7)
        .map(|k| GaussianNet::new(&cfg.network, &data, &mut stream(k, 1), &dev).expect("net"))
        .collect();
    let mut rng = stream(0, 3);
    let rows: Vec<Vec<usize>> = (0..7).map(|_| sample_rows(&data.train, 256, &mut rng)).collect();
    let mut adams: Vec<Adam> =
        nets.iter().map(|n| Adam::new(n.vars(), 1e-3).expect("adam")).collect();
    c.bench_function("ensemble_step/7x256", |b| {
        b.iter(|| {
            for ((net, adam), r) in nets.iter().zip(adams.iter_mut()).zip(&rows) {
                let (total, _) = data_loss(net, &data, r, &cfg).expect("loss");
                adam.backward_step(&total).expect("step");
            }
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = training, ensemble
}
criterion_main!(benches);
