//! Both `.emo` format versions through the C ABI: a version 2 file (bf16 weights) loads with the
//! same call as a version 1 file and answers exactly as emo-core answers for it.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

mod common;

use emo_ffi::{
    emo_model_act, emo_model_free, emo_model_load, emo_model_predict, emo_status, emo_step,
};

/// `bytes` with the weights rounded to bf16, encoded as version 2.
fn bf16(bytes: &[u8]) -> Vec<u8> {
    let file = emo_core::format::EmoFile::decode(bytes).unwrap();
    let mut scratch = vec![0u8; file.bf16_scratch_len()];
    let narrow = file.to_bf16(&mut scratch).unwrap();
    let mut out = vec![0u8; narrow.encoded_len().unwrap()];
    let n = narrow.encode(&mut out).unwrap().len();
    out.truncate(n);
    out
}

#[test]
fn a_bf16_file_loads_and_answers_as_emo_core_does() {
    let v1 = common::halfcheetah_bytes(8);
    let v2 = bf16(&v1);
    assert_eq!(u16::from_le_bytes([v2[8], v2[9]]), emo_core::format::FORMAT_VERSION_BF16);
    let obs: Vec<f32> = (0..17).map(|i| 0.05 * i as f32 - 0.3).collect();
    let act = [0.2f32, -0.4, 0.1, 0.7, -0.9, 0.3];
    let mut answers = Vec::new();
    for bytes in [&v1, &v2] {
        let mut h = std::ptr::null_mut();
        // SAFETY: a valid buffer and out-pointer.
        assert_eq!(unsafe { emo_model_load(bytes.as_ptr(), bytes.len(), &mut h) }, emo_status::Ok);
        let (mut next, mut var, mut action) = ([0.0f32; 17], [0.0f32; 18], [0.0f32; 6]);
        let mut step = emo_step::default();
        // SAFETY: a live handle and buffers of the lengths passed.
        let s = unsafe {
            emo_model_predict(
                h,
                obs.as_ptr(),
                17,
                act.as_ptr(),
                6,
                next.as_mut_ptr(),
                17,
                var.as_mut_ptr(),
                18,
                &mut step,
            )
        };
        assert_eq!(s, emo_status::Ok);
        // SAFETY: as above.
        assert_eq!(
            unsafe { emo_model_act(h, obs.as_ptr(), 17, action.as_mut_ptr(), 6) },
            emo_status::Ok
        );
        // SAFETY: a live handle, freed once.
        unsafe { emo_model_free(h) };
        let model = emo_core::Model::load(bytes).unwrap();
        let (mut want_next, mut want_var, mut want_action) =
            ([0.0f32; 17], [0.0f32; 18], [0.0f32; 6]);
        let want = model.predict(&obs, &act, &mut want_next, &mut want_var).unwrap();
        model.act(&obs, &mut want_action).unwrap();
        assert_eq!((next, var, action), (want_next, want_var, want_action));
        assert_eq!((step.reward, step.uncertainty), (want.reward, want.uncertainty));
        answers.push(next);
    }
    // The versions differ by bf16's rounding, and only by that much.
    let moved = answers[0].iter().zip(&answers[1]).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    let size = answers[0].iter().fold(0.0f32, |m, a| m.max(a.abs()));
    assert!(moved > 0.0 && moved < 0.05 * size, "moved {moved} of {size}");
}
