//! Reptile (Nichol et al. 2018) as SPEC §3.2 fixes it: per meta-iteration, train a copy θ_fast
//! of θ with PPO on one training variant, then move θ toward it with an optimiser step on the
//! direction θ − θ_fast at a meta learning rate decayed linearly to 0 *(authors' code)*.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::nn::{Adam, AdamConfig};

/// Reptile's hyper-parameters (SPEC §3.2, §3.3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct ReptileConfig {
    /// Meta-iterations; each trains on one variant for steps / meta_iterations (paper: 250).
    #[arg(long, default_value_t = 250)]
    pub meta_iterations: usize,
    /// Meta learning rate, decayed linearly to 0 (paper: 2e-2).
    #[arg(long, default_value_t = 2e-2)]
    pub meta_lr: f64,
    /// Outer optimiser on θ − θ_fast: adam (authors' code) or sgd (θ ← θ − lr·(θ − θ_fast)).
    #[arg(long, value_enum, default_value = "adam")]
    pub outer: Outer,
    /// Fraction of meta-iterations that visit the variants in equal consecutive blocks (a
    /// curriculum) before drawing them uniformly *(authors' code: 0.7)*.
    #[arg(long, default_value_t = 0.7)]
    pub curriculum_fraction: f64,
}

crate::clap_defaults!(ReptileConfig);

impl ReptileConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(1..=MAX_META_ITERATIONS).contains(&self.meta_iterations) {
            return Err(format!("meta_iterations must be between 1 and {MAX_META_ITERATIONS}"));
        }
        if !(self.curriculum_fraction.is_finite() && (0.0..=1.0).contains(&self.curriculum_fraction)) {
            return Err("curriculum_fraction must be in [0, 1]".into());
        }
        if !(self.meta_lr.is_finite() && (0.0..=1.0).contains(&self.meta_lr)) {
            return Err("meta_lr must be in [0, 1]".into());
        }
        Ok(())
    }
}

/// An upper bound far above the paper's 250.
pub const MAX_META_ITERATIONS: usize = 1_000_000;

/// The outer optimiser.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Outer {
    Adam,
    Sgd,
}

/// Which training variant meta-iteration `it` of `total` uses: the first `curriculum` fraction
/// in equal consecutive blocks over the variants in order, then uniformly at random.
pub fn variant_for(it: usize, total: usize, variants: usize, curriculum: f64, rng: &mut impl Rng) -> usize {
    let blocks = ((total as f64) * curriculum).floor() as usize;
    if it < blocks {
        (it * variants / blocks.max(1)).min(variants - 1)
    } else {
        rng.random_range(0..variants)
    }
}

/// The outer step of Reptile over a flat θ.
#[derive(Clone, Debug)]
pub struct MetaOptimizer {
    outer: Outer,
    adam: Adam,
    direction: Vec<f32>,
}

impl MetaOptimizer {
    pub fn new(len: usize, outer: Outer) -> Self {
        // Adam's defaults (eps 1e-8 as torch's) for the outer loop.
        let adam = Adam::new(
            len,
            AdamConfig {
                eps: 1e-8,
                ..AdamConfig::default()
            },
        );
        Self {
            outer,
            adam,
            direction: vec![0.0; len],
        }
    }

    /// Move `theta` toward `fast` with learning rate `lr`.
    pub fn step(&mut self, theta: &mut [f32], fast: &[f32], lr: f64) {
        assert_eq!(theta.len(), fast.len(), "θ and θ_fast differ in length");
        for ((d, t), f) in self.direction.iter_mut().zip(theta.iter()).zip(fast) {
            *d = t - f;
        }
        match self.outer {
            Outer::Adam => self.adam.step(theta, &self.direction, lr),
            Outer::Sgd => theta
                .iter_mut()
                .zip(&self.direction)
                .for_each(|(t, d)| *t -= (lr as f32) * d),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn sgd_with_meta_lr_one_lands_on_fast_weights() {
        let mut m = MetaOptimizer::new(3, Outer::Sgd);
        let mut theta = [1.0f32, -2.0, 0.5];
        let fast = [1.5f32, -1.0, 0.25];
        m.step(&mut theta, &fast, 1.0);
        assert_eq!(theta, fast);
    }

    #[test]
    fn adam_moves_toward_fast_weights() {
        let mut m = MetaOptimizer::new(3, Outer::Adam);
        let mut theta = [1.0f32, -2.0, 0.5];
        let fast = [1.5f32, -1.0, 0.25];
        let dist = |t: &[f32]| t.iter().zip(&fast).map(|(a, b)| (a - b).abs()).sum::<f32>();
        let before = dist(&theta);
        m.step(&mut theta, &fast, 0.02);
        // Adam's first step moves every coordinate by lr toward θ_fast.
        assert!((dist(&theta) - (before - 0.06)).abs() < 1e-5, "{theta:?}");
        for _ in 0..200 {
            m.step(&mut theta, &fast, 0.02);
        }
        assert!(dist(&theta) < 0.05, "{theta:?}");
    }

    #[test]
    fn curriculum_then_uniform() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let seq: Vec<usize> = (0..10).map(|i| variant_for(i, 10, 4, 0.7, &mut rng)).collect();
        // 7 curriculum iterations over 4 variants: blocks 0,0,1,1,2,2,3 (floor(i·4/7)).
        assert_eq!(&seq[..7], &[0, 0, 1, 1, 2, 2, 3]);
        let late: Vec<usize> = (0..400).map(|_| variant_for(9, 10, 4, 0.7, &mut rng)).collect();
        assert!((0..4).all(|v| late.iter().filter(|&&x| x == v).count() > 60));
    }
}
