//! The pessimistic MDP's rules on hand-made values: reward from velocity and back, termination
//! of each task at and around its thresholds, the penalty in both kinds.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use emo_core::format::{PenaltyKind, TerminationRule};
use emo_core::pessimistic_mdp::{penalised_reward, terminated, uncertainty};
use emo_core::Task;

#[test]
fn reward_and_velocity_are_inverse_with_the_v4_coefficients() {
    let act = [0.5f32, -1.0, 0.25, 0.0, 1.0, -0.5];
    let sq = 0.25 + 1.0 + 0.0625 + 0.0 + 1.0 + 0.25;
    assert!((Task::HalfCheetah.reward(2.0, &act) - (2.0 - 0.1 * sq)).abs() < 1e-6);
    assert!((Task::Walker2d.reward(2.0, &act) - (2.0 + 1.0 - 1e-3 * sq)).abs() < 1e-6);
    assert!((Task::Hopper.reward(2.0, &act[..3]) - (2.0 + 1.0 - 1e-3 * 1.3125)).abs() < 1e-6);
    for t in Task::ALL {
        let a = &act[..t.act_dim()];
        let v = t.velocity(t.reward(1.7, a), a);
        assert!((v - 1.7).abs() < 1e-6, "{t:?}");
    }
}

#[test]
fn hopper_terminates_outside_its_healthy_ranges() {
    let healthy = [1.25f32, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(!Task::Hopper.terminated(&healthy));
    let with = |i: usize, v: f32| {
        let mut s = healthy;
        s[i] = v;
        Task::Hopper.terminated(&s)
    };
    assert!(with(0, 0.7), "height must exceed 0.7");
    assert!(!with(0, 0.71));
    assert!(with(1, 0.2) && with(1, -0.2), "|angle| must stay below 0.2");
    assert!(!with(1, -0.19));
    assert!(with(5, 100.0) && with(5, -100.0), "both signs of a large state end it");
    assert!(!with(5, -99.0));
    assert!(with(3, f32::NAN) && with(0, f32::INFINITY));
}

#[test]
fn walker_terminates_outside_its_healthy_ranges() {
    let mut healthy = [0.0f32; 17];
    healthy[0] = 1.2;
    assert!(!Task::Walker2d.terminated(&healthy));
    let with = |i: usize, v: f32| {
        let mut s = healthy;
        s[i] = v;
        Task::Walker2d.terminated(&s)
    };
    assert!(with(0, 0.8) && with(0, 2.0) && !with(0, 1.99) && !with(0, 0.81));
    assert!(with(1, 1.0) && with(1, -1.0) && !with(1, 0.99));
    assert!(with(10, -100.0) && with(10, f32::NAN));
}

#[test]
fn halfcheetah_and_generic_end_only_on_blow_ups() {
    let mut s = [0.0f32; 17];
    s[0] = -50.0; // any height
    assert!(!Task::HalfCheetah.terminated(&s));
    s[16] = 100.0;
    assert!(Task::HalfCheetah.terminated(&s));
    let generic = TerminationRule::Generic { max_abs: 10.0 };
    assert!(!terminated(generic, &[9.9, -9.9]));
    assert!(terminated(generic, &[0.0, -10.0]));
    assert!(terminated(generic, &[f32::NAN, 0.0]));
}

#[test]
fn penalty_is_sqrt_trace_or_sqrt_det() {
    let lv = [0.0f32, 1.0f32.ln(), 4.0f32.ln()]; // variances 1, 1, 4
    assert!((uncertainty(PenaltyKind::Trace, &lv) - 6.0f32.sqrt()).abs() < 1e-6);
    assert!((uncertainty(PenaltyKind::Det, &lv) - 2.0).abs() < 1e-6);
    assert_eq!(penalised_reward(3.0, 0.5, 2.0), 2.0);
}

#[test]
fn det_penalty_is_computed_in_log_space() {
    // Values whose determinant is out of f32's range although its square root is not: the
    // product of the variances underflows (e^-160) or overflows (e^160, or e^120 part-way), so
    // sqrt(prod Sigma) would answer 0 or inf where exp(0.5 sum lv) gives the true value.
    let naive = |lv: &[f32]| lv.iter().map(|&v| v.exp()).product::<f32>().sqrt();
    for (lv, want) in [
        (&[-40.0f32; 4][..], (-80.0f64).exp()),
        (&[40.0f32; 4][..], 80.0f64.exp()),
        (&[60.0f32, 60.0, -60.0, -60.0][..], 1.0),
    ] {
        let naive = naive(lv);
        assert!(naive == 0.0 || naive.is_infinite(), "{lv:?}: the naive product is {naive}");
        let u = f64::from(uncertainty(PenaltyKind::Det, lv));
        assert!((u - want).abs() <= 1e-5 * want, "{lv:?}: u = {u:e}, want {want:e}");
    }
}
