//! Greedy evaluation (SPEC §4): episodes with seeds base + variant + j, against the optimum.

use serde::{Deserialize, Serialize};

use crate::env::{Env, EnvSpec, Family};
use crate::policy::{Actor, argmax};

/// The result of evaluating one policy on one variant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VariantResult {
    /// The family, e.g. "hanoi".
    pub env: String,
    /// The variant, e.g. "hanoi:7".
    pub variant: String,
    pub episodes: usize,
    pub mean_steps: f64,
    /// Fraction of episodes completed (CartPole: that reached the 500-step limit).
    pub success_rate: f64,
    pub mean_return: f64,
    /// The optimum, averaged over the episodes (layouts drawn from seeds differ); none for CartPole.
    pub optimal_steps: Option<f64>,
}

impl VariantResult {
    /// Mean steps over the optimum (1 is optimal).
    pub fn steps_over_optimal(&self) -> Option<f64> {
        self.optimal_steps.map(|o| self.mean_steps / o)
    }
}

/// Run `episodes` greedy episodes of `actor` on `spec`. A recurrent actor's state is reset once
/// at the start and carried across the episodes of the variant (SPEC §4), but for a per-episode
/// one (`recurrent-ppo`), which restarts at every episode as it trained.
pub fn evaluate(actor: &mut impl Actor, spec: &EnvSpec, episodes: usize, base_seed: u64) -> VariantResult {
    // Evaluation seeds never have the training seeds' top bit (see `episode_seed`).
    let seeds =
        (0..episodes).map(|j| base_seed.wrapping_add(spec.size as u64 + j as u64) & !crate::env::TRAINING_SEED_BIT);
    evaluate_seeds(actor, spec, seeds, |_| {})
}

/// One greedy episode of [`evaluate_seeds`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Episode {
    pub steps: u64,
    pub success: bool,
    /// The optimum of its layout; none for CartPole.
    pub optimum: Option<f64>,
}

/// [`evaluate`] on episodes with the given seeds, in order, each also handed to `on_episode`.
pub fn evaluate_seeds(
    actor: &mut impl Actor,
    spec: &EnvSpec,
    seeds: impl IntoIterator<Item = u64>,
    mut on_episode: impl FnMut(Episode),
) -> VariantResult {
    let mut env = crate::env::for_policy(spec.make(), actor.reads_previous_action());
    let mut obs = vec![0.0; env.obs_dim()];
    let mut probs = vec![0.0; env.n_actions()];
    actor.reset_state();
    let (mut steps, mut returns, mut successes, mut optimum) = (0u64, 0.0f64, 0usize, 0.0f64);
    let mut episodes = 0;
    for seed in seeds {
        episodes += 1;
        env.reset(seed, &mut obs);
        if actor.resets_each_episode() {
            actor.reset_state();
        }
        let this_optimum = env.optimal_steps().map(f64::from);
        optimum += this_optimum.unwrap_or(0.0);
        let start = steps;
        loop {
            actor.probs(&obs, &mut probs);
            let s = env.step(argmax(&probs), &mut obs);
            steps += 1;
            returns += f64::from(s.reward);
            if s.done() {
                let success = if spec.family == Family::CartPole {
                    s.truncated
                } else {
                    s.terminated
                };
                successes += usize::from(success);
                on_episode(Episode {
                    steps: steps - start,
                    success,
                    optimum: this_optimum,
                });
                break;
            }
        }
    }
    let n = episodes.max(1) as f64;
    VariantResult {
        env: spec.family.name().to_string(),
        variant: spec.to_string(),
        episodes,
        mean_steps: steps as f64 / n,
        success_rate: successes as f64 / n,
        mean_return: returns / n,
        optimal_steps: (spec.family != Family::CartPole).then_some(optimum / n),
    }
}

/// A text table of results.
pub fn table(results: &[VariantResult]) -> String {
    let w = results.iter().map(|r| r.variant.len()).max().unwrap_or(0).max(14);
    let mut s = format!(
        "{:<w$} {:>8} {:>11} {:>9} {:>12} {:>9} {:>14}\n",
        "variant", "episodes", "mean steps", "success", "mean return", "optimal", "steps/optimal"
    );
    for r in results {
        let opt = r.optimal_steps.map_or("-".into(), |o| format!("{o:.1}"));
        let ratio = r.steps_over_optimal().map_or("-".into(), |x| format!("{x:.3}"));
        s += &format!(
            "{:<w$} {:>8} {:>11.1} {:>8.0}% {:>12.1} {:>9} {:>14}\n",
            r.variant,
            r.episodes,
            r.mean_steps,
            100.0 * r.success_rate,
            r.mean_return,
            opt,
            ratio
        );
    }
    s
}
