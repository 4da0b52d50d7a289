//! A training run: PPO iterations with a progress bar, one `metrics.csv` row per update,
//! wall-clock figures in `timing.csv` (kept apart so `metrics.csv` is bit-identical across runs
//! with the same seed), the resolved `config.toml`, and a checkpoint — also on Ctrl-C.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};

use rand::SeedableRng;

use super::agent::{AnyActor, PolicySpec, build};
use super::checkpoint::{self, CheckpointMeta};
use super::config::TrainConfig;
use super::user_error;
use crate::algo::{Ppo, RolloutStats, UpdateStats};
use crate::env::{EnvSpec, parse_variants};
use crate::policy::program::{Phase, ProgramShape};

pub use super::interrupt::{Interrupted, interrupted};

/// A progress bar over environment steps (hidden when stderr is not a terminal).
pub fn progress_bar(total: u64, label: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    let style =
        ProgressStyle::with_template("{prefix} [{bar:30}] {human_pos}/{human_len} steps {per_sec} ETA {eta} {msg}")
            .expect("valid template")
            .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(label.to_string());
    bar
}

pub const METRICS_HEADER: &str = "update,steps,episodes,mean_return,mean_length,success_rate,policy_loss,value_loss,entropy,\
approx_kl,clip_fraction,actor_lr,depth_distribution";

/// The architecture distribution v of a program policy, space-separated (empty otherwise).
pub fn format_distribution(actor: &AnyActor) -> String {
    actor.program().map_or(String::new(), |p| {
        p.depth_distribution()
            .iter()
            .map(|v| format!("{v:.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    })
}

/// One update per rollout buffer, or, while a program graph is searched, the bilevel pair:
/// cells φ with W frozen, then W with φ frozen (SPEC §2.2). Reports the cells' update.
pub fn bilevel_update(ppo: &mut Ppo<AnyActor>) -> Result<UpdateStats> {
    let searching = ppo.actor.program().is_some_and(|p| p.shape().depths.len() > 1);
    if !searching {
        return ppo.update();
    }
    let set = |ppo: &mut Ppo<AnyActor>, phase| ppo.actor.program_mut().expect("a program").set_phase(phase);
    set(ppo, Phase::Cells);
    let cells = ppo.update()?;
    set(ppo, Phase::Arch);
    ppo.update()?;
    set(ppo, Phase::Cells);
    Ok(cells)
}

/// One `metrics.csv` row.
pub fn metrics_row(update: usize, steps: u64, r: &RolloutStats, u: &UpdateStats) -> String {
    let success = if r.episodes > 0 {
        r.successes as f64 / r.episodes as f64
    } else {
        0.0
    };
    format!(
        "{update},{steps},{},{},{},{success},{},{},{},{},{},{}",
        r.episodes,
        r.mean_return,
        r.mean_length,
        u.policy_loss,
        u.value_loss,
        u.entropy,
        u.approx_kl,
        u.clip_fraction,
        u.actor_lr
    )
}

/// What a finished run reports.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    pub steps: u64,
    pub seconds: f64,
    pub last_mean_return: f64,
}

/// Refuse to write into a directory that already holds results.
pub fn ensure_fresh(out: &Path) -> Result<()> {
    for f in [checkpoint::SIDECAR, checkpoint::WEIGHTS, "metrics.csv"] {
        if out.join(f).exists() {
            return Err(user_error(format!(
                "{} already holds a run ({f}); choose another --out or remove it",
                out.display()
            )));
        }
    }
    Ok(())
}

/// The policy a method trains.
pub fn policy_spec(cfg: &TrainConfig) -> PolicySpec {
    if cfg.method.is_program() {
        PolicySpec::Program(ProgramShape::search(cfg.program.cells, cfg.program.graph_depth))
    } else {
        PolicySpec::Mlp {
            hidden: cfg.ppo.hidden.clone(),
        }
    }
}

/// Train `cfg` into `out`, advancing `bar` by the environment steps done.
pub fn train(cfg: &TrainConfig, out: &Path, bar: &ProgressBar) -> Result<TrainSummary> {
    ensure_fresh(out)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    std::fs::write(out.join("config.toml"), toml::to_string(cfg)?)?;
    if cfg.method.is_reptile() {
        train_reptile(cfg, out, bar)
    } else {
        train_single(cfg, out, bar)
    }
}

fn train_single(cfg: &TrainConfig, out: &Path, bar: &ProgressBar) -> Result<TrainSummary> {
    let spec = EnvSpec::parse(&cfg.env).map_err(|e| user_error(e.to_string()))?;
    let env = spec.make();
    let policy = policy_spec(cfg);
    let (mut actor, critic) = build(&policy, &env, &cfg.ppo.hidden, cfg.seed)?;
    if cfg.program.uniform_depth_prior
        && let Some(p) = actor.program_mut()
    {
        p.set_uniform_depth_prior();
    }
    // Programmatic policies search (bilevel) for this many steps, then extract d* and fine-tune.
    let search_until = if cfg.method.is_program() {
        (cfg.steps as f64 * cfg.program.search_fraction) as u64
    } else {
        0
    };
    let mut extract_rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x00E7_7AC7);
    let mut ppo = Ppo::new(actor, critic, env, cfg.ppo.clone(), cfg.seed, cfg.steps)?;

    let mut metrics = std::io::BufWriter::new(std::fs::File::create(out.join("metrics.csv"))?);
    let mut timing = std::io::BufWriter::new(std::fs::File::create(out.join("timing.csv"))?);
    writeln!(metrics, "{METRICS_HEADER}")?;
    writeln!(timing, "update,steps,seconds,steps_per_s,rollout_s,update_s")?;
    let start = Instant::now();
    let mut last_return = f64::NAN;
    let mut search_v: Option<Vec<f32>> = None;
    let save = |ppo: &Ppo<AnyActor>, search_v: &Option<Vec<f32>>| {
        let spec_now = ppo.actor.spec();
        let mut meta = CheckpointMeta::new(
            cfg.method.name(),
            &cfg.env,
            &spec,
            ppo.steps_done(),
            cfg.seed,
            spec_now,
            &cfg.ppo.hidden,
        );
        meta.search_distribution = search_v.clone();
        checkpoint::save(out, &meta, &ppo.actor, &ppo.critic)
    };
    while ppo.steps_done() < cfg.steps {
        let t0 = Instant::now();
        let r = ppo.collect();
        let t1 = Instant::now();
        let u = bilevel_update(&mut ppo)?;
        let t2 = Instant::now();
        if ppo.actor.program().is_some_and(|p| p.shape().depths.len() > 1) && ppo.steps_done() >= search_until {
            let graph = ppo.actor.program().expect("a program");
            let program = graph.extract(None, &mut extract_rng)?;
            search_v = Some(graph.depth_distribution());
            let msg = format!(
                "search done after {} steps: v = {}; extracted the depth-{} program",
                ppo.steps_done(),
                format_distribution(&ppo.actor),
                program.shape().depths[0]
            );
            // A hidden bar (no terminal) drops println: say it on stderr instead.
            if bar.is_hidden() {
                eprintln!("{msg}")
            } else {
                bar.println(msg)
            }
            ppo.replace_actor(AnyActor::Program(program))?;
        }
        if r.episodes > 0 {
            last_return = r.mean_return;
        }
        let steps = ppo.steps_done();
        let elapsed = start.elapsed().as_secs_f64();
        writeln!(
            metrics,
            "{},{}",
            metrics_row(ppo.updates_done(), steps, &r, &u),
            format_distribution(&ppo.actor)
        )?;
        writeln!(
            timing,
            "{},{steps},{elapsed:.3},{:.1},{:.4},{:.4}",
            ppo.updates_done(),
            steps as f64 / elapsed,
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64()
        )?;
        bar.inc(cfg.ppo.buffer_size as u64);
        bar.set_message(format!("return {last_return:.1} length {:.1}", r.mean_length));
        if interrupted() {
            metrics.flush()?;
            timing.flush()?;
            save(&ppo, &search_v)?;
            return Err(Interrupted {
                dir: out.display().to_string(),
                steps,
            }
            .into());
        }
    }
    metrics.flush()?;
    timing.flush()?;
    save(&ppo, &search_v)?;
    Ok(TrainSummary {
        steps: ppo.steps_done(),
        seconds: start.elapsed().as_secs_f64(),
        last_mean_return: last_return,
    })
}

pub const META_HEADER: &str = "meta_iteration,steps,variant,episodes,mean_return,mean_length,success_rate,meta_lr,extracted_depth,depth_distribution";

fn train_reptile(cfg: &TrainConfig, out: &Path, bar: &ProgressBar) -> Result<TrainSummary> {
    let variants = parse_variants(&cfg.env).map_err(|e| user_error(e.to_string()))?;
    let mut metrics = std::io::BufWriter::new(std::fs::File::create(out.join("metrics.csv"))?);
    writeln!(metrics, "{META_HEADER}")?;
    let start = Instant::now();
    let mut last = (0u64, f64::NAN);
    let mut io_error = None;
    let mut search_v = None;
    let (actor, critic) = crate::experiment::meta::reptile(
        &policy_spec(cfg),
        &variants,
        cfg.steps,
        cfg.seed,
        &cfg.ppo,
        &cfg.reptile,
        cfg.program.uniform_depth_prior,
        |it, actor| {
            let r = &it.last_rollout;
            let success = if r.episodes > 0 {
                r.successes as f64 / r.episodes as f64
            } else {
                0.0
            };
            let depth = it.extracted.as_ref().map_or(String::new(), |(d, _)| d.to_string());
            if let Some((_, v)) = &it.extracted {
                search_v = Some(v.clone());
            }
            let row = format!(
                "{},{},{},{},{},{},{success},{},{depth},{}",
                it.index,
                it.steps,
                it.variant,
                r.episodes,
                r.mean_return,
                r.mean_length,
                it.meta_lr,
                format_distribution(actor)
            );
            // Flushed per meta-iteration: one line every inner run, so a long run can be watched.
            if let Err(e) = writeln!(metrics, "{row}").and_then(|_| metrics.flush()) {
                io_error.get_or_insert(e);
            }
            last = (it.steps, r.mean_return);
            bar.set_message(format!(
                "meta-it {} on {}: return {:.1}",
                it.index, it.variant, r.mean_return
            ));
        },
        |steps| bar.inc(steps),
    )?;
    if let Some(e) = io_error {
        return Err(e.into());
    }
    metrics.flush()?;
    let meta = CheckpointMeta::new(
        cfg.method.name(),
        &cfg.env,
        &variants[0],
        last.0,
        cfg.seed,
        actor.spec(),
        &cfg.ppo.hidden,
    );
    checkpoint::save(out, &meta, &actor, &critic)?;
    Ok(TrainSummary {
        steps: last.0,
        seconds: start.elapsed().as_secs_f64(),
        last_mean_return: last.1,
    })
}
