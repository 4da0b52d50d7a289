//! Small neural-network pieces: the scalar type of the training passes, matrix products and
//! affine layers with their backward passes, a vectorisable tanh, orthogonal initialisation,
//! flat parameter sets, and a flat Adam with global-norm clipping.

mod adam;
mod expf;
mod float;
mod init;
mod linalg;
mod params;
mod sgemm;
mod simd;
mod softmax;
mod tanh;

pub use adam::{Adam, AdamConfig, clip_grad_norm};
pub use expf::exp8;
pub use float::Float;
pub use init::{orthogonal, uniform_like};
pub use linalg::{Mat, affine, affine_backward, gemm};
pub use params::{ParamSet, ParamView};
pub use sgemm::sgemm;
pub use simd::tanh_in_place;
pub(crate) use simd::with_avx2;
pub use softmax::{
    SoftmaxTape, log_softmax, log_softmax_backward, log_softmax_backward_lanes, log_softmax_backward_rows,
    log_softmax_lanes, log_softmax_rows,
};
pub use tanh::fast_tanh;

/// Pin rayon to one thread unless the user chose otherwise: runs get their parallelism from
/// independent processes or threads, and the training passes are single-threaded by design
/// (their matrices are far too small to share out).
pub fn pin_one_thread() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // SAFETY: called at the start of `main`, before any other thread exists.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    }
}

/// `out = W x + b` for one input `x`, `W` row-major `[out, in]`: the rollout's affine layer.
/// Always inlined, so that it is compiled for AVX2 inside the dispatched rollout passes.
#[inline(always)]
pub fn affine_one(w: &[f32], b: &[f32], x: &[f32], out: &mut [f32]) {
    for ((o, row), &b) in out.iter_mut().zip(w.chunks_exact(x.len())).zip(b) {
        *o = b + dot(row, x);
    }
}

/// Dot product in 8 independent lanes, which the compiler turns into SIMD.
#[inline(always)]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}
