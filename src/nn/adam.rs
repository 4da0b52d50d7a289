//! Adam over a flat parameter vector, and global-norm gradient clipping.
//!
//! Hand-written rather than candle-nn's `AdamW`: that one runs about ten tensor operations per
//! variable per step, each allocating, where this is one pass over a flat slice; it also gives
//! Reptile's outer step (Adam on θ − θ_fast) the same code.

use serde::{Deserialize, Serialize};

/// Adam's hyper-parameters besides the learning rate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    pub beta1: f64,
    pub beta2: f64,
    /// 1e-5 as in the paper's PPO (Huang et al. 2022, "Adam epsilon 1e-5"), not torch's 1e-8.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Adam {
    cfg: AdamConfig,
    m: Vec<f32>,
    v: Vec<f32>,
    t: i32,
}

impl Adam {
    pub fn new(len: usize, cfg: AdamConfig) -> Self {
        Self {
            cfg,
            m: vec![0.0; len],
            v: vec![0.0; len],
            t: 0,
        }
    }

    /// The first-moment estimates m (one per parameter).
    pub fn m(&self) -> &[f32] {
        &self.m
    }
    /// The second-moment estimates v.
    pub fn v(&self) -> &[f32] {
        &self.v
    }
    /// Steps taken (the bias-correction exponent).
    pub fn t(&self) -> i32 {
        self.t
    }
    /// Restore the moments and step count (resuming a run).
    pub fn set_state(&mut self, m: &[f32], v: &[f32], t: i32) {
        assert!(
            m.len() == self.m.len() && v.len() == self.v.len(),
            "Adam state of the wrong length"
        );
        self.m.copy_from_slice(m);
        self.v.copy_from_slice(v);
        self.t = t;
    }

    /// One descent step: `params -= lr · m̂ / (√v̂ + eps)` with bias-corrected moments.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f64) {
        assert_eq!(params.len(), self.m.len());
        assert_eq!(grads.len(), self.m.len());
        self.t += 1;
        let AdamConfig { beta1, beta2, eps } = self.cfg;
        let c1 = 1.0 - beta1.powi(self.t);
        let c2 = 1.0 - beta2.powi(self.t);
        // torch's formulation in f32, as torch does: step = lr / c1, denominator √v / √c2 + eps.
        let step = (lr / c1) as f32;
        let inv_sqrt_c2 = (1.0 / c2.sqrt()) as f32;
        let consts = [beta1 as f32, beta2 as f32, eps as f32, step, inv_sqrt_c2];
        adam_update(params, grads, &mut self.m, &mut self.v, consts);
    }
}

super::with_avx2! {
    /// Adam's elementwise update; `c` = (β₁, β₂, eps, lr / c1, 1 / √c2).
    fn adam_update(params: &mut [f32], grads: &[f32], m: &mut [f32], v: &mut [f32], c: [f32; 5]) {
        let [b1, b2, eps, step, inv_sqrt_c2] = c;
        for (((p, &g), m), v) in params.iter_mut().zip(grads).zip(m).zip(v) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step * *m / (v.sqrt() * inv_sqrt_c2 + eps);
        }
    }
}

/// Scale `grads` so their global L2 norm is at most `max_norm` (Huang et al. 2022, "global
/// gradient clipping"); returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut [f32], max_norm: f64) -> f64 {
    let norm = grads.iter().map(|&g| f64::from(g) * f64::from(g)).sum::<f64>().sqrt();
    // torch: clip_coef = max_norm / (norm + 1e-6), applied when below 1.
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        scale(grads, coef);
    }
    norm
}

super::with_avx2! {
    /// `g ← g · coef`, each product in f64 rounded once to f32 (compiled for AVX-512 it takes
    /// 8 at a time: the scalar loop was 3 % of a search-graph PPO run, perf).
    fn scale(grads: &mut [f32], coef: f64) {
        grads.iter_mut().for_each(|g| *g = (f64::from(*g) * coef) as f32);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_adam_step_moves_each_parameter_by_lr() {
        // With bias correction the first step is lr · g/|g| (up to eps).
        let mut adam = Adam::new(3, AdamConfig::default());
        let mut p = [1.0f32, 2.0, 3.0];
        adam.step(&mut p, &[0.5, -2.0, 0.0], 0.1);
        assert!(
            (p[0] - 0.9).abs() < 1e-4 && (p[1] - 2.1).abs() < 1e-4 && p[2] == 3.0,
            "{p:?}"
        );
    }

    #[test]
    fn adam_minimises_a_quadratic() {
        let mut adam = Adam::new(2, AdamConfig::default());
        let mut p = [5.0f32, -3.0];
        for _ in 0..2000 {
            let g = [2.0 * (p[0] - 1.0), 2.0 * (p[1] + 2.0)];
            adam.step(&mut p, &g, 0.05);
        }
        assert!((p[0] - 1.0).abs() < 1e-2 && (p[1] + 2.0).abs() < 1e-2, "{p:?}");
    }

    #[test]
    fn clipping_scales_to_max_norm_only_when_above() {
        let mut g = [3.0f32, 4.0];
        assert_eq!(clip_grad_norm(&mut g, 0.5), 5.0);
        assert!((g[0] - 0.3).abs() < 1e-6 && (g[1] - 0.4).abs() < 1e-6);
        let mut small = [0.1f32, 0.1];
        clip_grad_norm(&mut small, 0.5);
        assert_eq!(small, [0.1, 0.1]);
    }
}
