//! The hot loops compiled three times, for the baseline x86-64 (SSE2), AVX2 and AVX-512, the
//! copy chosen at run time: the crate is built without `target-cpu`, so the compiler may only
//! use SSE2's 4 lanes; the tanh, the rollout passes and Adam made whole PPO runs 11–22 % faster
//! with AVX2 (measured side by side with `metaprl bench ppo`). Every copy does the same IEEE
//! operations in the same order (no fused multiply-add, which Rust never introduces on its
//! own), so they give bit-identical results: the choice cannot change a run.

/// Define `fn $name` whose body runs compiled for AVX-512 or AVX2 when the CPU has them.
macro_rules! with_avx2 {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn portable($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn avx512($($arg: $ty),*) $(-> $ret)? {
                    portable($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    portable($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports AVX-512F, checked just above.
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2, checked just above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            portable($($arg),*)
        }
    };
}

pub(crate) use with_avx2;

with_avx2! {
    /// `x ← fast_tanh(x)` elementwise.
    pub fn tanh_in_place(x: &mut [f32]) {
        x.iter_mut().for_each(|v| *v = super::fast_tanh(*v));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dispatched_tanh_equals_scalar_bit_for_bit() {
        let mut x: Vec<f32> = (0..1000).map(|i| (i as f32 - 500.0) * 0.023).collect();
        let want: Vec<u32> = x.iter().map(|&v| super::super::fast_tanh(v).to_bits()).collect();
        tanh_in_place(&mut x);
        assert_eq!(x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), want);
    }
}
