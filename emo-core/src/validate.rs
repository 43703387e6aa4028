//! Checks that a decoded file's parts fit together, so that a query can never index out of
//! bounds, overflow a fixed buffer or compute with NaN weights.
//!
//! Everything a query relies on is checked here once, at load: after [`validate`] succeeds the
//! forward pass needs no checks of its own beyond the caller's argument lengths.
//!
//! One check is public on its own, for a trainer to refuse a configuration before it trains a
//! model no loader would take: [`check_log_var_bounds`] (and [`log_var_bounds_ok`]), the rule
//! that keeps every variance and the penalty `u(s, a)` finite in f32.

use crate::error::{Error, Part};
use crate::format::{
    Dynamics, EmoFile, F32s, Layer, Normalisation, PenaltyKind, Policy, Provenance, RewardRule,
    Rules, TerminationRule, Weights,
};
use crate::limits::{MAX_ACT, MAX_OBS, MAX_PROVENANCE, MAX_WIDTH};

/// Checks every shape, bound and value of `file`.
pub fn validate(file: &EmoFile<'_>) -> Result<(), Error> {
    dynamics(&file.dynamics)?;
    rules(&file.rules, &file.dynamics)?;
    let (min, max) = (file.dynamics.log_var_min, file.dynamics.log_var_max);
    penalty_fits(file.rules.penalty.kind, min.iter().zip(max.iter()))?;
    if let Some(policy) = &file.policy {
        self::policy(policy, &file.dynamics)?;
    }
    provenance(&file.provenance)
}

/// The largest natural logarithm a file may let a variance `Sigma_i`, the trace `tr Sigma`
/// (trace penalty) or `u = sqrt(det Sigma)` (det penalty) reach: `ln(f32::MAX) - 1`. The factor
/// `e` left below `f32::MAX` is headroom for the f32 rounding of the kernels' soft clamp, of
/// `exp` and of the sums (all far smaller); `lambda * u` is checked per query, since `lambda`
/// may be any finite value.
pub const LOG_VAR_LIMIT: f64 = 87.722_839_052_068_35;

/// The largest log-variance the soft clamp ([`crate::network::bound_log_var`]) can answer for
/// bounds `min < max`: its value at a raw log-variance of `+inf`,
/// `max + ln(1 + e^(min - max))`, which is above `max` by up to `ln 2`.
pub fn log_var_ceiling(min: f32, max: f32) -> f64 {
    let (min, max) = (f64::from(min), f64::from(max));
    max + libm::log1p(libm::exp(min - max))
}

/// Checks log-variance bounds as a loader does for a file with this penalty kind: one `min`
/// and one `max` per output (`d + 1`, at least one), finite, `min < max`, and, with
/// `c_i = log_var_ceiling(min_i, max_i)`, every `c_i <= LOG_VAR_LIMIT` and
/// - trace: `ln(sum_i e^c_i) <= LOG_VAR_LIMIT`,
/// - det: `0.5 * sum_i c_i <= LOG_VAR_LIMIT`,
///
/// so that no query can answer an infinite variance or `u`. The error is the loader's
/// ([`Error::InvalidValue`] or [`Error::Shape`] on [`Part::LogVarBounds`]).
pub fn check_log_var_bounds(kind: PenaltyKind, min: &[f32], max: &[f32]) -> Result<(), Error> {
    if min.len() != max.len() {
        return Err(Error::Shape {
            part: Part::LogVarBounds,
            what: "log_var_max",
            expected: min.len(),
            found: max.len(),
        });
    }
    if min.is_empty() {
        return Err(Error::InvalidValue { part: Part::LogVarBounds, reason: "a dimension is 0" });
    }
    penalty_fits(kind, min.iter().copied().zip(max.iter().copied()))
}

/// Whether [`check_log_var_bounds`] accepts the bounds.
pub fn log_var_bounds_ok(kind: PenaltyKind, min: &[f32], max: &[f32]) -> bool {
    check_log_var_bounds(kind, min, max).is_ok()
}

/// The rule of [`check_log_var_bounds`] on `(min, max)` pairs, in f64 so that the check itself
/// cannot overflow.
fn penalty_fits(kind: PenaltyKind, bounds: impl Iterator<Item = (f32, f32)>) -> Result<(), Error> {
    let refuse = |reason| Err(Error::InvalidValue { part: Part::LogVarBounds, reason });
    let (mut sum_exp, mut sum) = (0.0f64, 0.0f64);
    for (min, max) in bounds {
        if !(min.is_finite() && max.is_finite()) {
            return refuse("log-variance bounds must be finite");
        }
        if min >= max {
            return refuse("log_var_min must be below log_var_max");
        }
        // Below -LOG_VAR_LIMIT a variance is 0 in f32 anyway, and the clamp
        // `min + softplus(lv - min)` would lose the log-variance's digits to the size of `min`
        // (at -1e8 every answer rounds to a multiple of 8): refused, not answered wrongly.
        if f64::from(min) < -LOG_VAR_LIMIT {
            return refuse(
                "log_var_min below -(ln(f32::MAX) - 1): the clamp would round every \
                 log-variance to the scale of the bound",
            );
        }
        let ceiling = log_var_ceiling(min, max);
        if ceiling > LOG_VAR_LIMIT {
            return refuse(
                "log_var_max lets a variance overflow f32 (max + ln(1 + e^(min - max)) above \
                 ln(f32::MAX) - 1)",
            );
        }
        sum_exp += libm::exp(ceiling);
        sum += ceiling;
    }
    match kind {
        PenaltyKind::Trace if libm::log(sum_exp) > LOG_VAR_LIMIT => refuse(
            "log_var_max lets the trace penalty overflow f32 (ln of the largest sum of variances \
             above ln(f32::MAX) - 1)",
        ),
        PenaltyKind::Det if 0.5 * sum > LOG_VAR_LIMIT => refuse(
            "log_var_max lets the det penalty overflow f32 (half the largest sum of \
             log-variances above ln(f32::MAX) - 1)",
        ),
        _ => Ok(()),
    }
}

/// The provenance strings together within [`MAX_PROVENANCE`], which bounds the file's length.
fn provenance(p: &Provenance<'_>) -> Result<(), Error> {
    let found = p.trainer.len() + p.dataset.len() + p.dataset_sha256.len() + p.config.len();
    if found > MAX_PROVENANCE {
        return Err(Error::TooLarge {
            part: Part::Provenance,
            what: "bytes of provenance strings",
            max: MAX_PROVENANCE,
            found,
        });
    }
    Ok(())
}

fn dynamics(d: &Dynamics<'_>) -> Result<(), Error> {
    let obs = usize::from(d.obs_dim);
    let act = usize::from(d.act_dim);
    dim(Part::InputNorm, "obs_dim", obs, MAX_OBS)?;
    dim(Part::InputNorm, "act_dim", act, MAX_ACT)?;
    normalisation(Part::InputNorm, &d.input_norm, obs + act)?;
    let hidden = trunk(&d.trunk, obs + act, Part::Trunk)?;
    layer(Part::MeanHead, &d.mean_head, hidden, Some(obs + 1))?;
    layer(Part::LogVarHead, &d.log_var_head, hidden, Some(obs + 1))?;
    array(Part::LogVarBounds, "log_var_min", &d.log_var_min, obs + 1)?;
    array(Part::LogVarBounds, "log_var_max", &d.log_var_max, obs + 1)?;
    if d.log_var_min.iter().zip(d.log_var_max.iter()).any(|(lo, hi)| lo >= hi) {
        return Err(Error::InvalidValue {
            part: Part::LogVarBounds,
            reason: "log_var_min must be below log_var_max",
        });
    }
    Ok(())
}

fn rules(r: &Rules, d: &Dynamics<'_>) -> Result<(), Error> {
    let lambda = r.penalty.lambda;
    if !lambda.is_finite() || lambda < 0.0 {
        return Err(Error::InvalidValue {
            part: Part::Penalty,
            reason: "lambda must be finite and >= 0",
        });
    }
    let task = match (r.reward, r.termination) {
        (RewardRule::Velocity(t), _) | (_, TerminationRule::Task(t)) => Some(t),
        _ => None,
    };
    if let TerminationRule::Generic { max_abs } = r.termination {
        if !(max_abs.is_finite() && max_abs > 0.0) {
            return Err(Error::InvalidValue {
                part: Part::Rules,
                reason: "generic termination max_abs must be finite and > 0",
            });
        }
    }
    if let (RewardRule::Velocity(a), TerminationRule::Task(b)) = (r.reward, r.termination) {
        if a != b {
            return Err(Error::InvalidValue {
                part: Part::Rules,
                reason: "reward rule and termination rule name different tasks",
            });
        }
    }
    if let Some(t) = task {
        let (obs, act) = (usize::from(d.obs_dim), usize::from(d.act_dim));
        if obs != t.obs_dim() {
            return Err(Error::Shape {
                part: Part::Rules,
                what: "obs_dim of the task",
                expected: t.obs_dim(),
                found: obs,
            });
        }
        if act != t.act_dim() {
            return Err(Error::Shape {
                part: Part::Rules,
                what: "act_dim of the task",
                expected: t.act_dim(),
                found: act,
            });
        }
    }
    Ok(())
}

fn policy(p: &Policy<'_>, d: &Dynamics<'_>) -> Result<(), Error> {
    let obs = usize::from(d.obs_dim);
    let act = usize::from(d.act_dim);
    if let Some(norm) = &p.obs_norm {
        normalisation(Part::PolicyNorm, norm, obs)?;
    }
    let hidden = trunk(&p.trunk, obs, Part::PolicyTrunk)?;
    layer(Part::PolicyHead, &p.mean_head, hidden, Some(act))?;
    array(Part::ActionBounds, "action_low", &p.action_low, act)?;
    array(Part::ActionBounds, "action_high", &p.action_high, act)?;
    for (lo, hi) in p.action_low.iter().zip(p.action_high.iter()) {
        let reason = if lo >= hi {
            "action_low must be below action_high"
        } else if !(hi - lo).is_finite() {
            // The action is `low + (tanh + 1) / 2 * (high - low)`: a span past f32's range
            // would make every action infinite or NaN.
            "action_high - action_low overflows f32"
        } else {
            continue;
        };
        return Err(Error::InvalidValue { part: Part::ActionBounds, reason });
    }
    Ok(())
}

/// Checks a chain of hidden layers fed `fan_in` inputs; returns the width of the last.
fn trunk(layers: &[Layer<'_>], fan_in: usize, part: fn(u8) -> Part) -> Result<usize, Error> {
    let mut width = fan_in;
    for (i, l) in layers.iter().enumerate() {
        // MAX_LAYERS < 256, so the index fits (heapless refused longer trunks while decoding).
        let p = part(u8::try_from(i).unwrap_or(u8::MAX));
        layer(p, l, width, None)?;
        width = l.fan_out as usize;
    }
    Ok(width)
}

fn layer(part: Part, l: &Layer<'_>, fan_in: usize, fan_out: Option<usize>) -> Result<(), Error> {
    let found_in = l.fan_in as usize;
    let found_out = l.fan_out as usize;
    if found_in != fan_in {
        return Err(Error::Shape { part, what: "fan_in", expected: fan_in, found: found_in });
    }
    match fan_out {
        Some(out) if out != found_out => {
            return Err(Error::Shape { part, what: "fan_out", expected: out, found: found_out })
        }
        _ => dim(part, "fan_out", found_out, MAX_WIDTH)?,
    }
    // Both are <= MAX_WIDTH here, so the product cannot overflow.
    weights(part, &l.weight, found_in * found_out)?;
    array(part, "bias", &l.bias, found_out)
}

fn normalisation(part: Part, n: &Normalisation<'_>, len: usize) -> Result<(), Error> {
    array(part, "mean", &n.mean, len)?;
    array(part, "std", &n.std, len)?;
    if n.std.iter().any(|s| s <= 0.0) {
        return Err(Error::InvalidValue { part, reason: "std must be > 0" });
    }
    Ok(())
}

fn dim(part: Part, what: &'static str, n: usize, max: usize) -> Result<(), Error> {
    if n == 0 {
        return Err(Error::InvalidValue { part, reason: "a dimension is 0" });
    }
    if n > max {
        return Err(Error::TooLarge { part, what, max, found: n });
    }
    Ok(())
}

fn array(part: Part, what: &'static str, a: &F32s<'_>, len: usize) -> Result<(), Error> {
    values(part, what, a.as_bytes().len(), 4, len)?;
    match a.first_non_finite() {
        Some(index) => Err(Error::NonFinite { part, what, index }),
        None => Ok(()),
    }
}

fn weights(part: Part, w: &Weights<'_>, len: usize) -> Result<(), Error> {
    values(part, "weight", w.as_bytes().len(), w.kind().size(), len)?;
    match w.first_non_finite() {
        Some(index) => Err(Error::NonFinite { part, what: "weight", index }),
        None => Ok(()),
    }
}

/// `bytes` hold exactly `len` values of `size` bytes.
fn values(
    part: Part,
    what: &'static str,
    bytes: usize,
    size: usize,
    len: usize,
) -> Result<(), Error> {
    if bytes != size * len {
        // A length that is not a whole number of values reports the values it holds, rounded up.
        return Err(Error::Shape { part, what, expected: len, found: bytes.div_ceil(size) });
    }
    Ok(())
}
