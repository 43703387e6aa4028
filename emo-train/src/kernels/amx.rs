//! Matrix products on Intel AMX tiles: bf16 operands, f32 sums (`TDPBF16PS`).
//!
//! Why: a forward pass of 50,000 rollout rows is four 200-wide matmuls and the policy's two
//! 256-wide ones, and on this CPU f32 FMAs top out near 100 GFLOP/s a core in practice; the tile
//! unit does 16 x 16 x 32 bf16 products an instruction (about 400 GFLOP/s a core measured at
//! these shapes). It is used only where [`super::frozen`] is asked for bf16, and only when
//! [`available`] says the CPU has the tiles and the OS has granted them; everywhere else the
//! same products are formed by gemm on bf16-rounded values.
//!
//! The only way to get a [`PackedB`] is [`PackedB::of`], which returns one only when the tiles
//! are usable: holding one is the proof [`matmul`] relies on.
//!
//! Numbers: the product of two bf16 values is exact in f32 (8-bit significands), so AMX and the
//! gemm fallback differ only in the order of the f32 sums.

use std::sync::OnceLock;

/// Whether this CPU has AMX-BF16 and the OS lets this process use the tiles (asked once: Linux
/// makes a process request the tile state before its first tile instruction).
pub(crate) fn available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(detect)
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn detect() -> bool {
    use std::arch::x86_64::{__cpuid_count, _xgetbv};
    if std::env::var_os("EMO_NO_AMX").is_some() {
        return false;
    }
    // SAFETY: CPUID is on every x86_64 CPU; an unlisted leaf answers with the highest leaf's
    // data, and leaf 7's answer is used only when leaf 0 lists it. (A safe function in newer
    // Rust, unsafe in older: hence the allow.)
    #[allow(unused_unsafe)]
    let (max_leaf, leaf7, leaf1) =
        unsafe { (__cpuid_count(0, 0).eax, __cpuid_count(7, 0), __cpuid_count(1, 0)) };
    if max_leaf < 7 {
        return false;
    }
    let (bf16, tile) = (leaf7.edx & (1 << 22) != 0, leaf7.edx & (1 << 24) != 0);
    let osxsave = leaf1.ecx & (1 << 27) != 0;
    if !(bf16 && tile && osxsave) {
        return false;
    }
    // SAFETY: XGETBV exists when CPUID reports OSXSAVE (checked above).
    let xcr0 = unsafe { _xgetbv(0) };
    // XTILECFG and XTILEDATA (bits 17 and 18) enabled by the OS.
    if xcr0 & (0b11 << 17) != 0b11 << 17 {
        return false;
    }
    const ARCH_REQ_XCOMP_PERM: libc::c_long = 0x1023;
    const XFEATURE_XTILEDATA: libc::c_long = 18;
    // SAFETY: this arch_prctl only asks the kernel for a permission; it touches no memory.
    unsafe { libc::syscall(libc::SYS_arch_prctl, ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA) == 0 }
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
fn detect() -> bool {
    false
}

/// `x` rounded to bf16 (to nearest, ties to even), as its 16 bits. Finite inputs (a NaN's
/// payload may round to infinity; nothing here feeds one).
#[inline(always)]
pub(crate) fn bf16_bits(x: f32) -> u16 {
    let b = x.to_bits();
    ((b + 0x7fff + ((b >> 16) & 1)) >> 16) as u16
}

/// `x` rounded to bf16, as an f32.
#[inline(always)]
pub(crate) fn round_bf16(x: f32) -> f32 {
    f32::from_bits(u32::from(bf16_bits(x)) << 16)
}

/// A tile: 16 rows of 64 bytes (32 bf16 or 16 f32).
const TILE_ROWS: usize = 16;
/// bf16 values along k in one tile row.
const TILE_K: usize = 32;
/// Columns of one product tile.
const TILE_N: usize = 16;
/// bf16 values in one tile.
const TILE_LEN: usize = TILE_ROWS * TILE_K;

/// A right-hand matrix `B [k, n]` as bf16 tiles: `k` padded to 32, `n` to 16 with zeros, each
/// tile 16 rows of 16 `(B[2r, j], B[2r + 1, j])` pairs (the layout `TDPBF16PS` reads).
#[derive(Debug, Clone)]
pub(crate) struct PackedB {
    data: Vec<u16>,
    k: usize,
    k_tiles: usize,
    n_tiles: usize,
}

impl PackedB {
    /// `B[i, j] = at(i, j)` for `i < k`, `j < n`; `None` when the tiles are not usable here.
    pub fn of(k: usize, n: usize, at: impl Fn(usize, usize) -> f32) -> Option<PackedB> {
        if !available() {
            return None;
        }
        let (k_tiles, n_tiles) = (k.div_ceil(TILE_K), n.div_ceil(TILE_N));
        let mut data = vec![0u16; k_tiles * n_tiles * TILE_LEN];
        for nb in 0..n_tiles {
            for kb in 0..k_tiles {
                let tile = &mut data[(nb * k_tiles + kb) * TILE_LEN..][..TILE_LEN];
                for (r, row) in tile.chunks_exact_mut(TILE_K).enumerate() {
                    for (c, pair) in row.chunks_exact_mut(2).enumerate() {
                        let j = nb * TILE_N + c;
                        for (p, v) in pair.iter_mut().enumerate() {
                            let i = kb * TILE_K + 2 * r + p;
                            if i < k && j < n {
                                *v = bf16_bits(at(i, j));
                            }
                        }
                    }
                }
            }
        }
        Some(PackedB { data, k, k_tiles, n_tiles })
    }

    /// Columns of a product's rows: `n` padded to 16.
    pub fn padded_n(&self) -> usize {
        self.n_tiles * TILE_N
    }
}

/// Left-hand rows as bf16: rows padded to 32 and columns to 32 with zeros.
#[derive(Debug, Clone, Default)]
pub(crate) struct PackedA {
    data: Vec<u16>,
    k: usize,
    padded_k: usize,
}

impl PackedA {
    /// These become `rows` rows of `k` columns of `x` (row-major), rounded to bf16.
    pub fn set(&mut self, x: &[f32], rows: usize, k: usize) {
        let padded_k = k.div_ceil(TILE_K) * TILE_K;
        let padded_rows = rows.div_ceil(2 * TILE_ROWS) * 2 * TILE_ROWS;
        // Every value is written below (the rows, their padding, the padding rows): the buffer
        // is only grown, never cleared first (zeroing it took an eighth of a rollout step).
        self.data.truncate(padded_rows * padded_k);
        self.data.resize(padded_rows * padded_k, 0);
        (self.k, self.padded_k) = (k, padded_k);
        if padded_k == 0 {
            return;
        }
        let (body, pad) = self.data.split_at_mut(rows * padded_k);
        for (dst, src) in body.chunks_exact_mut(padded_k).zip(x.chunks_exact(k.max(1))) {
            let (values, zeros) = dst.split_at_mut(k);
            for (d, s) in values.iter_mut().zip(src) {
                *d = bf16_bits(*s);
            }
            zeros.fill(0);
        }
        pad.fill(0);
    }

    fn padded_rows(&self) -> usize {
        self.data.len() / self.padded_k.max(1)
    }
}

/// The tile configuration: palette 1, tiles 0 to 7 each 16 rows of 64 bytes.
#[repr(C, align(64))]
struct TileConfig([u8; 64]);

impl TileConfig {
    fn all_full() -> TileConfig {
        let mut c = [0u8; 64];
        c[0] = 1;
        for t in 0..8 {
            c[16 + 2 * t] = 64; // bytes a row (u16, little-endian)
            c[48 + t] = TILE_ROWS as u8;
        }
        TileConfig(c)
    }
}

/// `c = a . b`: `c` becomes `[a's padded rows, b.padded_n()]` f32, row-major. Blocks of 32 rows
/// by 32 columns, four accumulator tiles (tmm0-3), two of A (tmm4-5), two of B (tmm6-7).
///
/// # Panics
/// When `a` and `b` disagree on `k` (a caller's bug).
pub(crate) fn matmul(a: &PackedA, b: &PackedB, c: &mut Vec<f32>) {
    assert_eq!(a.k, b.k, "amx::matmul: a has {} columns, b {} rows", a.k, b.k);
    let (n_pad, m_pad) = (b.padded_n(), a.padded_rows());
    // The tile stores below write every value of `c`: grown, not cleared.
    c.truncate(m_pad * n_pad);
    c.resize(m_pad * n_pad, 0.0);
    if b.k_tiles == 0 || m_pad == 0 {
        c.fill(0.0);
        return;
    }
    // Strides in bytes: A's rows, B's tile rows, C's rows.
    let (sa, sb, sc) = (a.padded_k * 2, TILE_K * 2, n_pad * 4);
    let cfg = TileConfig::all_full();
    let (ap, bp, cp) = (a.data.as_ptr(), b.data.as_ptr(), c.as_mut_ptr());
    // SAFETY: a `PackedB` exists only where `available()` held, so the CPU has the tiles and
    // this process holds the OS's permission. Every tile load reads 16 rows of 64 bytes: A's at
    // rows m..m + 32 <= m_pad and bf16 columns kb * 32..kb * 32 + 32 <= padded_k (a.k == b.k, so
    // both pad to k_tiles * 32), B's inside tile (nb, kb) < (n_tiles, k_tiles); every store
    // writes 16 rows of 16 f32 of `c` at rows < m_pad and columns nb * 16..nb * 16 + 32 <= n_pad
    // (the second column tile only when nb + 1 < n_tiles): inside the buffers sized above. The
    // tile registers are used by nothing else in this process (the compiler never emits tile
    // instructions), and the tiles are released before returning.
    unsafe {
        use std::arch::asm;
        asm!("ldtilecfg [{}]", in(reg) cfg.0.as_ptr(), options(nostack, readonly));
        for m in (0..m_pad).step_by(2 * TILE_ROWS) {
            let a0 = ap.add(m * a.padded_k);
            let a1 = a0.add(TILE_ROWS * a.padded_k);
            let mut nb = 0;
            while nb < b.n_tiles {
                let pair = nb + 1 < b.n_tiles;
                asm!(
                    "tilezero tmm0",
                    "tilezero tmm1",
                    "tilezero tmm2",
                    "tilezero tmm3",
                    options(nostack, nomem)
                );
                for kb in 0..b.k_tiles {
                    asm!(
                        "tileloadd tmm4, [{a0} + {sa} * 1]",
                        "tileloadd tmm5, [{a1} + {sa} * 1]",
                        "tileloadd tmm6, [{b0} + {sb} * 1]",
                        "tdpbf16ps tmm0, tmm4, tmm6",
                        "tdpbf16ps tmm2, tmm5, tmm6",
                        a0 = in(reg) a0.add(kb * TILE_K),
                        a1 = in(reg) a1.add(kb * TILE_K),
                        b0 = in(reg) bp.add((nb * b.k_tiles + kb) * TILE_LEN),
                        sa = in(reg) sa,
                        sb = in(reg) sb,
                        options(nostack, readonly),
                    );
                    if pair {
                        asm!(
                            "tileloadd tmm7, [{b1} + {sb} * 1]",
                            "tdpbf16ps tmm1, tmm4, tmm7",
                            "tdpbf16ps tmm3, tmm5, tmm7",
                            b1 = in(reg) bp.add(((nb + 1) * b.k_tiles + kb) * TILE_LEN),
                            sb = in(reg) sb,
                            options(nostack, readonly),
                        );
                    }
                }
                let c0 = cp.add(m * n_pad + nb * TILE_N);
                let c1 = c0.add(TILE_ROWS * n_pad);
                asm!(
                    "tilestored [{c0} + {sc} * 1], tmm0",
                    "tilestored [{c1} + {sc} * 1], tmm2",
                    c0 = in(reg) c0,
                    c1 = in(reg) c1,
                    sc = in(reg) sc,
                    options(nostack),
                );
                if pair {
                    asm!(
                        "tilestored [{c0} + {sc} * 1], tmm1",
                        "tilestored [{c1} + {sc} * 1], tmm3",
                        c0 = in(reg) c0.add(TILE_N),
                        c1 = in(reg) c1.add(TILE_N),
                        sc = in(reg) sc,
                        options(nostack),
                    );
                }
                nb += 2;
            }
        }
        asm!("tilerelease", options(nostack, nomem));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_to_bf16_is_to_nearest_even() {
        assert_eq!(round_bf16(1.0), 1.0);
        // 1 + 2^-8 is halfway between 1 and 1 + 2^-7: ties go to the even one, 1.
        assert_eq!(round_bf16(1.0 + 1.0 / 256.0), 1.0);
        assert_eq!(round_bf16(1.0 + 3.0 / 256.0), 1.0 + 4.0 / 256.0);
        assert_eq!(round_bf16(-2.5), -2.5);
        let worst = (1..10_000)
            .map(|i| {
                let x = i as f32 * 0.0137 - 50.0;
                ((round_bf16(x) - x) / x).abs()
            })
            .fold(0.0f32, f32::max);
        assert!(worst <= 1.0 / 256.0, "relative rounding error {worst}");
    }

    /// Odd sizes in every direction (tails of rows, k and n), against the exact sums of the
    /// bf16-rounded operands in f64: the tiles' products are exact, only f32 summation differs.
    #[test]
    fn the_tile_product_is_the_product_of_the_rounded_operands() {
        let Some(_) = PackedB::of(1, 1, |_, _| 0.0) else {
            eprintln!("no AMX here: the gemm fallback is what runs (tested in frozen)");
            return;
        };
        for (m, k, n) in [(1, 1, 1), (37, 23, 18), (70, 200, 200), (33, 65, 47)] {
            let x: Vec<f32> =
                (0..m * k).map(|i| ((i * 7919) % 1000) as f32 / 400.0 - 1.2).collect();
            let w: Vec<f32> =
                (0..k * n).map(|i| ((i * 104_729) % 1000) as f32 / 3000.0 - 0.15).collect();
            let b = PackedB::of(k, n, |i, j| w[i * n + j]).expect("available");
            let mut a = PackedA::default();
            a.set(&x, m, k);
            let mut c = Vec::new();
            matmul(&a, &b, &mut c);
            let np = b.padded_n();
            assert!(c.len() >= m * np);
            for i in 0..m {
                for j in 0..n {
                    let (mut exact, mut scale) = (0.0f64, 0.0f64);
                    for t in 0..k {
                        let p = f64::from(round_bf16(x[i * k + t]))
                            * f64::from(round_bf16(w[t * n + j]));
                        exact += p;
                        scale += p.abs();
                    }
                    let err = (f64::from(c[i * np + j]) - exact).abs();
                    assert!(
                        err <= 1e-6 * scale.max(1e-30),
                        "{m}x{k}x{n} [{i},{j}]: {} vs {exact}",
                        c[i * np + j]
                    );
                }
                // The padding columns are zero.
                assert!(c[i * np + n..(i + 1) * np].iter().all(|v| *v == 0.0));
            }
        }
    }
}
