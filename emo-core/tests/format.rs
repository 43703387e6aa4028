//! The `.emo` format: exact round trips, and every corruption refused without a panic.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

mod common;

use common::model_bytes;
use emo_core::format::{
    crc32, EmoFile, F32s, CHECKSUM_LEN, FORMAT_VERSION, FORMAT_VERSION_BF16, HEADER_LEN, MAGIC,
};
use emo_core::random::RandomSpec;
use emo_core::{Error, Model, Part};

/// A small model with every optional part present, so an exhaustive sweep stays fast.
fn small() -> RandomSpec<'static> {
    RandomSpec {
        obs_dim: 3,
        act_dim: 2,
        hidden: &[4, 3],
        policy_hidden: Some(&[2]),
        ..common_small_rules()
    }
}

fn common_small_rules() -> RandomSpec<'static> {
    RandomSpec {
        rules: emo_core::format::Rules {
            penalty: emo_core::format::Penalty {
                kind: emo_core::format::PenaltyKind::Det,
                lambda: 0.7,
            },
            reward: emo_core::format::RewardRule::Learned,
            termination: emo_core::format::TerminationRule::Generic { max_abs: 100.0 },
        },
        ..RandomSpec::halfcheetah()
    }
}

/// Replacement bytes for an edited array (leaked: a test's few hundred bytes).
fn leak(v: Vec<u8>) -> F32s<'static> {
    F32s::from_le_bytes(Box::leak(v.into_boxed_slice()))
}

/// Re-seals `bytes` with a correct checksum, so the parser and validation see the damage.
fn reseal(bytes: &mut [u8]) {
    if bytes.len() >= HEADER_LEN + CHECKSUM_LEN {
        let n = bytes.len() - CHECKSUM_LEN;
        let crc = crc32(&bytes[..n]);
        bytes[n..].copy_from_slice(&crc.to_le_bytes());
    }
}

#[test]
fn encode_decode_round_trip_is_exact() {
    for spec in [small(), RandomSpec::halfcheetah()] {
        let bytes = model_bytes(&spec, 42);
        let file = EmoFile::decode(&bytes).unwrap();
        let mut scratch = vec![0u8; spec.scratch_len()];
        let original = spec.build(42, &mut scratch).unwrap();
        assert_eq!(file, original, "decoded file equals the one encoded");
        let mut again = vec![0u8; file.encoded_len().unwrap()];
        assert_eq!(
            file.encode(&mut again).unwrap(),
            &bytes[..],
            "re-encoding gives the same bytes"
        );
        // Weights are borrowed from the input, not copied.
        let w = file.dynamics.trunk[0].weight.as_bytes();
        let range = bytes.as_ptr_range();
        assert!(range.contains(&w.as_ptr()), "weights point into the file bytes");
    }
}

#[test]
fn header_is_magic_then_version() {
    let bytes = model_bytes(&small(), 1);
    assert_eq!(&bytes[..8], &MAGIC);
    assert_eq!(u16::from_le_bytes([bytes[8], bytes[9]]), FORMAT_VERSION);
}

#[test]
fn every_truncation_is_refused() {
    let bytes = model_bytes(&small(), 3);
    for n in 0..bytes.len() {
        let err = Model::load(&bytes[..n]).expect_err("a truncated file must not load");
        if n < HEADER_LEN + CHECKSUM_LEN {
            assert!(matches!(err, Error::Truncated { .. }), "length {n}: {err}");
        }
        // With a valid checksum over the shorter bytes, the parser itself must notice (cutting
        // exactly the checksum and resealing rebuilds the original file).
        if n == bytes.len() - CHECKSUM_LEN {
            continue;
        }
        let mut cut = bytes[..n].to_vec();
        cut.extend_from_slice(&[0; CHECKSUM_LEN]);
        reseal(&mut cut);
        assert!(Model::load(&cut).is_err(), "length {n} resealed loaded");
    }
}

#[test]
fn every_single_bit_flip_is_refused_or_still_validates() {
    let bytes = model_bytes(&small(), 4);
    let (mut refused, mut resealed_refused, mut resealed_valid) = (0, 0, 0);
    for i in 0..bytes.len() {
        for bit in 0..8 {
            let mut b = bytes.clone();
            b[i] ^= 1 << bit;
            // The checksum catches every single-bit flip.
            assert!(Model::load(&b).is_err(), "flip of byte {i} bit {bit} loaded");
            refused += 1;
            // Resealed, the damage reaches the parser and validation: an error, or a model
            // that validated (a flipped weight), never a panic.
            reseal(&mut b);
            let loaded = Model::load(&b);
            match loaded {
                Err(_) => resealed_refused += 1,
                Ok(m) => {
                    resealed_valid += 1;
                    let (mut next, mut var) = (vec![0.0; m.obs_dim()], vec![0.0; m.out_dim()]);
                    let _ = m.predict(
                        &vec![0.1; m.obs_dim()],
                        &vec![0.1; m.act_dim()],
                        &mut next,
                        &mut var,
                    );
                }
            }
        }
    }
    eprintln!(
        "{refused} flips refused; resealed: {resealed_refused} refused, {resealed_valid} validated"
    );
    assert!(resealed_refused > 0 && resealed_valid > 0, "the sweep exercised both outcomes");
}

#[test]
fn garbage_and_empty_inputs_are_refused() {
    assert!(matches!(Model::load(&[]), Err(Error::Truncated { .. })));
    assert!(matches!(Model::load(b"\x89EM"), Err(Error::Truncated { .. })));
    assert!(matches!(Model::load(b"not an emo file at all"), Err(Error::BadMagic { .. })));
    let mut rng = common::TestRng::new(9);
    for len in [10usize, 100, 1000] {
        let mut junk: Vec<u8> = MAGIC.iter().copied().chain(FORMAT_VERSION.to_le_bytes()).collect();
        junk.extend((0..len).map(|_| rng.next_u64() as u8));
        assert!(Model::load(&junk).is_err());
        reseal(&mut junk);
        assert!(Model::load(&junk).is_err());
    }
}

#[test]
fn other_versions_are_refused() {
    let mut bytes = model_bytes(&small(), 5);
    bytes[8..10].copy_from_slice(&3u16.to_le_bytes());
    reseal(&mut bytes);
    assert_eq!(
        Model::load(&bytes).unwrap_err(),
        Error::UnsupportedVersion { found: 3, supported: FORMAT_VERSION_BF16 }
    );
    // An f32 file relabelled as version 2 (bf16 weights) is refused by its weights' size, not
    // read as bf16 garbage.
    bytes[8..10].copy_from_slice(&FORMAT_VERSION_BF16.to_le_bytes());
    reseal(&mut bytes);
    assert!(
        matches!(Model::load(&bytes).unwrap_err(), Error::Shape { what: "weight", .. }),
        "{:?}",
        Model::load(&bytes).unwrap_err()
    );
}

#[test]
fn trailing_bytes_are_refused() {
    let mut bytes = model_bytes(&small(), 6);
    let n = bytes.len() - CHECKSUM_LEN;
    bytes.insert(n, 0);
    reseal(&mut bytes);
    assert_eq!(Model::load(&bytes).unwrap_err(), Error::TrailingBytes { count: 1 });
}

/// Builds the small file, lets `edit` damage it, encodes it and returns what loading says.
fn load_edited(edit: impl FnOnce(&mut EmoFile<'_>)) -> Result<(), Error> {
    let spec = small();
    let mut scratch = vec![0u8; spec.scratch_len()];
    let mut file = spec.build(8, &mut scratch).unwrap();
    edit(&mut file);
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    Model::load(&bytes).map(|_| ())
}

#[test]
fn non_finite_weights_are_refused() {
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let err = load_edited(|f| {
            let mut w = f.dynamics.trunk[1].weight.as_bytes().to_vec();
            w[4 * 5..4 * 6].copy_from_slice(&bad.to_le_bytes());
            f.dynamics.trunk[1].weight = leak(w).into();
        })
        .unwrap_err();
        assert_eq!(err, Error::NonFinite { part: Part::Trunk(1), what: "weight", index: 5 });
    }
    let err = load_edited(|f| {
        let mut v = f.policy.as_ref().unwrap().action_high.as_bytes().to_vec();
        v[..4].copy_from_slice(&f32::NAN.to_le_bytes());
        f.policy.as_mut().unwrap().action_high = leak(v);
    })
    .unwrap_err();
    assert_eq!(err, Error::NonFinite { part: Part::ActionBounds, what: "action_high", index: 0 });
}

#[test]
fn inconsistent_shapes_and_values_are_refused_with_the_part_named() {
    let err = load_edited(|f| f.dynamics.trunk[1].fan_in = 5).unwrap_err();
    assert_eq!(err, Error::Shape { part: Part::Trunk(1), what: "fan_in", expected: 4, found: 5 });
    let err = load_edited(|f| f.dynamics.mean_head.fan_out = 3).unwrap_err();
    assert_eq!(err, Error::Shape { part: Part::MeanHead, what: "fan_out", expected: 4, found: 3 });
    let err = load_edited(|f| {
        let b = f.dynamics.log_var_head.bias.as_bytes();
        f.dynamics.log_var_head.bias = F32s::from_le_bytes(&b[..b.len() - 4]);
    })
    .unwrap_err();
    assert_eq!(err, Error::Shape { part: Part::LogVarHead, what: "bias", expected: 4, found: 3 });
    let err = load_edited(|f| f.rules.penalty.lambda = -1.0).unwrap_err();
    assert!(matches!(err, Error::InvalidValue { part: Part::Penalty, .. }), "{err}");
    let err = load_edited(|f| f.dynamics.obs_dim = 0).unwrap_err();
    assert!(matches!(err, Error::InvalidValue { part: Part::InputNorm, .. }), "{err}");
    let err = load_edited(|f| f.dynamics.obs_dim = 1000).unwrap_err();
    assert!(matches!(err, Error::TooLarge { what: "obs_dim", max: 128, found: 1000, .. }), "{err}");
    let err = load_edited(|f| {
        f.rules.reward = emo_core::format::RewardRule::Velocity(emo_core::Task::Hopper);
    })
    .unwrap_err();
    assert_eq!(
        err,
        Error::Shape { part: Part::Rules, what: "obs_dim of the task", expected: 11, found: 3 }
    );
    let err = load_edited(|f| {
        let std = vec![0u8; f.dynamics.input_norm.std.as_bytes().len()];
        f.dynamics.input_norm.std = leak(std);
    })
    .unwrap_err();
    assert!(
        matches!(err, Error::InvalidValue { part: Part::InputNorm, reason: "std must be > 0" }),
        "{err}"
    );
    let err = load_edited(|f| {
        let max = f.dynamics.log_var_min;
        f.dynamics.log_var_max = max;
    })
    .unwrap_err();
    assert!(matches!(err, Error::InvalidValue { part: Part::LogVarBounds, .. }), "{err}");
    let err = load_edited(|f| {
        let n = f.dynamics.log_var_min.iter().len();
        f.dynamics.log_var_min = common::leak(&vec![-1e8; n]);
    })
    .unwrap_err();
    assert!(matches!(err, Error::InvalidValue { part: Part::LogVarBounds, .. }), "{err}");
    assert!(err.to_string().contains("log_var_min below"), "{err}");
    // An action span past f32's range: every action would be infinite or NaN.
    let err = load_edited(|f| {
        let p = f.policy.as_mut().unwrap();
        let n = p.action_low.iter().len();
        p.action_low = common::leak(&vec![-2e38; n]);
        p.action_high = common::leak(&vec![2e38; n]);
    })
    .unwrap_err();
    assert_eq!(
        err,
        Error::InvalidValue {
            part: Part::ActionBounds,
            reason: "action_high - action_low overflows f32"
        }
    );
    // And the untouched file loads: the edits above are what was refused.
    load_edited(|_| {}).unwrap();
}

#[test]
fn random_specs_past_the_limits_are_refused_naming_the_trunk() {
    let mut scratch = vec![0u8; 1 << 16];
    // Nine policy layers: the policy trunk named, with its own count.
    let spec = RandomSpec { policy_hidden: Some(&[2; 9]), ..small() };
    assert_eq!(spec.scratch_len(), usize::MAX);
    assert_eq!(
        spec.build(1, &mut scratch).unwrap_err(),
        Error::TooLarge { part: Part::PolicyTrunk(0), what: "layer count", max: 8, found: 9 }
    );
    // Widths whose sizes would overflow: refused before any size is computed from them.
    let spec = RandomSpec { hidden: &[4, u32::MAX, u32::MAX], ..small() };
    assert_eq!(spec.scratch_len(), usize::MAX);
    assert_eq!(
        spec.build(1, &mut scratch).unwrap_err(),
        Error::TooLarge {
            part: Part::Trunk(1),
            what: "width",
            max: emo_core::random::SPEC_MAX_WIDTH,
            found: u32::MAX as usize
        }
    );
    // A width past what a file may hold still builds: the file a loader refuses as too large.
    let spec = RandomSpec { hidden: &[600], policy_hidden: None, ..small() };
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(1, &mut scratch).unwrap();
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    assert!(matches!(Model::load(&bytes), Err(Error::TooLarge { .. })));
}

#[test]
fn encoding_into_a_short_buffer_is_an_error() {
    let spec = small();
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(1, &mut scratch).unwrap();
    let n = file.encoded_len().unwrap();
    let mut buf = vec![0u8; n - 1];
    assert_eq!(
        file.encode(&mut buf).unwrap_err(),
        Error::BufferTooSmall { needed: n, found: n - 1 }
    );
    let mut short = vec![0u8; spec.scratch_len() - 1];
    assert!(matches!(spec.build(1, &mut short), Err(Error::BufferTooSmall { .. })));
}

#[test]
fn errors_say_what_is_wrong() {
    let e = Error::Shape { part: Part::Trunk(2), what: "fan_in", expected: 200, found: 201 };
    assert_eq!(e.to_string(), "dynamics trunk layer 2: fan_in has size 201, expected 200");
    let e = Error::UnsupportedVersion { found: 9, supported: 2 };
    assert_eq!(
        e.to_string(),
        ".emo format version 9 is not supported (this library reads versions 1 to 2)"
    );
}

#[test]
fn log_variance_bounds_whose_penalty_can_overflow_are_refused_at_load() {
    use emo_core::format::PenaltyKind;
    let spec = RandomSpec::halfcheetah();
    // log_var_max = 100: Sigma = e^100 and u = inf would be answered as Ok.
    let bytes =
        common::edited_bytes(&spec, 1, |f| f.dynamics.log_var_max = common::leak(&[100.0; 18]));
    let e = Model::load(&bytes).unwrap_err();
    assert!(matches!(e, Error::InvalidValue { part: Part::LogVarBounds, .. }), "{e}");
    // The det penalty of a wide model: 0.5 * 101 * 2 = 101 > ln(f32::MAX), though every single
    // variance (e^2) is small; 1.5 (75.75) loads.
    let wide = RandomSpec {
        obs_dim: 100,
        act_dim: 40,
        hidden: &[64],
        policy_hidden: None,
        rules: emo_core::format::Rules {
            penalty: emo_core::format::Penalty { kind: PenaltyKind::Det, lambda: 1.0 },
            reward: emo_core::format::RewardRule::Learned,
            termination: emo_core::format::TerminationRule::Generic { max_abs: 50.0 },
        },
    };
    let with_max = |max: f32| {
        common::edited_bytes(&wide, 1, |f| f.dynamics.log_var_max = common::leak(&[max; 101]))
    };
    let e = Model::load(&with_max(2.0)).unwrap_err();
    assert!(matches!(e, Error::InvalidValue { part: Part::LogVarBounds, .. }), "{e}");
    assert!(e.to_string().contains("det"), "{e}");
    Model::load(&with_max(1.5)).unwrap();
}

#[test]
fn the_trainer_can_check_log_variance_bounds_before_training() {
    use emo_core::format::PenaltyKind::{Det, Trace};
    use emo_core::validate::{
        check_log_var_bounds, log_var_bounds_ok, log_var_ceiling, LOG_VAR_LIMIT,
    };
    assert!((LOG_VAR_LIMIT - (f64::from(f32::MAX).ln() - 1.0)).abs() < 1e-12);
    // The paper's bounds at halfcheetah's 18 outputs.
    assert!(log_var_bounds_ok(Trace, &[-10.0; 18], &[0.5; 18]));
    assert!(log_var_bounds_ok(Det, &[-10.0; 18], &[0.5; 18]));
    // The soft clamp's largest output: max + ln(1 + e^(min - max)), up to ln 2 above max.
    let c = log_var_ceiling(-10.0, 0.5);
    assert!((c - (0.5 + (-10.5f64).exp().ln_1p())).abs() < 1e-12, "{c}");
    assert!((log_var_ceiling(3.0, 3.0 + 1e-6) - (3.0 + 2f64.ln())).abs() < 1e-5);
    // One variance: its ceiling at most ln(f32::MAX) - 1 = 87.72.
    assert!(log_var_bounds_ok(Trace, &[-10.0], &[87.7]));
    assert!(!log_var_bounds_ok(Trace, &[-10.0], &[88.0]));
    assert!(!log_var_bounds_ok(Det, &[-10.0, -200.0], &[88.0, -100.0]), "det: each variance too");
    // ... the clamp's overshoot included: 87.1 + ln(1 + e^-0.1) = 87.74.
    assert!(!log_var_bounds_ok(Trace, &[87.0], &[87.1]));
    // Trace: ln(sum e^ceiling) <= 87.72, so 129 outputs may reach 87.72 - ln 129 = 82.86.
    assert!(log_var_bounds_ok(Trace, &[-10.0; 129], &[82.8; 129]));
    assert!(!log_var_bounds_ok(Trace, &[-10.0; 129], &[82.9; 129]));
    // Det: 0.5 * sum of ceilings <= 87.72, so 129 outputs may reach 1.36 each...
    assert!(log_var_bounds_ok(Det, &[-10.0; 129], &[1.35; 129]));
    assert!(!log_var_bounds_ok(Det, &[-10.0; 129], &[1.37; 129]));
    // ... and negative ones make room for others.
    assert!(log_var_bounds_ok(Det, &[-87.0, -10.0], &[-80.0, 80.0]));
    // A lower bound past -87.72 (a variance of 0 in f32) is refused: the clamp
    // `min + softplus(lv - min)` would round the log-variance to the bound's scale.
    assert!(!log_var_bounds_ok(Trace, &[-1e8], &[0.5]));
    assert!(!log_var_bounds_ok(Trace, &[-88.0], &[0.5]));
    assert!(log_var_bounds_ok(Trace, &[-87.7], &[0.5]));
    // What a loader refuses anyway.
    assert!(!log_var_bounds_ok(Trace, &[1.0], &[0.0]), "min above max");
    assert!(!log_var_bounds_ok(Trace, &[0.0], &[f32::NAN]));
    assert!(!log_var_bounds_ok(Trace, &[0.0, 0.0], &[1.0]), "lengths differ");
    assert!(!log_var_bounds_ok(Trace, &[], &[]), "no outputs");
    // The typed error is the loader's.
    let e = check_log_var_bounds(Det, &[-10.0; 129], &[1.37; 129]).unwrap_err();
    assert!(matches!(e, Error::InvalidValue { part: Part::LogVarBounds, .. }), "{e}");
    assert!(e.to_string().contains("det"), "{e}");
}

#[test]
fn bounds_at_the_limit_keep_every_answer_finite() {
    use emo_core::format::PenaltyKind;
    use emo_core::validate::{log_var_bounds_ok, LOG_VAR_LIMIT};
    // Every raw log-variance 1e30: the soft clamp answers its ceiling for every output, with
    // log_var_max as large as the rule allows (a hair below the limit).
    for kind in [PenaltyKind::Trace, PenaltyKind::Det] {
        let limit = match kind {
            PenaltyKind::Trace => LOG_VAR_LIMIT - 18f64.ln(),
            PenaltyKind::Det => 2.0 * LOG_VAR_LIMIT / 18.0,
        } as f32;
        let max = [limit - 1e-4; 18];
        assert!(log_var_bounds_ok(kind, &[-10.0; 18], &max), "{kind:?}: {max:?}");
        let spec = RandomSpec::halfcheetah();
        let bytes = common::edited_bytes(&spec, 1, |f| {
            f.rules.penalty.kind = kind;
            f.dynamics.log_var_max = common::leak(&max);
            let head = &mut f.dynamics.log_var_head;
            head.weight = common::leak(&vec![0.0; 200 * 18]).into();
            head.bias = common::leak(&[1e30; 18]);
        });
        let mut m = Model::load(&bytes).unwrap();
        for kernel in common::kernels_to_test() {
            assert!(m.set_kernel(kernel));
            let (mut next, mut var) = ([0.0f32; 17], [0.0f32; 18]);
            let s = m.predict(&[0.1; 17], &[0.1; 6], &mut next, &mut var).unwrap();
            let mut rng = emo_core::SplitMix64::new(1);
            m.sample(&[0.1; 17], &[0.1; 6], &mut rng, &mut next, &mut var).unwrap();
            // u near its largest: sqrt(f32::MAX / e) for the trace, f32::MAX / e for det.
            let near = match kind {
                PenaltyKind::Trace => 1e18,
                PenaltyKind::Det => 1e37,
            };
            assert!(s.uncertainty > near, "{kind:?} {kernel:?}: u = {}", s.uncertainty);
        }
    }
}

/// The largest file the limits allow: every dimension and layer count at its maximum, every
/// optional part present, the provenance strings `MAX_PROVENANCE` bytes together.
fn largest_file(extra_provenance: usize) -> Vec<u8> {
    use emo_core::format::{Penalty, PenaltyKind, RewardRule, Rules, TerminationRule};
    use emo_core::limits::{MAX_ACT, MAX_LAYERS, MAX_OBS, MAX_PROVENANCE, MAX_WIDTH};
    let widths = [MAX_WIDTH as u32; MAX_LAYERS];
    let spec = RandomSpec {
        obs_dim: MAX_OBS as u16,
        act_dim: MAX_ACT as u16,
        hidden: &widths,
        policy_hidden: Some(&widths),
        rules: Rules {
            penalty: Penalty { kind: PenaltyKind::Trace, lambda: 1.0 },
            reward: RewardRule::Learned,
            termination: TerminationRule::Generic { max_abs: 100.0 },
        },
    };
    let mut scratch = vec![0u8; spec.scratch_len()];
    let mut file = spec.build(u64::MAX, &mut scratch).unwrap();
    let p = &file.provenance;
    let used = p.trainer.len() + p.dataset.len() + p.dataset_sha256.len();
    let config = "x".repeat(MAX_PROVENANCE - used + extra_provenance);
    file.provenance.config = Box::leak(config.into_boxed_str());
    let mut bytes = vec![0u8; file.encoded_len().unwrap()];
    file.encode(&mut bytes).unwrap();
    bytes
}

#[test]
fn no_valid_file_is_longer_than_max_file_len() {
    use emo_core::limits::{MAX_FILE_LEN, MAX_PROVENANCE};
    let bytes = largest_file(0);
    Model::load(&bytes).unwrap();
    assert!(bytes.len() <= MAX_FILE_LEN, "{} > {MAX_FILE_LEN}", bytes.len());
    // The bound is the largest file, not a guess: only the varint of the seed and of the
    // strings' lengths, and the reward rule's task byte, can be longer than here.
    eprintln!("largest valid file: {} bytes; MAX_FILE_LEN {MAX_FILE_LEN}", bytes.len());
    assert!(MAX_FILE_LEN - bytes.len() <= 16, "{} bytes of slack", MAX_FILE_LEN - bytes.len());
    // One provenance byte more is refused...
    let e = Model::load(&largest_file(1)).unwrap_err();
    assert_eq!(
        e,
        Error::TooLarge {
            part: Part::Provenance,
            what: "bytes of provenance strings",
            max: MAX_PROVENANCE,
            found: MAX_PROVENANCE + 1
        }
    );
    // ... and bytes past MAX_FILE_LEN are refused before the checksum is computed over them.
    let mut long = bytes.clone();
    long.resize(MAX_FILE_LEN + 1, 0);
    let e = Model::load(&long).unwrap_err();
    assert_eq!(
        e,
        Error::TooLarge {
            part: Part::File,
            what: "length in bytes",
            max: MAX_FILE_LEN,
            found: MAX_FILE_LEN + 1
        }
    );
}
