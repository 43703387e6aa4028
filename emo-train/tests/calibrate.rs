//! `emo-train calibrate` against the real simulator (feature `mujoco`).
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use std::path::{Path, PathBuf};

use emo_core::format::{Penalty, PenaltyKind, RewardRule, Rules, TerminationRule};
use emo_core::random::RandomSpec;
use emo_core::{Model, Task};
use emo_train::calibrate::{calibrate, CalibrateError, CalibrationSettings};
use emo_train::dataset::{Dataset, LoadOptions};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data").join(name)
}

fn hopper_model() -> Vec<u8> {
    let spec = RandomSpec {
        obs_dim: 11,
        act_dim: 3,
        hidden: &[64, 64],
        policy_hidden: None,
        rules: Rules {
            penalty: Penalty { kind: PenaltyKind::Trace, lambda: 1.0 },
            reward: RewardRule::Velocity(Task::Hopper),
            termination: TerminationRule::Task(Task::Hopper),
        },
    };
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(2, &mut scratch).unwrap();
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    bytes
}

#[test]
fn dataset_rows_replay_exactly_and_every_group_is_measured() {
    let bytes = hopper_model();
    let model = Model::load(&bytes).unwrap();
    let ds = Dataset::load(&fixture("hopper-random-5k.hdf5"), &LoadOptions::default()).unwrap();
    let mut env = emo_env::make("Hopper-v4").unwrap();
    let (report, pairs) = calibrate(
        &model,
        env.as_mut(),
        &ds,
        &CalibrationSettings { samples: 200, horizon: 5, seed: 1 },
    )
    .unwrap();
    // The fixture was recorded by Gymnasium on the same MuJoCo: stepping a row's state and action
    // gives the row's next observation.
    assert!(report.replay_max_abs_diff <= 1e-6, "replay differs by {}", report.replay_max_abs_diff);
    assert_eq!(report.groups.len(), 6);
    assert_eq!(report.groups[0].n, 200);
    assert!(
        report.groups[1].n == 200 && report.groups[5].n <= report.groups[1].n,
        "rollouts stop where hopper falls"
    );
    assert_eq!(pairs.len(), report.groups.iter().map(|g| g.n).sum::<usize>());
    assert!(pairs.iter().all(|p| p.u > 0.0 && p.error.is_finite()));
    // The correlations are those of the pairs returned: over all of them, and per group (the
    // rank and linear correlations themselves are checked on known data below).
    let (u, e): (Vec<f64>, Vec<f64>) = pairs.iter().map(|p| (p.u, p.error)).unzip();
    assert_eq!(report.spearman, emo_train::calibrate::spearman(&u, &e));
    for g in &report.groups {
        let mine: Vec<_> = pairs.iter().filter(|p| p.group == g.group).collect();
        let (u, e): (Vec<f64>, Vec<f64>) = mine.iter().map(|p| (p.u, p.error)).unzip();
        let (r, t): (Vec<f64>, Vec<f64>) = mine.iter().map(|p| (p.reward, p.true_reward)).unzip();
        let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
        assert!(same(g.spearman, emo_train::calibrate::spearman(&u, &e)), "group {}", g.group);
        let pearson = emo_train::calibrate::pearson(&r, &t);
        assert!(same(g.reward_correlation, pearson), "group {}", g.group);
    }
    // The simulator's reward of a replayed row is the row's own reward.
    let mut rewards: Vec<f32> = ds.rewards.clone();
    rewards.sort_by(f32::total_cmp);
    for p in pairs.iter().filter(|p| p.group == 0) {
        let i = rewards.partition_point(|&r| f64::from(r) < p.true_reward - 1e-4);
        assert!(
            rewards.get(i).is_some_and(|&r| (f64::from(r) - p.true_reward).abs() <= 1e-4),
            "true reward {} is no row's reward",
            p.true_reward
        );
    }
    // The group's reward figures are those of its pairs.
    for g in &report.groups {
        let mine: Vec<_> = pairs.iter().filter(|p| p.group == g.group).collect();
        let n = mine.len() as f64;
        let err = mine.iter().map(|p| (p.reward - p.true_reward).abs()).sum::<f64>() / n;
        assert!((g.mean_reward_error - err).abs() < 1e-9, "group {}", g.group);
        assert!((g.mean_reward - mine.iter().map(|p| p.reward).sum::<f64>() / n).abs() < 1e-9);
    }
}

#[test]
fn pearson_is_one_for_a_line_and_minus_one_for_its_mirror() {
    use emo_train::calibrate::pearson;
    let x = [1.0, 2.0, 3.0, 5.0];
    let y: Vec<f64> = x.iter().map(|v| 2.0 * v + 1.0).collect();
    let z: Vec<f64> = x.iter().map(|v| -v).collect();
    assert!((pearson(&x, &y) - 1.0).abs() < 1e-12);
    assert!((pearson(&x, &z) + 1.0).abs() < 1e-12);
    assert!(pearson(&x, &[1.0; 4]).is_nan(), "no spread: undefined, not 0");
}

#[test]
fn the_command_writes_json_and_png_and_refuses_data_without_states() {
    let dir = std::env::temp_dir().join(format!("emo-calibrate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("h.emo");
    std::fs::write(&model, hopper_model()).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args(["calibrate", "--env", "Hopper-v4", "--samples", "50", "--horizon", "3", "--model"])
        .arg(&model)
        .arg("--dataset")
        .arg(fixture("hopper-random-5k.hdf5"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("h.calibration.json")).unwrap()).unwrap();
    assert_eq!(json["groups"].as_array().unwrap().len(), 4);
    let png = std::fs::read(dir.join("h.calibration.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // A reader that closes the pipe at once ends the command at its first line (SIGPIPE):
    // both files are written before it prints.
    let status = std::process::Command::new("sh")
        .arg("-c")
        .arg(concat!(
            r#""$0" calibrate --env Hopper-v4 --samples 50 --horizon 3 --model "$1""#,
            r#" --dataset "$2" --out "$3" | true"#
        ))
        .arg(env!("CARGO_BIN_EXE_emo-train"))
        .arg(&model)
        .arg(fixture("hopper-random-5k.hdf5"))
        .arg(dir.join("piped"))
        .status()
        .unwrap();
    assert!(status.success(), "sh: {status}");
    let piped: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("piped.calibration.json")).unwrap())
            .unwrap();
    assert_eq!(piped, json, "the same measurement, piped or not");
    assert_eq!(&std::fs::read(dir.join("piped.calibration.png")).unwrap()[..8], &png[..8]);
    // Minari files carry no simulator states: said so, not guessed.
    let bytes = hopper_model();
    let loaded = Model::load(&bytes).unwrap();
    let settings = CalibrationSettings { samples: 10, horizon: 3, seed: 0 };
    let refusal = |env: &str, data: &str| {
        let ds = Dataset::load(&fixture(data), &LoadOptions::default()).unwrap();
        calibrate(&loaded, emo_env::make(env).unwrap().as_mut(), &ds, &settings).unwrap_err()
    };
    let e = refusal("Walker2d-v4", "walker2d-random-3k-minari.hdf5");
    assert!(
        matches!(e, CalibrateError::NoStates { .. }) && e.to_string().contains("infos/qpos"),
        "{e}"
    );
    // A model of another task's shapes.
    let e = refusal("HalfCheetah-v4", "halfcheetah-random-4k-f64.hdf5");
    assert!(matches!(e, CalibrateError::Shapes { .. }), "{e}");
    // A model of another task with the same shapes (walker2d's rules, halfcheetah's obs 17
    // and act 6): refused by its task, not measured.
    let spec = RandomSpec { policy_hidden: None, ..RandomSpec::walker2d() };
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(2, &mut scratch).unwrap();
    let mut walker = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut walker).unwrap();
    let ds =
        Dataset::load(&fixture("halfcheetah-random-4k-f64.hdf5"), &LoadOptions::default()).unwrap();
    let env = &mut emo_env::make("HalfCheetah-v4").unwrap();
    let e = calibrate(&Model::load(&walker).unwrap(), env.as_mut(), &ds, &settings).unwrap_err();
    assert!(matches!(e, CalibrateError::WrongTask(_)), "{e}");
    assert!(e.to_string().contains("made for walker2d, but HalfCheetah-v4 is halfcheetah"), "{e}");
    // The same walker2d model in its own simulator, given halfcheetah's data (the state sizes
    // are the same, nq = nv = 9): refused by the dataset's task, not replayed into the walker.
    let env = &mut emo_env::make("Walker2d-v4").unwrap();
    let e = calibrate(&Model::load(&walker).unwrap(), env.as_mut(), &ds, &settings).unwrap_err();
    assert!(matches!(e, CalibrateError::DatasetTask { .. }), "{e}");
    let text = e.to_string();
    assert!(text.contains("halfcheetah-random-4k-f64.hdf5"), "{text}");
    assert!(text.contains("made for halfcheetah, but Walker2d-v4 is walker2d"), "{text}");
    // Settings that would measure nothing are refused by name (0 samples would give an empty
    // report and a plot over no points).
    let ds = Dataset::load(&fixture("hopper-random-5k.hdf5"), &LoadOptions::default()).unwrap();
    for (zero, what) in [
        (CalibrationSettings { samples: 0, ..settings }, "--samples is 0"),
        (CalibrationSettings { horizon: 0, ..settings }, "--horizon is 0"),
    ] {
        let env = &mut emo_env::make("Hopper-v4").unwrap();
        let e = calibrate(&loaded, env.as_mut(), &ds, &zero).unwrap_err();
        assert!(matches!(e, CalibrateError::Nothing { .. }) && e.to_string().contains(what), "{e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
