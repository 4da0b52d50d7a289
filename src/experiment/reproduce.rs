//! `metaprl reproduce`: every method of SPEC §3.3 on every environment, evaluated zero-shot and
//! few-shot on the evaluation variants (SPEC §4), with the paper's figures and a report.
//!
//! Each training run lives in `OUT/runs/<id>/` and is finished when its `eval.json` exists; a
//! second invocation with the same `--out` skips finished runs and redoes unfinished ones, so
//! an interrupted reproduction loses nothing it had finished. Runs are independent and seeded,
//! so `eval.csv` (assembled in plan order) is the same whatever `--jobs` is.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};

use super::config::{Method, TrainConfig};
use super::eval::{VariantResult, evaluate};
use super::meta::adapt;
use super::train::{interrupted, train};
use super::{checkpoint, user_error};
use crate::algo::{PpoConfig, ReptileConfig};
use crate::env::{EnvSpec, Family, Goal, Layout};
use crate::policy::program::{CellKind, ProgramConfig, print};

/// Budgets of a reproduction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Budgets scaled down so all three environments finish in minutes on two cores.
    Quick,
    /// The paper's budgets (SPEC §3.3): PPO 2e6 steps per variant, Reptile 5e6 in 250
    /// meta-iterations, few-shot adaptation 40k steps.
    Paper,
    /// Tiny budgets that only exercise the machinery (tests); the numbers mean nothing.
    Smoke,
}

/// Step budgets of one profile.
#[derive(Clone, Copy, Debug)]
pub struct Budgets {
    pub ppo: u64,
    pub reptile: u64,
    pub reptile_gru: u64,
    pub meta_iterations: usize,
    pub few_shot: u64,
}

impl Profile {
    pub fn budgets(self) -> Budgets {
        match self {
            Profile::Paper => Budgets {
                ppo: 2_000_000,
                reptile: 5_000_000,
                reptile_gru: 5_000_000,
                meta_iterations: 250,
                few_shot: 40_000,
            },
            Profile::Smoke => Budgets {
                ppo: 2048,
                reptile: 4096,
                reptile_gru: 1000,
                meta_iterations: 2,
                few_shot: 1000,
            },
            Profile::Quick => Budgets {
                ppo: 100_000,
                reptile: 200_000,
                reptile_gru: 100_000,
                meta_iterations: 40,
                few_shot: 8_192,
            },
        }
    }
}

/// One training run of the plan.
#[derive(Clone, Debug)]
pub struct RunPlan {
    /// Directory name under `runs/`, e.g. `hanoi-reptile-prl-s0`.
    pub id: String,
    /// The policy's name in tables and figures, e.g. `PPO-Hanoi2`, `ReptilePRL`.
    pub label: String,
    pub family: Family,
    pub cfg: TrainConfig,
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
    /// The learned program as text, for programmatic policies.
    pub program: Option<String>,
}

fn label(method: Method, family: Family, size: usize) -> String {
    match method {
        Method::Ppo | Method::Prl => {
            let f = family.name();
            let cap = f[..1].to_uppercase() + &f[1..];
            let prefix = if method == Method::Ppo { "PPO" } else { "PRL" };
            format!("{prefix}-{cap}{size}")
        }
        Method::ReptilePpo => "ReptilePPO".into(),
        Method::ReptilePrl => "ReptilePRL".into(),
        Method::ReptilePrlGru => "ReptilePRL-GRU (ours)".into(),
    }
}

/// The resolved configuration of `method` on `env` under a profile, through the same presets
/// as `metaprl train`.
fn config(method: Method, env: String, steps: u64, seed: u64, budgets: &Budgets) -> TrainConfig {
    let mut cfg = TrainConfig {
        method,
        env,
        steps,
        seed,
        ppo: PpoConfig::default(),
        program: ProgramConfig::default(),
        reptile: ReptileConfig {
            meta_iterations: budgets.meta_iterations,
            ..ReptileConfig::default()
        },
    };
    let mut table = toml::Table::try_from(&cfg).expect("a config serialises");
    for (section, key, value) in super::config::preset(method, CellKind::Linear) {
        if let Some(toml::Value::Table(t)) = table.get_mut(section) {
            t.insert(key.into(), value);
        }
    }
    cfg = table.try_into().expect("presets are valid");
    cfg
}

/// Every run of a reproduction, in a fixed order.
pub fn plan(profile: Profile, families: &[Family], seeds: u64) -> Vec<RunPlan> {
    let b = profile.budgets();
    let mut out = Vec::new();
    for &family in families {
        let (lo, hi) = family.train_sizes();
        for seed in 0..seeds {
            let mut add = |method: Method, env: String, steps: u64, size: usize| {
                let id = format!("{}-{}-s{seed}", env.replace(':', "").replace('-', "to"), method.name());
                out.push(RunPlan {
                    id,
                    label: label(method, family, size),
                    family,
                    cfg: config(method, env, steps, seed, &b),
                });
            };
            for size in lo..=hi {
                add(Method::Ppo, format!("{}:{size}", family.name()), b.ppo, size);
            }
            let train = format!("{}:{lo}-{hi}", family.name());
            add(Method::ReptilePpo, train.clone(), b.reptile, 0);
            add(Method::ReptilePrl, train.clone(), b.reptile, 0);
            add(Method::ReptilePrlGru, train, b.reptile_gru, 0);
        }
    }
    out
}

/// The evaluation variants of a family (SPEC §4).
fn eval_variants(family: Family) -> Vec<EnvSpec> {
    let (lo, hi) = family.eval_sizes();
    (lo..=hi)
        .map(|size| EnvSpec {
            family,
            size,
            layout: Layout::default_for(family).nested(),
            goal: Goal::Any,
        })
        .collect()
}

/// Steps a run will take (training plus few-shot adaptation), for the progress display.
fn planned_steps(p: &RunPlan, few_shot: u64) -> u64 {
    p.cfg.steps + few_shot * eval_variants(p.family).len() as u64
}

const EPISODES: usize = 10;

/// Train, evaluate zero-shot, adapt and evaluate few-shot; write `eval.json` last.
fn run_one(p: &RunPlan, dir: &Path, few_shot: u64, bar: &ProgressBar) -> Result<RunResult> {
    if dir.exists() {
        // An unfinished run from an interrupted reproduction: start it again.
        std::fs::remove_dir_all(dir).with_context(|| format!("removing unfinished {}", dir.display()))?;
    }
    let summary = train(&p.cfg, dir, bar)?;
    let (meta, mut actor, critic) = checkpoint::load(dir)?;
    let base = 1000 * p.cfg.seed;
    let variants = eval_variants(p.family);
    let zero_shot = variants
        .iter()
        .map(|v| evaluate(&mut actor, v, EPISODES, base))
        .collect();
    let start = Instant::now();
    let mut few = Vec::new();
    for v in &variants {
        let (mut adapted, _) = adapt(
            &actor,
            &critic,
            v,
            &p.cfg.ppo,
            base + v.size as u64,
            few_shot,
            |_, s| bar.inc(s),
        )?;
        few.push(evaluate(&mut adapted, v, EPISODES, base));
        if interrupted() {
            return Err(user_error("interrupted"));
        }
    }
    let program = match actor.program() {
        Some(prog) => {
            let env = variants[0].make();
            use crate::env::Env;
            let v = meta
                .search_distribution
                .as_deref()
                .map(print::distribution_line)
                .unwrap_or_default();
            Some(v + &print::text(prog, &env.feature_names(), env.action_names())?)
        }
        None => None,
    };
    let result = RunResult {
        id: p.id.clone(),
        label: p.label.clone(),
        method: p.cfg.method.name().into(),
        family: p.family.name().into(),
        seed: p.cfg.seed,
        train_steps: summary.steps,
        train_seconds: summary.seconds,
        adapt_seconds: start.elapsed().as_secs_f64(),
        zero_shot,
        few_shot: few,
        program,
    };
    let tmp = dir.join("eval.json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(&result)?)?;
    std::fs::rename(&tmp, dir.join("eval.json"))?;
    Ok(result)
}

fn read_result(dir: &Path) -> Option<RunResult> {
    serde_json::from_str(&std::fs::read_to_string(dir.join("eval.json")).ok()?).ok()
}

/// Run the plan with `jobs` independent workers; returns the results in plan order.
pub fn run_all(plan: &[RunPlan], out: &Path, few_shot: u64, jobs: usize, bar: &ProgressBar) -> Result<Vec<RunResult>> {
    let runs = out.join("runs");
    std::fs::create_dir_all(&runs).with_context(|| format!("creating {}", runs.display()))?;
    let results: Vec<Mutex<Option<RunResult>>> = plan.iter().map(|_| Mutex::new(None)).collect();
    for (p, slot) in plan.iter().zip(&results) {
        if let Some(r) = read_result(&runs.join(&p.id)) {
            bar.inc(planned_steps(p, few_shot));
            *slot.lock().expect("no poisoned lock") = Some(r);
        }
    }
    // Longest runs first, so that the last ones to finish are short (measured relative costs
    // per step: MLP 1, linear program ~2.5, GRU program ~6); results stay in plan order.
    let cost = |p: &RunPlan| {
        let per_step = match p.cfg.method {
            Method::ReptilePrlGru => 6.0,
            m if m.is_program() => 2.5,
            _ => 1.0,
        };
        per_step * planned_steps(p, few_shot) as f64
    };
    let mut order: Vec<usize> = (0..plan.len()).collect();
    order.sort_by(|&a, &b| cost(&plan[b]).total_cmp(&cost(&plan[a])).then(a.cmp(&b)));
    let next = AtomicUsize::new(0);
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    if k >= plan.len() || interrupted() {
                        break;
                    }
                    let i = order[k];
                    if results[i].lock().expect("no poisoned lock").is_some() {
                        continue;
                    }
                    let p = &plan[i];
                    bar.set_message(format!("training {}", p.id));
                    match run_one(p, &runs.join(&p.id), few_shot, bar) {
                        Ok(r) => *results[i].lock().expect("no poisoned lock") = Some(r),
                        Err(e) => errors
                            .lock()
                            .expect("no poisoned lock")
                            .push(format!("{}: {e:#}", p.id)),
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
    Ok(results
        .into_iter()
        .map(|m| m.into_inner().expect("no poisoned lock").expect("every run finished"))
        .collect())
}

/// `eval.csv`: one row per run, variant and mode.
pub fn eval_csv(results: &[RunResult]) -> String {
    let mut s = String::from("method,env,variant,seed,mode,mean_steps,success,return,optimal\n");
    for r in results {
        for (mode, rows) in [("zero-shot", &r.zero_shot), ("few-shot", &r.few_shot)] {
            for v in rows {
                let size = v.variant.rsplit(':').next().unwrap_or("");
                let opt = v.optimal_steps.map_or(String::new(), |o| o.to_string());
                s += &format!(
                    "{},{},{size},{},{mode},{},{},{},{opt}\n",
                    r.label, r.family, r.seed, v.mean_steps, v.success_rate, v.mean_return
                );
            }
        }
    }
    s
}

/// Where a reproduction writes by default.
pub fn default_out(profile: Profile) -> PathBuf {
    PathBuf::from(format!(
        "runs/reproduce-{}",
        match profile {
            Profile::Quick => "quick",
            Profile::Paper => "paper",
            Profile::Smoke => "smoke",
        }
    ))
}

/// Total steps of a plan, for the progress bar.
pub fn total_steps(plan: &[RunPlan], few_shot: u64) -> u64 {
    plan.iter().map(|p| planned_steps(p, few_shot)).sum()
}
