//! The forward kernels: dense layers and activations, chosen once per model.
//!
//! A query is a chain of matrix-vector products at batch size 1, where a generic GEMM spends
//! most of its time on setup. These kernels stream the `[fan_in][fan_out]` weight rows once,
//! keep up to 64 outputs in registers, and use fused multiply-add where the CPU has it.
//! [`Kernel::detect`] picks the fastest one the running CPU supports (CPUID, no `std` needed);
//! every kernel computes the same function, and the tests hold each to the f64 reference. They
//! also agree on what is not a number: every elementwise step (activations, the log-variance
//! clamp) answers NaN exactly where the scalar definition does, so a NaN reaches the query's
//! output check, and its error, on every kernel. (A dense layer's overflow can still round
//! differently: a fused multiply-add does not round the product to infinity first.)

mod portable;
#[cfg(target_arch = "x86_64")]
mod x86;

use crate::format::{Activation, F32s, Layer, WeightType};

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
    /// `y` untouched, which validation makes unreachable). `W` is read in its stored type.
    #[inline]
    pub(crate) fn dense(self, layer: &Layer<'_>, x: &[f32], y: &mut [f32]) {
        let (n_in, n_out) = (layer.fan_in as usize, layer.fan_out as usize);
        let (w, b) = (layer.weight.as_bytes(), layer.bias.as_bytes());
        let kind = layer.weight.kind();
        if x.len() != n_in
            || y.len() != n_out
            || w.len() != kind.size() * n_in * n_out
            || b.len() != 4 * n_out
        {
            debug_assert!(false, "dense layer called with shapes validation should have refused");
            return;
        }
        let bf16 = kind == WeightType::Bf16;
        match (self, bf16) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: a model only holds a kernel that `is_supported` said the CPU runs
            // (`Model::set_kernel` checks), and the lengths were checked just above.
            (Kernel::Avx2Fma, false) => unsafe { x86::dense_avx2::<false>(w, b, x, y) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            (Kernel::Avx2Fma, true) => unsafe { x86::dense_avx2::<true>(w, b, x, y) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            (Kernel::Avx512, false) => unsafe { x86::dense_avx512::<false>(w, b, x, y) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            (Kernel::Avx512, true) => unsafe { x86::dense_avx512::<true>(w, b, x, y) },
            (_, false) => portable::dense(w, b, x, y),
            (_, true) => portable::dense_bf16(w, b, x, y),
        }
    }

    /// Applies the activation in place.
    #[inline]
    pub(crate) fn activate(self, activation: Activation, y: &mut [f32]) {
        match (self, activation) {
            (_, Activation::Relu) => y.iter_mut().for_each(|v| *v = relu(*v)),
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

/// `max(x, 0)`, keeping a NaN (`f32::max` would answer 0 for it and hide an overflow from the
/// query's output check).
#[inline]
pub(crate) fn relu(x: f32) -> f32 {
    if x < 0.0 {
        0.0
    } else {
        x
    }
}

/// `x * sigmoid(x) = x / (1 + exp(-x))`, the scalar definition every kernel matches.
#[inline]
pub(crate) fn swish(x: f32) -> f32 {
    x / (1.0 + libm::expf(-x))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Inputs where a SIMD shortcut could part from the scalar definition: NaN, infinities,
    /// values past `exp`'s range, zeros of both signs.
    const SPECIAL: [f32; 13] = [
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        0.0,
        -0.0,
        1.0,
        -1.0,
        100.0,
        -100.0,
        3e38,
        -3e38,
        88.5,
        -88.5,
    ];

    /// 37 values (whole vectors of 8 and 16 and a tail), `SPECIAL` over and over.
    fn inputs() -> [f32; 37] {
        core::array::from_fn(|i| SPECIAL[i % SPECIAL.len()])
    }

    /// What kind of value: 0 NaN, 1 +inf, 2 -inf, 3 finite.
    fn class(x: f32) -> u8 {
        match x {
            x if x.is_nan() => 0,
            f32::INFINITY => 1,
            f32::NEG_INFINITY => 2,
            _ => 3,
        }
    }

    fn le_bytes(v: f32) -> [u8; 4 * 37] {
        let mut b = [0u8; 4 * 37];
        b.as_chunks_mut::<4>().0.iter_mut().for_each(|c| *c = v.to_le_bytes());
        b
    }

    #[test]
    fn every_kernel_answers_nan_and_infinity_where_the_scalar_definition_does() {
        let x = inputs();
        let (lo, hi) = (le_bytes(-10.0), le_bytes(0.5));
        for k in Kernel::ALL.into_iter().filter(|k| k.is_supported()) {
            for activation in [Activation::Swish, Activation::Relu] {
                let mut y = x;
                k.activate(activation, &mut y);
                for (i, (&xi, &yi)) in x.iter().zip(&y).enumerate() {
                    let want = match activation {
                        Activation::Swish => swish(xi),
                        Activation::Relu => relu(xi),
                    };
                    assert_eq!(class(yi), class(want), "{k:?} {activation:?}({xi}) [{i}]: {yi}");
                }
            }
            let mut y = x;
            k.bound_log_var(&mut y, F32s::from_le_bytes(&lo), F32s::from_le_bytes(&hi));
            for (i, (&xi, &yi)) in x.iter().zip(&y).enumerate() {
                let want = crate::network::bound_log_var(xi, -10.0, 0.5);
                assert_eq!(class(yi), class(want), "{k:?} bound_log_var({xi}) [{i}]: {yi}");
            }
        }
        assert!(relu(f32::NAN).is_nan() && relu(-1.0) == 0.0 && relu(2.0) == 2.0);
    }
}
