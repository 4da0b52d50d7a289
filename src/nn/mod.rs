//! Small neural-network pieces around candle: a vectorisable tanh, dense layers for the
//! allocation-free rollout forward pass, orthogonal initialisation, flat parameter sets, and
//! a flat Adam with global-norm clipping.

mod adam;
mod init;
mod params;
mod tanh;

pub use adam::{Adam, AdamConfig, clip_grad_norm};
pub use init::{orthogonal, uniform_like};
pub use params::ParamSet;
pub use tanh::{fast_tanh, tanh};

/// Pin candle (and rayon) to one thread unless the user chose otherwise: candle otherwise
/// spreads tiny products over every core and is much slower (see DEVELOPERS notes); runs get
/// their parallelism from independent processes or threads instead.
pub fn pin_one_thread() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // SAFETY: called at the start of `main`, before any other thread exists.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    }
}

/// A dense layer `y = W x + b` with `W` row-major (out × in), for the plain-Rust forward pass.
#[derive(Clone, Debug, Default)]
pub struct Dense {
    pub w: Vec<f32>,
    pub b: Vec<f32>,
    pub inputs: usize,
}

impl Dense {
    pub fn outputs(&self) -> usize {
        self.b.len()
    }

    /// `out = W x + b`.
    #[inline]
    pub fn forward(&self, x: &[f32], out: &mut [f32]) {
        debug_assert_eq!(x.len(), self.inputs);
        for ((o, row), &b) in out.iter_mut().zip(self.w.chunks_exact(self.inputs)).zip(&self.b) {
            *o = b + dot(row, x);
        }
    }
}

/// Dot product in 8 independent lanes, which the compiler turns into SIMD.
#[inline]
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
