//! `emo-train eval`: the policy's actions drive the real environment, returns are summed per
//! seeded episode, and bad agents are refused with a clear error.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use emo_core::format::{F32s, Penalty, PenaltyKind, RewardRule, Rules, TerminationRule};
use emo_core::random::RandomSpec;
use emo_core::Model;
use emo_train::eval::{evaluate, evaluate_file, EvalError};

/// A Pendulum-shaped file whose policy always answers `tanh(b)`: a linear policy with zero
/// weights and bias `b`.
fn constant_policy(b: f32) -> Vec<u8> {
    let spec = RandomSpec {
        obs_dim: 3,
        act_dim: 1,
        hidden: &[16],
        policy_hidden: Some(&[]),
        rules: Rules {
            penalty: Penalty { kind: PenaltyKind::Trace, lambda: 1.0 },
            reward: RewardRule::Learned,
            termination: TerminationRule::Generic { max_abs: 100.0 },
        },
    };
    // Declared before the file that borrows them.
    let zeros = vec![0u8; 3 * 4];
    let bias = b.to_le_bytes();
    let mut scratch = vec![0u8; spec.scratch_len()];
    let mut file = spec.build(1, &mut scratch).unwrap();
    // As a trained file's provenance says its run's configuration: the model check reads gamma.
    file.provenance.config = "seed = 1\n\n[sac]\ngamma = 0.9\n";
    let p = file.policy.as_mut().unwrap();
    p.obs_norm = None;
    p.mean_head.weight = F32s::from_le_bytes(&zeros).into();
    p.mean_head.bias = F32s::from_le_bytes(&bias);
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    bytes
}

/// `bytes` written as `a.emo` in a fresh temporary folder named by `tag`: (folder, agent).
fn agent_in_temp(tag: &str, bytes: &[u8]) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("emo-eval-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let agent = dir.join("a.emo");
    std::fs::write(&agent, bytes).unwrap();
    (dir, agent)
}

#[test]
fn returns_are_the_environments_rewards_under_the_policys_actions() {
    let bytes = constant_policy(0.5);
    let model = Model::load(&bytes).unwrap();
    let mut env = emo_env::make("Pendulum-v1").unwrap();
    let report = evaluate(&model, env.as_mut(), 3, 7).unwrap();
    assert_eq!(report.lengths, vec![200, 200, 200]);
    // The same episodes stepped by hand with the policy's constant action (about tanh(0.5),
    // as emo-core computes it in f32).
    let mut act = [0.0f32];
    model.act(&[0.3, -0.2, 5.0], &mut act).unwrap();
    assert!((act[0] - 0.5f32.tanh()).abs() < 1e-6);
    let a = [f64::from(act[0])];
    for (k, &got) in report.returns.iter().enumerate() {
        let mut e = emo_env::make("Pendulum-v1").unwrap();
        e.reset(Some(7 + k as u64)).unwrap();
        let want: f64 = (0..200).map(|_| e.step(&a).unwrap().reward).sum();
        assert!((got - want).abs() < 1e-9, "episode {k}: {got} vs {want}");
    }
    assert_ne!(report.returns[0], report.returns[1], "each episode has its own seed");
    assert!(report.score_mean.is_none(), "Pendulum has no D4RL score");
}

#[test]
fn bad_agents_are_refused_with_the_reason() {
    let (dir, agent) = agent_in_temp("refused", &constant_policy(0.1));
    let report = evaluate_file(&agent, "Pendulum-v1", 2, 0, false).unwrap();
    // The command writes the same evaluation beside the agent, named by its settings.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args(["eval", "--env", "Pendulum-v1", "--episodes", "2", "--agent"])
        .arg(&agent)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let saved: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("a.eval-s0-n2.json")).unwrap()).unwrap();
    assert!(!dir.join("a.eval.json").exists(), "the run's own evaluation's name is left alone");
    assert_eq!(saved["returns"].as_array().unwrap().len(), 2);
    assert!((saved["return_mean"].as_f64().unwrap() - report.return_mean).abs() < 1e-12);

    let cheetah = dir.join("c.emo");
    let spec = RandomSpec::halfcheetah();
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(1, &mut scratch).unwrap();
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    std::fs::write(&cheetah, &bytes).unwrap();
    let e = evaluate_file(&cheetah, "Pendulum-v1", 1, 0, false).unwrap_err();
    assert!(matches!(e, EvalError::Shapes { .. }) && e.to_string().contains("obs 17 act 6"), "{e}");

    let none = dir.join("n.emo");
    let spec = RandomSpec { policy_hidden: None, ..RandomSpec::halfcheetah() };
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(1, &mut scratch).unwrap();
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    std::fs::write(&none, &bytes).unwrap();
    assert!(matches!(
        evaluate_file(&none, "HalfCheetah-v4", 1, 0, false).unwrap_err(),
        EvalError::NoPolicy { .. }
    ));
    assert!(evaluate_file(&dir.join("missing.emo"), "Pendulum-v1", 1, 0, false)
        .unwrap_err()
        .to_string()
        .contains("missing.emo"));
    assert!(evaluate_file(&agent, "Ant-v4", 1, 0, false).is_err());
    // No episodes is no evaluation: refused, here and by the command, and nothing written.
    let e = evaluate_file(&agent, "Pendulum-v1", 0, 0, false).unwrap_err();
    assert!(matches!(e, EvalError::NoEpisodes), "{e}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args(["eval", "--env", "Pendulum-v1", "--episodes", "0", "--agent"])
        .arg(&agent)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("at least one"));
    assert!(!dir.join("a.eval-s0-n0.json").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[cfg(feature = "mujoco")]
#[test]
fn a_policy_runs_in_mujoco_with_the_d4rl_score() {
    let spec = RandomSpec::halfcheetah();
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(3, &mut scratch).unwrap();
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    let model = Model::load(&bytes).unwrap();
    let mut env = emo_env::make("HalfCheetah-v4").unwrap();
    let r = evaluate(&model, env.as_mut(), 2, 0).unwrap();
    assert_eq!(r.lengths, vec![1000, 1000], "halfcheetah never terminates");
    let (lo, hi) = emo_train::score::reference_returns(emo_core::Task::HalfCheetah);
    let scores: Vec<f64> = r.returns.iter().map(|x| 100.0 * (x - lo) / (hi - lo)).collect();
    assert!((r.score_mean.unwrap() - (scores[0] + scores[1]) / 2.0).abs() < 1e-9);
}

/// The build a user gets (`cargo build`, `cargo install`: default features) runs the MuJoCo
/// tasks: one binary, one behaviour, whichever command built it. Not gated on the feature, so a
/// default build without MuJoCo fails here.
#[test]
fn the_default_build_runs_the_mujoco_tasks() {
    let dir = std::env::temp_dir().join(format!("emo-eval-default-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let agent = dir.join("cheetah.emo");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args(["random-model", "--out"])
        .arg(&agent)
        .output()
        .unwrap();
    assert!(out.status.success());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args(["eval", "--env", "HalfCheetah-v4", "--episodes", "1", "--agent"])
        .arg(&agent)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "HalfCheetah-v4 in the default build: {text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `eval --model-check` replayed by hand: the same episodes stepped with the policy's actions,
/// the model asked for each real `(s, a)`, give every figure of the check.
fn check_by_hand(bytes: &[u8], env_name: &str, episodes: usize, seed: u64, gamma: Option<f64>) {
    let (dir, agent) = agent_in_temp(&format!("check-{env_name}"), bytes);
    let report = evaluate_file(&agent, env_name, episodes, seed, true).unwrap();
    let check = report.model_check.as_ref().unwrap();
    let model = Model::load(bytes).unwrap();
    let lambda = f64::from(model.file().rules.penalty.lambda);
    assert_eq!(check.lambda, lambda);
    assert_eq!(check.gamma, gamma);
    assert_eq!(check.episodes.len(), episodes);
    let (d, a) = (model.obs_dim(), model.act_dim());
    let (mut next, mut var, mut act) = (vec![0.0f32; d], vec![0.0f32; d + 1], vec![0.0f32; a]);
    let mut falls = (0, 0);
    let (mut all_model_reward, mut all_steps) = (0.0, 0usize);
    for (k, ep) in check.episodes.iter().enumerate() {
        let mut env = emo_env::make(env_name).unwrap();
        let mut obs = env.reset(Some(seed + k as u64)).unwrap();
        let (mut model_return, mut penalised, mut true_return, mut u) = (0.0, 0.0, 0.0, 0.0);
        let (mut worth, mut discount) = (0.0, 1.0);
        let mut error = 0.0;
        let (mut len, mut false_ends) = (0, 0);
        let (last_done, fell) = loop {
            let s: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
            model.act(&s, &mut act).unwrap();
            let step = env.step(&act.iter().map(|&v| f64::from(v)).collect::<Vec<_>>()).unwrap();
            let m = model.predict(&s, &act, &mut next, &mut var).unwrap();
            model_return += f64::from(m.reward);
            penalised += f64::from(m.penalised_reward);
            worth += discount * f64::from(m.penalised_reward);
            discount *= gamma.unwrap_or(0.0);
            u += f64::from(m.uncertainty);
            let sq = next.iter().zip(&step.obs).map(|(p, t)| (f64::from(*p) - t).powi(2));
            error += sq.sum::<f64>().sqrt();
            true_return += step.reward;
            len += 1;
            if step.done() {
                break (m.done, step.terminated);
            }
            false_ends += usize::from(m.done);
            obs = step.obs;
        };
        assert_eq!((ep.length, ep.fell, ep.false_ends), (len, fell, false_ends), "episode {k}");
        assert_eq!(ep.length, report.lengths[k]);
        (all_model_reward, all_steps) = (all_model_reward + model_return, all_steps + len);
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * y.abs().max(1.0);
        assert!(close(ep.true_return, true_return) && close(ep.true_return, report.returns[k]));
        assert!(close(ep.model_return, model_return), "{} vs {model_return}", ep.model_return);
        assert!(close(ep.penalised_return, penalised));
        match (ep.discounted_penalised_return, gamma) {
            (Some(got), Some(_)) => assert!(close(got, worth), "{got} vs {worth}"),
            (got, want) => assert_eq!((got, want), (None, None)),
        }
        assert!(close(ep.mean_u, u / len as f64));
        assert!(close(ep.mean_error, error / len as f64) && ep.mean_error > 0.0);
        // emo-core forms `r - lambda u` in f32 a step: the same sum to f32 rounding.
        let rebuilt = ep.model_return - lambda * ep.mean_u * len as f64;
        assert!((ep.penalised_return - rebuilt).abs() <= 1e-5 * rebuilt.abs().max(len as f64));
        assert_eq!(ep.fall_predicted, fell.then_some(last_done));
        assert_eq!(ep.u_before_fall.is_some(), fell);
        if fell {
            falls = (falls.0 + 1, falls.1 + usize::from(last_done));
        }
    }
    let share = (falls.0 > 0).then(|| falls.1 as f64 / falls.0 as f64);
    assert_eq!(check.falls_predicted, share);
    let per_step = all_model_reward / all_steps as f64;
    assert!((check.model_reward_per_step - per_step).abs() <= 1e-9 * per_step.abs().max(1.0));
    // The command prints the check and saves it beside the agent.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args(["eval", "--model-check", "--env", env_name, "--agent"])
        .arg(&agent)
        .args(["--episodes", &episodes.to_string(), "--seed", &seed.to_string()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("model along the policy's path"), "{text}");
    assert_eq!(text.contains("worth at its start"), gamma.is_some(), "{text}");
    assert_eq!(text.matches(", worth ").count(), if gamma.is_some() { episodes } else { 0 });
    let saved: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.join(format!("a.eval-s{seed}-n{episodes}.json"))).unwrap(),
    )
    .unwrap();
    assert_eq!(saved["model_check"]["episodes"].as_array().unwrap().len(), episodes);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A reader that closes the pipe at once (`| true`; `| head` a line later) ends the command at
/// its first line of output, by SIGPIPE as C tools end: the report is written before that.
#[test]
fn the_report_is_on_disk_before_the_first_line_is_printed() {
    let (dir, agent) = agent_in_temp("pipe", &constant_policy(0.5));
    let status = std::process::Command::new("sh")
        .arg("-c")
        .arg(r#""$0" eval --env Pendulum-v1 --episodes 2 --model-check --agent "$1" | true"#)
        .arg(env!("CARGO_BIN_EXE_emo-train"))
        .arg(&agent)
        .status()
        .unwrap();
    assert!(status.success(), "sh: {status}");
    let saved: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("a.eval-s0-n2.json")).unwrap()).unwrap();
    assert_eq!(saved["model_check"]["episodes"].as_array().unwrap().len(), 2);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_model_check_is_the_models_answers_at_the_policys_real_steps() {
    // Pendulum never ends by itself: no falls.
    check_by_hand(&constant_policy(0.5), "Pendulum-v1", 2, 3, Some(0.9));
}

/// A hopper under a random policy falls within its first steps: the check says whether the
/// model's termination rule saw each fall.
#[cfg(feature = "mujoco")]
#[test]
fn the_model_check_sees_hopper_fall() {
    let spec = RandomSpec {
        obs_dim: 11,
        act_dim: 3,
        hidden: &[64, 64],
        policy_hidden: Some(&[32]),
        rules: Rules {
            penalty: Penalty { kind: PenaltyKind::Trace, lambda: 1.0 },
            reward: RewardRule::Velocity(emo_core::Task::Hopper),
            termination: TerminationRule::Task(emo_core::Task::Hopper),
        },
    };
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(5, &mut scratch).unwrap();
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    let report =
        evaluate(&Model::load(&bytes).unwrap(), emo_env::make("Hopper-v4").unwrap().as_mut(), 3, 0)
            .unwrap();
    assert!(report.lengths.iter().any(|&l| l < 1000), "a fall to check: {:?}", report.lengths);
    check_by_hand(&bytes, "Hopper-v4", 3, 0, None);
}
