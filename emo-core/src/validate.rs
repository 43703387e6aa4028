//! Checks that a decoded file's parts fit together, so that a query can never index out of
//! bounds, overflow a fixed buffer or compute with NaN weights.
//!
//! Everything a query relies on is checked here once, at load: after [`validate`] succeeds the
//! forward pass needs no checks of its own beyond the caller's argument lengths.

use crate::error::{Error, Part};
use crate::format::{
    Dynamics, EmoFile, F32s, Layer, Normalisation, Policy, RewardRule, Rules, TerminationRule,
};
use crate::limits::{MAX_ACT, MAX_OBS, MAX_WIDTH};

/// Checks every shape, bound and value of `file`.
pub fn validate(file: &EmoFile<'_>) -> Result<(), Error> {
    dynamics(&file.dynamics)?;
    rules(&file.rules, &file.dynamics)?;
    if let Some(policy) = &file.policy {
        self::policy(policy, &file.dynamics)?;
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
    if p.action_low.iter().zip(p.action_high.iter()).any(|(lo, hi)| lo >= hi) {
        return Err(Error::InvalidValue {
            part: Part::ActionBounds,
            reason: "action_low must be below action_high",
        });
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
    array(part, "weight", &l.weight, found_in * found_out)?;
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
    let bytes = a.as_bytes().len();
    if bytes != 4 * len {
        // A length that is not a multiple of 4 reports the whole values it holds, rounded up.
        return Err(Error::Shape { part, what, expected: len, found: bytes.div_ceil(4) });
    }
    match a.first_non_finite() {
        Some(index) => Err(Error::NonFinite { part, what, index }),
        None => Ok(()),
    }
}
