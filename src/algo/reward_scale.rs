//! Reward scaling (SPEC §3.1 option, off by default): each reward divided by the running
//! standard deviation of the discounted return and clipped to ±10, as Stable-Baselines3's
//! `VecNormalize(norm_reward=True)` does and the paper's released code uses (Huang et al., 2022,
//! detail "reward scaling"). Rewards only: advantages and the critic's targets are in scaled
//! units, the policy and the reported returns are not affected.

use serde::{Deserialize, Serialize};

/// Rewards beyond ±this many standard deviations are clipped (SB3's `clip_reward`).
const CLIP: f64 = 10.0;
/// Added to the variance before the square root (SB3's `epsilon`).
const EPS: f64 = 1e-8;

/// The running statistics of one environment's discounted return. Stored as raw bits in
/// checkpoints: JSON floats need not parse back to the same `f64`, and `train --resume` must
/// continue bit for bit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "[u64; 4]", into = "[u64; 4]")]
pub struct RewardScaler {
    /// The discounted return of the running episode, γ·ret + r.
    ret: f64,
    mean: f64,
    var: f64,
    count: f64,
}

impl Default for RewardScaler {
    /// SB3's `RunningMeanStd`: mean 0, variance 1, a pseudo-count of 1e-4.
    fn default() -> Self {
        Self {
            ret: 0.0,
            mean: 0.0,
            var: 1.0,
            count: 1e-4,
        }
    }
}

impl From<[u64; 4]> for RewardScaler {
    fn from(b: [u64; 4]) -> Self {
        let [ret, mean, var, count] = b.map(f64::from_bits);
        Self { ret, mean, var, count }
    }
}

impl From<RewardScaler> for [u64; 4] {
    fn from(s: RewardScaler) -> Self {
        [s.ret, s.mean, s.var, s.count].map(f64::to_bits)
    }
}

impl RewardScaler {
    /// The scaled reward of one step: the return's statistics are updated first (with
    /// Chan et al.'s parallel update for a batch of one), then `reward / √(var + ε)` clipped;
    /// an episode that ended (`done`) starts the next return from 0.
    pub fn scale(&mut self, reward: f32, gamma: f64, done: bool) -> f32 {
        self.ret = self.ret * gamma + f64::from(reward);
        let total = self.count + 1.0;
        let delta = self.ret - self.mean;
        self.mean += delta / total;
        self.var = (self.var * self.count + delta * delta * self.count / total) / total;
        self.count = total;
        if done {
            self.ret = 0.0;
        }
        (f64::from(reward) / (self.var + EPS).sqrt()).clamp(-CLIP, CLIP) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The population variance of the returns seen, against the scaler's running one.
    #[test]
    fn matches_the_variance_of_the_discounted_returns() {
        let rewards = [1.0f32, -2.0, 0.5, 3.0, -1.0, 2.0, 0.25, -0.75];
        let dones = [false, false, true, false, false, false, true, false];
        let gamma = 0.9;
        let mut s = RewardScaler::default();
        let (mut ret, mut seen) = (0.0f64, Vec::new());
        for (&r, &d) in rewards.iter().zip(&dones) {
            ret = ret * gamma + f64::from(r);
            seen.push(ret);
            if d {
                ret = 0.0;
            }
            let scaled = s.scale(r, gamma, d);
            // The prior (mean 0, variance 1, count 1e-4) joins the samples' statistics.
            let n = seen.len() as f64 + 1e-4;
            let mean = seen.iter().sum::<f64>() / n;
            let m2 = seen.iter().map(|x| (x - mean).powi(2)).sum::<f64>() + 1e-4 * (1.0 + mean * mean);
            let var = m2 / n;
            let want = (f64::from(r) / (var + EPS).sqrt()).clamp(-CLIP, CLIP) as f32;
            assert!(
                (scaled - want).abs() <= 1e-5 * want.abs().max(1.0),
                "{scaled} vs {want}"
            );
        }
        // The return restarted from 0 after the episode that ended at step 6.
        assert_eq!(s.ret, f64::from(rewards[7]));
        assert_eq!(s.ret, ret);
    }

    #[test]
    fn large_rewards_are_clipped_and_state_round_trips_bit_for_bit() {
        let mut s = RewardScaler::default();
        // After one return of 1000 the variance is ≈ 100: 1000 / √100 = 100, clipped to 10.
        assert_eq!(s.scale(1000.0, 0.99, false), 10.0);
        s.scale(-3.3, 0.99, true);
        let json = serde_json::to_string(&s).unwrap();
        let back: RewardScaler = serde_json::from_str(&json).unwrap();
        assert_eq!(<[u64; 4]>::from(back), <[u64; 4]>::from(s));
    }
}
