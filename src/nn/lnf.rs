//! ln x of 8 f32 lanes at once, bit for bit what `f32::ln` returns on x86-64 Linux: glibc's logf
//! (since 2.27; ARM's optimized-routines algorithm) as its FMA build computes it, four lanes per
//! AVX2 f64 vector. The companion of [`super::expf`], for the same reasons.
//!
//! Why: after the exponentials, the log-sum-exps' and the mixture's scalar libm `logf` calls were
//! the largest libm cost of a search-graph update (4.7 % of a linear-graph PPO run, perf). Why bit
//! for bit: every committed result is reproducible from its seed, and a different ln would change
//! them all.
//!
//! The algorithm: with tmp = bits(x) − bits(0.7) (about), k = tmp >> 23 (arithmetic) and
//! i = the next 4 bits, x = 2ᵏ·z with z in [0.7, 1.4); then ln x = ln(c) + k·ln 2 + log1p(r),
//! r = z/c − 1 = z·(1/c) − 1 from a 16-entry table of (1/c, ln c), and log1p(r) ≈ r + A₂r² +
//! A₁r³ + A₀r⁴, in f64. The constants are glibc's `__logf_data`, and the fused multiply-adds
//! are the ones its `__logf_fma` executes (read from its machine code in glibc 2.36). Where the
//! CPU lacks AVX2 and FMA (glibc then runs another build), or a lane is not a positive normal
//! finite number (glibc's special cases: 0, subnormals, negatives, ∞, NaN), all 8 go to
//! `f32::ln`. `tests/lnf_exhaustive.rs` compares every positive normal f32 with `f32::ln`.

/// (1/c, ln c) per table entry, as f64 bits.
#[rustfmt::skip]
const TABLE: [u64; 32] = [
    0x3ff661ec79f8f3be, 0xbfd57bf7808caade, 0x3ff571ed4aaf883d, 0xbfd2bef0a7c06ddb,
    0x3ff49539f0f010b0, 0xbfd01eae7f513a67, 0x3ff3c995b0b80385, 0xbfcb31d8a68224e9,
    0x3ff30d190c8864a5, 0xbfc6574f0ac07758, 0x3ff25e227b0b8ea0, 0xbfc1aa2bc79c8100,
    0x3ff1bb4a4a1a343f, 0xbfba4e76ce8c0e5e, 0x3ff12358f08ae5ba, 0xbfb1973c5a611ccc,
    0x3ff0953f419900a7, 0xbfa252f438e10c1e, 0x3ff0000000000000, 0x0000000000000000,
    0x3fee608cfd9a47ac, 0x3faaa5aa5df25984, 0x3feca4b31f026aa0, 0x3fbc5e53aa362eb4,
    0x3feb2036576afce6, 0x3fc526e57720db08, 0x3fe9c2d163a1aa2d, 0x3fcbc2860d224770,
    0x3fe886e6037841ed, 0x3fd1058bc8a07ee1, 0x3fe767dcf5534862, 0x3fd4043057b6ee09,
];
/// ln 2.
const LN2: u64 = 0x3fe62e42fefa39ef;
/// The polynomial's coefficients A₀, A₁, A₂ (of r⁴, r³, r²).
const A: [u64; 3] = [0xbfd00ea348b88334, 0x3fd5575b0be00b6a, 0xbfdffffef20a4123];
/// bits(x) − OFF puts z in [0.7, 1.4): the table's centre.
const OFF: u32 = 0x3f33_0000;

/// `x.map(f32::ln)`, vectorised where the CPU allows.
#[inline]
pub fn ln8(x: [f32; 8]) -> [f32; 8] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports AVX2 and FMA, checked just above.
        if let Some(y) = unsafe { avx2::ln8(x) } {
            return y;
        }
    }
    x.map(f32::ln)
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{A, LN2, OFF, TABLE};

    /// The 8 logarithms, or `None` if a lane needs glibc's special cases.
    #[target_feature(enable = "avx2,fma")]
    pub fn ln8(x: [f32; 8]) -> Option<[f32; 8]> {
        // SAFETY: `x` holds 8 f32.
        let ix = unsafe { _mm256_loadu_si256(x.as_ptr().cast()) };
        // glibc's test, ix − 2²³ ≥ 0x7f000000 unsigned (not a positive normal finite number),
        // as a signed comparison after flipping the sign bits.
        let flip = _mm256_set1_epi32(i32::MIN);
        let shifted = _mm256_xor_si256(_mm256_sub_epi32(ix, _mm256_set1_epi32(0x0080_0000)), flip);
        let limit = _mm256_set1_epi32((0x7eff_ffffu32 ^ 0x8000_0000) as i32);
        if _mm256_movemask_epi8(_mm256_cmpgt_epi32(shifted, limit)) != 0 {
            return None;
        }
        let tmp = _mm256_sub_epi32(ix, _mm256_set1_epi32(OFF as i32));
        // Twice the table index: (1/c, ln c) pairs.
        let i2 = _mm256_slli_epi32::<1>(_mm256_and_si256(_mm256_srli_epi32::<19>(tmp), _mm256_set1_epi32(15)));
        let k = _mm256_srai_epi32::<23>(tmp);
        let iz = _mm256_sub_epi32(ix, _mm256_and_si256(tmp, _mm256_set1_epi32(0xff80_0000u32 as i32)));
        let z = _mm256_castsi256_ps(iz);
        let lo = half(
            _mm256_castps256_ps128(z),
            _mm256_castsi256_si128(k),
            _mm256_castsi256_si128(i2),
        );
        let hi = half(
            _mm256_extractf128_ps::<1>(z),
            _mm256_extracti128_si256::<1>(k),
            _mm256_extracti128_si256::<1>(i2),
        );
        let mut y = [0.0f32; 8];
        // SAFETY: `y` holds 8 f32.
        unsafe {
            _mm_storeu_ps(y.as_mut_ptr(), lo);
            _mm_storeu_ps(y.as_mut_ptr().add(4), hi);
        }
        Some(y)
    }

    /// Four lanes in f64, the operations of glibc's `__logf_fma` in its order.
    #[target_feature(enable = "avx2,fma")]
    fn half(z: __m128, k: __m128i, i2: __m128i) -> __m128 {
        let set = |bits: u64| _mm256_castsi256_pd(_mm256_set1_epi64x(bits as i64));
        // SAFETY: every index is at most 30 (+1 below), within the table's 32 entries.
        let (invc, logc) = unsafe {
            let base = TABLE.as_ptr().cast::<f64>();
            (
                _mm256_i32gather_pd::<8>(base, i2),
                _mm256_i32gather_pd::<8>(base.add(1), i2),
            )
        };
        let z = _mm256_cvtps_pd(z);
        let k = _mm256_cvtepi32_pd(k);
        let y0 = _mm256_fmadd_pd(k, set(LN2), logc);
        let r = _mm256_fmadd_pd(z, invc, _mm256_set1_pd(-1.0));
        let y = _mm256_fmadd_pd(r, set(A[1]), set(A[2]));
        let r2 = _mm256_mul_pd(r, r);
        let t = _mm256_add_pd(r, y0);
        let y = _mm256_fmadd_pd(r2, set(A[0]), y);
        _mm256_cvtpd_ps(_mm256_fmadd_pd(r2, y, t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quick check on every 4093rd positive normal f32 and on the special cases mixed with
    /// ordinary lanes; `tests/lnf_exhaustive.rs` compares every positive normal f32.
    #[test]
    fn equals_libm_on_a_sample_and_the_special_cases() {
        let sample = (0x0080_0000u32..0x7f80_0000).step_by(4093);
        let specials = [
            0.0,
            -0.0,
            1.0,
            f32::MIN_POSITIVE,
            1e-40,
            -1.0,
            f32::MAX,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        let xs: Vec<f32> = sample
            .map(f32::from_bits)
            .chain(specials.iter().flat_map(|&s| [s, 1.0, 2.0, 0.5, s, 0.7, 3.0, s]))
            .collect();
        assert!(xs.len() > 500_000);
        for block in xs.chunks(8) {
            let mut x = [block[0]; 8];
            x[..block.len()].copy_from_slice(block);
            for (x, y) in x.iter().zip(ln8(x)) {
                assert_eq!(y.to_bits(), x.ln().to_bits(), "ln({x}): ours {y}, libm {}", x.ln());
            }
        }
    }
}
