//! A training run's configuration: defaults, then a TOML file, then command-line flags, each
//! overriding the one before; the resolved whole is written beside the results.

use std::path::Path;

use anyhow::Result;
use clap::ArgMatches;
use clap::parser::ValueSource;
use serde::{Deserialize, Serialize};

use super::user_error;
use crate::algo::{ImitateConfig, PpoConfig, ReptileConfig};
use crate::env::{Family, parse_variants};
use crate::policy::program::{CellKind, ProgramConfig};

/// The training methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// PPO with the paper's MLP actor-critic, trained on one variant.
    Ppo,
    /// A programmatic policy trained with PPO on one variant: bilevel search, extraction,
    /// fine-tuning ([program] cells = linear | gru).
    Prl,
    /// Reptile around PPO with the MLP policy over the training variants (inner lr 1e-5).
    ReptilePpo,
    /// Reptile around the programmatic policy with linear cells (inner actor lr 2e-3, critic
    /// 1e-4; search from a uniform depth prior, zero condition weights: README, "Defaults that
    /// differ from SPEC").
    ReptilePrl,
    /// The paper's method: Reptile around the programmatic policy with GRU conditions (inner
    /// actor lr 2e-3, critic 4e-4, uniform depth prior, reward scaling, buffer 500, each step
    /// replayed from its stored state: README, "Defaults that differ from SPEC").
    ReptilePrlGru,
    /// Not reinforcement learning: fit a policy ([imitate] policy) to the exact solver's
    /// actions on the training variants (steps: demonstration steps), the upper reference.
    Imitate,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Ppo => "ppo",
            Method::Prl => "prl",
            Method::ReptilePpo => "reptile-ppo",
            Method::ReptilePrl => "reptile-prl",
            Method::ReptilePrlGru => "reptile-prl-gru",
            Method::Imitate => "imitate",
        }
    }

    pub const ALL: [Method; 6] = [
        Method::Ppo,
        Method::Prl,
        Method::ReptilePpo,
        Method::ReptilePrl,
        Method::ReptilePrlGru,
        Method::Imitate,
    ];

    /// Whether the method meta-learns over several variants.
    pub fn is_reptile(self) -> bool {
        matches!(self, Method::ReptilePpo | Method::ReptilePrl | Method::ReptilePrlGru)
    }

    /// Whether the policy is a program trained with PPO.
    pub fn is_program(self) -> bool {
        matches!(self, Method::Prl | Method::ReptilePrl | Method::ReptilePrlGru)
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
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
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

fn default_checkpoint_every() -> usize {
    10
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
}

crate::clap_defaults!(TrainFlags);

/// Put `cli`'s values into `table` where the flag was given or the table lacks the key.
fn overlay<T: Serialize>(cli: &T, matches: &ArgMatches, table: &mut toml::Table) -> Result<()> {
    let cli = toml::Table::try_from(cli)?;
    for (key, value) in cli {
        let from_flag = matches!(matches.value_source(&key), Some(ValueSource::CommandLine));
        if from_flag || !table.contains_key(&key) {
            table.insert(key, value);
        }
    }
    Ok(())
}

/// Read a TOML config file into a table, with errors naming the file.
pub fn read_table(path: &Path) -> Result<toml::Table> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| user_error(format!("{}: cannot read the config file: {e}", path.display())))?;
    text.parse::<toml::Table>()
        .map_err(|e| user_error(format!("{}: {e}", path.display())))
}

/// Take section `name` out of `table` (empty if absent).
fn section(table: &mut toml::Table, name: &str, origin: &str) -> Result<toml::Table> {
    match table.remove(name) {
        Some(toml::Value::Table(t)) => Ok(t),
        Some(_) => Err(user_error(format!("{origin}: '{name}' must be a table ([{name}])"))),
        None => Ok(toml::Table::new()),
    }
}

/// A value chosen by a flag, else by the file, else the default.
fn chosen<T: for<'de> Deserialize<'de>>(flag: Option<T>, file: Option<&toml::Value>, default: T) -> T {
    flag.or_else(|| file.and_then(|v| v.clone().try_into().ok()))
        .unwrap_or(default)
}

/// Method presets (SPEC §3.3), applied under the file and the flags: for each section (`""`
/// for the top level), the keys it sets. Reptile methods train for the paper's 5e6 steps unless
/// told otherwise: their 250 meta-iterations need at least 250 buffers. The GRU method's
/// recurrent buffer (SPEC §3.1: 500 steps; chunks: [`gru_chunks`]) applies wherever GRU cells
/// are used. Reptile's inner runs keep their learning rate constant: the meta learning rate is
/// what decays *(authors' code)*. `family` is the environment family trained on, where a
/// setting was chosen per family (`None`: no family preset, as for an environment that does not
/// parse: its error comes later).
pub fn preset(
    method: Method,
    cells: CellKind,
    family: Option<Family>,
) -> Vec<(&'static str, &'static str, toml::Value)> {
    use toml::Value::{Boolean as B, Float as F, Integer as I, String as S};
    let mut out = Vec::new();
    // (inner actor, inner critic) learning rates. SPEC §3.3 gives ReptilePRL 1e-4 and the GRU
    // method 4e-4 for both; the screening (`results/study/stacking-prl/`, `hanoi-gru/`: paper
    // budgets, seeds 100–101) moved their
    // actors to 2e-3 with a uniform depth prior (below): with SPEC's rates and prior ReptilePRL
    // solves Stacking 1 only and the GRU method Hanoi 1–2; with these, Stacking 1–2 (1–3 in one
    // seed) and Hanoi 1–3, optimally in both seeds. The critics keep SPEC's rates.
    let lr = match method {
        Method::ReptilePpo => Some((1e-5, 1e-5)),
        Method::ReptilePrl => Some((2e-3, 1e-4)),
        Method::ReptilePrlGru => Some((2e-3, 4e-4)),
        Method::Ppo | Method::Prl | Method::Imitate => None,
    };
    if method.is_reptile() {
        out.push(("", "steps", I(5_000_000)));
    }
    if method == Method::Imitate {
        out.push(("", "steps", I(8192)));
    }
    // Single-task PRL with linear cells (`results/study/prl-stacking2/`: `stacking:2`, seeds 100–104): at
    // SPEC's PPO rate 3e-4 and 200k steps no seed solves its variant (1e6 steps: 0 of 5 optimal);
    // at 2e-3, 500k steps make 5 of 5 optimal with conditions (200k: 0 of 5). 1e6 for margin.
    if method == Method::Prl && cells == CellKind::Linear {
        out.extend([("", "steps", I(1_000_000)), ("ppo", "actor_lr", F(2e-3))]);
    }
    if let Some((actor, critic)) = lr {
        out.extend([
            ("ppo", "actor_lr", F(actor)),
            ("ppo", "critic_lr", F(critic)),
            ("ppo", "lr_decay", B(false)),
        ]);
    }
    if matches!(method, Method::ReptilePrl | Method::ReptilePrlGru) {
        out.push(("program", "uniform_depth_prior", B(true)));
    }
    // Zero condition weights for ReptilePRL, from the screening (paper budgets, seeds
    // 100–104, `results/study/cond-init/`): on Hiking every seed then solves unseen variants
    // zero-shot (1–8 in 2 of 5, random-subset success 0.38 on average against 0.12), on
    // Stacking 1–3 in 3 of 5 seeds (against 1), on Hanoi the same. The GRU method was mixed
    // (Hiking and Hanoi worse in some seeds): it keeps N(0, 1/D).
    if method == Method::ReptilePrl {
        out.push(("program", "cond_init", S("zero".into())));
    }
    // A sparsity penalty on ReptilePRL's extracted program, on Stacking only, from the
    // screening (paper budget, seeds 100–104, `results/study/l1/`): at l1 = 1e-4 every seed plays
    // one to three variants more zero-shot (1–5 / 1–5 / 1–3,5 / 1–4 / 1–3 against 1–3 / 1–3 / 1,2
    // / 1–3 / 1,2); 3e-4 gains less, 1e-3 loses variants. On Hiking it costs variants in 4 of 5
    // seeds, on Hanoi it changes nothing: it keeps none.
    if method == Method::ReptilePrl && family == Some(Family::Stacking) {
        out.push(("ppo", "l1", F(1e-4)));
    }
    // The same penalty for the GRU method on Stacking, stronger, from the screening of
    // its mixture inner runs with one-step replay (paper budget, seeds 100–104,
    // `results/study/l1-mixture/`). What it answers: on an unseen nested variant the greedy
    // program's first wrong move is `stack` on a cell without the next plate in all 15 failing
    // variants of the four seeds that learn (`deviations.txt`): leaves that read every route
    // cell and pile slot see more plates and larger pile values than any training state held.
    // Zero-shot, nested: 1–4 / none / 1–4 / 1–4 / 1–5 without it (random subsets of 5–8 .33 /
    // 0 / .30 / .17 / .22), 1–8 / none / 1–8 / 1–5,8 / 1–5 at 3e-4 (random .90 / 0 / 1.00 / .95
    // / .40); 1e-4 plays fewer variants, 1e-3 and 3e-3 lose training variants; on Hanoi 3e-4
    // and 1e-3 play what no penalty does. (With one variant per inner run it had changed
    // nothing.) ReptilePRL at 3e-4 or 1e-3 was no clear gain over its 1e-4.
    // With it, a smaller entropy bonus for the GRU method on Stacking (SPEC §3.1: 0.01), from
    // the probes around that penalty (paper budget, `results/study/gru-stacking-probes/`):
    // on the ten screening seeds 100–109, entropy 0.005 plays 1–8 nested zero-shot in 6 seeds
    // against 4, with random-subset success on 5–8 .72 on average against .60 (every Stacking
    // goal met in 2 seeds against 1); 0, 0.02 and 0.03 play less than 0.01 on seeds 100–104,
    // and so do 0.0025 and 0.0075 on 100–109 (.52, .50): a narrow optimum, partly the draw.
    // And observation normalisation (`ppo.normalize_obs`, the authors' code; SPEC §3.1: off),
    // from the study of it (paper budget, `results/study/obs-norm/`): the GRU method on
    // Stacking, screening seeds 100–109, every Stacking goal met in 6 seeds against 3 at the
    // preset without it, random-subset success on 5–8 .89 on average against .79 (1–8 nested in
    // 6 against 6). On Hiking it costs the GRU method its unseen variants (1–4 / 1–5 / 1–4
    // against 1–8 in 3 of 3 seeds 100–102), on Hanoi it changes at most one variant, and
    // ReptilePRL (3 seeds per family) shows no clear gain anywhere: it stays off there.
    if method == Method::ReptilePrlGru && family == Some(Family::Stacking) {
        out.extend([
            ("ppo", "l1", F(3e-4)),
            ("ppo", "ent_coef", F(0.005)),
            ("ppo", "normalize_obs", B(true)),
        ]);
    }
    // The trained program plays each feature clipped to the range it took in training
    // (`program.clip_to_seen`, not in the paper), for both Reptile program methods, from the
    // screening (the same checkpoints played with and without it, `results/study/clip/`).
    // On Stacking an unseen variant's pile reads larger values than training saw (pile_1 =
    // (k−1)/k > 3/4), which the linear expressions extrapolate into `stack` on an empty cell;
    // clipped, they read the nearest value seen. The GRU method at its preset, screening seeds
    // 100–114: 1–8 nested zero-shot in 10 seeds against 9, random-subset success on 5–8 .85 on
    // average against .77, every Stacking goal met in 5 against 4, no seed worse; ReptilePRL at
    // its preset, seeds 100–109: .48 against .46, no seed worse. On Hanoi and Hiking (seeds
    // 100–104, both methods) every variant plays the same either way. Training is unchanged
    // (the clip applies once it has stopped), and so are few-shot results (fine-tuning plays
    // unclipped).
    if matches!(method, Method::ReptilePrl | Method::ReptilePrlGru) {
        out.push(("program", "clip_to_seen", B(true)));
    }
    // Inner runs on the mixture of the training variants, with Nichol et al.'s SGD outer step
    // θ ← θ + ε·(θ_fast − θ), ε = 1 decayed to 0 (not in the paper), for ReptilePRL, from the
    // screening (paper budget, seeds 100–104, `results/study/inner-mixture/`): on Hiking
    // 1–8 zero-shot in 5 of 5 seeds with every random subset of 5–8 played (success 1.00,
    // 1.00–1.03 × optimal), against 1–8 in 2 of 5 (random .48 on average); on Stacking 1–4 or
    // more in 5 of 5 (1–8 in one) with random-subset success .52 on average, against .02; on
    // Hanoi 1–3 in 4 of 5 against 1,2 in 5 of 5. Adam's outer step on the same inner runs stays
    // within its travel bound and plays less (Stacking: variant 1 alone in 4 of 5 seeds).
    // The GRU method has it too: on Hiking 1–8 in 4 of 5 screening seeds with every random
    // subset played (against 1–8 in none; random .28), on Hanoi 1–3 / 1–4 / 1–4 / 1–3 / 1–3
    // (against 1,2 in 4 of 5, 1–3). On Stacking its inner runs on the mixture never finished an
    // episode while it backpropagated through time (no variant played); with one-step replay
    // ([`gru_chunks`], `results/study/one-step-replay/`) it plays 1–4 / none / 1–4 / 1–4 / 1–5
    // (random subsets of 5–8: .33 / 0 / .30 / .17 / .22), against 1,2 / 1,2 / 1,3 / 1–3 / 1,2
    // (random 0) with one variant per inner run.
    let mixture_inner = matches!(method, Method::ReptilePrl | Method::ReptilePrlGru);
    if mixture_inner {
        out.extend([
            ("reptile", "inner_task", S("mixture".into())),
            ("reptile", "outer", S("sgd".into())),
            ("reptile", "meta_lr", F(1.0)),
        ]);
    }
    // Model selection on the training variants (`reptile.select_every`, not in the paper) for the
    // program methods on Hanoi and Hiking, from the screening (paper budget, seeds 100–104,
    // `results/study/select/`): on Hiking ReptilePRL's random-subset success on 5–8 rises from
    // 0.38 to 0.48 on average and the GRU method's from 0.02 to 0.28; on Hanoi the GRU method
    // gains a variant in one seed and ReptilePRL plays the same. On Stacking θ fails part of
    // the random training layouts of nearly every training variant (scores 0–0.25 for
    // ReptilePRL), so the score chooses among failing θs by chance: ReptilePRL loses variants
    // in 5 of 5 seeds; it stays off there.
    if matches!(method, Method::ReptilePrl | Method::ReptilePrlGru)
        && matches!(family, Some(Family::Hanoi | Family::Hiking))
    {
        out.push(("reptile", "select_every", I(1)));
    }
    let cells = if method == Method::ReptilePrlGru {
        CellKind::Gru
    } else {
        cells
    };
    if method == Method::ReptilePrlGru {
        out.push(("program", "cells", S("gru".into())));
        // Reward scaling (SPEC §3.1 option; the authors' code), from the screening at paper
        // budgets, seeds 100–101 (`results/study/axes/`): without it the GRU method's inner runs never solve
        // Stacking 1 (zero-shot: no variant in either seed); with it Stacking 1–4 / 1–2 (Hanoi
        // 1–2 in both seeds, against 1–3 without). ReptilePRL was indifferent then (next).
        out.push(("ppo", "scale_rewards", B(true)));
    }
    // Reward scaling for ReptilePRL on Stacking, from the screening with the mixture
    // inner runs (paper budget, seeds 100–104, `results/study/l1-mixture/prl-scale/`):
    // zero-shot, nested, 1–8 / 1–6 / 1–4 / 1–5 / 1–8 (random subsets of 5–8 1.00 / .55 / .28 /
    // .57 / 1.00) against 1–4 / 1–8 / 1–4 / 1–5 / 1–4 (.35 / 1.00 / .42 / .60 / .25): every Stacking
    // goal met in two seeds against one, 31 nested variants against 25, two seeds worse.
    // Other families not screened: they keep SPEC's off.
    if method == Method::ReptilePrl && family == Some(Family::Stacking) {
        out.push(("ppo", "scale_rewards", B(true)));
    }
    if method.is_program() && cells == CellKind::Gru {
        let (chunks, per_minibatch) = gru_chunks(family);
        out.extend([
            ("ppo", "buffer_size", I(GRU_BUFFER as i64)),
            ("ppo", "chunks", I(chunks as i64)),
            ("ppo", "chunks_per_minibatch", I(per_minibatch as i64)),
        ]);
    }
    out
}

/// The GRU programs' rollout buffer (SPEC §3.1: 500 steps).
pub const GRU_BUFFER: usize = 500;

/// How the GRU programs' buffer is cut for training on `family`: (chunks, chunks per
/// minibatch). Each chunk is replayed from the state the rollout stored at its start, with
/// backpropagation through time over the chunk.
///
/// SPEC §3.1: 16 chunks of 31–32 steps, 2 a minibatch. Measured
/// (`results/study/one-step-replay/single-runs.txt`): with those chunks PRL with GRU conditions
/// (the GRU method's inner settings) unlearns Stacking-2 in 3 of 5 seeds (success falls from
/// the random policy's 0.1–0.3 to 0 by 80k steps, with one epoch or without gradient clipping
/// too) and stalls at 0.6 in a fourth; chunks of 2 steps learn, of 8 unlearn. One-step chunks,
/// which replay every step from its stored state and pass no gradient back through time, reach
/// success 1.00 by 80k steps in 5 of 5 (mean length 8–9 at 200k). So on Stacking and Hiking the
/// buffer is cut into one-step chunks, 63 a minibatch (the 62–63 steps of SPEC's two chunks, so
/// an epoch keeps its 8 minibatches): the GRU method's inner runs on the Stacking mixture then
/// finish their episodes in 4 of 5 screening seeds (against 0 of 5) and it plays Hiking 1–8
/// with every random subset of 5–8 in 5 of 5 (against 4 of 5). On Hanoi, whose GRU programs need a memory, SPEC's
/// chunks play more: 1–3 / 1–4 / 1–4 / 1–3 / 1–3 against 1–3 / 1,2 / 1–3 / 1–3 / 1–3.
pub fn gru_chunks(family: Option<Family>) -> (usize, usize) {
    match family {
        Some(Family::Hanoi) => {
            let spec = PpoConfig::default();
            (spec.chunks, spec.chunks_per_minibatch)
        }
        _ => (GRU_BUFFER, 63),
    }
}

/// The family an environment spec names (`None` if it names none: its error comes later).
pub fn family_of(env: &str) -> Option<Family> {
    parse_variants(env).ok().and_then(|v| v.first().map(|s| s.family))
}

/// Resolve defaults ← method preset ← `file` ← flags into a [`TrainConfig`].
pub fn resolve(flags: &TrainFlags, matches: &ArgMatches, file: Option<&Path>) -> Result<TrainConfig> {
    let table = match file {
        Some(path) => read_table(path)?,
        None => toml::Table::new(),
    };
    let origin = file.map_or("the command line".to_string(), |p| p.display().to_string());
    resolve_table(table, &origin, flags, matches)
}

/// Resolve defaults ← method preset ← the TOML `text` (a `--config` file's) into a
/// [`TrainConfig`], with errors naming `origin`.
pub fn from_toml_text(text: &str, origin: &str) -> Result<TrainConfig> {
    let table = text
        .parse::<toml::Table>()
        .map_err(|e| user_error(format!("{origin}: {e}")))?;
    resolve_table(table, origin, &TrainFlags::default(), &ArgMatches::default())
}

fn resolve_table(
    mut table: toml::Table,
    origin: &str,
    flags: &TrainFlags,
    matches: &ArgMatches,
) -> Result<TrainConfig> {
    let TrainFlags {
        run,
        ppo,
        program,
        reptile,
        imitate,
    } = flags;
    let origin = origin.to_string();
    let flag = |id: &str| matches!(matches.value_source(id), Some(ValueSource::CommandLine));
    let mut ppo_table = section(&mut table, "ppo", &origin)?;
    let mut program_table = section(&mut table, "program", &origin)?;
    let mut reptile_table = section(&mut table, "reptile", &origin)?;
    let mut imitate_table = section(&mut table, "imitate", &origin)?;
    let method = chosen(flag("method").then_some(run.method), table.get("method"), run.method);
    let cells = chosen(
        flag("cells").then_some(program.cells),
        program_table.get("cells"),
        program.cells,
    );
    let env = match table.get("env").and_then(toml::Value::as_str) {
        Some(file_env) if !flag("env") => Some(file_env.to_string()),
        _ => run.env.clone(),
    };
    for (sec, key, value) in preset(method, cells, env.as_deref().and_then(family_of)) {
        let t = match sec {
            "" => &mut table,
            "ppo" => &mut ppo_table,
            "program" => &mut program_table,
            "imitate" => &mut imitate_table,
            _ => &mut reptile_table,
        };
        if !(flag(key) || t.contains_key(key)) {
            t.insert(key.into(), value);
        }
    }
    overlay(run, matches, &mut table)?;
    overlay(ppo, matches, &mut ppo_table)?;
    overlay(program, matches, &mut program_table)?;
    overlay(reptile, matches, &mut reptile_table)?;
    overlay(imitate, matches, &mut imitate_table)?;
    table.insert("ppo".into(), toml::Value::Table(ppo_table));
    table.insert("program".into(), toml::Value::Table(program_table));
    table.insert("reptile".into(), toml::Value::Table(reptile_table));
    table.insert("imitate".into(), toml::Value::Table(imitate_table));
    if !table.contains_key("env") {
        return Err(user_error(
            "no environment given: pass --env (e.g. --env hanoi:3) or set env in the config file",
        ));
    }
    let cfg: TrainConfig = table.try_into().map_err(|e| user_error(format!("{origin}: {e}")))?;
    cfg.validate().map_err(|e| user_error(format!("{origin}: {e}")))?;
    Ok(cfg)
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
        if !self.program.cond_features.is_empty() {
            crate::policy::agent::cond_feature_mask(&self.program.cond_features, &variants[0].make())
                .map_err(|e| format!("{e:#}"))?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{CommandFactory, FromArgMatches, Parser};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        flags: TrainFlags,
    }

    fn resolve_with(args: &[&str], file: Option<&str>) -> Result<TrainConfig> {
        let matches = Cli::command().try_get_matches_from(std::iter::once("x").chain(args.iter().copied()))?;
        let cli = Cli::from_arg_matches(&matches)?;
        // A directory of this call's own: tests run in parallel.
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("config.toml");
        if let Some(text) = file {
            std::fs::write(&path, text)?;
        }
        resolve(&cli.flags, &matches, file.map(|_| path.as_path()))
    }

    #[test]
    fn flags_override_file_which_overrides_defaults() {
        let file = "env = \"hanoi:3\"\nsteps = 5000\n[ppo]\nepochs = 7\nactor_lr = 0.001\n";
        let cfg = resolve_with(&["--epochs", "3"], Some(file)).unwrap();
        assert_eq!(
            (cfg.env.as_str(), cfg.steps, cfg.ppo.epochs, cfg.ppo.actor_lr),
            ("hanoi:3", 5000, 3, 0.001)
        );
        assert_eq!(cfg.ppo.minibatch_size, 64, "default kept");
        let cfg = resolve_with(&["--env", "stacking:2"], Some(file)).unwrap();
        assert_eq!(cfg.env, "stacking:2");
        assert_eq!(PpoConfig::default().buffer_size, 2048);
    }

    #[test]
    fn gru_preset_sits_under_file_and_flags() {
        let chunking = |env: &str| {
            let cfg = resolve_with(&["--env", env, "--method", "prl", "--cells", "gru"], None).unwrap();
            (cfg.ppo.buffer_size, cfg.ppo.chunks, cfg.ppo.chunks_per_minibatch)
        };
        assert_eq!(chunking("hanoi:2"), (500, 16, 2), "SPEC's chunks on Hanoi");
        for env in ["stacking:2", "hiking:1-4"] {
            assert_eq!(
                chunking(env),
                (500, 500, 63),
                "{env}: one-step chunks, SPEC's steps per minibatch"
            );
        }
        let cfg = resolve_with(
            &[
                "--env",
                "hanoi:2",
                "--method",
                "prl",
                "--cells",
                "gru",
                "--buffer-size",
                "640",
            ],
            None,
        )
        .unwrap();
        assert_eq!(cfg.ppo.buffer_size, 640);
        let file = "env = \"stacking:2\"\nmethod = \"prl\"\n[program]\ncells = \"gru\"\n[ppo]\nchunks = 8\n";
        let err = resolve_with(&[], Some(file)).unwrap_err().to_string();
        assert!(
            err.contains("chunks_per_minibatch (63) must be between 1 and chunks (8): set both"),
            "{err}"
        );
        let file = format!("{file}chunks_per_minibatch = 2\n");
        let cfg = resolve_with(&[], Some(&file)).unwrap();
        assert_eq!(
            (cfg.ppo.buffer_size, cfg.ppo.chunks, cfg.ppo.chunks_per_minibatch),
            (500, 8, 2)
        );
        let cfg = resolve_with(&["--env", "hanoi:2", "--method", "prl"], None).unwrap();
        assert_eq!(cfg.ppo.buffer_size, 2048, "linear cells keep PPO's buffer");
    }

    #[test]
    fn reptile_presets_follow_the_paper_table() {
        let cfg = resolve_with(&["--env", "stacking:1-4", "--method", "reptile-prl-gru"], None).unwrap();
        assert_eq!(
            (cfg.ppo.actor_lr, cfg.ppo.buffer_size, cfg.program.cells),
            (2e-3, 500, CellKind::Gru)
        );
        assert_eq!((cfg.ppo.critic_lr, cfg.program.uniform_depth_prior), (4e-4, true));
        assert!(cfg.ppo.scale_rewards, "the GRU method scales rewards");
        // The SGD outer step of the mixture preset, ε = 1 → 0 (SPEC: 2e-2).
        assert_eq!((cfg.reptile.meta_iterations, cfg.reptile.meta_lr), (250, 1.0));
        let cfg = resolve_with(
            &[
                "--env",
                "stacking:1-4",
                "--method",
                "reptile-ppo",
                "--actor-lr",
                "0.001",
            ],
            None,
        )
        .unwrap();
        assert_eq!(
            (cfg.ppo.actor_lr, cfg.ppo.critic_lr, cfg.ppo.lr_decay),
            (0.001, 1e-5, false)
        );
        let cfg = resolve_with(&["--env", "hanoi:1-4", "--method", "reptile-prl"], None).unwrap();
        assert_eq!(
            (
                cfg.ppo.actor_lr,
                cfg.ppo.critic_lr,
                cfg.program.cells,
                cfg.ppo.buffer_size
            ),
            (2e-3, 1e-4, CellKind::Linear, 2048)
        );
        // PPO on several variants trains one policy on their mixture (`env::Mixture`).
        let cfg = resolve_with(&["--env", "hanoi:1-4"], None).unwrap();
        assert_eq!(
            (cfg.method, cfg.env.as_str(), cfg.ppo.actor_lr),
            (Method::Ppo, "hanoi:1-4", 3e-4)
        );
    }

    #[test]
    fn the_sparsity_preset_is_the_program_methods_on_stacking_only() {
        let l1 = |args: &[&str], file: Option<&str>| resolve_with(args, file).unwrap().ppo.l1;
        let prl = ["--method", "reptile-prl", "--env"];
        assert_eq!(l1(&[&prl[..], &["stacking:1-4"]].concat(), None), 1e-4);
        for env in ["hiking:1-4", "hanoi:1-4"] {
            assert_eq!(l1(&[&prl[..], &[env]].concat(), None), 0.0, "{env}");
        }
        let gru = ["--method", "reptile-prl-gru", "--env"];
        assert_eq!(l1(&[&gru[..], &["stacking:1-4"]].concat(), None), 3e-4);
        for env in ["hiking:1-4", "hanoi:1-4"] {
            assert_eq!(l1(&[&gru[..], &[env]].concat(), None), 0.0, "{env}");
        }
        assert_eq!(l1(&["--method", "prl", "--env", "stacking:2"], None), 0.0);
        // The family is the one trained on, wherever the environment is given.
        let file = "method = \"reptile-prl\"\nenv = \"stacking:1-4\"\n";
        assert_eq!(l1(&[], Some(file)), 1e-4);
        assert_eq!(l1(&["--env", "hiking:1-4"], Some(file)), 0.0, "the flag's env wins");
        // And it sits under the file and the flags like every preset.
        assert_eq!(l1(&[&prl[..], &["stacking:1-4", "--l1", "0"]].concat(), None), 0.0);
        let file0 = "method = \"reptile-prl\"\nenv = \"stacking:1-4\"\n[ppo]\nl1 = 0.0\n";
        assert_eq!(l1(&[], Some(file0)), 0.0);
    }

    #[test]
    fn the_gru_method_has_a_smaller_entropy_bonus_on_stacking_only() {
        let ent = |args: &[&str]| resolve_with(args, None).unwrap().ppo.ent_coef;
        let gru = ["--method", "reptile-prl-gru", "--env"];
        assert_eq!(ent(&[&gru[..], &["stacking:1-4"]].concat()), 0.005);
        for env in ["hiking:1-4", "hanoi:1-4"] {
            assert_eq!(ent(&[&gru[..], &[env]].concat()), 0.01, "{env}");
        }
        for method in ["reptile-prl", "reptile-ppo", "ppo"] {
            assert_eq!(ent(&["--method", method, "--env", "stacking:1-4"]), 0.01, "{method}");
        }
        let flag = [&gru[..], &["stacking:1-4", "--ent-coef", "0.01"]].concat();
        assert_eq!(ent(&flag), 0.01, "a flag overrides the preset");
    }

    #[test]
    fn the_gru_method_normalises_observations_on_stacking_only() {
        let norm = |args: &[&str]| resolve_with(args, None).unwrap().ppo.normalize_obs;
        assert!(norm(&["--method", "reptile-prl-gru", "--env", "stacking:1-4"]));
        // Hanoi and Hiking select θ (reptile.select_every), which the normalisation refuses.
        for env in ["hiking:1-4", "hanoi:1-4"] {
            assert!(!norm(&["--method", "reptile-prl-gru", "--env", env]), "{env}");
        }
        for method in ["reptile-prl", "reptile-ppo", "ppo", "prl"] {
            assert!(!norm(&["--method", method, "--env", "stacking:1-4"]), "{method}");
        }
        let off = [
            "--method",
            "reptile-prl-gru",
            "--env",
            "stacking:1-4",
            "--normalize-obs",
            "false",
        ];
        assert!(!norm(&off), "a flag overrides the preset");
    }

    #[test]
    fn the_reptile_program_methods_clip_their_inputs() {
        let clip = |args: &[&str]| resolve_with(args, None).unwrap().program.clip_to_seen;
        for method in ["reptile-prl", "reptile-prl-gru"] {
            for env in ["stacking:1-4", "hiking:1-4", "hanoi:1-4"] {
                assert!(clip(&["--method", method, "--env", env]), "{method} {env}");
            }
            let flag = ["--method", method, "--env", "stacking:1-4", "--clip-to-seen", "false"];
            assert!(!clip(&flag), "a flag overrides the preset");
        }
        for method in ["prl", "imitate", "reptile-ppo", "ppo"] {
            assert!(!clip(&["--method", method, "--env", "stacking:2"]), "{method}");
        }
    }

    #[test]
    fn reward_scaling_is_preset_for_the_gru_method_and_reptile_prl_on_stacking() {
        let scale = |args: &[&str]| resolve_with(args, None).unwrap().ppo.scale_rewards;
        for env in ["stacking:1-4", "hanoi:1-4", "hiking:1-4"] {
            assert!(scale(&["--method", "reptile-prl-gru", "--env", env]), "{env}");
            assert_eq!(
                scale(&["--method", "reptile-prl", "--env", env]),
                env.starts_with("stacking"),
                "{env}"
            );
            assert!(!scale(&["--method", "reptile-ppo", "--env", env]), "{env}");
        }
        assert!(!scale(&["--method", "prl", "--env", "stacking:2"]));
        assert!(!scale(&[
            "--method",
            "reptile-prl",
            "--env",
            "stacking:1-4",
            "--scale-rewards",
            "false"
        ]));
    }

    #[test]
    fn mixture_inner_runs_are_preset_for_reptile_prl_and_the_gru_method() {
        use crate::algo::{InnerTask, Outer};
        let reptile = |args: &[&str]| {
            let r = resolve_with(args, None).unwrap().reptile;
            (r.inner_task, r.outer, r.meta_lr)
        };
        for env in ["hanoi:1-4", "stacking:1-4", "hiking:1-4"] {
            assert_eq!(
                reptile(&["--method", "reptile-prl", "--env", env]),
                (InnerTask::Mixture, Outer::Sgd, 1.0),
                "{env}"
            );
        }
        for env in ["hanoi:1-4", "stacking:1-4", "hiking:1-4"] {
            assert_eq!(
                reptile(&["--method", "reptile-prl-gru", "--env", env]),
                (InnerTask::Mixture, Outer::Sgd, 1.0),
                "{env}"
            );
        }
        assert_eq!(
            reptile(&["--method", "reptile-ppo", "--env", "hanoi:1-4"]),
            (InnerTask::One, Outer::Adam, 2e-2)
        );
        assert_eq!(
            reptile(&["--method", "reptile-prl", "--env", "hiking:1-4", "--inner-task", "one"]).0,
            InnerTask::One
        );
    }

    #[test]
    fn selection_is_preset_for_the_program_methods_on_hanoi_and_hiking() {
        let every = |args: &[&str]| resolve_with(args, None).unwrap().reptile.select_every;
        for method in ["reptile-prl", "reptile-prl-gru"] {
            for env in ["hanoi:1-4", "hiking:1-4"] {
                assert_eq!(every(&["--method", method, "--env", env]), 1, "{method} on {env}");
            }
            assert_eq!(every(&["--method", method, "--env", "stacking:1-4"]), 0, "{method}");
            assert_eq!(
                every(&["--method", method, "--env", "hiking:1-4", "--select-every", "0"]),
                0
            );
        }
        assert_eq!(every(&["--method", "reptile-ppo", "--env", "hiking:1-4"]), 0);
        let file = "method = \"reptile-prl\"\nenv = \"hiking:1-4\"\n[reptile]\nselect_every = 5\n";
        assert_eq!(resolve_with(&[], Some(file)).unwrap().reptile.select_every, 5);
    }

    #[test]
    fn cond_features_come_from_a_flag_or_a_file_and_stay_out_of_a_default_config() {
        let features = |args: &[&str], file| resolve_with(args, file).unwrap().program.cond_features;
        let want = vec!["gripper_row".to_string(), "gripper_col".into()];
        assert_eq!(
            features(
                &[
                    "--method",
                    "prl",
                    "--env",
                    "stacking:2",
                    "--cond-features",
                    "gripper_row,gripper_col"
                ],
                None
            ),
            want
        );
        let file =
            "method = \"prl\"\nenv = \"stacking:2\"\n[program]\ncond_features = [\"gripper_row\", \"gripper_col\"]\n";
        assert_eq!(features(&[], Some(file)), want);
        let default = resolve_with(&["--method", "prl", "--env", "stacking:2"], None).unwrap();
        assert!(default.program.cond_features.is_empty());
        // The runs written before the field keep their config.toml, hence their names.
        assert!(!toml::to_string(&default).unwrap().contains("cond_features"));
    }

    #[test]
    fn normalize_obs_stays_out_of_a_default_config_and_refuses_what_it_cannot_fold() {
        let base = ["--method", "reptile-prl", "--env", "stacking:1-4"];
        let default = resolve_with(&base, None).unwrap();
        assert!(!default.ppo.normalize_obs);
        assert!(!toml::to_string(&default).unwrap().contains("normalize_obs"));
        let on = resolve_with(&[&base[..], &["--normalize-obs", "true"]].concat(), None).unwrap();
        assert!(toml::to_string(&on).unwrap().contains("normalize_obs = true"));
        let refused = |args: &[&str], want: &str| {
            let e = format!("{:#}", resolve_with(args, None).unwrap_err());
            assert!(e.contains(want), "{args:?}: {e}");
        };
        // The GRU method's Hanoi preset selects θ (reptile.select_every = 1).
        refused(
            &[
                "--method",
                "reptile-prl-gru",
                "--env",
                "hanoi:1-4",
                "--normalize-obs",
                "true",
            ],
            "set select_every = 0",
        );
        refused(
            &["--method", "imitate", "--env", "hanoi:1-4", "--normalize-obs", "true"],
            "imitation fits raw features",
        );
        refused(
            &[
                "--method",
                "prl",
                "--env",
                "stacking:2",
                "--normalize-obs",
                "true",
                "--init",
                "somewhere",
            ],
            "needs a fresh policy",
        );
    }

    #[test]
    fn bad_files_are_clear_errors() {
        let e = resolve_with(&[], Some("env = \"hanoi:3\"\n[ppo]\nepoch = 3\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `epoch`"), "{e}");
        let e = resolve_with(&[], Some("env = \"hanoi:3\"\n[ppo]\nepochs = \"five\"\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("epochs") && e.contains(".toml"), "{e}");
        let e = resolve_with(&[], Some("env = \"hanoi:3\"\nlearning = 1\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `learning`"), "{e}");
        let e = resolve_with(&[], None).unwrap_err().to_string();
        assert!(e.contains("--env"), "{e}");
        let e = resolve_with(&["--env", "stacking:9"], None).unwrap_err().to_string();
        assert!(e.contains("1 to 8 plates"), "{e}");
        let e = resolve_with(&["--env", "hanoi:2", "--epochs", "0"], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("epochs must be at least 1"), "{e}");
    }
}
