//! x86-64 kernels: AVX2 + FMA (8 lanes) and AVX-512F (16 lanes), with CPUID detection.
//!
//! A dense layer is computed in column blocks: a block of `R` vectors of outputs stays in
//! registers while the kernel walks every input `j`, broadcasting `x[j]` and fusing it with the
//! contiguous slice of weight row `j` under the block. Narrow blocks split the walk over `j`
//! into `S` interleaved accumulators, so there are always about 8 independent FMA chains in
//! flight: enough to hide the FMA latency. A tail narrower than a vector uses masked loads.
//! Weights are read with unaligned loads straight from the file bytes (x86 is little-endian,
//! as the format is), as `f32` or, for a version 2 file, as bf16 widened to `f32` in the
//! register (zero-extend to 32 bits, shift left by 16: exact). Every dense kernel is generic
//! over that choice ([`Wts`]), so both kinds run the same loops.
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

// --- weights --------------------------------------------------------------------------------

/// A dense layer's weights as the kernels read them: `len` little-endian values, `f32` when
/// `H` is false, bf16 when it is true.
#[derive(Clone, Copy)]
pub(super) struct Wts<const H: bool> {
    p: *const u8,
    len: usize,
}

impl<const H: bool> Wts<H> {
    pub(super) fn new(bytes: &[u8]) -> Self {
        Wts { p: bytes.as_ptr(), len: bytes.len() / if H { 2 } else { 4 } }
    }

    /// Values `i..i + 8`.
    ///
    /// # Safety
    /// `i + 8 <= len`; the CPU supports AVX2.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn l8(self, i: usize) -> __m256 {
        // SAFETY: the caller's bound.
        unsafe {
            if H {
                widen8(_mm_loadu_si128(self.p.add(2 * i).cast()))
            } else {
                _mm256_loadu_ps(self.p.add(4 * i).cast())
            }
        }
    }

    /// Values `i..i + left` (`left < 8`, `mask`'s first `left` lanes set) in the first lanes;
    /// the others are zero for `f32` and, for bf16, whatever follows (lanes no store reads).
    ///
    /// # Safety
    /// `i + left <= len`; the CPU supports AVX2.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn l8_tail(self, i: usize, mask: __m256i, left: usize) -> __m256 {
        // SAFETY: a full load only where 8 values remain; else a copy of the `left` there are.
        unsafe {
            if !H {
                _mm256_maskload_ps(self.p.add(4 * i).cast(), mask)
            } else if i + 8 <= self.len {
                widen8(_mm_loadu_si128(self.p.add(2 * i).cast()))
            } else {
                let mut buf = [0u8; 16];
                core::ptr::copy_nonoverlapping(self.p.add(2 * i), buf.as_mut_ptr(), 2 * left);
                widen8(_mm_loadu_si128(buf.as_ptr().cast()))
            }
        }
    }

    /// Values `i..i + 16`.
    ///
    /// # Safety
    /// `i + 16 <= len`; the CPU supports AVX-512F.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn l16(self, i: usize) -> __m512 {
        // SAFETY: the caller's bound.
        unsafe {
            if H {
                widen16(_mm256_loadu_si256(self.p.add(2 * i).cast()))
            } else {
                _mm512_loadu_ps(self.p.add(4 * i).cast())
            }
        }
    }

    /// The values under `mask` (its set lanes are the first ones) from `i`, as [`Wts::l8_tail`].
    ///
    /// # Safety
    /// `i + mask.count_ones() <= len`; the CPU supports AVX-512F.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn l16_tail(self, i: usize, mask: __mmask16) -> __m512 {
        // SAFETY: as in `l8_tail`.
        unsafe {
            if !H {
                _mm512_maskz_loadu_ps(mask, self.p.add(4 * i).cast())
            } else if i + 16 <= self.len {
                widen16(_mm256_loadu_si256(self.p.add(2 * i).cast()))
            } else {
                let mut buf = [0u8; 32];
                let left = mask.count_ones() as usize;
                core::ptr::copy_nonoverlapping(self.p.add(2 * i), buf.as_mut_ptr(), 2 * left);
                widen16(_mm256_loadu_si256(buf.as_ptr().cast()))
            }
        }
    }
}

/// 8 bf16 values to `f32`: the bits are the upper half of the `f32`'s.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn widen8(h: __m128i) -> __m256 {
    _mm256_castsi256_ps(_mm256_slli_epi32::<16>(_mm256_cvtepu16_epi32(h)))
}

/// 16 bf16 values to `f32`.
#[inline]
#[target_feature(enable = "avx512f")]
fn widen16(h: __m256i) -> __m512 {
    _mm512_castsi512_ps(_mm512_slli_epi32::<16>(_mm512_cvtepu16_epi32(h)))
}

// --- AVX2 + FMA ------------------------------------------------------------------------------

/// `y = x W + b`; `w` holds `x.len() * y.len()` values and `b` holds `y.len()` (the caller
/// checked), as little-endian bytes.
///
/// # Safety
/// The CPU supports AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn dense_avx2<const H: bool>(w: &[u8], b: &[u8], x: &[f32], y: &mut [f32]) {
    let n_out = y.len();
    let (w, b, out) = (Wts::<H>::new(w), b.as_ptr().cast::<f32>(), y.as_mut_ptr());
    let mut col = 0;
    // SAFETY (all blocks): each block touches columns [col, col + width) with
    // col + width <= n_out, of rows 0..x.len(): inside `w`, `b` and `y`.
    unsafe {
        if H {
            // bf16: columns 16 at a time as pairs (`pairs_bf16_avx2`); the last < 16 below.
            let w = Wts::<true> { p: w.p, len: w.len };
            while col + 64 <= n_out {
                pairs_bf16_avx2::<4, 1>(w, b, x, out, n_out, col);
                col += 64;
            }
            if col + 32 <= n_out {
                pairs_bf16_avx2::<2, 2>(w, b, x, out, n_out, col);
                col += 32;
            }
            if col + 16 <= n_out {
                pairs_bf16_avx2::<1, 4>(w, b, x, out, n_out, col);
                col += 16;
            }
        }
        while col + 64 <= n_out {
            block_avx2::<H, 8, 1>(w, b, x, out, n_out, col);
            col += 64;
        }
        if col + 32 <= n_out {
            block_avx2::<H, 4, 2>(w, b, x, out, n_out, col);
            col += 32;
        }
        if col + 16 <= n_out {
            block_avx2::<H, 2, 4>(w, b, x, out, n_out, col);
            col += 16;
        }
        if col + 8 <= n_out {
            block_avx2::<H, 1, 8>(w, b, x, out, n_out, col);
            col += 8;
        }
        if col < n_out {
            tail_avx2::<H>(w, b, x, out, n_out, col);
        }
    }
}

#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn block_avx2<const H: bool, const R: usize, const S: usize>(
    w: Wts<H>,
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
                let row = (j + s) * n_out + col;
                for (r, a) in acc.iter_mut().enumerate() {
                    *a = _mm256_fmadd_ps(xj, w.l8(row + 8 * r), *a);
                }
            }
            j += S;
        }
        while j < n_in {
            let xj = _mm256_set1_ps(*x.get_unchecked(j));
            let row = j * n_out + col;
            for (r, a) in acc[0].iter_mut().enumerate() {
                *a = _mm256_fmadd_ps(xj, w.l8(row + 8 * r), *a);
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

/// bf16 weights, the `16 P` columns from `col`. Each row's weights there are read 16 at a time
/// as 8 `u32` lanes, a pair of bf16 weights each: `<< 16` is the even column's `f32` and
/// `& 0xffff0000` the odd one's. That is two plain ALU operations and one load per 16
/// weights, where widening 8 bf16 lanes costs a load, a shuffle and a shift per 8: on a CPU
/// without AVX-512 the widening, not the bytes, was what bf16 queries waited on (as fast as
/// `f32` ones). The even and odd accumulators are interleaved back once at the end. With
/// `P < 4` the inputs are split over `S` accumulator sets, for 8 independent FMA chains; `P`
/// stops at 4 because 8 accumulators, the input, the mask and a loaded row fill the 16
/// registers.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn pairs_bf16_avx2<const P: usize, const S: usize>(
    w: Wts<true>,
    b: *const f32,
    x: &[f32],
    y: *mut f32,
    n_out: usize,
    col: usize,
) {
    let n_in = x.len();
    let upper = _mm256_set1_epi32(0xffff_0000u32 as i32);
    let (mut even, mut odd) = ([[_mm256_setzero_ps(); P]; S], [[_mm256_setzero_ps(); P]; S]);
    let mut j = 0;
    // SAFETY: see `dense_avx2`: every load is 16 columns < col + 16 P <= n_out of a row < n_in.
    unsafe {
        // Row `j` into accumulator set `s` (a macro, not a closure: a closure would not
        // inherit this function's target features).
        macro_rules! row_into {
            ($j:expr, $s:expr) => {
                let xv = _mm256_set1_ps(*x.get_unchecked($j));
                let row = $j * n_out + col;
                for p in 0..P {
                    let v = _mm256_loadu_si256(w.p.add(2 * (row + 16 * p)).cast());
                    let e = _mm256_castsi256_ps(_mm256_slli_epi32::<16>(v));
                    let o = _mm256_castsi256_ps(_mm256_and_si256(v, upper));
                    even[$s][p] = _mm256_fmadd_ps(xv, e, even[$s][p]);
                    odd[$s][p] = _mm256_fmadd_ps(xv, o, odd[$s][p]);
                }
            };
        }
        while j + S <= n_in {
            for s in 0..S {
                row_into!(j + s, s);
            }
            j += S;
        }
        while j < n_in {
            row_into!(j, 0);
            j += 1;
        }
        for p in 0..P {
            // The bias first, then each set in turn: the sums `block_avx2` makes, in its
            // order, so a bf16 file and its f32 widening answer bit for bit alike.
            let c = col + 16 * p;
            let (mut first, mut second) =
                (_mm256_loadu_ps(b.add(c)), _mm256_loadu_ps(b.add(c + 8)));
            for s in 0..S {
                // Lane k of `even` is column 2k of the 16, of `odd` column 2k + 1.
                let lo = _mm256_unpacklo_ps(even[s][p], odd[s][p]); // columns 0 1 2 3 | 8 9 10 11
                let hi = _mm256_unpackhi_ps(even[s][p], odd[s][p]); // columns 4 5 6 7 | 12 13 14 15
                first = _mm256_add_ps(first, _mm256_permute2f128_ps::<0x20>(lo, hi));
                second = _mm256_add_ps(second, _mm256_permute2f128_ps::<0x31>(lo, hi));
            }
            _mm256_storeu_ps(y.add(c), first);
            _mm256_storeu_ps(y.add(c + 8), second);
        }
    }
}

/// The last `n_out - col < 8` columns, with masked loads and stores.
#[target_feature(enable = "avx2,fma")]
unsafe fn tail_avx2<const H: bool>(
    w: Wts<H>,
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
            let wj = w.l8_tail(j * n_out + col, mask, left as usize);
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
pub(super) unsafe fn dense_avx512<const H: bool>(w: &[u8], b: &[u8], x: &[f32], y: &mut [f32]) {
    let n_out = y.len();
    let (w, b, out) = (Wts::<H>::new(w), b.as_ptr().cast::<f32>(), y.as_mut_ptr());
    // Up to 256 outputs fit in registers at once (16 of the 32 ZMM registers): then every
    // weight row is streamed once, front to back, the pattern the prefetchers serve best.
    // Below 5 vectors there are too few independent FMA chains to hide the latency, and the
    // column blocks below, which split the inputs over several accumulators, are faster.
    let vectors = n_out.div_ceil(16);
    if H && (3..=8).contains(&(n_out / 32)) {
        let w = Wts::<true> { p: w.p, len: w.len };
        // SAFETY: `rows_bf16_avx512::<P>` touches the 32 P columns and the rest < 32 of every row.
        unsafe {
            macro_rules! pairs {
                ($($p:literal)*) => {
                    match n_out / 32 {
                        $($p => rows_bf16_avx512::<$p>(w, b, x, out, n_out),)*
                        _ => {}
                    }
                };
            }
            pairs!(3 4 5 6 7 8);
        }
        return;
    }
    if (5..=16).contains(&vectors) {
        let tail: __mmask16 =
            if n_out.is_multiple_of(16) { u16::MAX } else { (1u16 << (n_out % 16)) - 1 };
        // SAFETY: `rows_avx512::<V>` touches V vectors of columns, the last masked to n_out.
        unsafe {
            macro_rules! rows {
                ($($v:literal)*) => {
                    match vectors {
                        $($v => rows_avx512::<H, $v>(w, b, x, out, n_out, tail),)*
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
            block_avx512::<H, 8, 1>(w, b, x, out, n_out, col);
            col += 128;
        }
        if col + 64 <= n_out {
            block_avx512::<H, 4, 2>(w, b, x, out, n_out, col);
            col += 64;
        }
        if col + 32 <= n_out {
            block_avx512::<H, 2, 4>(w, b, x, out, n_out, col);
            col += 32;
        }
        if col + 16 <= n_out {
            block_avx512::<H, 1, 8>(w, b, x, out, n_out, col);
            col += 16;
        }
        if col < n_out {
            tail_avx512::<H>(w, b, x, out, n_out, col);
        }
    }
}

/// All `n_out <= 16 V` outputs in `V` registers, the last vector masked by `tail`.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn rows_avx512<const H: bool, const V: usize>(
    w: Wts<H>,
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
            let row = j * n_out;
            for (r, a) in acc.iter_mut().enumerate().take(V - 1) {
                *a = _mm512_fmadd_ps(xj, w.l16(row + 16 * r), *a);
            }
            acc[V - 1] = _mm512_fmadd_ps(xj, w.l16_tail(row + 16 * (V - 1), tail), acc[V - 1]);
        }
        for (r, a) in acc.iter().enumerate().take(V - 1) {
            _mm512_storeu_ps(y.add(16 * r), _mm512_add_ps(*a, _mm512_loadu_ps(b.add(16 * r))));
        }
        let last = _mm512_add_ps(acc[V - 1], _mm512_maskz_loadu_ps(tail, b.add(16 * (V - 1))));
        _mm512_mask_storeu_ps(y.add(16 * (V - 1)), tail, last);
    }
}

/// bf16 weights with all `n_out` (96 to 287) outputs in registers. The first `32 P` columns
/// are read 32 at a time as 16 `u32` lanes, a pair of bf16 weights each: `<< 16` is the even
/// column's `f32` and `& 0xffff0000` the odd one's, two plain ALU operations where widening 16
/// bf16 lanes is a cross-lane shuffle (one port). The even and odd accumulators are
/// interleaved back once at the end; the last `n_out - 32 P < 32` columns are read as the
/// other kernels read them.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn rows_bf16_avx512<const P: usize>(
    w: Wts<true>,
    b: *const f32,
    x: &[f32],
    y: *mut f32,
    n_out: usize,
) {
    let rest = n_out - 32 * P;
    let lanes = |n: usize| -> __mmask16 {
        if n >= 16 {
            u16::MAX
        } else {
            (1u16 << n) - 1
        }
    };
    let (m0, m1) = (lanes(rest), lanes(rest.saturating_sub(16)));
    let upper = _mm512_set1_epi32(0xffff_0000u32 as i32);
    let (mut even, mut odd) = ([_mm512_setzero_ps(); P], [_mm512_setzero_ps(); P]);
    let (mut t0, mut t1) = (_mm512_setzero_ps(), _mm512_setzero_ps());
    // SAFETY: every pair load is 32 columns < 32 P of row j; the rest's loads are bounded by
    // their masks (`l16_tail`).
    unsafe {
        for (j, &xj) in x.iter().enumerate() {
            let xv = _mm512_set1_ps(xj);
            let row = j * n_out;
            for p in 0..P {
                let v = _mm512_loadu_si512(w.p.add(2 * (row + 32 * p)).cast());
                let (e, o) = (_mm512_slli_epi32::<16>(v), _mm512_and_si512(v, upper));
                even[p] = _mm512_fmadd_ps(xv, _mm512_castsi512_ps(e), even[p]);
                odd[p] = _mm512_fmadd_ps(xv, _mm512_castsi512_ps(o), odd[p]);
            }
            if rest > 0 {
                t0 = _mm512_fmadd_ps(xv, w.l16_tail(row + 32 * P, m0), t0);
            }
            if rest > 16 {
                t1 = _mm512_fmadd_ps(xv, w.l16_tail(row + 32 * P + 16, m1), t1);
            }
        }
        // Column 32 p + 2 k is even[p][k], 32 p + 2 k + 1 is odd[p][k].
        let first = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
        let second =
            _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31);
        for p in 0..P {
            let (lo, hi) = (
                _mm512_permutex2var_ps(even[p], first, odd[p]),
                _mm512_permutex2var_ps(even[p], second, odd[p]),
            );
            let c = 32 * p;
            _mm512_storeu_ps(y.add(c), _mm512_add_ps(lo, _mm512_loadu_ps(b.add(c))));
            _mm512_storeu_ps(y.add(c + 16), _mm512_add_ps(hi, _mm512_loadu_ps(b.add(c + 16))));
        }
        let c = 32 * P;
        if rest > 0 {
            let v = _mm512_add_ps(t0, _mm512_maskz_loadu_ps(m0, b.add(c)));
            _mm512_mask_storeu_ps(y.add(c), m0, v);
        }
        if rest > 16 {
            let v = _mm512_add_ps(t1, _mm512_maskz_loadu_ps(m1, b.add(c + 16)));
            _mm512_mask_storeu_ps(y.add(c + 16), m1, v);
        }
    }
}

#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn block_avx512<const H: bool, const R: usize, const S: usize>(
    w: Wts<H>,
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
                let row = (j + s) * n_out + col;
                for (r, a) in acc.iter_mut().enumerate() {
                    *a = _mm512_fmadd_ps(xj, w.l16(row + 16 * r), *a);
                }
            }
            j += S;
        }
        while j < n_in {
            let xj = _mm512_set1_ps(*x.get_unchecked(j));
            let row = j * n_out + col;
            for (r, a) in acc[0].iter_mut().enumerate() {
                *a = _mm512_fmadd_ps(xj, w.l16(row + 16 * r), *a);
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
unsafe fn tail_avx512<const H: bool>(
    w: Wts<H>,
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
            let wj = w.l16_tail(j * n_out + col, mask);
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
