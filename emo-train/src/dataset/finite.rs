//! Finds the transitions that hold NaN or infinity (in s, a, r or s'), which would poison the
//! dynamics model's normalisation and loss, or in the simulator state beside them (`infos/qpos`,
//! `infos/qvel`: `calibrate` sets MuJoCo to it). Only rows that are otherwise kept are scanned,
//! so a row already dropped for another reason is not reported twice.

use super::transitions::{Field, Transitions};

/// How many bad rows an error or warning lists by number.
pub(super) const SHOWN_ROWS: usize = 5;

/// The bad rows in order, each with the first field that holds a non-finite value.
pub(super) fn scan(t: &Transitions) -> Vec<(usize, Field)> {
    let all_finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    let state_finite = |state: &Option<(usize, Vec<f64>)>, i: usize| {
        state.as_ref().is_none_or(|(w, v)| v[i * w..(i + 1) * w].iter().all(|x| x.is_finite()))
    };
    (0..t.rows)
        .filter(|&i| t.keep[i])
        .filter_map(|i| {
            let a = &t.actions[i * t.act_dim..(i + 1) * t.act_dim];
            if !all_finite(t.obs(i)) {
                Some((i, Field::Obs))
            } else if !all_finite(a) {
                Some((i, Field::Act))
            } else if !t.rewards[i].is_finite() {
                Some((i, Field::Reward))
            } else if !all_finite(t.next_obs(i)) {
                Some((i, Field::NextObs))
            } else if !state_finite(&t.qpos, i) {
                Some((i, Field::Qpos))
            } else if !state_finite(&t.qvel, i) {
                Some((i, Field::Qvel))
            } else {
                None
            }
        })
        .collect()
}
