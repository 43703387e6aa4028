//! Algorithm 5's parts against emo-core: the batched pessimistic MDP gives, row by row, what
//! `emo_core::Model::predict` gives for the same file and inputs (the one definition of `u`,
//! the reward, `r - lambda u` and termination); the MOPO ensemble's penalty is the largest
//! member `u`; the exported policy acts as the trained actor does.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use emo_core::format::{EmoFile, Penalty, PenaltyKind, RewardRule, Rules, TerminationRule};
use emo_core::random::RandomSpec;
use emo_core::rng::standard_normal;
use emo_core::{Model, SplitMix64, Task};
use emo_train::config::{ModelConfig, Precision};
use emo_train::model::network::GaussianNet;
use emo_train::policy::export::with_policy;
use emo_train::policy::mdp::{EmoMdp, EnsembleMdp, Forward, LearnedMdp};
use emo_train::sac::Sac;

fn encoded(spec: &RandomSpec<'_>, seed: u64) -> Vec<u8> {
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(seed, &mut scratch).unwrap();
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    bytes
}

/// Inputs at 1 and at 10 std: in and far out of the range the weights were drawn for.
fn inputs(n: usize, d: usize, a: usize, rng: &mut SplitMix64) -> (Vec<f32>, Vec<f32>) {
    let scale = |i: usize| if i < n / 2 { 1.0 } else { 10.0 };
    let obs = (0..n * d).map(|k| scale(k / d) * standard_normal(rng)).collect();
    let act = (0..n * a).map(|_| standard_normal(rng).tanh()).collect();
    (obs, act)
}

/// The models' dynamics as networks the batched MDPs run.
fn networks(models: &[Model<'_>]) -> Vec<GaussianNet> {
    let dev = candle_core::Device::Cpu;
    models.iter().map(|m| GaussianNet::from_file(&m.file().dynamics, &dev).unwrap()).collect()
}

fn close(a: f32, b: f32, what: &str) {
    assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "{what}: {a} vs {b}");
}

#[test]
fn the_batched_mdp_is_emo_core_row_by_row() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let rule_sets = [
        Rules {
            penalty: Penalty { kind: PenaltyKind::Trace, lambda: 1.0 },
            reward: RewardRule::Velocity(Task::HalfCheetah),
            termination: TerminationRule::Task(Task::HalfCheetah),
        },
        Rules {
            penalty: Penalty { kind: PenaltyKind::Det, lambda: 0.3 },
            reward: RewardRule::Learned,
            termination: TerminationRule::Generic { max_abs: 5.0 },
        },
        Rules {
            penalty: Penalty { kind: PenaltyKind::Trace, lambda: 2.5 },
            reward: RewardRule::Velocity(Task::Hopper),
            termination: TerminationRule::Task(Task::Hopper),
        },
    ];
    for (k, rules) in rule_sets.into_iter().enumerate() {
        let (d, a) = match rules.termination {
            TerminationRule::Task(t) => (t.obs_dim() as u16, t.act_dim() as u16),
            TerminationRule::Generic { .. } => (17, 6),
        };
        let spec = RandomSpec { obs_dim: d, act_dim: a, rules, ..RandomSpec::halfcheetah() };
        let bytes = encoded(&spec, 11 + k as u64);
        let model = Model::load(&bytes).unwrap();
        let mdp = EmoMdp::from_file(model.file(), false).unwrap();
        let (d, a) = (usize::from(d), usize::from(a));
        let n = 400;
        let (obs, act) = inputs(n, d, a, &mut SplitMix64::new(k as u64));
        let t = mdp.step(&obs, &act, &mut SplitMix64::new(0)).unwrap();
        let (mut next, mut var) = (vec![0.0f32; d], vec![0.0f32; d + 1]);
        let mut dones = 0;
        for i in 0..n {
            let step = model
                .predict(&obs[i * d..(i + 1) * d], &act[i * a..(i + 1) * a], &mut next, &mut var)
                .unwrap();
            for (j, &want) in next.iter().enumerate() {
                close(t.next_obs[i * d + j], want, &format!("rules {k} row {i} next_obs[{j}]"));
            }
            close(t.reward[i], step.reward, &format!("rules {k} row {i} reward"));
            close(t.uncertainty[i], step.uncertainty, &format!("rules {k} row {i} u"));
            close(
                t.penalised_reward[i],
                step.penalised_reward,
                &format!("rules {k} row {i} penalised"),
            );
            assert_eq!(t.done[i], step.done, "rules {k} row {i} done");
            assert!(t.finite[i]);
            dones += usize::from(step.done);
        }
        // The generic and hopper rules end some of the far-out rows, so both flags were seen.
        if k > 0 {
            assert!(dones > 0 && dones < n, "rules {k}: {dones} of {n} done");
        }
    }
}

#[test]
fn the_ensemble_penalty_is_the_largest_member_uncertainty() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let spec = RandomSpec { policy_hidden: None, ..RandomSpec::halfcheetah() };
    let files: Vec<Vec<u8>> = (0..3).map(|s| encoded(&spec, 40 + s)).collect();
    let models: Vec<Model<'_>> = files.iter().map(|b| Model::load(b).unwrap()).collect();
    let nets = networks(&models);
    let rules = models[0].file().rules;
    let mdp = EnsembleMdp::new(nets, rules, 17, 6, 0).unwrap();
    let n = 200;
    let (obs, act) = inputs(n, 17, 6, &mut SplitMix64::new(5));
    let t = mdp.step(&obs, &act, &mut SplitMix64::new(1)).unwrap();
    let (mut next, mut var) = (vec![0.0f32; 17], vec![0.0f32; 18]);
    let mut picked = [0usize; 3];
    for i in 0..n {
        let steps: Vec<_> = models
            .iter()
            .map(|m| {
                let s = m
                    .predict(
                        &obs[i * 17..(i + 1) * 17],
                        &act[i * 6..(i + 1) * 6],
                        &mut next,
                        &mut var,
                    )
                    .unwrap();
                (s, next.clone())
            })
            .collect();
        let u_max = steps.iter().map(|(s, _)| s.uncertainty).fold(f32::MIN, f32::max);
        close(t.uncertainty[i], u_max, &format!("row {i} u"));
        // The next state and reward are one member's.
        let k = steps
            .iter()
            .position(|(s, nx)| {
                (s.reward - t.reward[i]).abs() <= 1e-4 * (1.0 + s.reward.abs())
                    && nx
                        .iter()
                        .zip(&t.next_obs[i * 17..(i + 1) * 17])
                        .all(|(x, y)| (x - y).abs() <= 1e-4 * (1.0 + x.abs()))
            })
            .unwrap_or_else(|| panic!("row {i}: the step is no member's"));
        picked[k] += 1;
        close(
            t.penalised_reward[i],
            t.reward[i] - rules.penalty.lambda * u_max,
            &format!("row {i} penalised"),
        );
    }
    assert!(picked.iter().all(|&c| c > 30), "members are drawn uniformly: {picked:?}");
}

#[test]
fn the_kit_variant_of_the_ensemble_penalises_over_every_member_and_samples() {
    // Elites 0 and 1 make the steps; the penalty runs over members 0, 1 and 2 (OfflineRL-Kit's
    // np.amax over the whole ensemble), and with `stochastic` the step is a draw around the
    // picked elite's mean.
    let spec = RandomSpec { policy_hidden: None, ..RandomSpec::halfcheetah() };
    let files: Vec<Vec<u8>> = (0..3).map(|s| encoded(&spec, 60 + s)).collect();
    let models: Vec<Model<'_>> = files.iter().map(|b| Model::load(b).unwrap()).collect();
    let nets = networks(&models);
    let rules = models[0].file().rules;
    let mut mdp = EnsembleMdp::with_penalty_over_all(nets, vec![0, 1], rules, 17, 6, 0).unwrap();
    assert_eq!(mdp.members().len(), 3, "each network once, the elites' shared with the penalty's");
    let n = 300;
    let (obs, act) = inputs(n, 17, 6, &mut SplitMix64::new(8));
    let mean_step = mdp.step(&obs, &act, &mut SplitMix64::new(2)).unwrap();
    mdp.stochastic = true;
    let drawn = mdp.step(&obs, &act, &mut SplitMix64::new(2)).unwrap();
    let (mut next, mut var) = (vec![0.0f32; 17], vec![0.0f32; 18]);
    let mut third_was_largest = 0;
    for i in 0..n {
        let us: Vec<f32> = models
            .iter()
            .map(|m| {
                let (o, a) = (&obs[i * 17..(i + 1) * 17], &act[i * 6..(i + 1) * 6]);
                m.predict(o, a, &mut next, &mut var).unwrap().uncertainty
            })
            .collect();
        let u_all = us.iter().copied().fold(f32::MIN, f32::max);
        close(mean_step.uncertainty[i], u_all, &format!("row {i} u over all members"));
        close(drawn.uncertainty[i], u_all, &format!("row {i} u, sampled step"));
        third_was_largest += usize::from(us[2] > us[0].max(us[1]));
        assert_ne!(
            &mean_step.next_obs[i * 17..(i + 1) * 17],
            &drawn.next_obs[i * 17..(i + 1) * 17],
            "row {i}: a sampled step is not the mean"
        );
    }
    assert!(third_was_largest > 0, "the non-elite member decides some penalties");
}

/// The elites' steps with the penalty over the whole ensemble are the elites-only MDP's steps
/// bit for bit (the same draws pick the same elite; the elites' forward passes serve both the
/// step and the penalty), with a penalty that also reads the other members; an elite that is
/// no member, or no elite, is refused by name.
#[test]
fn the_whole_ensemble_penalty_shares_the_elites_forward_passes() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let spec = RandomSpec { policy_hidden: None, ..RandomSpec::halfcheetah() };
    let files: Vec<Vec<u8>> = (0..3).map(|s| encoded(&spec, 70 + s)).collect();
    let models: Vec<Model<'_>> = files.iter().map(|b| Model::load(b).unwrap()).collect();
    let nets = networks(&models);
    let rules = models[0].file().rules;
    // Elites 2 then 0 (best first), as `Ensemble::elite_members` orders them.
    let mut all =
        EnsembleMdp::with_penalty_over_all(nets.clone(), vec![2, 0], rules, 17, 6, 0).unwrap();
    let mut elites =
        EnsembleMdp::new(vec![nets[2].clone(), nets[0].clone()], rules, 17, 6, 0).unwrap();
    let n = 400;
    let (obs, act) = inputs(n, 17, 6, &mut SplitMix64::new(12));
    for stochastic in [false, true] {
        (all.stochastic, elites.stochastic) = (stochastic, stochastic);
        let (mut r1, mut r2) = (SplitMix64::new(3), SplitMix64::new(3));
        let (a, e) =
            (all.step(&obs, &act, &mut r1).unwrap(), elites.step(&obs, &act, &mut r2).unwrap());
        assert_eq!(r1.state(), r2.state(), "the same draws");
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.next_obs), bits(&e.next_obs), "stochastic {stochastic}: next states");
        assert_eq!(bits(&a.reward), bits(&e.reward), "stochastic {stochastic}: rewards");
        assert!(a.uncertainty.iter().zip(&e.uncertainty).all(|(x, y)| x >= y));
        let raised = a.uncertainty.iter().zip(&e.uncertainty).filter(|(x, y)| x > y).count();
        assert!(raised > 0, "member 1, no elite, sets some penalties");
    }
    for (bad, what) in [(vec![3], "[3]"), (vec![], "[]")] {
        let err =
            EnsembleMdp::with_penalty_over_all(nets.clone(), bad, rules, 17, 6, 0).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(what) && msg.contains("3 members"), "{msg}");
    }
    assert!(EnsembleMdp::new(Vec::new(), rules, 17, 6, 0).is_err(), "no elite");
}

#[test]
fn the_exported_policy_acts_as_the_actor() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let spec = RandomSpec { policy_hidden: None, ..RandomSpec::halfcheetah() };
    let bytes = encoded(&spec, 3);
    let model = Model::load(&bytes).unwrap();
    let cfg = ModelConfig::default_preset();
    let low = [-1.0, -0.5, -2.0, -1.0, 0.0, -1.0];
    let high = [1.0, 0.5, 1.0, 3.0, 1.0, 1.0];
    let sac = Sac::new(17, &low, &high, &cfg.sac, &mut SplitMix64::new(9)).unwrap();
    let mut rules = model.file().rules;
    rules.penalty.lambda = 0.25;
    let agent = with_policy(model.file(), rules, Some(&sac.actor), "seed = 1\n").unwrap();
    let loaded = Model::load(&agent).unwrap();
    let file: &EmoFile<'_> = loaded.file();
    assert!(loaded.has_policy());
    assert_eq!(file.rules.penalty.lambda, 0.25);
    assert_eq!(file.provenance.config, "seed = 1\n");
    assert_eq!(file.dynamics, model.file().dynamics, "the dynamics are the model's");
    let n = 100;
    let (obs, _) = inputs(n, 17, 6, &mut SplitMix64::new(2));
    let want = sac.actor.act(&obs, n, false, &mut SplitMix64::new(0)).unwrap();
    let mut got = [0.0f32; 6];
    for i in 0..n {
        loaded.act(&obs[i * 17..(i + 1) * 17], &mut got).unwrap();
        for j in 0..6 {
            close(got[j], want[i * 6 + j], &format!("row {i} action {j}"));
            assert!(got[j] >= low[j] && got[j] <= high[j]);
        }
    }
    // The same model and predictions: the policy was added, nothing else changed.
    let (mut n1, mut v1, mut n2, mut v2) = ([0.0f32; 17], [0.0f32; 18], [0.0f32; 17], [0.0f32; 18]);
    let s1 = model.predict(&obs[..17], &got, &mut n1, &mut v1).unwrap();
    let s2 = loaded.predict(&obs[..17], &got, &mut n2, &mut v2).unwrap();
    assert_eq!((n1, v1, s1.uncertainty), (n2, v2, s2.uncertainty));
}

/// A rollout step as the policy stage takes it with `threads = 2`: the draws first, the rows
/// shared by two threads, the same transitions bit for bit as one thread takes, for both
/// models, sampled; and at `rollout_precision = "bf16"` the same rows to bf16's rounding.
#[test]
fn a_step_on_two_threads_is_the_step_on_one_and_bf16_is_near_f32() {
    let spec = RandomSpec { policy_hidden: None, ..RandomSpec::halfcheetah() };
    let files: Vec<Vec<u8>> = (0..3).map(|s| encoded(&spec, 80 + s)).collect();
    let models: Vec<Model<'_>> = files.iter().map(|b| Model::load(b).unwrap()).collect();
    let nets = networks(&models);
    let rules = models[0].file().rules;
    let mut emo = EmoMdp::from_file(models[0].file(), false).unwrap();
    emo.stochastic = true;
    let mut ensemble = EnsembleMdp::new(nets, rules, 17, 6, 0).unwrap();
    ensemble.stochastic = true;
    // 2,500 rows: three forward chunks, split 1,024 / 1,476 between the threads.
    let n = 2500;
    let (obs, act) = inputs(n, 17, 6, &mut SplitMix64::new(9));
    let mdps: [&dyn LearnedMdp; 2] = [&emo, &ensemble];
    for (k, mdp) in mdps.into_iter().enumerate() {
        let run = |precision, threads| {
            let mut rng = SplitMix64::new(4);
            let t = mdp.step_with(&obs, &act, &mut rng, Forward { precision, threads }).unwrap();
            (t, rng.state())
        };
        let (one, two) = (run(Precision::F32, 1), run(Precision::F32, 2));
        assert_eq!(one.1, two.1, "mdp {k}: the same draws");
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (what, a, b) in [
            ("next_obs", &one.0.next_obs, &two.0.next_obs),
            ("penalised reward", &one.0.penalised_reward, &two.0.penalised_reward),
            ("uncertainty", &one.0.uncertainty, &two.0.uncertainty),
        ] {
            assert_eq!(bits(a), bits(b), "mdp {k} {what}: one thread or two");
        }
        assert_eq!(one.0.done, two.0.done);
        assert_eq!(one.0, mdp.step(&obs, &act, &mut SplitMix64::new(4)).unwrap(), "step is f32, 1");
        let low = run(Precision::Bf16, 2).0;
        // The same draws around means within bf16 rounding of f32's, errors relative to the
        // batch's largest value.
        let worst = |a: &[f32], b: &[f32]| {
            let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let err = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
            let mean = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32;
            (err / scale, mean / scale)
        };
        let (s_worst, s_mean) = worst(&low.next_obs, &one.0.next_obs);
        let (u_worst, u_mean) = worst(&low.uncertainty, &one.0.uncertainty);
        // Measured here: worst 1.7e-3 and 1.8e-3 of the largest value, mean 1.3e-4 and 1.9e-4.
        let what =
            format!("mdp {k}: next state {s_worst:e} ({s_mean:e}), u {u_worst:e} ({u_mean:e})");
        assert!(s_worst <= 1e-2 && u_worst <= 1e-2, "{what}: worst");
        assert!(s_mean <= 1e-3 && u_mean <= 1e-3, "{what}: mean");
        assert!(s_worst > 0.0, "{what}: bf16 rounds, so it differs from f32 somewhere");
    }
}

#[test]
fn the_mdp_on_the_data_is_the_mean_of_emo_core_on_its_rows() {
    use emo_train::dataset::{Dataset, Format};
    use emo_train::policy::on_data::on_data;
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let rules = Rules {
        penalty: Penalty { kind: PenaltyKind::Trace, lambda: 2.5 },
        reward: RewardRule::Velocity(Task::Hopper),
        termination: TerminationRule::Task(Task::Hopper),
    };
    let (d, a) = (Task::Hopper.obs_dim(), Task::Hopper.act_dim());
    let spec =
        RandomSpec { obs_dim: d as u16, act_dim: a as u16, rules, ..RandomSpec::halfcheetah() };
    let bytes = encoded(&spec, 5);
    let model = Model::load(&bytes).unwrap();
    let mdp = EmoMdp::from_file(model.file(), false).unwrap();
    let n = 300;
    let (obs, act) = inputs(n, d, a, &mut SplitMix64::new(9));
    let ds = Dataset {
        path: "random-hopper".into(),
        sha256: String::new(),
        format: Format::D4rlHdf5,
        obs_dim: d,
        act_dim: a,
        next_observations: obs.clone(),
        observations: obs.clone(),
        actions: act.clone(),
        rewards: vec![0.0; n],
        terminals: vec![false; n],
        timeouts: vec![false; n],
        qpos: None,
        qvel: None,
        warnings: vec![],
    };
    let m = on_data(&mdp, &ds, 3).unwrap().unwrap();
    let (mut next, mut var) = (vec![0.0f32; d], vec![0.0f32; d + 1]);
    let (mut r, mut u, mut p) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..n {
        let step = model
            .predict(&obs[i * d..(i + 1) * d], &act[i * a..(i + 1) * a], &mut next, &mut var)
            .unwrap();
        r += f64::from(step.reward);
        u += f64::from(step.uncertainty);
        p += f64::from(step.penalised_reward);
    }
    let n_f = n as f64;
    assert_eq!(m.rows, n);
    assert!(m.ends_episodes, "hopper's rule ends episodes");
    for (what, got, want) in [
        ("r", m.reward, r / n_f),
        ("u", m.uncertainty, u / n_f),
        ("r - lambda u", m.penalised_reward, p / n_f),
    ] {
        assert!((got - want).abs() <= 1e-4 * (1.0 + want.abs()), "{what}: {got} vs {want}");
    }
    assert!((m.penalised_reward - (m.reward - 2.5 * m.uncertainty)).abs() < 1e-3);
}
