//! Algorithm 2 on the real fixtures: export parity with emo-core, the effect of the
//! regularisation on OOD uncertainty, determinism, the known-reward mode, the L2 gradient
//! option, and the `model` command's outputs.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use emo_core::format::{RewardRule, TerminationRule};
use emo_core::rng::uniform_open0;
use emo_core::{Model, Task};
use emo_train::config::{EntropyGradient, ModelConfig};
use emo_train::dataset::{Dataset, LoadOptions};
use emo_train::model::data::TrainingData;
use emo_train::model::export::{export, Provenance};
use emo_train::model::network::GaussianNet;
use emo_train::model::regularise::rollout_entropy;
use emo_train::model::train::{stream, train, Quiet};
use emo_train::model::warm_up::warm_up;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data").join(name)
}

fn load(name: &str) -> Dataset {
    Dataset::load(&fixture(name), &LoadOptions::default()).unwrap()
}

/// A short run of the paper's network.
fn quick(preset: &str) -> ModelConfig {
    let mut cfg = ModelConfig::preset(preset).unwrap();
    cfg.warm_up.max_epochs = 4;
    cfg.regularise.iterations = 60;
    cfg.regularise.rollout_starts = 500;
    cfg.regularise.refresh_every = 30;
    cfg.regularise.log_every = 30;
    cfg.diagnostics.samples = 200;
    cfg
}

#[test]
fn the_det_columns_of_the_diagnostics_are_the_det_penalty() {
    // Trained with the det penalty, u is sqrt(det Sigma): the report's two measures must agree,
    // on D and on the rollouts; with the trace penalty they must not.
    let ds = load("hopper-random-5k.hdf5");
    let mut cfg = quick("hopper-random");
    cfg.mdp.penalty = emo_core::format::PenaltyKind::Det;
    let trained = train(&ds, &cfg, &mut Quiet).unwrap();
    // The penalty itself, row by row, against sqrt(det Sigma) computed here in f64 from the
    // network's log-variances (the report's two columns share one function, so their
    // agreement alone would not show that either is the determinant).
    let model = Model::load(&trained.model).unwrap();
    let (d, out) = (model.obs_dim(), model.out_dim());
    let (mut next, mut var, mut mean, mut log_var) =
        (vec![0.0f32; d], vec![0.0f32; out], vec![0.0f32; out], vec![0.0f32; out]);
    let (mut lowest, mut highest) = (f64::INFINITY, 0.0f64);
    for i in 0..ds.len() {
        let step = model.predict(ds.obs(i), ds.act(i), &mut next, &mut var).unwrap();
        model.gaussian(ds.obs(i), ds.act(i), &mut mean, &mut log_var).unwrap();
        let sqrt_det = log_var.iter().map(|&lv| f64::from(lv).exp()).product::<f64>().sqrt();
        let u = f64::from(step.uncertainty);
        assert!(((u - sqrt_det) / sqrt_det).abs() < 1e-4, "row {i}: u {u}, sqrt(det) {sqrt_det}");
        (lowest, highest) = (lowest.min(sqrt_det), highest.max(sqrt_det));
    }
    let det = trained.report.diagnostics;
    // The report's mean over D's rows is a mean of such values.
    assert!((lowest..=highest).contains(&det.sqrt_det.data), "{lowest}..{highest}: {det:?}");
    for (u, sd) in [
        (det.mean_u_data, det.sqrt_det.data),
        (det.mean_u_rollouts_h2, det.sqrt_det.rollouts_h2),
        (det.mean_u_rollouts_h5, det.sqrt_det.rollouts_h5),
    ] {
        assert!(sd > 0.0 && ((u - sd) / sd).abs() < 1e-3, "u {u} against sqrt(det) {sd}");
    }
    cfg.mdp.penalty = emo_core::format::PenaltyKind::Trace;
    let trace = train(&ds, &cfg, &mut Quiet).unwrap().report.diagnostics;
    assert!(
        (trace.sqrt_det.data - det.sqrt_det.data).abs() < 1e-6 * det.sqrt_det.data.abs().max(1e-30)
    );
    assert!((trace.mean_u_data - trace.sqrt_det.data).abs() > 1e-3 * trace.mean_u_data);
}

#[test]
fn exported_model_predicts_what_the_candle_network_does_in_and_far_out_of_the_data() {
    let ds = load("halfcheetah-random-4k-f64.hdf5");
    let cfg = quick("halfcheetah-random");
    let data = TrainingData::new(&ds, Some(Task::HalfCheetah), 0.2, 1000, &mut stream(1, 2));
    let dev = Device::Cpu;
    let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &dev).unwrap();
    warm_up(&net, &data, &cfg, &mut stream(1, 3), &mut Quiet, None, None).unwrap();
    let bytes = export(&net, &cfg, &Provenance::of(&ds, &cfg)).unwrap();
    let model = Model::load(&bytes).unwrap();
    assert_eq!(model.file().rules.reward, RewardRule::Velocity(Task::HalfCheetah));
    assert_eq!(model.file().rules.termination, TerminationRule::Task(Task::HalfCheetah));
    assert_eq!(model.file().provenance.dataset, "halfcheetah-random-4k-f64.hdf5");
    assert_eq!(model.file().provenance.dataset_sha256, ds.sha256);

    // 500 rows of the data and 500 rows 10 standard deviations away from them.
    let in_dim = data.in_dim();
    let mut x: Vec<f32> = data.inputs[..500 * in_dim].to_vec();
    let mut rng = emo_core::SplitMix64::new(9);
    for r in 0..500 {
        for k in 0..in_dim {
            let z = 2.0 * emo_core::rng::uniform_open0(&mut rng) - 1.0;
            x.push(data.inputs[r * in_dim + k] + 10.0 * z * data.input_std[k]);
        }
    }
    let (mean, lv) = net.forward(&Tensor::from_slice(&x, (1000, in_dim), &dev).unwrap()).unwrap();
    let (mean, lv) = (mean.to_vec2::<f32>().unwrap(), lv.to_vec2::<f32>().unwrap());
    let out = data.out_dim();
    let (mut m, mut l) = (vec![0.0f32; out], vec![0.0f32; out]);
    let mut worst = 0.0f32;
    for r in 0..1000 {
        let row = &x[r * in_dim..(r + 1) * in_dim];
        model.gaussian(&row[..data.obs_dim], &row[data.obs_dim..], &mut m, &mut l).unwrap();
        for k in 0..out {
            worst = worst.max((m[k] - mean[r][k]).abs()).max((l[k] - lv[r][k]).abs());
        }
    }
    eprintln!("max abs difference emo-core vs candle: {worst:.2e}");
    assert!(worst <= 1e-4, "max abs difference {worst}");
}

/// A narrow behaviour policy: the hopper fixture's actions scaled into [-0.2, 0.2], so the
/// uniform exploration policy's rollouts leave the data at their first step. On the random data
/// as it is, rollouts stay in distribution and the OOD/data ratio is noise around 1 either side
/// of the regularisation (docs/training.md), which no assertion can rest on. With a config long
/// enough for the regularisation to show.
fn narrow_hopper() -> (Dataset, ModelConfig) {
    let mut ds = load("hopper-random-5k.hdf5");
    ds.actions.iter_mut().for_each(|a| *a *= 0.2);
    let mut cfg = ModelConfig::preset("hopper-random").unwrap();
    cfg.warm_up.max_epochs = 25;
    cfg.regularise.iterations = 800;
    cfg.regularise.rollout_starts = 2000;
    cfg.regularise.log_every = 400;
    cfg.diagnostics.samples = 1000;
    (ds, cfg)
}

#[test]
fn regularisation_raises_ood_uncertainty_relative_to_the_data() {
    let (ds, cfg) = narrow_hopper();
    let out = train(&ds, &cfg, &mut Quiet).unwrap();
    let (w, e) = (&out.report.warm_up_diagnostics, &out.report.diagnostics);
    eprintln!("warm-up: {}\nEMO:     {}", w.summary(), e.summary());
    assert!(
        e.ood_ratio_h5 > w.ood_ratio_h5,
        "EMO ratio {} not above warm-up ratio {}",
        e.ood_ratio_h5,
        w.ood_ratio_h5
    );
    assert!(e.mean_u_rollouts_h5 > e.mean_u_data, "EMO is more uncertain away from the data");
    // The regularisation raises sum_i lv_i away from D (equation 3): the paper's sqrt(det Sigma)
    // says so too, whatever the training penalty.
    assert!(
        e.sqrt_det.ood_ratio_h5 > w.sqrt_det.ood_ratio_h5,
        "EMO sqrt(det) ratio {} not above warm-up's {}",
        e.sqrt_det.ood_ratio_h5,
        w.sqrt_det.ood_ratio_h5
    );
    assert!(out.report.warm_up.epochs >= 1 && out.report.regularise.iterations == 800);
    assert_eq!(
        out.report.parameter_count,
        14 * 200 + 200 + 3 * (200 * 200 + 200) + 2 * (200 * 12 + 12)
    );
}

#[test]
fn the_same_seed_gives_the_same_bytes() {
    let ds = load("walker2d-random-3k-minari.hdf5");
    let mut cfg = quick("walker2d-random");
    cfg.warm_up.max_epochs = 2;
    cfg.regularise.iterations = 20;
    let a = train(&ds, &cfg, &mut Quiet).unwrap();
    let b = train(&ds, &cfg, &mut Quiet).unwrap();
    assert_eq!(a.model, b.model, "same seed, same EMO model bytes");
    assert_eq!(a.warm_up_model, b.warm_up_model);
    cfg.seed += 1;
    let c = train(&ds, &cfg, &mut Quiet).unwrap();
    assert_ne!(a.model, c.model, "another seed, another model");
}

#[test]
fn head_only_keeps_the_entropy_gradient_out_of_the_trunk() {
    let ds = load("hopper-random-5k.hdf5");
    let cfg = quick("hopper-random");
    let data = TrainingData::new(&ds, Some(Task::Hopper), 0.2, 1000, &mut stream(1, 2));
    let net = GaussianNet::new(&cfg.network, &data, &mut stream(1, 1), &Device::Cpu).unwrap();
    let (x, _) = data.gather(&[0, 1, 2, 3]);
    let x = Tensor::from_slice(&x, (4, data.in_dim()), &Device::Cpu).unwrap();
    for (mode, trunk_grad) in
        [(EntropyGradient::TrunkAndHead, true), (EntropyGradient::HeadOnly, false)]
    {
        let grads = rollout_entropy(&net, &x, mode).unwrap().backward().unwrap();
        assert_eq!(grads.get(&net.trunk.layers[0].w).is_some(), trunk_grad, "{mode:?}");
        assert!(grads.get(&net.log_var_head.w).is_some(), "{mode:?}: the head always learns");
        assert!(grads.get(&net.mean_head.w).is_none(), "{mode:?}: L2 never moves the mean");
    }
}

/// Mean |difference| between two models' next states and rewards on one-step rollouts from
/// `n` states of `ds` with uniform random actions in the unit box (away from a narrow
/// behaviour policy's data); returns `(next state, reward)`.
fn drift(a: &[u8], b: &[u8], ds: &Dataset, n: usize) -> (f64, f64) {
    let (a, b) = (Model::load(a).unwrap(), Model::load(b).unwrap());
    let (d, k) = (ds.obs_dim, ds.act_dim);
    let mut rng = emo_core::SplitMix64::new(7);
    let (mut na, mut nb, mut va, mut vb) =
        (vec![0.0; d], vec![0.0; d], vec![0.0; d + 1], vec![0.0; d + 1]);
    let (mut ds_sum, mut dr_sum) = (0.0f64, 0.0f64);
    for i in 0..n {
        let row = i * (ds.len() / n);
        let act: Vec<f32> = (0..k).map(|_| 2.0 * uniform_open0(&mut rng) - 1.0).collect();
        let sa = a.predict(ds.obs(row), &act, &mut na, &mut va).unwrap();
        let sb = b.predict(ds.obs(row), &act, &mut nb, &mut vb).unwrap();
        ds_sum += na.iter().zip(&nb).map(|(x, y)| f64::from((x - y).abs())).sum::<f64>() / d as f64;
        dr_sum += f64::from((sa.reward - sb.reward).abs());
    }
    (ds_sum / n as f64, dr_sum / n as f64)
}

#[test]
fn the_mean_anchor_keeps_the_warm_up_mean_away_from_the_data_and_still_raises_u() {
    let (ds, mut cfg) = narrow_hopper();
    let free = train(&ds, &cfg, &mut Quiet).unwrap();
    cfg.regularise.mean_anchor = 1.0;
    let held = train(&ds, &cfg, &mut Quiet).unwrap();
    // The anchor changes phase 2 only (the files differ in the config they carry).
    let same = drift(&free.warm_up_model, &held.warm_up_model, &ds, 50);
    assert_eq!(same, (0.0, 0.0), "the same warm-up model");
    assert!(held.report.regularise.last_anchor > 0.0, "L3 is measured and logged");
    let free_drift = drift(&free.model, &free.warm_up_model, &ds, 500);
    let held_drift = drift(&held.model, &held.warm_up_model, &ds, 500);
    eprintln!(
        "drift from the warm-up mean (state, reward): free {free_drift:?}, anchored {held_drift:?}"
    );
    assert!(
        held_drift.0 < 0.5 * free_drift.0 && held_drift.1 < 0.5 * free_drift.1,
        "anchored drift {held_drift:?} not under half the free drift {free_drift:?}"
    );
    let (w, e) = (&held.report.warm_up_diagnostics, &held.report.diagnostics);
    eprintln!("warm-up: {}\nanchored EMO: {}", w.summary(), e.summary());
    assert!(
        e.ood_ratio_h5 > w.ood_ratio_h5,
        "anchored EMO ratio {} not above the warm-up's {}",
        e.ood_ratio_h5,
        w.ood_ratio_h5
    );
}

#[test]
fn the_mean_anchor_is_refused_with_a_head_only_entropy_gradient() {
    let mut cfg = ModelConfig::preset("hopper-random").unwrap();
    cfg.regularise.mean_anchor = 1.0;
    cfg.validate().unwrap();
    cfg.regularise.entropy_gradient = EntropyGradient::HeadOnly;
    let err = cfg.validate().unwrap_err().to_string();
    assert!(err.contains("regularise.mean_anchor") && err.contains("head-only"), "{err}");
    cfg.regularise.entropy_gradient = EntropyGradient::TrunkAndHead;
    cfg.regularise.mean_anchor = -0.5;
    let err = cfg.validate().unwrap_err().to_string();
    assert!(err.contains("regularise.mean_anchor") && err.contains("-0.5"), "{err}");
}

#[test]
fn known_reward_targets_are_the_velocity_and_the_model_returns_the_reward() {
    let ds = load("hopper-random-5k.hdf5");
    let data = TrainingData::new(&ds, Some(Task::Hopper), 0.2, 1000, &mut stream(1, 2));
    for i in [0, 17, 4999] {
        let y = data.targets[i * data.out_dim() + data.obs_dim];
        // velocity + 1 - 1e-3 |a|^2 is the reward again.
        assert!((Task::Hopper.reward(y, ds.act(i)) - ds.rewards[i]).abs() < 1e-5);
    }
    let learned = TrainingData::new(&ds, None, 0.2, 1000, &mut stream(1, 2));
    assert_eq!(learned.targets[data.obs_dim], ds.rewards[0]);
}

#[test]
fn the_model_command_writes_the_model_and_everything_beside_it() {
    let dir = std::env::temp_dir().join(format!("emo-model-cmd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("tiny.toml");
    std::fs::write(&cfg, "[warm_up]\nmax_epochs = 2\n[regularise]\niterations = 20\nrollout_starts = 200\nlog_every = 10\n[diagnostics]\nsamples = 100\n").unwrap();
    let out = dir.join("m.emo");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args(["model", "--quiet", "--dataset"])
        .arg(fixture("halfcheetah-random-4k.npz"))
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&status.stdout);
    assert!(status.status.success(), "{}\n{}", stdout, String::from_utf8_lossy(&status.stderr));
    assert!(stdout.contains("parameters: 132636"), "{stdout}");
    for f in ["m.emo", "m.warm-up.emo", "m.config.toml", "m.report.json", "m.metrics.jsonl"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let bytes = std::fs::read(&out).unwrap();
    let model = Model::load(&bytes).unwrap();
    // The preset came from the file name; the config file's values were layered over it.
    let saved: ModelConfig = toml::from_str(model.file().provenance.config).unwrap();
    assert_eq!((saved.mdp.task, saved.warm_up.max_epochs), (Some(emo_core::Task::HalfCheetah), 2));
    let metrics = std::fs::read_to_string(dir.join("m.metrics.jsonl")).unwrap();
    assert_eq!(metrics.lines().filter(|l| l.contains("\"phase\":\"warm-up\"")).count(), 2);
    assert_eq!(metrics.lines().filter(|l| l.contains("\"phase\":\"regularise\"")).count(), 2);
    // Each record says how long its stage is, for `sweep --status` ("epoch 2 of at most 2").
    let last = |phase: &str| -> serde_json::Value {
        let line =
            metrics.lines().rfind(|l| l.contains(&format!("\"phase\":\"{phase}\""))).unwrap();
        serde_json::from_str(line).unwrap()
    };
    assert_eq!(
        (last("warm-up")["epoch"].as_u64(), last("warm-up")["max_epochs"].as_u64()),
        (Some(2), Some(2))
    );
    assert_eq!(
        (last("regularise")["step"].as_u64(), last("regularise")["steps"].as_u64()),
        (Some(20), Some(20))
    );
    // A missing dataset is a clear error naming it.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"))
        .args(["model", "--quiet", "--dataset", "/no/such/file.hdf5", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("/no/such/file.hdf5"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Runs `emo-train model` on the halfcheetah NPZ fixture with `cfg`, writing `out`.
fn model_command(cfg: &Path, out: &Path, resume: bool) -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"));
    c.args(["model", "--quiet", "--dataset"])
        .arg(fixture("halfcheetah-random-4k.npz"))
        .arg("--config")
        .arg(cfg)
        .arg("--out")
        .arg(out);
    if resume {
        c.arg("--resume");
    }
    c.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null());
    c
}

/// Starts `cmd`, waits (up to 2 minutes) for `marker` in its checkpoint `ckpt`, and SIGKILLs it;
/// a run that ends first fails the test (`name` says which).
fn kill_at_checkpoint(mut cmd: std::process::Command, ckpt: &Path, marker: &str, name: &str) {
    let mut child = cmd.spawn().unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !std::fs::read_to_string(ckpt).is_ok_and(|t| t.contains(marker)) {
        assert!(child.try_wait().unwrap().is_none(), "{name}: the run ended before it was killed");
        assert!(std::time::Instant::now() < deadline, "{name}: no checkpoint seen");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
}

#[test]
fn a_run_killed_in_either_phase_resumes_to_the_same_bytes() {
    let dir = std::env::temp_dir().join(format!("emo-resume-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("c.toml");
    std::fs::write(
        &cfg,
        "[warm_up]\nmax_epochs = 8\npatience = 100\n[regularise]\niterations = 240\nrefresh_every = 30\nrollout_starts = 300\nlog_every = 30\n[diagnostics]\nsamples = 100\n",
    )
    .unwrap();
    let reference = dir.join("ref.emo");
    assert!(model_command(&cfg, &reference, false).status().unwrap().success());
    let want = std::fs::read(&reference).unwrap();
    assert!(!dir.join("ref.checkpoint.json").exists(), "a finished run removes its checkpoint");

    // Kill (SIGKILL) once a checkpoint of the phase shows, then resume.
    for (name, marker, resumed) in [
        ("warm", "\"WarmUp\"", "resumed the warm-up after epoch"),
        ("reg", "\"step\":90", "resumed the regularisation at step 90"),
    ] {
        let out = dir.join(format!("{name}.emo"));
        let ckpt = dir.join(format!("{name}.checkpoint.json"));
        kill_at_checkpoint(model_command(&cfg, &out, false), &ckpt, marker, name);
        assert!(!out.exists(), "{name}: killed before the model was written");
        let resume =
            model_command(&cfg, &out, true).stderr(std::process::Stdio::piped()).output().unwrap();
        let text = String::from_utf8_lossy(&resume.stderr);
        assert!(resume.status.success(), "{name}: resume failed: {text}");
        // It resumed, and from the checkpoint it was killed after (a run that ignored the
        // checkpoint and started over would give the same bytes too).
        assert!(text.contains(resumed), "{name}: {text}");
        assert_eq!(std::fs::read(&out).unwrap(), want, "{name}: the resumed run's model differs");
    }
    // With the mean anchor, whose targets a resumed run reads from the warm-up model's file
    // (its network is then the checkpoint's): the uninterrupted anchored run's bytes.
    let anchored = dir.join("anchored.toml");
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&anchored, text.replace("[regularise]\n", "[regularise]\nmean_anchor = 1.0\n"))
        .unwrap();
    let reference = dir.join("anchored-ref.emo");
    assert!(model_command(&anchored, &reference, false).status().unwrap().success());
    let want_anchored = std::fs::read(&reference).unwrap();
    assert_ne!(want_anchored, want, "the anchor changes the model");
    let (out, ckpt) = (dir.join("anchored.emo"), dir.join("anchored.checkpoint.json"));
    kill_at_checkpoint(model_command(&anchored, &out, false), &ckpt, "\"step\":90", "anchored");
    let resume =
        model_command(&anchored, &out, true).stderr(std::process::Stdio::piped()).output().unwrap();
    let text = String::from_utf8_lossy(&resume.stderr);
    assert!(
        resume.status.success() && text.contains("resumed the regularisation at step 90"),
        "{text}"
    );
    assert_eq!(
        std::fs::read(&out).unwrap(),
        want_anchored,
        "anchored: the resumed run's model differs"
    );
    // A warm-up started under a smaller epoch cap continues under a larger one (the cap says
    // only where it stops): killed at its first checkpoint and resumed with the reference's
    // config, it gives the reference's bytes.
    let short = dir.join("short.toml");
    std::fs::write(
        &short,
        std::fs::read_to_string(&cfg).unwrap().replace("max_epochs = 8", "max_epochs = 5"),
    )
    .unwrap();
    let out = dir.join("extended.emo");
    let ckpt = dir.join("extended.checkpoint.json");
    kill_at_checkpoint(model_command(&short, &out, false), &ckpt, "\"WarmUp\"", "extended");
    let resume =
        model_command(&cfg, &out, true).stderr(std::process::Stdio::piped()).output().unwrap();
    let text = String::from_utf8_lossy(&resume.stderr);
    assert!(resume.status.success() && text.contains("resumed the warm-up after epoch"), "{text}");
    assert_eq!(std::fs::read(&out).unwrap(), want, "extended: the resumed run's model differs");
    // A checkpoint of another config is refused, not resumed.
    let mut child = model_command(&cfg, &dir.join("x.emo"), false).spawn().unwrap();
    while !dir.join("x.checkpoint.json").exists() {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    std::fs::write(&cfg, "seed = 99\n").unwrap();
    let out = model_command(&cfg, &dir.join("x.emo"), true)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("another config"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_learned_upper_bound_moves_and_a_fixed_one_does_not() {
    // The MOPO baseline's members learn log_var_max (OfflineRL-Kit's recipe); EMO's is the
    // fixed ln(Sigma_max) of appendix A.3.
    let ds = load("hopper-random-5k.hdf5");
    for learn in [false, true] {
        let mut cfg = quick("hopper-random");
        (cfg.warm_up.max_epochs, cfg.regularise.iterations) = (3, 0);
        cfg.network.learn_log_var_max = learn;
        let out = train(&ds, &cfg, &mut Quiet).unwrap();
        let model = emo_core::Model::load(&out.warm_up_model).unwrap();
        let max: Vec<f32> = model.file().dynamics.log_var_max.iter().collect();
        let moved = max.iter().any(|&m| (m - cfg.network.log_var_max).abs() > 1e-6);
        assert_eq!(moved, learn, "learn_log_var_max = {learn}: {max:?}");
    }
}

/// `emo-train model` with a preset of another task's shapes (hopper's on halfcheetah rows):
/// refused by the data check, naming both, before its first write, so the curve and config an
/// earlier run left beside `--out` stay as they were and a new folder is not made.
#[test]
fn a_model_run_refused_by_its_data_writes_nothing() {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("model-refused");
    let _ = std::fs::remove_dir_all(&d);
    let earlier = d.join("earlier");
    std::fs::create_dir_all(&earlier).unwrap();
    let kept = [("model.metrics.jsonl", "{\"epoch\": 1}\n"), ("model.config.toml", "seed = 7\n")];
    for (name, text) in kept {
        std::fs::write(earlier.join(name), text).unwrap();
    }
    for out in [earlier.join("model.emo"), d.join("fresh/model.emo")] {
        let result = std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"))
            .args(["model", "--quiet", "--preset", "hopper-medium", "--dataset"])
            .arg(fixture("halfcheetah-random-4k-f64.hdf5"))
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&result.stderr);
        assert!(!result.status.success(), "{err}");
        assert!(err.contains("obs 17 act 6 do not match task hopper (obs 11 act 3)"), "{err}");
        assert!(!out.exists());
    }
    for (name, text) in kept {
        assert_eq!(std::fs::read_to_string(earlier.join(name)).unwrap(), text, "{name} changed");
    }
    assert!(!d.join("fresh").exists(), "a refused model run made its folder");
}
