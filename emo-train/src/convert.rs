//! `emo-train convert`: a `.emo` file rewritten with its dense-layer weights in another type
//! (bf16 for format version 2, half the weights' bytes and a faster batch-1 query; or back to
//! `f32`, version 1, exactly), with the effect on the answers measured.
//!
//! The measure compares the two files' queries on inputs drawn around the file's own input
//! statistics (`mean + std * z`, `z` standard normal): what the model sees in use. Errors are
//! norm-wise relative, as in emo-core's reference tests: an output's error over the largest
//! `|value|` of the f32 file's answer for that output group.

use emo_core::format::WeightType;
use emo_core::rng::standard_normal;
use emo_core::{Model, SplitMix64};
use serde::Serialize;

/// How far the converted file's answers are from the original's.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Accuracy {
    /// Queries compared.
    pub samples: usize,
    /// Largest norm-wise relative error of the predicted next state `s'`.
    pub next_obs: f64,
    /// ... of the per-output log-variance (relative to `max(1, |lv|)`).
    pub log_var: f64,
    /// ... of `u(s, a)`.
    pub uncertainty: f64,
    /// ... of the reward.
    pub reward: f64,
    /// ... of the policy's action (`None` when the file has no policy).
    pub action: Option<f64>,
}

/// A converted file and what it cost in accuracy.
#[derive(Debug, Clone)]
pub struct Converted {
    /// The new file's bytes.
    pub bytes: Vec<u8>,
    /// Its format version.
    pub version: u16,
    /// Its answers against the original's.
    pub accuracy: Accuracy,
}

/// `bytes` with every dense layer's weights stored as `to`, measured on `samples` queries drawn
/// with `seed`.
pub fn convert(
    bytes: &[u8],
    to: WeightType,
    samples: usize,
    seed: u64,
) -> Result<Converted, emo_core::Error> {
    let model = Model::load(bytes)?;
    let file = model.file();
    let mut scratch = vec![0u8; file.weights_scratch_len(to)];
    let converted = file.with_weight_type(to, &mut scratch)?;
    let mut out = vec![0u8; converted.encoded_len()?];
    let len = converted.encode(&mut out)?.len();
    out.truncate(len);
    let version = converted.format_version()?;
    let accuracy = compare(&model, &Model::load(&out)?, samples, seed)?;
    Ok(Converted { bytes: out, version, accuracy })
}

/// The largest norm-wise relative errors of `b`'s answers against `a`'s.
fn compare(
    a: &Model<'_>,
    b: &Model<'_>,
    samples: usize,
    seed: u64,
) -> Result<Accuracy, emo_core::Error> {
    let norm = &a.file().dynamics.input_norm;
    let (mean, std): (Vec<f32>, Vec<f32>) = (norm.mean.iter().collect(), norm.std.iter().collect());
    let (d, n_act) = (a.obs_dim(), a.act_dim());
    let mut rng = SplitMix64::new(seed);
    let mut acc = Accuracy { samples, ..Accuracy::default() };
    let amax = |v: &[f32]| v.iter().fold(0.0f64, |m, x| m.max(f64::from(x.abs())));
    let rel = |x: &[f32], y: &[f32], scale: f64| {
        x.iter().zip(y).map(|(p, q)| f64::from((p - q).abs())).fold(0.0, f64::max)
            / scale.max(f64::MIN_POSITIVE)
    };
    let mut have_policy = a.file().policy.is_some();
    for _ in 0..samples {
        let x: Vec<f32> =
            mean.iter().zip(&std).map(|(m, s)| m + s * standard_normal(&mut rng)).collect();
        let (obs, act) = x.split_at(d);
        let answer = |m: &Model<'_>| -> Result<_, emo_core::Error> {
            let (mut next, mut var) = (vec![0.0f32; d], vec![0.0f32; d + 1]);
            let step = m.predict(obs, act, &mut next, &mut var)?;
            let (mut mu, mut lv) = (vec![0.0f32; d + 1], vec![0.0f32; d + 1]);
            m.gaussian(obs, act, &mut mu, &mut lv)?;
            Ok((step, next, lv))
        };
        let (sa, na, la) = answer(a)?;
        let (sb, nb, lb) = answer(b)?;
        acc.next_obs = acc.next_obs.max(rel(&na, &nb, amax(&na)));
        acc.log_var = acc.log_var.max(rel(&la, &lb, amax(&la).max(1.0)));
        acc.uncertainty = acc.uncertainty.max(rel(
            &[sa.uncertainty],
            &[sb.uncertainty],
            f64::from(sa.uncertainty.abs()),
        ));
        acc.reward =
            acc.reward.max(rel(&[sa.reward], &[sb.reward], f64::from(sa.reward.abs()).max(1.0)));
        if have_policy {
            let (mut pa, mut pb) = (vec![0.0f32; n_act], vec![0.0f32; n_act]);
            match (a.act(obs, &mut pa), b.act(obs, &mut pb)) {
                (Ok(()), Ok(())) => {
                    let e = rel(&pa, &pb, amax(&pa).max(1.0));
                    acc.action = Some(acc.action.unwrap_or(0.0).max(e));
                }
                _ => have_policy = false,
            }
        }
    }
    Ok(acc)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bf16_halves_the_weights_and_f32_restores_them_exactly() {
        let original = crate::inspect::random_file(4, false).unwrap();
        let narrow = convert(&original, WeightType::Bf16, 200, 1).unwrap();
        assert_eq!(narrow.version, emo_core::format::FORMAT_VERSION_BF16);
        let weights = |b: &[u8]| -> usize {
            Model::load(b).unwrap().file().layers().map(|l| l.weight.as_bytes().len()).sum()
        };
        assert_eq!(2 * weights(&narrow.bytes), weights(&original));
        // bf16 keeps 8 bits of mantissa: answers move, by about its rounding and no more.
        let acc = &narrow.accuracy;
        assert!(acc.next_obs > 0.0 && acc.next_obs < 0.05, "{acc:?}");
        assert!(acc.action.is_some_and(|e| e > 0.0 && e < 0.05), "{acc:?}");
        // Back to f32: the bf16 values exactly, so a second narrowing changes nothing.
        let wide = convert(&narrow.bytes, WeightType::F32, 200, 1).unwrap();
        assert_eq!(wide.version, emo_core::format::FORMAT_VERSION);
        assert_eq!(wide.accuracy.next_obs, 0.0);
        assert_eq!(convert(&wide.bytes, WeightType::Bf16, 10, 1).unwrap().bytes, narrow.bytes);
    }

    #[test]
    fn rounding_is_to_nearest_even() {
        let bf = |x: f32| emo_core::format::bf16_to_f32(emo_core::format::f32_to_bf16(x));
        assert_eq!(bf(1.0), 1.0);
        // 1 + 2^-8 lies halfway between 1 and 1 + 2^-7: ties go to the even mantissa, 1.
        assert_eq!(bf(1.0 + 2f32.powi(-8)), 1.0);
        assert_eq!(bf(1.0 + 3.0 * 2f32.powi(-8)), 1.0 + 2.0 * 2f32.powi(-7));
        assert!(bf(f32::NAN).is_nan());
        // Everywhere else within half a unit of bf16's last place: at most 2^-8 relative.
        let mut rng = SplitMix64::new(3);
        for _ in 0..10_000 {
            let x =
                standard_normal(&mut rng) * 10f32.powi((standard_normal(&mut rng) * 5.0) as i32);
            assert!(((bf(x) - x) / x).abs() <= 2f32.powi(-8), "{x} -> {}", bf(x));
        }
    }
}
