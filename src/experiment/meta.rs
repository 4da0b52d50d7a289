//! Meta-training with Reptile around PPO (SPEC §3.2): the loop over meta-iterations, and for
//! programmatic policies the search half, the extraction, a fresh critic and the second half
//! on the extracted program.

use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::agent::{AnyActor, PolicySpec, build};
use super::train::bilevel_update;
use crate::algo::{MetaOptimizer, Ppo, PpoConfig, ReptileConfig, RolloutStats, variant_for};
use crate::env::{EnvSpec, episode_seed};
use crate::policy::{Actor, Mlp};

/// θ: the actor's parameters followed by the critic's.
pub fn theta(actor: &AnyActor, critic: &Mlp) -> Result<Vec<f32>> {
    let mut t = actor.params().to_flat();
    t.extend(critic.params().values());
    Ok(t)
}

/// Write θ into an actor and critic.
pub fn set_theta(actor: &mut AnyActor, critic: &mut Mlp, theta: &[f32]) -> Result<()> {
    let n = actor.params().len();
    actor.params_mut().set_flat(&theta[..n]);
    critic.params_mut().set_flat(&theta[n..]);
    Ok(())
}

/// An independent copy (fresh variables) of an actor and critic.
pub fn deep_copy(actor: &AnyActor, critic: &Mlp, env: &EnvSpec, critic_hidden: &[usize]) -> Result<(AnyActor, Mlp)> {
    let (mut a, mut c) = build(&actor.spec(), &env.make(), critic_hidden, 0)?;
    set_theta(&mut a, &mut c, &theta(actor, critic)?)?;
    Ok((a, c))
}

/// Train a copy of (actor, critic) with PPO on `env` for `steps`; returns the trained copy.
pub fn adapt(
    actor: &AnyActor,
    critic: &Mlp,
    env: &EnvSpec,
    ppo: &PpoConfig,
    seed: u64,
    steps: u64,
    mut on_update: impl FnMut(&RolloutStats, u64),
) -> Result<(AnyActor, Mlp)> {
    let (a, c) = deep_copy(actor, critic, env, &ppo.hidden)?;
    let mut learner = Ppo::new(a, c, env.make(), ppo.clone(), seed, steps)?;
    while learner.steps_done() < steps {
        let r = learner.collect();
        bilevel_update(&mut learner)?;
        on_update(&r, learner.cfg.buffer_size as u64);
    }
    Ok((learner.actor, learner.critic))
}

/// What one meta-iteration did.
#[derive(Clone, Debug)]
pub struct Iteration {
    pub index: usize,
    pub variant: EnvSpec,
    /// Environment steps of all meta-iterations so far.
    pub steps: u64,
    pub meta_lr: f64,
    /// The inner run's last rollout.
    pub last_rollout: RolloutStats,
    /// Set on the iteration where the program was extracted: its depth and the architecture
    /// distribution v it was chosen from.
    pub extracted: Option<(usize, Vec<f32>)>,
}

/// Reptile over the training `variants` for `steps` environment steps in all.
#[allow(clippy::too_many_arguments)]
pub fn reptile(
    policy: &PolicySpec,
    variants: &[EnvSpec],
    steps: u64,
    seed: u64,
    ppo: &PpoConfig,
    rcfg: &ReptileConfig,
    uniform_depth_prior: bool,
    mut on_iteration: impl FnMut(&Iteration, &AnyActor),
    mut on_update: impl FnMut(u64),
) -> Result<(AnyActor, Mlp)> {
    anyhow::ensure!(!variants.is_empty(), "Reptile needs at least one training variant");
    let n = rcfg.meta_iterations;
    let inner = (steps / n as u64).max(ppo.buffer_size as u64);
    let (mut actor, mut critic) = build(policy, &variants[0].make(), &ppo.hidden, seed)?;
    if uniform_depth_prior && let Some(p) = actor.program_mut() {
        p.set_uniform_depth_prior();
    }
    let searching = |a: &AnyActor| a.program().is_some_and(|p| p.shape().depths.len() > 1);
    // Programs: the first half of the meta-iterations is the search (SPEC §3.2).
    let search_until = if searching(&actor) { n.div_ceil(2) } else { 0 };
    let mut theta = theta(&actor, &critic)?;
    let mut meta = MetaOptimizer::new(theta.len(), rcfg.outer);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0E7A_11CE);
    let mut done_steps = 0;
    for it in 0..n {
        let mut extracted = None;
        if it == search_until && searching(&actor) {
            let graph = actor.program().expect("a program");
            let program = graph.extract(None, &mut rng)?;
            extracted = Some((program.shape().depths[0], graph.depth_distribution()));
            actor = AnyActor::Program(program);
            // A fresh critic for the extracted program.
            critic = crate::policy::critic(variants[0].make_obs_dim(), &ppo.hidden, &mut rng);
            theta = self::theta(&actor, &critic)?;
            meta = MetaOptimizer::new(theta.len(), rcfg.outer);
        }
        let v = variant_for(it, n, variants.len(), rcfg.curriculum_fraction, &mut rng);
        let mut last = RolloutStats::default();
        let (fast_actor, fast_critic) = adapt(
            &actor,
            &critic,
            &variants[v],
            ppo,
            episode_seed(seed, v, it as u64),
            inner,
            |r, s| {
                last = r.clone();
                on_update(s);
            },
        )?;
        done_steps += inner;
        let fast = self::theta(&fast_actor, &fast_critic)?;
        let lr = rcfg.meta_lr * (1.0 - it as f64 / n as f64);
        meta.step(&mut theta, &fast, lr);
        set_theta(&mut actor, &mut critic, &theta)?;
        let report = Iteration {
            index: it,
            variant: variants[v],
            steps: done_steps,
            meta_lr: lr,
            last_rollout: last,
            extracted,
        };
        on_iteration(&report, &actor);
    }
    Ok((actor, critic))
}
