//! `cargo bench -p emo-train --bench training`: one warm-up step and one regularisation step at
//! halfcheetah shapes (obs 17, act 6, 4 x 200 swish, heads of 18, batch 256) as the trainer
//! takes them (the fused step), the same in candle (`candle/`, with the parts of its step), and
//! the 7-member ensemble's step. One thread unless named, mimalloc, as the `emo-train` command
//! runs.

use candle_core::{Device, Tensor};
use criterion::{criterion_group, criterion_main, Criterion};
use emo_core::format::TerminationRule;
use emo_core::rng::standard_normal;
use emo_train::config::{EntropyGradient, ModelConfig};
use emo_train::model::adam::Adam;
use emo_train::model::data::{sample_rows, TrainingData};
use emo_train::model::fused::{FusedNet, RolloutTerms};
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

    // The trainer's path: the fused step (model::fused).
    let mut fused = FusedNet::load(&net, &adam, &cfg.network.weight_decay).expect("fused");
    let (x, y) = data.gather(&rows);
    let xp_rows = pool.inputs[..256 * 23].to_vec();
    for (name, parallel) in
        [("warm_up_step/batch256", false), ("warm_up_step/batch256, 2 threads", true)]
    {
        c.bench_function(name, |b| {
            b.iter(|| {
                fused.set_nll_gradient(&x, &y, 1.0, parallel);
                fused.add_penalties(cfg.network.bound_loss_weight);
                fused.adam_step();
            })
        });
    }
    for (name, parallel) in
        [("regularise_step/batch256+256", false), ("regularise_step/batch256+256, 2 threads", true)]
    {
        c.bench_function(name, |b| {
            b.iter(|| {
                let terms =
                    RolloutTerms { x: &xp_rows, alpha: 0.1, head_only: false, anchor: None };
                fused.set_regularise_gradient((&x, &y, 1.0), terms, parallel);
                fused.add_penalties(cfg.network.bound_loss_weight);
                fused.adam_step();
            })
        });
    }
    // The same steps as a chain of candle ops with autograd (the path before the fused one,
    // still the tests' reference), and its parts.
    c.bench_function("candle/warm_up_step/batch256", |b| {
        b.iter(|| {
            let (total, _) = data_loss(&net, &data, &rows, &cfg).expect("loss");
            adam.backward_step(&total).expect("step");
        })
    });
    c.bench_function("candle/regularise_step/batch256+256", |b| {
        b.iter(|| {
            let (total, _) = data_loss(&net, &data, &rows, &cfg).expect("loss");
            let l2 = rollout_entropy(&net, &xp, EntropyGradient::TrunkAndHead).expect("l2");
            adam.backward_step(&(total + (l2 * 0.1).expect("scale")).expect("sum")).expect("step");
        })
    });
    c.bench_function("candle/parts/forward_loss", |b| {
        b.iter(|| data_loss(&net, &data, &rows, &cfg).expect("loss"))
    });
    c.bench_function("candle/parts/forward_backward", |b| {
        b.iter(|| {
            data_loss(&net, &data, &rows, &cfg).expect("loss").0.backward().expect("backward")
        })
    });
    let grads = data_loss(&net, &data, &rows, &cfg).expect("loss").0.backward().expect("backward");
    c.bench_function("candle/parts/adam_step", |b| b.iter(|| adam.step(&grads).expect("step")));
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

/// The 7-member ensemble's training step (MOPO's sizes, batch 256 each): each member a fused
/// step, on one thread and spread over two as `threads = 2` trains them; and member by member
/// in candle, the path before.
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
    let batches: Vec<(Vec<f32>, Vec<f32>)> = rows.iter().map(|r| data.gather(r)).collect();
    let mut members: Vec<FusedNet> = nets
        .iter()
        .zip(&adams)
        .map(|(n, a)| FusedNet::load(n, a, &cfg.network.weight_decay).expect("fused"))
        .collect();
    // As the warm-up's epoch takes a batch (`train_epoch`): the batch in two halves, on two
    // threads when `parallel`.
    let step = |f: &mut FusedNet, (x, y): &(Vec<f32>, Vec<f32>), parallel: bool| {
        f.set_nll_gradient(x, y, 1.0, parallel);
        f.add_penalties(cfg.network.bound_loss_weight);
        f.adam_step();
    };
    c.bench_function("ensemble_step/7x256", |b| {
        b.iter(|| members.iter_mut().zip(&batches).for_each(|(f, xy)| step(f, xy, false)))
    });
    // As `threads = 2` trains them (joint_warm_up::member_epochs): members 0-2 on one thread
    // and 3-5 on the other, then member 6 with each batch's halves on the two.
    c.bench_function("ensemble_step/7x256, 2 threads", |b| {
        b.iter(|| {
            let (spread, last) = members.split_at_mut(6);
            let (left, right) = spread.split_at_mut(3);
            let (bl, br) = batches[..6].split_at(3);
            std::thread::scope(|s| {
                s.spawn(|| left.iter_mut().zip(bl).for_each(|(f, xy)| step(f, xy, false)));
                right.iter_mut().zip(br).for_each(|(f, xy)| step(f, xy, false));
            });
            step(&mut last[0], &batches[6], true);
        })
    });
    c.bench_function("candle/ensemble_step/7x256", |b| {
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
