//! The scalar type of the hand-written training passes: f32 for training, f64 for the gradient
//! checks. One generic implementation serves both, so the code the finite-difference tests
//! verify in f64 is the code that trains in f32 (a separate f64 reference could drift).

use std::fmt::Debug;
use std::iter::Sum;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

use super::fast_tanh;

pub trait Float:
    Copy
    + Default
    + PartialOrd
    + Debug
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Sum
{
    const ZERO: Self;
    const ONE: Self;
    const NEG_INFINITY: Self;
    fn from_f64(x: f64) -> Self;
    fn from_f32(x: f32) -> Self;
    fn to_f64(self) -> f64;
    fn exp(self) -> Self;
    /// [`exp`](Float::exp) of each lane, the same values (vectorised for 8 f32 lanes).
    #[inline]
    fn exp_lanes<const L: usize>(x: [Self; L]) -> [Self; L] {
        x.map(Self::exp)
    }
    fn ln(self) -> Self;
    fn max(self, other: Self) -> Self;
    /// tanh as training computes it: the rational [`fast_tanh`] in f32 (what the rollout uses),
    /// the exact function in f64 (whose derivative is exactly 1 − tanh², as the backward passes
    /// assume).
    fn tanh(self) -> Self;
    /// [`tanh`](Float::tanh) of every entry (vectorised for f32).
    fn tanh_in_place(x: &mut [Self]) {
        x.iter_mut().for_each(|v| *v = v.tanh());
    }
    /// The logistic function 1 / (1 + e^(−x)).
    #[inline]
    fn sigmoid(self) -> Self {
        Self::ONE / (Self::ONE + (-self).exp())
    }
    /// `C ← α·A·B + β·C` for an (m × k) A and a (k × n) B given by row and column strides
    /// (matrixmultiply's convention; see [`gemm`](super::gemm)).
    ///
    /// # Safety
    /// The strides must keep every index inside the given pointers' allocations.
    #[allow(clippy::too_many_arguments)]
    unsafe fn gemm_raw(
        m: usize,
        k: usize,
        n: usize,
        alpha: Self,
        a: *const Self,
        rsa: isize,
        csa: isize,
        b: *const Self,
        rsb: isize,
        csb: isize,
        beta: Self,
        c: *mut Self,
        rsc: isize,
        csc: isize,
    );
}

macro_rules! float_impl {
    ($t:ty, $gemm:path, $tanh:expr $(, $tanh_slice:path, $exp8:path)?) => {
        impl Float for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const NEG_INFINITY: Self = <$t>::NEG_INFINITY;
            #[inline]
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            #[inline]
            fn from_f32(x: f32) -> Self {
                x as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline]
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            #[inline]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            #[inline]
            fn tanh(self) -> Self {
                $tanh(self)
            }
            $(
                fn tanh_in_place(x: &mut [Self]) {
                    $tanh_slice(x)
                }
                #[inline]
                fn exp_lanes<const L: usize>(x: [Self; L]) -> [Self; L] {
                    if L != 8 {
                        return x.map(Self::exp);
                    }
                    let y = $exp8(std::array::from_fn(|l| x[l]));
                    std::array::from_fn(|l| y[l])
                }
            )?
            unsafe fn gemm_raw(
                m: usize,
                k: usize,
                n: usize,
                alpha: Self,
                a: *const Self,
                rsa: isize,
                csa: isize,
                b: *const Self,
                rsb: isize,
                csb: isize,
                beta: Self,
                c: *mut Self,
                rsc: isize,
                csc: isize,
            ) {
                // SAFETY: forwarded under the caller's guarantee.
                unsafe { $gemm(m, k, n, alpha, a, rsa, csa, b, rsb, csb, beta, c, rsc, csc) }
            }
        }
    };
}

float_impl!(
    f32,
    super::sgemm::sgemm,
    fast_tanh,
    super::tanh_in_place,
    super::expf::exp8
);
float_impl!(f64, matrixmultiply::dgemm, f64::tanh);
