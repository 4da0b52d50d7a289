//! PPO-Clip (Schulman et al. 2017) as SPEC §3.1 fixes it, read top to bottom like CleanRL.
//! Each implementation detail from Huang et al. (2022), "The 37 Implementation Details of
//! Proximal Policy Optimization", is named where it happens.

use std::ops::Range;

use anyhow::Result;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::loss::{LossInputs, ppo_loss};
use super::{ObsNormalizer, RewardScaler, RolloutBuffer, SeenFeatures};
use crate::env::{AnyEnv, Env, VecEnv, VecEnvState, for_policy};
use crate::experiment::interrupt::{Abandoned, interrupted};
use crate::nn::{Adam, AdamConfig, clip_grad_norm};
use crate::policy::{Actor, Critic, Sequences};

/// PPO's hyper-parameters (SPEC §3.1; the paper's values are the defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Steps collected per update: the rollout buffer (paper: 2048; the GRU method's 500 is a
    /// preset, as every per-method value: `metaprl presets`).
    #[arg(long, default_value_t = 2048, value_parser = crate::experiment::bounds::bounded(1, MAX_BUFFER))]
    pub buffer_size: usize,
    /// Steps per minibatch of a feed-forward policy (paper: 64).
    #[arg(long, default_value_t = 64, value_parser = crate::experiment::bounds::bounded(1, MAX_BUFFER))]
    pub minibatch_size: usize,
    /// Chunks the buffer is cut into for a recurrent policy, each replayed from the state stored
    /// at its start with backpropagation through time over it (SPEC: 16). As many as the buffer
    /// has steps: each step replayed from its stored state, no gradient through time.
    #[arg(long, default_value_t = 16, value_parser = crate::experiment::bounds::bounded(1, MAX_BUFFER))]
    pub chunks: usize,
    /// Chunks per minibatch for a recurrent policy (SPEC: 2).
    #[arg(long, default_value_t = 2, value_parser = crate::experiment::bounds::bounded(1, MAX_BUFFER))]
    pub chunks_per_minibatch: usize,
    /// Passes over the buffer per update (authors' code: 5).
    #[arg(long, default_value_t = 5, value_parser = crate::experiment::bounds::bounded(1, MAX_EPOCHS))]
    pub epochs: usize,
    /// Discount factor γ (paper: 0.99).
    #[arg(long, default_value_t = 0.99)]
    pub gamma: f64,
    /// GAE λ (SPEC: 0.95).
    #[arg(long, default_value_t = 0.95)]
    pub gae_lambda: f64,
    /// Clip range ε of the surrogate objective (paper: 0.2).
    #[arg(long, default_value_t = 0.2)]
    pub clip: f64,
    /// Entropy bonus coefficient (paper: 0.01).
    #[arg(long, default_value_t = 0.01)]
    pub ent_coef: f64,
    /// Sparsity penalty l1·Σ|w| on an extracted program's leaf and condition weights (not
    /// during the search, where it collapses v to depth 1), added to the actor's
    /// loss (0: off; the MLP has none). Not in the paper: a prior toward programs of few terms,
    /// like the reference programs (`metaprl reference`).
    #[arg(long, default_value_t = 0.0)]
    pub l1: f64,
    /// The conditions' share of the sparsity penalty: their input weights get l1 × this, the
    /// leaves l1 (1: one penalty on every printed weight; 0: the leaves alone). Not in the paper:
    /// a study knob for which half of a program the penalty must make sparse
    /// (`results/study/l1-split/`).
    #[arg(long, default_value_t = 1.0)]
    pub l1_cond_scale: f64,
    /// Apply the sparsity penalty to the search graph's cells too (while φ trains; never to
    /// W), not only to the extracted program. Off: in imitation on Stacking 1–4 a penalised
    /// search moved v to depth 1, a program with no condition (`results/study/l1/`).
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    pub l1_search: bool,
    /// Value-loss coefficient: the critic minimises vf_coef · mean (V − R)².
    #[arg(long, default_value_t = 0.5)]
    pub vf_coef: f64,
    /// Actor Adam learning rate (paper: 3e-4 for PPO).
    #[arg(long, default_value_t = 3e-4)]
    pub actor_lr: f64,
    /// Critic Adam learning rate (paper: 3e-4 for PPO).
    #[arg(long, default_value_t = 3e-4)]
    pub critic_lr: f64,
    /// Learning rate of a search graph's architecture weights W (its second optimiser group),
    /// as a multiple of actor_lr (SPEC §2.2 trains both with the actor's rate: 1).
    #[arg(long, default_value_t = 1.0)]
    pub arch_lr_scale: f64,
    /// Adam epsilon (SPEC: 1e-5).
    #[arg(long, default_value_t = 1e-5)]
    pub adam_eps: f64,
    /// Global gradient-norm clip, per network (paper: 0.5).
    #[arg(long, default_value_t = 0.5)]
    pub max_grad_norm: f64,
    /// Stop the epochs once the approximate KL of a minibatch exceeds this; 0 disables (paper: 0.03).
    #[arg(long, default_value_t = 0.03)]
    pub target_kl: f64,
    /// Decay both learning rates linearly to 0 over the run (SPEC: on).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub lr_decay: bool,
    /// Normalise advantages per minibatch (SPEC: on).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub norm_adv: bool,
    /// Divide rewards by the running std of the discounted return, clipped to ±10 (SB3's
    /// VecNormalize, the authors' code; SPEC §3.1: an option, off).
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    pub scale_rewards: bool,
    /// Standardise every feature by the running mean and std of the observations acted on
    /// (SB3's VecNormalize without its ±10 clip, the authors' code; SPEC §3.1: off). Reptile
    /// keeps one set of statistics over all its inner runs; at the end of training they are
    /// folded into the policy's first affine maps, so the checkpoint reads raw features. A
    /// feature that never varied in training gets a standard deviation near 0, so unseen values
    /// of it weigh heavily unless `program.clip_to_seen` holds them. Only for a run that starts
    /// fresh (not with --init), and not with reptile.select_every.
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub normalize_obs: bool,
    /// Hidden layer widths of the MLP actor and critic (paper: 64,64).
    #[arg(long, value_delimiter = ',', default_value = "64,64", value_parser = crate::experiment::bounds::bounded(1, MAX_WIDTH))]
    pub hidden: Vec<usize>,
    /// GRU units of the recurrent actor and of its critic, before their MLPs (`recurrent-ppo`;
    /// sb3-contrib's RecurrentPPO has an LSTM of 256).
    #[arg(long, default_value_t = crate::policy::recurrent::DEFAULT_GRU_HIDDEN)]
    #[serde(skip_serializing_if = "is_default_gru_hidden")]
    pub gru_hidden: usize,
}

fn is_default_gru_hidden(units: &usize) -> bool {
    *units == crate::policy::recurrent::DEFAULT_GRU_HIDDEN
}

crate::clap_defaults!(PpoConfig);

/// Upper bounds on sizes, checked before anything is allocated: far above any sensible run
/// (the paper's buffer is 2048, its networks 64 wide), far below what exhausts memory.
pub const MAX_BUFFER: usize = 1 << 20;
pub const MAX_WIDTH: usize = 4096;
pub const MAX_LAYERS: usize = 8;
pub const MAX_EPOCHS: usize = 1000;
/// Bounds on the loss's coefficients, far above any sensible value (paper: 0.01 and 0.5), far
/// below where the f32 gradients overflow.
pub const MAX_ENT_COEF: f64 = 1.0;
pub const MAX_VF_COEF: f64 = 100.0;

impl PpoConfig {
    /// A clear message for a configuration PPO cannot run: every number finite and in range,
    /// every size bounded (SPEC §3.1 gives the defaults).
    pub fn validate(&self) -> std::result::Result<(), String> {
        let finite = |x: f64| x.is_finite();
        let unit = |x: f64| finite(x) && (0.0..=1.0).contains(&x);
        let checks = [
            (
                (1..=MAX_BUFFER).contains(&self.buffer_size),
                format!(
                    "buffer_size must be between 1 and {MAX_BUFFER} (got {})",
                    self.buffer_size
                ),
            ),
            (
                (1..=self.buffer_size).contains(&self.minibatch_size),
                format!(
                    "minibatch_size must be between 1 and buffer_size ({}) (got {})",
                    self.buffer_size, self.minibatch_size
                ),
            ),
            (
                (1..=MAX_EPOCHS).contains(&self.epochs),
                format!("epochs must be between 1 and {MAX_EPOCHS} (got {})", self.epochs),
            ),
            (
                (1..=self.buffer_size).contains(&self.chunks),
                format!(
                    "chunks ({}) must be between 1 and buffer_size ({}; as many chunks as steps \
                     replays every step from its stored state)",
                    self.chunks, self.buffer_size
                ),
            ),
            (
                (1..=self.chunks).contains(&self.chunks_per_minibatch),
                format!(
                    "chunks_per_minibatch ({}) must be between 1 and chunks ({}): set both, e.g. \
                     SPEC's chunks 16, chunks_per_minibatch 2",
                    self.chunks_per_minibatch, self.chunks
                ),
            ),
            (
                unit(self.gamma),
                format!("gamma must be in [0, 1] (got {:?})", self.gamma),
            ),
            (
                unit(self.gae_lambda),
                format!("gae_lambda must be in [0, 1] (got {:?})", self.gae_lambda),
            ),
            (
                finite(self.clip) && self.clip > 0.0 && self.clip < 1.0,
                format!("clip must be in (0, 1) (got {:?})", self.clip),
            ),
            (unit(self.l1), format!("l1 must be in [0, 1] (got {:?})", self.l1)),
            (
                finite(self.l1_cond_scale) && self.l1_cond_scale >= 0.0 && self.l1 * self.l1_cond_scale <= 1.0,
                format!(
                    "l1_cond_scale must be ≥ 0, with l1 × l1_cond_scale ≤ 1 (got {:?})",
                    self.l1_cond_scale
                ),
            ),
            (
                finite(self.ent_coef) && (0.0..=MAX_ENT_COEF).contains(&self.ent_coef),
                format!(
                    "ent_coef must be a finite number in [0, {MAX_ENT_COEF}] (got {:?})",
                    self.ent_coef
                ),
            ),
            (
                finite(self.vf_coef) && (0.0..=MAX_VF_COEF).contains(&self.vf_coef),
                format!(
                    "vf_coef must be a finite number in [0, {MAX_VF_COEF}] (got {:?})",
                    self.vf_coef
                ),
            ),
            (
                unit(self.actor_lr),
                format!(
                    "actor_lr (the actor's learning rate) must be in [0, 1] (got {:?})",
                    self.actor_lr
                ),
            ),
            (
                unit(self.critic_lr),
                format!(
                    "critic_lr (the critic's learning rate) must be in [0, 1] (got {:?})",
                    self.critic_lr
                ),
            ),
            (
                finite(self.arch_lr_scale) && self.arch_lr_scale >= 0.0 && self.arch_lr_scale * self.actor_lr <= 1.0,
                format!(
                    "arch_lr_scale must be ≥ 0, with arch_lr_scale × actor_lr ≤ 1 (got {:?})",
                    self.arch_lr_scale
                ),
            ),
            (
                finite(self.adam_eps) && self.adam_eps > 0.0 && self.adam_eps <= 1.0,
                format!("adam_eps must be in (0, 1] (got {:?})", self.adam_eps),
            ),
            (
                finite(self.max_grad_norm) && self.max_grad_norm > 0.0,
                format!(
                    "max_grad_norm must be a finite number > 0 (got {:?})",
                    self.max_grad_norm
                ),
            ),
            (
                finite(self.target_kl) && self.target_kl >= 0.0,
                format!(
                    "target_kl must be a finite number ≥ 0 (0 disables the early stop; got {:?})",
                    self.target_kl
                ),
            ),
            (
                !self.hidden.is_empty()
                    && self.hidden.len() <= MAX_LAYERS
                    && self.hidden.iter().all(|&h| (1..=MAX_WIDTH).contains(&h)),
                format!(
                    "hidden needs 1 to {MAX_LAYERS} widths, each between 1 and {MAX_WIDTH} (got {:?})",
                    self.hidden
                ),
            ),
            (
                (1..=MAX_WIDTH).contains(&self.gru_hidden),
                format!("gru_hidden must be between 1 and {MAX_WIDTH}"),
            ),
        ];
        match checks.into_iter().find(|(ok, _)| !ok) {
            Some((_, msg)) => Err(msg),
            None => Ok(()),
        }
    }
}

/// Episodes finished during a rollout.
#[derive(Clone, Debug, Default)]
pub struct RolloutStats {
    pub episodes: usize,
    pub mean_return: f64,
    pub mean_length: f64,
    pub successes: usize,
}

impl RolloutStats {
    /// The share of the episodes that ended in success (0 when none ended).
    pub fn success_rate(&self) -> f64 {
        if self.episodes > 0 {
            self.successes as f64 / self.episodes as f64
        } else {
            0.0
        }
    }
}

/// What one update did, averaged over its minibatches.
#[derive(Clone, Debug, Default, Serialize)]
pub struct UpdateStats {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    pub minibatches: usize,
    pub stopped_early: bool,
    pub actor_lr: f64,
}

/// An optimiser group: a range of a network's flat parameters and its Adam state.
#[derive(Clone, Debug)]
pub struct Group {
    pub range: Range<usize>,
    pub adam: Adam,
}

impl Group {
    fn new(range: Range<usize>, eps: f64) -> Self {
        let adam = Adam::new(
            range.len(),
            AdamConfig {
                eps,
                ..AdamConfig::default()
            },
        );
        Self { range, adam }
    }

    /// Clip this group's part of `grads` to `max_norm` and take an Adam step on its part of
    /// `params`.
    fn step(&mut self, params: &mut [f32], grads: &mut [f32], max_norm: f64, lr: f64) {
        let g = &mut grads[self.range.clone()];
        clip_grad_norm(g, max_norm);
        self.adam.step(&mut params[self.range.clone()], g, lr);
    }
}

/// Named f32 arrays of a learner's state (parameters, Adam moments, recurrent state): kept out
/// of the JSON part of a resumable checkpoint so every value round-trips bit for bit.
pub type Arrays = std::collections::BTreeMap<String, Vec<f32>>;

/// The rest of a PPO learner's state between updates: with the arrays and the configuration,
/// enough to continue exactly where it stopped (`train --resume`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PpoState {
    pub steps_done: u64,
    pub updates_done: usize,
    pub total_steps: u64,
    pub rng: ChaCha8Rng,
    pub env: VecEnvState,
    /// Adam's step count per actor group, then the critic's.
    pub adam_steps: Vec<i32>,
    /// The reward scaler's statistics (initial ones in checkpoints from before the option).
    #[serde(default)]
    pub reward_scale: RewardScaler,
    /// The observation statistics, when the learner normalises (`ppo.normalize_obs`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obs_norm: Option<ObsNormalizer>,
}

/// A PPO learner: one environment, an actor, a critic, their optimisers.
pub struct Ppo<A: Actor> {
    pub cfg: PpoConfig,
    pub actor: A,
    pub critic: Critic,
    actor_groups: Vec<Group>,
    critic_group: Group,
    /// Gradient buffers laid out as the actor's and the critic's parameters.
    actor_grad: Vec<f32>,
    critic_grad: Vec<f32>,
    /// The loss's gradients with respect to the log-probabilities and the values.
    d_log_probs: Vec<f32>,
    d_values: Vec<f32>,
    batch: Minibatch,
    seq: Sequences,
    /// A recurrent critic's pieces and start states.
    critic_seq: Sequences,
    env: VecEnv<AnyEnv>,
    buffer: RolloutBuffer,
    rng: ChaCha8Rng,
    /// Steps planned for the whole run (linear learning-rate decay).
    total_steps: u64,
    updates_done: usize,
    steps_done: u64,
    probs: Vec<f32>,
    final_obs: Vec<f32>,
    /// The range of every feature over the observations the policy acted on.
    seen: SeenFeatures,
    /// Used when `cfg.scale_rewards`.
    reward_scale: RewardScaler,
    /// The policy reads observations standardised by these (`ppo.normalize_obs`; set by the
    /// caller, which owns them across runs: Reptile shares one set over its inner runs).
    obs_norm: Option<ObsNormalizer>,
}

impl<A: Actor> Ppo<A> {
    /// A learner on `env` for a run of `total_steps` (which sets the learning-rate schedule);
    /// an actor that reads the previous action plays `env` with it appended
    /// ([`crate::env::PreviousAction`]).
    pub fn new(
        mut actor: A,
        critic: impl Into<Critic>,
        env: AnyEnv,
        cfg: PpoConfig,
        seed: u64,
        total_steps: u64,
    ) -> Result<Self> {
        // A new task: recurrent state starts from zero (SPEC §2.2).
        actor.reset_state();
        let mut critic = critic.into();
        critic.reset_state();
        let env = for_policy(env, actor.reads_previous_action());
        if let Err(msg) = cfg.validate() {
            anyhow::bail!("invalid PPO configuration: {msg}");
        }
        let n_actions = env.n_actions();
        let obs_dim = env.obs_dim();
        let mut vec_env = VecEnv::new(env, 1);
        vec_env.reset(seed);
        let actor_groups = actor
            .groups()
            .into_iter()
            .map(|g| Group::new(g, cfg.adam_eps))
            .collect();
        let critic_group = Group::new(0..critic.params().len(), cfg.adam_eps);
        let state_dim = actor.state().len();
        let buffer = RolloutBuffer::new(cfg.buffer_size, obs_dim, state_dim).with_critic_state(critic.state().len());
        Ok(Self {
            total_steps: total_steps.max(1),
            buffer,
            cfg,
            actor_grad: vec![0.0; actor.params().len()],
            critic_grad: vec![0.0; critic.params().len()],
            d_log_probs: Vec::new(),
            d_values: Vec::new(),
            batch: Minibatch::default(),
            seq: Sequences::default(),
            critic_seq: Sequences::default(),
            actor,
            critic,
            actor_groups,
            critic_group,
            env: vec_env,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_0F99_C0DE),
            updates_done: 0,
            steps_done: 0,
            probs: vec![0.0; n_actions],
            final_obs: vec![0.0; obs_dim],
            seen: SeenFeatures::new(obs_dim),
            reward_scale: RewardScaler::default(),
            obs_norm: None,
        })
    }

    /// Normalise the observations from here on with `norm` (its statistics keep updating on
    /// every observation acted on); `None`: raw observations.
    pub fn set_obs_normalizer(&mut self, norm: Option<ObsNormalizer>) {
        if let Some(n) = &norm {
            assert_eq!(
                n.obs_dim(),
                self.env.obs_dim(),
                "observation statistics of another size"
            );
        }
        self.obs_norm = norm;
    }
    pub fn obs_normalizer(&self) -> Option<&ObsNormalizer> {
        self.obs_norm.as_ref()
    }

    pub fn steps_done(&self) -> u64 {
        self.steps_done
    }
    pub fn updates_done(&self) -> usize {
        self.updates_done
    }
    pub fn buffer(&self) -> &RolloutBuffer {
        &self.buffer
    }
    pub fn env(&self) -> &AnyEnv {
        &self.env.envs()[0]
    }
    /// The range of every feature over the observations the policy has acted on.
    pub fn seen(&self) -> &SeenFeatures {
        &self.seen
    }
    /// The actor's optimiser groups (see [`Actor::groups`]) and the critic's, with their Adam
    /// state.
    pub fn optimizers(&self) -> (&[Group], &Group) {
        (&self.actor_groups, &self.critic_group)
    }
    pub fn optimizers_mut(&mut self) -> (&mut [Group], &mut Group) {
        (&mut self.actor_groups, &mut self.critic_group)
    }
    /// The generator of action sampling and minibatch shuffles.
    pub fn rng(&self) -> &ChaCha8Rng {
        &self.rng
    }
    pub fn rng_mut(&mut self) -> &mut ChaCha8Rng {
        &mut self.rng
    }

    /// Fill the buffer with `buffer_size` steps of the current policy (fewer on a signal: then
    /// the unit is abandoned).
    pub fn collect(&mut self) -> RolloutStats {
        self.buffer.clear();
        let gamma = self.cfg.gamma as f32;
        let mut stats = RolloutStats::default();
        let (mut ret_sum, mut len_sum) = (0.0f64, 0.0f64);
        let mut obs = vec![0.0; self.env.obs_dim()];
        for _ in 0..self.cfg.buffer_size {
            if interrupted() {
                // The unit is abandoned (`update` refuses this buffer): stop within a step.
                return stats;
            }
            obs.copy_from_slice(self.env.obs());
            // The training range is of raw features (the clip plays raw ones).
            self.seen.observe(&obs);
            if let Some(norm) = &mut self.obs_norm {
                norm.update(&obs);
                norm.normalize(&mut obs);
            }
            // The recurrent states before this step, from which a chunk starting here replays.
            self.buffer.push_critic_state(self.critic.state());
            let value = self.critic.value(&obs);
            self.buffer.push_state(self.actor.state());
            self.actor.probs(&obs, &mut self.probs);
            let action = sample(&self.probs, &mut self.rng);
            self.buffer
                .push(&obs, action, self.probs[action].max(1e-30).ln(), value);
            self.env.step(&[action]);
            let mut reward = self.env.rewards()[0];
            let done = self.env.done(0);
            if self.cfg.scale_rewards {
                reward = self.reward_scale.scale(reward, self.cfg.gamma, done);
            }
            if self.env.truncated()[0] {
                // Detail "truncation": bootstrap from the final observation's value.
                self.final_obs.copy_from_slice(self.env.final_obs(0));
                if let Some(norm) = &self.obs_norm {
                    norm.normalize(&mut self.final_obs);
                }
                reward += gamma * self.critic.peek(&self.final_obs);
            }
            self.buffer.finish(reward, done);
            if done {
                let (r, l) = self.env.finished_episode(0);
                stats.episodes += 1;
                // Success: the task completed (CartPole: the episode lasted to the step limit).
                let cartpole = matches!(self.env.envs()[0], AnyEnv::CartPole(_));
                stats.successes += usize::from(if cartpole {
                    self.env.truncated()[0]
                } else {
                    self.env.terminated()[0]
                });
                ret_sum += f64::from(r);
                len_sum += f64::from(l);
                // A new episode: a per-episode memory starts again (the GRU programs' does not).
                if self.actor.resets_each_episode() {
                    self.actor.reset_state();
                }
                self.critic.reset_state();
            }
        }
        self.steps_done += self.cfg.buffer_size as u64;
        obs.copy_from_slice(self.env.obs());
        // Normalised without an update: the next rollout acts on it first and counts it then.
        if let Some(norm) = &self.obs_norm {
            norm.normalize(&mut obs);
        }
        let last_value = self.critic.peek(&obs);
        self.buffer.compute_gae(last_value, gamma, self.cfg.gae_lambda as f32);
        if stats.episodes > 0 {
            stats.mean_return = ret_sum / stats.episodes as f64;
            stats.mean_length = len_sum / stats.episodes as f64;
        }
        stats
    }

    /// The learning-rate multiplier of the coming update (detail "learning-rate annealing"):
    /// 1 − (steps before this rollout) / (steps of the run), so that two updates on one buffer
    /// (bilevel training) share a rate.
    fn lr_fraction(&self) -> f64 {
        let before = self.steps_done.saturating_sub(self.buffer.len() as u64);
        if self.cfg.lr_decay {
            1.0 - before as f64 / self.total_steps as f64
        } else {
            1.0
        }
    }

    /// Epochs of minibatch updates on the collected buffer.
    pub fn update(&mut self) -> Result<UpdateStats> {
        // A signal abandons the update (before the first minibatch or between two), and with it
        // the unit of training: the run saves the state from before the unit.
        if interrupted() {
            return Err(Abandoned.into());
        }
        let frac = self.lr_fraction().max(0.0);
        let (actor_lr, critic_lr) = (self.cfg.actor_lr * frac, self.cfg.critic_lr * frac);
        let n = self.buffer.len();
        let recurrent = self.buffer.state_dim() > 0 || self.buffer.critic_state_dim() > 0;
        // A per-episode state replays each episode's part of a chunk from the zero state.
        let split = self.actor.resets_each_episode();
        // Feed-forward: minibatches of single steps. Recurrent: minibatches of whole chunks of
        // consecutive steps, each replayed from the state stored at its start (SPEC §3.1).
        let pieces: Vec<(usize, usize)> = if recurrent {
            chunk_bounds(n, self.cfg.chunks)
        } else {
            (0..n).map(|i| (i, 1)).collect()
        };
        let per_batch = if recurrent {
            self.cfg.chunks_per_minibatch
        } else {
            self.cfg.minibatch_size
        }
        .min(pieces.len());
        let mut order: Vec<usize> = (0..pieces.len()).collect();
        let mut stats = UpdateStats {
            actor_lr,
            ..Default::default()
        };
        let group = self.actor.active_group();
        // A search graph's group 1 is W (SPEC §2.2), whose rate may differ from the cells'.
        let actor_lr = if group == 1 {
            actor_lr * self.cfg.arch_lr_scale
        } else {
            actor_lr
        };
        let n_actions = self.probs.len();
        // What the trained group leaves fixed (a search graph's cells, while W trains) is the
        // same in every epoch: the actor may compute it once for the whole buffer.
        let precomputed = {
            let whole = recurrent.then(|| {
                sequences(&pieces, &self.buffer, split, false, &mut self.seq);
                &self.seq
            });
            self.actor.precompute_frozen(&self.buffer.obs, whole)
        };
        'epochs: for _ in 0..self.cfg.epochs {
            // Detail "mini-batch updates": a fresh shuffle each epoch.
            order.shuffle(&mut self.rng);
            for chosen in order.chunks(per_batch) {
                if interrupted() {
                    return Err(Abandoned.into());
                }
                let batch = &mut self.batch;
                batch.gather(&self.buffer, chosen.iter().map(|&p| pieces[p]), self.cfg.norm_adv);
                let b = batch.actions.len();
                let log_probs = if precomputed {
                    self.actor.forward_rows(&batch.rows)
                } else {
                    let seq = recurrent.then(|| {
                        sequences(&batch.pieces, &self.buffer, split, false, &mut self.seq);
                        &self.seq
                    });
                    self.actor.forward(&batch.obs, seq)
                };
                // A recurrent critic's state is one episode's (reset at every episode start).
                let critic_seq = (self.buffer.critic_state_dim() > 0).then(|| {
                    sequences(&batch.pieces, &self.buffer, true, true, &mut self.critic_seq);
                    &self.critic_seq
                });
                let values = self.critic.forward(&batch.obs, critic_seq);
                self.d_log_probs.resize(b * n_actions, 0.0);
                self.d_values.resize(b, 0.0);
                let inputs = LossInputs {
                    log_probs,
                    values,
                    actions: &batch.actions,
                    old_log_probs: &batch.old_log_probs,
                    advantages: &batch.advantages,
                    returns: &batch.returns,
                };
                let l = ppo_loss(&inputs, &self.cfg, &mut self.d_log_probs, &mut self.d_values);
                // Detail "early stopping": stop once the policy moved too far (before stepping).
                if self.cfg.target_kl > 0.0 && l.approx_kl > self.cfg.target_kl {
                    stats.stopped_early = true;
                    stats.approx_kl += l.approx_kl;
                    stats.minibatches += 1;
                    break 'epochs;
                }
                // Detail "separate actor and critic optimisers", each clipped by its own norm;
                // only the active group of the actor is trained (the other stays frozen).
                self.actor.backward(&self.d_log_probs, &mut self.actor_grad);
                if self.cfg.l1_search || !self.actor.is_search() {
                    let (leaves, conditions) = (self.cfg.l1, self.cfg.l1 * self.cfg.l1_cond_scale);
                    self.actor
                        .add_l1_grad(leaves as f32, conditions as f32, &mut self.actor_grad);
                }
                self.actor.restrict_grad(&mut self.actor_grad);
                let params = self.actor.params_mut().values_mut();
                self.actor_groups[group].step(params, &mut self.actor_grad, self.cfg.max_grad_norm, actor_lr);
                self.critic.backward(&self.d_values, &mut self.critic_grad);
                let params = self.critic.params_mut().values_mut();
                self.critic_group
                    .step(params, &mut self.critic_grad, self.cfg.max_grad_norm, critic_lr);
                stats.policy_loss += l.policy;
                stats.value_loss += l.value;
                stats.entropy += l.entropy;
                stats.approx_kl += l.approx_kl;
                stats.clip_fraction += l.clip_fraction;
                stats.minibatches += 1;
            }
        }
        let k = stats.minibatches.max(1) as f64;
        stats.policy_loss /= k;
        stats.value_loss /= k;
        stats.entropy /= k;
        stats.approx_kl /= k;
        stats.clip_fraction /= k;
        self.updates_done += 1;
        Ok(stats)
    }

    /// Swap in a new actor (a program extracted after the search), with fresh optimiser state
    /// for it; the critic, environment, sampler and schedule carry on.
    pub fn replace_actor(&mut self, mut actor: A) -> Result<()> {
        actor.reset_state();
        self.actor_groups = actor
            .groups()
            .into_iter()
            .map(|g| Group::new(g, self.cfg.adam_eps))
            .collect();
        self.actor_grad = vec![0.0; actor.params().len()];
        self.buffer = RolloutBuffer::new(self.cfg.buffer_size, self.env.obs_dim(), actor.state().len())
            .with_critic_state(self.critic.state().len());
        self.actor = actor;
        Ok(())
    }

    /// The learner's state between updates: the JSON part and the arrays (`actor`, `critic`,
    /// `actor.state`, `adam.{group}.m`, `.v`, group `critic` last).
    pub fn snapshot(&self) -> (PpoState, Arrays) {
        let mut arrays = Arrays::new();
        arrays.insert("actor".into(), self.actor.params().to_flat());
        arrays.insert("critic".into(), self.critic.params().to_flat());
        arrays.insert("actor.state".into(), self.actor.state().to_vec());
        if !self.critic.state().is_empty() {
            arrays.insert("critic.state".into(), self.critic.state().to_vec());
        }
        arrays.insert("seen.lo".into(), self.seen.lo.clone());
        arrays.insert("seen.hi".into(), self.seen.hi.clone());
        let groups = self.actor_groups.iter().chain([&self.critic_group]);
        let mut adam_steps = Vec::new();
        for (i, g) in groups.enumerate() {
            arrays.insert(format!("adam.{i}.m"), g.adam.m().to_vec());
            arrays.insert(format!("adam.{i}.v"), g.adam.v().to_vec());
            adam_steps.push(g.adam.t());
        }
        let state = PpoState {
            steps_done: self.steps_done,
            updates_done: self.updates_done,
            total_steps: self.total_steps,
            rng: self.rng.clone(),
            env: self.env.snapshot(),
            adam_steps,
            reward_scale: self.reward_scale,
            obs_norm: self.obs_norm.clone(),
        };
        (state, arrays)
    }

    /// Continue from a [`snapshot`](Self::snapshot) of a learner built with the same policy
    /// shapes, environment and configuration.
    pub fn restore(&mut self, state: &PpoState, arrays: &Arrays) -> Result<()> {
        let get = |name: &str, len: usize| -> Result<&[f32]> {
            match arrays.get(name) {
                Some(v) if v.len() == len => Ok(v),
                Some(v) => anyhow::bail!("saved state '{name}' has {} values, the learner {len}", v.len()),
                None => anyhow::bail!("saved state lacks '{name}'"),
            }
        };
        // The counts first: a state from another run, or edited, is refused before it is used.
        let buffer = self.cfg.buffer_size as u64;
        anyhow::ensure!(
            state.total_steps == self.total_steps,
            "saved state is of a run of {} steps, the configuration's is of {}",
            state.total_steps,
            self.total_steps
        );
        let most = self.total_steps.div_ceil(buffer) * buffer;
        anyhow::ensure!(
            state.steps_done.is_multiple_of(buffer) && state.steps_done <= most,
            "saved state has {} steps done: not whole {buffer}-step buffers between 0 and the run's {most}",
            state.steps_done
        );
        let rollouts = state.steps_done / buffer;
        anyhow::ensure!(
            (rollouts..=2 * rollouts).contains(&(state.updates_done as u64)),
            "saved state has {} updates for {rollouts} rollouts (one or two each)",
            state.updates_done
        );
        anyhow::ensure!(
            state.adam_steps.iter().all(|&t| t >= 0),
            "saved state has a negative optimiser step count"
        );
        let n_groups = self.actor_groups.len() + 1;
        anyhow::ensure!(
            state.adam_steps.len() == n_groups,
            "saved state has {} optimiser groups, the learner {n_groups}",
            state.adam_steps.len()
        );
        let actor = get("actor", self.actor.params().len())?.to_vec();
        self.actor.params_mut().set_flat(&actor);
        let critic = get("critic", self.critic.params().len())?.to_vec();
        self.critic.params_mut().set_flat(&critic);
        let h = get("actor.state", self.actor.state().len())?.to_vec();
        self.actor.set_state(&h);
        if !self.critic.state().is_empty() {
            let h = get("critic.state", self.critic.state().len())?.to_vec();
            self.critic.set_state(&h);
        }
        let d = self.seen.lo.len();
        self.seen = SeenFeatures {
            lo: get("seen.lo", d)?.to_vec(),
            hi: get("seen.hi", d)?.to_vec(),
        };
        let groups = self.actor_groups.iter_mut().chain([&mut self.critic_group]);
        for (i, g) in groups.enumerate() {
            let (m, v) = (
                get(&format!("adam.{i}.m"), g.range.len())?,
                get(&format!("adam.{i}.v"), g.range.len())?,
            );
            g.adam.set_state(m, v, state.adam_steps[i]);
        }
        self.env.restore(&state.env).map_err(anyhow::Error::msg)?;
        self.steps_done = state.steps_done;
        self.updates_done = state.updates_done;
        self.total_steps = state.total_steps;
        self.rng = state.rng.clone();
        self.reward_scale = state.reward_scale;
        anyhow::ensure!(
            state
                .obs_norm
                .as_ref()
                .is_none_or(|n| n.obs_dim() == self.env.obs_dim()),
            "saved observation statistics are of another size than the environment's observation"
        );
        self.obs_norm = state.obs_norm.clone();
        Ok(())
    }

    /// One rollout and one update.
    pub fn iterate(&mut self) -> Result<(RolloutStats, UpdateStats)> {
        let r = self.collect();
        let u = self.update()?;
        Ok((r, u))
    }
}

/// Sample an index from a probability vector.
pub fn sample(probs: &[f32], rng: &mut impl Rng) -> usize {
    let u: f32 = rng.random();
    let mut acc = 0.0;
    for (i, &p) in probs.iter().enumerate() {
        acc += p;
        if u < acc {
            return i;
        }
    }
    // Rounding left the cumulative sum just under 1: take the last action with mass.
    probs.iter().rposition(|&p| p > 0.0).unwrap_or(0)
}

/// A minibatch gathered from the buffer into reusable vectors.
#[derive(Default)]
struct Minibatch {
    obs: Vec<f32>,
    actions: Vec<u32>,
    old_log_probs: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    pieces: Vec<(usize, usize)>,
    /// The buffer rows gathered, in order.
    rows: Vec<usize>,
}

/// Cut `n` steps into `chunks` consecutive pieces (start, length) whose lengths differ by at
/// most one (500 steps in 16 chunks: four of 32 and twelve of 31).
pub fn chunk_bounds(n: usize, chunks: usize) -> Vec<(usize, usize)> {
    let chunks = chunks.clamp(1, n.max(1));
    let (base, extra) = (n / chunks, n % chunks);
    let mut start = 0;
    (0..chunks)
        .map(|c| {
            let len = base + usize::from(c < extra);
            let piece = (start, len);
            start += len;
            piece
        })
        .collect()
}

impl Minibatch {
    /// Gather the steps of `pieces` (start, length) in order.
    fn gather(&mut self, buf: &RolloutBuffer, pieces: impl Iterator<Item = (usize, usize)>, norm_adv: bool) {
        self.obs.clear();
        self.actions.clear();
        self.old_log_probs.clear();
        self.advantages.clear();
        self.returns.clear();
        self.pieces.clear();
        self.pieces.extend(pieces);
        self.rows.clear();
        self.rows.extend(self.pieces.iter().flat_map(|&(s, l)| s..s + l));
        for &i in &self.rows {
            self.obs.extend_from_slice(buf.obs_row(i));
            self.actions.push(buf.actions[i]);
            self.old_log_probs.push(buf.log_probs[i]);
            self.advantages.push(buf.advantages[i]);
            self.returns.push(buf.returns[i]);
        }
        // Detail "advantage normalisation", per minibatch (SPEC §3.1).
        if norm_adv && self.advantages.len() > 1 {
            let n = self.advantages.len() as f64;
            let mean = self.advantages.iter().map(|&a| f64::from(a)).sum::<f64>() / n;
            let var = self
                .advantages
                .iter()
                .map(|&a| (f64::from(a) - mean).powi(2))
                .sum::<f64>()
                / (n - 1.0);
            let std = var.sqrt();
            self.advantages
                .iter_mut()
                .for_each(|a| *a = ((f64::from(*a) - mean) / (std + 1e-8)) as f32);
        }
    }
}

/// The chunk layout of the recurrent `pieces` (start, length) of `buf` and the states they
/// start from (the actor's, or with `critic` the critic's), into `out`. With `split`, a piece is
/// cut where an episode starts: a per-episode state replays each part from the zero state the
/// rollout stored there (sb3-contrib's RecurrentPPO splits its sequences at episode starts).
fn sequences(pieces: &[(usize, usize)], buf: &RolloutBuffer, split: bool, critic: bool, out: &mut Sequences) {
    out.lengths.clear();
    out.h0.clear();
    let mut push = |start: usize, len: usize| {
        out.lengths.push(len);
        out.h0.extend_from_slice(if critic {
            buf.critic_state_row(start)
        } else {
            buf.state_row(start)
        });
    };
    for &(s, l) in pieces {
        let mut start = s;
        for i in s + 1..s + l {
            if split && buf.dones[i - 1] {
                push(start, i - start);
                start = i;
            }
        }
        push(start, s + l - start);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::EnvSpec;
    use crate::policy::spec::{PolicySpec, build};

    fn first_rollout(scale_rewards: bool) -> RolloutBuffer {
        let cfg = PpoConfig {
            scale_rewards,
            ..PpoConfig::default()
        };
        let env = EnvSpec::parse("hanoi:2").unwrap().make();
        let policy = PolicySpec::mlp(&cfg.hidden);
        let (actor, critic) = build(&policy, &env, &cfg.hidden, 3).unwrap();
        let mut ppo = Ppo::new(actor, critic, env, cfg, 3, 1 << 20).unwrap();
        ppo.collect();
        ppo.buffer.clone()
    }

    /// The first rollout acts the same with and without scaling (the policy has not been
    /// updated); the stored rewards are the raw ones passed through the running scaler, with
    /// the return restarting at every episode end. (Random play finishes Hanoi-2 long before
    /// the step limit, so no reward here carries a truncation bootstrap.)
    #[test]
    fn scaled_rollout_stores_the_scalers_rewards() {
        let (raw, scaled) = (first_rollout(false), first_rollout(true));
        assert_eq!(raw.actions, scaled.actions);
        assert!(raw.dones.iter().filter(|&&d| d).count() >= 10, "several episodes");
        let mut scaler = RewardScaler::default();
        for ((&r, &s), &done) in raw.rewards.iter().zip(&scaled.rewards).zip(&raw.dones) {
            assert_eq!(s.to_bits(), scaler.scale(r, 0.99, done).to_bits());
        }
        assert_ne!(raw.rewards, scaled.rewards);
    }

    /// A recurrent actor-critic whose states are per episode (`recurrent-ppo`): replaying the
    /// rollout in chunks split where episodes start gives the rollout's log-probabilities and
    /// values; without the split (the state carried into the next episode, as the GRU
    /// programs' is) it would not.
    #[test]
    fn per_episode_states_replay_the_rollout_exactly() {
        let cfg = PpoConfig {
            buffer_size: 256,
            chunks: 8,
            ..PpoConfig::default()
        };
        let env = EnvSpec::parse("hanoi:2").unwrap().make();
        let policy = PolicySpec::Recurrent {
            gru: 8,
            hidden: vec![16],
        };
        let (mut actor, critic) = build(&policy, &env, &[16], 5).unwrap();
        // Far from uniform, so that a wrong state shows in the log-probabilities.
        actor.params_mut().values_mut().iter_mut().for_each(|w| *w *= 4.0);
        let mut ppo = Ppo::new(actor, critic, env, cfg.clone(), 5, 1 << 20).unwrap();
        ppo.collect();
        let buf = ppo.buffer.clone();
        let pieces = chunk_bounds(buf.len(), cfg.chunks);
        let inside = (1..buf.len()).filter(|&i| buf.dones[i - 1] && i % 32 != 0).count();
        assert!(inside >= 5, "episodes start inside chunks ({inside})");
        let mut worst = |split: bool| -> (f32, f32) {
            let (mut seq, mut cseq) = (Sequences::default(), Sequences::default());
            sequences(&pieces, &buf, split, false, &mut seq);
            sequences(&pieces, &buf, split, true, &mut cseq);
            assert_eq!(
                seq.lengths.len(),
                if split { pieces.len() + inside } else { pieces.len() }
            );
            let lp = ppo.actor.forward(&buf.obs, Some(&seq)).to_vec();
            let v = ppo.critic.forward(&buf.obs, Some(&cseq)).to_vec();
            let a = (0..buf.len())
                .map(|i| (lp[i * 6 + buf.actions[i] as usize] - buf.log_probs[i]).abs())
                .fold(0.0, f32::max);
            let c = v
                .iter()
                .zip(&buf.values)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            (a, c)
        };
        let (a, c) = worst(true);
        assert!(a < 1e-5 && c < 1e-5, "replay differs from the rollout: {a} {c}");
        let (a, c) = worst(false);
        assert!(
            a > 1e-3 && c > 1e-3,
            "carried states replay alike ({a} {c}): the check is vacuous"
        );
    }

    /// An actor that reads the previous action (`ppo-mix`) is given it: every stored
    /// observation ends in the one-hot of the action before it, zeros at an episode's start.
    #[test]
    fn an_actor_that_reads_the_previous_action_is_given_it() {
        let cfg = PpoConfig {
            buffer_size: 128,
            ..PpoConfig::default()
        };
        let env = EnvSpec::parse("hanoi:2").unwrap().make();
        let policy = PolicySpec::Mlp {
            hidden: vec![8],
            previous_action: true,
        };
        let (actor, critic) = build(&policy, &env, &[8], 2).unwrap();
        let mut ppo = Ppo::new(actor, critic, env, cfg, 2, 1 << 20).unwrap();
        ppo.collect();
        let buf = &ppo.buffer;
        assert_eq!(buf.obs_dim(), 9 + 6);
        assert!(buf.dones.iter().filter(|&&d| d).count() >= 3, "several episodes");
        for t in 0..buf.len() {
            let mut want = [0.0f32; 6];
            if t > 0 && !buf.dones[t - 1] {
                want[buf.actions[t - 1] as usize] = 1.0;
            }
            assert_eq!(&buf.obs_row(t)[9..], &want, "step {t}");
        }
    }
}
