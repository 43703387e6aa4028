//! The commands of the SAC issue end to end, on Pendulum-v1 (pure Rust, so these run without
//! MuJoCo): `collect` writes D4RL files that our reader and h5py read alike and whose
//! simulator states replay to the recorded steps; `pipeline` runs every method and writes its
//! outputs; `policy` and `collect` killed with SIGKILL resume to what an uninterrupted run
//! writes.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use emo_train::dataset::{Dataset, LoadOptions};

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pipeline-tests").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn emo_train() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_emo-train"));
    c.env("RAYON_NUM_THREADS", "1");
    c
}

fn run(c: &mut Command) -> String {
    let out = c.output().unwrap();
    let text =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{c:?} failed:\n{text}");
    text
}

/// Small SAC settings that learn Pendulum in seconds.
const SAC: &str = "[sac]\nhidden = [64, 64]\nbatch_size = 128\nactor_lr = 1e-3\ncritic_lr = 1e-3\nalpha_lr = 1e-3\n";

/// A whole pipeline in seconds.
fn tiny_config(d: &Path) -> PathBuf {
    let cfg = d.join("tiny.toml");
    std::fs::write(
        &cfg,
        format!(
            "{SAC}[warm_up]\nmax_epochs = 5\n[regularise]\niterations = 60\nrollout_starts = 200\nrefresh_every = 30\nlog_every = 30\n\
             [policy]\nepochs = 4\nsteps_per_epoch = 150\nrollout_every = 150\nrollout_starts = 300\neval_episodes = 2\nscore_last = 2\ncheckpoint_every = 1\n\
             [informed]\nrounds = 2\nmodel_steps = 30\npolicy_epochs = 1\n[ensemble]\nmembers = 3\nelites = 2\nlambda = 0.7\n[diagnostics]\nsamples = 200\n"
        ),
    )
    .unwrap();
    cfg
}

/// 3,000 random Pendulum rows, made once for the tests that need a dataset.
fn pendulum_random() -> &'static Path {
    static FILE: OnceLock<PathBuf> = OnceLock::new();
    FILE.get_or_init(|| {
        let d = dir("data");
        let file = d.join("pendulum-random.hdf5");
        run(emo_train()
            .args([
                "collect",
                "--quiet",
                "--env",
                "Pendulum-v1",
                "--kind",
                "random",
                "--size",
                "3000",
                "--seed",
                "4",
                "--out",
            ])
            .arg(&file));
        file
    })
}

#[test]
fn collected_files_read_back_with_h5py_and_replay_in_the_simulator() {
    let file = pendulum_random();
    let ds = Dataset::load(file, &LoadOptions::default()).unwrap();
    assert_eq!((ds.len(), ds.obs_dim, ds.act_dim), (3000, 3, 1));
    // Pendulum's time limit is 200 steps: 15 whole episodes, each ended by a timeout.
    let ends: Vec<usize> =
        ds.timeouts.iter().enumerate().filter(|(_, &t)| t).map(|(i, _)| i).collect();
    assert_eq!(ends, (1..=15).map(|k| 200 * k - 1).collect::<Vec<_>>());
    assert!(ds.terminals.iter().all(|&t| !t));
    assert!(ds.actions.iter().all(|&a| (-2.0..=2.0).contains(&a)));
    // infos/qpos and infos/qvel are the state before each step: replaying them gives the
    // recorded next observation and reward.
    let (qpos, qvel) = (ds.qpos.clone().unwrap(), ds.qvel.clone().unwrap());
    let mut env = emo_env::make("Pendulum-v1").unwrap();
    for i in (0..ds.len()).step_by(37) {
        let obs = env.set_state(&qpos.1[i..i + 1], &qvel.1[i..i + 1]).unwrap();
        for (a, b) in obs.iter().zip(ds.obs(i)) {
            assert!((*a as f32 - b).abs() < 1e-6, "row {i}: obs");
        }
        let step = env.step(&[f64::from(ds.act(i)[0])]).unwrap();
        assert!((step.reward as f32 - ds.rewards[i]).abs() < 1e-5, "row {i}: reward");
        for (a, b) in step.obs.iter().zip(ds.next_obs(i)) {
            assert!((*a as f32 - b).abs() < 1e-6, "row {i}: next obs");
        }
    }
    // h5py (Python's HDF5 bindings, on libhdf5) reads the same arrays.
    let script = r#"
import sys, h5py, numpy as np
f = h5py.File(sys.argv[1], "r")
for k in ["observations", "next_observations", "actions", "rewards", "terminals", "timeouts", "infos/qpos", "infos/qvel"]:
    a = np.asarray(f[k])
    print(k, a.dtype, "x".join(map(str, a.shape)), repr(float(np.asarray(a, dtype=np.float64).sum())))
"#;
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(file)
        .output()
        .expect("python3 is needed (with h5py: .ci/run installs it)");
    assert!(
        out.status.success(),
        "h5py could not read {}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let sum32 = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>();
    let count = |v: &[bool]| v.iter().filter(|&&x| x).count() as f64;
    let want = [
        ("observations", "float32", "3000x3", sum32(&ds.observations)),
        ("next_observations", "float32", "3000x3", sum32(&ds.next_observations)),
        ("actions", "float32", "3000x1", sum32(&ds.actions)),
        ("rewards", "float32", "3000", sum32(&ds.rewards)),
        ("terminals", "bool", "3000", count(&ds.terminals)),
        ("timeouts", "bool", "3000", count(&ds.timeouts)),
        ("infos/qpos", "float64", "3000x1", qpos.1.iter().sum()),
        ("infos/qvel", "float64", "3000x1", qvel.1.iter().sum()),
    ];
    for (line, (key, dtype, shape, sum)) in text.lines().zip(want) {
        let parts: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(&parts[..3], &[key, dtype, shape], "{line}");
        let got: f64 = parts[3].parse().unwrap();
        assert!((got - sum).abs() <= 1e-6 * (1.0 + sum.abs()), "{key}: h5py sum {got}, ours {sum}");
    }
    assert_eq!(text.lines().count(), 8, "{text}");
}

#[test]
fn the_pipeline_runs_every_method_and_writes_its_report() {
    let d = dir("methods");
    let cfg = tiny_config(&d);
    let data = pendulum_random();
    let mut params = Vec::new();
    for method in ["emo", "nll", "nll-penalty", "emo-informed", "mopo"] {
        let out = d.join(method);
        let text = run(emo_train()
            .args(["pipeline", "--quiet", "--env", "Pendulum-v1", "--method", method, "--config"])
            .arg(&cfg)
            .arg("--dataset")
            .arg(data)
            .arg("--out")
            .arg(&out));
        assert!(text.contains(&format!("{method}: score")), "{text}");
        for f in [
            "agent.emo",
            "agent.curve.csv",
            "agent.curve.png",
            "agent.policy.json",
            "agent.eval.json",
            "report.json",
            "report.md",
            "config.toml",
            "metrics.jsonl",
        ] {
            assert!(out.join(f).is_file(), "{method}: {f} missing");
        }
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        assert_eq!(report["method"], method);
        let lambda = report["lambda"].as_f64().unwrap();
        let want = match method {
            "nll" => 0.0,
            "mopo" => 0.7,
            _ => 1.0,
        };
        assert!((lambda - want).abs() < 1e-6, "{method}: lambda {lambda}");
        assert_eq!(
            report["curve"].as_array().unwrap().len(),
            4,
            "{method}: one evaluation per epoch"
        );
        let csv = std::fs::read_to_string(out.join("agent.curve.csv")).unwrap();
        assert_eq!(csv.lines().count(), 5, "{method}: header + 4 rows");
        // The agent file holds the policy and the lambda it was trained under.
        let bytes = std::fs::read(out.join("agent.emo")).unwrap();
        let agent = emo_core::Model::load(&bytes).unwrap();
        assert!(agent.has_policy());
        assert!((f64::from(agent.file().rules.penalty.lambda) - want).abs() < 1e-6);
        // The final evaluation is emo-core's deterministic policy in the environment: the
        // written agent, run again by `eval` from the report's seed, gives the report's returns.
        let fe = &report["final_eval"];
        let (episodes, seed) = (fe["episodes"].as_u64().unwrap(), fe["seed"].as_u64().unwrap());
        let again = emo_train::eval::evaluate_file(
            &out.join("agent.emo"),
            "Pendulum-v1",
            episodes as usize,
            seed,
            false,
        )
        .unwrap();
        let reported: Vec<f64> =
            fe["returns"].as_array().unwrap().iter().map(|r| r.as_f64().unwrap()).collect();
        assert_eq!(again.returns, reported, "{method}");
        assert_eq!(fe["return_mean"].as_f64().unwrap(), again.return_mean, "{method}");
        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(
            md.contains("score (mean of the last 2 evaluations)") && md.contains("## Config"),
            "{md}"
        );
        // The throughput counts this run's work: every update, every round's rows, every
        // evaluation episode (the first of 4 rounds of b = 300, h = 5 is at most 1,500 rows).
        let t = &report["throughput"];
        assert_eq!(t["updates"], report["updates"], "{method}");
        assert_eq!(t["eval_episodes"], 4 * 2, "{method}");
        let rows = t["rollout_rows"].as_u64().unwrap();
        assert!(rows > 0 && rows <= 4 * 300 * 5 + 300 * 5, "{method}: {rows} rows");
        assert!(
            t["update_seconds"].as_f64().unwrap() > 0.0 && md.contains("SAC updates/s"),
            "{method}"
        );
        // The model stage's rates count this process's steps: all of them in a fresh run.
        // 4 evaluations, the score over the last 2: the best 2 consecutive are at least as good.
        let best = &report["best_window"];
        assert_eq!(best["len"], 2, "{method}");
        assert!(best["mean"].as_f64().unwrap() >= report["score"].as_f64().unwrap(), "{method}");
        assert!(md.contains("best 2 consecutive evaluations"), "{method}");
        assert_eq!(report["model_report"].is_object(), method != "mopo", "{method}");
        if let Some(m) = report["model_report"].as_object() {
            assert_eq!(m["warm_up"]["rate"]["steps"], m["warm_up"]["steps"], "{method}");
            assert_eq!(m["regularise"]["rate"]["steps"], m["regularise"]["iterations"], "{method}");
            assert!(m["warm_up"]["rate"]["seconds"].as_f64().unwrap() > 0.0, "{method}");
            assert!(md.contains("model stage (this process) | warm-up "), "{method}");
        }
        params.push((method, report["model_parameters"].as_u64().unwrap()));
    }
    // The curves side by side, and a file without a curve refused by name.
    let png = d.join("curves.png");
    let reports: Vec<PathBuf> =
        ["emo", "nll", "mopo"].iter().map(|m| d.join(m).join("report.json")).collect();
    run(emo_train().arg("curves").args(&reports).arg("--out").arg(&png));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // The OfflineRL-Kit MOPO runner's summary goes in the same figure (the fields its JSON
    // has: a score after each epoch).
    let kit = d.join("halfcheetah-medium_seed1.json");
    std::fs::write(
        &kit,
        r#"{"complete": true, "step_per_epoch": 150, "per_epoch_normalized_score_x100": [1.5, 2.5, 3.0, 2.0]}"#,
    )
    .unwrap();
    std::fs::remove_file(&png).unwrap();
    run(emo_train().arg("curves").args(&reports).arg(&kit).arg("--out").arg(&png));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    let out = emo_train()
        .arg("curves")
        .arg(d.join("emo/config.toml"))
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("config.toml"));
    // A dataset of another environment is refused before any training.
    let wrong = d.join("wrong-env");
    let out = emo_train()
        .args(["pipeline", "--quiet", "--env", "Pendulum-v1", "--dataset"])
        .arg(format!("{}/../../shared/data/hopper-random-5k.hdf5", env!("CARGO_MANIFEST_DIR")))
        .arg("--out")
        .arg(&wrong)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("hopper-random-5k.hdf5") && err.contains("Pendulum-v1 has obs 3 act 1"),
        "{err}"
    );
    assert!(!wrong.join("model.emo").exists());
    // MOPO's ensemble counts every member: three networks of EMO's size.
    assert_eq!(params[4].1, 3 * params[0].1, "{params:?}");
    // nll and emo-informed start from the same warm-up network as emo (same seed, same split;
    // the files' provenance differs: their configs skip the regularisation).
    let read = |p: PathBuf| std::fs::read(p).unwrap();
    let warm = |m: &str| read(d.join(m).join("model.warm-up.emo"));
    let (emo, nll, informed) = (warm("emo"), warm("nll"), warm("emo-informed"));
    let dynamics = |b: &[u8]| {
        format!(
            "{:?}",
            emo_core::Model::load(b).unwrap().file().dynamics.mean_head.weight.as_bytes()
        )
    };
    assert_eq!(dynamics(&emo), dynamics(&nll));
    assert_eq!(dynamics(&emo), dynamics(&informed));
    let trained = read(d.join("emo-informed/model.informed.emo"));
    assert_ne!(dynamics(&trained), dynamics(&informed), "algorithm 4 trained the model");
}

/// Starts `cmd`, kills it (SIGKILL) once `checkpoint` holds `marker`, and checks it was killed
/// before it finished.
fn kill_after_checkpoint(mut cmd: Command, checkpoint: &Path, marker: &str, result: &Path) {
    let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        if std::fs::read_to_string(checkpoint).is_ok_and(|t| t.contains(marker)) {
            break;
        }
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it could be killed");
        assert!(Instant::now() < deadline, "no checkpoint seen");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!result.exists(), "killed before the output was written");
}

#[test]
fn a_killed_policy_run_resumes_to_the_same_agent() {
    let d = dir("policy-resume");
    let cfg = tiny_config(&d);
    let data = pendulum_random();
    let model = d.join("model.emo");
    run(emo_train()
        .args(["model", "--quiet", "--config"])
        .arg(&cfg)
        .arg("--dataset")
        .arg(data)
        .arg("--out")
        .arg(&model));
    let policy = |out: &Path, resume: bool| {
        let mut c = emo_train();
        c.args(["policy", "--quiet", "--env", "Pendulum-v1", "--config"])
            .arg(&cfg)
            .arg("--dataset")
            .arg(data)
            .arg("--model")
            .arg(&model)
            .arg("--out")
            .arg(out);
        if resume {
            c.arg("--resume");
        }
        c
    };
    let reference = d.join("ref.emo");
    run(&mut policy(&reference, false));
    assert!(!d.join("ref.checkpoint.json").exists(), "a finished run removes its checkpoint");
    let out = d.join("killed.emo");
    kill_after_checkpoint(
        policy(&out, false),
        &d.join("killed.checkpoint.json"),
        "\"epoch\":2",
        &out,
    );
    // Resumed in another MDP (another lambda over the same model file): refused, with what
    // differs, and the checkpoint left for the right resume.
    let other = policy(&out, true).args(["--lambda", "0.3"]).output().unwrap();
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(!other.status.success() && err.contains("belongs to another run"), "{err}");
    assert!(err.contains("rules"), "the refusal names the MDP's rules: {err}");
    let text = run(&mut policy(&out, true));
    assert!(
        text.contains("resumed policy learning after epoch 2"),
        "it resumed, and there: {text}"
    );
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(&reference).unwrap(),
        "the resumed run's agent differs"
    );
    let curve = |p: &str| std::fs::read_to_string(d.join(p)).unwrap();
    assert_eq!(curve("killed.curve.csv"), curve("ref.curve.csv"));
    // The metrics log too: what the killed run logged after its checkpoint was cut off, not
    // logged twice.
    assert_eq!(curve("killed.metrics.jsonl"), curve("ref.metrics.jsonl"));
}

#[test]
fn a_killed_collect_run_resumes_to_the_same_dataset() {
    let d = dir("collect-resume");
    let cfg = d.join("sac.toml");
    std::fs::write(&cfg, SAC).unwrap();
    // medium-replay: SAC until the deterministic policy returns -900, all its transitions.
    let collect = |out: &Path, resume: bool| {
        let mut c = emo_train();
        c.args([
            "collect",
            "--quiet",
            "--env",
            "Pendulum-v1",
            "--kind",
            "medium-replay",
            "--size",
            "100000",
            "--medium-return",
            "-900",
            "--train-steps",
            "8000",
            "--config",
        ])
        .arg(&cfg)
        .arg("--out")
        .arg(out);
        if resume {
            c.arg("--resume");
        }
        c
    };
    let reference = d.join("ref.hdf5");
    let text = run(&mut collect(&reference, false));
    assert!(text.contains("medium policy at step"), "{text}");
    let out = d.join("killed.hdf5");
    // The first checkpoint comes after 10 episodes (2,000 steps): before the -900 is reached.
    kill_after_checkpoint(
        collect(&out, false),
        &d.join("killed.hdf5.checkpoint.json"),
        "\"episode\":10",
        &out,
    );
    // Its log as an emo-train before named it (by the stem, a `model --out killed.emo`'s
    // name): the resume moves it to the collection's own name and continues it there.
    let stem_named = d.join("killed.metrics.jsonl");
    std::fs::rename(d.join("killed.hdf5.metrics.jsonl"), &stem_named).unwrap();
    let text = run(&mut collect(&out, true));
    assert!(text.contains("resumed at step 2000 (episode 10)"), "it resumed, and there: {text}");
    assert!(!stem_named.exists(), "the stem-named log was left for a model's");
    let log = |p: &str| std::fs::read_to_string(d.join(p)).unwrap();
    assert_eq!(
        log("killed.hdf5.metrics.jsonl"),
        log("ref.hdf5.metrics.jsonl"),
        "the resumed collection's log differs from an uninterrupted one's"
    );
    assert_eq!(log("killed.hdf5.sac-curve.csv"), log("ref.hdf5.sac-curve.csv"));
    let (a, b) = (
        Dataset::load(&reference, &LoadOptions::default()).unwrap(),
        Dataset::load(&out, &LoadOptions::default()).unwrap(),
    );
    assert!(a.len() > 2000, "{} rows", a.len());
    assert_eq!(
        (a.observations, a.actions, a.rewards, a.timeouts, a.qpos),
        (b.observations, b.actions, b.rewards, b.timeouts, b.qpos)
    );
    // A write that fails (here: the output's name is taken by a folder) leaves the SAC run's
    // checkpoint, so the same command resumes it instead of training the SAC again.
    let blocked = d.join("blocked.hdf5");
    std::fs::create_dir_all(blocked.join("in-the-way")).unwrap();
    let short = |resume: bool| {
        let mut c = emo_train();
        c.args(["collect", "--quiet", "--env", "Pendulum-v1", "--kind", "medium-replay"])
            .args(["--size", "1000", "--medium-return", "0", "--train-steps", "2200", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&blocked);
        if resume {
            c.arg("--resume");
        }
        c
    };
    let out = short(false).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("blocked.hdf5"), "{err}");
    assert!(
        d.join("blocked.hdf5.checkpoint.json").exists(),
        "the SAC run's checkpoint was removed"
    );
    std::fs::remove_dir_all(&blocked).unwrap();
    let text = run(&mut short(true));
    assert!(text.contains("resumed at step 2000 (episode 10)"), "{text}");
    assert_eq!(Dataset::load(&blocked, &LoadOptions::default()).unwrap().len(), 1000);
    assert!(!d.join("blocked.hdf5.checkpoint.json").exists(), "kept after the file was written");
}

#[test]
fn a_resumed_mopo_run_keeps_its_finished_members_and_only_those() {
    let d = dir("mopo-resume");
    // Members trained one by one (the default rule; the mopo preset's joint rule has its own
    // test below): each finished member is a file a resume keeps.
    let tiny = std::fs::read_to_string(tiny_config(&d)).unwrap();
    let cfg = d.join("member.toml");
    std::fs::write(&cfg, tiny.replace("[ensemble]\n", "[ensemble]\nstopping = \"member\"\n"))
        .unwrap();
    let data = pendulum_random();
    let out = d.join("run");
    let pipeline = |extra: &[&str]| {
        let mut c = emo_train();
        c.args(["pipeline", "--env", "Pendulum-v1", "--method", "mopo", "--config"])
            .arg(&cfg)
            .arg("--dataset")
            .arg(data)
            .arg("--out")
            .arg(&out)
            .args(extra);
        c
    };
    run(&mut pipeline(&["--quiet"]));
    let member = |k: usize| std::fs::read(out.join(format!("ensemble/member-{k}.emo"))).unwrap();
    let (m1, m2) = (member(1), member(2));
    // As if killed while training member 2 (its files not yet written).
    for f in ["ensemble/member-2.emo", "ensemble/member-2.json", "agent.emo", "agent.policy.json"] {
        std::fs::remove_file(out.join(f)).unwrap();
    }
    let text = run(&mut pipeline(&["--resume"]));
    assert!(
        text.contains("member 0: kept")
            && text.contains("member 1: kept")
            && !text.contains("member 2: kept"),
        "{text}"
    );
    assert_eq!(
        (member(1), member(2)),
        (m1.clone(), m2.clone()),
        "member 2 is trained again to the same bytes"
    );
    // Another member's file in member 1's place (copied over, or left from another run): its
    // report describes another network (its holdout MSE picks the elites), so it is trained
    // again, not kept.
    std::fs::copy(out.join("ensemble/member-0.emo"), out.join("ensemble/member-1.emo")).unwrap();
    std::fs::remove_file(out.join("agent.emo")).unwrap();
    let text = run(&mut pipeline(&["--resume"]));
    assert!(text.contains("member 0: kept") && !text.contains("member 1: kept"), "{text}");
    assert_eq!(member(1), m1, "member 1 is trained again to its own bytes");
    // The penalty's kind is not part of a member's recipe (training does not depend on it):
    // the members are kept, and the policy learns with, and the agent carries, the config's
    // rules, not those written in the kept members' files.
    let rules = |f: &Path| {
        let text = run(emo_train().arg("inspect").arg(f));
        text.lines().find(|l| l.starts_with("rules:")).unwrap().to_string()
    };
    assert!(rules(&out.join("agent.emo")).contains("Trace"), "{}", rules(&out.join("agent.emo")));
    let det = d.join("member-det.toml");
    std::fs::write(&det, std::fs::read_to_string(&cfg).unwrap() + "[mdp]\npenalty = \"det\"\n")
        .unwrap();
    for f in ["agent.emo", "agent.policy.json"] {
        std::fs::remove_file(out.join(f)).unwrap();
    }
    let mut c = emo_train();
    c.args(["pipeline", "--env", "Pendulum-v1", "--method", "mopo", "--resume", "--config"])
        .arg(&det)
        .arg("--dataset")
        .arg(data)
        .arg("--out")
        .arg(&out);
    let text = run(&mut c);
    assert!(text.contains("member 2: kept"), "{text}");
    let (agent, member_file) =
        (rules(&out.join("agent.emo")), rules(&out.join("ensemble/member-0.emo")));
    assert!(agent.contains("Det") && member_file.contains("Trace"), "{agent} / {member_file}");
    // Another seed is another recipe: nothing is kept.
    std::fs::remove_file(out.join("agent.emo")).unwrap();
    let text = run(&mut pipeline(&["--resume", "--seed", "5"]));
    assert!(!text.contains("kept from the earlier run (holdout"), "{text}");
    assert_ne!(member(2), m2);
    // A finished run resumed keeps both stages and writes the same report's scores again.
    let before: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let text = run(&mut pipeline(&["--resume", "--seed", "5"]));
    assert!(text.contains("policy stage: kept from the earlier run"), "{text}");
    let after: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(
        (&before["score"], &before["curve"], &before["final_eval"]),
        (&after["score"], &after["curve"], &after["final_eval"])
    );
}

#[test]
fn a_jointly_trained_ensemble_killed_in_its_warm_up_resumes_to_the_same_members() {
    let d = dir("mopo-joint");
    let tiny = std::fs::read_to_string(tiny_config(&d)).unwrap();
    // Eight epochs exactly (no member could stop it early), three members together.
    let cfg = d.join("joint.toml");
    std::fs::write(
        &cfg,
        tiny.replace("[warm_up]\nmax_epochs = 5\n", "[warm_up]\nmax_epochs = 8\npatience = 100\n")
            .replace("[ensemble]\n", "[ensemble]\nstopping = \"joint\"\n"),
    )
    .unwrap();
    let data = pendulum_random();
    let pipeline_with = |config: &Path, out: &Path, extra: &[&str]| {
        let mut c = emo_train();
        c.args(["pipeline", "--env", "Pendulum-v1", "--method", "mopo", "--quiet", "--config"])
            .arg(config)
            .arg("--dataset")
            .arg(data)
            .arg("--out")
            .arg(out)
            .args(extra);
        c
    };
    let pipeline = |out: &Path, extra: &[&str]| pipeline_with(&cfg, out, extra);
    let reference = d.join("ref");
    let text = run(&mut pipeline(&reference, &[]));
    assert!(text.contains("mopo: score"), "{text}");
    let member =
        |dir: &Path, k: usize| std::fs::read(dir.join(format!("ensemble/member-{k}.emo"))).unwrap();
    for k in 0..3 {
        let r: serde_json::Value = serde_json::from_slice(
            &std::fs::read(reference.join(format!("ensemble/member-{k}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(r["epochs"], 8, "members train for the ensemble's epochs");
    }
    assert!(
        !reference.join("ensemble/ensemble.checkpoint.json").exists(),
        "the checkpoint goes once the members are saved"
    );
    let metrics = std::fs::read_to_string(reference.join("metrics.jsonl")).unwrap();
    assert_eq!(metrics.matches("\"phase\":\"ensemble-warm-up\"").count(), 8);
    // Every record says how long its stage is (what `sweep --status` shows beside the count):
    // the ensemble's warm-up at most 8 epochs, the policy's 4.
    let records: Vec<serde_json::Value> =
        metrics.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let of = |phase: &str, key: &str| -> Vec<u64> {
        let seen = records.iter().filter(|r| r["phase"] == phase);
        seen.map(|r| r[key].as_u64().unwrap()).collect()
    };
    assert_eq!(of("ensemble-warm-up", "max_epochs"), [8; 8]);
    assert_eq!(of("policy", "epochs"), [4; 4]);

    let killed = d.join("killed");
    kill_after_checkpoint(
        pipeline(&killed, &[]),
        &killed.join("ensemble/ensemble.checkpoint.json"),
        "\"epochs\":3",
        &killed.join("ensemble/member-0.emo"),
    );
    run(&mut pipeline(&killed, &["--resume"]));
    for k in 0..3 {
        assert_eq!(member(&killed, k), member(&reference, k), "member {k}");
    }
    // A warm-up started with a smaller epoch cap continues under a larger one: the cap only
    // says where it stops, so the checkpoint is resumed, to the reference's members.
    let short = d.join("short.toml");
    std::fs::write(
        &short,
        std::fs::read_to_string(&cfg).unwrap().replace("max_epochs = 8", "max_epochs = 5"),
    )
    .unwrap();
    let extended = d.join("extended");
    let c = pipeline_with(&short, &extended, &[]);
    kill_after_checkpoint(
        c,
        &extended.join("ensemble/ensemble.checkpoint.json"),
        "\"epochs\":3",
        &extended.join("ensemble/member-0.emo"),
    );
    let text = run(&mut pipeline(&extended, &["--resume"]));
    assert!(text.contains("resumed the ensemble's warm-up after epoch"), "{text}");
    for k in 0..3 {
        assert_eq!(member(&extended, k), member(&reference, k), "member {k}, extended");
    }
    let resumed = std::fs::read_to_string(killed.join("metrics.jsonl")).unwrap();
    assert_eq!(
        resumed.matches("\"phase\":\"ensemble-warm-up\"").count(),
        8,
        "no epoch logged twice"
    );
    // Members 0 and 1 side by side on two threads, then member 2 with its batches split over
    // both: the same members.
    let two = d.join("two-threads.toml");
    std::fs::write(&two, format!("threads = 2\n{}", std::fs::read_to_string(&cfg).unwrap()))
        .unwrap();
    let parallel = d.join("parallel");
    run(&mut pipeline_with(&two, &parallel, &[]));
    // The files differ in the config they record (threads = 2); their networks must not.
    let weights = |bytes: &[u8]| -> Vec<f32> {
        let m = emo_core::Model::load(bytes).unwrap();
        let d = &m.file().dynamics;
        let mut w = Vec::new();
        for l in d.trunk.iter().chain([&d.mean_head, &d.log_var_head]) {
            w.extend(l.weight.iter());
            w.extend(l.bias.iter());
        }
        w.extend(d.log_var_min.iter());
        w.extend(d.log_var_max.iter());
        w
    };
    for k in 0..3 {
        let (a, b) = (weights(&member(&parallel, k)), weights(&member(&reference, k)));
        assert!(a == b, "member {k}: two threads trained another network");
    }
}

#[test]
fn a_finished_stage_made_for_another_run_is_not_kept() {
    let d = dir("stale");
    let cfg = tiny_config(&d);
    let data = pendulum_random();
    let out = d.join("run");
    let pipeline = |extra: &[&str]| {
        let mut c = emo_train();
        c.args(["pipeline", "--quiet", "--env", "Pendulum-v1", "--config"])
            .arg(&cfg)
            .arg("--dataset")
            .arg(data)
            .arg("--out")
            .arg(&out)
            .args(extra);
        c
    };
    run(&mut pipeline(&["--seed", "3"]));
    let refused = |extra: &[&str], stage: &str, what: &str| {
        let o = pipeline(extra).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{extra:?} was accepted: {err}");
        assert!(
            err.contains(&format!("the {stage} stage there was made with another"))
                && err.contains(what),
            "{extra:?}: {err}"
        );
    };
    // Another seed, or another method, needs another model: refused, not kept.
    refused(&["--resume", "--seed", "4"], "model", "model config");
    refused(&["--resume", "--seed", "3", "--method", "nll"], "model", "model config");
    // Another SAC setting keeps the model but not the policy.
    let sac = d.join("sac.toml");
    std::fs::write(
        &sac,
        std::fs::read_to_string(&cfg).unwrap().replace("epochs = 4", "epochs = 3"),
    )
    .unwrap();
    let o = emo_train()
        .args([
            "pipeline",
            "--quiet",
            "--env",
            "Pendulum-v1",
            "--seed",
            "3",
            "--resume",
            "--config",
        ])
        .arg(&sac)
        .arg("--dataset")
        .arg(data)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("model stage: kept from the earlier run"), "{err}");
    assert!(err.contains("the policy stage there was made with another config"), "{err}");
    // The same run resumed keeps both stages.
    let text = run(&mut pipeline(&["--resume", "--seed", "3"]));
    assert!(text.contains("model stage: kept") && text.contains("policy stage: kept"), "{text}");
    // Finished outputs without their stamp (a run killed after writing them, before the stamp):
    // nothing vouches for them, so the stage runs again (here from nothing: its checkpoint was
    // removed) and ends with the same agent, stamped.
    let agent = std::fs::read(out.join("agent.emo")).unwrap();
    std::fs::remove_file(out.join("agent.stamp.json")).unwrap();
    let text = run(&mut pipeline(&["--resume", "--seed", "3"]));
    assert!(text.contains("model stage: kept") && text.contains("without their stamp"), "{text}");
    assert!(!text.contains("policy stage: kept"), "{text}");
    assert_eq!(std::fs::read(out.join("agent.emo")).unwrap(), agent, "the same agent again");
    assert!(out.join("agent.stamp.json").exists() && out.join("report.json").exists());
}
