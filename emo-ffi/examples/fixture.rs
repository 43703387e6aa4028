//! Writes the fixture the C and C++ tests of `tests/c/` compare against: `.emo` files and the
//! answers the Rust API (`emo-core`, not the C ABI) gives for them.
//!
//! `cargo run -p emo-ffi --example fixture -- DIR` writes into DIR:
//! - `model.emo`: a random halfcheetah model with a policy (obs 17, act 6, 4x200 dynamics);
//! - `nopolicy.emo`: the same shapes without a policy (`EMO_STATUS_NO_POLICY`);
//! - `invalid.emo`: a well-formed file with a negative lambda (`EMO_STATUS_INVALID_MODEL`);
//! - `toolarge.emo`: a well-formed file wider than the library's buffers (`EMO_STATUS_TOO_LARGE`);
//! - `actoverflow.emo`: a valid model whose policy answers NaN for `obs[0] = obs[1] = 1e30`
//!   (`EMO_STATUS_NON_FINITE_OUTPUT` from `emo_model_act`; tests/common/mod.rs);
//! - `cases.txt`: `emo-fixture 1 obs_dim act_dim out_dim n`, then per case, as the hexadecimal
//!   bits of each f32 (exact), `obs`, `act`, `next_obs`, `variance`, `reward uncertainty
//!   penalised_reward`, `done` (0/1) and the policy's `action`.
//!
//! The inputs are drawn from a fixed seed, so the file is the same on every run. It also checks
//! that `model.emo` overflows in its velocity reward, not in its network, for the action
//! `[2e19; 6]` that misuse.c passes (`EMO_STATUS_NON_FINITE_OUTPUT` from the output check).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use emo_core::random::RandomSpec;
use emo_core::{Error, Model, Rng, SplitMix64};

#[path = "../tests/common/mod.rs"]
mod common;

/// Cases in `cases.txt`: enough rows for the batch and thread tests to mix them.
const CASES: usize = 64;

fn encode(spec: &RandomSpec<'_>, seed: u64) -> Result<Vec<u8>, Error> {
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(seed, &mut scratch)?;
    let mut bytes = vec![0u8; file.encoded_len()?];
    file.encode(&mut bytes)?;
    Ok(bytes)
}

/// A uniform value in `[-scale, scale)`.
fn uniform(rng: &mut SplitMix64, scale: f32) -> f32 {
    let unit = (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
    (2.0 * unit - 1.0) * scale
}

fn hex_line(out: &mut String, xs: &[f32]) {
    let words: Vec<String> = xs.iter().map(|x| format!("{:08x}", x.to_bits())).collect();
    let _ = writeln!(out, "{}", words.join(" "));
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), String> {
    std::fs::write(dir.join(name), bytes).map_err(|e| format!("{}: {e}", dir.join(name).display()))
}

fn run(dir: &Path) -> Result<(), String> {
    let fail = |what: &str, e: Error| format!("{what}: {e}");
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let spec = RandomSpec::halfcheetah();
    let bytes = encode(&spec, 11).map_err(|e| fail("model.emo", e))?;
    write(dir, "model.emo", &bytes)?;
    let no_policy = RandomSpec { policy_hidden: None, ..spec };
    write(dir, "nopolicy.emo", &encode(&no_policy, 12).map_err(|e| fail("nopolicy.emo", e))?)?;
    let mut rules = spec.rules;
    rules.penalty.lambda = -1.0;
    let invalid = encode(&RandomSpec { rules, ..spec }, 13).map_err(|e| fail("invalid.emo", e))?;
    // The C tests expect these codes; check here that the files really earn them.
    match Model::load(&invalid) {
        Err(Error::InvalidValue { .. }) => write(dir, "invalid.emo", &invalid)?,
        other => return Err(format!("invalid.emo loads as {other:?}, not InvalidValue")),
    }
    let too_large = encode(&RandomSpec { hidden: &[600], policy_hidden: None, ..spec }, 14)
        .map_err(|e| fail("toolarge.emo", e))?;
    match Model::load(&too_large) {
        Err(Error::TooLarge { .. }) => write(dir, "toolarge.emo", &too_large)?,
        other => return Err(format!("toolarge.emo loads as {other:?}, not TooLarge")),
    }

    let act_overflow = common::act_overflow_bytes(15);
    let m = Model::load(&act_overflow).map_err(|e| fail("actoverflow.emo", e))?;
    match m.act(&common::ACT_OVERFLOW_OBS, &mut [0.0; 6]) {
        Err(Error::NonFiniteOutput) => write(dir, "actoverflow.emo", &act_overflow)?,
        other => return Err(format!("actoverflow.emo acts {other:?}, not NonFiniteOutput")),
    }

    let model = Model::load(&bytes).map_err(|e| fail("model.emo", e))?;
    reward_overflows(&model)?;
    let (d, a, o) = (model.obs_dim(), model.act_dim(), model.out_dim());
    let mut text = format!("emo-fixture 1 {d} {a} {o} {CASES}\n");
    let mut rng = SplitMix64::new(2024);
    let (mut next_obs, mut variance, mut action) = (vec![0.0; d], vec![0.0; o], vec![0.0; a]);
    for _ in 0..CASES {
        let obs: Vec<f32> = (0..d).map(|_| uniform(&mut rng, 2.0)).collect();
        let act: Vec<f32> = (0..a).map(|_| uniform(&mut rng, 1.0)).collect();
        let step = model
            .predict(&obs, &act, &mut next_obs, &mut variance)
            .map_err(|e| fail("predict", e))?;
        model.act(&obs, &mut action).map_err(|e| fail("act", e))?;
        for xs in [
            &obs[..],
            &act,
            &next_obs,
            &variance,
            &[step.reward, step.uncertainty, step.penalised_reward],
        ] {
            hex_line(&mut text, xs);
        }
        let _ = writeln!(text, "{}", u8::from(step.done));
        hex_line(&mut text, &action);
    }
    write(dir, "cases.txt", text.as_bytes())
}

/// misuse.c's case of an answer that overflows although the network does not.
fn reward_overflows(model: &Model<'_>) -> Result<(), String> {
    let (obs, act) = ([0.1f32; 17], common::REWARD_OVERFLOW_ACT);
    let (mut mean, mut log_var) = ([0.0f32; 18], [0.0f32; 18]);
    if let Err(e) = model.gaussian(&obs, &act, &mut mean, &mut log_var) {
        return Err(format!("model.emo: the network overflows on the reward case: {e}"));
    }
    match model.predict(&obs, &act, &mut [0.0; 17], &mut [0.0; 18]) {
        Err(Error::NonFiniteOutput) => Ok(()),
        other => Err(format!("model.emo predicts {other:?} on the reward case")),
    }
}

fn main() {
    let Some(dir) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: fixture DIR");
        std::process::exit(2);
    };
    if let Err(e) = run(&dir) {
        eprintln!("fixture: {e}");
        std::process::exit(1);
    }
}
