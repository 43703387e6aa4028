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
    assert_eq!(m.kernel(), Kernel::detect());
    assert!(m.kernel().is_supported());
    assert!(m.set_kernel(Kernel::Portable));
    for k in Kernel::ALL {
        assert_eq!(m.set_kernel(k), k.is_supported());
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
