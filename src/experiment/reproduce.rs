//! `metaprl reproduce`: every method of SPEC §3.3 on every environment, evaluated zero-shot and
//! few-shot on the evaluation variants (SPEC §4), with the paper's figures and a report; with
//! `--set`, a study over a grid of settings.
//!
//! A reproduction is a [`Plan`], stored as `plan.json` in its directory. Each run lives in
//! `OUT/runs/<id>/` and is finished when its `eval.json` exists and its `config.toml` is the
//! plan's; invoking the same plan again skips finished runs and redoes unfinished ones (and ones
//! finished under another configuration, saying so), and a directory made with another plan is
//! refused. Runs are independent and seeded, so `eval.csv` (assembled in plan order) is the same
//! whatever `--jobs` is, and every run can also be run alone (`--run ID`) on any machine that
//! shares the directory, then `--collect`ed.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};

use super::config::{Method, TrainConfig, family_of};
use super::eval::{VariantResult, evaluate};
use super::interrupt::interrupted;
use super::lock::{self, Mode, lock_dir};
pub use super::profile::{Budgets, Profile};
pub use super::resolve::settings_grid;
use super::resolve::{Override, Sources, resolve};
use super::train::{Found, find_run, resume_locked, train_locked};
use super::{checkpoint, user_error};
use crate::algo::{ImitatePolicy, adapt};
use crate::env::{EnvSpec, Family, parse_variants};
use crate::policy::spec::fresh;

/// What defines a reproduction; `plan.json` holds it, so a directory is only ever resumed with
/// the plan that made it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanSpec {
    pub profile: Profile,
    /// Environment families, in the order given (duplicates removed).
    pub families: Vec<String>,
    /// Methods trained (all five by default but `prl`, as the paper).
    pub methods: Vec<Method>,
    pub seeds: Vec<u64>,
    /// The study's settings, each a list of `[method.]section.key=value` overrides; one empty
    /// setting (the defaults) without `--set`.
    pub settings: Vec<Vec<String>>,
    /// The third part of every training spec: a layout (Stacking, Hiking) or a goal (Hanoi);
    /// `None` for the families' defaults (route, trail, any).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub option: Option<String>,
}

/// One training run of the plan.
#[derive(Clone, Debug)]
pub struct RunPlan {
    /// Directory name under `runs/`, e.g. `hanoi1to4-reptile-prl-s0`; runs with a setting that
    /// changes their configuration get a suffix from it (`…-s0-x3f2a…`).
    pub id: String,
    /// The policy's name in tables and figures, e.g. `PPO-Hanoi2`, `ReptilePRL`.
    pub label: String,
    pub family: Family,
    /// Index into [`PlanSpec::settings`] of every setting this run belongs to (a run that no
    /// override changes is shared by all settings).
    pub settings: Vec<usize>,
    pub cfg: TrainConfig,
    /// The smallest training variant, with the plan's layout and goal: what evaluation and
    /// few-shot adaptation take their layout and goal from.
    pub train: EnvSpec,
}

/// What a finished run leaves in `eval.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunResult {
    pub id: String,
    pub label: String,
    pub method: String,
    pub family: String,
    pub seed: u64,
    pub train_steps: u64,
    pub train_seconds: f64,
    /// Seconds spent adapting for the few-shot numbers.
    pub adapt_seconds: f64,
    pub zero_shot: Vec<VariantResult>,
    pub few_shot: Vec<VariantResult>,
    /// The held-out zero-shot evaluation ([`held_out_specs`]): [`HELD_OUT_EPISODES`] fresh
    /// layouts per unseen variant, from seeds no other evaluation uses. What `metaprl goals`
    /// judges the random layouts on.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub held_out: Vec<VariantResult>,
    /// The learned program as text, for programmatic policies.
    pub program: Option<String>,
    /// For an extracted program: its size (weighted terms, `metaprl program`'s header).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub program_size: Option<usize>,
    /// For a program simplified after training: the share of the training variants' states it
    /// was checked on where its crisp and soft readings (as trained) act alike.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crisp_agreement: Option<f64>,
}

fn label(cfg: &TrainConfig, family: Family, size: usize) -> String {
    let method = cfg.method;
    match method {
        Method::Ppo | Method::Prl => {
            let f = family.name();
            let cap = f[..1].to_uppercase() + &f[1..];
            let prefix = if method == Method::Ppo { "PPO" } else { "PRL" };
            // Trained on the mixture of several variants (a setting of `env`, one range since
            // `--set` splits its values at commas): e.g. PRL-Stacking1–4.
            match parse_variants(&cfg.env).unwrap_or_default().as_slice() {
                [lo, .., hi] => format!("{prefix}-{cap}{}–{}", lo.size, hi.size),
                _ => format!("{prefix}-{cap}{size}"),
            }
        }
        Method::ReptilePpo => "ReptilePPO".into(),
        Method::ReptilePrl => "ReptilePRL".into(),
        Method::ReptilePrlGru => "ReptilePRL-GRU (ours)".into(),
        Method::PpoScratch => "PPO-Scratch".into(),
        Method::PpoMix => {
            let (lo, hi) = family.train_sizes();
            format!("PPO-Mix{lo}to{hi}")
        }
        Method::RecurrentPpo => "RecurrentPPO".into(),
        Method::ProgramSearch => "ProgramSearch".into(),
        Method::Imitate => match cfg.imitate.policy {
            ImitatePolicy::Mlp => "Imitation-MLP".into(),
            ImitatePolicy::ProgramLinear => "Imitation-PRL".into(),
            ImitatePolicy::ProgramGru => "Imitation-PRL-GRU".into(),
        },
    }
}

/// A short stable hash of a configuration (FNV-1a over its TOML), naming runs a setting changes.
fn config_hash(cfg: &TrainConfig) -> String {
    let text = toml::to_string(cfg).expect("a config serialises");
    let h = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{:08x}", h >> 32)
}

/// The methods of the paper's figures (SPEC §3.3): PPO per variant and the three Reptile methods.
pub const PAPER_METHODS: [Method; 4] = [
    Method::Ppo,
    Method::ReptilePpo,
    Method::ReptilePrl,
    Method::ReptilePrlGru,
];

/// What `reproduce` trains unless told: the paper's methods, the few-shot reference, the two
/// neural baselines on the mixture of the training variants (SPEC §3.3) and the program search.
pub const DEFAULT_METHODS: [Method; 8] = [
    Method::Ppo,
    Method::ReptilePpo,
    Method::ReptilePrl,
    Method::ReptilePrlGru,
    Method::PpoScratch,
    Method::PpoMix,
    Method::RecurrentPpo,
    Method::ProgramSearch,
];

/// A family by name (`hanoi`, `stacking`, `hiking`).
pub fn family_named(name: &str) -> Result<Family> {
    Family::ALL
        .into_iter()
        .find(|f| f.name() == name.trim() && *f != Family::CartPole)
        .ok_or_else(|| {
            user_error(format!(
                "unknown environment family '{name}': valid are hanoi, stacking, hiking"
            ))
        })
}

/// Every run of a reproduction, in a fixed order: family, setting, seed, method.
pub fn plan(spec: &PlanSpec) -> Result<Vec<RunPlan>> {
    let mut out: Vec<RunPlan> = Vec::new();
    for name in &spec.families {
        let family = family_named(name)?;
        let suffix = spec.option.as_ref().map_or(String::new(), |o| format!(":{o}"));
        let lo = family.train_sizes().0;
        let train =
            EnvSpec::parse(&format!("{}:{lo}{suffix}", family.name())).map_err(|e| user_error(e.to_string()))?;
        for (si, setting) in spec.settings.iter().enumerate() {
            let overrides: Vec<Override> = setting.iter().map(|o| Override::parse(o)).collect::<Result<_>>()?;
            for &seed in &spec.seeds {
                for (method, env, size) in method_runs(&spec.methods, family, &suffix) {
                    let origin = format!("setting {setting:?} for {} on {env}", method.name());
                    let (cfg, changed) = configure(spec.profile, method, &env, seed, &overrides, origin)?;
                    if family_of(&cfg.env) != Some(family) {
                        return Err(user_error(format!(
                            "setting {setting:?}: env '{}' is not a {} variant (a setting of env applies to every \
                             family: give --envs only its family)",
                            cfg.env,
                            family.name()
                        )));
                    }
                    // Named by the variants it trains on, so a setting of `env` (`prl.env=stacking:1-4`:
                    // one policy on the mixture of the training variants) makes one run, not one per size.
                    let base_id = format!(
                        "{}-{}-s{seed}",
                        cfg.env.replace(':', "").replace("-", "to"),
                        method.name()
                    );
                    let id = if changed {
                        format!("{base_id}-x{}", config_hash(&cfg))
                    } else {
                        base_id
                    };
                    // A run no override changed, or that another setting also makes, is shared
                    // (once per setting: a setting of env folds a method's per-variant runs into one).
                    match out.iter_mut().find(|p| p.id == id) {
                        Some(p) if !p.settings.contains(&si) => p.settings.push(si),
                        Some(_) => {}
                        None => out.push(RunPlan {
                            id,
                            label: label(&cfg, family, size),
                            family,
                            settings: vec![si],
                            cfg,
                            train,
                        }),
                    }
                }
            }
        }
    }
    Ok(out)
}

/// The runs each method makes on `family` (method, training variants, the size a per-variant
/// run is named by): PPO and PRL one per training variant, PPO from scratch one over every
/// evaluated variant (each its own few-shot run), the others one over the training variants.
/// They train on the layout / goal (`suffix`) they are evaluated from.
fn method_runs(methods: &[Method], family: Family, suffix: &str) -> Vec<(Method, String, usize)> {
    let (lo, hi) = family.train_sizes();
    let f = family.name();
    methods
        .iter()
        .flat_map(|&method| match method {
            Method::Ppo | Method::Prl => (lo..=hi)
                .map(|size| (method, format!("{f}:{size}{suffix}"), size))
                .collect(),
            Method::PpoScratch => {
                let (lo, hi) = family.eval_sizes();
                vec![(method, format!("{f}:{lo}-{hi}{suffix}"), 0)]
            }
            _ => vec![(method, format!("{f}:{lo}-{hi}{suffix}"), 0)],
        })
        .collect()
}

/// A run's configuration under the profile with the setting's overrides, and whether they
/// changed it (then the run is the setting's own, not shared).
fn configure(
    profile: Profile,
    method: Method,
    env: &str,
    seed: u64,
    overrides: &[Override],
    origin: String,
) -> Result<(TrainConfig, bool)> {
    // The plan's choices sit where a config file would: a setting may change them (`env`).
    let mut file = toml::Table::new();
    file.insert("method".into(), toml::Value::String(method.name().into()));
    file.insert("env".into(), toml::Value::String(env.into()));
    file.insert("seed".into(), toml::Value::Integer(seed as i64));
    let mut sources = Sources {
        profile: Some(profile),
        file,
        origin,
        ..Sources::default()
    };
    let base = resolve(&sources)?;
    if overrides.is_empty() {
        return Ok((base, false));
    }
    sources.sets = overrides.to_vec();
    let cfg = resolve(&sources)?;
    let changed = cfg != base;
    Ok((cfg, changed))
}

/// The evaluation of runs trained on `train`'s layout and goal (SPEC §4): every evaluation
/// variant in the nested layout (the figure), and, where layouts are drawn from the seed, the
/// same variants on random layouts (from evaluation seeds, which no training episode uses: see
/// [`crate::env::episode_seed`]). Sizes a layout cannot hold (the trail's 8 stars) are left out.
pub fn eval_specs(train: &EnvSpec) -> Vec<EnvSpec> {
    let (lo, hi) = train.family.eval_sizes();
    let layouts = [
        Some(train.layout.nested()),
        train.layout.from_seed().then(|| train.layout.subsets()),
    ];
    layouts
        .into_iter()
        .flatten()
        .flat_map(|layout| (lo..=hi).map(move |size| EnvSpec { size, layout, ..*train }))
        .filter(|s| EnvSpec::parse(&s.to_string()).is_ok())
        .collect()
}

/// The variants few-shot adaptation trains on: each evaluation size in the training layout.
fn adapt_specs(train: &EnvSpec) -> Vec<EnvSpec> {
    let (lo, hi) = train.family.eval_sizes();
    (lo..=hi).map(|size| EnvSpec { size, ..*train }).collect()
}

/// Steps a run will take (training plus few-shot adaptation), for the progress display.
fn planned_steps(p: &RunPlan, few_shot: u64) -> u64 {
    let training = if p.cfg.method == Method::PpoScratch {
        0
    } else {
        p.cfg.steps
    };
    training + few_shot * adapt_specs(&p.train).len() as u64
}

/// Greedy episodes per evaluated variant *(authors' code: 10)*.
pub const EPISODES: usize = 10;

/// The base of a run's evaluation seeds: episode j of variant v uses base + v + j (SPEC §4).
pub fn eval_base(seed: u64) -> u64 {
    seed.wrapping_mul(1000)
}

/// Fresh layouts per unseen variant in the held-out evaluation: ten times the evaluation's, so
/// that "every random layout" is judged on more than the 10 a figure shows.
pub const HELD_OUT_EPISODES: usize = 100;

/// The base of a run's held-out evaluation seeds: bit 62 set, which neither training seeds
/// (bit 63, [`crate::env::TRAINING_SEED_BIT`]) nor [`eval_base`]'s seeds (run seed × 1000 +
/// variant + episode, far below 2⁶²) have, so no layout of it was seen or evaluated before.
pub fn held_out_base(seed: u64) -> u64 {
    (1 << 62) | seed.wrapping_mul(1_000_000) & ((1 << 62) - 1)
}

/// The held-out evaluation's variants: the unseen sizes (above the training range) on layouts
/// drawn from the seed (route subsets, trail subsets); none for a family whose evaluation
/// layouts are fixed (Hanoi, and a nested training layout), where 10 episodes are the layout.
pub fn held_out_specs(train: &EnvSpec) -> Vec<EnvSpec> {
    let (_, trained_up_to) = train.family.train_sizes();
    eval_specs(train)
        .into_iter()
        .filter(|s| s.layout.from_seed() && s.size > trained_up_to)
        .collect()
}

/// Evaluate on every variant of `specs` that has `size`.
fn evaluate_size(
    actor: &mut impl crate::policy::Actor,
    specs: &[EnvSpec],
    size: usize,
    base: u64,
) -> Vec<VariantResult> {
    specs
        .iter()
        .filter(|s| s.size == size)
        .map(|s| evaluate(actor, s, EPISODES, base))
        .collect()
}

/// Train (or continue the interrupted training of) a run, evaluate it zero-shot, adapt and
/// evaluate few-shot; write `eval.json` last.
fn run_one(p: &RunPlan, dir: &Path, few_shot: u64, bar: &ProgressBar) -> Result<RunResult> {
    if p.cfg.method == Method::PpoScratch {
        return run_scratch(p, dir, few_shot, bar);
    }
    let existed = dir.exists();
    // Held through the evaluation too: eval.json is this run's.
    let lock = lock_dir(dir, Mode::Exclusive, "run")?;
    let found = existed.then(|| find_run(dir));
    let (train_steps, train_seconds) = match found {
        None => {
            let s = train_locked(&p.cfg, dir, bar, &lock)?;
            (s.steps, s.seconds)
        }
        // Interrupted inside training: continue from the last resumable state, exactly.
        Some(Ok(Found::Resumable(cfg) | Found::Unstarted(cfg))) if cfg == p.cfg => {
            let s = resume_locked(dir, bar, &lock)?.expect("an unfinished run");
            (s.steps, s.seconds)
        }
        // Trained, then interrupted in the evaluation: evaluate it.
        Some(Ok(Found::Finished(cfg, meta))) if cfg == p.cfg => (meta.steps, 0.0),
        // Anything else (another configuration, a damaged directory): start it again.
        Some(_) => {
            clear_run_dir(dir)?;
            let s = train_locked(&p.cfg, dir, bar, &lock)?;
            (s.steps, s.seconds)
        }
    };
    let (meta, mut actor, critic) = checkpoint::load(dir)?;
    let base = eval_base(p.cfg.seed);
    let specs = eval_specs(&p.train);
    let zero_shot = specs.iter().map(|v| evaluate(&mut actor, v, EPISODES, base)).collect();
    let held_out = held_out_specs(&p.train)
        .iter()
        .map(|v| evaluate(&mut actor, v, HELD_OUT_EPISODES, held_out_base(p.cfg.seed)))
        .collect();
    if interrupted() {
        return Err(user_error("interrupted"));
    }
    let start = Instant::now();
    let mut few = Vec::new();
    // Few-shot adaptation learns as the run trained: a program trained crisp keeps training
    // crisp, one trained soft learns the soft chain whatever reading its simplification chose.
    let mut learner = actor.clone();
    learner.set_conditions(p.cfg.program.conditions);
    for v in adapt_specs(&p.train) {
        let mut adapted = adapt(
            &learner,
            &critic,
            v.make(),
            &p.cfg.ppo,
            base + v.size as u64,
            few_shot,
            // The checkpoint reads raw features (a normalising run folded its statistics in).
            None,
            |_, s| bar.inc(s),
        )?;
        few.extend(evaluate_size(&mut adapted.actor, &specs, v.size, base));
        if interrupted() {
            return Err(user_error("interrupted"));
        }
    }
    let program = actor
        .program()
        .map(|prog| checkpoint::program_text(&meta, prog))
        .transpose()?;
    let program_size = actor
        .program()
        .and_then(|p| crate::policy::program::ir::Program::from_actor(p).ok())
        .map(|p| p.size());
    let crisp_agreement = meta.simplification.as_ref().map(|s| 1.0 - s.crisp_disagreement);
    let result = RunResult {
        id: p.id.clone(),
        label: p.label.clone(),
        method: p.cfg.method.name().into(),
        family: p.family.name().into(),
        seed: p.cfg.seed,
        train_steps,
        train_seconds,
        adapt_seconds: start.elapsed().as_secs_f64(),
        zero_shot,
        few_shot: few,
        held_out,
        program,
        program_size,
        crisp_agreement,
    };
    write_result(dir, &result)?;
    Ok(result)
}

fn write_result(dir: &Path, result: &RunResult) -> Result<()> {
    let tmp = dir.join("eval.json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(result)?)?;
    std::fs::rename(&tmp, dir.join("eval.json"))?;
    Ok(())
}

/// PPO from scratch at the few-shot budget: on each evaluated variant, the policy a fresh `ppo`
/// run starts from, trained as few-shot adaptation trains a meta-learned one (same steps and
/// seeds) and evaluated few-shot only (a fresh policy's zero-shot play means nothing). Its
/// directory holds the configuration and the result, no checkpoint: there is no one policy.
fn run_scratch(p: &RunPlan, dir: &Path, few_shot: u64, bar: &ProgressBar) -> Result<RunResult> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    checkpoint::write_atomically(&dir.join("config.toml"), |path| {
        Ok(std::fs::write(path, toml::to_string(&p.cfg)?)?)
    })?;
    let policy = super::train::policy_spec(&p.cfg);
    let (actor, critic) = fresh(&policy, &p.train.make(), &p.cfg.ppo.hidden, p.cfg.seed, &p.cfg.program)?;
    let base = eval_base(p.cfg.seed);
    let specs = eval_specs(&p.train);
    let start = Instant::now();
    let mut few = Vec::new();
    for v in adapt_specs(&p.train) {
        let seed = base + v.size as u64;
        let mut adapted = adapt(&actor, &critic, v.make(), &p.cfg.ppo, seed, few_shot, None, |_, s| {
            bar.inc(s)
        })?;
        few.extend(evaluate_size(&mut adapted.actor, &specs, v.size, base));
        if interrupted() {
            return Err(user_error("interrupted"));
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let result = RunResult {
        id: p.id.clone(),
        label: p.label.clone(),
        method: p.cfg.method.name().into(),
        family: p.family.name().into(),
        seed: p.cfg.seed,
        train_steps: 0,
        train_seconds: 0.0,
        adapt_seconds: seconds,
        zero_shot: Vec::new(),
        few_shot: few,
        held_out: Vec::new(),
        program: None,
        program_size: None,
        crisp_agreement: None,
    };
    write_result(dir, &result)?;
    Ok(result)
}

/// Remove everything in the run directory `dir` but its lock file (which this process holds).
fn clear_run_dir(dir: &Path) -> Result<()> {
    let removing = |e| anyhow::Error::new(e).context(format!("removing unfinished {}", dir.display()));
    for entry in std::fs::read_dir(dir).map_err(removing)? {
        let path = entry.map_err(removing)?.path();
        if path.file_name().is_some_and(|n| n == lock::FILE) {
            continue;
        }
        if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        }
        .map_err(removing)?;
    }
    Ok(())
}

/// The finished result of run `id` in `out`, if any.
pub fn read_result(out: &Path, id: &str) -> Option<RunResult> {
    serde_json::from_str(&std::fs::read_to_string(out.join("runs").join(id).join("eval.json")).ok()?).ok()
}

/// Whether run `p` finished in `out` with the plan's configuration (then its result). A run that finished under
/// another one (a preset or default changed since, so the same id now means other settings) is
/// not: its result would be stale, so it is trained again rather than reported.
fn state(out: &Path, p: &RunPlan) -> RunStatus {
    let Some(result) = read_result(out, &p.id) else {
        return RunStatus::Todo;
    };
    let path = out.join("runs").join(&p.id).join("config.toml");
    let cfg = std::fs::read_to_string(path)
        .ok()
        .and_then(|t| toml::from_str::<TrainConfig>(&t).ok());
    if cfg.as_ref() == Some(&p.cfg) {
        RunStatus::Done(Box::new(result))
    } else {
        RunStatus::Stale
    }
}

enum RunStatus {
    Todo,
    Done(Box<RunResult>),
    /// Finished under another configuration than the plan's.
    Stale,
}

/// Write `plan.json` into `out`, or check that the one there is the same plan.
pub fn claim(out: &Path, spec: &PlanSpec) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let path = out.join("plan.json");
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let theirs: PlanSpec = serde_json::from_str(&text)
                .map_err(|e| user_error(format!("{}: not a reproduction plan: {e}", path.display())))?;
            if &theirs != spec {
                return Err(user_error(format!(
                    "{} holds a reproduction with another plan ({}); choose another --out, or run the \
                     same command as before to resume it",
                    out.display(),
                    describe(&theirs)
                )));
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if out.join("runs").exists() {
                return Err(user_error(format!(
                    "{} holds runs but no plan.json, so it is no reproduction this command can resume; choose another --out",
                    out.display()
                )));
            }
            let tmp = out.join("plan.json.tmp");
            std::fs::write(&tmp, serde_json::to_string_pretty(spec)? + "\n")?;
            std::fs::rename(&tmp, &path)?;
            Ok(())
        }
        Err(e) => Err(anyhow::Error::new(e).context(format!("reading {}", path.display()))),
    }
}

/// A one-line description of a plan, for messages.
pub fn describe(spec: &PlanSpec) -> String {
    format!(
        "profile {}, envs {}, methods {}, seeds {:?}, {} setting(s)",
        spec.profile.name(),
        spec.families.join(","),
        spec.methods.iter().map(|m| m.name()).collect::<Vec<_>>().join(","),
        spec.seeds,
        spec.settings.len()
    )
}

/// Run the plan's unfinished runs with `jobs` independent workers.
pub fn run_all(plan: &[RunPlan], out: &Path, few_shot: u64, jobs: usize, bar: &ProgressBar) -> Result<()> {
    let runs = out.join("runs");
    std::fs::create_dir_all(&runs).with_context(|| format!("creating {}", runs.display()))?;
    let mut stale = Vec::new();
    let todo: Vec<&RunPlan> = plan
        .iter()
        .filter(|p| match state(out, p) {
            RunStatus::Done(_) => {
                bar.inc(planned_steps(p, few_shot));
                false
            }
            RunStatus::Stale => {
                stale.push(p.id.as_str());
                true
            }
            RunStatus::Todo => true,
        })
        .collect();
    if !stale.is_empty() {
        // Not `bar.println`: a hidden bar (no terminal) drops it, and this must be seen.
        bar.suspend(|| {
            eprintln!(
                "{} finished run(s) were trained with another configuration than this plan's \
                 (changed defaults or presets?); training them again: {}",
                stale.len(),
                stale.join(", ")
            )
        });
    }
    // Longest runs first, so that the last ones to finish are short (measured relative costs
    // per step: MLP 1, linear program ~2.5, GRU program ~6, GRU actor-critic ~6).
    let cost = |p: &RunPlan| {
        let per_step = match p.cfg.method {
            Method::ReptilePrlGru | Method::RecurrentPpo => 6.0,
            m if m.is_program() => 2.5,
            _ => 1.0,
        };
        per_step * planned_steps(p, few_shot) as f64
    };
    let mut order = todo;
    order.sort_by(|a, b| cost(b).total_cmp(&cost(a)));
    let next = AtomicUsize::new(0);
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    if k >= order.len() || interrupted() {
                        break;
                    }
                    let p = order[k];
                    bar.set_message(format!("training {}", p.id));
                    if let Err(e) = run_one(p, &runs.join(&p.id), few_shot, bar) {
                        errors
                            .lock()
                            .expect("no poisoned lock")
                            .push(format!("{}: {e:#}", p.id));
                    }
                }
            });
        }
    });
    let errors = errors.into_inner().expect("no poisoned lock");
    if interrupted() {
        return Err(user_error(format!(
            "interrupted: finished runs are kept in {}; run the same command again to resume",
            runs.display()
        )));
    }
    if !errors.is_empty() {
        return Err(anyhow::anyhow!(
            "{} run(s) failed:\n  {}",
            errors.len(),
            errors.join("\n  ")
        ));
    }
    Ok(())
}

/// Run one run of the plan (`--run ID`), unless it is finished.
pub fn run_single(plan: &[RunPlan], id: &str, out: &Path, few_shot: u64, bar: &ProgressBar) -> Result<()> {
    let p = plan.iter().find(|p| p.id == id).ok_or_else(|| {
        user_error(format!(
            "no run '{id}' in this plan; `--plan-only` lists them ({} runs, e.g. {})",
            plan.len(),
            plan.first().map_or("-", |p| p.id.as_str())
        ))
    })?;
    if matches!(state(out, p), RunStatus::Done(_)) {
        return Ok(());
    }
    std::fs::create_dir_all(out.join("runs"))?;
    run_one(p, &out.join("runs").join(id), few_shot, bar).map(|_| ())
}

/// The results of every run of the plan, in plan order; an error lists unfinished runs.
pub fn collect(plan: &[RunPlan], out: &Path) -> Result<Vec<RunResult>> {
    let mut results = Vec::with_capacity(plan.len());
    let mut missing = Vec::new();
    let mut stale = Vec::new();
    for p in plan {
        match state(out, p) {
            RunStatus::Done(r) => results.push(*r),
            RunStatus::Stale => stale.push(p.id.as_str()),
            RunStatus::Todo => missing.push(p.id.as_str()),
        }
    }
    if !stale.is_empty() {
        return Err(user_error(format!(
            "{} run(s) were trained with another configuration than this plan's (changed defaults \
             or presets?): {}; run the plan again to train them anew",
            stale.len(),
            stale.join(", ")
        )));
    }
    if !missing.is_empty() {
        return Err(user_error(format!(
            "{} of {} runs are not finished: {}",
            missing.len(),
            plan.len(),
            missing.join(", ")
        )));
    }
    Ok(results)
}

/// Where a reproduction writes by default.
pub fn default_out(profile: Profile) -> PathBuf {
    PathBuf::from(format!("runs/reproduce-{}", profile.name()))
}

/// Total steps of a plan, for the progress bar.
pub fn total_steps(plan: &[RunPlan], few_shot: u64) -> u64 {
    plan.iter().map(|p| planned_steps(p, few_shot)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_held_out_layouts_are_the_unseen_random_variants_on_seeds_of_their_own() {
        let sizes = |train: &str| -> Vec<String> {
            held_out_specs(&EnvSpec::parse(train).unwrap())
                .iter()
                .map(|s| s.to_string())
                .collect()
        };
        assert_eq!(
            sizes("stacking:1"),
            ["stacking:5", "stacking:6", "stacking:7", "stacking:8"]
        );
        // Hanoi and the nested layouts have no layouts to draw.
        assert_eq!(sizes("hiking:1"), ["hiking:5", "hiking:6", "hiking:7", "hiking:8"]);
        assert!(sizes("hanoi:1").is_empty() && sizes("stacking:1:route-nested").is_empty());
        for seed in [0, 1, 4, 999_999, crate::experiment::config::MAX_U64_SETTING] {
            let held = held_out_base(seed);
            let eval = eval_base(seed);
            for v in 1..=8u64 {
                for j in 0..HELD_OUT_EPISODES as u64 {
                    let s = held.wrapping_add(v + j);
                    assert!(s & crate::env::TRAINING_SEED_BIT == 0 && s & (1 << 62) != 0, "{seed}");
                }
                if seed < 1 << 40 {
                    // The evaluation's seeds of the same run never reach bit 62.
                    assert!(eval.wrapping_add(v + EPISODES as u64) < 1 << 62);
                }
            }
        }
    }

    fn spec(families: &[&str], sets: &[&str]) -> PlanSpec {
        PlanSpec {
            profile: Profile::Smoke,
            families: families.iter().map(|s| s.to_string()).collect(),
            methods: PAPER_METHODS.to_vec(),
            seeds: vec![0, 1],
            settings: settings_grid(&sets.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap(),
            option: None,
        }
    }

    #[test]
    fn the_default_plan_has_the_papers_runs() {
        let p = plan(&spec(&["hanoi"], &[])).unwrap();
        // Per seed: PPO on 1–4 and three Reptile methods.
        assert_eq!(p.len(), 2 * 7);
        assert_eq!(p[0].id, "hanoi1-ppo-s0");
        assert_eq!(p[4].id, "hanoi1to4-reptile-ppo-s0");
        assert_eq!(p[6].label, "ReptilePRL-GRU (ours)");
        assert_eq!((p[6].cfg.ppo.buffer_size, p[6].cfg.ppo.actor_lr), (500, 2e-3));
    }

    #[test]
    fn a_grid_of_settings_shares_the_runs_it_does_not_change() {
        let sets = [
            "reptile-prl.ppo.actor_lr=1e-3,3e-3",
            "program.uniform_depth_prior=true,false",
        ];
        let s = spec(&["stacking"], &sets);
        assert_eq!(s.settings.len(), 4);
        let p = plan(&s).unwrap();
        let prl: Vec<&RunPlan> = p.iter().filter(|r| r.cfg.method == Method::ReptilePrl).collect();
        // Four distinct ReptilePRL configurations per seed.
        assert_eq!(prl.len(), 2 * 4);
        assert!(prl.iter().all(|r| r.id.contains("-x")));
        let lrs: Vec<f64> = prl
            .iter()
            .filter(|r| r.cfg.seed == 0)
            .map(|r| r.cfg.ppo.actor_lr)
            .collect();
        assert_eq!(lrs, [1e-3, 1e-3, 3e-3, 3e-3]);
        // PPO reads neither the program section nor ReptilePRL's learning rate: its runs are
        // the same in every setting, so there is one of each, shared by all four.
        let ppo: Vec<&RunPlan> = p
            .iter()
            .filter(|r| r.cfg.method == Method::Ppo && r.cfg.seed == 0)
            .collect();
        assert_eq!(ppo.len(), 4, "one per variant");
        assert!(ppo.iter().all(|r| r.settings == [0, 1, 2, 3] && !r.id.contains("-x")));
        // ReptilePPO reads the prior's section? No: it is not a program. Shared too.
        let rppo = p.iter().filter(|r| r.cfg.method == Method::ReptilePpo).count();
        assert_eq!(rppo, 2, "one per seed");
        // Ids are unique.
        let mut ids: Vec<&str> = p.iter().map(|r| r.id.as_str()).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), p.len());
    }

    #[test]
    fn a_setting_of_env_trains_one_policy_on_the_mixture_of_the_variants() {
        let mut s = spec(&["stacking"], &["ppo.env=stacking:1-4", "prl.env=stacking:2-3"]);
        s.methods = vec![Method::Ppo, Method::Prl];
        let p = plan(&s).unwrap();
        // One joint run per method and seed instead of one per variant.
        let runs: Vec<(&str, &str, &str)> = p
            .iter()
            .filter(|r| r.cfg.seed == 0)
            .map(|r| (r.id.split("-x").next().unwrap(), r.label.as_str(), r.cfg.env.as_str()))
            .collect();
        assert_eq!(
            runs,
            [
                ("stacking1to4-ppo-s0", "PPO-Stacking1–4", "stacking:1-4"),
                ("stacking2to3-prl-s0", "PRL-Stacking2–3", "stacking:2-3"),
            ]
        );
        assert_eq!(p.len(), 4);
        assert!(p.iter().all(|r| r.settings == [0]), "each run once in its one setting");
        // A setting of env applies to every family: one of another family is refused.
        let err = plan(&spec(&["stacking", "hiking"], &["ppo.env=stacking:1-4"])).unwrap_err();
        assert!(err.to_string().contains("not a hiking variant"), "{err}");
    }

    #[test]
    fn a_layout_or_goal_applies_to_training_and_evaluation() {
        let mut s = spec(&["stacking"], &[]);
        s.option = Some("fixed".into());
        let p = plan(&s).unwrap();
        assert!(
            p.iter().all(|r| r.cfg.env.ends_with(":fixed")),
            "{:?}",
            p.iter().map(|r| &r.cfg.env).collect::<Vec<_>>()
        );
        assert_eq!(p[0].id, "stacking1fixed-ppo-s0");
        assert_eq!(p[4].cfg.env, "stacking:1-4:fixed");
        assert!(
            eval_specs(&p[0].train)
                .iter()
                .all(|e| e.to_string().ends_with(":fixed"))
        );
        let mut s = spec(&["hanoi"], &[]);
        s.option = Some("b".into());
        assert!(plan(&s).unwrap().iter().all(|r| r.cfg.env.ends_with(":b")));
    }

    #[test]
    fn bad_settings_are_clear_errors() {
        let e = settings_grid(&["ppo.actor_lr".into()]).unwrap_err().to_string();
        assert!(e.contains("no '='"), "{e}");
        let e = plan(&spec(&["hanoi"], &["ppo.actor_lr=-1"])).unwrap_err().to_string();
        assert!(
            e.contains("actor_lr (the actor's learning rate) must be in [0, 1]"),
            "{e}"
        );
        let e = plan(&spec(&["hanoi"], &["ppo.epoch=3"])).unwrap_err().to_string();
        assert!(e.contains("unknown field `epoch`"), "{e}");
        assert!(family_named("maze").is_err());
        assert_eq!(super::super::resolve::split_values("[64,64],[32]"), ["[64,64]", "[32]"]);
    }

    #[test]
    fn evaluation_covers_nested_and_random_subsets() {
        let s = eval_specs(&EnvSpec::parse("stacking:1").unwrap());
        assert_eq!(s.len(), 16);
        assert_eq!(s[0].to_string(), "stacking:1:route-nested");
        assert_eq!(s[15].to_string(), "stacking:8");
        let h = eval_specs(&EnvSpec::parse("hanoi:1").unwrap());
        assert_eq!(h.len(), 10);
        assert_eq!(h[9].to_string(), "hanoi:10");
        let b = eval_specs(&EnvSpec::parse("hanoi:1:b").unwrap());
        assert_eq!(b[3].to_string(), "hanoi:4:b");
        let f = eval_specs(&EnvSpec::parse("hiking:1:fixed").unwrap());
        assert_eq!((f.len(), f[7].to_string().as_str()), (8, "hiking:8:fixed"));
    }

    #[test]
    fn a_directory_is_resumed_only_with_its_own_plan() {
        let dir = tempfile::tempdir().unwrap();
        let a = spec(&["hanoi"], &[]);
        claim(dir.path(), &a).unwrap();
        claim(dir.path(), &a).unwrap();
        let mut b = a.clone();
        b.profile = Profile::Quick;
        let e = claim(dir.path(), &b).unwrap_err().to_string();
        assert!(e.contains("another plan (profile smoke"), "{e}");
    }
}
