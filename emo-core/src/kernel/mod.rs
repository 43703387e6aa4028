//! The forward kernels: dense layers and activations, chosen once per model.
//!
//! A query is a chain of matrix-vector products at batch size 1, where a generic GEMM spends
//! most of its time on setup. These kernels stream the `[fan_in][fan_out]` weight rows once,
//! keep up to 64 outputs in registers, and use fused multiply-add where the CPU has it.
//! [`Kernel::detect`] picks the fastest one the running CPU supports (CPUID, no `std` needed);
//! every kernel computes the same function, and the tests hold each to the f64 reference.

mod portable;
#[cfg(target_arch = "x86_64")]
mod x86;

use crate::format::{Activation, F32s, Layer};

/// A family of forward kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Plain Rust, any target; the compiler's auto-vectorisation only.
    Portable,
    /// x86-64 with AVX2 and FMA: 8-lane fused multiply-add, vectorised `exp`.
    Avx2Fma,
    /// x86-64 with AVX-512F: 16-lane fused multiply-add, vectorised `exp`.
    Avx512,
}

impl Kernel {
    /// Every kernel, slowest first.
    pub const ALL: [Kernel; 3] = [Kernel::Portable, Kernel::Avx2Fma, Kernel::Avx512];

    /// The fastest kernel the running CPU supports.
    pub fn detect() -> Kernel {
        Kernel::ALL.into_iter().rev().find(|k| k.is_supported()).unwrap_or(Kernel::Portable)
    }

    /// Whether the running CPU can execute this kernel.
    pub fn is_supported(self) -> bool {
        match self {
            Kernel::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2Fma => x86::has_avx2_fma(),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => x86::has_avx512f(),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// `y = x W + b`. `x.len() == fan_in` and `y.len() == fan_out` (checked; a mismatch leaves
    /// `y` untouched, which validation makes unreachable).
    #[inline]
    pub(crate) fn dense(self, layer: &Layer<'_>, x: &[f32], y: &mut [f32]) {
        let (n_in, n_out) = (layer.fan_in as usize, layer.fan_out as usize);
        let (w, b) = (layer.weight.as_bytes(), layer.bias.as_bytes());
        if x.len() != n_in
            || y.len() != n_out
            || w.len() != 4 * n_in * n_out
            || b.len() != 4 * n_out
        {
            debug_assert!(false, "dense layer called with shapes validation should have refused");
            return;
        }
        match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: a model only holds a kernel that `is_supported` said the CPU runs
            // (`Model::set_kernel` checks), and the lengths were checked just above.
            Kernel::Avx2Fma => unsafe { x86::dense_avx2(w, b, x, y) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            Kernel::Avx512 => unsafe { x86::dense_avx512(w, b, x, y) },
            _ => portable::dense(w, b, x, y),
        }
    }

    /// Applies the activation in place.
    #[inline]
    pub(crate) fn activate(self, activation: Activation, y: &mut [f32]) {
        match (self, activation) {
            (_, Activation::Relu) => y.iter_mut().for_each(|v| *v = v.max(0.0)),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the CPU supports the kernel (see `dense`).
            (Kernel::Avx2Fma, Activation::Swish) => unsafe { x86::swish_avx2(y) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            (Kernel::Avx512, Activation::Swish) => unsafe { x86::swish_avx512(y) },
            (_, Activation::Swish) => portable::swish(y),
        }
    }
}

impl Kernel {
    /// The log-variance soft clamp ([`crate::network::bound_log_var`]) of every output, in
    /// place; `min` and `max` have one value per output (validation made it so).
    #[inline]
    pub(crate) fn bound_log_var(self, lv: &mut [f32], min: F32s<'_>, max: F32s<'_>) {
        let (lo, hi) = (min.as_bytes(), max.as_bytes());
        if lo.len() != 4 * lv.len() || hi.len() != 4 * lv.len() {
            debug_assert!(false, "log-variance bounds of the wrong length");
            return;
        }
        match self {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: both x86 kernels imply AVX2 + FMA (see `dense`); lengths checked above.
            Kernel::Avx2Fma | Kernel::Avx512 => unsafe { x86::bound_log_var_avx2(lv, lo, hi) },
            _ => {
                for ((v, l), h) in lv.iter_mut().zip(min.iter()).zip(max.iter()) {
                    *v = crate::network::bound_log_var(*v, l, h);
                }
            }
        }
    }
}

/// `x * sigmoid(x) = x / (1 + exp(-x))`, the scalar definition every kernel matches.
#[inline]
pub(crate) fn swish(x: f32) -> f32 {
    x / (1.0 + libm::expf(-x))
}
