//! The PPO losses of one minibatch (SPEC §3.1) with their gradients, written by hand: the
//! gradient of the total loss with respect to every log-probability and every value, for the
//! actor's and the critic's backward passes. Generic over the scalar type (f32 trains, the
//! f64 instance is what the finite-difference tests check).

use super::PpoConfig;
use crate::nn::Float;

/// One minibatch as the loss sees it; `advantages` are used as given (normalise them before).
#[derive(Clone, Copy, Debug)]
pub struct LossInputs<'a, F> {
    /// New log-probabilities of every action, `[N, A]`.
    pub log_probs: &'a [F],
    /// The critic's values, `[N]`.
    pub values: &'a [F],
    pub actions: &'a [u32],
    pub old_log_probs: &'a [F],
    pub advantages: &'a [F],
    pub returns: &'a [F],
}

/// The minibatch's losses and diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Losses {
    /// Clipped surrogate (to minimise).
    pub policy: f64,
    /// mean (V − R)².
    pub value: f64,
    /// Mean entropy of the action distributions.
    pub entropy: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    /// What the gradients are of: policy − ent_coef·entropy + vf_coef·value.
    pub total: f64,
}

/// The losses of `inp` (SPEC §3.1); `d_log_probs` `[N, A]` and `d_values` `[N]` are overwritten
/// with the gradient of [`Losses::total`].
pub fn ppo_loss<F: Float>(inp: &LossInputs<F>, cfg: &PpoConfig, d_log_probs: &mut [F], d_values: &mut [F]) -> Losses {
    let n = inp.values.len();
    let a = inp.log_probs.len() / n.max(1);
    assert!(
        inp.log_probs.len() == n * a
            && [
                inp.actions.len(),
                inp.old_log_probs.len(),
                inp.advantages.len(),
                inp.returns.len()
            ]
            .iter()
            .all(|&l| l == n),
        "minibatch arrays of different lengths"
    );
    let inv_n = F::ONE / F::from_f64(n as f64);
    let (lo, hi) = (F::from_f64(1.0 - cfg.clip), F::from_f64(1.0 + cfg.clip));
    let (ent_coef, vf_coef) = (F::from_f64(cfg.ent_coef), F::from_f64(cfg.vf_coef));
    let (mut policy, mut entropy, mut value) = (F::ZERO, F::ZERO, F::ZERO);
    let (mut kl, mut clipped) = (0.0f64, 0usize);
    for i in 0..n {
        let lp = &inp.log_probs[i * a..(i + 1) * a];
        let d = &mut d_log_probs[i * a..(i + 1) * a];
        // Detail "entropy bonus": H = −Σ p log p; the loss carries −ent_coef·mean H, whose
        // gradient with respect to log p (p = e^{log p}) is ent_coef/N · p·(log p + 1).
        let mut h = F::ZERO;
        for (g, &l) in d.iter_mut().zip(lp) {
            let p = l.exp();
            h -= p * l;
            *g = ent_coef * inv_n * p * (l + F::ONE);
        }
        entropy += h;
        // Detail "clipped surrogate objective": max of the two negated surrogates. The
        // gradient flows through the unclipped one where it is the larger (ties, i.e. the ratio
        // inside the clip range, included); where the clipped one is larger the ratio is outside
        // the range and the clamp passes no gradient.
        let act = inp.actions[i] as usize;
        let log_ratio = lp[act] - inp.old_log_probs[i];
        let ratio = log_ratio.exp();
        let adv = inp.advantages[i];
        let pg1 = -adv * ratio;
        let clamped = if ratio < lo {
            lo
        } else if ratio > hi {
            hi
        } else {
            ratio
        };
        let pg2 = -adv * clamped;
        policy += if pg1 >= pg2 { pg1 } else { pg2 };
        if pg1 >= pg2 {
            // d(−A·r)/d log p = −A·r.
            d[act] += -adv * ratio * inv_n;
        }
        // Detail "value loss": plain squared error (no value clipping, as SB3's default).
        let diff = inp.values[i] - inp.returns[i];
        value += diff * diff;
        d_values[i] = vf_coef * F::from_f64(2.0) * diff * inv_n;
        // Detail "approximate KL" (Schulman's k3 estimator, as CleanRL): mean((r − 1) − log r).
        let (r, lr) = (ratio.to_f64(), log_ratio.to_f64());
        kl += (r - 1.0) - lr;
        clipped += usize::from((r - 1.0).abs() > cfg.clip);
    }
    let mean = |x: F| (x * inv_n).to_f64();
    let (policy, value, entropy) = (mean(policy), mean(value), mean(entropy));
    Losses {
        policy,
        value,
        entropy,
        approx_kl: kl / n as f64,
        clip_fraction: clipped as f64 / n as f64,
        total: policy - cfg.ent_coef * entropy + cfg.vf_coef * value,
    }
}
