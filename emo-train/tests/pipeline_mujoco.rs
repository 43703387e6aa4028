//! The SAC issue's commands on MuJoCo's HalfCheetah-v4 (MuJoCo is on in emo-train's default build, after
//! `scripts/setup-mujoco.sh`): a collected dataset's `infos/qpos`, `infos/qvel` replay in the
//! simulator to the recorded steps; the pipeline, on it, trains a model and a policy in the
//! halfcheetah pessimistic MDP (known reward, the task's termination), evaluates `agent.emo`
//! in MuJoCo, and the file's policy drives the cheetah.
#![cfg(feature = "mujoco")]
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use std::path::Path;
use std::process::Command;

use emo_train::dataset::{Dataset, LoadOptions};

fn run(c: &mut Command) -> String {
    let out = c.env("RAYON_NUM_THREADS", "1").output().unwrap();
    let text =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{c:?} failed:\n{text}");
    text
}

/// Runs `c`, which must fail; returns its stderr.
fn refused(c: &mut Command) -> String {
    let out = c.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{c:?} ran: {err}");
    err
}

#[test]
fn the_pipeline_on_collected_halfcheetah_data() {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pipeline-mujoco");
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let data = d.join("halfcheetah-random-3k.hdf5");
    run(Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args([
            "collect",
            "--quiet",
            "--env",
            "HalfCheetah-v4",
            "--kind",
            "random",
            "--size",
            "3000",
            "--out",
        ])
        .arg(&data));

    // The rows replay: the simulator put in row i's state and given its action lands on its
    // next observation with its reward.
    let ds = Dataset::load(&data, &LoadOptions::default()).unwrap();
    assert_eq!((ds.len(), ds.obs_dim, ds.act_dim), (3000, 17, 6));
    let (qpos, qvel) = (ds.qpos.clone().unwrap(), ds.qvel.clone().unwrap());
    assert_eq!((qpos.0, qvel.0), (9, 9));
    let mut env = emo_env::make("HalfCheetah-v4").unwrap();
    for i in (0..ds.len()).step_by(97) {
        env.set_state(&qpos.1[i * 9..(i + 1) * 9], &qvel.1[i * 9..(i + 1) * 9]).unwrap();
        let step = env.step(&ds.act(i).iter().map(|&a| f64::from(a)).collect::<Vec<_>>()).unwrap();
        assert!((step.reward as f32 - ds.rewards[i]).abs() < 1e-5, "row {i}: reward");
        for (a, b) in step.obs.iter().zip(ds.next_obs(i)) {
            assert!((*a as f32 - b).abs() < 1e-5, "row {i}: next obs");
        }
    }

    let cfg = d.join("tiny.toml");
    std::fs::write(
        &cfg,
        "[warm_up]\nmax_epochs = 4\n[regularise]\niterations = 60\nrollout_starts = 300\nrefresh_every = 30\nlog_every = 30\n\
         [sac]\nhidden = [64, 64]\nbatch_size = 128\n[policy]\nepochs = 2\nsteps_per_epoch = 200\nrollout_every = 200\nrollout_starts = 500\neval_episodes = 1\nscore_last = 2\n[diagnostics]\nsamples = 300\n",
    )
    .unwrap();
    let out = d.join("run");
    // Not --quiet, with stderr a pipe as under nohup or Slurm: no bar can draw there, so each
    // phase says in plain lines that it started and that it is done.
    let text = run(Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args(["pipeline", "--env", "HalfCheetah-v4", "--config"])
        .arg(&cfg)
        .arg("--dataset")
        .arg(&data)
        .arg("--out")
        .arg(&out));
    assert!(text.contains("emo: score"), "{text}");
    for line in [
        "warm-up (epochs): started, 4 to do",
        "regularise (steps): started, 60 to do",
        "regularise (steps): done, 60 in ",
        "policy (SAC updates): started, 400 to do",
        "policy (SAC updates): done, 400 in ",
    ] {
        assert!(text.contains(line), "no {line:?} in:\n{text}");
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    // The preset came from the file name: halfcheetah-random, known reward, lambda 0.5.
    assert!((report["lambda"].as_f64().unwrap() - 0.5).abs() < 1e-6, "{}", report["lambda"]);
    assert!(report["config"].as_str().unwrap().contains("task = \"halfcheetah\""));
    // A 1000-step HalfCheetah episode in MuJoCo, scored on D4RL's scale.
    assert_eq!(report["final_eval"]["lengths"][0], 1000);
    // The score is D4RL's of the returns: 100 (R - random) / (expert - random), halfcheetah's
    // references -280.178953 and 12135.0 (D4RL's infos.py).
    let fe = &report["final_eval"];
    let returns: Vec<f64> =
        fe["returns"].as_array().unwrap().iter().map(|r| r.as_f64().unwrap()).collect();
    let mean = returns.iter().sum::<f64>() / returns.len() as f64;
    let score = 100.0 * (mean + 280.178953) / (12135.0 + 280.178953);
    let reported = fe["score_mean"].as_f64().unwrap();
    assert!((reported - score).abs() < 1e-9, "score {reported}, from the returns {score}");
    let bytes = std::fs::read(out.join("agent.emo")).unwrap();
    let agent = emo_core::Model::load(&bytes).unwrap();
    assert_eq!(
        agent.file().rules.termination,
        emo_core::format::TerminationRule::Task(emo_core::Task::HalfCheetah)
    );
    // The file's policy moves the cheetah: its actions are not constant, and the root moves.
    let mut obs = env.reset(Some(3)).unwrap();
    let x0 = env.state().0[0];
    let mut actions = Vec::new();
    let mut action = [0.0f32; 6];
    for _ in 0..100 {
        let s: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        agent.act(&s, &mut action).unwrap();
        actions.push(action);
        obs = env.step(&action.iter().map(|&a| f64::from(a)).collect::<Vec<_>>()).unwrap().obs;
    }
    assert!(
        actions.iter().any(|a| a != &actions[0]),
        "the policy answers one action to every state"
    );
    assert!((env.state().0[0] - x0).abs() > 1e-3, "the cheetah did not move");

    // The agent is halfcheetah's: `eval` refuses it in Walker2d-v4 (the same shapes, obs 17 and
    // act 6) by its rules' task, and runs it in HalfCheetah-v4.
    let e =
        emo_train::evaluate_file(&out.join("agent.emo"), "Walker2d-v4", 1, 0, false).unwrap_err();
    assert!(matches!(e, emo_train::EvalError::WrongTask { .. }), "{e}");
    assert!(
        e.to_string().ends_with("its rules were made for halfcheetah, but Walker2d-v4 is walker2d"),
        "{e}"
    );
    assert!(emo_train::evaluate_file(&out.join("agent.emo"), "HalfCheetah-v4", 1, 0, false).is_ok());

    // `collect` will not write HalfCheetah rows under a walker2d name in the first place.
    let collect_random = |env: &str, out: &Path| {
        refused(
            Command::new(env!("CARGO_BIN_EXE_emo-train"))
                .args(["collect", "--quiet", "--env", env, "--kind", "random"])
                .args(["--size", "100", "--out"])
                .arg(out),
        )
    };
    let misnamed = d.join("walker2d-random-100.hdf5");
    let err = collect_random("HalfCheetah-v4", &misnamed);
    assert!(err.contains("file name is walker2d's") && err.contains("halfcheetah"), "{err}");
    assert!(!misnamed.exists());
    // Refused before anything is written: no curve beside it, no folder for a misspelt env.
    assert!(
        !d.join("walker2d-random-100.hdf5.metrics.jsonl").exists(),
        "a refused collect began a curve"
    );
    // Nor without an HDF5 extension: its log and checkpoint would be a `model --out
    // halfcheetah-random-100.emo`'s (`halfcheetah-random-100.metrics.jsonl`).
    let bare = d.join("halfcheetah-random-100");
    let err = collect_random("HalfCheetah-v4", &bare);
    assert!(err.contains("halfcheetah-random-100") && err.contains(".hdf5 or .h5"), "{err}");
    assert!(!bare.exists() && !d.join("halfcheetah-random-100.metrics.jsonl").exists());
    let err = collect_random("HalfCheeta-v4", &d.join("typo/halfcheetah-random-100.hdf5"));
    assert!(err.contains("\"HalfCheeta-v4\"") && err.contains("known"), "{err}");
    assert!(!d.join("typo").exists(), "a refused collect made its folder");

    // The same rows under a walker2d name take walker2d's preset: with --env HalfCheetah-v4 the
    // pipeline refuses before any training, naming the file and both tasks.
    let walker = d.join("walker2d-random-3k.hdf5");
    std::fs::copy(&data, &walker).unwrap();
    let wrong = d.join("wrong");
    let err = refused(
        Command::new(env!("CARGO_BIN_EXE_emo-train"))
            .args(["pipeline", "--quiet", "--env", "HalfCheetah-v4", "--config"])
            .arg(&cfg)
            .arg("--dataset")
            .arg(&walker)
            .arg("--out")
            .arg(&wrong),
    );
    assert!(
        err.contains("walker2d-random-3k.hdf5")
            && err.contains("mdp.task")
            && err.contains("made for walker2d, but HalfCheetah-v4 is halfcheetah"),
        "{err}"
    );
    assert!(!wrong.exists(), "refused before anything is written, the folder included");
}

/// `emo-train policy` with a model whose rules are walker2d's, on halfcheetah rows in
/// HalfCheetah-v4 (the same shapes): refused before any SAC update, naming both tasks.
#[test]
fn a_model_of_another_task_is_refused_by_the_policy_stage() {
    use emo_core::random::RandomSpec;
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("policy-wrong-task");
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let spec = RandomSpec { policy_hidden: None, ..RandomSpec::walker2d() };
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(2, &mut scratch).unwrap();
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    let model = d.join("walker-model.emo");
    std::fs::write(&model, &bytes).unwrap();
    let data = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/halfcheetah-random-4k-f64.hdf5");
    // Beside an earlier run's agent, whose curve and config a refused run must leave alone (a
    // new run truncates the curve), and into a folder that does not exist yet.
    let earlier = d.join("earlier");
    std::fs::create_dir_all(&earlier).unwrap();
    let kept = [("agent.metrics.jsonl", "{\"epoch\": 1}\n"), ("agent.config.toml", "seed = 7\n")];
    for (name, text) in kept {
        std::fs::write(earlier.join(name), text).unwrap();
    }
    for agent in [earlier.join("agent.emo"), d.join("fresh/agent.emo")] {
        let err = refused(
            Command::new(env!("CARGO_BIN_EXE_emo-train"))
                .args(["policy", "--quiet", "--env", "HalfCheetah-v4", "--model"])
                .arg(&model)
                .arg("--dataset")
                .arg(&data)
                .arg("--out")
                .arg(&agent),
        );
        assert!(
            err.contains(
                "the model's rules were made for walker2d, but HalfCheetah-v4 is halfcheetah"
            ),
            "{err}"
        );
        assert!(!agent.exists());
    }
    for (name, text) in kept {
        assert_eq!(std::fs::read_to_string(earlier.join(name)).unwrap(), text, "{name} changed");
    }
    assert!(!d.join("fresh").exists(), "a refused policy run made its folder");
}
