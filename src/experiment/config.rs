//! A training run's configuration (`config.toml`): the method, what it trains on, and one
//! section per algorithm. How the settings are resolved from defaults, presets, files and
//! flags is [`super::resolve`]'s.

use serde::{Deserialize, Serialize};

use crate::algo::{ImitateConfig, PpoConfig, ReptileConfig, SearchConfig};
use crate::env::{Family, parse_variants};
use crate::policy::program::{LeafKind, ProgramConfig};

/// The training methods (SPEC §3.3). Each trains with its presets (`metaprl presets` lists
/// them; `metaprl config --method M --env E` prints a run's resolved settings).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// PPO with the paper's MLP actor-critic, trained on one variant.
    Ppo,
    /// A programmatic policy trained with PPO on one variant: bilevel search, extraction,
    /// fine-tuning ([program] cells = linear | gru).
    Prl,
    /// Reptile around PPO with the MLP policy over the training variants.
    ReptilePpo,
    /// Reptile around the programmatic policy with linear condition cells.
    ReptilePrl,
    /// The paper's method: Reptile around the programmatic policy with GRU conditions.
    ReptilePrlGru,
    /// The few-shot reference of `reproduce`: PPO from a fresh MLP for the few-shot budget on
    /// each evaluated variant (does a meta-learned start beat a random one?). It trains nothing
    /// itself (`train` refuses it).
    PpoScratch,
    /// A strong neural baseline: PPO with the MLP actor-critic reading the previous action's
    /// one-hot after the observation, on the mixture of the training variants.
    PpoMix,
    /// A strong neural baseline with memory: PPO with a GRU actor-critic whose state is carried
    /// through each episode, as sb3-contrib's RecurrentPPO, on the mixture of the training
    /// variants (replayed in 32-step pieces on Hanoi, one-step pieces from the stored states
    /// elsewhere: `metaprl presets`).
    RecurrentPpo,
    /// Not reinforcement learning: fit a policy ([imitate] policy) to the exact solver's
    /// actions on the training variants (steps: demonstration steps), the upper reference.
    Imitate,
    /// Not learning by gradient: the smallest program of the class ([program] cells and leaf)
    /// that plays the training variants optimally, by enumeration and exact fits on the
    /// solver's plans ([search]; steps: plan steps), as `metaprl synthesize`.
    ProgramSearch,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Ppo => "ppo",
            Method::Prl => "prl",
            Method::ReptilePpo => "reptile-ppo",
            Method::ReptilePrl => "reptile-prl",
            Method::ReptilePrlGru => "reptile-prl-gru",
            Method::PpoScratch => "ppo-scratch",
            Method::PpoMix => "ppo-mix",
            Method::RecurrentPpo => "recurrent-ppo",
            Method::Imitate => "imitate",
            Method::ProgramSearch => "program-search",
        }
    }

    pub const ALL: [Method; 10] = [
        Method::Ppo,
        Method::Prl,
        Method::ReptilePpo,
        Method::ReptilePrl,
        Method::ReptilePrlGru,
        Method::PpoScratch,
        Method::PpoMix,
        Method::RecurrentPpo,
        Method::Imitate,
        Method::ProgramSearch,
    ];

    /// Whether the method meta-learns over several variants.
    pub fn is_reptile(self) -> bool {
        matches!(self, Method::ReptilePpo | Method::ReptilePrl | Method::ReptilePrlGru)
    }

    /// Whether the policy is a program trained with PPO.
    pub fn is_program(self) -> bool {
        matches!(self, Method::Prl | Method::ReptilePrl | Method::ReptilePrlGru)
    }

    /// Whether its policy is a program, learned or searched: the programs' side of a comparison.
    pub fn plays_program(self) -> bool {
        self.is_program() || self == Method::ProgramSearch
    }
}

/// What every run names: method, environment, budget, seed.
#[derive(Clone, Debug, Serialize, Deserialize, clap::Args)]
pub struct RunArgs {
    /// Training method.
    #[arg(long, value_enum, default_value = "ppo")]
    pub method: Method,
    /// Variant to train on, e.g. hanoi:3, stacking:2, cartpole. Several (stacking:1-4) are
    /// Reptile's tasks and imitation's data; ppo and prl train one policy on their mixture, each
    /// episode playing the variant its seed draws (multi-task training).
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub env: Option<String>,
    /// Environment steps to train for.
    #[arg(long, default_value_t = 200_000, value_parser = clap::value_parser!(u64).range(1..=MAX_STEPS))]
    pub steps: u64,
    /// Seed of the weights, the sampling and the episodes (at most 2⁶³ − 1, as everywhere).
    #[arg(long, default_value_t = 0, value_parser = seed_parser())]
    pub seed: u64,
    /// Updates (single runs) or meta-iterations (Reptile) between resumable checkpoints: a kill
    /// loses at most this much (`train --resume` continues from the last one).
    #[arg(long, default_value_t = CHECKPOINT_EVERY, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub checkpoint_every: u64,
    /// Start from this checkpoint's actor and critic (a directory `train`, `imitate` or
    /// `reference` wrote) instead of fresh ones: fine-tune, meta-train or imitate from a learned or
    /// hand-built policy. It must be of the method's policy (a program with the method's cells,
    /// imitate's --policy, or an MLP of its widths) for the family's observation and actions. An
    /// extracted program skips the architecture search; the method's leaf and condition
    /// initialisation do not apply.
    #[arg(long, value_name = "CHECKPOINT_DIR")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub init: Option<String>,
}

/// Updates or meta-iterations between resumable checkpoints.
pub const CHECKPOINT_EVERY: u64 = 10;

fn default_checkpoint_every() -> usize {
    CHECKPOINT_EVERY as usize
}

/// The parser of every seed flag (`train`, `eval`, `show`, …): 0 to 2⁶³ − 1.
pub fn seed_parser() -> clap::builder::RangedU64ValueParser<u64> {
    clap::value_parser!(u64).range(0..=MAX_U64_SETTING)
}

crate::clap_defaults!(RunArgs);

/// The resolved configuration of a training run (`config.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub method: Method,
    pub env: String,
    pub steps: u64,
    pub seed: u64,
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: usize,
    /// The checkpoint the policy starts from ([`RunArgs::init`]); none: a fresh policy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<String>,
    #[serde(default)]
    pub ppo: PpoConfig,
    #[serde(default)]
    pub program: ProgramConfig,
    #[serde(default)]
    pub reptile: ReptileConfig,
    #[serde(default)]
    pub imitate: ImitateConfig,
    /// The program search's settings (left out of other methods' config.toml).
    #[serde(default, skip_serializing_if = "SearchConfig::is_default")]
    pub search: SearchConfig,
}

/// Every setting `train` takes as a flag, as clap parsed them (defaults where not given).
#[derive(Clone, Debug, clap::Args)]
pub struct TrainFlags {
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub ppo: PpoConfig,
    #[command(flatten)]
    pub program: ProgramConfig,
    #[command(flatten)]
    pub reptile: ReptileConfig,
    #[command(flatten)]
    pub imitate: ImitateConfig,
    #[command(flatten)]
    pub search: SearchConfig,
}

crate::clap_defaults!(TrainFlags);

/// The family an environment spec names (`None` if it names none: its error comes later).
pub fn family_of(env: &str) -> Option<Family> {
    parse_variants(env).ok().and_then(|v| v.first().map(|s| s.family))
}

/// Steps and seeds are at most 2⁶³ − 1 in every command: TOML integers are i64, and one rule
/// everywhere means a seed reads the same in `train`, `eval` and a config file.
pub const MAX_U64_SETTING: u64 = i64::MAX as u64;
/// An upper bound on a run's steps, far beyond any budget (the paper's largest is 5e6).
pub const MAX_STEPS: u64 = 1_000_000_000_000;

impl TrainConfig {
    /// Every setting checked in one place before anything is built: each section's own ranges
    /// (finite numbers, bounded sizes) and what depends on several (Reptile's budget).
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.ppo.validate()?;
        self.program.validate()?;
        self.reptile.validate()?;
        self.imitate.validate()?;
        self.search.validate()?;
        if self.method == Method::ProgramSearch && self.init.is_some() {
            return Err("program-search builds its program from nothing: it takes no --init".into());
        }
        if !(1..=MAX_STEPS).contains(&self.steps) {
            return Err(format!("steps must be between 1 and {MAX_STEPS}"));
        }
        if !(1..=1_000_000).contains(&self.checkpoint_every) {
            return Err("checkpoint_every must be between 1 and 1000000".into());
        }
        if self.seed > MAX_U64_SETTING {
            return Err(format!("seed must be at most {MAX_U64_SETTING}"));
        }
        let variants = crate::env::parse_variants(&self.env).map_err(|e| e.to_string())?;
        crate::policy::spec::feature_masks(&self.program, &variants[0].make()).map_err(|e| format!("{e:#}"))?;
        if self.program.leaf == LeafKind::Shared && !self.program.leaf_features.is_empty() {
            return Err(
                "program.leaf_features restricts standard leaves; move-shared leaves (program.leaf = shared) \
                        read their moves' features"
                    .into(),
            );
        }
        if self.program.leaf == LeafKind::Shared {
            if variants[0].family != Family::Hanoi {
                return Err(format!(
                    "program.leaf = shared is for Hanoi, whose actions move a disc from one peg to another; \
                     {}'s actions are not moves between objects (use program.leaf = standard)",
                    variants[0].family.name()
                ));
            }
            if self.ppo.normalize_obs {
                return Err(
                    "ppo.normalize_obs with program.leaf = shared is not supported: a shared weight reads a \
                     feature of every peg, so per-feature statistics cannot be folded into it"
                        .into(),
                );
            }
        }
        if self.ppo.normalize_obs {
            // The statistics start with the policy and are folded into it at the end, so a
            // start from a checkpoint (which reads raw features) cannot take them; model
            // selection would score θ under statistics that have since moved.
            if self.init.is_some() {
                return Err(
                    "ppo.normalize_obs needs a fresh policy: an --init checkpoint reads raw features \
                            (set --normalize-obs false: the GRU method's Stacking preset turns it on)"
                        .into(),
                );
            }
            if self.method == Method::Imitate {
                return Err("ppo.normalize_obs is PPO's; imitation fits raw features".into());
            }
            if self.method.is_reptile() && self.reptile.select_every > 0 {
                return Err(
                    "ppo.normalize_obs with reptile.select_every is not supported: set select_every = 0".into(),
                );
            }
        }
        if self.method.is_reptile() {
            // Each meta-iteration's inner run collects whole buffers: fewer steps than one
            // buffer per meta-iteration cannot be honoured (SPEC §3.2: steps / meta-iterations).
            let need = self.reptile.meta_iterations as u64 * self.ppo.buffer_size as u64;
            if self.steps < need {
                return Err(format!(
                    "{} with {} meta-iterations of at least one {}-step buffer needs steps ≥ {need} (got {}); \
                     lower --meta-iterations or raise --steps",
                    self.method.name(),
                    self.reptile.meta_iterations,
                    self.ppo.buffer_size,
                    self.steps
                ));
            }
        }
        Ok(())
    }
}
