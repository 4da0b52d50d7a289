//! A training run: the wiring around PPO (single variant) or Reptile (several), with a progress
//! bar, one `metrics.csv` row per update or meta-iteration (flushed as written; bit-identical for
//! the same seed), wall-clock figures in `timing.csv`, the resolved `config.toml`, the final
//! checkpoint, and a resumable state (`resume.safetensors`) saved every `checkpoint_every`
//! updates / meta-iterations and on SIGINT, SIGTERM or SIGHUP, from which `train --resume`
//! continues so that the finished run is byte-identical to an uninterrupted one.

use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, CheckpointMeta};
use super::config::{Method, TrainConfig};
use super::resume;
use super::select::{Selection, SelectionState};
use super::user_error;
use crate::algo::{
    Arrays, Demonstrations, Fitter, ImitatePolicy, ObsNormalizer, Ppo, PpoState, Reptile, ReptileState, RolloutStats,
    SeenFeatures, UpdateStats, bilevel_update, searching,
};
use crate::env::{EnvSpec, make_training_env, parse_variants};
use crate::policy::Actor;
use crate::policy::Mlp;
use crate::policy::agent::{AnyActor, PolicySpec, build, cond_feature_mask, fresh};
use crate::policy::program::{CellKind, ProgramShape};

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
pub const META_HEADER: &str = "meta_iteration,steps,variant,episodes,mean_return,mean_length,success_rate,meta_lr,extracted_depth,depth_distribution";
const TIMING_HEADER: &str = "update,steps,seconds,steps_per_s,rollout_s,update_s";
const META_TIMING_HEADER: &str = "meta_iteration,steps,seconds,steps_per_s";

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

fn success_rate(r: &RolloutStats) -> f64 {
    if r.episodes > 0 {
        r.successes as f64 / r.episodes as f64
    } else {
        0.0
    }
}

/// One `metrics.csv` row.
pub fn metrics_row(update: usize, steps: u64, r: &RolloutStats, u: &UpdateStats) -> String {
    format!(
        "{update},{steps},{},{},{},{},{},{},{},{},{},{}",
        r.episodes,
        r.mean_return,
        r.mean_length,
        success_rate(r),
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
    for f in [checkpoint::SIDECAR, checkpoint::WEIGHTS, "metrics.csv", resume::FILE] {
        if out.join(f).exists() {
            return Err(user_error(format!(
                "{} already holds a run ({f}); choose another --out, continue it with `metaprl train --resume {}`, \
                 or remove it",
                out.display(),
                out.display()
            )));
        }
    }
    Ok(())
}

/// The policy a method trains.
pub fn policy_spec(cfg: &TrainConfig) -> PolicySpec {
    let program = |cells| PolicySpec::Program(ProgramShape::search(cells, cfg.program.graph_depth));
    let mlp = || PolicySpec::Mlp {
        hidden: cfg.ppo.hidden.clone(),
    };
    match (cfg.method, cfg.imitate.policy) {
        (Method::Imitate, ImitatePolicy::Mlp) => mlp(),
        (Method::Imitate, ImitatePolicy::ProgramLinear) => program(CellKind::Linear),
        (Method::Imitate, ImitatePolicy::ProgramGru) => program(CellKind::Gru),
        (m, _) if m.is_program() => program(cfg.program.cells),
        _ => mlp(),
    }
}

/// The actor and critic a run starts from: fresh ones of the method's policy, or `cfg.init`'s
/// checkpoint, which must be of that policy (else the run would train something its
/// configuration does not describe).
fn initial_policy(cfg: &TrainConfig, env: &EnvSpec) -> Result<(AnyActor, Mlp)> {
    let want = policy_spec(cfg);
    let Some(dir) = &cfg.init else {
        return fresh(&want, &env.make(), &cfg.ppo.hidden, cfg.seed, &cfg.program);
    };
    let dir = Path::new(dir);
    if !checkpoint::exists(dir) {
        return Err(user_error(format!(
            "init: {} holds no checkpoint (a directory `metaprl train`, `imitate` or `reference` wrote)",
            dir.display()
        )));
    }
    let (meta, mut actor, critic) = checkpoint::load(dir)?;
    meta.check_env(env, dir)?;
    // Training starts again: the clip of `program.clip_to_seen` is for a policy that stopped;
    // `program.cond_features` restricts the conditions from here on.
    let mask = cond_feature_mask(&cfg.program.cond_features, &env.make())?;
    if let Some(program) = actor.program_mut() {
        program.set_input_clip(None);
        program.set_cond_features(mask);
    }
    let matches = match (&want, &meta.policy) {
        (PolicySpec::Mlp { hidden: a }, PolicySpec::Mlp { hidden: b }) => a == b,
        (PolicySpec::Program(a), PolicySpec::Program(b)) => a.cells == b.cells,
        _ => false,
    };
    let describe = |p: &PolicySpec| match p {
        PolicySpec::Mlp { hidden } => format!("an MLP of hidden widths {hidden:?}"),
        PolicySpec::Program(s) => format!("a program with {:?} cells", s.cells).to_lowercase(),
    };
    if !matches {
        return Err(user_error(format!(
            "init: {} holds {}, but {} trains {}",
            dir.display(),
            describe(&meta.policy),
            cfg.method.name(),
            describe(&want)
        )));
    }
    if meta.critic_hidden != cfg.ppo.hidden {
        return Err(user_error(format!(
            "init: {}'s critic has hidden widths {:?}, the run's ppo.hidden is {:?}",
            dir.display(),
            meta.critic_hidden,
            cfg.ppo.hidden
        )));
    }
    Ok((actor, critic))
}

/// Save a finished run's policy. A policy trained on normalised observations
/// (`ppo.normalize_obs`) is saved with the statistics folded in, so every checkpoint reads raw
/// features.
fn save_raw(
    out: &Path,
    meta: &CheckpointMeta,
    actor: &AnyActor,
    critic: &Mlp,
    norm: Option<&ObsNormalizer>,
) -> Result<()> {
    let Some(norm) = norm else {
        return checkpoint::save(out, meta, actor, critic);
    };
    let (mut actor, mut critic) = (actor.clone(), critic.clone());
    norm.fold_into(&mut actor, &mut critic);
    checkpoint::save(out, meta, &actor, &critic)
}

/// Train `cfg` into the fresh directory `out`, advancing `bar` by the environment steps done.
pub fn train(cfg: &TrainConfig, out: &Path, bar: &ProgressBar) -> Result<TrainSummary> {
    ensure_fresh(out)?;
    let mut cfg = cfg.clone();
    if let Some(dir) = &cfg.init {
        // Refuse an unusable checkpoint before the run directory exists (it is read again, in
        // microseconds, when the run starts), and record it absolute, so `train --resume`
        // finds it from any directory.
        let first = parse_variants(&cfg.env).map_err(|e| user_error(e.to_string()))?[0];
        initial_policy(&cfg, &first)?;
        let absolute = std::fs::canonicalize(dir).with_context(|| format!("init: resolving {dir}"))?;
        cfg.init = Some(absolute.display().to_string());
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_config(&cfg, out)?;
    run(&cfg, out, bar, None)
}

fn write_config(cfg: &TrainConfig, out: &Path) -> Result<()> {
    let path = out.join("config.toml");
    checkpoint::write_atomically(&path, |p| Ok(std::fs::write(p, toml::to_string(cfg)?)?))
}

/// What a program's sidecar keeps of the states it was trained on: the features that never
/// varied (left out of the printed program), and with `clip` their whole range (its
/// `input_clip`, `program.clip_to_seen`).
fn record_seen(meta: &mut CheckpointMeta, seen: &SeenFeatures, clip: bool) {
    meta.constant_features = seen.constant();
    meta.input_clip = if clip { seen.range() } else { None };
}

/// What `train --resume` finds in a run directory.
pub enum Found {
    /// A resumable state: continue from it.
    Resumable(TrainConfig),
    /// The final checkpoint and no resumable state: nothing to do.
    Finished(TrainConfig, Box<CheckpointMeta>),
    /// A configuration but no checkpoint yet (stopped before the first one): start it again.
    Unstarted(TrainConfig),
}

/// Read the run in `dir` for `train --resume`.
pub fn find_run(dir: &Path) -> Result<Found> {
    let path = dir.join("config.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        user_error(format!(
            "{}: cannot read the run's configuration ({e}); --resume takes a directory `metaprl train` made",
            path.display()
        ))
    })?;
    let cfg: TrainConfig = toml::from_str(&text).map_err(|e| user_error(format!("{}: {e}", path.display())))?;
    cfg.validate()
        .map_err(|e| user_error(format!("{}: {e}", path.display())))?;
    if dir.join(resume::FILE).exists() {
        Ok(Found::Resumable(cfg))
    } else if checkpoint::exists(dir) {
        Ok(Found::Finished(cfg, Box::new(checkpoint::read_meta(dir)?)))
    } else {
        Ok(Found::Unstarted(cfg))
    }
}

/// Continue the run in `dir` (see [`find_run`]); `None` if it had already finished.
pub fn resume(dir: &Path, bar: &ProgressBar) -> Result<Option<TrainSummary>> {
    match find_run(dir)? {
        Found::Finished(..) => Ok(None),
        Found::Unstarted(cfg) => run(&cfg, dir, bar, None).map(Some),
        Found::Resumable(cfg) => {
            let saved = resume::load(dir)?;
            run(&cfg, dir, bar, Some(saved)).map(Some)
        }
    }
}

/// The JSON part of a resumable state.
#[derive(Serialize, Deserialize)]
pub struct RunState {
    /// Bytes of `metrics.csv` and `timing.csv` that belong to the state (later rows are redone).
    pub metrics_bytes: u64,
    pub timing_bytes: u64,
    /// Wall-clock seconds trained before the interruption.
    pub seconds: f64,
    pub last_return: f64,
    pub learner: LearnerState,
    /// A Reptile run's model selection so far, when it selects.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selection: Option<SelectionState>,
}

#[derive(Serialize, Deserialize)]
// One per saved state: the size difference between the variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum LearnerState {
    Single {
        ppo: PpoState,
        policy: PolicySpec,
        extract_rng: ChaCha8Rng,
    },
    Reptile(ReptileState),
}

/// `metrics.csv` and `timing.csv`, each row flushed as it is written, their lengths known.
struct Logs {
    metrics: File,
    timing: File,
    metrics_bytes: u64,
    timing_bytes: u64,
}

impl Logs {
    /// New files with their headers, or the saved files cut back to the state's rows.
    fn open(out: &Path, headers: (&str, &str), saved: Option<&RunState>) -> Result<Logs> {
        let open = |name: &str, header: &str, keep: Option<u64>| -> Result<(File, u64)> {
            let path = out.join(name);
            let mut f = OpenOptions::new()
                .create(true)
                .write(true)
                .truncate(keep.is_none())
                .open(&path)
                .with_context(|| format!("opening {}", path.display()))?;
            let len = match keep {
                Some(len) => {
                    let have = f.metadata()?.len();
                    anyhow::ensure!(
                        have >= len,
                        "{}: {have} bytes, the saved state needs {len} (edited since?)",
                        path.display()
                    );
                    f.set_len(len)?;
                    f.seek(SeekFrom::End(0))?;
                    len
                }
                None => {
                    writeln!(f, "{header}")?;
                    header.len() as u64 + 1
                }
            };
            Ok((f, len))
        };
        let (metrics, metrics_bytes) = open("metrics.csv", headers.0, saved.map(|s| s.metrics_bytes))?;
        let (timing, timing_bytes) = open("timing.csv", headers.1, saved.map(|s| s.timing_bytes))?;
        Ok(Logs {
            metrics,
            timing,
            metrics_bytes,
            timing_bytes,
        })
    }

    fn row(file: &mut File, bytes: &mut u64, line: &str) -> Result<()> {
        writeln!(file, "{line}")?;
        file.flush()?;
        *bytes += line.len() as u64 + 1;
        Ok(())
    }
    fn metrics(&mut self, line: &str) -> Result<()> {
        Self::row(&mut self.metrics, &mut self.metrics_bytes, line)
    }
    fn timing(&mut self, line: &str) -> Result<()> {
        Self::row(&mut self.timing, &mut self.timing_bytes, line)
    }
}

/// The run's clock, continued across a resume.
struct Clock {
    start: Instant,
    before: f64,
}

impl Clock {
    fn seconds(&self) -> f64 {
        self.before + self.start.elapsed().as_secs_f64()
    }
}

/// Run `cfg` in `out`, from the start or from `saved`.
fn run(cfg: &TrainConfig, out: &Path, bar: &ProgressBar, saved: Option<(RunState, Arrays)>) -> Result<TrainSummary> {
    if cfg.method == Method::Imitate {
        // Seconds of work: no resumable state (an interrupted run starts again, identically).
        train_imitate(cfg, out, bar)
    } else if cfg.method.is_reptile() {
        train_reptile(cfg, out, bar, saved)
    } else {
        train_single(cfg, out, bar, saved)
    }
}

/// Stop on a signal, after saving the state.
fn stop_if_interrupted(out: &Path, steps: u64, save: impl FnOnce() -> Result<()>) -> Result<()> {
    if interrupted() {
        save()?;
        return Err(Interrupted {
            dir: out.display().to_string(),
            steps,
        }
        .into());
    }
    Ok(())
}

/// Say something above the progress bar (on stderr when the bar is hidden: no terminal).
fn say(bar: &ProgressBar, msg: String) {
    if bar.is_hidden() {
        eprintln!("{msg}")
    } else {
        bar.println(msg)
    }
}

fn train_single(
    cfg: &TrainConfig,
    out: &Path,
    bar: &ProgressBar,
    saved: Option<(RunState, Arrays)>,
) -> Result<TrainSummary> {
    // Several variants train one policy on their mixture (multi-task); `spec`, the first, names
    // the family's observation and actions for the policy and its checkpoint.
    let specs = parse_variants(&cfg.env).map_err(|e| user_error(e.to_string()))?;
    let spec = specs[0];
    let env = make_training_env(&specs).map_err(user_error)?;
    let (actor, critic) = initial_policy(cfg, &spec)?;
    // Programmatic policies search (bilevel) for this many steps, then extract d* and fine-tune.
    let search_until = if cfg.method.is_program() {
        (cfg.steps as f64 * cfg.program.search_fraction) as u64
    } else {
        0
    };
    let mut extract_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x00E7_7AC7);
    let mut ppo = Ppo::new(actor, critic, env, cfg.ppo.clone(), cfg.seed, cfg.steps)?;
    if cfg.ppo.normalize_obs {
        ppo.set_obs_normalizer(Some(ObsNormalizer::new(spec.make_obs_dim())));
    }
    let mut search_v: Option<Vec<f32>> = None;
    let mut last_return = f64::NAN;
    let mut before = 0.0;
    let mut logs = Logs::open(out, (METRICS_HEADER, TIMING_HEADER), saved.as_ref().map(|(s, _)| s))?;
    if let Some((state, arrays)) = &saved {
        let LearnerState::Single {
            ppo: ppo_state,
            policy,
            extract_rng: rng,
        } = &state.learner
        else {
            return Err(user_error(format!(
                "{}: the saved state is not a single-variant run's",
                out.display()
            )));
        };
        if *policy != ppo.actor.spec() {
            // Saved after the extraction: continue with a program of the extracted shape.
            let (program, _) = build(policy, &spec.make(), &cfg.ppo.hidden, 0)?;
            ppo.replace_actor(program)?;
        }
        ppo.restore(ppo_state, arrays)
            .map_err(|e| user_error(format!("{}: {e:#}", out.display())))?;
        extract_rng = rng.clone();
        search_v = arrays.get("search_v").cloned();
        last_return = state.last_return;
        before = state.seconds;
        bar.set_position(ppo.steps_done());
    }
    let clock = Clock {
        start: Instant::now(),
        before,
    };
    let save_final = |ppo: &Ppo<AnyActor>, search_v: &Option<Vec<f32>>| -> Result<()> {
        let mut meta = CheckpointMeta::new(
            cfg.method.name(),
            &cfg.env,
            &spec,
            ppo.steps_done(),
            cfg.seed,
            ppo.actor.spec(),
            &cfg.ppo.hidden,
        );
        meta.search_distribution = search_v.clone();
        if ppo.actor.program().is_some() {
            record_seen(&mut meta, ppo.seen(), cfg.program.clip_to_seen);
        }
        save_raw(out, &meta, &ppo.actor, &ppo.critic, ppo.obs_normalizer())
    };
    let save_state =
        |ppo: &Ppo<AnyActor>, logs: &Logs, extract_rng: &ChaCha8Rng, search_v: &Option<Vec<f32>>, last: f64| {
            let (ppo_state, mut arrays) = ppo.snapshot();
            if let Some(v) = search_v {
                arrays.insert("search_v".into(), v.clone());
            }
            let state = RunState {
                metrics_bytes: logs.metrics_bytes,
                timing_bytes: logs.timing_bytes,
                seconds: clock.seconds(),
                last_return: last,
                learner: LearnerState::Single {
                    ppo: ppo_state,
                    policy: ppo.actor.spec(),
                    extract_rng: extract_rng.clone(),
                },
                selection: None,
            };
            resume::save(out, &state, &arrays)
        };
    while ppo.steps_done() < cfg.steps {
        let t0 = Instant::now();
        let r = ppo.collect();
        let t1 = Instant::now();
        let u = bilevel_update(&mut ppo)?;
        let t2 = Instant::now();
        if !(u.policy_loss.is_finite() && u.value_loss.is_finite()) {
            return Err(user_error(format!(
                "training diverged at update {} (non-finite loss): lower the learning rates",
                ppo.updates_done()
            )));
        }
        if searching(&ppo.actor) && ppo.steps_done() >= search_until {
            let graph = ppo.actor.program().expect("a search graph");
            let program = graph.extract(None, &mut extract_rng)?;
            search_v = Some(graph.depth_distribution());
            say(
                bar,
                format!(
                    "search done after {} steps: v = {}; extracted the depth-{} program",
                    ppo.steps_done(),
                    format_distribution(&ppo.actor),
                    program.shape().depths[0]
                ),
            );
            ppo.replace_actor(AnyActor::Program(program))?;
        }
        if r.episodes > 0 {
            last_return = r.mean_return;
        }
        let steps = ppo.steps_done();
        let elapsed = clock.seconds();
        logs.metrics(&format!(
            "{},{}",
            metrics_row(ppo.updates_done(), steps, &r, &u),
            format_distribution(&ppo.actor)
        ))?;
        logs.timing(&format!(
            "{},{steps},{elapsed:.3},{:.1},{:.4},{:.4}",
            ppo.updates_done(),
            steps as f64 / elapsed.max(1e-9),
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64()
        ))?;
        bar.inc(cfg.ppo.buffer_size as u64);
        bar.set_message(format!("return {last_return:.1} length {:.1}", r.mean_length));
        let save = || save_state(&ppo, &logs, &extract_rng, &search_v, last_return);
        stop_if_interrupted(out, steps, save)?;
        if ppo.updates_done() % cfg.checkpoint_every == 0 && ppo.steps_done() < cfg.steps {
            save_state(&ppo, &logs, &extract_rng, &search_v, last_return)?;
        }
    }
    save_final(&ppo, &search_v)?;
    resume::remove(out)?;
    Ok(TrainSummary {
        steps: ppo.steps_done(),
        seconds: clock.seconds(),
        last_mean_return: last_return,
    })
}

fn train_reptile(
    cfg: &TrainConfig,
    out: &Path,
    bar: &ProgressBar,
    saved: Option<(RunState, Arrays)>,
) -> Result<TrainSummary> {
    let variants = parse_variants(&cfg.env).map_err(|e| user_error(e.to_string()))?;
    let (actor, critic) = initial_policy(cfg, &variants[0])?;
    let mut reptile = Reptile::new(actor, critic, &variants, cfg.steps, cfg.seed, &cfg.ppo, &cfg.reptile)?;
    let mut selection = Selection::new(&cfg.reptile, cfg.seed);
    let mut last_return = f64::NAN;
    let mut before = 0.0;
    let mut logs = Logs::open(out, (META_HEADER, META_TIMING_HEADER), saved.as_ref().map(|(s, _)| s))?;
    if let Some((state, arrays)) = &saved {
        let LearnerState::Reptile(rs) = &state.learner else {
            return Err(user_error(format!(
                "{}: the saved state is not a Reptile run's",
                out.display()
            )));
        };
        reptile
            .restore(rs, arrays)
            .map_err(|e| user_error(format!("{}: {e:#}", out.display())))?;
        if let Some(sel) = &mut selection {
            sel.restore(state.selection.as_ref().unwrap_or(&SelectionState::default()), arrays);
        }
        last_return = state.last_return;
        before = state.seconds;
        bar.set_position(reptile.steps_done());
    }
    let clock = Clock {
        start: Instant::now(),
        before,
    };
    let save_state = |reptile: &Reptile, selection: &Option<Selection>, logs: &Logs, last: f64| {
        let (rs, mut arrays) = reptile.snapshot();
        let state = RunState {
            metrics_bytes: logs.metrics_bytes,
            timing_bytes: logs.timing_bytes,
            seconds: clock.seconds(),
            last_return: last,
            learner: LearnerState::Reptile(rs),
            selection: selection.as_ref().map(|s| s.snapshot(&mut arrays)),
        };
        resume::save(out, &state, &arrays)
    };
    while !reptile.finished() {
        let it = reptile.step(|_, s| bar.inc(s))?;
        let r = &it.last_rollout;
        if !reptile.actor.params().values().iter().all(|x| x.is_finite()) {
            return Err(user_error(format!(
                "training diverged at meta-iteration {} (non-finite parameters): lower the learning rates",
                it.index
            )));
        }
        if let Some((depth, _)) = &it.extracted {
            say(
                bar,
                format!(
                    "search done after {} meta-iterations: extracted the depth-{depth} program",
                    it.index
                ),
            );
        }
        let depth = it.extracted.as_ref().map_or(String::new(), |(d, _)| d.to_string());
        logs.metrics(&format!(
            "{},{},{},{},{},{},{},{},{depth},{}",
            it.index,
            it.steps,
            it.variant,
            r.episodes,
            r.mean_return,
            r.mean_length,
            success_rate(r),
            it.meta_lr,
            format_distribution(&reptile.actor)
        ))?;
        let elapsed = clock.seconds();
        logs.timing(&format!(
            "{},{},{elapsed:.3},{:.1}",
            it.index,
            it.steps,
            it.steps as f64 / elapsed.max(1e-9)
        ))?;
        if r.episodes > 0 {
            last_return = r.mean_return;
        }
        let scored = selection
            .as_mut()
            .and_then(|s| s.consider(it.index, &reptile, &variants));
        let scored = scored.map_or(String::new(), |s| {
            format!(", θ's score on the training variants {s:.3}")
        });
        bar.set_message(format!(
            "meta-it {} on {}: return {:.1}{scored}",
            it.index, it.variant, r.mean_return
        ));
        stop_if_interrupted(out, it.steps, || save_state(&reptile, &selection, &logs, last_return))?;
        if (it.index + 1) % cfg.checkpoint_every == 0 && !reptile.finished() {
            save_state(&reptile, &selection, &logs, last_return)?;
        }
    }
    if let Some(sel) = &selection {
        sel.apply(&mut reptile);
        sel.write_csv(out)?;
        if let Some(i) = sel.best_index() {
            say(
                bar,
                format!("kept θ of meta-iteration {i}, the best on the training variants (selection.csv)"),
            );
        }
    }
    let mut meta = CheckpointMeta::new(
        cfg.method.name(),
        &cfg.env,
        &variants[0],
        reptile.steps_done(),
        cfg.seed,
        reptile.actor.spec(),
        &cfg.ppo.hidden,
    );
    meta.search_distribution = reptile.search_distribution().map(<[f32]>::to_vec);
    if reptile.actor.program().is_some() {
        record_seen(&mut meta, reptile.seen(), cfg.program.clip_to_seen);
    }
    save_raw(out, &meta, &reptile.actor, &reptile.critic, reptile.obs_normalizer())?;
    resume::remove(out)?;
    Ok(TrainSummary {
        steps: reptile.steps_done(),
        seconds: clock.seconds(),
        last_mean_return: last_return,
    })
}

pub const IMITATE_HEADER: &str = "iteration,phase,loss,accuracy,depth_distribution";

/// Imitation (`--method imitate`): fit the policy to the solver's demonstrations, programs by a
/// bilevel search, extraction and fine-tuning, as PPO's (see [`crate::algo::Fitter`]).
fn train_imitate(cfg: &TrainConfig, out: &Path, bar: &ProgressBar) -> Result<TrainSummary> {
    let variants = parse_variants(&cfg.env).map_err(|e| user_error(e.to_string()))?;
    let data = Demonstrations::collect(&variants, cfg.steps, cfg.seed)?;
    let (mut actor, critic) = initial_policy(cfg, &variants[0])?;
    let clock = Clock {
        start: Instant::now(),
        before: 0.0,
    };
    let mut logs = Logs::open(out, (IMITATE_HEADER, "iteration,seconds"), None)?;
    let n = cfg.imitate.iterations;
    bar.set_length(2 * n as u64);
    let mut search_v = None;
    let mut last = Default::default();
    let mut fit = |actor: &mut AnyActor, phase: &str, iterations: usize, logs: &mut Logs| -> Result<()> {
        let mut fitter = Fitter::new(actor, &data);
        let groups: &[usize] = if searching(actor) { &[0, 1] } else { &[0] };
        for i in 0..iterations {
            last = fitter.step(actor, &data, groups, cfg.imitate.lr, cfg.imitate.l1);
            logs.metrics(&format!(
                "{i},{phase},{},{},{}",
                last.loss,
                last.accuracy,
                format_distribution(actor)
            ))?;
            logs.timing(&format!("{i},{:.3}", clock.seconds()))?;
            bar.inc(1);
            bar.set_message(format!("{phase}: loss {:.4} accuracy {:.3}", last.loss, last.accuracy));
            if interrupted() {
                return Err(Interrupted {
                    dir: out.display().to_string(),
                    steps: 0,
                }
                .into());
            }
        }
        Ok(())
    };
    if searching(&actor) {
        fit(&mut actor, "search", n, &mut logs)?;
        let graph = actor.program().expect("a search graph");
        let program = graph.extract(None, &mut ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x00E7_7AC7))?;
        search_v = Some(graph.depth_distribution());
        say(
            bar,
            format!(
                "search done: v = {}; extracted the depth-{} program",
                format_distribution(&actor),
                program.shape().depths[0]
            ),
        );
        actor = AnyActor::Program(program);
        fit(&mut actor, "program", n, &mut logs)?;
    } else {
        fit(&mut actor, "fit", 2 * n, &mut logs)?;
    }
    let mut meta = CheckpointMeta::new(
        cfg.method.name(),
        &cfg.env,
        &variants[0],
        data.len() as u64,
        cfg.seed,
        actor.spec(),
        &cfg.ppo.hidden,
    );
    meta.search_distribution = search_v;
    if actor.program().is_some() {
        let mut seen = SeenFeatures::new(data.obs_dim);
        data.obs.chunks(data.obs_dim).for_each(|o| seen.observe(o));
        record_seen(&mut meta, &seen, cfg.program.clip_to_seen);
    }
    checkpoint::save(out, &meta, &actor, &critic)?;
    say(
        bar,
        format!(
            "imitated {} solver steps ({} episodes): loss {:.4}, accuracy {:.4} on the demonstrations",
            data.len(),
            data.episodes,
            last.loss,
            last.accuracy
        ),
    );
    Ok(TrainSummary {
        steps: data.len() as u64,
        seconds: clock.seconds(),
        last_mean_return: f64::NAN,
    })
}
