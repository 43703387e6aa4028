//! Query arguments: wrong lengths, non-finite values and missing parts are typed errors.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

mod common;

use emo_core::random::RandomSpec;
use emo_core::{Arg, Error, Kernel, Model};

#[test]
fn wrong_lengths_are_errors_naming_the_argument() {
    let bytes = common::model_bytes(&RandomSpec::halfcheetah(), 1);
    let m = Model::load(&bytes).unwrap();
    let (obs, act) = ([0.0f32; 17], [0.0f32; 6]);
    let (mut next, mut var) = ([0.0f32; 17], [0.0f32; 18]);
    let e = m.predict(&obs[..16], &act, &mut next, &mut var).unwrap_err();
    assert_eq!(e, Error::ArgLength { arg: Arg::Obs, expected: 17, found: 16 });
    let e = m.predict(&obs, &[0.0; 7], &mut next, &mut var).unwrap_err();
    assert_eq!(e, Error::ArgLength { arg: Arg::Act, expected: 6, found: 7 });
    let e = m.predict(&obs, &act, &mut [0.0; 18], &mut var).unwrap_err();
    assert_eq!(e, Error::ArgLength { arg: Arg::NextObs, expected: 17, found: 18 });
    let e = m.predict(&obs, &act, &mut next, &mut [0.0; 17]).unwrap_err();
    assert_eq!(e, Error::ArgLength { arg: Arg::Variance, expected: 18, found: 17 });
    let e = m.act(&obs, &mut [0.0; 5]).unwrap_err();
    assert_eq!(e, Error::ArgLength { arg: Arg::Action, expected: 6, found: 5 });
    assert_eq!(e.to_string(), "action buffer has length 5, the model needs 6");
    // Outputs are written only on success.
    assert_eq!(next, [0.0; 17]);
}

#[test]
fn non_finite_inputs_are_errors_naming_the_index() {
    let bytes = common::model_bytes(&RandomSpec::halfcheetah(), 1);
    let m = Model::load(&bytes).unwrap();
    let mut obs = [0.0f32; 17];
    obs[4] = f32::NAN;
    let (mut next, mut var) = ([0.0f32; 17], [0.0f32; 18]);
    let e = m.predict(&obs, &[0.0; 6], &mut next, &mut var).unwrap_err();
    assert_eq!(e, Error::NonFiniteInput { arg: Arg::Obs, index: 4 });
    let mut act = [0.0f32; 6];
    act[5] = f32::NEG_INFINITY;
    let e = m.predict(&[0.0; 17], &act, &mut next, &mut var).unwrap_err();
    assert_eq!(e, Error::NonFiniteInput { arg: Arg::Act, index: 5 });
    assert_eq!(
        m.act(&obs, &mut [0.0; 6]).unwrap_err(),
        Error::NonFiniteInput { arg: Arg::Obs, index: 4 }
    );
}

#[test]
fn huge_finite_inputs_that_overflow_the_network_are_an_error_not_nan() {
    let bytes = common::model_bytes(&RandomSpec::halfcheetah(), 1);
    let m = Model::load(&bytes).unwrap();
    let (mut next, mut var) = ([0.0f32; 17], [0.0f32; 18]);
    let e = m.predict(&[3.0e38; 17], &[3.0e38; 6], &mut next, &mut var).unwrap_err();
    assert_eq!(e, Error::NonFiniteOutput);
}

#[test]
fn act_without_a_policy_is_an_error() {
    let spec = RandomSpec { policy_hidden: None, ..RandomSpec::halfcheetah() };
    let bytes = common::model_bytes(&spec, 1);
    let m = Model::load(&bytes).unwrap();
    assert!(!m.has_policy());
    assert_eq!(m.act(&[0.0; 17], &mut [0.0; 6]).unwrap_err(), Error::NoPolicy);
}

#[test]
fn kernels_are_chosen_by_what_the_cpu_supports() {
    let bytes = common::model_bytes(&RandomSpec::halfcheetah(), 1);
    let mut m = Model::load(&bytes).unwrap();
    let kernels = common::kernels_to_test();
    assert_eq!(m.kernel(), *kernels.last().unwrap(), "load picks the fastest supported kernel");
    for k in Kernel::ALL {
        assert_eq!(m.set_kernel(k), kernels.contains(&k), "{k:?}");
    }
}

/// Every output of `predict` and `act` of `kernel` against the portable kernel's, on inputs in
/// and far out of distribution: `max |a - b| / max(1, max |b|)` over each output array.
fn worst_difference_from_portable(model: &mut Model<'_>, kernel: Kernel, seed: u64) -> f32 {
    let (d, a) = (model.obs_dim(), model.act_dim());
    let norm = model.file().dynamics.input_norm;
    let mut rng = common::TestRng::new(seed);
    let mut worst = 0.0f32;
    let diff = |x: &[f32], y: &[f32]| {
        let scale = y.iter().fold(1.0f32, |m, v| m.max(v.abs()));
        x.iter().zip(y).fold(0.0f32, |m, (p, q)| m.max((p - q).abs() / scale))
    };
    for spread in [0.0f32, 1.0, 100.0] {
        for _ in 0..20 {
            let obs = common::input_around(&norm, 0, d, spread, &mut rng);
            let act = common::input_around(&norm, d, a, spread, &mut rng);
            let mut answers: [_; 2] = std::array::from_fn(|_| {
                (vec![0.0; d], vec![0.0; d + 1], [0.0f32; 3], vec![0.0; a])
            });
            for (k, out) in [Kernel::Portable, kernel].into_iter().zip(&mut answers) {
                assert!(model.set_kernel(k));
                let s = model.predict(&obs, &act, &mut out.0, &mut out.1).unwrap();
                out.2 = [s.reward, s.uncertainty, s.penalised_reward];
                model.act(&obs, &mut out.3).unwrap();
            }
            let [p, k] = &answers;
            for (x, y) in [(&k.0, &p.0), (&k.1, &p.1), (&k.3, &p.3)] {
                worst = worst.max(diff(x, y));
            }
            worst = worst.max(diff(&k.2, &p.2));
        }
    }
    worst
}

#[test]
fn every_kernel_the_cpu_has_answers_as_the_portable_one() {
    let odd = RandomSpec {
        obs_dim: 5,
        act_dim: 2,
        hidden: &[7, 33, 130],
        policy_hidden: Some(&[3, 129]),
        rules: emo_core::format::Rules {
            penalty: emo_core::format::Penalty {
                kind: emo_core::format::PenaltyKind::Det,
                lambda: 0.3,
            },
            reward: emo_core::format::RewardRule::Learned,
            termination: emo_core::format::TerminationRule::Generic { max_abs: 50.0 },
        },
    };
    for (i, spec) in [RandomSpec::halfcheetah(), odd].iter().enumerate() {
        let bytes = common::model_bytes(spec, 30 + i as u64);
        let mut m = Model::load(&bytes).unwrap();
        for kernel in common::kernels_to_test() {
            let worst = worst_difference_from_portable(&mut m, kernel, i as u64);
            eprintln!("spec {i}, {kernel:?} against Portable: largest difference {worst:.2e}");
            // Rounding differs by a few 1e-6 (fused multiply-adds, other summation orders, the
            // vectorised exp); a wrong kernel by far more.
            assert!(worst <= 1e-4, "spec {i}: {kernel:?} differs from Portable by {worst:e}");
        }
    }
}

/// A linear halfcheetah model (no trunk: the heads read the z-scored input) whose
/// log-variance head turns `obs[0] = obs[1] = 1e30` into NaN in output 3, a SIMD lane of every
/// kernel: `z0 * 1e10 - z1 * 1e10` overflows to `inf - inf`, in separate accumulators of every
/// kernel. The mean head ignores those two inputs, so the mean stays finite.
fn nan_log_variance_model() -> Vec<u8> {
    let spec = RandomSpec { hidden: &[], ..RandomSpec::halfcheetah() };
    common::edited_bytes(&spec, 3, |f| {
        let n_out = 18;
        let lv = &mut f.dynamics.log_var_head;
        lv.weight = common::with_weights(lv.weight, &[(3, 1e10), (n_out + 3, -1e10)]);
        let mean = &mut f.dynamics.mean_head;
        let zeros: Vec<(usize, f32)> = (0..2 * n_out).map(|i| (i, 0.0)).collect();
        mean.weight = common::with_weights(mean.weight, &zeros);
    })
}

#[test]
fn nan_in_the_log_variance_head_is_the_same_error_on_every_kernel() {
    let bytes = nan_log_variance_model();
    let mut m = Model::load(&bytes).unwrap();
    let mut obs = [0.0f32; 17];
    let mut wrong = Vec::new();
    for kernel in common::kernels_to_test() {
        assert!(m.set_kernel(kernel));
        (obs[0], obs[1]) = (1e30, 1e30);
        let (mut mean, mut lv) = ([0.0f32; 18], [0.0f32; 18]);
        let g = m.gaussian(&obs, &[0.0; 6], &mut mean, &mut lv);
        let (mut next, mut var) = ([0.0f32; 17], [0.0f32; 18]);
        let p = m.predict(&obs, &[0.0; 6], &mut next, &mut var);
        if g != Err(Error::NonFiniteOutput) || p != Err(Error::NonFiniteOutput) {
            wrong.push(format!("{kernel:?}: gaussian {g:?} (log_var[3] {}), predict {p:?}", lv[3]));
        }
        // Two inputs less extreme and the same model answers: only the NaN is refused.
        (obs[0], obs[1]) = (1.0, 1.0);
        m.predict(&obs, &[0.0; 6], &mut next, &mut var).unwrap();
    }
    assert!(wrong.is_empty(), "kernels that did not refuse the NaN: {wrong:#?}");
}

/// What overflows, the file, and the `(obs, act)` it overflows on.
type OverflowCase = (&'static str, Vec<u8>, [f32; 17], [f32; 6]);

/// Halfcheetah models that answer finite means and variances for ordinary inputs, edited so
/// that one output of the step overflows f32 although the network itself does not.
fn overflowing_step_models() -> Vec<OverflowCase> {
    let spec = RandomSpec::halfcheetah();
    let mut cases = Vec::new();
    // s + delta s: obs[0] = 3e38 is an ordinary input to a network whose std for it is as large,
    // and delta s_0 is 3e38.
    let bytes = common::edited_bytes(&spec, 1, |f| {
        let n = &mut f.dynamics.input_norm;
        n.std = common::with_values(n.std, &[(0, 3e38)]);
        let head = &mut f.dynamics.mean_head;
        head.bias = common::with_values(head.bias, &[(0, 3e38)]);
        let w: Vec<(usize, f32)> = (0..200).map(|j| (18 * j, 0.0)).collect();
        head.weight = common::with_weights(head.weight, &w);
    });
    let mut obs = [0.0f32; 17];
    obs[0] = 3e38;
    cases.push(("next_obs", bytes, obs, [0.0; 6]));
    // The velocity reward y - 0.1 |a|^2: |a|^2 of 2e19 overflows, to an ordinary network input
    // (the action's std is as large).
    let bytes = common::edited_bytes(&spec, 1, |f| {
        let n = &mut f.dynamics.input_norm;
        let big: Vec<(usize, f32)> = (17..23).map(|i| (i, 1e20)).collect();
        n.std = common::with_values(n.std, &big);
    });
    cases.push(("reward", bytes, [0.0; 17], [2e19; 6]));
    // r - lambda u with a lambda so large that lambda u overflows.
    // (log_var_min 0 keeps u >= sqrt(18), whatever the network answers.)
    let bytes = common::edited_bytes(&spec, 1, |f| {
        f.rules.penalty.lambda = 3e38;
        f.dynamics.log_var_min = common::leak(&[0.0; 18]);
    });
    cases.push(("penalised reward", bytes, [0.0; 17], [0.0; 6]));
    cases
}

#[test]
fn outputs_that_overflow_are_an_error_and_leave_the_buffers_unwritten() {
    let mut wrong = Vec::new();
    for (what, bytes, obs, act) in overflowing_step_models() {
        let mut m = Model::load(&bytes).unwrap();
        for kernel in common::kernels_to_test() {
            assert!(m.set_kernel(kernel));
            // The network itself is finite: it is the step's arithmetic that overflows.
            let (mut mean, mut lv) = ([0.0f32; 18], [0.0f32; 18]);
            m.gaussian(&obs, &act, &mut mean, &mut lv).unwrap();
            let (mut next, mut var) = ([7.0f32; 17], [7.0f32; 18]);
            let p = m.predict(&obs, &act, &mut next, &mut var);
            let mut rng = emo_core::SplitMix64::new(1);
            let s = m.sample(&obs, &act, &mut rng, &mut next, &mut var);
            let t = m.typed::<17, 6>().unwrap().predict(&obs.into(), &act.into()).map(|p| p.step);
            let untouched = next == [7.0; 17] && var == [7.0; 18];
            let e = Err(Error::NonFiniteOutput);
            if p != e || s != e || t != e || !untouched {
                wrong.push(format!(
                    "{what}, {kernel:?}: predict {p:?}, sample {s:?}, typed {t:?}, buffers \
                     untouched: {untouched}"
                ));
            }
        }
    }
    assert!(wrong.is_empty(), "overflows answered as Ok: {wrong:#?}");
}

#[test]
fn an_action_that_overflows_is_an_error_and_leaves_the_buffer_unwritten() {
    // A linear policy (the head reads the z-scored observation) whose head turns
    // obs[0] = obs[1] = 1e30 into inf - inf = NaN in action 2; tanh keeps the NaN.
    let spec = RandomSpec { policy_hidden: Some(&[]), ..RandomSpec::halfcheetah() };
    let bytes = common::edited_bytes(&spec, 4, |f| {
        let head = &mut f.policy.as_mut().unwrap().mean_head;
        head.weight = common::with_weights(head.weight, &[(2, 1e10), (6 + 2, -1e10)]);
    });
    let mut m = Model::load(&bytes).unwrap();
    let mut obs = [0.0f32; 17];
    (obs[0], obs[1]) = (1e30, 1e30);
    for kernel in common::kernels_to_test() {
        assert!(m.set_kernel(kernel));
        let mut action = [7.0f32; 6];
        assert_eq!(m.act(&obs, &mut action), Err(Error::NonFiniteOutput), "{kernel:?}");
        assert_eq!(action, [7.0; 6], "{kernel:?}: written on an error");
        let typed = m.typed::<17, 6>().unwrap();
        assert_eq!(typed.act(&obs.into()), Err(Error::NonFiniteOutput), "{kernel:?}: typed");
        m.act(&[0.0; 17], &mut action).unwrap();
    }
}

#[test]
fn a_model_is_shared_by_threads() {
    let bytes = common::model_bytes(&RandomSpec::halfcheetah(), 2);
    let m = Model::load(&bytes).unwrap();
    let answer = |m: &Model<'_>, i: usize| {
        let obs: Vec<f32> = (0..17).map(|k| ((i * 17 + k) as f32 * 0.1).sin()).collect();
        let (mut next, mut var) = ([0.0f32; 17], [0.0f32; 18]);
        let s = m.predict(&obs, &[0.1; 6], &mut next, &mut var).unwrap();
        (next, s.penalised_reward)
    };
    let serial: Vec<_> = (0..64).map(|i| answer(&m, i)).collect();
    let parallel: Vec<_> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..4)
            .map(|t| {
                let m = &m;
                scope
                    .spawn(move || (t * 16..(t + 1) * 16).map(|i| answer(m, i)).collect::<Vec<_>>())
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(serial, parallel);
}
