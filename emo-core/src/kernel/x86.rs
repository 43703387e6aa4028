//! x86-64 kernels: AVX2 + FMA (8 lanes) and AVX-512F (16 lanes), with CPUID detection.
//!
//! A dense layer is computed in column blocks: a block of `R` vectors of outputs stays in
//! registers while the kernel walks every input `j`, broadcasting `x[j]` and fusing it with the
//! contiguous slice of weight row `j` under the block. Narrow blocks split the walk over `j`
//! into `S` interleaved accumulators, so there are always about 8 independent FMA chains in
//! flight: enough to hide the FMA latency. A tail narrower than a vector uses masked loads.
//! Weights are read with unaligned loads straight from the file bytes (x86 is little-endian,
//! as the format is).
#![allow(unused_unsafe)] // several intrinsics are safe inside `target_feature` functions

use core::arch::x86_64::*;

// --- detection -------------------------------------------------------------------------------

fn cpuid(leaf: u32) -> CpuidResult {
    // SAFETY: CPUID exists on every x86-64 CPU.
    unsafe { __cpuid_count(leaf, 0) }
}

/// The XCR0 register: which register states the OS saves on a context switch.
fn xcr0() -> u64 {
    #[target_feature(enable = "xsave")]
    unsafe fn xgetbv0() -> u64 {
        // SAFETY: the caller checked OSXSAVE, so XGETBV is enabled.
        unsafe { _xgetbv(0) }
    }
    const OSXSAVE: u32 = 1 << 27;
    if cpuid(1).ecx & OSXSAVE == 0 {
        return 0;
    }
    // SAFETY: OSXSAVE is set, so the CPU has XSAVE and the OS enabled XGETBV.
    unsafe { xgetbv0() }
}

fn leaf7_ebx() -> u32 {
    if cpuid(0).eax < 7 {
        0
    } else {
        cpuid(7).ebx
    }
}

pub(super) fn has_avx2_fma() -> bool {
    const FMA: u32 = 1 << 12;
    const AVX: u32 = 1 << 28;
    const AVX2: u32 = 1 << 5;
    const XMM_YMM: u64 = 0b110;
    let ecx = cpuid(1).ecx;
    ecx & FMA != 0 && ecx & AVX != 0 && leaf7_ebx() & AVX2 != 0 && xcr0() & XMM_YMM == XMM_YMM
}

pub(super) fn has_avx512f() -> bool {
    const AVX512F: u32 = 1 << 16;
    const XMM_YMM_ZMM: u64 = 0b1110_0110; // SSE, AVX, opmask, ZMM_Hi256, Hi16_ZMM
    has_avx2_fma() && leaf7_ebx() & AVX512F != 0 && xcr0() & XMM_YMM_ZMM == XMM_YMM_ZMM
}

// --- AVX2 + FMA ------------------------------------------------------------------------------

/// `y = x W + b`; `w` holds `x.len() * y.len()` values and `b` holds `y.len()` (the caller
/// checked), as little-endian bytes.
///
/// # Safety
/// The CPU supports AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn dense_avx2(w: &[u8], b: &[u8], x: &[f32], y: &mut [f32]) {
    let n_out = y.len();
    let (w, b, out) = (w.as_ptr().cast::<f32>(), b.as_ptr().cast::<f32>(), y.as_mut_ptr());
    let mut col = 0;
    // SAFETY (all blocks): each block touches columns [col, col + width) with
    // col + width <= n_out, of rows 0..x.len(): inside `w`, `b` and `y`.
    unsafe {
        while col + 64 <= n_out {
            block_avx2::<8, 1>(w, b, x, out, n_out, col);
            col += 64;
        }
        if col + 32 <= n_out {
            block_avx2::<4, 2>(w, b, x, out, n_out, col);
            col += 32;
        }
        if col + 16 <= n_out {
            block_avx2::<2, 4>(w, b, x, out, n_out, col);
            col += 16;
        }
        if col + 8 <= n_out {
            block_avx2::<1, 8>(w, b, x, out, n_out, col);
            col += 8;
        }
        if col < n_out {
            tail_avx2(w, b, x, out, n_out, col);
        }
    }
}

#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn block_avx2<const R: usize, const S: usize>(
    w: *const f32,
    b: *const f32,
    x: &[f32],
    y: *mut f32,
    n_out: usize,
    col: usize,
) {
    let n_in = x.len();
    let mut acc = [[_mm256_setzero_ps(); R]; S];
    let mut j = 0;
    // SAFETY: see `dense_avx2`; j + s < n_in inside the loops.
    unsafe {
        while j + S <= n_in {
            for (s, acc) in acc.iter_mut().enumerate() {
                let xj = _mm256_set1_ps(*x.get_unchecked(j + s));
                let row = w.add((j + s) * n_out + col);
                for (r, a) in acc.iter_mut().enumerate() {
                    *a = _mm256_fmadd_ps(xj, _mm256_loadu_ps(row.add(8 * r)), *a);
                }
            }
            j += S;
        }
        while j < n_in {
            let xj = _mm256_set1_ps(*x.get_unchecked(j));
            let row = w.add(j * n_out + col);
            for (r, a) in acc[0].iter_mut().enumerate() {
                *a = _mm256_fmadd_ps(xj, _mm256_loadu_ps(row.add(8 * r)), *a);
            }
            j += 1;
        }
        for r in 0..R {
            let mut sum = _mm256_loadu_ps(b.add(col + 8 * r));
            for acc in &acc {
                sum = _mm256_add_ps(sum, acc[r]);
            }
            _mm256_storeu_ps(y.add(col + 8 * r), sum);
        }
    }
}

/// The last `n_out - col < 8` columns, with masked loads and stores.
#[target_feature(enable = "avx2,fma")]
unsafe fn tail_avx2(
    w: *const f32,
    b: *const f32,
    x: &[f32],
    y: *mut f32,
    n_out: usize,
    col: usize,
) {
    const S: usize = 8;
    let left = (n_out - col) as i32;
    let mask =
        _mm256_cmpgt_epi32(_mm256_set1_epi32(left), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
    let n_in = x.len();
    let mut acc = [_mm256_setzero_ps(); S];
    // SAFETY: masked-off lanes are not accessed; the others are columns < n_out.
    unsafe {
        for j in 0..n_in {
            let xj = _mm256_set1_ps(*x.get_unchecked(j));
            let wj = _mm256_maskload_ps(w.add(j * n_out + col), mask);
            acc[j % S] = _mm256_fmadd_ps(xj, wj, acc[j % S]);
        }
        let mut sum = _mm256_maskload_ps(b.add(col), mask);
        for a in acc {
            sum = _mm256_add_ps(sum, a);
        }
        _mm256_maskstore_ps(y.add(col), mask, sum);
    }
}

/// `exp(v)` to about 2 ulp for `v` in [-87, 88]: Cephes' range reduction `v = k ln2 + r`,
/// `|r| <= ln2 / 2`, and its degree-7 polynomial. Below -87 it answers `e^-87`; above
/// `ln(f32::MAX)` it answers `+inf` and for NaN NaN, as `libm::expf` does, so that swish of
/// `-inf` is `-inf / inf = NaN` here as in the portable kernel (a clamped `e^88` made it `-inf`).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn exp_avx2(v: __m256) -> __m256 {
    let overflow = _mm256_cmp_ps::<_CMP_GT_OQ>(v, _mm256_set1_ps(LN_F32_MAX));
    // v second: MINPS/MAXPS answer the second operand for a NaN, so exp(NaN) is NaN.
    let v = _mm256_min_ps(_mm256_set1_ps(EXP_MAX), _mm256_max_ps(_mm256_set1_ps(EXP_MIN), v));
    let k = _mm256_cvtps_epi32(_mm256_mul_ps(v, _mm256_set1_ps(core::f32::consts::LOG2_E)));
    let kf = _mm256_cvtepi32_ps(k);
    let r = _mm256_fnmadd_ps(kf, _mm256_set1_ps(LN2_HI), v);
    let r = _mm256_fnmadd_ps(kf, _mm256_set1_ps(LN2_LO), r);
    let mut p = _mm256_set1_ps(EXP_POLY[0]);
    for c in &EXP_POLY[1..] {
        p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(*c));
    }
    let p = _mm256_fmadd_ps(p, _mm256_mul_ps(r, r), _mm256_add_ps(r, _mm256_set1_ps(1.0)));
    let scale =
        _mm256_castsi256_ps(_mm256_slli_epi32::<23>(_mm256_add_epi32(k, _mm256_set1_epi32(127))));
    _mm256_blendv_ps(_mm256_mul_ps(p, scale), _mm256_set1_ps(f32::INFINITY), overflow)
}

/// Swish in place.
///
/// # Safety
/// The CPU supports AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn swish_avx2(y: &mut [f32]) {
    let (chunks, rest) = y.as_chunks_mut::<8>();
    let one = _mm256_set1_ps(1.0);
    for c in chunks {
        // SAFETY: `c` is 8 contiguous f32.
        unsafe {
            let v = _mm256_loadu_ps(c.as_ptr());
            let e = exp_avx2(_mm256_sub_ps(_mm256_setzero_ps(), v));
            _mm256_storeu_ps(c.as_mut_ptr(), _mm256_div_ps(v, _mm256_add_ps(one, e)));
        }
    }
    rest.iter_mut().for_each(|v| *v = super::swish(*v));
}

/// `ln(1 + e^x)` on 8 lanes: `max(x, 0) + ln(1 + t)`, `t = e^-|x|` in (0, 1], and
/// `ln(1 + t) = 2 atanh(u)`, `u = t / (2 + t)` in (0, 1/3], by its odd series to `u^13`
/// (truncation below 2e-8 relative). No range reduction: `1 + t` never leaves (1, 2].
#[inline]
#[target_feature(enable = "avx2,fma")]
fn softplus_avx2(x: __m256) -> __m256 {
    let abs = _mm256_andnot_ps(_mm256_set1_ps(-0.0), x);
    let t = exp_avx2(_mm256_sub_ps(_mm256_setzero_ps(), abs));
    let u = _mm256_div_ps(t, _mm256_add_ps(_mm256_set1_ps(2.0), t));
    let u2 = _mm256_mul_ps(u, u);
    let mut p = _mm256_set1_ps(1.0 / 13.0);
    for c in [1.0 / 11.0, 1.0 / 9.0, 1.0 / 7.0, 1.0 / 5.0, 1.0 / 3.0, 1.0] {
        p = _mm256_fmadd_ps(p, u2, _mm256_set1_ps(c));
    }
    let log1p = _mm256_mul_ps(_mm256_add_ps(u, u), p);
    // MAXPS answers its second operand when either is NaN: x second, so a NaN stays NaN (as in
    // the portable softplus) instead of becoming 0 and the clamp's answer log_var_max.
    _mm256_add_ps(_mm256_max_ps(_mm256_setzero_ps(), x), log1p)
}

/// The log-variance soft clamp of [`crate::network::bound_log_var`] in place, 8 lanes at a
/// time; `min` and `max` are `lv.len()` little-endian values (the caller checked).
///
/// # Safety
/// The CPU supports AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn bound_log_var_avx2(lv: &mut [f32], min: &[u8], max: &[u8]) {
    let n = lv.len();
    let (lo, hi, p) = (min.as_ptr().cast::<f32>(), max.as_ptr().cast::<f32>(), lv.as_mut_ptr());
    let mut i = 0;
    while i + 8 <= n {
        // SAFETY: i + 8 <= n, and `min`, `max` hold n values.
        unsafe {
            let (l, h, v) =
                (_mm256_loadu_ps(lo.add(i)), _mm256_loadu_ps(hi.add(i)), _mm256_loadu_ps(p.add(i)));
            let v = _mm256_sub_ps(h, softplus_avx2(_mm256_sub_ps(h, v)));
            let v = _mm256_add_ps(l, softplus_avx2(_mm256_sub_ps(v, l)));
            _mm256_storeu_ps(p.add(i), v);
        }
        i += 8;
    }
    for k in i..n {
        let m = |b: &[u8]| f32::from_le_bytes([b[4 * k], b[4 * k + 1], b[4 * k + 2], b[4 * k + 3]]);
        lv[k] = crate::network::bound_log_var(lv[k], m(min), m(max));
    }
}

const EXP_MIN: f32 = -87.0;
const EXP_MAX: f32 = 88.0;
/// `ln(f32::MAX)`: above it `exp` overflows to `+inf`.
const LN_F32_MAX: f32 = 88.722_84;
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// `exp(r) ~ 1 + r + r^2 * P(r)`, `P` from Cephes `expf`, highest degree first.
const EXP_POLY: [f32; 6] =
    [1.987_569_1e-4, 1.398_199_9e-3, 8.333_452e-3, 4.166_579_6e-2, 1.666_666_5e-1, 0.5];

// --- AVX-512F --------------------------------------------------------------------------------

/// `y = x W + b`, as [`dense_avx2`] with 16 lanes.
///
/// # Safety
/// The CPU supports AVX-512F.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn dense_avx512(w: &[u8], b: &[u8], x: &[f32], y: &mut [f32]) {
    let n_out = y.len();
    let (w, b, out) = (w.as_ptr().cast::<f32>(), b.as_ptr().cast::<f32>(), y.as_mut_ptr());
    // Up to 256 outputs fit in registers at once (16 of the 32 ZMM registers): then every
    // weight row is streamed once, front to back, the pattern the prefetchers serve best.
    // Below 5 vectors there are too few independent FMA chains to hide the latency, and the
    // column blocks below, which split the inputs over several accumulators, are faster.
    let vectors = n_out.div_ceil(16);
    if (5..=16).contains(&vectors) {
        let tail: __mmask16 =
            if n_out.is_multiple_of(16) { u16::MAX } else { (1u16 << (n_out % 16)) - 1 };
        // SAFETY: `rows_avx512::<V>` touches V vectors of columns, the last masked to n_out.
        unsafe {
            macro_rules! rows {
                ($($v:literal)*) => {
                    match vectors {
                        $($v => rows_avx512::<$v>(w, b, x, out, n_out, tail),)*
                        _ => {}
                    }
                };
            }
            rows!(5 6 7 8 9 10 11 12 13 14 15 16);
        }
        return;
    }
    let mut col = 0;
    // SAFETY: as in `dense_avx2`.
    unsafe {
        while col + 128 <= n_out {
            block_avx512::<8, 1>(w, b, x, out, n_out, col);
            col += 128;
        }
        if col + 64 <= n_out {
            block_avx512::<4, 2>(w, b, x, out, n_out, col);
            col += 64;
        }
        if col + 32 <= n_out {
            block_avx512::<2, 4>(w, b, x, out, n_out, col);
            col += 32;
        }
        if col + 16 <= n_out {
            block_avx512::<1, 8>(w, b, x, out, n_out, col);
            col += 16;
        }
        if col < n_out {
            tail_avx512(w, b, x, out, n_out, col);
        }
    }
}

/// All `n_out <= 16 V` outputs in `V` registers, the last vector masked by `tail`.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn rows_avx512<const V: usize>(
    w: *const f32,
    b: *const f32,
    x: &[f32],
    y: *mut f32,
    n_out: usize,
    tail: __mmask16,
) {
    let mut acc = [_mm512_setzero_ps(); V];
    // SAFETY: vectors 0..V-1 are whole columns < n_out; the last one is masked to n_out.
    unsafe {
        for (j, &xj) in x.iter().enumerate() {
            let xj = _mm512_set1_ps(xj);
            let row = w.add(j * n_out);
            for (r, a) in acc.iter_mut().enumerate().take(V - 1) {
                *a = _mm512_fmadd_ps(xj, _mm512_loadu_ps(row.add(16 * r)), *a);
            }
            acc[V - 1] =
                _mm512_fmadd_ps(xj, _mm512_maskz_loadu_ps(tail, row.add(16 * (V - 1))), acc[V - 1]);
        }
        for (r, a) in acc.iter().enumerate().take(V - 1) {
            _mm512_storeu_ps(y.add(16 * r), _mm512_add_ps(*a, _mm512_loadu_ps(b.add(16 * r))));
        }
        let last = _mm512_add_ps(acc[V - 1], _mm512_maskz_loadu_ps(tail, b.add(16 * (V - 1))));
        _mm512_mask_storeu_ps(y.add(16 * (V - 1)), tail, last);
    }
}

#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn block_avx512<const R: usize, const S: usize>(
    w: *const f32,
    b: *const f32,
    x: &[f32],
    y: *mut f32,
    n_out: usize,
    col: usize,
) {
    let n_in = x.len();
    let mut acc = [[_mm512_setzero_ps(); R]; S];
    let mut j = 0;
    // SAFETY: see `dense_avx2`.
    unsafe {
        while j + S <= n_in {
            for (s, acc) in acc.iter_mut().enumerate() {
                let xj = _mm512_set1_ps(*x.get_unchecked(j + s));
                let row = w.add((j + s) * n_out + col);
                for (r, a) in acc.iter_mut().enumerate() {
                    *a = _mm512_fmadd_ps(xj, _mm512_loadu_ps(row.add(16 * r)), *a);
                }
            }
            j += S;
        }
        while j < n_in {
            let xj = _mm512_set1_ps(*x.get_unchecked(j));
            let row = w.add(j * n_out + col);
            for (r, a) in acc[0].iter_mut().enumerate() {
                *a = _mm512_fmadd_ps(xj, _mm512_loadu_ps(row.add(16 * r)), *a);
            }
            j += 1;
        }
        for r in 0..R {
            let mut sum = _mm512_loadu_ps(b.add(col + 16 * r));
            for acc in &acc {
                sum = _mm512_add_ps(sum, acc[r]);
            }
            _mm512_storeu_ps(y.add(col + 16 * r), sum);
        }
    }
}

#[target_feature(enable = "avx512f")]
unsafe fn tail_avx512(
    w: *const f32,
    b: *const f32,
    x: &[f32],
    y: *mut f32,
    n_out: usize,
    col: usize,
) {
    const S: usize = 8;
    let mask: __mmask16 = (1u16 << (n_out - col)) - 1; // n_out - col < 16
    let n_in = x.len();
    let mut acc = [_mm512_setzero_ps(); S];
    // SAFETY: masked-off lanes are not accessed; the others are columns < n_out.
    unsafe {
        for j in 0..n_in {
            let xj = _mm512_set1_ps(*x.get_unchecked(j));
            let wj = _mm512_maskz_loadu_ps(mask, w.add(j * n_out + col));
            acc[j % S] = _mm512_fmadd_ps(xj, wj, acc[j % S]);
        }
        let mut sum = _mm512_maskz_loadu_ps(mask, b.add(col));
        for a in acc {
            sum = _mm512_add_ps(sum, a);
        }
        _mm512_mask_storeu_ps(y.add(col), mask, sum);
    }
}

/// As [`exp_avx2`], 16 lanes.
#[inline]
#[target_feature(enable = "avx512f")]
fn exp_avx512(v: __m512) -> __m512 {
    let overflow = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(v, _mm512_set1_ps(LN_F32_MAX));
    let v = _mm512_min_ps(_mm512_set1_ps(EXP_MAX), _mm512_max_ps(_mm512_set1_ps(EXP_MIN), v));
    let k = _mm512_cvtps_epi32(_mm512_mul_ps(v, _mm512_set1_ps(core::f32::consts::LOG2_E)));
    let kf = _mm512_cvtepi32_ps(k);
    let r = _mm512_fnmadd_ps(kf, _mm512_set1_ps(LN2_HI), v);
    let r = _mm512_fnmadd_ps(kf, _mm512_set1_ps(LN2_LO), r);
    let mut p = _mm512_set1_ps(EXP_POLY[0]);
    for c in &EXP_POLY[1..] {
        p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(*c));
    }
    let p = _mm512_fmadd_ps(p, _mm512_mul_ps(r, r), _mm512_add_ps(r, _mm512_set1_ps(1.0)));
    let scale =
        _mm512_castsi512_ps(_mm512_slli_epi32::<23>(_mm512_add_epi32(k, _mm512_set1_epi32(127))));
    _mm512_mask_blend_ps(overflow, _mm512_mul_ps(p, scale), _mm512_set1_ps(f32::INFINITY))
}

/// Swish in place.
///
/// # Safety
/// The CPU supports AVX-512F.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn swish_avx512(y: &mut [f32]) {
    let one = _mm512_set1_ps(1.0);
    let n = y.len();
    let p = y.as_mut_ptr();
    let mut i = 0;
    while i < n {
        let left = n - i;
        let mask: __mmask16 = if left >= 16 { u16::MAX } else { (1u16 << left) - 1 };
        // SAFETY: lanes past the end are masked off.
        unsafe {
            let v = _mm512_maskz_loadu_ps(mask, p.add(i));
            let e = exp_avx512(_mm512_sub_ps(_mm512_setzero_ps(), v));
            _mm512_mask_storeu_ps(p.add(i), mask, _mm512_div_ps(v, _mm512_add_ps(one, e)));
        }
        i += 16;
    }
}
