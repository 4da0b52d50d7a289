//! tanh as a rational function: libm's tanh is scalar and dominated a batch-64 PPO update
//! (measured 636 µs → 373 µs per update with a rational tanh, in the earlier candle graph);
//! this one vectorises. The rollout and the training passes use the same function in f32, so
//! rollout and update agree to rounding.

/// tanh(x) to about 1e-6 absolute: the odd/even polynomial ratio of Eigen's fast tanh (a
/// minimax fit on [−9, 9], outside of which tanh is ±1 in f32).
#[inline]
pub fn fast_tanh(x: f32) -> f32 {
    let x = x.clamp(-9.0, 9.0);
    let x2 = x * x;
    let mut p = -2.760_768_5e-16f32;
    p = p * x2 + 2.000_188e-13;
    p = p * x2 + -8.604_672e-11;
    p = p * x2 + 5.122_297e-8;
    p = p * x2 + 1.485_722_4e-5;
    p = p * x2 + 6.372_619_3e-4;
    p = p * x2 + 4.893_524_6e-3;
    p *= x;
    let mut q = 1.198_258_4e-6f32;
    q = q * x2 + 1.185_347_1e-4;
    q = q * x2 + 2.268_434_6e-3;
    q = q * x2 + 4.893_525e-3;
    // The ratio overshoots ±1 by an ulp near saturation.
    (p / q).clamp(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_tanh_is_accurate_everywhere() {
        let mut worst = 0.0f32;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            worst = worst.max((fast_tanh(x) - x.tanh()).abs());
        }
        assert!(worst < 2e-6, "max error {worst}");
        assert_eq!(fast_tanh(50.0), 1.0);
        assert_eq!(fast_tanh(-50.0), -1.0);
        assert_eq!(fast_tanh(0.0), 0.0);
    }
}
