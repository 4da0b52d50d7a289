//! Reptile (Nichol et al. 2018) as SPEC §3.2 fixes it: per meta-iteration, train a copy θ_fast
//! of θ with PPO on one training variant, then move θ toward it with an optimiser step on the
//! direction θ − θ_fast at a meta learning rate decayed linearly to 0 *(authors' code)*. For a
//! programmatic policy the first half of the meta-iterations searches the graph (bilevel inner
//! updates), then the most likely program is extracted, given a fresh critic, and trained in the
//! second half.
//!
//! [`Reptile`] runs one meta-iteration per [`step`](Reptile::step), so a caller can report,
//! checkpoint ([`snapshot`](Reptile::snapshot)) and stop between them.

use std::ops::Range;

use anyhow::Result;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::learner::{Learner, LearnerState, Step, Trained, format_distribution, rounding_note};
use super::{Arrays, ObsNormalizer, Ppo, PpoConfig, RolloutStats, SeenFeatures, bilevel_update, extract, searching};
use crate::env::{AnyEnv, EnvSpec, episode_seed, make_training_env};
use crate::nn::{Adam, AdamConfig};
use crate::policy::program::ProgramConfig;
use crate::policy::spec::{AnyActor, PolicySpec, rebuild_extracted};
use crate::policy::{Actor, Critic};

/// Reptile's hyper-parameters (SPEC §3.2, §3.3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct ReptileConfig {
    /// Meta-iterations; each runs `inner_runs` inner runs of steps / (meta_iterations ·
    /// inner_runs) steps (paper: 250, one inner run).
    #[arg(long, default_value_t = 250, value_parser = crate::experiment::bounds::bounded(1, MAX_META_ITERATIONS))]
    pub meta_iterations: usize,
    /// Meta learning rate, decayed linearly to 0 (paper: 2e-2).
    #[arg(long, default_value_t = 2e-2)]
    pub meta_lr: f64,
    /// Outer optimiser on θ − θ_fast: adam (authors' code) or sgd (θ ← θ − lr·(θ − θ_fast)).
    #[arg(long, value_enum, default_value = "adam")]
    pub outer: Outer,
    /// Multiplies the meta learning rate on a program's condition cells (`cond.*`) only. Adam
    /// moves each coordinate by about lr per meta-iteration, so at 2e-2 decayed to 0 over 250
    /// meta-iterations no weight can travel more than 2.51 from its start, too little for a
    /// crisp condition; a larger scale lifts that bound for the conditions alone (1: SPEC §3.2;
    /// 5 and 20 solved no more variants, `results/study/cond-metalr/`).
    #[arg(long, default_value_t = 1.0)]
    pub cond_meta_lr_scale: f64,
    /// Sharpens a program's conditions after the search: their read-outs (linear θᵢ, cᵢ; GRU
    /// aᵢ, bᵢ) are multiplied by this factor in all over the remaining meta-iterations, an equal
    /// geometric share after each outer step, so the inner runs learn the leaves under ever
    /// crisper conditions and the policy moves toward the crisp reading its printed text
    /// describes (`eval --crisp`). 1: off (SPEC §3.2; 10 solved fewer variants,
    /// `results/study/sharpen/`).
    #[arg(long, default_value_t = 1.0)]
    pub cond_sharpen: f64,
    /// Gradual magnitude pruning of the extracted program (Zhu & Gupta, 2017, "To prune, or not
    /// to prune"; not in the paper): after each outer step from the search's end on, θ keeps
    /// only its this many largest terms (input weights of the conditions and leaves, each
    /// scored by |w| times the range its feature took in training), the others set to 0 and
    /// kept there, so the inner runs retrain the program on the terms left instead of a
    /// simplification dropping them after training. The count falls from every term to this
    /// one on Zhu & Gupta's cubic schedule, from `prune_from` to `prune_until`. 0: off (SPEC
    /// §3.2; `results/study/prune/`).
    #[arg(long, default_value_t = 0)]
    #[serde(skip_serializing_if = "is_off")]
    pub prune_terms: usize,
    /// The share of the meta-iterations after the search by whose end `prune_terms` is
    /// reached; the rest train the terms kept.
    #[arg(long, default_value_t = 0.5)]
    #[serde(skip_serializing_if = "is_prune_until")]
    pub prune_until: f64,
    /// The share of the meta-iterations after the search that train every term before the
    /// pruning starts (Zhu & Gupta's t₀), below `prune_until`.
    #[arg(long, default_value_t = 0.0)]
    #[serde(skip_serializing_if = "is_prune_from")]
    pub prune_from: f64,
    /// Fraction of meta-iterations that visit the variants in equal consecutive blocks (a
    /// curriculum) before drawing them uniformly *(authors' code: 0.7)*.
    #[arg(long, default_value_t = 0.7)]
    pub curriculum_fraction: f64,
    /// What each inner run trains on: `one` training variant, as the curriculum picks it (SPEC
    /// §3.2), or the `mixture` of all of them, each episode a variant drawn from its seed (not
    /// in the paper; the curriculum is then unused). The mixture makes every inner run the
    /// multi-task training that generalises on Stacking and Hiking (`results/study/joint/`) and
    /// keeps Reptile's outer step on top.
    #[arg(long, value_enum, default_value = "one")]
    pub inner_task: InnerTask,
    /// Inner runs per meta-iteration, each from θ with its own episode seeds (and, for `one`,
    /// its own draw of a variant), θ then moved toward the mean of their fast weights: Nichol et
    /// al.'s batched Reptile (their Algorithm 2; not in the paper). The total steps stay the
    /// same, so each inner run is this many times shorter. 1: SPEC §3.2.
    #[arg(long, default_value_t = 1, value_parser = crate::experiment::bounds::bounded(1, MAX_INNER_RUNS))]
    pub inner_runs: usize,
    /// Model selection on the training variants (not in the paper): from the second half of the
    /// meta-iterations on (after the search, for a program), every this many meta-iterations and
    /// after the last, θ plays `select_episodes` greedy episodes of each training variant on
    /// training layouts (never an evaluation seed), scores the mean over variants of success ×
    /// optimum / steps (1: optimal on every episode), and the run ends on the best-scoring θ
    /// (the latest among equals) instead of the last. 0: off, the last θ (SPEC §3.2).
    #[arg(long, default_value_t = 0, value_parser = crate::experiment::bounds::bounded(0, MAX_META_ITERATIONS))]
    pub select_every: usize,
    /// Greedy episodes per training variant for each score of `select_every`.
    #[arg(long, default_value_t = 10, value_parser = crate::experiment::bounds::bounded(1, MAX_SELECT_EPISODES))]
    pub select_episodes: usize,
    /// How `select_every` scores a variant: `steps`, success × optimum / mean steps (the
    /// evaluation's steps over the optimum, a failed episode counted at the step limit), or
    /// `episodes`, the mean over episodes of optimum / steps for a success and 0 for a failure
    /// (one failure costs 1/episodes, not most of the score).
    #[arg(long, value_enum, default_value = "steps")]
    pub select_score: SelectScore,
}

// The pruning's settings at their defaults are left out of a run's config.toml, so the
// settings hash of every run trained before they existed stays the same.
fn is_off(n: &usize) -> bool {
    *n == 0
}
fn is_prune_until(x: &f64) -> bool {
    *x == 0.5
}
fn is_prune_from(x: &f64) -> bool {
    *x == 0.0
}

/// [`ReptileConfig::inner_task`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum InnerTask {
    One,
    Mixture,
}

/// [`ReptileConfig::select_score`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum SelectScore {
    Steps,
    Episodes,
}

crate::clap_defaults!(ReptileConfig);

impl ReptileConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(1..=MAX_META_ITERATIONS).contains(&self.meta_iterations) {
            return Err(format!(
                "meta_iterations must be between 1 and {MAX_META_ITERATIONS} (got {})",
                self.meta_iterations
            ));
        }
        if !(self.curriculum_fraction.is_finite() && (0.0..=1.0).contains(&self.curriculum_fraction)) {
            return Err(format!(
                "curriculum_fraction must be in [0, 1] (got {:?})",
                self.curriculum_fraction
            ));
        }
        if !(self.meta_lr.is_finite() && (0.0..=1.0).contains(&self.meta_lr)) {
            return Err(format!(
                "meta_lr (Reptile's outer learning rate) must be in [0, 1] (got {:?})",
                self.meta_lr
            ));
        }
        let scaled = self.meta_lr * self.cond_meta_lr_scale;
        if !(self.cond_meta_lr_scale.is_finite() && self.cond_meta_lr_scale > 0.0 && scaled <= 1.0) {
            return Err(format!(
                "cond_meta_lr_scale must be > 0, with cond_meta_lr_scale × meta_lr ≤ 1 (got {:?})",
                self.cond_meta_lr_scale
            ));
        }
        if !(1..=MAX_INNER_RUNS).contains(&self.inner_runs) {
            return Err(format!(
                "inner_runs must be between 1 and {MAX_INNER_RUNS} (got {})",
                self.inner_runs
            ));
        }
        if !(1..=MAX_SELECT_EPISODES).contains(&self.select_episodes) {
            return Err(format!(
                "select_episodes must be between 1 and {MAX_SELECT_EPISODES} (got {})",
                self.select_episodes
            ));
        }
        if self.select_every > MAX_META_ITERATIONS {
            return Err(format!(
                "select_every must be between 0 and {MAX_META_ITERATIONS} (got {})",
                self.select_every
            ));
        }
        if !(self.prune_until.is_finite() && self.prune_until > 0.0 && self.prune_until <= 1.0) {
            return Err(format!("prune_until must be in (0, 1] (got {:?})", self.prune_until));
        }
        if !(self.prune_from.is_finite() && self.prune_from >= 0.0 && self.prune_from < self.prune_until) {
            return Err(format!(
                "prune_from must be in [0, prune_until) (got {:?})",
                self.prune_from
            ));
        }
        if !(self.cond_sharpen.is_finite() && (1.0..=MAX_SHARPEN).contains(&self.cond_sharpen)) {
            return Err(format!(
                "cond_sharpen must be between 1 and {MAX_SHARPEN} (got {:?})",
                self.cond_sharpen
            ));
        }
        Ok(())
    }
}

/// Far more than any batch needs (Nichol et al. used 5 to 10 tasks).
pub const MAX_INNER_RUNS: usize = 64;

/// Far more than a score needs: each episode of a failing θ runs to the step limit.
pub const MAX_SELECT_EPISODES: usize = 1000;

/// Far beyond crisp: the reference programs' conditions have gain 100.
pub const MAX_SHARPEN: f64 = 1e4;

/// An upper bound far above the paper's 250.
pub const MAX_META_ITERATIONS: usize = 1_000_000;

/// The outer optimiser.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Outer {
    Adam,
    Sgd,
}

/// How many of `slots` terms [`ReptileConfig::prune_terms`] keeps at `progress` (the share of
/// its schedule done; at most 0 before it starts): Zhu & Gupta's cubic decay from `slots` to
/// `target`, reached at 1.
pub fn pruned_count(slots: usize, target: usize, progress: f64) -> usize {
    if target >= slots {
        return slots;
    }
    let left = (1.0 - progress.clamp(0.0, 1.0)).powi(3);
    target + ((slots - target) as f64 * left).round() as usize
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

/// `family:a-b` for consecutive sizes of one layout, else the variants joined by `+`.
fn mixture_label(variants: &[EnvSpec]) -> String {
    let (first, last) = (variants[0], variants[variants.len() - 1]);
    let consecutive = variants
        .windows(2)
        .all(|w| w[1].family == w[0].family && w[1].size == w[0].size + 1 && w[1].option() == w[0].option());
    if !consecutive || variants.len() == 1 {
        return variants.iter().map(ToString::to_string).collect::<Vec<_>>().join("+");
    }
    let option = first.option().map_or(String::new(), |o| format!(":{o}"));
    format!("{}:{}-{}{option}", first.family.name(), first.size, last.size)
}

/// θ: the actor's parameters followed by the critic's.
pub fn theta(actor: &AnyActor, critic: &Critic) -> Vec<f32> {
    let mut t = actor.params().to_flat();
    t.extend(critic.params().values());
    t
}

/// Where θ holds a program's condition cells, with the factor on their meta learning rate
/// ([`ReptileConfig::cond_meta_lr_scale`]); none at the default 1 or for an MLP.
pub fn conditions(actor: &AnyActor, rcfg: &ReptileConfig) -> Option<(Vec<Range<usize>>, f32)> {
    let ranges = ranges_named(actor, |name| name.starts_with("cond."));
    (rcfg.cond_meta_lr_scale != 1.0 && !ranges.is_empty()).then_some((ranges, rcfg.cond_meta_lr_scale as f32))
}

/// Where θ holds a program's condition read-outs (the tensors [`ReptileConfig::cond_sharpen`]
/// multiplies): B = σ(logit) with a logit linear in them, so scaling them by g scales the logit
/// by g and leaves the printed condition (logit > 0) as it was. Empty for an MLP.
pub fn condition_readouts(actor: &AnyActor) -> Vec<Range<usize>> {
    const READOUTS: [&str; 4] = ["cond.theta", "cond.bias", "cond.read.a", "cond.read.b"];
    ranges_named(actor, |name| READOUTS.contains(&name))
}

/// Where θ holds the actor's tensors whose names pass `keep`.
fn ranges_named(actor: &AnyActor, keep: impl Fn(&str) -> bool) -> Vec<Range<usize>> {
    actor
        .params()
        .views()
        .iter()
        .filter(|v| keep(&v.name))
        .map(|v| v.range())
        .collect()
}

/// Write θ into an actor and critic.
pub fn set_theta(actor: &mut AnyActor, critic: &mut Critic, theta: &[f32]) {
    let n = actor.params().len();
    actor.params_mut().set_flat(&theta[..n]);
    critic.params_mut().set_flat(&theta[n..]);
}

/// A copy of an actor and critic trained by [`adapt`].
pub struct Adapted {
    pub actor: AnyActor,
    pub critic: Critic,
    /// Environment steps run (whole buffers).
    pub steps: u64,
    pub seen: SeenFeatures,
    /// The observation statistics after the run (`ppo.normalize_obs`), given ones updated.
    pub obs_norm: Option<ObsNormalizer>,
}

/// Train a copy of (actor, critic) with PPO on `env` for at least `steps` (whole buffers), the
/// bilevel pair while the actor is a search graph. Reptile's inner loop, and few-shot adaptation
/// (SPEC §4). `obs_norm`: the statistics the run normalises observations by and updates
/// (Reptile's, shared by its inner runs), returned in [`Adapted::obs_norm`].
#[allow(clippy::too_many_arguments)] // each is a distinct input of one inner run
pub fn adapt(
    actor: &AnyActor,
    critic: &Critic,
    env: AnyEnv,
    ppo: &PpoConfig,
    seed: u64,
    steps: u64,
    obs_norm: Option<ObsNormalizer>,
    mut on_update: impl FnMut(&RolloutStats, u64),
) -> Result<Adapted> {
    // A policy that learns again plays its features unclipped (`program.clip_to_seen`): its
    // rollouts reach states beyond the range it was trained on. A program plays and learns at
    // the hardness it comes with: Reptile's inner runs at their meta-iteration's share of
    // `program.crisp_ramp`, few-shot adaptation as its run trained (`program.conditions`).
    let mut actor = actor.clone();
    if let Some(program) = actor.program_mut() {
        program.set_input_clip(None);
    }
    let mut learner = Ppo::new(actor, critic.clone(), env, ppo.clone(), seed, steps)?;
    learner.set_obs_normalizer(obs_norm);
    while learner.steps_done() < steps {
        let r = learner.collect();
        bilevel_update(&mut learner)?;
        on_update(&r, learner.cfg.buffer_size as u64);
    }
    Ok(Adapted {
        steps: learner.steps_done(),
        seen: learner.seen().clone(),
        obs_norm: learner.obs_normalizer().cloned(),
        actor: learner.actor,
        critic: learner.critic,
    })
}

/// What one meta-iteration did.
#[derive(Clone, Debug)]
pub struct Iteration {
    pub index: usize,
    /// What the inner run trained on: one variant (`stacking:3`) or the mixture (`stacking:1-4`).
    pub variant: String,
    /// Environment steps of all meta-iterations so far.
    pub steps: u64,
    pub meta_lr: f64,
    /// The inner run's last rollout.
    pub last_rollout: RolloutStats,
    /// Set on the iteration where the program was extracted: its depth and the architecture
    /// distribution v it was chosen from.
    pub extracted: Option<(usize, Vec<f32>)>,
}

/// The JSON part of a Reptile run's state between meta-iterations (θ and the outer Adam's
/// moments are arrays).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReptileState {
    /// The next meta-iteration.
    pub next: usize,
    pub done_steps: u64,
    pub rng: ChaCha8Rng,
    /// The actor's shape now (the search graph, or the extracted program).
    pub policy: PolicySpec,
    pub meta_steps: i32,
    /// The observation statistics shared by the inner runs (`ppo.normalize_obs`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obs_norm: Option<ObsNormalizer>,
}

/// Reptile over training variants, one meta-iteration at a time.
pub struct Reptile {
    pub actor: AnyActor,
    pub critic: Critic,
    variants: Vec<EnvSpec>,
    seed: u64,
    ppo: PpoConfig,
    rcfg: ReptileConfig,
    /// Environment steps of each inner run (at least one buffer).
    inner: u64,
    /// The steps the run was given (it trains whole buffers: see `budget_note`).
    total_steps: u64,
    theta: Vec<f32>,
    meta: MetaOptimizer,
    rng: ChaCha8Rng,
    /// How the extracted program's conditions harden (`conditions`, `crisp_ramp`).
    program: ProgramConfig,
    next: usize,
    done_steps: u64,
    /// The meta-iteration that extracts the program (programs only).
    search_until: Option<usize>,
    search_distribution: Option<Vec<f32>>,
    /// Every feature's range over the observations of every inner run.
    seen: SeenFeatures,
    /// `ppo.normalize_obs`: one set of statistics over every inner run, in order, so that θ
    /// reads one normalisation throughout (a fresh one per inner run would change what θ's
    /// weights mean from task to task).
    obs_norm: Option<ObsNormalizer>,
}

impl Reptile {
    /// Reptile from `actor` and `critic` (θ's start: fresh, or a checkpoint's) for `steps`
    /// environment steps in all over `variants`, from `seed`; a search graph searches for the
    /// first `program.search_fraction` of the meta-iterations (SPEC §3.2: half), and the program
    /// it gives trains with `program.conditions`.
    #[allow(clippy::too_many_arguments)] // each is a distinct input of the run
    pub fn new(
        actor: AnyActor,
        critic: Critic,
        variants: &[EnvSpec],
        steps: u64,
        seed: u64,
        ppo: &PpoConfig,
        rcfg: &ReptileConfig,
        program: &ProgramConfig,
    ) -> Result<Self> {
        anyhow::ensure!(!variants.is_empty(), "Reptile needs at least one training variant");
        let n = rcfg.meta_iterations;
        let search_until = searching(&actor).then(|| (n as f64 * program.search_fraction).ceil() as usize);
        let theta = theta(&actor, &critic);
        Ok(Self {
            meta: MetaOptimizer::new(theta.len(), rcfg.outer, conditions(&actor, rcfg)),
            theta,
            actor,
            critic,
            variants: variants.to_vec(),
            seed,
            ppo: ppo.clone(),
            rcfg: rcfg.clone(),
            inner: (steps / (n * rcfg.inner_runs) as u64).max(ppo.buffer_size as u64),
            total_steps: steps,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x0E7A_11CE),
            program: program.clone(),
            next: 0,
            done_steps: 0,
            search_until,
            search_distribution: None,
            seen: SeenFeatures::new(variants[0].make_obs_dim()),
            obs_norm: ppo
                .normalize_obs
                .then(|| ObsNormalizer::new(variants[0].make_obs_dim())),
        })
    }

    /// The observation statistics θ reads its features by, when it normalises.
    pub fn obs_normalizer(&self) -> Option<&ObsNormalizer> {
        self.obs_norm.as_ref()
    }

    pub fn finished(&self) -> bool {
        self.next >= self.rcfg.meta_iterations
    }

    /// Environment steps of all meta-iterations so far.
    pub fn steps_done(&self) -> u64 {
        self.done_steps
    }

    /// Every feature's range over the observations of every inner run so far.
    pub fn seen(&self) -> &SeenFeatures {
        &self.seen
    }

    /// v at extraction, once the program has been extracted.
    pub fn search_distribution(&self) -> Option<&[f32]> {
        self.search_distribution.as_deref()
    }

    /// One meta-iteration (extracting the program first where the search ends).
    pub fn meta_iteration(&mut self, on_update: impl FnMut(&RolloutStats, u64)) -> Result<Iteration> {
        let (it, n) = (self.next, self.rcfg.meta_iterations);
        let mut on_update = on_update;
        let mut extracted = None;
        if self.search_until == Some(it) && searching(&self.actor) {
            let e = extract(&self.actor, &mut self.rng)?;
            extracted = Some((e.depth, e.v.clone()));
            self.search_distribution = Some(e.v);
            self.actor = e.program;
            // A fresh critic for the extracted program.
            self.critic =
                crate::policy::critic(self.variants[0].make_obs_dim(), &self.ppo.hidden, &mut self.rng).into();
            self.theta = theta(&self.actor, &self.critic);
            self.meta = MetaOptimizer::new(self.theta.len(), self.rcfg.outer, conditions(&self.actor, &self.rcfg));
        }
        // The inner runs play and train the program as crisp as this meta-iteration's share of
        // the training after the search says (the last one: as `program.conditions` ends).
        let after = self.search_until.unwrap_or(0);
        let share = (it + 1).saturating_sub(after) as f64 / (n - after).max(1) as f64;
        self.actor.set_hardness(self.program.hardness(share));
        let mut last = RolloutStats::default();
        let mut tasks: Vec<String> = Vec::new();
        let mut sum: Option<Vec<f32>> = None;
        for run in 0..self.rcfg.inner_runs {
            let (env, task, v) = self.inner_env(it)?;
            // Run 0 keeps SPEC's seeds; run r > 0 takes episode indices past every meta-iteration's.
            let fast = adapt(
                &self.actor,
                &self.critic,
                env,
                &self.ppo,
                episode_seed(self.seed, v, (it + run * n) as u64),
                self.inner,
                self.obs_norm.take(),
                |r, s| {
                    last = r.clone();
                    on_update(r, s);
                },
            )?;
            self.done_steps += fast.steps;
            self.seen.merge(&fast.seen);
            self.obs_norm = fast.obs_norm;
            let fast = theta(&fast.actor, &fast.critic);
            // The first run's weights as they are (not 0 + f, which would turn −0 into +0).
            match &mut sum {
                None => sum = Some(fast),
                Some(sum) => sum.iter_mut().zip(&fast).for_each(|(m, f)| *m += f),
            }
            if !tasks.contains(&task) {
                tasks.push(task);
            }
        }
        // The mean of the fast weights (for one run, exactly its weights: x / 1 = x).
        let mut fast = sum.expect("inner_runs ≥ 1 (validated)");
        let runs = self.rcfg.inner_runs as f32;
        fast.iter_mut().for_each(|m| *m /= runs);
        let task = tasks.join("+");
        let lr = self.rcfg.meta_lr * (1.0 - it as f64 / n as f64);
        self.meta.step(&mut self.theta, &fast, lr);
        self.sharpen(it);
        self.prune(it);
        set_theta(&mut self.actor, &mut self.critic, &self.theta);
        self.hold_pruned(it);
        self.next += 1;
        Ok(Iteration {
            index: it,
            variant: task,
            steps: self.done_steps,
            meta_lr: lr,
            last_rollout: last,
            extracted,
        })
    }

    /// One inner run's environment, its label and its variant index for the episode seeds:
    /// the variant the curriculum picks for meta-iteration `it`, or the mixture of all of them.
    fn inner_env(&mut self, it: usize) -> Result<(AnyEnv, String, usize)> {
        Ok(match self.rcfg.inner_task {
            InnerTask::One => {
                let (n, k) = (self.rcfg.meta_iterations, self.variants.len());
                let v = variant_for(it, n, k, self.rcfg.curriculum_fraction, &mut self.rng);
                (self.variants[v].make(), self.variants[v].to_string(), v)
            }
            // One index past the variants' own, so its episode seeds are its own.
            InnerTask::Mixture => (
                make_training_env(&self.variants).map_err(anyhow::Error::msg)?,
                mixture_label(&self.variants),
                self.variants.len(),
            ),
        })
    }

    /// [`ReptileConfig::cond_sharpen`]'s share for meta-iteration `it`: after the search (or
    /// from the start for a program without one), multiply the condition read-outs in θ by
    /// sharpen^(1 / meta-iterations left after the search).
    fn sharpen(&mut self, it: usize) {
        let first = self.search_until.unwrap_or(0);
        if self.rcfg.cond_sharpen == 1.0 || it < first || self.actor.program().is_none() {
            return;
        }
        let share = self
            .rcfg
            .cond_sharpen
            .powf(1.0 / (self.rcfg.meta_iterations - first) as f64) as f32;
        for r in condition_readouts(&self.actor) {
            self.theta[r].iter_mut().for_each(|x| *x *= share);
        }
    }

    /// [`ReptileConfig::prune_terms`] after meta-iteration `it`'s outer step: θ keeps the
    /// schedule's count of the program's terms, the largest by |w| times the range of their
    /// feature (observation-normalised units, which θ reads), the others set to 0. The count
    /// only falls, and a pruned term stays pruned.
    fn prune(&mut self, it: usize) {
        let first = self.search_until.unwrap_or(0);
        let Some(program) = self
            .actor
            .program()
            .filter(|_| self.rcfg.prune_terms > 0 && it >= first)
        else {
            return;
        };
        let slots = program.term_slots();
        let left = (self.rcfg.meta_iterations - first) as f64;
        let (from, until) = (self.rcfg.prune_from * left, self.rcfg.prune_until * left);
        let keep = pruned_count(
            slots.len(),
            self.rcfg.prune_terms,
            ((it + 1 - first) as f64 - from) / (until - from),
        );
        let std: Vec<f64> = match &self.obs_norm {
            Some(norm) => norm.std().collect(),
            None => vec![1.0; program.obs_dim()],
        };
        let range = |f: usize| ((self.seen.hi[f] - self.seen.lo[f]).max(0.0) as f64 / std[f]) as f32;
        let held = |j: usize| program.pruned().is_some_and(|p| p[j]);
        let mut scored: Vec<(f32, usize)> = Vec::with_capacity(slots.len());
        for &(j, f) in &slots {
            if held(j) {
                // Pruned before: back to 0, where an outer optimiser's momentum may have moved it.
                self.theta[j] = 0.0;
            } else {
                scored.push((self.theta[j].abs() * range(f), j));
            }
        }
        // Largest first; equal scores in parameter order, so the choice is deterministic.
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        for &(_, j) in scored.iter().skip(keep) {
            self.theta[j] = 0.0;
        }
    }

    /// Hold the terms [`prune`](Self::prune) set to 0 after meta-iteration `it` (those of θ at
    /// 0) at 0 in the next inner runs.
    fn hold_pruned(&mut self, it: usize) {
        let first = self.search_until.unwrap_or(0);
        if self.rcfg.prune_terms == 0 || it < first {
            return;
        }
        if let Some(program) = self.actor.program_mut() {
            let mut pruned = vec![false; program.params().len()];
            for (j, _) in program.term_slots() {
                pruned[j] = self.theta[j] == 0.0;
            }
            program.set_pruned(Some(pruned));
        }
    }

    /// The state between meta-iterations: the JSON part and the arrays (`theta`, `meta.m`,
    /// `meta.v`, and `search_v` once extracted).
    pub fn snapshot(&self) -> (ReptileState, Arrays) {
        let mut arrays = Arrays::new();
        arrays.insert("theta".into(), self.theta.clone());
        arrays.insert("meta.m".into(), self.meta.adam.m().to_vec());
        arrays.insert("meta.v".into(), self.meta.adam.v().to_vec());
        if let Some(v) = &self.search_distribution {
            arrays.insert("search_v".into(), v.clone());
        }
        arrays.insert("seen.lo".into(), self.seen.lo.clone());
        arrays.insert("seen.hi".into(), self.seen.hi.clone());
        let state = ReptileState {
            next: self.next,
            done_steps: self.done_steps,
            rng: self.rng.clone(),
            policy: self.actor.spec(),
            meta_steps: self.meta.adam.t(),
            obs_norm: self.obs_norm.clone(),
        };
        (state, arrays)
    }

    /// Continue from a [`snapshot`](Self::snapshot) of a run with the same configuration.
    pub fn restore(&mut self, state: &ReptileState, arrays: &Arrays) -> Result<()> {
        // The counts first: a state from another run, or edited, is refused before it is used.
        let n = self.rcfg.meta_iterations;
        anyhow::ensure!(
            state.next <= n,
            "saved Reptile state is at meta-iteration {}, past the run's {n}",
            state.next
        );
        let per_run = self.inner.div_ceil(self.ppo.buffer_size as u64) * self.ppo.buffer_size as u64;
        let steps = state.next as u64 * self.rcfg.inner_runs as u64 * per_run;
        anyhow::ensure!(
            state.done_steps == steps,
            "saved Reptile state has {} steps done after {} meta-iterations, which make {steps}",
            state.done_steps,
            state.next
        );
        anyhow::ensure!(
            (0..=state.next as i64).contains(&i64::from(state.meta_steps)),
            "saved Reptile state has {} outer steps after {} meta-iterations",
            state.meta_steps,
            state.next
        );
        if state.policy != self.actor.spec() {
            // Saved after the extraction: rebuild the extracted program's shape.
            let env = self.variants[0].make();
            let (actor, critic) = rebuild_extracted(&state.policy, &env, &self.ppo.hidden, &self.actor)?;
            self.actor = actor;
            self.critic = critic;
        }
        let len = theta(&self.actor, &self.critic).len();
        let get = |name: &str| -> Result<&[f32]> {
            match arrays.get(name) {
                Some(v) if v.len() == len => Ok(v),
                _ => anyhow::bail!("saved Reptile state '{name}' is missing or of the wrong length"),
            }
        };
        self.theta = get("theta")?.to_vec();
        self.meta = MetaOptimizer::new(len, self.rcfg.outer, conditions(&self.actor, &self.rcfg));
        self.meta
            .adam
            .set_state(get("meta.m")?, get("meta.v")?, state.meta_steps);
        set_theta(&mut self.actor, &mut self.critic, &self.theta);
        self.next = state.next;
        if let Some(last) = self.next.checked_sub(1) {
            // As the outer step before the snapshot left them.
            self.hold_pruned(last);
        }
        self.done_steps = state.done_steps;
        self.rng = state.rng.clone();
        anyhow::ensure!(
            state.obs_norm.is_some() == self.obs_norm.is_some(),
            "saved Reptile state and configuration disagree on ppo.normalize_obs"
        );
        self.obs_norm = state.obs_norm.clone();
        self.search_distribution = arrays.get("search_v").cloned();
        let d = self.seen.lo.len();
        match (arrays.get("seen.lo"), arrays.get("seen.hi")) {
            (Some(lo), Some(hi)) if lo.len() == d && hi.len() == d => {
                self.seen = SeenFeatures {
                    lo: lo.clone(),
                    hi: hi.clone(),
                }
            }
            _ => anyhow::bail!("saved Reptile state lacks the features' ranges"),
        }
        Ok(())
    }
}

pub const META_HEADER: &str = "meta_iteration,steps,variant,episodes,mean_return,mean_length,success_rate,meta_lr,extracted_depth,depth_distribution";

impl Reptile {
    /// The first meta-iteration after the search (for an MLP, which has none, the second
    /// half's first), or with [`ReptileConfig::prune_terms`] the one that completes the
    /// pruning: where model selection starts scoring θ, so that it keeps a pruned program.
    pub fn after_search(&self) -> usize {
        let Some(first) = self.search_until else {
            return self.rcfg.meta_iterations.div_ceil(2);
        };
        if self.rcfg.prune_terms == 0 {
            return first;
        }
        let span = ((self.rcfg.meta_iterations - first) as f64 * self.rcfg.prune_until).ceil() as usize;
        (first + span.max(1) - 1).min(self.rcfg.meta_iterations - 1)
    }
}

impl Learner for Reptile {
    fn metrics_header(&self) -> &'static str {
        META_HEADER
    }
    fn timing_header(&self) -> &'static str {
        "meta_iteration,steps,seconds,steps_per_s"
    }

    fn step(&mut self, progress: &mut dyn FnMut(u64)) -> Result<Step> {
        let it = self.meta_iteration(|_, s| progress(s))?;
        if !self.actor.params().values().iter().all(|x| x.is_finite()) {
            anyhow::bail!(
                "training diverged at meta-iteration {} (non-finite parameters): lower the learning rates",
                it.index
            );
        }
        let r = &it.last_rollout;
        let depth = it.extracted.as_ref().map_or(String::new(), |(d, _)| d.to_string());
        let metrics = format!(
            "{},{},{},{},{},{},{},{},{depth},{}",
            it.index,
            it.steps,
            it.variant,
            r.episodes,
            r.mean_return,
            r.mean_length,
            r.success_rate(),
            it.meta_lr,
            format_distribution(&self.actor)
        );
        Ok(Step {
            metrics,
            timing: String::new(),
            message: format!("meta-it {} on {}: return {:.1}", it.index, it.variant, r.mean_return),
            notice: it.extracted.as_ref().map(|(depth, _)| {
                format!(
                    "search done after {} meta-iterations: extracted the depth-{depth} program",
                    it.index
                )
            }),
            mean_return: (r.episodes > 0).then_some(r.mean_return),
        })
    }

    fn finished(&self) -> bool {
        Reptile::finished(self)
    }
    fn units_done(&self) -> usize {
        self.next
    }
    fn steps_done(&self) -> u64 {
        self.done_steps
    }
    fn snapshot(&self) -> (LearnerState, Arrays) {
        let (state, arrays) = Reptile::snapshot(self);
        (LearnerState::Reptile(state), arrays)
    }
    fn restore(&mut self, state: &LearnerState, arrays: &Arrays) -> Result<()> {
        let LearnerState::Reptile(state) = state else {
            anyhow::bail!("the saved state is not a Reptile run's");
        };
        Reptile::restore(self, state, arrays)
    }
    fn policy(&self) -> (&AnyActor, &Critic) {
        (&self.actor, &self.critic)
    }
    fn policy_mut(&mut self) -> (&mut AnyActor, &mut Critic) {
        (&mut self.actor, &mut self.critic)
    }
    fn budget_note(&self) -> Option<String> {
        let (n, runs, buffer) = (
            self.rcfg.meta_iterations as u64,
            self.rcfg.inner_runs as u64,
            self.ppo.buffer_size as u64,
        );
        let per_run = self.inner.div_ceil(buffer) * buffer;
        rounding_note(
            self.total_steps,
            n * runs * per_run,
            &format!(
                "{n} meta-iterations of {runs} inner run(s) of {} steps each, rounded up to whole \
                 {buffer}-step buffers ({per_run})",
                self.inner
            ),
        )
    }

    fn trained(&self) -> Trained {
        Trained {
            steps: self.done_steps,
            search_distribution: self.search_distribution.clone(),
            seen: self.seen.clone(),
            obs_norm: self.obs_norm.clone(),
            summary: None,
        }
    }
}

/// The outer step of Reptile over a flat θ.
#[derive(Clone, Debug)]
pub struct MetaOptimizer {
    outer: Outer,
    adam: Adam,
    direction: Vec<f32>,
    /// Ranges of θ whose step is multiplied by a factor (the conditions, see [`conditions`]),
    /// and their values before the step.
    scaled: Option<(Vec<Range<usize>>, f32)>,
    before: Vec<f32>,
}

impl MetaOptimizer {
    pub fn new(len: usize, outer: Outer, scaled: Option<(Vec<Range<usize>>, f32)>) -> Self {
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
            scaled,
            before: Vec::new(),
        }
    }

    /// Move `theta` toward `fast` with learning rate `lr`.
    pub fn step(&mut self, theta: &mut [f32], fast: &[f32], lr: f64) {
        assert_eq!(theta.len(), fast.len(), "θ and θ_fast differ in length");
        for ((d, t), f) in self.direction.iter_mut().zip(theta.iter()).zip(fast) {
            *d = t - f;
        }
        if let Some((ranges, _)) = &self.scaled {
            self.before.clear();
            ranges
                .iter()
                .for_each(|r| self.before.extend_from_slice(&theta[r.clone()]));
        }
        match self.outer {
            Outer::Adam => self.adam.step(theta, &self.direction, lr),
            Outer::Sgd => theta
                .iter_mut()
                .zip(&self.direction)
                .for_each(|(t, d)| *t -= (lr as f32) * d),
        }
        // Neither optimiser's state depends on lr, so scaling the step scales lr exactly.
        if let Some((ranges, factor)) = &self.scaled {
            let before = ranges.iter().flat_map(|r| r.clone()).zip(&self.before);
            for (i, &b) in before {
                theta[i] = b + factor * (theta[i] - b);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::program::{CellKind, FeatureMasks, ProgramShape};
    use crate::policy::spec::build;
    use rand::SeedableRng;

    #[test]
    fn sgd_with_meta_lr_one_lands_on_fast_weights() {
        let mut m = MetaOptimizer::new(3, Outer::Sgd, None);
        let mut theta = [1.0f32, -2.0, 0.5];
        let fast = [1.5f32, -1.0, 0.25];
        m.step(&mut theta, &fast, 1.0);
        assert_eq!(theta, fast);
    }

    #[test]
    fn adam_moves_toward_fast_weights() {
        let mut m = MetaOptimizer::new(3, Outer::Adam, None);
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
    fn condition_scale_multiplies_only_their_step() {
        // Adam's first step is lr·sign(θ − θ_fast) per coordinate; coordinates 1..3 get 5·lr.
        let mut m = MetaOptimizer::new(4, Outer::Adam, Some((vec![1..2, 2..3], 5.0)));
        let mut theta = [1.0f32, -2.0, 0.5, 0.0];
        let fast = [1.5f32, -1.0, 0.25, -3.0];
        m.step(&mut theta, &fast, 0.02);
        let moved: Vec<f32> = theta.iter().zip([1.0f32, -2.0, 0.5, 0.0]).map(|(a, b)| a - b).collect();
        let want = [0.02, 0.1, -0.1, -0.02];
        assert!(moved.iter().zip(want).all(|(m, w)| (m - w).abs() < 1e-5), "{moved:?}");
    }

    #[test]
    fn conditions_are_the_cond_tensors_of_a_program() {
        let env = EnvSpec::parse("stacking:2").unwrap();
        let rcfg = ReptileConfig {
            cond_meta_lr_scale: 4.0,
            ..ReptileConfig::default()
        };
        let policy = PolicySpec::Program(crate::policy::program::ProgramShape::search(
            crate::policy::program::CellKind::Linear,
            6,
        ));
        let (actor, _) = build(&policy, &env.make(), &[64, 64], 0).unwrap();
        let (ranges, factor) = conditions(&actor, &rcfg).expect("a program has conditions");
        let p = actor.params();
        assert_eq!(factor, 4.0);
        assert_eq!(ranges, vec![p.range("cond.theta"), p.range("cond.bias")]);
        // The default, and an MLP, scale nothing.
        assert!(conditions(&actor, &ReptileConfig::default()).is_none());
        let (mlp, _) = build(&PolicySpec::mlp(&[64, 64]), &env.make(), &[64, 64], 0).unwrap();
        assert!(conditions(&mlp, &rcfg).is_none());
    }

    /// PPO with 64-step buffers and one epoch: inner runs of a few updates, for tests of the
    /// meta loop rather than of learning.
    fn tiny_ppo() -> PpoConfig {
        PpoConfig {
            buffer_size: 64,
            chunks: 2,
            chunks_per_minibatch: 1,
            epochs: 1,
            ..PpoConfig::default()
        }
    }

    #[test]
    fn the_pruning_schedule_falls_cubically_from_every_term_to_the_target() {
        assert_eq!(pruned_count(100, 10, 0.0), 100);
        // 10 + 90 · (1 − 0.5)³ = 21.25.
        assert_eq!(pruned_count(100, 10, 0.5), 21);
        assert_eq!(pruned_count(100, 10, 1.0), 10);
        assert_eq!(pruned_count(100, 10, 7.0), 10);
        assert_eq!(pruned_count(8, 10, 0.5), 8);
    }

    /// `reptile.prune_terms`: after each outer step the program keeps the schedule's count of
    /// terms, the largest by |w| · range, a pruned term stays at 0 through the inner runs (their
    /// Adam and the outer one), and a run resumed from a snapshot continues bit for bit.
    #[test]
    fn pruning_keeps_the_scheduled_count_of_the_largest_terms_and_resumes() {
        let rcfg = ReptileConfig {
            meta_iterations: 6,
            prune_terms: 12,
            prune_until: 0.5,
            ..ReptileConfig::default()
        };
        let (env, ppo) = (EnvSpec::parse("stacking:2").unwrap(), tiny_ppo());
        let mut r = pruned_run(3, &rcfg);
        let slots = r.actor.program().unwrap().term_slots();
        let nonzero = |r: &Reptile| -> Vec<usize> {
            let p = r.actor.params().to_flat();
            slots.iter().map(|&(j, _)| j).filter(|&j| p[j] != 0.0).collect()
        };
        let mut kept: Vec<Vec<usize>> = Vec::new();
        let mut resumed = None;
        for it in 0..6 {
            r.meta_iteration(|_, _| {}).unwrap();
            let now = nonzero(&r);
            // Progress (it + 1) / 3 of the schedule: every later step keeps 12.
            assert_eq!(
                now.len(),
                pruned_count(slots.len(), 12, (it + 1) as f64 / 3.0),
                "after {it}"
            );
            if let Some(before) = kept.last() {
                assert!(
                    now.iter().all(|j| before.contains(j)),
                    "a pruned term came back after {it}"
                );
            }
            kept.push(now);
            if it == 2 {
                resumed = Some(r.snapshot());
            }
        }
        // An inner run holds the pruned terms at 0 and trains the others.
        let pruned = r.actor.program().unwrap().pruned().expect("pruned").to_vec();
        assert_eq!(pruned.iter().filter(|&&x| x).count(), slots.len() - 12);
        let fast = adapt(&r.actor, &r.critic, env.make(), &ppo, 9, 128, None, |_, _| {}).unwrap();
        let (before, after) = (r.actor.params().to_flat(), fast.actor.params().to_flat());
        for &(j, _) in &slots {
            assert_eq!(after[j] == 0.0, pruned[j], "term {j}");
        }
        assert!(
            slots.iter().any(|&(j, _)| !pruned[j] && after[j] != before[j]),
            "the kept terms train"
        );
        let (state, arrays) = resumed.unwrap();
        let mut again = pruned_run(3, &rcfg);
        again.restore(&state, &arrays).unwrap();
        for _ in 3..6 {
            again.meta_iteration(|_, _| {}).unwrap();
        }
        assert_eq!(again.theta, r.theta, "resumed bit for bit");
    }

    /// A linear program of fixed depth `depth` (no search: the pruning starts at once) on
    /// Stacking-2 with tiny inner runs, one 64-step buffer per meta-iteration.
    fn pruned_run(depth: usize, rcfg: &ReptileConfig) -> Reptile {
        let env = EnvSpec::parse("stacking:2").unwrap();
        let ppo = tiny_ppo();
        let policy = PolicySpec::Program(ProgramShape {
            cells: CellKind::Linear,
            depths: vec![depth],
            leaf: Default::default(),
        });
        let (actor, critic) = build(&policy, &env.make(), &ppo.hidden, 5).unwrap();
        let steps = rcfg.meta_iterations as u64 * 64;
        Reptile::new(actor, critic, &[env], steps, 5, &ppo, rcfg, &ProgramConfig::default()).unwrap()
    }

    /// The pruning's settings at their defaults stay out of config.toml, so a run trained
    /// before they existed keeps its settings hash (`metaprl program` refuses a changed one).
    #[test]
    fn the_pruning_settings_at_their_defaults_stay_out_of_the_config() {
        let text = toml::to_string(&ReptileConfig::default()).unwrap();
        assert!(!text.contains("prune"), "{text}");
        let on = ReptileConfig {
            prune_terms: 40,
            prune_from: 0.25,
            prune_until: 0.75,
            ..ReptileConfig::default()
        };
        let text = toml::to_string(&on).unwrap();
        assert_eq!(toml::from_str::<ReptileConfig>(&text).unwrap(), on);
        assert!(
            text.contains("prune_terms = 40") && text.contains("prune_from = 0.25"),
            "{text}"
        );
    }

    /// With `prune_from`, every term trains until the pruning starts there.
    #[test]
    fn pruning_waits_for_prune_from() {
        let rcfg = ReptileConfig {
            meta_iterations: 6,
            prune_terms: 12,
            prune_from: 0.5,
            prune_until: 1.0,
            ..ReptileConfig::default()
        };
        let mut r = pruned_run(3, &rcfg);
        let slots = r.actor.program().unwrap().term_slots();
        let mut counts = Vec::new();
        for _ in 0..6 {
            r.meta_iteration(|_, _| {}).unwrap();
            let p = r.actor.params().to_flat();
            counts.push(slots.iter().filter(|&&(j, _)| p[j] != 0.0).count());
        }
        let n = slots.len();
        // Meta-iterations 0–2 keep every term; 3–5 are 1/3, 2/3 and all of the schedule.
        let want: Vec<usize> = [0.0, 0.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0]
            .iter()
            .map(|&p| pruned_count(n, 12, p))
            .collect();
        assert_eq!(counts, want);
        assert_eq!(counts[2], n);
    }

    /// Model selection scores θ from the meta-iteration that completes the pruning on.
    #[test]
    fn selection_starts_where_the_pruning_ends() {
        let env = EnvSpec::parse("stacking:2").unwrap();
        let ppo = tiny_ppo();
        let policy = PolicySpec::Program(ProgramShape::search(CellKind::Linear, 4));
        let from = |prune_terms: usize, prune_until: f64| {
            let rcfg = ReptileConfig {
                meta_iterations: 8,
                prune_terms,
                prune_until,
                ..ReptileConfig::default()
            };
            let (actor, critic) = build(&policy, &env.make(), &ppo.hidden, 5).unwrap();
            let r = Reptile::new(actor, critic, &[env], 8 * 64, 5, &ppo, &rcfg, &ProgramConfig::default()).unwrap();
            r.after_search()
        };
        // The search takes meta-iterations 0–3; pruning over half of the 4 left ends after 5.
        assert_eq!(from(0, 0.5), 4);
        assert_eq!(from(10, 0.5), 5);
        assert_eq!(from(10, 1.0), 7);
    }

    /// The terms kept are the largest by |w| times their feature's range in training: a large
    /// weight on a feature that never varied goes first.
    #[test]
    fn pruning_scores_a_term_by_its_weight_times_its_features_range() {
        let rcfg = ReptileConfig {
            meta_iterations: 2,
            prune_terms: 3,
            prune_until: 0.5,
            ..ReptileConfig::default()
        };
        let mut r = pruned_run(2, &rcfg);
        let slots = r.actor.program().unwrap().term_slots();
        let d = r.seen.lo.len();
        // Feature f ranges over [0, f]: feature 0 never varied.
        r.seen = SeenFeatures {
            lo: vec![0.0; d],
            hi: (0..d).map(|f| f as f32).collect(),
        };
        r.theta.iter_mut().for_each(|x| *x = 0.01);
        let (big_on_constant, a, b, c) = (slots[0], slots[1], slots[2], slots[3]);
        assert_eq!(big_on_constant.1, 0);
        r.theta[big_on_constant.0] = 100.0;
        // Scores: a 5 · range(a), b and c smaller weights on features of wider range.
        r.theta[a.0] = 5.0;
        r.theta[b.0] = -4.0;
        r.theta[c.0] = 3.0;
        r.prune(1);
        let kept: Vec<usize> = slots.iter().map(|&(j, _)| j).filter(|&j| r.theta[j] != 0.0).collect();
        assert_eq!(kept, vec![a.0, b.0, c.0]);
    }

    /// θ's condition read-outs and the rest of the actor's parameters after `steps` of a
    /// 4-meta-iteration run with meta_lr 0 (so only the sharpening moves θ).
    fn after_run(depths: Vec<usize>, cells: CellKind, sharpen: f64, steps: usize) -> (Vec<f32>, Vec<f32>) {
        let env = EnvSpec::parse("stacking:2").unwrap();
        let ppo = tiny_ppo();
        let rcfg = ReptileConfig {
            meta_iterations: 4,
            meta_lr: 0.0,
            cond_sharpen: sharpen,
            ..ReptileConfig::default()
        };
        let policy = PolicySpec::Program(ProgramShape {
            cells,
            depths,
            leaf: Default::default(),
        });
        let (actor, critic) = build(&policy, &env.make(), &ppo.hidden, 3).unwrap();
        let mut r = Reptile::new(actor, critic, &[env], 4 * 64, 3, &ppo, &rcfg, &ProgramConfig::default()).unwrap();
        for _ in 0..steps {
            r.meta_iteration(|_, _| {}).unwrap();
        }
        let readouts = condition_readouts(&r.actor);
        let inside = |i: usize| readouts.iter().any(|x| x.contains(&i));
        let (mut cond, mut rest) = (Vec::new(), Vec::new());
        for (i, &x) in r.actor.params().to_flat().iter().enumerate() {
            if inside(i) { cond.push(x) } else { rest.push(x) }
        }
        (cond, rest)
    }

    /// `program.conditions = crisp` with `crisp_ramp = 1`: the search is soft, the extracted
    /// program's inner runs harden it step by step (hardness = the share of the meta-iterations
    /// after the search done), and the last one trains it crisp, as it then plays.
    #[test]
    fn crisp_conditions_harden_over_the_meta_iterations_after_the_search() {
        use crate::policy::program::Conditions;
        let env = EnvSpec::parse("stacking:2").unwrap();
        let ppo = tiny_ppo();
        let rcfg = ReptileConfig {
            meta_iterations: 6,
            ..ReptileConfig::default()
        };
        let program = ProgramConfig {
            conditions: Conditions::Crisp,
            crisp_ramp: 1.0,
            ..ProgramConfig::default()
        };
        let policy = PolicySpec::Program(ProgramShape::search(CellKind::Linear, 4));
        let (actor, critic) = build(&policy, &env.make(), &ppo.hidden, 3).unwrap();
        let mut r = Reptile::new(actor, critic, &[env], 6 * 64, 3, &ppo, &rcfg, &program).unwrap();
        let mut hardness = Vec::new();
        for _ in 0..6 {
            r.meta_iteration(|_, _| {}).unwrap();
            hardness.push(r.actor.program().unwrap().hardness());
        }
        assert_eq!(hardness, [0.0, 0.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0]);
        assert!(r.actor.program().unwrap().is_crisp());
        // The inner runs train at that hardness: a program of depth 3 (two conditions; the
        // search above extracts depth 1) meta-trained crisp ends on other weights than soft (it
        // did not, when `adapt` made every program soft).
        let fixed = PolicySpec::Program(ProgramShape {
            cells: CellKind::Linear,
            depths: vec![3],
            leaf: Default::default(),
        });
        let trained = |program: &ProgramConfig| {
            let (actor, critic) = build(&fixed, &env.make(), &ppo.hidden, 3).unwrap();
            let mut run = Reptile::new(actor, critic, &[env], 2 * 64, 3, &ppo, &rcfg, program).unwrap();
            run.meta_iteration(|_, _| {}).unwrap();
            run.actor.params().to_flat()
        };
        assert_ne!(trained(&ProgramConfig::default()), trained(&program));
        // And `adapt` keeps the hardness it is given.
        let mut half = r.actor.clone();
        half.set_hardness(0.5);
        let fast = adapt(&half, &r.critic, env.make(), &ppo, 7, 64, None, |_, _| {}).unwrap();
        assert_eq!(fast.actor.program().unwrap().hardness(), 0.5);
        let soft = ProgramConfig::default();
        assert_eq!((soft.hardness(0.0), soft.hardness(1.0)), (0.0, 0.0));
        let at_once = ProgramConfig {
            crisp_ramp: 0.0,
            ..program.clone()
        };
        assert_eq!((at_once.hardness(0.0), program.hardness(0.5)), (1.0, 0.5));
    }

    /// `program.cond_features` and `leaf_features`: through the search, the extraction and the
    /// program's meta-training, the conditions' input weights on features other than the
    /// gripper's, and the leaves' on the piles and the gripper's column, stay exactly 0 while
    /// the others train.
    #[test]
    fn feature_masks_keep_conditions_and_leaves_on_their_features() {
        let env = EnvSpec::parse("stacking:2").unwrap();
        let ppo = tiny_ppo();
        let rcfg = ReptileConfig {
            meta_iterations: 4,
            ..ReptileConfig::default()
        };
        let d = 35;
        let gripper = |i: usize| i % d >= 33;
        let leaf_reads = |i: usize| i % d < 25 || i % d == 33;
        for (cells, cond) in [(CellKind::Linear, "cond.theta"), (CellKind::Gru, "cond.gru.w_ih")] {
            let policy = PolicySpec::Program(ProgramShape::search(cells, 6));
            let (mut actor, critic) = build(&policy, &env.make(), &ppo.hidden, 3).unwrap();
            let mask: Vec<bool> = (0..d).map(gripper).collect();
            let program = actor.program_mut().unwrap();
            program.set_features(FeatureMasks {
                cond: Some(mask),
                leaf: Some((0..d).map(leaf_reads).collect()),
            });
            // Stop logits far below continue's: the search extracts the deepest program.
            program
                .params_mut()
                .get_mut("arch.logits")
                .chunks_mut(2)
                .for_each(|l| l.copy_from_slice(&[-5.0, 5.0]));
            let start = actor.params().get(cond).to_vec();
            let mut r = Reptile::new(actor, critic, &[env], 4 * 64, 3, &ppo, &rcfg, &ProgramConfig::default()).unwrap();
            let check = |r: &Reptile, what: &str, start: Option<&[f32]>| {
                let w = r.actor.params().get(cond);
                assert!(!w.is_empty() && w.len().is_multiple_of(d), "{cells:?} {what}");
                for (i, &x) in w.iter().enumerate() {
                    assert_eq!(x == 0.0, !gripper(i), "{cells:?} {what}: {cond}[{i}] = {x}");
                }
                for leaves in ["then.weight", "else.weight"] {
                    for (i, &x) in r.actor.params().get(leaves).iter().enumerate() {
                        assert_eq!(x == 0.0, !leaf_reads(i), "{cells:?} {what}: {leaves}[{i}] = {x}");
                    }
                }
                if let Some(s) = start {
                    assert!(
                        w.iter().zip(s).any(|(a, b)| a != b),
                        "{cells:?} {what}: the gripper's weights train"
                    );
                }
            };
            r.meta_iteration(|_, _| {}).unwrap();
            check(&r, "searching", Some(&start));
            r.meta_iteration(|_, _| {}).unwrap();
            r.meta_iteration(|_, _| {}).unwrap();
            assert!(!r.actor.is_search(), "{cells:?}: extracted");
            let extracted = r.actor.params().get(cond).to_vec();
            r.meta_iteration(|_, _| {}).unwrap();
            check(&r, "extracted", Some(&extracted));
            let leaves = r.actor.params().get("else.weight");
            assert!(
                leaves.chunks(d).any(|row| row[..25].iter().any(|w| w.abs() > 0.02)),
                "{cells:?}: the leaves read the table"
            );
        }
    }

    #[test]
    fn sharpening_multiplies_the_condition_readouts_by_its_factor() {
        // A program without a search: four shares of 8^(1/4) make 8 in all.
        for cells in [CellKind::Linear, CellKind::Gru] {
            let (plain, plain_rest) = after_run(vec![4], cells, 1.0, 4);
            let (sharp, sharp_rest) = after_run(vec![4], cells, 8.0, 4);
            assert!(
                plain.iter().filter(|x| x.abs() > 0.1).count() >= 3,
                "{cells:?}: read-outs near 0"
            );
            for (p, s) in plain.iter().zip(&sharp) {
                assert!(
                    (s - 8.0 * p).abs() <= 1e-5 * p.abs().max(1.0),
                    "{cells:?}: {s} against 8·{p}"
                );
            }
            assert_eq!(plain_rest, sharp_rest, "{cells:?}: only the read-outs change");
        }
    }

    #[test]
    fn sharpening_waits_for_the_end_of_the_search() {
        // The search graph's 4 meta-iterations search for 2: θ is untouched until then.
        let search = || ProgramShape::search(CellKind::Linear, 6).depths;
        assert_eq!(
            after_run(search(), CellKind::Linear, 1.0, 2),
            after_run(search(), CellKind::Linear, 8.0, 2)
        );
    }

    #[test]
    fn condition_readouts_are_the_logits_linear_parameters() {
        let env = EnvSpec::parse("stacking:2").unwrap();
        let names = |cells| {
            let policy = PolicySpec::Program(ProgramShape::search(cells, 6));
            let (actor, _) = build(&policy, &env.make(), &[64, 64], 0).unwrap();
            let p = actor.params();
            condition_readouts(&actor)
                .into_iter()
                .map(|r| p.views().iter().find(|v| v.range() == r).unwrap().name.clone())
                .collect::<Vec<_>>()
        };
        assert_eq!(names(CellKind::Linear), ["cond.theta", "cond.bias"]);
        assert_eq!(names(CellKind::Gru), ["cond.read.a", "cond.read.b"]);
        let (mlp, _) = build(&PolicySpec::mlp(&[64, 64]), &env.make(), &[64, 64], 0).unwrap();
        assert!(condition_readouts(&mlp).is_empty());
    }

    #[test]
    fn a_mixture_inner_task_trains_on_every_variant_at_once() {
        let variants = crate::env::parse_variants("stacking:1-3:route-nested").unwrap();
        let ppo = tiny_ppo();
        // SGD with ε = 1 at the first meta-iteration: θ becomes the inner run's weights.
        let rcfg = ReptileConfig {
            meta_iterations: 2,
            meta_lr: 1.0,
            outer: Outer::Sgd,
            inner_task: InnerTask::Mixture,
            ..ReptileConfig::default()
        };
        let (actor, critic) = build(&PolicySpec::mlp(&[8]), &variants[0].make(), &[8], 5).unwrap();
        // Inner runs of 1,024 steps: more than two episodes at the 500-step limit.
        let inner = 1024;
        let mut r = Reptile::new(
            actor.clone(),
            critic.clone(),
            &variants,
            2 * inner,
            5,
            &ppo,
            &rcfg,
            &ProgramConfig::default(),
        )
        .unwrap();
        let it = r.meta_iteration(|_, _| {}).unwrap();
        assert_eq!(it.variant, "stacking:1-3:route-nested");
        let run = |env| {
            let fast = adapt(
                &actor,
                &critic,
                env,
                &ppo,
                episode_seed(5, 3, 0),
                inner,
                None,
                |_, _| {},
            )
            .unwrap();
            theta(&fast.actor, &fast.critic)
        };
        // θ − 1·(θ − θ_fast) rounds twice in f32: equal to θ_fast within an ulp or so.
        let near = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-6 * y.abs().max(1.0));
        assert!(near(&r.theta, &run(make_training_env(&variants).unwrap())));
        // The same inner run on any one variant alone ends elsewhere.
        for v in &variants {
            assert!(!near(&r.theta, &run(v.make())), "the mixture is not {v} alone");
        }
        assert_eq!(mixture_label(&variants[..1]), "stacking:1:route-nested");
        let scattered = [variants[0], variants[2]];
        assert_eq!(
            mixture_label(&scattered),
            "stacking:1:route-nested+stacking:3:route-nested"
        );
    }

    #[test]
    fn batched_inner_runs_average_their_fast_weights() {
        let variants = crate::env::parse_variants("stacking:1-2:route-nested").unwrap();
        let ppo = tiny_ppo();
        let (actor, critic) = build(&PolicySpec::mlp(&[8]), &variants[0].make(), &[8], 3).unwrap();
        let rcfg = ReptileConfig {
            meta_iterations: 2,
            meta_lr: 1.0,
            outer: Outer::Sgd,
            inner_task: InnerTask::Mixture,
            inner_runs: 2,
            ..ReptileConfig::default()
        };
        // 4,096 steps over 2 meta-iterations of 2 inner runs: 1,024 steps each.
        let inner = 1024;
        let mut r = Reptile::new(
            actor.clone(),
            critic.clone(),
            &variants,
            4 * inner,
            3,
            &ppo,
            &rcfg,
            &ProgramConfig::default(),
        )
        .unwrap();
        let it = r.meta_iteration(|_, _| {}).unwrap();
        assert_eq!(it.variant, "stacking:1-2:route-nested");
        assert_eq!(it.steps, 2 * inner);
        // Run 0 on SPEC's seeds for meta-iteration 0, run 1 on those of index 0 + 1·2.
        let run = |episode: u64| {
            let env = make_training_env(&variants).unwrap();
            let fast = adapt(
                &actor,
                &critic,
                env,
                &ppo,
                episode_seed(3, 2, episode),
                inner,
                None,
                |_, _| {},
            )
            .unwrap();
            theta(&fast.actor, &fast.critic)
        };
        let (a, b) = (run(0), run(2));
        let mean: Vec<f32> = a.iter().zip(&b).map(|(x, y)| (x + y) / 2.0).collect();
        let near = |x: &[f32], y: &[f32]| x.iter().zip(y).all(|(p, q)| (p - q).abs() <= 1e-6 * q.abs().max(1.0));
        assert!(
            !near(&a, &b),
            "the two inner runs must differ for the test to mean anything"
        );
        assert!(near(&r.theta, &mean), "θ is the mean of the two runs' fast weights");
        assert!(!near(&r.theta, &a) && !near(&r.theta, &b));
        // One inner run is SPEC's Reptile, bit for bit, at the same steps per inner run.
        let one = ReptileConfig {
            inner_runs: 1,
            ..rcfg.clone()
        };
        let mut r1 = Reptile::new(
            actor.clone(),
            critic.clone(),
            &variants,
            2 * inner,
            3,
            &ppo,
            &one,
            &ProgramConfig::default(),
        )
        .unwrap();
        r1.meta_iteration(|_, _| {}).unwrap();
        let sgd_on_a: Vec<f32> = sgd_step_to(&theta(&actor, &critic), &a);
        assert_eq!(r1.theta, sgd_on_a);
        let bad = ReptileConfig { inner_runs: 0, ..rcfg };
        assert!(bad.validate().unwrap_err().contains("inner_runs"));
    }

    /// θ − 1·(θ − fast) in f32, as the SGD outer step computes it.
    fn sgd_step_to(theta: &[f32], fast: &[f32]) -> Vec<f32> {
        theta.iter().zip(fast).map(|(t, f)| t - 1.0f32 * (t - f)).collect()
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
