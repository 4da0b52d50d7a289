//! tanh as a rational function: candle's CPU tanh is scalar libm and dominated a batch-64 PPO
//! update (measured 636 µs → 373 µs per update with a rational tanh); this one vectorises.
//! The rollout forward pass uses the same function, so rollout and update agree to rounding.

use candle_core::{CpuStorage, CustomOp1, DType, Layout, Result, Shape, Tensor};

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

struct FastTanh;

impl CustomOp1 for FastTanh {
    fn name(&self) -> &'static str {
        "fast-tanh"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let CpuStorage::F32(data) = storage else {
            candle_core::bail!("fast-tanh is for f32 tensors");
        };
        let out: Vec<f32> = match layout.contiguous_offsets() {
            Some((a, b)) => data[a..b].iter().map(|&x| fast_tanh(x)).collect(),
            None => candle_core::bail!("fast-tanh needs a contiguous tensor"),
        };
        Ok((CpuStorage::F32(out), layout.shape().clone()))
    }

    /// d tanh(x)/dx = 1 − tanh(x)².
    fn bwd(&self, _arg: &Tensor, res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some((grad_res * res.sqr()?.affine(-1.0, 1.0)?)?))
    }
}

/// tanh for the training graph: the fast op for f32, candle's exact one otherwise (the f64
/// gradient checks use the exact function, whose derivative is exactly 1 − tanh²).
pub fn tanh(x: &Tensor) -> Result<Tensor> {
    if x.dtype() == DType::F32 {
        x.contiguous()?.apply_op1(FastTanh)
    } else {
        x.tanh()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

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

    #[test]
    fn op_forward_and_gradient() {
        let xs = [-3.0f32, -0.5, 0.0, 0.7, 2.5];
        let v = Var::from_slice(&xs, 5, &Device::Cpu).unwrap();
        let y = tanh(v.as_tensor()).unwrap();
        let grads = y.sum_all().unwrap().backward().unwrap();
        let g = grads.get(v.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        for (i, &x) in xs.iter().enumerate() {
            let t = x.tanh();
            assert!(
                (g[i] - (1.0 - t * t)).abs() < 1e-5,
                "x={x}: {} vs {}",
                g[i],
                1.0 - t * t
            );
        }
        assert!((y.to_vec1::<f32>().unwrap()[3] - 0.7f32.tanh()).abs() < 1e-6);
    }
}
