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
    let text = run(Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args(["pipeline", "--quiet", "--env", "HalfCheetah-v4", "--config"])
        .arg(&cfg)
        .arg("--dataset")
        .arg(&data)
        .arg("--out")
        .arg(&out));
    assert!(text.contains("emo: score"), "{text}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    // The preset came from the file name: halfcheetah-random, known reward, lambda 0.5.
    assert!((report["lambda"].as_f64().unwrap() - 0.5).abs() < 1e-6, "{}", report["lambda"]);
    assert!(report["config"].as_str().unwrap().contains("task = \"halfcheetah\""));
    // A 1000-step HalfCheetah episode in MuJoCo, scored on D4RL's scale.
    assert_eq!(report["final_eval"]["lengths"][0], 1000);
    assert!(report["final_eval"]["score_mean"].as_f64().is_some());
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
}
