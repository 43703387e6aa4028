//! Firmware-shaped use of emo-core: a model from a byte slice, a prediction and an action into
//! stack buffers, no std, no allocator.
#![no_std]

use core::panic::PanicInfo;

#[panic_handler]
fn panic(_: &PanicInfo<'_>) -> ! {
    loop {}
}

/// Loads `len` bytes at `bytes`, predicts from a zero state and action, and returns the
/// penalised reward plus the first action, or NaN when anything fails.
///
/// # Safety
/// `bytes` points to `len` readable bytes.
#[no_mangle]
pub unsafe extern "C" fn canary_query(bytes: *const u8, len: usize) -> f32 {
    // SAFETY: the caller's contract.
    let bytes = unsafe { core::slice::from_raw_parts(bytes, len) };
    let Ok(model) = emo_core::Model::load(bytes) else { return f32::NAN };
    let (obs, act) = ([0.0f32; emo_core::limits::MAX_OBS], [0.0f32; emo_core::limits::MAX_ACT]);
    let (mut next, mut var) = ([0.0f32; emo_core::limits::MAX_OBS], [0.0f32; emo_core::limits::MAX_OUT]);
    let (d, a) = (model.obs_dim(), model.act_dim());
    let Ok(step) = model.predict(&obs[..d], &act[..a], &mut next[..d], &mut var[..=d]) else { return f32::NAN };
    let mut action = [0.0f32; emo_core::limits::MAX_ACT];
    match model.act(&obs[..d], &mut action[..a]) {
        Ok(()) => step.penalised_reward + action[0],
        Err(_) => step.penalised_reward,
    }
}
