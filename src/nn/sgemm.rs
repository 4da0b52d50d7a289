//! The f32 matrix product of the training passes, `C ← A·B + β·C`, bit for bit matrixmultiply's
//! (so no committed result moves), without its per-call costs.
//!
//! Why by hand: the products here are at most 64 × 64 × 64, where matrixmultiply spends as long
//! allocating and packing both operands into register panels as multiplying (perf, linear search
//! graph on Hanoi-4: packing 16 % of a PPO run, its kernel 14 %). This kernel packs only B, and
//! only when it is not already row-major with a whole number of column blocks, into a
//! thread-local buffer, and streams A's entries as broadcasts.
//!
//! Same arithmetic: matrixmultiply's AVX2/FMA and AVX-512 kernels sum each element of A·B as a
//! chain of fused multiply-adds over k, from zero, restarting every [`KC`] steps of k, and fold
//! each partial sum into C as `fma(1, ab, β·C)` (β = 1 after the first block); with β = 0 the
//! AVX-512 kernel stores `ab` and the AVX2 one `ab + 0` (which differ only in the sign of an
//! exact zero). This kernel does the same per element, in the same order; the test below checks
//! every bit against matrixmultiply on the shapes the policies use and on ragged ones. Without
//! FMA, or for α ≠ 1, the call goes to matrixmultiply itself.

use std::cell::RefCell;

/// matrixmultiply's `S_KC`: the k-block after which each element's sum is folded into C.
const KC: usize = 256;

thread_local! {
    /// B repacked row-major with its columns padded to a whole number of blocks.
    static PACKED: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// `C ← α·A·B + β·C` with matrixmultiply's `sgemm` signature and result.
///
/// # Safety
/// As `matrixmultiply::sgemm`: the strides must keep every index inside the given pointers'
/// allocations, and C's elements must not alias each other or A and B.
#[allow(clippy::too_many_arguments)]
pub unsafe fn sgemm(
    m: usize,
    k: usize,
    n: usize,
    alpha: f32,
    a: *const f32,
    rsa: isize,
    csa: isize,
    b: *const f32,
    rsb: isize,
    csb: isize,
    beta: f32,
    c: *mut f32,
    rsc: isize,
    csc: isize,
) {
    #[cfg(target_arch = "x86_64")]
    if alpha == 1.0 && m > 0 && n > 0 && k > 0 {
        let v = Operands {
            m,
            k,
            n,
            a,
            rsa,
            csa,
            b,
            rsb,
            csb,
            beta,
            c,
            rsc,
            csc,
        }
        .oriented();
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: AVX-512F (with FMA) is present; the pointers are the caller's promise.
            return unsafe { with_packed_b(&v, |v, bp, rsbp, nb| fma_avx512(v, bp, rsbp, nb)) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: AVX2 and FMA are present; the pointers are the caller's promise.
            return unsafe { with_packed_b(&v, |v, bp, rsbp, nb| fma_avx2(v, bp, rsbp, nb)) };
        }
    }
    // SAFETY: forwarded under the caller's guarantee.
    unsafe { matrixmultiply::sgemm(m, k, n, alpha, a, rsa, csa, b, rsb, csb, beta, c, rsc, csc) }
}

/// The arguments of one product (α = 1).
struct Operands {
    m: usize,
    k: usize,
    n: usize,
    a: *const f32,
    rsa: isize,
    csa: isize,
    b: *const f32,
    rsb: isize,
    csb: isize,
    beta: f32,
    c: *mut f32,
    rsc: isize,
    csc: isize,
}

impl Operands {
    /// Whether B must be copied before the kernel can stream its rows.
    fn needs_packing(&self) -> bool {
        !(self.csb == 1 && self.rsb >= 0 && self.n.is_multiple_of(block_width(self.n)))
    }

    /// Vector multiply-adds plus copied floats: what the kernel costs in this orientation.
    fn cost(&self) -> usize {
        let np = self.n.div_ceil(block_width(self.n)) * block_width(self.n);
        self.m * self.k * np / 16 + if self.needs_packing() { self.k * np } else { 0 }
    }

    /// The cheaper of C = A·B and Cᵀ = Bᵀ·Aᵀ. The same sums either way (each element's chain
    /// of multiply-adds runs over k in the same order, and a·b = b·a exactly): the backward
    /// dW += dYᵀ·X becomes dWᵀ += Xᵀ·dY, whose B (dY) is already row-major and 64 wide.
    fn oriented(self) -> Self {
        let t = Self {
            m: self.n,
            n: self.m,
            a: self.b,
            rsa: self.csb,
            csa: self.rsb,
            b: self.a,
            rsb: self.csa,
            csb: self.rsa,
            rsc: self.csc,
            csc: self.rsc,
            ..self
        };
        if t.cost() < self.cost() { t } else { self }
    }
}

/// The column-block width for `n` columns: 16, 32 or 64 (one, two or four AVX-512 registers).
fn block_width(n: usize) -> usize {
    match n {
        0..=16 => 16,
        17..=32 => 32,
        _ => 64,
    }
}

/// Call `kernel` with B as row-major rows of a whole number of `nb`-column blocks: B itself when
/// it already is, else a zero-padded copy (the padding's sums are never stored).
///
/// # Safety
/// As [`sgemm`].
unsafe fn with_packed_b(v: &Operands, kernel: impl Fn(&Operands, *const f32, usize, usize)) {
    let nb = block_width(v.n);
    if !v.needs_packing() {
        return kernel(v, v.b, v.rsb as usize, nb);
    }
    let np = v.n.div_ceil(nb) * nb;
    PACKED.with_borrow_mut(|packed| {
        packed.clear();
        packed.resize(v.k * np, 0.0);
        #[cfg(target_arch = "x86_64")]
        if v.rsb == 1 && v.csb > 0 && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present; B's view is the caller's promise, `packed` holds k·np.
            unsafe { pack_columns(v, packed, np) };
            return kernel(v, packed.as_ptr(), np, nb);
        }
        for (kk, row) in packed.chunks_exact_mut(np).enumerate() {
            for (j, x) in row[..v.n].iter_mut().enumerate() {
                // SAFETY: (kk, j) is inside B's k × n view.
                *x = unsafe { *v.b.offset(kk as isize * v.rsb + j as isize * v.csb) };
            }
        }
        kernel(v, packed.as_ptr(), np, nb);
    })
}

/// Pack a B whose columns are contiguous (`rsb` = 1: the forward's Wᵀ) into `packed` (row
/// stride `np`) in 8 × 8 blocks transposed in registers, the edges one element at a time: the
/// element-wise copy reads B across its columns and was 8 % of a program PPO run (perf).
///
/// # Safety
/// As [`sgemm`], with `packed` holding `k·np` floats.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn pack_columns(v: &Operands, packed: &mut [f32], np: usize) {
    use std::arch::x86_64::*;
    let (k8, n8) = (v.k / 8 * 8, v.n / 8 * 8);
    // SAFETY (all blocks below): (kk, j) stays inside B's k × n view and packed's k × np.
    let at = |kk: usize, j: usize| unsafe { v.b.add(j * v.csb as usize + kk) };
    for j0 in (0..n8).step_by(8) {
        for kk0 in (0..k8).step_by(8) {
            let r: [__m256; 8] = std::array::from_fn(|c| unsafe { _mm256_loadu_ps(at(kk0, j0 + c)) });
            let lo = |a, b| _mm256_unpacklo_ps(a, b);
            let hi = |a, b| _mm256_unpackhi_ps(a, b);
            let t = [lo(r[0], r[1]), hi(r[0], r[1]), lo(r[2], r[3]), hi(r[2], r[3])];
            let u = [lo(r[4], r[5]), hi(r[4], r[5]), lo(r[6], r[7]), hi(r[6], r[7])];
            let s = [
                _mm256_shuffle_ps::<0x44>(t[0], t[2]),
                _mm256_shuffle_ps::<0xEE>(t[0], t[2]),
                _mm256_shuffle_ps::<0x44>(t[1], t[3]),
                _mm256_shuffle_ps::<0xEE>(t[1], t[3]),
            ];
            let w = [
                _mm256_shuffle_ps::<0x44>(u[0], u[2]),
                _mm256_shuffle_ps::<0xEE>(u[0], u[2]),
                _mm256_shuffle_ps::<0x44>(u[1], u[3]),
                _mm256_shuffle_ps::<0xEE>(u[1], u[3]),
            ];
            let base = packed.as_mut_ptr();
            let dst = |kk: usize| unsafe { base.add(kk * np + j0) };
            for i in 0..4 {
                unsafe {
                    _mm256_storeu_ps(dst(kk0 + i), _mm256_permute2f128_ps::<0x20>(s[i], w[i]));
                    _mm256_storeu_ps(dst(kk0 + 4 + i), _mm256_permute2f128_ps::<0x31>(s[i], w[i]));
                }
            }
        }
    }
    for j in 0..v.n {
        let from = if j < n8 { k8 } else { 0 };
        for kk in from..v.k {
            packed[kk * np + j] = unsafe { *at(kk, j) };
        }
    }
}

/// The vector operations a kernel needs, for one instruction set. (Written with intrinsics
/// because, as plain arrays, the compiler stored every accumulator back to the stack after
/// each multiply-add: measured 0.65× matrixmultiply.)
trait Lanes {
    type V: Copy;
    /// Floats per vector.
    const L: usize;
    /// Whether matrixmultiply's kernel for this instruction set stores `ab + 0` for β = 0
    /// (AVX2: its fold is `fma(1, ab, 0)`) rather than `ab` (AVX-512).
    const ZERO_BETA_ADDS_ZERO: bool;
    unsafe fn zero() -> Self::V;
    unsafe fn splat(x: f32) -> Self::V;
    unsafe fn load(p: *const f32) -> Self::V;
    /// `a·b + c`, one rounding.
    unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    unsafe fn store(p: *mut f32, v: Self::V);
    unsafe fn mul(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;

    /// What matrixmultiply stores for β = 0, one element.
    #[inline(always)]
    fn zero_beta(ab: f32) -> f32 {
        if Self::ZERO_BETA_ADDS_ZERO { ab + 0.0 } else { ab }
    }
    /// [`zero_beta`](Lanes::zero_beta) of every lane.
    #[inline(always)]
    unsafe fn zero_beta_v(ab: Self::V) -> Self::V {
        // SAFETY: the caller runs with this instruction set.
        if Self::ZERO_BETA_ADDS_ZERO {
            unsafe { Self::add(ab, Self::zero()) }
        } else {
            ab
        }
    }
}

/// Implement [`Lanes`] for `$name` from its instruction set's intrinsics.
#[cfg(target_arch = "x86_64")]
macro_rules! lanes {
    ($name:ident, $v:ty, $l:literal, $adds_zero:literal,
     $setzero:ident, $set1:ident, $loadu:ident, $fmadd:ident, $storeu:ident, $mul:ident, $add:ident) => {
        pub struct $name;

        impl super::Lanes for $name {
            type V = $v;
            const L: usize = $l;
            const ZERO_BETA_ADDS_ZERO: bool = $adds_zero;
            #[inline(always)]
            unsafe fn zero() -> $v {
                unsafe { $setzero() }
            }
            #[inline(always)]
            unsafe fn splat(x: f32) -> $v {
                unsafe { $set1(x) }
            }
            #[inline(always)]
            unsafe fn load(p: *const f32) -> $v {
                unsafe { $loadu(p) }
            }
            #[inline(always)]
            unsafe fn fma(a: $v, b: $v, c: $v) -> $v {
                unsafe { $fmadd(a, b, c) }
            }
            #[inline(always)]
            unsafe fn store(p: *mut f32, v: $v) {
                unsafe { $storeu(p, v) }
            }
            #[inline(always)]
            unsafe fn mul(a: $v, b: $v) -> $v {
                unsafe { $mul(a, b) }
            }
            #[inline(always)]
            unsafe fn add(a: $v, b: $v) -> $v {
                unsafe { $add(a, b) }
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
mod lanes {
    use std::arch::x86_64::*;

    lanes!(
        Avx512,
        __m512,
        16,
        false,
        _mm512_setzero_ps,
        _mm512_set1_ps,
        _mm512_loadu_ps,
        _mm512_fmadd_ps,
        _mm512_storeu_ps,
        _mm512_mul_ps,
        _mm512_add_ps
    );
    lanes!(
        Avx2,
        __m256,
        8,
        true,
        _mm256_setzero_ps,
        _mm256_set1_ps,
        _mm256_loadu_ps,
        _mm256_fmadd_ps,
        _mm256_storeu_ps,
        _mm256_mul_ps,
        _mm256_add_ps
    );
}

/// Generate a kernel compiled for `$features`; its register tile is `MB` rows × `NV` vectors:
/// at least 8 independent chains to hide the multiply-add's latency, and for 64-wide blocks
/// 4 × 4 (16 accumulators, 4 B vectors: 20 of AVX-512's 32 registers), which loads B once per 4
/// rows instead of 2. Measured with `metaprl bench gemm` against the 2 × 4 tile, interleaved:
/// the 64 × 64 × 64 products 1.35–1.5× faster, the whole critic pass 1.1×; 6 × 4 was slower.
macro_rules! fma_kernel {
    ($name:ident, $features:literal, $lanes:ty) => {
        /// The product with B as `bp` (row stride `rsbp`, columns padded to blocks of `nb`).
        #[target_feature(enable = $features)]
        fn $name(v: &Operands, bp: *const f32, rsbp: usize, nb: usize) {
            // SAFETY: the instruction set is this function's; bounds as the caller's.
            unsafe {
                match nb / <$lanes as Lanes>::L {
                    1 => rows::<$lanes, 1, 8>(v, bp, rsbp),
                    2 => rows::<$lanes, 2, 4>(v, bp, rsbp),
                    4 => rows::<$lanes, 4, 4>(v, bp, rsbp),
                    _ => rows::<$lanes, 8, 1>(v, bp, rsbp),
                }
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
fma_kernel!(fma_avx512, "avx512f,avx2,fma", lanes::Avx512);
#[cfg(target_arch = "x86_64")]
fma_kernel!(fma_avx2, "avx2,fma", lanes::Avx2);

/// All rows of C, `MB` at a time, then the remainder in halving tiles; every block `NV`
/// vectors wide. Always inlined (as are the tiles), so it is compiled for the caller's features.
///
/// # Safety
/// The CPU has `S`'s instructions; B's rows hold whole blocks (see [`with_packed_b`]).
#[inline(always)]
unsafe fn rows<S: Lanes, const NV: usize, const MB: usize>(v: &Operands, bp: *const f32, rsbp: usize) {
    let mut i = 0;
    // SAFETY: forwarded.
    unsafe {
        while i + MB <= v.m {
            tile::<S, NV, MB>(v, i, bp, rsbp);
            i += MB;
        }
        if MB > 4 && i + 4 <= v.m {
            tile::<S, NV, 4>(v, i, bp, rsbp);
            i += 4;
        }
        if MB > 2 && i + 2 <= v.m {
            tile::<S, NV, 2>(v, i, bp, rsbp);
            i += 2;
        }
        if MB > 1 && i < v.m {
            tile::<S, NV, 1>(v, i, bp, rsbp);
        }
    }
}

/// Rows `i0 .. i0 + MB` of C, one block of `NV` vectors at a time, each element a chain of
/// fused multiply-adds over k held in registers, folded into C as matrixmultiply does.
///
/// # Safety
/// As [`rows`].
#[inline(always)]
unsafe fn tile<S: Lanes, const NV: usize, const MB: usize>(v: &Operands, i0: usize, bp: *const f32, rsbp: usize) {
    let nb = NV * S::L;
    let mut sums = [[0.0f32; 64]; MB];
    for j0 in (0..v.n).step_by(nb) {
        let width = nb.min(v.n - j0);
        let mut k0 = 0;
        while k0 < v.k {
            let k1 = (k0 + KC).min(v.k);
            // SAFETY: A's (i0 + r, kk), the padded B's row kk from j0 and C's rows i0.. from j0
            // are inside their views; the instructions are the CPU's.
            unsafe {
                let mut acc = [[S::zero(); NV]; MB];
                for kk in k0..k1 {
                    let row = bp.add(kk * rsbp + j0);
                    let mut b = [S::zero(); NV];
                    for (q, b) in b.iter_mut().enumerate() {
                        *b = S::load(row.add(q * S::L));
                    }
                    for (r, acc) in acc.iter_mut().enumerate() {
                        let x = S::splat(*v.a.offset((i0 + r) as isize * v.rsa + kk as isize * v.csa));
                        for (s, &b) in acc.iter_mut().zip(&b) {
                            *s = S::fma(x, b, *s);
                        }
                    }
                }
                // The fold into C, as matrixmultiply's kernel does it: whole vectors of a
                // row-major C, else element by element through `sums`.
                let beta = if k0 == 0 { v.beta } else { 1.0 };
                if width == nb && v.csc == 1 {
                    let (one, bv) = (S::splat(1.0), S::splat(beta));
                    for (r, acc) in acc.iter().enumerate() {
                        let row = v.c.offset((i0 + r) as isize * v.rsc + j0 as isize);
                        for (q, &ab) in acc.iter().enumerate() {
                            let cp = row.add(q * S::L);
                            let folded = if beta == 0.0 {
                                S::zero_beta_v(ab)
                            } else {
                                S::fma(one, ab, S::mul(S::load(cp), bv))
                            };
                            S::store(cp, folded);
                        }
                    }
                } else {
                    for (out, acc) in sums.iter_mut().zip(&acc) {
                        for (q, &s) in acc.iter().enumerate() {
                            S::store(out.as_mut_ptr().add(q * S::L), s);
                        }
                    }
                    for (r, out) in sums.iter().enumerate() {
                        for (t, &ab) in out[..width].iter().enumerate() {
                            // (i0 + r, j0 + t) is inside C's m × n view, not aliased by A or B.
                            let cp = v.c.offset((i0 + r) as isize * v.rsc + (j0 + t) as isize * v.csc);
                            *cp = if beta == 0.0 {
                                S::zero_beta(ab)
                            } else {
                                1.0f32.mul_add(ab, *cp * beta)
                            };
                        }
                    }
                }
            }
            k0 = k1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    /// Every bit equal to matrixmultiply's, over the policies' shapes (batch 64 or 62, widths 1,
    /// 6, 9, 35, 64, 100), ragged ones, k beyond one block, every transposition and β ∈ {0, 1, ½}.
    #[test]
    fn equals_matrixmultiply_bit_for_bit() {
        let mut rng = StdRng::seed_from_u64(7);
        let shapes = [
            (64, 9, 64),
            (64, 64, 64),
            (64, 64, 1),
            (64, 64, 9),
            (64, 62, 100),
            (62, 100, 6),
            (1, 35, 64),
            (7, 300, 13),
            (33, 513, 70),
            (5, 3, 129),
        ];
        for (m, k, n) in shapes {
            for (ta, tb) in [(false, false), (false, true), (true, false), (true, true)] {
                for beta in [0.0f32, 1.0, 0.5] {
                    let a: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let b: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let c0: Vec<f32> = (0..m * n).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let (rsa, csa) = if ta { (1, m as isize) } else { (k as isize, 1) };
                    let (rsb, csb) = if tb { (1, k as isize) } else { (n as isize, 1) };
                    let mut want = c0.clone();
                    // SAFETY: every view lies inside its vector.
                    unsafe {
                        matrixmultiply::sgemm(
                            m,
                            k,
                            n,
                            1.0,
                            a.as_ptr(),
                            rsa,
                            csa,
                            b.as_ptr(),
                            rsb,
                            csb,
                            beta,
                            want.as_mut_ptr(),
                            n as isize,
                            1,
                        );
                    }
                    let mut results = vec![("dispatched", c0.clone())];
                    // SAFETY: as above.
                    unsafe {
                        sgemm(
                            m,
                            k,
                            n,
                            1.0,
                            a.as_ptr(),
                            rsa,
                            csa,
                            b.as_ptr(),
                            rsb,
                            csb,
                            beta,
                            results[0].1.as_mut_ptr(),
                            n as isize,
                            1,
                        );
                    }
                    // Each kernel the CPU can run, whichever the dispatch picks.
                    #[cfg(target_arch = "x86_64")]
                    for name in ["avx512", "avx2"] {
                        let has = match name {
                            "avx512" => std::arch::is_x86_feature_detected!("avx512f"),
                            _ => {
                                std::arch::is_x86_feature_detected!("avx2")
                                    && std::arch::is_x86_feature_detected!("fma")
                            }
                        };
                        if !has {
                            continue;
                        }
                        let mut c = c0.clone();
                        let v = Operands {
                            m,
                            k,
                            n,
                            a: a.as_ptr(),
                            rsa,
                            csa,
                            b: b.as_ptr(),
                            rsb,
                            csb,
                            beta,
                            c: c.as_mut_ptr(),
                            rsc: n as isize,
                            csc: 1,
                        }
                        .oriented();
                        // SAFETY: the CPU has the kernel's features (checked); views as above.
                        unsafe {
                            with_packed_b(&v, |v, bp, rs, nb| match name {
                                "avx512" => fma_avx512(v, bp, rs, nb),
                                _ => fma_avx2(v, bp, rs, nb),
                            });
                        }
                        results.push((name, c));
                    }
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    for (name, got) in &results {
                        assert_eq!(bits(got), bits(&want), "{name}: {m}×{k}×{n} ta {ta} tb {tb} β {beta}");
                    }
                }
            }
        }
    }
}
