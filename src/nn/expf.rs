//! e^x of 8 f32 lanes at once, bit for bit what `f32::exp` returns on x86-64 Linux: glibc's
//! expf (since 2.27; ARM's optimized-routines algorithm) as its FMA build computes it, four
//! lanes per AVX2 f64 vector.
//!
//! Why: after the chain was vectorised across rows, its log-softmaxes' 36 scalar libm calls a
//! row were the largest cost of a program update (12 % of a linear-graph PPO run, perf). Why
//! bit for bit: every committed result is reproducible from its seed, and a different exp
//! would change them all.
//!
//! The algorithm, in f64: k = round(x·32/ln 2) by adding 1.5·2⁵² (the low bits of the sum hold
//! k), r = x·32/ln 2 − k, 2^(k/32) from a 32-entry table with k div 32 added to the exponent, and
//! 2^(r/32) ≈ C₀r³ + C₁r² + C₂r + 1. The constants are glibc's `__exp2f_data`, and the fused
//! multiply-adds are the ones its `__expf_fma` executes (read from its machine code: the
//! rounding step and r are both fused with the multiplication by 32/ln 2). Where the CPU lacks
//! AVX2 and FMA (glibc then runs another build), or a lane has |x| ≥ 88 or is NaN (glibc's
//! special cases), all 8 go to `f32::exp`. `tests/expf_exhaustive.rs` compares every f32 input in
//! [−104, 89] with `f32::exp`.

/// 2^(i/32) as f64 bits, minus i·2⁴⁷ (so that adding k·2⁴⁷ puts k div 32 into the exponent).
#[rustfmt::skip]
const TABLE: [u64; 32] = [
    0x3ff0000000000000, 0x3fefd9b0d3158574, 0x3fefb5586cf9890f, 0x3fef9301d0125b51,
    0x3fef72b83c7d517b, 0x3fef54873168b9aa, 0x3fef387a6e756238, 0x3fef1e9df51fdee1,
    0x3fef06fe0a31b715, 0x3feef1a7373aa9cb, 0x3feedea64c123422, 0x3feece086061892d,
    0x3feebfdad5362a27, 0x3feeb42b569d4f82, 0x3feeab07dd485429, 0x3feea47eb03a5585,
    0x3feea09e667f3bcd, 0x3fee9f75e8ec5f74, 0x3feea11473eb0187, 0x3feea589994cce13,
    0x3feeace5422aa0db, 0x3feeb737b0cdc5e5, 0x3feec49182a3f090, 0x3feed503b23e255d,
    0x3feee89f995ad3ad, 0x3feeff76f2fb5e47, 0x3fef199bdd85529c, 0x3fef3720dcef9069,
    0x3fef5818dcfba487, 0x3fef7c97337b9b5f, 0x3fefa4afa2a490da, 0x3fefd0765b6e4540,
];
/// 32 / ln 2.
const INV_LN2_N: u64 = 0x40471547652b82fe;
/// 1.5·2⁵²: adding it rounds to an integer, kept in the low mantissa bits.
const SHIFT: u64 = 0x4338000000000000;
/// The cubic's coefficients for r scaled by 32 (ln 2³/6, ln 2²/2, ln 2, each over 32ⁿ).
const C: [u64; 3] = [0x3ebc6af84b912394, 0x3f2ebfce50fac4f3, 0x3f962e42ff0c52d6];

/// `x.map(f32::exp)`, vectorised where the CPU allows.
#[inline]
pub fn exp8(x: [f32; 8]) -> [f32; 8] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports AVX2 and FMA, checked just above.
        if let Some(y) = unsafe { avx2::exp8(x) } {
            return y;
        }
    }
    x.map(f32::exp)
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{C, INV_LN2_N, SHIFT, TABLE};

    /// The 8 exponentials, or `None` if a lane needs glibc's special cases.
    #[target_feature(enable = "avx2,fma")]
    pub fn exp8(x: [f32; 8]) -> Option<[f32; 8]> {
        // SAFETY: `x` holds 8 f32.
        let xv = unsafe { _mm256_loadu_ps(x.as_ptr()) };
        // glibc's test: the top 12 bits of |x| at least those of 88.0 (or NaN, ±∞).
        let abstop = _mm256_and_si256(
            _mm256_srli_epi32::<20>(_mm256_castps_si256(xv)),
            _mm256_set1_epi32(0x7ff),
        );
        if _mm256_movemask_epi8(_mm256_cmpgt_epi32(abstop, _mm256_set1_epi32(0x42a))) != 0 {
            return None;
        }
        let lo = half(_mm256_castps256_ps128(xv));
        let hi = half(_mm256_extractf128_ps::<1>(xv));
        let mut y = [0.0f32; 8];
        // SAFETY: `y` holds 8 f32.
        unsafe {
            _mm_storeu_ps(y.as_mut_ptr(), lo);
            _mm_storeu_ps(y.as_mut_ptr().add(4), hi);
        }
        Some(y)
    }

    /// Four lanes in f64, the operations of glibc's `__expf_fma` in its order.
    #[target_feature(enable = "avx2,fma")]
    fn half(x: __m128) -> __m128 {
        let set = |bits: u64| _mm256_castsi256_pd(_mm256_set1_epi64x(bits as i64));
        let (inv_ln2_n, shift) = (set(INV_LN2_N), set(SHIFT));
        let xd = _mm256_cvtps_pd(x);
        let kd = _mm256_fmadd_pd(inv_ln2_n, xd, shift);
        let ki = _mm256_castpd_si256(kd);
        let kd = _mm256_sub_pd(kd, shift);
        let r = _mm256_fmsub_pd(inv_ln2_n, xd, kd);
        let index = _mm256_and_si256(ki, _mm256_set1_epi64x(31));
        // SAFETY: every index is below 32, the table's length.
        let t = unsafe { _mm256_i64gather_epi64::<8>(TABLE.as_ptr().cast(), index) };
        let s = _mm256_castsi256_pd(_mm256_add_epi64(t, _mm256_slli_epi64::<47>(ki)));
        let z = _mm256_fmadd_pd(set(C[0]), r, set(C[1]));
        let r2 = _mm256_mul_pd(r, r);
        let y = _mm256_fmadd_pd(r, set(C[2]), _mm256_set1_pd(1.0));
        let y = _mm256_fmadd_pd(z, r2, y);
        _mm256_cvtpd_ps(_mm256_mul_pd(y, s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quick check on every 4093rd f32 of [−104, 89] and on the special cases mixed with
    /// ordinary lanes; `tests/expf_exhaustive.rs` compares every input of the range (a wrong
    /// fusing moves about one rounding in 10⁸, which a sample misses).
    #[test]
    fn equals_libm_on_a_sample_and_the_special_cases() {
        let (lo, hi) = ((-104.0f32).to_bits(), 89.0f32.to_bits());
        let sample = (0x8000_0000..=lo).step_by(4093).chain((0..=hi).step_by(4093));
        let specials = [
            0.0,
            -0.0,
            88.0,
            88.8,
            -88.0,
            -103.5,
            -150.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        let xs: Vec<f32> = sample
            .map(f32::from_bits)
            .chain(specials.iter().flat_map(|&s| [s, 1.0, -1.0, 0.5, s, -2.0, 3.0, s]))
            .collect();
        assert!(xs.len() > 500_000);
        for block in xs.chunks(8) {
            let mut x = [block[0]; 8];
            x[..block.len()].copy_from_slice(block);
            for (x, y) in x.iter().zip(exp8(x)) {
                assert_eq!(y.to_bits(), x.exp().to_bits(), "exp({x}): ours {y}, libm {}", x.exp());
            }
        }
    }
}
