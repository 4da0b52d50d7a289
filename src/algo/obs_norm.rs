//! Observation normalisation (`ppo.normalize_obs`, the authors' code; SPEC §3.1 turned it off):
//! every feature standardised by the running mean and variance of the observations the policy
//! has acted on, as Stable-Baselines3's `VecNormalize(norm_obs=True)` does (Huang et al., 2022,
//! detail "observation normalization"), but without its ±10 clip, so that at the end of training
//! the statistics fold exactly into the first affine map of every network
//! ([`crate::policy::Actor::fold_obs_normalisation`]) and a checkpoint reads raw features like
//! any other: `eval`, the printed programs, the exports and Python need nothing more.

use serde::{Deserialize, Serialize};

use crate::policy::{Actor, Critic};

/// Added to the variance before the square root (SB3's `epsilon`).
const EPS: f64 = 1e-8;

/// Per-feature running mean and variance (SB3's `RunningMeanStd`: mean 0, variance 1, a
/// pseudo-count of 1e-4). Stored as raw bits in checkpoints: `train --resume` continues bit for
/// bit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Vec<u64>", into = "Vec<u64>")]
pub struct ObsNormalizer {
    mean: Vec<f64>,
    var: Vec<f64>,
    count: f64,
}

impl ObsNormalizer {
    pub fn new(obs_dim: usize) -> Self {
        Self {
            mean: vec![0.0; obs_dim],
            var: vec![1.0; obs_dim],
            count: 1e-4,
        }
    }

    pub fn obs_dim(&self) -> usize {
        self.mean.len()
    }

    /// Add one observation (Chan et al.'s parallel update for a batch of one, as SB3).
    pub fn update(&mut self, obs: &[f32]) {
        let total = self.count + 1.0;
        for ((m, v), &x) in self.mean.iter_mut().zip(&mut self.var).zip(obs) {
            let delta = f64::from(x) - *m;
            *m += delta / total;
            *v = (*v * self.count + delta * delta * self.count / total) / total;
        }
        self.count = total;
    }

    /// `obs` in place as the policy reads it: (x − mean) / √(var + ε).
    pub fn normalize(&self, obs: &mut [f32]) {
        for ((x, m), s) in obs.iter_mut().zip(&self.mean).zip(self.std()) {
            *x = ((f64::from(*x) - m) / s) as f32;
        }
    }

    /// Make `actor` and `critic`, trained on normalised observations, read raw ones: x' =
    /// x / σ − μ / σ folded into their first affine maps (exact: the normalisation is affine).
    pub fn fold_into(&self, actor: &mut impl Actor, critic: &mut Critic) {
        let scale: Vec<f64> = self.std().map(|s| 1.0 / s).collect();
        let shift: Vec<f64> = self.mean.iter().zip(&scale).map(|(m, a)| -m * a).collect();
        actor.fold_input_affine(&scale, &shift);
        critic.fold_input_affine(&scale, &shift);
    }

    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// √(var + ε) per feature.
    pub fn std(&self) -> impl Iterator<Item = f64> + '_ {
        self.var.iter().map(|v| (v + EPS).sqrt())
    }
}

impl TryFrom<Vec<u64>> for ObsNormalizer {
    type Error = String;
    /// The count, then the means, then the variances: an odd length of at least 3.
    fn try_from(bits: Vec<u64>) -> Result<Self, String> {
        if bits.len() < 3 || bits.len().is_multiple_of(2) {
            return Err(format!(
                "observation statistics of {} values (want 1 + 2 × features)",
                bits.len()
            ));
        }
        let d = (bits.len() - 1) / 2;
        let f = |b: &[u64]| b.iter().map(|&x| f64::from_bits(x)).collect::<Vec<_>>();
        Ok(Self {
            count: f64::from_bits(bits[0]),
            mean: f(&bits[1..1 + d]),
            var: f(&bits[1 + d..]),
        })
    }
}

impl From<ObsNormalizer> for Vec<u64> {
    fn from(n: ObsNormalizer) -> Self {
        std::iter::once(n.count)
            .chain(n.mean)
            .chain(n.var)
            .map(f64::to_bits)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the mean and population variance of the observations, with SB3's pseudo-count
    /// prior (mean 0, variance 1, weight 1e-4), written out directly.
    #[test]
    fn matches_the_mean_and_variance_of_the_observations() {
        let obs = [[1.0f32, -2.0], [0.5, 4.0], [3.0, 0.0], [-1.0, 2.0], [2.0, 2.0]];
        let mut n = ObsNormalizer::new(2);
        obs.iter().for_each(|o| n.update(o));
        let w = 1e-4;
        for j in 0..2 {
            let xs: Vec<f64> = obs.iter().map(|o| f64::from(o[j])).collect();
            let total = w + xs.len() as f64;
            let mean = xs.iter().sum::<f64>() / total;
            // The prior contributes variance 1 and its mean 0 at weight w.
            let m2 = w * (1.0 + mean * mean) + xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>();
            assert!((n.mean()[j] - mean).abs() < 1e-12, "mean {j}");
            assert!(
                (n.var[j] - m2 / total).abs() < 1e-9,
                "var {j}: {} vs {}",
                n.var[j],
                m2 / total
            );
        }
        let mut x = [1.0f32, -2.0];
        n.normalize(&mut x);
        let s: Vec<f64> = n.std().collect();
        assert!((f64::from(x[0]) - (1.0 - n.mean()[0]) / s[0]).abs() < 1e-6);
        // A feature that never varies sits at its mean: normalised to 0 (not clipped anywhere).
        let mut c = ObsNormalizer::new(1);
        (0..50).for_each(|_| c.update(&[0.25]));
        let mut y = [0.25f32];
        c.normalize(&mut y);
        assert!(y[0].abs() < 1e-3, "{}", y[0]);
    }

    /// The folded policy on raw observations plays what the trained one plays on normalised
    /// ones: the MLP actor and critic, a linear and a GRU search graph, the GRU actor-critic
    /// (every affine map over the observation, the GRUs' states carried over 60 steps). A wrong scale or shift in any
    /// map moves the probabilities far beyond the tolerance.
    #[test]
    fn the_folded_policy_reads_raw_features_as_the_trained_one_reads_normalised_ones() {
        use crate::env::{Env, EnvSpec};
        use crate::policy::program::{CellKind, ProgramShape};
        use crate::policy::spec::{PolicySpec, build};
        use rand::{Rng, SeedableRng};
        let env = EnvSpec::parse("hanoi:3").unwrap().make();
        let d = env.obs_dim();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        // Features of different offsets and spreads, as an environment's are.
        let draw = |rng: &mut rand_chacha::ChaCha8Rng| -> Vec<f32> {
            (0..d)
                .map(|j| j as f32 * 0.5 + (1.0 + j as f32) * rng.random::<f32>())
                .collect()
        };
        let mut norm = ObsNormalizer::new(d);
        (0..300).for_each(|_| norm.update(&draw(&mut rng)));
        let specs = [
            PolicySpec::mlp(&[64, 64]),
            PolicySpec::Program(ProgramShape::search(CellKind::Linear, 6)),
            PolicySpec::Program(ProgramShape::search(CellKind::Gru, 6)),
            PolicySpec::Recurrent {
                gru: 16,
                hidden: vec![64, 64],
            },
        ];
        for spec in &specs {
            let (mut trained, mut critic) = build(spec, &env, &[64, 64], 3).unwrap();
            let (mut folded, mut folded_critic) = (trained.clone(), critic.clone());
            norm.fold_into(&mut folded, &mut folded_critic);
            trained.reset_state();
            folded.reset_state();
            let (mut p, mut q, mut v, mut w) = (vec![0.0; 6], vec![0.0; 6], [0.0f32], [0.0f32]);
            let mut worst = 0.0f32;
            for _ in 0..60 {
                let raw = draw(&mut rng);
                let mut x = raw.clone();
                norm.normalize(&mut x);
                trained.probs(&x, &mut p);
                folded.probs(&raw, &mut q);
                v[0] = critic.value(&x);
                w[0] = folded_critic.value(&raw);
                worst = p.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(worst, f32::max);
                assert!(
                    (v[0] - w[0]).abs() < 1e-4 * (1.0 + v[0].abs()),
                    "{spec:?}: value {} vs {}",
                    v[0],
                    w[0]
                );
            }
            assert!(worst < 1e-5, "{spec:?}: probabilities differ by {worst}");
        }
    }

    #[test]
    fn survives_json_bit_for_bit() {
        let mut n = ObsNormalizer::new(3);
        n.update(&[0.1, 0.2, 0.3]);
        n.update(&[1.0 / 3.0, -0.7, 5.0]);
        let back: ObsNormalizer = serde_json::from_str(&serde_json::to_string(&n).unwrap()).unwrap();
        assert_eq!(back, n);
        // A damaged state is an error, not statistics of mismatched lengths.
        assert!(serde_json::from_str::<ObsNormalizer>("[1, 2, 3, 4]").is_err());
        assert!(serde_json::from_str::<ObsNormalizer>("[]").is_err());
    }
}
