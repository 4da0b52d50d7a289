//! Greedy evaluation (SPEC §4): episodes with seeds base + variant + j, against the optimum.

use serde::{Deserialize, Serialize};

use super::interrupt::interrupted;
use crate::env::{Env, EnvSpec, Family, Scene};
use crate::policy::spec::AnyActor;
use crate::policy::{Actor, argmax};

/// The most episodes per variant `eval` plays (each can run to its variant's step limit).
pub const MAX_EPISODES: usize = 1_000_000;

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

/// One greedy episode of `actor` on `spec` (the first of [`evaluate`]'s with `base_seed`), as
/// the scenes it passes through with a caption for each: the step against the optimum, the
/// action, and for a program the branch it took and its conditions' values.
pub fn record(actor: &mut AnyActor, spec: &EnvSpec, base_seed: u64) -> Vec<(Scene, Vec<String>)> {
    let mut env = spec.make();
    let mut obs = vec![0.0; env.obs_dim()];
    let mut probs = vec![0.0; env.n_actions()];
    actor.reset_state();
    let seed = base_seed.wrapping_add(spec.size as u64) & !crate::env::TRAINING_SEED_BIT;
    env.reset(seed, &mut obs);
    let optimum = env.optimal_steps().map_or(String::new(), |o| format!(" (optimum {o})"));
    let head = vec![spec.to_string(), format!("episode seed {seed}")];
    let mut frames = vec![(env.scene(), [head.clone(), vec!["start".into()]].concat())];
    loop {
        actor.probs(&obs, &mut probs);
        let a = argmax(&probs);
        let mut caption = head.clone();
        caption.push(format!("step {}{optimum}", env.elapsed_steps() + 1));
        caption.push(format!("action: {}", env.action_names()[a]));
        if let Some(p) = actor.program() {
            let k = p.last_conditions().len();
            caption.push(match p.last_branch() {
                b if b < k => format!("branch: condition {} holds", b + 1),
                _ if k == 0 => "branch: the one leaf".into(),
                _ => "branch: else (no condition holds)".into(),
            });
            let bs: Vec<String> = p.last_conditions().iter().map(|b| format!("{b:.2}")).collect();
            if !bs.is_empty() {
                caption.push(format!("B = {}", bs.join(" ")));
            }
        }
        let s = env.step(a, &mut obs);
        if s.done() {
            let end = if s.terminated { "solved" } else { "step limit" };
            caption.push(format!("{end} after {} steps", env.elapsed_steps()));
        }
        frames.push((env.scene(), caption));
        if s.done() {
            return frames;
        }
    }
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
/// A signal cuts the episode in progress short (its figures then mean nothing: callers check
/// [`interrupted`]).
pub fn evaluate_seeds(
    actor: &mut impl Actor,
    spec: &EnvSpec,
    seeds: impl IntoIterator<Item = u64>,
    on_episode: impl FnMut(Episode),
) -> VariantResult {
    evaluate_observed(actor, spec, seeds, |_, a| a, on_episode)
}

/// [`evaluate_seeds`], with every observation acted on and the greedy action handed to
/// `on_step`, which returns the action played (what the simplification after training records
/// a program's states with, greedy or perturbed).
pub fn evaluate_observed(
    actor: &mut impl Actor,
    spec: &EnvSpec,
    seeds: impl IntoIterator<Item = u64>,
    mut on_step: impl FnMut(&[f32], usize) -> usize,
    mut on_episode: impl FnMut(Episode),
) -> VariantResult {
    let mut env = crate::env::for_policy(spec.make(), actor.reads_previous_action());
    let mut obs = vec![0.0; env.obs_dim()];
    let mut probs = vec![0.0; env.n_actions()];
    actor.reset_state();
    let (mut steps, mut returns, mut successes, mut optimum) = (0u64, 0.0f64, 0usize, 0.0f64);
    let mut episodes = 0;
    for seed in seeds {
        if interrupted() {
            break;
        }
        episodes += 1;
        env.reset(seed, &mut obs);
        if actor.resets_each_episode() {
            actor.reset_state();
        }
        let this_optimum = env.optimal_steps().map(f64::from);
        optimum += this_optimum.unwrap_or(0.0);
        let start = steps;
        loop {
            if interrupted() {
                // Cut short: the caller checks the flag and reports no result.
                break;
            }
            actor.probs(&obs, &mut probs);
            let action = on_step(&obs, argmax(&probs));
            let s = env.step(action, &mut obs);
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
