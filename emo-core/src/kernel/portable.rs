//! The portable kernel: plain Rust that LLVM vectorises for whatever the target offers.

/// `y = x W + b` with `W` row-major `[x.len()][y.len()]` little-endian bytes.
pub(super) fn dense(w: &[u8], b: &[u8], x: &[f32], y: &mut [f32]) {
    for (yi, bi) in y.iter_mut().zip(b.as_chunks::<4>().0) {
        *yi = f32::from_le_bytes(*bi);
    }
    let n_out = y.len();
    // One row per input: an axpy over the outputs, which vectorises without reordering sums.
    for (&xj, row) in x.iter().zip(w.as_chunks::<4>().0.chunks_exact(n_out)) {
        for (yi, wij) in y.iter_mut().zip(row) {
            *yi += xj * f32::from_le_bytes(*wij);
        }
    }
}

pub(super) fn swish(y: &mut [f32]) {
    y.iter_mut().for_each(|v| *v = super::swish(*v));
}
