//! Helpers shared by the integration tests and the benchmark: random model files, and a plain
//! f64 reference implementation of the forward pass written independently of the crate.
#![allow(dead_code)]
#![allow(clippy::unwrap_used)]

use emo_core::format::{
    Activation, EmoFile, F32s, Layer, Normalisation, PenaltyKind, RewardRule, TerminationRule,
    Weights,
};
use emo_core::random::RandomSpec;
use emo_core::Kernel;
use nalgebra::{DMatrix, DVector};

/// A random model's file bytes.
pub fn model_bytes(spec: &RandomSpec<'_>, seed: u64) -> Vec<u8> {
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(seed, &mut scratch).expect("random spec builds");
    let mut bytes = vec![0u8; file.encoded_len().expect("size")];
    file.encode(&mut bytes).expect("encodes");
    bytes
}

/// As [`model_bytes`], with the weights rounded to bf16 (format version 2).
pub fn bf16_bytes(spec: &RandomSpec<'_>, seed: u64) -> Vec<u8> {
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(seed, &mut scratch).expect("random spec builds");
    let mut narrow = vec![0u8; file.bf16_scratch_len()];
    let file = file.to_bf16(&mut narrow).expect("scratch is large enough");
    let mut bytes = vec![0u8; file.encoded_len().expect("size")];
    file.encode(&mut bytes).expect("encodes");
    bytes
}

/// A random model's file bytes after `edit` changed the decoded file (replacement arrays from
/// [`leak`] or [`with_values`]).
pub fn edited_bytes(
    spec: &RandomSpec<'_>,
    seed: u64,
    edit: impl FnOnce(&mut EmoFile<'_>),
) -> Vec<u8> {
    let mut scratch = vec![0u8; spec.scratch_len()];
    let mut file = spec.build(seed, &mut scratch).expect("random spec builds");
    edit(&mut file);
    let mut bytes = vec![0u8; file.encoded_len().expect("size")];
    file.encode(&mut bytes).expect("encodes");
    bytes
}

/// Little-endian bytes of `values` as a file array (leaked: a test's few kilobytes).
pub fn leak(values: &[f32]) -> F32s<'static> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    F32s::from_le_bytes(Box::leak(bytes.into_boxed_slice()))
}

/// `a` with the values at `(index, value)` replaced.
pub fn with_values(a: F32s<'_>, changes: &[(usize, f32)]) -> F32s<'static> {
    let mut v: Vec<f32> = a.iter().collect();
    for &(i, x) in changes {
        v[i] = x;
    }
    leak(&v)
}

/// Weights `w` (as `f32`) with the values at `(index, value)` replaced.
pub fn with_weights(w: Weights<'_>, changes: &[(usize, f32)]) -> Weights<'static> {
    with_values(leak(&w.iter().collect::<Vec<_>>()), changes).into()
}

/// The kernels this CPU runs, printed together with the ones skipped, so that a run on a CPU
/// without AVX2 says what it did not test. On x86-64 the crate's own CPUID detection must agree
/// with std's: a kernel the CPU has may not be skipped silently (nor one it lacks be run).
pub fn kernels_to_test() -> Vec<Kernel> {
    let (run, skipped): (Vec<Kernel>, Vec<Kernel>) =
        Kernel::ALL.into_iter().partition(|k| k.is_supported());
    eprintln!("kernels tested on this CPU: {run:?}; skipped, not supported here: {skipped:?}");
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
        let avx512 = avx2 && std::is_x86_feature_detected!("avx512f");
        assert_eq!(Kernel::Avx2Fma.is_supported(), avx2, "std says AVX2 + FMA: {avx2}");
        assert_eq!(Kernel::Avx512.is_supported(), avx512, "std says AVX-512F: {avx512}");
    }
    run
}

fn f64s(a: impl Iterator<Item = f32>) -> Vec<f64> {
    a.map(f64::from).collect()
}

/// `y = W^T x + b` with `W` stored `[fan_in][fan_out]`.
fn dense(l: &Layer<'_>, x: &DVector<f64>) -> DVector<f64> {
    let w = DMatrix::from_row_slice(l.fan_in as usize, l.fan_out as usize, &f64s(l.weight.iter()));
    w.transpose() * x + DVector::from_vec(f64s(l.bias.iter()))
}

fn activate(a: Activation, x: DVector<f64>) -> DVector<f64> {
    match a {
        Activation::Swish => x.map(|v| v / (1.0 + (-v).exp())),
        Activation::Relu => x.map(|v| v.max(0.0)),
    }
}

fn normalise(n: &Normalisation<'_>, x: &[f64]) -> DVector<f64> {
    let (m, s) = (f64s(n.mean.iter()), f64s(n.std.iter()));
    DVector::from_iterator(x.len(), x.iter().enumerate().map(|(i, v)| (v - m[i]) / s[i]))
}

fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// What the f64 reference computes for one `(s, a)`.
#[derive(Debug, Clone)]
pub struct RefStep {
    pub mean: Vec<f64>,
    /// The log-variance head's output before the soft clamp.
    pub raw_log_var: Vec<f64>,
    pub log_var: Vec<f64>,
    pub next_obs: Vec<f64>,
    pub variance: Vec<f64>,
    pub reward: f64,
    pub uncertainty: f64,
    pub penalised_reward: f64,
    /// `|r| + lambda * u`: the size of the terms the penalised reward is made of.
    pub penalised_scale: f64,
    /// The size of the terms the reward is made of.
    pub reward_scale: f64,
}

/// The reference forward pass of the dynamics network and the pessimistic MDP's scalars.
pub fn reference_step(file: &EmoFile<'_>, obs: &[f32], act: &[f32]) -> RefStep {
    let d = &file.dynamics;
    let input: Vec<f64> = obs.iter().chain(act).map(|&v| f64::from(v)).collect();
    let mut h = normalise(&d.input_norm, &input);
    for l in &d.trunk {
        h = activate(d.activation, dense(l, &h));
    }
    let mean = dense(&d.mean_head, &h);
    let raw = dense(&d.log_var_head, &h);
    let (lo, hi) = (f64s(d.log_var_min.iter()), f64s(d.log_var_max.iter()));
    let log_var: Vec<f64> = raw
        .iter()
        .enumerate()
        .map(|(i, &lv)| {
            let lv = hi[i] - softplus(hi[i] - lv);
            lo[i] + softplus(lv - lo[i])
        })
        .collect();
    let variance: Vec<f64> = log_var.iter().map(|lv| lv.exp()).collect();
    let n = obs.len();
    let next_obs: Vec<f64> = (0..n).map(|i| f64::from(obs[i]) + mean[i]).collect();
    let y = mean[n];
    let sq: f64 = act.iter().map(|&a| f64::from(a) * f64::from(a)).sum();
    let (reward, reward_scale) = match file.rules.reward {
        RewardRule::Learned => (y, y.abs()),
        RewardRule::Velocity(t) => {
            let (c, bonus) = match t.name() {
                "halfcheetah" => (0.1, 0.0),
                _ => (1e-3, 1.0),
            };
            (y - c * sq + bonus, y.abs() + c * sq + bonus)
        }
    };
    let uncertainty = match file.rules.penalty.kind {
        PenaltyKind::Trace => variance.iter().sum::<f64>().sqrt(),
        PenaltyKind::Det => (0.5 * log_var.iter().sum::<f64>()).exp(),
    };
    let lambda = f64::from(file.rules.penalty.lambda);
    RefStep {
        mean: mean.iter().copied().collect(),
        raw_log_var: raw.iter().copied().collect(),
        log_var,
        next_obs,
        variance,
        reward,
        uncertainty,
        penalised_reward: reward - lambda * uncertainty,
        penalised_scale: reward_scale + lambda * uncertainty,
        reward_scale,
    }
}

/// The reference policy action, and the largest `|mu|` before the `tanh`.
pub fn reference_act(file: &EmoFile<'_>, obs: &[f32]) -> (Vec<f64>, f64) {
    let p = file.policy.as_ref().expect("policy");
    let x: Vec<f64> = obs.iter().map(|&v| f64::from(v)).collect();
    let mut h = match &p.obs_norm {
        Some(n) => normalise(n, &x),
        None => DVector::from_vec(x),
    };
    for l in &p.trunk {
        h = activate(p.activation, dense(l, &h));
    }
    let mu = dense(&p.mean_head, &h);
    let (lo, hi) = (f64s(p.action_low.iter()), f64s(p.action_high.iter()));
    let act = mu
        .iter()
        .enumerate()
        .map(|(i, m)| lo[i] + (m.tanh() + 1.0) * 0.5 * (hi[i] - lo[i]))
        .collect();
    (act, mu.amax())
}

/// The termination rules of docs/reference.md section 4, written out again in f64.
pub fn reference_done(rule: TerminationRule, s: &[f64]) -> bool {
    let small = |xs: &[f64]| xs.iter().all(|v| v.abs() < 100.0);
    match rule {
        TerminationRule::Generic { max_abs } => !s.iter().all(|v| v.abs() < f64::from(max_abs)),
        TerminationRule::Task(t) => match t.name() {
            "halfcheetah" => !small(s),
            "hopper" => {
                !(s.iter().all(|v| v.is_finite())
                    && small(&s[1..])
                    && s[0] > 0.7
                    && s[1].abs() < 0.2)
            }
            "walker2d" => !(small(s) && s[0] > 0.8 && s[0] < 2.0 && s[1] > -1.0 && s[1] < 1.0),
            other => panic!("unknown task {other}"),
        },
    }
}

/// A small deterministic generator for test inputs (independent of the crate's).
pub struct TestRng(u64);

impl TestRng {
    pub fn new(seed: u64) -> Self {
        TestRng(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        // xorshift64*
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f32 {
        ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// Inputs around the normalisation statistics, `mean + spread * std * U(-1, 1)`: `spread` 1 is
/// in distribution, 100 and 1000 are far out of it.
pub fn input_around(
    norm: &Normalisation<'_>,
    offset: usize,
    n: usize,
    spread: f32,
    rng: &mut TestRng,
) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let m = norm.mean.get(offset + i).expect("input index");
            let s = norm.std.get(offset + i).expect("input index");
            m + spread * s * rng.uniform()
        })
        .collect()
}
