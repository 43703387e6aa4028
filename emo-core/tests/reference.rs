//! The forward pass of every kernel against the plain f64 reference in `common`: random
//! networks of several shapes (odd widths exercise the kernels' tails), inputs in and far out
//! of distribution (100 and 1000 standard deviations away).
//!
//! How "relative error" is measured. An f32 network cannot be elementwise accurate to 1e-5
//! where an output is a small difference of large terms (far out of distribution the hidden
//! activations are ~1000x larger than the outputs that cancel out of them), so each output is
//! measured against the size of the head it comes from, the norm-wise relative error of
//! numerical linear algebra:
//! - the mean `[delta s, y]` and `s'`: `max_i |err_i| / max_i |ref_i|`;
//! - the log-variance (after the 1-Lipschitz soft clamp) and `Sigma_i` (whose relative error is
//!   the log-variance's absolute error): against `max(1, max_i |raw log-variance_i|)`;
//! - `u`: its relative error against the same scale (times `(d+1)/2` for the determinant, the
//!   sum of `d+1` log-variances halved);
//! - rewards: against the size of the terms they are summed from;
//! - actions (`tanh` is 1-Lipschitz, bounds of size 1): against `max(1, max_i |mu_i|)`.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

mod common;

use common::{
    bf16_bytes, input_around, model_bytes, reference_act, reference_done, reference_step, TestRng,
};
use emo_core::format::{Penalty, PenaltyKind, RewardRule, Rules, TerminationRule};
use emo_core::random::RandomSpec;
use emo_core::{Model, Task};

const TOL: f64 = 1e-5;

fn specs() -> Vec<RandomSpec<'static>> {
    let hopper = RandomSpec {
        obs_dim: 11,
        act_dim: 3,
        hidden: &[200, 200, 200, 200],
        policy_hidden: Some(&[256, 256]),
        rules: Rules {
            penalty: Penalty { kind: PenaltyKind::Det, lambda: 2.5 },
            reward: RewardRule::Velocity(Task::Hopper),
            termination: TerminationRule::Task(Task::Hopper),
        },
    };
    let walker = RandomSpec {
        rules: Rules {
            penalty: Penalty { kind: PenaltyKind::Trace, lambda: 0.5 },
            reward: RewardRule::Velocity(Task::Walker2d),
            termination: TerminationRule::Task(Task::Walker2d),
        },
        hidden: &[64, 48],
        policy_hidden: Some(&[40]),
        ..RandomSpec::halfcheetah()
    };
    let odd = RandomSpec {
        obs_dim: 5,
        act_dim: 2,
        hidden: &[7, 33, 130, 9, 17],
        policy_hidden: Some(&[3, 129]),
        rules: Rules {
            penalty: Penalty { kind: PenaltyKind::Trace, lambda: 0.3 },
            reward: RewardRule::Learned,
            termination: TerminationRule::Generic { max_abs: 50.0 },
        },
    };
    let linear = RandomSpec { hidden: &[], policy_hidden: Some(&[]), ..odd };
    let wide = RandomSpec {
        obs_dim: 100,
        act_dim: 40,
        hidden: &[512, 257],
        policy_hidden: Some(&[511]),
        ..odd
    };
    // Widths whose bf16 AVX-512 kernel reads pairs of columns (96 to 287) with a remainder of
    // more than 16 columns.
    let pairs = RandomSpec { hidden: &[120, 250], policy_hidden: Some(&[121]), ..odd };
    vec![RandomSpec::halfcheetah(), hopper, walker, odd, linear, wide, pairs]
}

/// Every spec's file with `f32` weights (index `i`) and with bf16 weights (index `i + 100`,
/// so a failure names which), seeded from `seed`.
fn both_weight_types(seed: u64) -> Vec<(usize, RandomSpec<'static>, Vec<u8>)> {
    let mut files = Vec::new();
    for (si, spec) in specs().into_iter().enumerate() {
        let s = seed + si as u64;
        files.push((si, spec, model_bytes(&spec, s)));
        files.push((si + 100, spec, bf16_bytes(&spec, s)));
    }
    files
}

fn rel(a: f64, b: f64, scale: f64) -> f64 {
    (a - b).abs() / scale.max(f64::MIN_POSITIVE)
}

#[test]
fn predict_matches_the_f64_reference_in_and_out_of_distribution() {
    // Both weight types: the reference reads a bf16 file's weights widened, as the kernels do.
    for (si, _, bytes) in both_weight_types(100) {
        let mut model = Model::load(&bytes).unwrap();
        let file = model.file().clone();
        let (d, a) = (model.obs_dim(), model.act_dim());
        for kernel in common::kernels_to_test() {
            assert!(model.set_kernel(kernel));
            let mut rng = TestRng::new(si as u64);
            let mut worst = 0.0f64;
            for spread in [0.0f32, 1.0, 3.0, 100.0, 1000.0] {
                for _ in 0..40 {
                    let obs = input_around(&file.dynamics.input_norm, 0, d, spread, &mut rng);
                    let act = input_around(&file.dynamics.input_norm, d, a, spread, &mut rng);
                    let r = reference_step(&file, &obs, &act);
                    let (mut next, mut var) = (vec![0.0; d], vec![0.0; d + 1]);
                    let step = model.predict(&obs, &act, &mut next, &mut var).unwrap();
                    let (mut mean, mut lv) = (vec![0.0; d + 1], vec![0.0; d + 1]);
                    model.gaussian(&obs, &act, &mut mean, &mut lv).unwrap();

                    let amax = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                    let (mean_scale, next_scale) = (amax(&r.mean), amax(&r.next_obs));
                    let lv_scale = amax(&r.raw_log_var).max(1.0);
                    let u_scale = match file.rules.penalty.kind {
                        PenaltyKind::Trace => lv_scale,
                        PenaltyKind::Det => lv_scale * 0.5 * (d + 1) as f64,
                    };
                    let reward_scale = r.reward_scale.max(mean_scale);
                    let lambda = f64::from(file.rules.penalty.lambda);
                    let errs = [
                        mean.iter()
                            .zip(&r.mean)
                            .map(|(&x, &y)| rel(x.into(), y, mean_scale))
                            .fold(0.0, f64::max),
                        next.iter()
                            .zip(&r.next_obs)
                            .map(|(&x, &y)| rel(x.into(), y, next_scale))
                            .fold(0.0, f64::max),
                        var.iter()
                            .zip(&r.variance)
                            .map(|(&x, &y)| rel(x.into(), y, y * lv_scale))
                            .fold(0.0, f64::max),
                        lv.iter()
                            .zip(&r.log_var)
                            .map(|(&x, &y)| rel(x.into(), y, lv_scale))
                            .fold(0.0, f64::max),
                        rel(step.uncertainty.into(), r.uncertainty, r.uncertainty * u_scale),
                        rel(step.reward.into(), r.reward, reward_scale),
                        rel(
                            step.penalised_reward.into(),
                            r.penalised_reward,
                            reward_scale + lambda * r.uncertainty * u_scale,
                        ),
                    ];
                    let e = errs.iter().copied().fold(0.0, f64::max);
                    assert!(
                        e <= TOL,
                        "spec {si}, {kernel:?}, spread {spread}: relative errors {errs:?} exceed {TOL}"
                    );
                    worst = worst.max(e);
                    let ref_next: Vec<f64> = next.iter().map(|&v| v.into()).collect();
                    assert_eq!(
                        step.done,
                        reference_done(file.rules.termination, &ref_next),
                        "spec {si} done flag"
                    );
                }
            }
            eprintln!("spec {si} ({d}/{a}) {kernel:?}: worst relative error {worst:.2e}");
        }
    }
}

#[test]
fn act_matches_the_f64_reference() {
    for (si, _, bytes) in both_weight_types(200) {
        let mut model = Model::load(&bytes).unwrap();
        let file = model.file().clone();
        let d = model.obs_dim();
        for kernel in common::kernels_to_test() {
            assert!(model.set_kernel(kernel));
            let mut rng = TestRng::new(7 + si as u64);
            for spread in [0.0f32, 1.0, 100.0, 1000.0] {
                for _ in 0..40 {
                    let obs = input_around(&file.dynamics.input_norm, 0, d, spread, &mut rng);
                    let (want, mu_scale) = reference_act(&file, &obs);
                    let mut got = vec![0.0; model.act_dim()];
                    model.act(&obs, &mut got).unwrap();
                    for (g, w) in got.iter().zip(&want) {
                        // Actions lie in [-1, 1]: relative to the bound's size.
                        assert!(
                            rel((*g).into(), *w, mu_scale.max(1.0)) <= TOL,
                            "spec {si} {kernel:?} spread {spread}: action {g} vs {w}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn sampled_step_is_the_mean_plus_scaled_normals_from_the_callers_rng() {
    let bytes = model_bytes(&RandomSpec::halfcheetah(), 5);
    let model = Model::load(&bytes).unwrap();
    let mut inputs = TestRng::new(3);
    let obs: Vec<f32> = (0..17).map(|_| inputs.uniform()).collect();
    let act: Vec<f32> = (0..6).map(|_| inputs.uniform()).collect();
    let (mut mean_next, mut var) = (vec![0.0; 17], vec![0.0; 18]);
    let mean_step = model.predict(&obs, &act, &mut mean_next, &mut var).unwrap();

    // Same seed, same draw; the normals are recovered as (s' - mu) / sigma and must look standard.
    let mut zs = Vec::new();
    let mut rng = emo_core::SplitMix64::new(11);
    let mut first = Vec::new();
    for k in 0..2000 {
        let mut next = vec![0.0; 17];
        let step = model.sample(&obs, &act, &mut rng, &mut next, &mut var).unwrap();
        assert_eq!(step.uncertainty, mean_step.uncertainty, "u depends on Sigma, not on the draw");
        if k == 0 {
            first = next.clone();
        }
        zs.extend(
            next.iter()
                .zip(&mean_next)
                .zip(&var)
                .map(|((n, m), v)| f64::from(n - m) / f64::from(*v).sqrt()),
        );
    }
    let mean = zs.iter().sum::<f64>() / zs.len() as f64;
    let var_z = zs.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / zs.len() as f64;
    assert!(mean.abs() < 0.05 && (var_z - 1.0).abs() < 0.05, "z mean {mean}, var {var_z}");

    let mut again = vec![0.0; 17];
    model.sample(&obs, &act, &mut emo_core::SplitMix64::new(11), &mut again, &mut var).unwrap();
    assert_eq!(again, first, "the same seed gives the same sample");
}

#[test]
fn typed_queries_equal_slice_queries() {
    let bytes = model_bytes(&RandomSpec::halfcheetah(), 9);
    let model = Model::load(&bytes).unwrap();
    let cheetah = model.typed::<17, 6>().unwrap();
    let obs = nalgebra::SVector::<f32, 17>::from_fn(|i, _| (i as f32 * 0.37).sin());
    let act = nalgebra::SVector::<f32, 6>::from_fn(|i, _| (i as f32 * 0.71).cos() * 0.5);
    let p = cheetah.predict(&obs, &act).unwrap();
    let (mut next, mut var) = ([0.0f32; 17], [0.0f32; 18]);
    let step = model.predict(obs.as_slice(), act.as_slice(), &mut next, &mut var).unwrap();
    assert_eq!(p.next_obs.as_slice(), &next);
    assert_eq!(p.state_variance.as_slice(), &var[..17]);
    assert_eq!(p.reward_variance, var[17]);
    assert_eq!(p.step, step);
    let mut a = [0.0f32; 6];
    model.act(obs.as_slice(), &mut a).unwrap();
    assert_eq!(cheetah.act(&obs).unwrap().as_slice(), &a);
    assert!(model.typed::<11, 3>().is_err());
    assert!(model.typed::<17, 3>().is_err());
}
