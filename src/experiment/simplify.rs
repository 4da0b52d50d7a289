//! The simplification after training, wired (SPEC §2.2, [`policy::program::simplify`]): the
//! trained program plays greedy episodes on its training variants, from training seeds of their
//! own (never an evaluation variant or seed), the GRU state carried across the episodes of a
//! variant as evaluation carries it; the pass chooses the reading and simplifies on those
//! states; the checkpoint then holds the simplified program, `trained.safetensors` the weights
//! as trained, and `policy.json` what the pass did.
//!
//! [`policy::program::simplify`]: crate::policy::program::simplify

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use indicatif::ProgressBar;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, CheckpointMeta, Reading};
use super::eval::evaluate_observed;
use super::run::say;
use super::user_error;
use crate::env::{EnvSpec, episode_seed};
use crate::policy::program::ProgramActor;
use crate::policy::program::ir::Program;
use crate::policy::program::simplify::{self, Recorded, Sequence};
use crate::policy::spec::{AnyActor, PolicySpec};

/// The salt of the simplification's episode seeds: training seeds (top bit set) from a stream
/// of their own, apart from training's and model selection's.
const SALT: u64 = 0x5151_3B1F_1ED5_0000;
/// The salt of the perturbed episodes' seeds and random actions ([`record`]).
const EXPLORE_SALT: u64 = 0x5151_E7B1_0E5E_0000;

/// What `policy.json` records of the simplification after training.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimplifyRecord {
    /// The program's size (weighted terms, `metaprl program`'s header) as trained and as saved.
    pub size_before: usize,
    pub size_after: usize,
    /// The states of the training variants' greedy episodes the program was checked on.
    pub states: usize,
    /// The share of those states on which the trained program's crisp reading acts otherwise
    /// than its soft one (0: the crisp reading was chosen).
    pub crisp_disagreement: f64,
    /// The policy as trained, whose weights are in `trained.safetensors`.
    pub trained: PolicySpec,
}

/// A simplified program and what the pass did.
#[derive(Clone)]
pub struct Simplified {
    pub actor: ProgramActor,
    pub record: SimplifyRecord,
    pub reading: Reading,
    /// Replays the pass made, and its wall time (not recorded: not deterministic).
    pub checks: usize,
    pub seconds: f64,
}

impl Simplified {
    /// One line for the user.
    pub fn summary(&self) -> String {
        let r = &self.record;
        format!(
            "simplified the program from {} to {} terms, {} reading, checked on {} states of the training \
             variants (the crisp and soft readings differ on {:.1}% of them); {} replays, {:.1} s",
            r.size_before,
            r.size_after,
            self.reading.name(),
            r.states,
            100.0 * r.crisp_disagreement,
            self.checks,
            self.seconds
        )
    }
}

/// The greedy episodes of `actor` on `variants` (`episodes` each, training seeds of their own
/// under `seed`), one sequence per variant, its recurrent state carried across the episodes;
/// with `explore` > 0, as many again per variant in a sequence of their own in which each step
/// plays a uniformly random action with probability `explore` (the greedy action is what is
/// recorded): states off the greedy path, as DAgger visits (Ross et al., 2011).
pub fn record(actor: &mut ProgramActor, variants: &[EnvSpec], seed: u64, episodes: usize, explore: f64) -> Recorded {
    let n_actions = actor.n_actions();
    let mut sequences = Vec::new();
    for (v, spec) in variants.iter().enumerate() {
        for perturbed in [false, true] {
            if perturbed && explore <= 0.0 {
                continue;
            }
            let salt = if perturbed { EXPLORE_SALT } else { SALT };
            let mut rng = ChaCha8Rng::seed_from_u64(episode_seed(seed ^ salt, v, u64::MAX >> 2));
            let mut seq = Sequence::default();
            let seeds = (0..episodes as u64).map(|j| episode_seed(seed ^ salt, v, j));
            let on_step = |obs: &[f32], greedy: usize| {
                seq.obs.extend_from_slice(obs);
                seq.actions.push(greedy);
                if perturbed && rng.random_bool(explore) {
                    rng.random_range(0..n_actions)
                } else {
                    greedy
                }
            };
            evaluate_observed(actor, spec, seeds, on_step, |_| {});
            sequences.push(seq);
        }
    }
    Recorded { sequences }
}

/// How a program is simplified: on `episodes` greedy episodes per training variant
/// (`program.simplify_episodes`), and as many perturbed at `explore` (`simplify_explore`), by
/// the pass `pass` (`simplify_margin`, `simplify_refit_l1`, `simplify_crisp`,
/// `simplify_crisp_margin`, `simplify_margin_cap`, `simplify_crisp_first`, `simplify_eliminate`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    pub episodes: usize,
    pub explore: f64,
    pub pass: simplify::Options,
}

impl Settings {
    pub fn of(cfg: &crate::policy::program::ProgramConfig) -> Settings {
        Settings {
            episodes: cfg.simplify_episodes,
            explore: cfg.simplify_explore,
            pass: simplify::Options {
                keep: cfg.simplify_margin as f32,
                refit_l1: cfg.simplify_refit_l1 as f32,
                crisp: cfg.simplify_crisp,
                crisp_margin: cfg.simplify_crisp_margin as f32,
                margin_cap: cfg.simplify_margin_cap as f32,
                crisp_first: cfg.simplify_crisp_first,
                eliminate: cfg.simplify_eliminate,
            },
        }
    }
}

/// Simplify `trained`, an extracted program, on `s.episodes` greedy episodes per training
/// variant, as it plays (soft, or crisp if it was trained crisp).
pub fn simplify_program(trained: &ProgramActor, variants: &[EnvSpec], seed: u64, s: Settings) -> Result<Simplified> {
    let start = Instant::now();
    let mut playing = trained.clone();
    let rec = record(&mut playing, variants, seed, s.episodes, s.explore);
    let out = simplify::simplify_with(&Program::from_actor(trained)?, &rec, s.pass)?;
    let actor = out.program.to_actor()?;
    let record = SimplifyRecord {
        size_before: out.size_before,
        size_after: out.size_after,
        states: out.states,
        crisp_disagreement: out.crisp_disagreements as f64 / out.states.max(1) as f64,
        trained: PolicySpec::Program(trained.shape().clone()),
    };
    Ok(Simplified {
        actor,
        record,
        reading: out.program.reading,
        checks: out.checks,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Put a simplified program into a checkpoint being written to `dir` whose trained actor is
/// `actor`: `trained.safetensors` gets the weights as trained, `meta` and `actor` the
/// simplified program.
pub fn apply(dir: &Path, s: Simplified, meta: &mut CheckpointMeta, actor: &mut AnyActor) -> Result<()> {
    checkpoint::save_trained(dir, actor)?;
    meta.policy = PolicySpec::Program(s.actor.shape().clone());
    meta.reading = s.reading;
    meta.simplification = Some(s.record);
    *actor = AnyActor::Program(s.actor);
    Ok(())
}

/// At the end of training: simplify an extracted program (`program.simplify`) before the
/// checkpoint is saved; a search graph or an MLP is saved as it is.
pub fn after_training(
    dir: &Path,
    cfg: &crate::policy::program::ProgramConfig,
    variants: &[EnvSpec],
    seed: u64,
    meta: &mut CheckpointMeta,
    actor: &mut AnyActor,
    bar: &ProgressBar,
) -> Result<()> {
    let Some(program) = actor.program().filter(|p| cfg.simplify && p.shape().depths.len() == 1) else {
        return Ok(());
    };
    let s = simplify_program(program, variants, seed, Settings::of(cfg))?;
    say(bar, s.summary());
    apply(dir, s, meta, actor)
}

/// What `metaprl simplify` sets, each left at the run's `config.toml` (else the default) where
/// not given.
#[derive(Clone, Copy, Debug, Default, PartialEq, clap::Args)]
pub struct Overrides {
    /// Greedy episodes per training variant the program is checked on
    /// (`program.simplify_episodes`; default: the run's config.toml).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// With as many episodes again per variant in which each step plays a random action
    /// with this probability (`program.simplify_explore`; default: the run's config.toml).
    #[arg(long)]
    pub explore: Option<f64>,
    /// The share of the trained program's margin every checked state keeps
    /// (`program.simplify_margin`; default: the run's config.toml).
    #[arg(long)]
    pub margin: Option<f64>,
    /// The L1 penalty of the refit between rounds of dropping, 0 for none
    /// (`program.simplify_refit_l1`; default: the run's config.toml).
    #[arg(long)]
    pub refit_l1: Option<f64>,
    /// With the refit, try the crisp reading where the soft one was chosen
    /// (`program.simplify_crisp`; default: the run's config.toml).
    #[arg(long)]
    pub crisp: Option<bool>,
    /// With the crisp try, the least |logit| every condition read keeps on every checked
    /// state (`program.simplify_crisp_margin`; default: the run's config.toml).
    #[arg(long)]
    pub crisp_margin: Option<f64>,
    /// The most (nats) of its margin a checked state must keep, 0 for no cap
    /// (`program.simplify_margin_cap`; default: the run's config.toml).
    #[arg(long)]
    pub margin_cap: Option<f64>,
    /// With the crisp try, try it first, from the weights as trained
    /// (`program.simplify_crisp_first`; default: the run's config.toml).
    #[arg(long)]
    pub crisp_first: Option<bool>,
    /// With the refit, backward elimination after its rounds
    /// (`program.simplify_eliminate`; default: the run's config.toml).
    #[arg(long)]
    pub eliminate: Option<bool>,
}

/// `metaprl simplify DIR`: simplify the program of a finished run in place, from its weights as
/// trained (`trained.safetensors` if an earlier simplification left it, else the checkpoint's),
/// on its training variants and seed, at its `config.toml`'s `program.simplify_*` settings
/// (else the defaults) but where `set` says otherwise.
pub fn simplify_checkpoint(dir: &Path, set: Overrides) -> Result<Simplified> {
    let run = std::fs::read_to_string(dir.join("config.toml"))
        .ok()
        .and_then(|t| toml::from_str::<super::config::TrainConfig>(&t).ok())
        .map_or_else(crate::policy::program::ProgramConfig::default, |c| c.program);
    let cfg = crate::policy::program::ProgramConfig {
        simplify_episodes: set.episodes.unwrap_or(run.simplify_episodes),
        simplify_explore: set.explore.unwrap_or(run.simplify_explore),
        simplify_margin: set.margin.unwrap_or(run.simplify_margin),
        simplify_refit_l1: set.refit_l1.unwrap_or(run.simplify_refit_l1),
        simplify_crisp: set.crisp.unwrap_or(run.simplify_crisp),
        simplify_crisp_margin: set.crisp_margin.unwrap_or(run.simplify_crisp_margin),
        simplify_margin_cap: set.margin_cap.unwrap_or(run.simplify_margin_cap),
        simplify_crisp_first: set.crisp_first.unwrap_or(run.simplify_crisp_first),
        simplify_eliminate: set.eliminate.unwrap_or(run.simplify_eliminate),
        ..run
    };
    cfg.validate_simplify().map_err(user_error)?;
    let (mut meta, _, critic) = checkpoint::load(dir)?;
    let (_, mut trained) = checkpoint::load_trained(dir)?;
    let Some(program) = trained.program() else {
        return Err(user_error(format!(
            "{}: a {} policy is not a program",
            dir.display(),
            meta.method
        )));
    };
    if program.shape().depths.len() != 1 {
        return Err(user_error(format!(
            "{}: the run stopped before extraction (a search graph); only an extracted program simplifies",
            dir.display()
        )));
    }
    let variants = crate::env::parse_variants(&meta.env).map_err(|e| user_error(e.to_string()))?;
    let s = simplify_program(program, &variants, meta.seed, Settings::of(&cfg))?;
    apply(dir, s.clone(), &mut meta, &mut trained)?;
    checkpoint::save(dir, &meta, &trained, &critic)?;
    Ok(s)
}
