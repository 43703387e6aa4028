//! The queries: `predict` (one row), `predict_batch` (n rows) and `act`, into caller arrays.
//!
//! Each checks the handle and every pointer for NULL and for its type's alignment, and every
//! length against the model, before it makes a slice (so a wrong length is an error, never an
//! out-of-bounds slice, and a `float *` at an odd address an error, never undefined behaviour),
//! computes into stack buffers and copies to the caller only on success. Inputs are read before
//! outputs are written, so `next_obs` may be the very array `obs` is (in place); any other
//! overlap of an output with an input or another output is refused
//! (`EMO_STATUS_OVERLAPPING_ARGUMENTS`): a batch would read a row after writing over it, and
//! two outputs in one place would return one answer as the other. Nothing here allocates.

use core::ptr;

use emo_core::limits::{MAX_ACT, MAX_OBS, MAX_OUT};
use emo_core::{Arg, Error, Model, Step};

use crate::guard::{guard, usable};
use crate::model::{emo_model, handle};
use crate::status::{emo_status, Failure};

/// One step of the pessimistic MDP, as `emo_model_predict` returns it.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[allow(non_camel_case_types)]
pub struct emo_step {
    /// `r(s, a)`: the learned reward, or the task's reward of the predicted velocity.
    pub reward: f32,
    /// `u(s, a)`, the model's uncertainty.
    pub uncertainty: f32,
    /// `r(s, a) - lambda * u(s, a)`.
    pub penalised_reward: f32,
    /// The termination rule on the predicted next observation.
    pub done: bool,
}

impl From<Step> for emo_step {
    fn from(s: Step) -> Self {
        emo_step {
            reward: s.reward,
            uncertainty: s.uncertainty,
            penalised_reward: s.penalised_reward,
            done: s.done,
        }
    }
}

/// `Err(ArgLength)` unless `found == expected`.
fn length(arg: Arg, found: usize, expected: usize) -> Result<(), Failure> {
    if found == expected {
        Ok(())
    } else {
        Err(Error::ArgLength { arg, expected, found }.into())
    }
}

/// `n * dim` as a slice length, or `Failure::Rows` when it would not fit in memory.
fn rows(n: usize, dim: usize) -> Result<usize, Failure> {
    n.checked_mul(dim)
        .filter(|&len| len <= isize::MAX as usize / size_of::<f32>())
        .ok_or(Failure::Rows { n, dim })
}

/// An array argument's memory: its name, its first byte's address and its length in bytes.
#[derive(Clone, Copy)]
struct Span {
    name: &'static str,
    at: usize,
    bytes: usize,
}

impl Span {
    fn of<T>(name: &'static str, p: *const T, len: usize) -> Span {
        // `len` was checked against `rows`, so `len * size_of::<T>()` is within isize::MAX.
        Span { name, at: p.addr(), bytes: len.saturating_mul(size_of::<T>()) }
    }

    /// Whether the two share a byte (an empty span shares none).
    fn overlaps(self, other: Span) -> bool {
        self.bytes > 0
            && other.bytes > 0
            && self.at < other.at.saturating_add(other.bytes)
            && other.at < self.at.saturating_add(self.bytes)
    }
}

/// `Err(Failure::Overlap)` when an output of `outputs` overlaps another output or an input;
/// `next_obs` over `obs` is allowed when it is the very same array (`in_place`).
fn disjoint(inputs: [Span; 2], outputs: [Span; 3], in_place: bool) -> Result<(), Failure> {
    for (i, w) in outputs.iter().enumerate() {
        let others = inputs.iter().chain(&outputs[i + 1..]);
        for o in others {
            // outputs[0] is next_obs, inputs[0] obs: equal start and length is stepping in place.
            let allowed = in_place && i == 0 && o.name == inputs[0].name;
            if !allowed && w.overlaps(*o) {
                return Err(Failure::Overlap { written: w.name, other: o.name });
            }
        }
    }
    Ok(())
}

/// `len` floats at `p`, after the NULL and length checks.
///
/// # Safety
///
/// `p` must be non-NULL and point to `len` readable floats not written while the slice lives.
unsafe fn input<'a>(p: *const f32, len: usize) -> &'a [f32] {
    // SAFETY: forwarded to the caller.
    unsafe { core::slice::from_raw_parts(p, len) }
}

/// One row through `emo-core`, outputs into the stack buffers `next_obs` and `variance`.
fn predict_row(
    model: &Model<'_>,
    obs: &[f32],
    act: &[f32],
    next_obs: &mut [f32; MAX_OBS],
    variance: &mut [f32; MAX_OUT],
) -> Result<emo_step, Error> {
    let (d, out) = (model.obs_dim(), model.out_dim());
    model.predict(obs, act, &mut next_obs[..d], &mut variance[..out]).map(emo_step::from)
}

/// Predicts one step from `(obs, act)`: the next observation `s + delta s` (the Gaussian's mean)
/// into `next_obs`, the per-output variance into `variance` (the last entry is the reward's),
/// reward, `u(s, a)`, penalised reward and done into `*step`.
///
/// Lengths: `obs_len == next_obs_len == obs_dim`, `act_len == act_dim`,
/// `variance_len == out_dim` (see `emo_model_get_info`). `next_obs` may be `obs` itself; any
/// other overlap of `next_obs`, `variance` and `step` with each other or with an input is
/// `EMO_STATUS_OVERLAPPING_ARGUMENTS`. On failure nothing is written. Allocates nothing; safe to
/// call from many threads on one handle.
///
/// # Safety
///
/// Every pointer must be NULL or valid for its length (`step` for one `emo_step`); `model` a
/// live handle.
#[no_mangle]
#[allow(clippy::too_many_arguments)] // the C convention: every buffer followed by its length
pub unsafe extern "C" fn emo_model_predict(
    model: *const emo_model,
    obs: *const f32,
    obs_len: usize,
    act: *const f32,
    act_len: usize,
    next_obs: *mut f32,
    next_obs_len: usize,
    variance: *mut f32,
    variance_len: usize,
    step: *mut emo_step,
) -> emo_status {
    // SAFETY: forwarded to the caller; the batch of one row has the same contract.
    unsafe {
        predict_rows(
            model,
            1,
            obs,
            obs_len,
            act,
            act_len,
            next_obs,
            next_obs_len,
            variance,
            variance_len,
            (step, "step"),
        )
    }
}

/// `emo_model_predict` on `n` rows stored one after another: `obs` holds `n * obs_dim` floats,
/// `act` `n * act_dim`, `next_obs` `n * obs_dim`, `variance` `n * out_dim`, and `steps` `n`
/// `emo_step`s. `n == 0` succeeds and writes nothing (the pointers must still be non-NULL).
///
/// Every input of every row is checked before the first row is written, so a NaN in row 9 fails
/// the call with nothing written. The one failure that can stop a batch part-way is
/// `EMO_STATUS_NON_FINITE_OUTPUT` (an answer overflowing on a finite input): then the rows
/// before the failing one are written and the rest untouched; `emo_last_error` names the row.
/// (With `next_obs == obs`, those rows' inputs are then their outputs: keep a copy of the
/// inputs where a batch must be retried.)
///
/// # Safety
///
/// As `emo_model_predict`, for `n` rows.
#[no_mangle]
#[allow(clippy::too_many_arguments)] // the C convention: every buffer followed by its length
pub unsafe extern "C" fn emo_model_predict_batch(
    model: *const emo_model,
    n: usize,
    obs: *const f32,
    obs_len: usize,
    act: *const f32,
    act_len: usize,
    next_obs: *mut f32,
    next_obs_len: usize,
    variance: *mut f32,
    variance_len: usize,
    steps: *mut emo_step,
) -> emo_status {
    // SAFETY: forwarded to the caller.
    unsafe {
        predict_rows(
            model,
            n,
            obs,
            obs_len,
            act,
            act_len,
            next_obs,
            next_obs_len,
            variance,
            variance_len,
            (steps, "steps"),
        )
    }
}

/// The body of both predict calls: `n` rows, the steps' pointer with the name its caller's C
/// signature gives it (`step` for one row, `steps` for a batch), for the detail of a refusal.
///
/// # Safety
///
/// As `emo_model_predict_batch`.
#[allow(clippy::too_many_arguments)] // the C calls' arguments, as they are
unsafe fn predict_rows(
    model: *const emo_model,
    n: usize,
    obs: *const f32,
    obs_len: usize,
    act: *const f32,
    act_len: usize,
    next_obs: *mut f32,
    next_obs_len: usize,
    variance: *mut f32,
    variance_len: usize,
    (steps, steps_name): (*mut emo_step, &'static str),
) -> emo_status {
    guard(|| {
        // SAFETY: the caller promises a live handle or NULL.
        let model = unsafe { handle(model) }?;
        usable(obs, "obs")?;
        usable(act, "act")?;
        usable(next_obs, "next_obs")?;
        usable(variance, "variance")?;
        usable(steps, steps_name)?;
        let (d, a, out) = (model.obs_dim(), model.act_dim(), model.out_dim());
        length(Arg::Obs, obs_len, rows(n, d)?)?;
        length(Arg::Act, act_len, rows(n, a)?)?;
        length(Arg::NextObs, next_obs_len, rows(n, d)?)?;
        length(Arg::Variance, variance_len, rows(n, out)?)?;
        disjoint(
            [Span::of("obs", obs, obs_len), Span::of("act", act, act_len)],
            [
                Span::of("next_obs", next_obs, next_obs_len),
                Span::of("variance", variance, variance_len),
                Span::of(steps_name, steps, n),
            ],
            // The same start and (checked above) the same length n * obs_dim.
            next_obs.cast_const() == obs,
        )?;
        {
            // SAFETY: non-NULL, lengths checked; the inputs are only read.
            let (obs, act) = unsafe { (input(obs, obs_len), input(act, act_len)) };
            finite(Arg::Obs, obs)?;
            finite(Arg::Act, act)?;
        }
        let (mut row_next, mut row_var) = ([0.0f32; MAX_OBS], [0.0f32; MAX_OUT]);
        for row in 0..n {
            let step = {
                // SAFETY: row < n and the lengths are n * dim, so each row is in bounds; the
                // slices end before this row's outputs are written (`next_obs` may alias `obs`).
                let (obs, act) =
                    unsafe { (input(obs.add(row * d), d), input(act.add(row * a), a)) };
                predict_row(model, obs, act, &mut row_next, &mut row_var).map_err(
                    |error| match n {
                        1 => Failure::Core(error),
                        _ => Failure::Row { row, error },
                    },
                )?
            };
            // SAFETY: in bounds as above; the sources are this function's stack buffers, which
            // no caller pointer can overlap, and the outputs are disjoint from each other and
            // from every later row's inputs (`disjoint`). `ptr::copy` tolerates `next_obs == obs`.
            unsafe {
                ptr::copy(row_next.as_ptr(), next_obs.add(row * d), d);
                ptr::copy(row_var.as_ptr(), variance.add(row * out), out);
                steps.add(row).write(step);
            }
        }
        Ok(())
    })
}

/// Whether every value is finite, as `emo-core` would report it (the flat index).
fn finite(arg: Arg, xs: &[f32]) -> Result<(), Failure> {
    match xs.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFiniteInput { arg, index }.into()),
        None => Ok(()),
    }
}

/// The policy's deterministic action `tanh(mu(obs))`, scaled to the action bounds, into `action`
/// (`action_len == act_dim`, `obs_len == obs_dim`). `EMO_STATUS_NO_POLICY` if the file has none.
/// On failure nothing is written. Allocates nothing; safe to call from many threads.
///
/// # Safety
///
/// Every pointer must be NULL or valid for its length; `model` a live handle.
#[no_mangle]
pub unsafe extern "C" fn emo_model_act(
    model: *const emo_model,
    obs: *const f32,
    obs_len: usize,
    action: *mut f32,
    action_len: usize,
) -> emo_status {
    guard(|| {
        // SAFETY: the caller promises a live handle or NULL.
        let model = unsafe { handle(model) }?;
        usable(obs, "obs")?;
        usable(action, "action")?;
        if !model.has_policy() {
            return Err(Error::NoPolicy.into());
        }
        let a = model.act_dim();
        length(Arg::Obs, obs_len, model.obs_dim())?;
        length(Arg::Action, action_len, a)?;
        let mut out = [0.0f32; MAX_ACT];
        {
            // SAFETY: non-NULL, length checked; only read, and dropped before `action` is written.
            let obs = unsafe { input(obs, obs_len) };
            model.act(obs, &mut out[..a])?;
        }
        // SAFETY: non-NULL, length checked; the source is a stack buffer.
        unsafe { ptr::copy_nonoverlapping(out.as_ptr(), action, a) };
        Ok(())
    })
}
