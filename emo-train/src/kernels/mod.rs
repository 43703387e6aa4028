//! The kernels of the hand-written training steps ([`crate::model::fused`] for the dynamics
//! network, [`crate::sac::fused`] for SAC): dense layers' forward and backward passes by
//! `gemm` (the kernels candle's own CPU matmul calls) on flat row-major buffers, the
//! element-wise loops written so the compiler vectorises them, and Adam on flat parameters.
//!
//! Nothing here allocates per call beyond what a caller's buffers need once: the point of the
//! fused paths is a step without the ~40 allocations of a chain of candle ops.

use candle_core::{Tensor, Var};

pub(crate) mod amx;
pub(crate) mod frozen;

use crate::model::adam::{Adam, BETA1, BETA2, EPS};

/// One trained variable: its value, gradient and Adam moments, flat.
#[derive(Debug, Clone)]
pub(crate) struct Param {
    pub value: Vec<f32>,
    pub grad: Vec<f32>,
    pub m: Vec<f32>,
    pub v: Vec<f32>,
    /// The weight-decay coefficient `wd` of `0.5 wd sum(W^2)` (0 for biases and bounds).
    pub decay: f32,
}

impl Param {
    /// A variable's value and its Adam moments (zero gradient, no decay).
    pub fn new(value: &Tensor, m: &Tensor, v: &Tensor) -> candle_core::Result<Param> {
        let value = values(value)?;
        Ok(Param { grad: vec![0.0; value.len()], m: values(m)?, v: values(v)?, value, decay: 0.0 })
    }

    /// A value without moments (a network that is only run, or a target that only moves by
    /// Polyak averaging).
    pub fn value_only(value: &Tensor) -> candle_core::Result<Param> {
        Ok(Param { value: values(value)?, grad: vec![], m: vec![], v: vec![], decay: 0.0 })
    }

    /// The params of `vars` with the moments of `adam` (built over the same variables).
    pub fn all(vars: &[Var], adam: &Adam) -> candle_core::Result<Vec<Param>> {
        let (m, v) = adam.moments();
        if m.len() != vars.len() {
            return Err(candle_core::Error::Msg(format!(
                "an optimiser of {} variables for {} variables",
                m.len(),
                vars.len()
            )));
        }
        vars.iter().zip(m).zip(v).map(|((var, m), v)| Param::new(var.as_tensor(), m, v)).collect()
    }

    /// Writes `params` back: values into `vars`, moments and step count `t` into `adam`.
    pub fn store_all(
        params: &[Param],
        vars: &[Var],
        adam: &mut Adam,
        t: usize,
    ) -> candle_core::Result<()> {
        let mut m = Vec::with_capacity(vars.len());
        let mut v = Vec::with_capacity(vars.len());
        for (var, p) in vars.iter().zip(params) {
            let (shape, dev) = (var.as_tensor().shape().clone(), var.as_tensor().device().clone());
            var.set(&Tensor::from_slice(&p.value, shape.clone(), &dev)?)?;
            m.push(Tensor::from_slice(&p.m, shape.clone(), &dev)?);
            v.push(Tensor::from_slice(&p.v, shape, &dev)?);
        }
        adam.restore(m, v, t)
    }
}

/// One Adam step (step `t`, from 1, at rate `lr`) over `params`, exactly as
/// [`crate::model::adam::Adam::step`]: bias-corrected step size, epsilon scaled the same way.
pub(crate) fn adam_step(params: &mut [Param], t: usize, lr: f64) {
    let c1 = 1.0 - BETA1.powi(t as i32);
    let c2 = 1.0 - BETA2.powi(t as i32);
    let step = (lr * c2.sqrt() / c1) as f32;
    let eps = (EPS * c2.sqrt()) as f32;
    for p in params {
        elementwise::adam(p, step, eps);
    }
}

/// A dense layer by the indices of its weight (`[fan_in, fan_out]`) and bias in the params.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Layer {
    pub w: usize,
    pub b: usize,
    pub fan_in: usize,
    pub fan_out: usize,
}

pub(crate) fn values(t: &Tensor) -> candle_core::Result<Vec<f32>> {
    t.flatten_all()?.to_vec1::<f32>()
}

/// `y = x W + b` for `rows` rows: `y` starts as `b` and gemm adds `x W`.
pub(crate) fn affine(y: &mut [f32], x: &[f32], w: &[f32], b: &[f32], l: Layer) {
    for row in y.chunks_exact_mut(l.fan_out) {
        row.copy_from_slice(b);
    }
    let rows = y.len() / l.fan_out;
    // y[rows, out] += x[rows, in] . w[in, out], all row-major.
    gemm_f32(
        GemmShape { m: rows, n: l.fan_out, k: l.fan_in },
        y,
        true,
        (x, 1, l.fan_in),
        (w, 1, l.fan_out),
    );
}

/// `g_W += x^T d` (`x` `[rows, in]`, `d` `[rows, out]`).
pub(crate) fn weight_grad(g: &mut [f32], x: &[f32], d: &[f32], rows: usize, l: Layer) {
    gemm_f32(
        GemmShape { m: l.fan_in, n: l.fan_out, k: rows },
        g,
        true,
        (x, l.fan_in, 1),
        (d, 1, l.fan_out),
    );
}

/// `dx (+)= d W^T` (`d` `[rows, out]`, `W` `[in, out]`, `dx` `[rows, in]`).
pub(crate) fn input_grad(
    dx: &mut [f32],
    d: &[f32],
    w: &[f32],
    rows: usize,
    l: Layer,
    accumulate: bool,
) {
    gemm_f32(
        GemmShape { m: rows, n: l.fan_in, k: l.fan_out },
        &mut dx[..rows * l.fan_in],
        accumulate,
        (d, 1, l.fan_out),
        (w, l.fan_out, 1),
    );
}

/// `(a(), b())`, on two threads when `parallel` (`b` on the other one): for work whose result
/// does not depend on where it runs.
pub(crate) fn both<A: Send, B: Send>(
    parallel: bool,
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    if !parallel {
        return (a(), b());
    }
    std::thread::scope(|scope| {
        let other = scope.spawn(b);
        let first = a();
        // A panic on the other thread is a bug here, not an input: pass it on as one.
        (first, other.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
    })
}

/// `out` becomes the rows of `x` z-scored column by column: `(x - mean) / std` (the dynamics
/// network's input normalisation, [`crate::model::network::GaussianNet::forward`]).
pub(crate) fn standardise(out: &mut Vec<f32>, x: &[f32], mean: &[f32], std: &[f32]) {
    out.clear();
    for row in x.chunks_exact(mean.len().max(1)) {
        out.extend(row.iter().zip(mean.iter().zip(std)).map(|(v, (mu, sd))| (v - mu) / sd));
    }
}

/// `g[j] += sum_r d[r, j]`.
pub(crate) fn column_sums(g: &mut [f32], d: &[f32]) {
    for row in d.chunks_exact(g.len()) {
        g.iter_mut().zip(row).for_each(|(g, d)| *g += d);
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct GemmShape {
    pub m: usize,
    pub n: usize,
    pub k: usize,
}

/// `dst[m, n] (+)= lhs[m, k] . rhs[k, n]`, `dst` row-major and each operand given as
/// `(slice, column stride, row stride)`. The bounds are checked here, once, so the unsafe call
/// below cannot read or write outside the slices.
pub(crate) fn gemm_f32(
    s: GemmShape,
    dst: &mut [f32],
    accumulate: bool,
    (lhs, lhs_cs, lhs_rs): (&[f32], usize, usize),
    (rhs, rhs_cs, rhs_rs): (&[f32], usize, usize),
) {
    let GemmShape { m, n, k } = s;
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            dst[..m * n].fill(0.0);
        }
        return;
    }
    let last = |cs: usize, rs: usize, rows: usize, cols: usize| (rows - 1) * rs + (cols - 1) * cs;
    assert!(dst.len() >= m * n, "gemm: destination of {} for {m} x {n}", dst.len());
    assert!(last(lhs_cs, lhs_rs, m, k) < lhs.len(), "gemm: lhs of {} for {m} x {k}", lhs.len());
    assert!(last(rhs_cs, rhs_rs, k, n) < rhs.len(), "gemm: rhs of {} for {k} x {n}", rhs.len());
    // SAFETY: the asserts above bound every index gemm forms from these strides and sizes
    // within the slices; `dst` is exclusively borrowed and does not alias `lhs` or `rhs`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            lhs.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.as_ptr(),
            rhs_cs as isize,
            rhs_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// The element-wise loops, written so the compiler vectorises them, compiled for AVX-512 and
/// AVX2 as well as the baseline and picked by CPUID at each call (a cached check).
pub(crate) mod elementwise {
    use super::Param;
    use crate::model::adam::{BETA1, BETA2};

    /// `e^x` for `x` in [-87, 88] (clamped there) to about 2 ulp: `x = k ln2 + f`, Cephes'
    /// polynomial for `e^f`, `2^k` built in the exponent bits. Float-to-int rounding by the
    /// `1.5 * 2^23` trick, so the loop has no conversion the vectoriser balks at.
    #[inline(always)]
    pub(crate) fn exp(x: f32) -> f32 {
        const MAGIC: f32 = 12_582_912.0;
        let x = x.clamp(-87.0, 88.0);
        let t = x * std::f32::consts::LOG2_E + MAGIC;
        let k = (t.to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
        let kf = t - MAGIC;
        let f = x - kf * 0.693_359_4 - kf * -2.121_944_4e-4;
        let mut p = 1.987_569_1e-4f32;
        for c in [1.398_2e-3, 8.333_452e-3, 4.166_579_6e-2, 0.166_666_65, 0.5] {
            p = p * f + c;
        }
        let e = p * f * f + f + 1.0;
        e * f32::from_bits(((k + 127) << 23) as u32)
    }

    /// `ln x` for positive normal `x` to about 2 ulp: `x = m 2^e` with `m` in
    /// `[sqrt(1/2), sqrt(2))` from the exponent bits, Cephes' polynomial for `ln m`; bit
    /// operations only, so the loop vectorises.
    #[inline(always)]
    pub(crate) fn ln(x: f32) -> f32 {
        let bits = x.to_bits();
        let mut e = ((bits >> 23) & 0xff) as i32 - 126;
        let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f00_0000);
        let small = m < std::f32::consts::FRAC_1_SQRT_2;
        e -= i32::from(small);
        let f = if small { m + m } else { m } - 1.0;
        let z = f * f;
        let mut y = 7.037_683_6e-2f32;
        for c in [
            -1.151_461e-1,
            1.167_699_9e-1,
            -1.242_014_1e-1,
            1.424_932_3e-1,
            -1.666_805_8e-1,
            2.000_071_4e-1,
            -2.499_999_4e-1,
            3.333_333e-1,
        ] {
            y = y * f + c;
        }
        let ef = e as f32;
        let y = y * f * z - 2.121_944_4e-4 * ef - 0.5 * z;
        f + y + 0.693_359_4 * ef
    }

    /// `ln(1 + e^x) = max(x, 0) + ln(1 + e^-|x|)`, the argument of `ln` in `(1, 2]`.
    #[inline(always)]
    fn softplus(x: f32) -> f32 {
        x.max(0.0) + ln(1.0 + exp(-x.abs()))
    }

    /// `emo_core::network::bound_log_var` on rows of `raw` (as many outputs as `min` has):
    /// `lv = min + softplus(max - softplus(max - raw) - min)`.
    #[inline(always)]
    fn bound_log_var_body(raw: &mut [f32], min: &[f32], max: &[f32]) {
        for row in raw.chunks_exact_mut(min.len()) {
            for ((r, lo), hi) in row.iter_mut().zip(min).zip(max) {
                let upper = hi - softplus(hi - *r);
                *r = lo + softplus(upper - lo);
            }
        }
    }

    #[inline(always)]
    fn swish_body(h: &mut [f32], sig: &mut [f32]) {
        for (z, s) in h.iter_mut().zip(sig.iter_mut()) {
            // Below -80, sigma is under 2e-35 and is taken as 0 (candle's `1 / (1 + inf)` is 0
            // below -88.7): the subnormals it would otherwise leave in the activations and in
            // the backward pass's products are slow on every FP operation that touches them.
            let sg = if *z < -80.0 { 0.0 } else { 1.0 / (1.0 + exp(-*z)) };
            *s = sg;
            *z *= sg;
        }
    }

    /// [`swish`] without keeping `sigma` (a forward pass with no backward one): the same
    /// values of `h`.
    #[inline(always)]
    fn swish_only_body(h: &mut [f32]) {
        for z in h.iter_mut() {
            let sg = if *z < -80.0 { 0.0 } else { 1.0 / (1.0 + exp(-*z)) };
            *z *= sg;
        }
    }

    /// `d *= swish'(z)`, written with what the forward pass kept: `sigma + h (1 - sigma)`.
    /// A product below the smallest normal float is flushed to 0: gradients that shrink layer
    /// by layer (a log-variance saturated at its bound passes back ~1e-30) would otherwise go
    /// subnormal, and every multiply on a subnormal takes a microcode assist (with them the
    /// regularisation step took 6.6 ms, flushed 4.7 ms; the change to the gradient is below
    /// 1.2e-38).
    #[inline(always)]
    fn swish_backward_body(d: &mut [f32], h: &[f32], sig: &[f32]) {
        for ((d, h), s) in d.iter_mut().zip(h).zip(sig) {
            let v = *d * (s + h * (1.0 - s));
            *d = if v.abs() < f32::MIN_POSITIVE { 0.0 } else { v };
        }
    }

    #[inline(always)]
    fn adam_body(p: &mut Param, step: f32, eps: f32) {
        let (b1, b2) = (BETA1 as f32, BETA2 as f32);
        let it = p.value.iter_mut().zip(&p.grad).zip(p.m.iter_mut().zip(p.v.iter_mut()));
        for ((w, &g), (m, v)) in it {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *w -= step * (*m / (v.sqrt() + eps));
        }
    }

    macro_rules! dispatched {
        ($name:ident, $body:ident, ($($arg:ident: $ty:ty),*)) => {
            pub(crate) fn $name($($arg: $ty),*) {
                #[cfg(target_arch = "x86_64")]
                {
                    #[target_feature(enable = "avx512f,avx2,fma")]
                    unsafe fn wide($($arg: $ty),*) { $body($($arg),*) }
                    #[target_feature(enable = "avx2,fma")]
                    unsafe fn narrow($($arg: $ty),*) { $body($($arg),*) }
                    if std::is_x86_feature_detected!("avx512f") {
                        // SAFETY: the CPU has the features `wide` is compiled for.
                        return unsafe { wide($($arg),*) };
                    }
                    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                        // SAFETY: as above, for `narrow`.
                        return unsafe { narrow($($arg),*) };
                    }
                }
                $body($($arg),*)
            }
        };
    }

    #[inline(always)]
    fn relu_body(h: &mut [f32]) {
        h.iter_mut().for_each(|x| *x = x.max(0.0));
    }

    #[inline(always)]
    fn relu_backward_body(d: &mut [f32], h: &[f32]) {
        // ReLU's derivative from its output: 1 where the unit is on.
        d.iter_mut().zip(h).for_each(|(d, h)| *d = if *h > 0.0 { *d } else { 0.0 });
    }

    dispatched!(relu, relu_body, (h: &mut [f32]));
    dispatched!(bound_log_var, bound_log_var_body, (raw: &mut [f32], min: &[f32], max: &[f32]));
    dispatched!(relu_backward, relu_backward_body, (d: &mut [f32], h: &[f32]));
    dispatched!(swish, swish_body, (h: &mut [f32], sig: &mut [f32]));
    dispatched!(swish_only, swish_only_body, (h: &mut [f32]));
    dispatched!(swish_backward, swish_backward_body, (d: &mut [f32], h: &[f32], sig: &[f32]));
    dispatched!(adam, adam_body, (p: &mut Param, step: f32, eps: f32));

    #[cfg(test)]
    mod tests {
        #[test]
        fn exp_is_within_a_few_ulp_of_std_over_its_range() {
            let mut worst = 0.0f64;
            for i in 0..=200_000 {
                let x = -87.0 + 175.0 * i as f32 / 200_000.0;
                let (ours, std) = (f64::from(super::exp(x)), f64::from(x.exp()));
                worst = worst.max((ours - std).abs() / std);
            }
            assert!(worst < 5e-7, "worst relative error {worst:e}");
            assert_eq!(super::exp(-200.0), super::exp(-87.0), "clamped below");
        }

        #[test]
        fn ln_is_within_a_few_ulp_of_std_over_many_octaves() {
            let mut worst = 0.0f64;
            for i in 0..=200_000 {
                let x = (1e-30f64 * 1e60f64.powf(f64::from(i) / 200_000.0)) as f32;
                let (ours, std) = (f64::from(super::ln(x)), f64::from(x.ln()));
                worst = worst.max((ours - std).abs() / std.abs().max(1.0));
            }
            assert!(worst < 5e-7, "worst error {worst:e}");
        }
    }
}
