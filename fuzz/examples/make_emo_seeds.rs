//! Writes the committed seed corpus of the `emo_load` target, `fuzz/seeds/emo_load/`: small
//! valid `.emo` files from `emo_core::random::RandomSpec` (each rule, with and without a policy,
//! 0 to 3 hidden layers, two also in format version 2) and truncations of one of them. Small shapes keep every seed a few KB,
//! which keeps libFuzzer's executions fast.
//!
//! ```text
//! cargo run --release --no-default-features --manifest-path fuzz/Cargo.toml --example make_emo_seeds
//! ```
//!
//! The files have no `.emo` extension (the workspace ignores `*.emo`): libFuzzer does not care.

use std::path::Path;

use emo_core::format::{Penalty, PenaltyKind, RewardRule, Rules, TerminationRule};
use emo_core::random::RandomSpec;
use emo_core::{Model, Task};

fn encode(spec: &RandomSpec<'_>, seed: u64) -> Vec<u8> {
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(seed, &mut scratch).expect("build");
    let mut bytes = vec![0u8; file.encoded_len().expect("encoded_len")];
    file.encode(&mut bytes).expect("encode");
    Model::load(&bytes).expect("a seed must load");
    bytes
}

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("seeds/emo_load");
    std::fs::create_dir_all(&dir).expect("create seeds/emo_load");
    let generic = Rules {
        penalty: Penalty { kind: PenaltyKind::Trace, lambda: 1.0 },
        reward: RewardRule::Learned,
        termination: TerminationRule::Generic { max_abs: 100.0 },
    };
    let task = |task: Task, kind| Rules {
        penalty: Penalty { kind, lambda: 0.5 },
        reward: RewardRule::Velocity(task),
        termination: TerminationRule::Task(task),
    };
    let specs: [(&str, RandomSpec<'_>); 6] = [
        // Learned reward, generic termination: any dimensions.
        (
            "generic-3x2-policy",
            RandomSpec {
                obs_dim: 3,
                act_dim: 2,
                hidden: &[8, 8],
                policy_hidden: Some(&[8]),
                rules: generic,
            },
        ),
        (
            "generic-2x1-no-hidden",
            RandomSpec {
                obs_dim: 2,
                act_dim: 1,
                hidden: &[],
                policy_hidden: Some(&[]),
                rules: generic,
            },
        ),
        (
            "generic-4x3-no-policy",
            RandomSpec {
                obs_dim: 4,
                act_dim: 3,
                hidden: &[6, 5, 4],
                policy_hidden: None,
                rules: Rules {
                    penalty: Penalty { kind: PenaltyKind::Det, lambda: 0.0 },
                    ..generic
                },
            },
        ),
        // The task rules need the task's dimensions; narrow layers keep them small.
        (
            "halfcheetah-trace",
            RandomSpec {
                obs_dim: 17,
                act_dim: 6,
                hidden: &[4],
                policy_hidden: Some(&[4]),
                rules: task(Task::HalfCheetah, PenaltyKind::Trace),
            },
        ),
        (
            "hopper-det",
            RandomSpec {
                obs_dim: 11,
                act_dim: 3,
                hidden: &[4, 4],
                policy_hidden: Some(&[3]),
                rules: task(Task::Hopper, PenaltyKind::Det),
            },
        ),
        (
            "walker2d-no-policy",
            RandomSpec {
                obs_dim: 17,
                act_dim: 6,
                hidden: &[3],
                policy_hidden: None,
                rules: task(Task::Walker2d, PenaltyKind::Trace),
            },
        ),
    ];
    for (i, (name, spec)) in specs.iter().enumerate() {
        let bytes = encode(spec, i as u64 + 1);
        std::fs::write(dir.join(name), &bytes).expect("write seed");
        println!("{name}: {} bytes", bytes.len());
    }
    // Format version 2 (bf16 weights) of two of them: the readers and kernels of both versions
    // get mutations.
    for (i, (name, spec)) in specs.iter().enumerate().filter(|(i, _)| [0, 3].contains(i)) {
        let bytes = encode(spec, i as u64 + 1);
        let file = emo_core::format::EmoFile::decode(&bytes).expect("decode");
        let mut scratch = vec![0u8; file.bf16_scratch_len()];
        let narrow = file.to_bf16(&mut scratch).expect("to_bf16");
        let mut out = vec![0u8; narrow.encoded_len().expect("encoded_len")];
        let n = narrow.encode(&mut out).expect("encode").len();
        out.truncate(n);
        Model::load(&out).expect("a seed must load");
        std::fs::write(dir.join(format!("{name}-bf16")), &out).expect("write seed");
        println!("{name}-bf16: {n} bytes");
    }
    // Truncations of the first (the target reseals the last 4 bytes as a CRC, so these reach
    // the decoder's end-of-input paths): the header only, mid-body, one float short.
    let full = encode(&specs[0].1, 1);
    for (name, len) in [
        ("truncated-header", 10),
        ("truncated-half", full.len() / 2),
        ("truncated-end", full.len() - 5),
    ] {
        std::fs::write(dir.join(name), &full[..len]).expect("write seed");
        println!("{name}: {len} bytes");
    }
}
