//! The portable kernel: plain Rust that LLVM vectorises for whatever the target offers.

/// `y = x W + b` with `W` row-major `[x.len()][y.len()]` little-endian `f32` bytes.
pub(super) fn dense(w: &[u8], b: &[u8], x: &[f32], y: &mut [f32]) {
    dense_with(w.as_chunks::<4>().0, |c| f32::from_le_bytes(*c), b, x, y);
}

/// As [`dense`] with bf16 weights (format version 2).
pub(super) fn dense_bf16(w: &[u8], b: &[u8], x: &[f32], y: &mut [f32]) {
    let widen = |c: &[u8; 2]| crate::format::bf16_to_f32(u16::from_le_bytes(*c));
    dense_with(w.as_chunks::<2>().0, widen, b, x, y);
}

#[inline]
fn dense_with<const N: usize>(
    w: &[[u8; N]],
    value: impl Fn(&[u8; N]) -> f32,
    b: &[u8],
    x: &[f32],
    y: &mut [f32],
) {
    for (yi, bi) in y.iter_mut().zip(b.as_chunks::<4>().0) {
        *yi = f32::from_le_bytes(*bi);
    }
    let n_out = y.len();
    // One row per input: an axpy over the outputs, which vectorises without reordering sums.
    for (&xj, row) in x.iter().zip(w.chunks_exact(n_out)) {
        for (yi, wij) in y.iter_mut().zip(row) {
            *yi += xj * value(wij);
        }
    }
}

pub(super) fn swish(y: &mut [f32]) {
    y.iter_mut().for_each(|v| *v = super::swish(*v));
}
