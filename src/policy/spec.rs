//! The policies a run can train, built from a serialisable description so a checkpoint can
//! rebuild its policy before loading the weights.

use std::ops::Range;

use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::env::{AnyEnv, Env};
use crate::nn::ParamSet;
use crate::policy::program::MAX_ACTIONS;
use crate::policy::program::{
    Conditions, FeatureMasks, LeafKind, MoveFeatures, ProgramActor, ProgramConfig, ProgramShape,
};
use crate::policy::recurrent::{GruCritic, RecurrentActor};
use crate::policy::{Actor, Critic, MlpActor, Sequences, critic};

/// How to build a run's actor and critic.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PolicySpec {
    /// The paper's MLP actor (SPEC §2.1); with `previous_action`, actor and critic also read the
    /// previous action's one-hot (`ppo-mix`).
    Mlp {
        hidden: Vec<usize>,
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        previous_action: bool,
    },
    /// A programmatic policy (SPEC §2.2): the search graph or an extracted program.
    Program(ProgramShape),
    /// `recurrent-ppo`'s actor-critic: a GRU of `gru` units then the MLP of widths `hidden`,
    /// the critic likewise with its own GRU ([`crate::policy::recurrent`]).
    Recurrent { gru: usize, hidden: Vec<usize> },
}

impl PolicySpec {
    /// The paper's MLP.
    pub fn mlp(hidden: &[usize]) -> Self {
        PolicySpec::Mlp {
            hidden: hidden.to_vec(),
            previous_action: false,
        }
    }
    /// Whether the policy reads the previous action after the observation.
    pub fn reads_previous_action(&self) -> bool {
        matches!(
            self,
            PolicySpec::Mlp {
                previous_action: true,
                ..
            }
        )
    }
    /// The width of the policy's input for an environment of `obs_dim` features and
    /// `n_actions` actions.
    pub fn input_width(&self, obs_dim: usize, n_actions: usize) -> usize {
        obs_dim + if self.reads_previous_action() { n_actions } else { 0 }
    }
}

/// Any actor a run can train (dispatch by `match`, so training code is written once).
#[derive(Clone, Debug)]
// One actor lives per run, so the size difference between variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum AnyActor {
    Mlp(MlpActor),
    Program(ProgramActor),
    Recurrent(RecurrentActor),
}

impl AnyActor {
    /// The programmatic policy, if this is one.
    pub fn program(&self) -> Option<&ProgramActor> {
        match self {
            AnyActor::Program(p) => Some(p),
            _ => None,
        }
    }
    pub fn program_mut(&mut self) -> Option<&mut ProgramActor> {
        match self {
            AnyActor::Program(p) => Some(p),
            _ => None,
        }
    }
    /// Play a program in the crisp reading or not ([`ProgramActor::set_crisp`]); false, and nothing changed,
    /// for an MLP, which has no conditions.
    pub fn set_crisp(&mut self, crisp: bool) -> bool {
        self.program_mut().map(|p| p.set_crisp(crisp)).is_some()
    }
    /// Make an extracted program's conditions act as trained `conditions` end ([`Conditions`]):
    /// crisp or soft; nothing for an MLP or a search graph (whose search is soft).
    pub fn set_conditions(&mut self, conditions: Conditions) {
        self.set_hardness(if conditions == Conditions::Crisp { 1.0 } else { 0.0 });
    }
    /// An extracted program's [`ProgramActor::set_hardness`]; nothing for an MLP or a search
    /// graph.
    pub fn set_hardness(&mut self, hardness: f32) {
        if let Some(p) = self.program_mut().filter(|p| !p.is_search()) {
            p.set_hardness(hardness);
        }
    }
    /// How to rebuild this actor.
    pub fn spec(&self) -> PolicySpec {
        match self {
            AnyActor::Mlp(m) => PolicySpec::Mlp {
                hidden: m.net().hidden(),
                previous_action: m.reads_previous_action(),
            },
            AnyActor::Program(p) => PolicySpec::Program(p.shape().clone()),
            AnyActor::Recurrent(r) => PolicySpec::Recurrent {
                gru: r.shape().hidden(),
                hidden: r.shape().head_hidden(),
            },
        }
    }
}

macro_rules! each {
    ($self:ident, $a:ident => $body:expr) => {
        match $self {
            AnyActor::Mlp($a) => $body,
            AnyActor::Program($a) => $body,
            AnyActor::Recurrent($a) => $body,
        }
    };
}

impl Actor for AnyActor {
    fn params(&self) -> &ParamSet {
        each!(self, a => a.params())
    }
    fn params_mut(&mut self) -> &mut ParamSet {
        each!(self, a => a.params_mut())
    }
    fn groups(&self) -> Vec<Range<usize>> {
        each!(self, a => a.groups())
    }
    fn active_group(&self) -> usize {
        each!(self, a => a.active_group())
    }
    fn set_active_group(&mut self, group: usize) {
        each!(self, a => a.set_active_group(group))
    }
    fn forward(&mut self, obs: &[f32], seq: Option<&Sequences>) -> &[f32] {
        each!(self, a => a.forward(obs, seq))
    }
    fn backward(&mut self, d_log_probs: &[f32], grad: &mut [f32]) {
        each!(self, a => a.backward(d_log_probs, grad))
    }
    fn add_l1_grad(&self, leaves: f32, conditions: f32, grad: &mut [f32]) {
        each!(self, a => a.add_l1_grad(leaves, conditions, grad))
    }
    fn restrict_grad(&self, grad: &mut [f32]) {
        each!(self, a => a.restrict_grad(grad))
    }
    fn fold_input_affine(&mut self, scale: &[f64], shift: &[f64]) {
        each!(self, a => a.fold_input_affine(scale, shift))
    }
    fn is_search(&self) -> bool {
        each!(self, a => a.is_search())
    }
    fn precompute_frozen(&mut self, obs: &[f32], seq: Option<&Sequences>) -> bool {
        each!(self, a => a.precompute_frozen(obs, seq))
    }
    fn forward_rows(&mut self, rows: &[usize]) -> &[f32] {
        each!(self, a => a.forward_rows(rows))
    }
    #[inline]
    fn probs(&mut self, obs: &[f32], out: &mut [f32]) {
        each!(self, a => a.probs(obs, out))
    }
    fn state(&self) -> &[f32] {
        each!(self, a => a.state())
    }
    fn set_state(&mut self, state: &[f32]) {
        each!(self, a => a.set_state(state))
    }
    fn reset_state(&mut self) {
        each!(self, a => a.reset_state())
    }
    fn resets_each_episode(&self) -> bool {
        each!(self, a => a.resets_each_episode())
    }
    fn reads_previous_action(&self) -> bool {
        each!(self, a => a.reads_previous_action())
    }
}

/// A freshly initialised actor and critic for `env`, from `seed`. The critic is the paper's MLP
/// with the given hidden widths over what the actor reads, but for a recurrent policy's, which
/// puts a GRU of its own before them.
pub fn build(spec: &PolicySpec, env: &AnyEnv, critic_hidden: &[usize], seed: u64) -> Result<(AnyActor, Critic)> {
    // Sizes may come from a file (a checkpoint, a resumable state): bounded before allocating.
    spec.check_bounds().map_err(anyhow::Error::msg)?;
    check_hidden(critic_hidden, "critic hidden").map_err(anyhow::Error::msg)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (d, a) = (env.obs_dim(), env.n_actions());
    let actor = match spec {
        PolicySpec::Mlp {
            hidden,
            previous_action: false,
        } => AnyActor::Mlp(MlpActor::new(d, hidden, a, &mut rng)),
        PolicySpec::Mlp {
            hidden,
            previous_action: true,
        } => AnyActor::Mlp(MlpActor::with_previous_action(d, hidden, a, &mut rng)),
        PolicySpec::Recurrent { gru, hidden } => {
            let actor = AnyActor::Recurrent(RecurrentActor::new(d, *gru, hidden, a, &mut rng));
            let critic = GruCritic::new(d, *gru, critic_hidden, &mut rng);
            return Ok((actor, Critic::Gru(critic)));
        }
        PolicySpec::Program(shape) => {
            anyhow::ensure!(
                env.n_actions() <= MAX_ACTIONS,
                "a program policy handles at most {MAX_ACTIONS} actions, this environment has {}",
                env.n_actions()
            );
            anyhow::ensure!(
                shape.leaf == LeafKind::Standard || is_hanoi(env),
                "program.leaf = shared is for Hanoi, whose actions move a disc from one peg to another; \
                 this environment's actions are not moves between objects (use program.leaf = standard)"
            );
            AnyActor::Program(ProgramActor::new(
                shape.clone(),
                env.obs_dim(),
                env.n_actions(),
                &mut rng,
            ))
        }
    };
    let critic = critic(spec.input_width(d, a), critic_hidden, &mut rng);
    Ok((actor, Critic::Mlp(critic)))
}

impl PolicySpec {
    /// Whether the policy's sizes are within the bounds training accepts (checked before
    /// anything is allocated for them).
    pub fn check_bounds(&self) -> std::result::Result<(), String> {
        match self {
            PolicySpec::Mlp { hidden, .. } => check_hidden(hidden, "hidden"),
            PolicySpec::Recurrent { gru, hidden } => {
                check_hidden(&[*gru], "gru")?;
                check_hidden(hidden, "hidden")
            }
            PolicySpec::Program(shape) => {
                let d = &shape.depths;
                let max = crate::policy::program::MAX_PROGRAM_DEPTH;
                if d.is_empty() || d.iter().any(|&x| !(1..=max).contains(&x)) || d.windows(2).any(|w| w[0] >= w[1]) {
                    return Err(format!(
                        "program depths {d:?}: 1 to {max}, strictly increasing, at least one"
                    ));
                }
                Ok(())
            }
        }
    }
}

/// Widths of an MLP's hidden layers within the bounds training accepts.
pub fn check_hidden(hidden: &[usize], what: &str) -> std::result::Result<(), String> {
    use crate::algo::{MAX_LAYERS, MAX_WIDTH};
    if hidden.is_empty() || hidden.len() > MAX_LAYERS || hidden.iter().any(|&h| !(1..=MAX_WIDTH).contains(&h)) {
        return Err(format!(
            "{what} {hidden:?}: 1 to {MAX_LAYERS} widths, each between 1 and {MAX_WIDTH}"
        ));
    }
    Ok(())
}

/// Whether `env` is a Hanoi variant (the family move-shared leaves are built for): its sizes and
/// its first feature's name.
fn is_hanoi(env: &AnyEnv) -> bool {
    MoveFeatures::for_sizes(env.obs_dim(), env.n_actions()).is_some()
        && env.feature_names().first().map(String::as_str) == Some("count_A")
}

/// [`build`], then a program's weights re-initialised as `program` says (leaf and condition
/// initialisation, the depth prior): the policy a fresh training run starts from.
pub fn fresh(
    spec: &PolicySpec,
    env: &AnyEnv,
    critic_hidden: &[usize],
    seed: u64,
    program: &ProgramConfig,
) -> Result<(AnyActor, Critic)> {
    let (mut actor, critic) = build(spec, env, critic_hidden, seed)?;
    let masks = feature_masks(program, env)?;
    if let Some(p) = actor.program_mut() {
        p.initialise(program);
        if program.uniform_depth_prior {
            p.set_uniform_depth_prior();
        }
        p.set_features(masks);
    }
    Ok((actor, critic))
}

/// A run resumed after its extraction: a fresh policy of the extracted shape `spec` (its
/// parameters are restored next) that keeps `like`'s restriction of the features
/// (`program.cond_features`, `program.leaf_features`), which no saved array carries; without
/// it the resumed program would learn on every feature.
pub fn rebuild_extracted(
    spec: &PolicySpec,
    env: &AnyEnv,
    critic_hidden: &[usize],
    like: &AnyActor,
) -> Result<(AnyActor, Critic)> {
    let (mut actor, critic) = build(spec, env, critic_hidden, 0)?;
    let masks = like.program().map(|p| p.features().clone()).unwrap_or_default();
    if let Some(p) = actor.program_mut() {
        p.set_features(masks);
    }
    Ok((actor, critic))
}

/// `program.cond_features` and `program.leaf_features` as flags per feature of `env`.
pub fn feature_masks(program: &ProgramConfig, env: &AnyEnv) -> Result<FeatureMasks> {
    Ok(FeatureMasks {
        cond: feature_mask("program.cond_features", &program.cond_features, env)?,
        leaf: feature_mask("program.leaf_features", &program.leaf_features, env)?,
    })
}

/// The setting `key`'s feature names as one flag per feature of `env` (`None` when empty:
/// every feature); a name ending in `*` stands for every feature it begins. An unknown name,
/// a pattern that matches none, or a feature named twice is an error that lists the
/// environment's names.
pub fn feature_mask(key: &str, names: &[String], env: &AnyEnv) -> Result<Option<Vec<bool>>> {
    if names.is_empty() {
        return Ok(None);
    }
    let all = env.feature_names();
    let mut mask = vec![false; all.len()];
    for name in names {
        let matches: Vec<usize> = match name.strip_suffix('*') {
            Some(prefix) => (0..all.len()).filter(|&i| all[i].starts_with(prefix)).collect(),
            None => all.iter().position(|n| n == name).into_iter().collect(),
        };
        anyhow::ensure!(
            !matches.is_empty(),
            "{key}: {name:?} is not a feature of this environment; its features are {}",
            all.join(", ")
        );
        for i in matches {
            anyhow::ensure!(!mask[i], "{key}: {:?} is listed twice", all[i]);
            mask[i] = true;
        }
    }
    Ok(Some(mask))
}
