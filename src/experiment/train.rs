//! A training run: the resolved `config.toml` written into a fresh directory, the method's
//! learner built from it, and [`Run`] driving it; `train --resume` finds an interrupted run
//! and continues it.

use std::path::Path;

use anyhow::{Context, Result};
use indicatif::ProgressBar;

use super::checkpoint::{self, CheckpointMeta};
use super::config::{Method, TrainConfig};
use super::lock::{DirLock, Mode, lock_dir};
use super::resume;
use super::run::{Run, TrainSummary};
use super::select::Selection;
use super::user_error;
use crate::algo::{ImitatePolicy, Imitation, Learner, Prl, Reptile, Synthesis};
use crate::env::{EnvSpec, parse_variants};
use crate::policy::Critic;
use crate::policy::program::{CellKind, ProgramShape};
use crate::policy::spec::{AnyActor, PolicySpec, feature_masks, fresh};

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
    let program =
        |cells| PolicySpec::Program(ProgramShape::search(cells, cfg.program.graph_depth).with_leaf(cfg.program.leaf));
    let mlp = || PolicySpec::mlp(&cfg.ppo.hidden);
    match (cfg.method, cfg.imitate.policy) {
        (Method::Imitate, ImitatePolicy::Mlp) => mlp(),
        (Method::Imitate, ImitatePolicy::ProgramLinear) => program(CellKind::Linear),
        (Method::Imitate, ImitatePolicy::ProgramGru) => program(CellKind::Gru),
        (m, _) if m.is_program() => program(cfg.program.cells),
        (Method::PpoMix, _) => PolicySpec::Mlp {
            hidden: cfg.ppo.hidden.clone(),
            previous_action: true,
        },
        (Method::RecurrentPpo, _) => PolicySpec::Recurrent {
            gru: cfg.ppo.gru_hidden,
            hidden: cfg.ppo.hidden.clone(),
        },
        _ => mlp(),
    }
}

/// The actor and critic a run starts from: fresh ones of the method's policy, or `cfg.init`'s
/// checkpoint, which must be of that policy (else the run would train something its
/// configuration does not describe).
fn initial_policy(cfg: &TrainConfig, env: &EnvSpec) -> Result<(AnyActor, Critic)> {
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
    // Training starts again: the clip of `program.clip_to_seen` and the reading are for a
    // policy that stopped (it learns in the soft chain its training passes compute);
    // `program.cond_features` and `leaf_features` restrict the program from here on.
    let masks = feature_masks(&cfg.program, &env.make())?;
    if let Some(program) = actor.program_mut() {
        program.set_input_clip(None);
        program.set_crisp(false);
        program.set_features(masks);
    }
    let matches = match (&want, &meta.policy) {
        (PolicySpec::Program(a), PolicySpec::Program(b)) => a.cells == b.cells && a.leaf == b.leaf,
        (a, b) => a == b,
    };
    let describe = |p: &PolicySpec| match p {
        PolicySpec::Mlp {
            hidden,
            previous_action,
        } => format!(
            "an MLP of hidden widths {hidden:?}{}",
            if *previous_action {
                " reading the previous action"
            } else {
                ""
            }
        ),
        PolicySpec::Program(s) => format!(
            "a program with {:?} cells{}",
            s.cells,
            if s.leaf.is_standard() {
                ""
            } else {
                " and move-shared leaves"
            }
        )
        .to_lowercase(),
        PolicySpec::Recurrent { gru, hidden } => {
            format!("a GRU of {gru} units then an MLP of hidden widths {hidden:?}")
        }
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

/// The learner of `cfg`'s method, over its training variants, and its model selection (if it
/// selects).
fn learner(cfg: &TrainConfig, variants: &[EnvSpec]) -> Result<(Box<dyn Learner>, Option<Selection>)> {
    if cfg.method == Method::PpoScratch {
        return Err(user_error(
            "ppo-scratch is the few-shot reference of `metaprl reproduce` (PPO from a fresh policy for the \
             few-shot budget on each evaluated variant) and trains nothing on its own: to train PPO, use --method ppo",
        ));
    }
    if cfg.method == Method::ProgramSearch {
        let search = Synthesis::new(
            variants,
            (cfg.steps, cfg.seed),
            &cfg.search,
            &cfg.program,
            &cfg.ppo.hidden,
        )?;
        return Ok((Box::new(search), None));
    }
    let (actor, critic) = initial_policy(cfg, &variants[0])?;
    let (steps, seed) = (cfg.steps, cfg.seed);
    Ok(match cfg.method {
        Method::Imitate => (
            Box::new(Imitation::new(
                actor,
                critic,
                variants,
                (steps, seed),
                &cfg.imitate,
                &cfg.program,
            )?),
            None,
        ),
        m if m.is_reptile() => {
            let reptile = Reptile::new(
                actor,
                critic,
                variants,
                steps,
                seed,
                &cfg.ppo,
                &cfg.reptile,
                &cfg.program,
            )?;
            let selection = Selection::new(&cfg.reptile, seed, reptile.after_search());
            (Box::new(reptile), selection)
        }
        _ => (
            Box::new(Prl::new(actor, critic, variants, steps, seed, &cfg.ppo, &cfg.program)?),
            None,
        ),
    })
}

/// Train `cfg` into the fresh directory `out`, advancing `bar` by the environment steps done.
pub fn train(cfg: &TrainConfig, out: &Path, bar: &ProgressBar) -> Result<TrainSummary> {
    // A directory that exists may be another process's run in progress: that one is named.
    let early = out
        .exists()
        .then(|| lock_dir(out, Mode::Exclusive, "train into"))
        .transpose()?;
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
    let lock = match early {
        Some(lock) => lock,
        None => lock_dir(out, Mode::Exclusive, "train into")?,
    };
    train_locked(&cfg, out, bar, &lock)
}

/// [`train`] in a directory this process has locked (`reproduce` holds its runs' directories
/// through their evaluation too). `cfg.init`, if any, is absolute.
pub fn train_locked(cfg: &TrainConfig, out: &Path, bar: &ProgressBar, _lock: &DirLock) -> Result<TrainSummary> {
    // Again under the lock: another process may have trained here since the first look.
    ensure_fresh(out)?;
    write_config(cfg, out)?;
    run(cfg, out, bar, None)
}

fn write_config(cfg: &TrainConfig, out: &Path) -> Result<()> {
    let path = out.join("config.toml");
    checkpoint::write_atomically(&path, |p| Ok(std::fs::write(p, toml::to_string(cfg)?)?))
}

/// Run `cfg` in `out`, from the start or from `saved`.
fn run(
    cfg: &TrainConfig,
    out: &Path,
    bar: &ProgressBar,
    saved: Option<(resume::RunState, crate::algo::Arrays)>,
) -> Result<TrainSummary> {
    let variants = parse_variants(&cfg.env).map_err(|e| user_error(e.to_string()))?;
    let (learner, selection) = learner(cfg, &variants)?;
    Run {
        cfg,
        spec: variants[0],
        out,
        bar,
        learner,
        selection,
        variants,
    }
    .run(saved)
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
    if !dir.join("config.toml").exists() {
        // find_run's error, before a lock file is made in what may be no run directory.
        find_run(dir)?;
    }
    let lock = lock_dir(dir, Mode::Exclusive, "resume")?;
    resume_locked(dir, bar, &lock)
}

/// [`resume`] in a directory this process has locked.
pub fn resume_locked(dir: &Path, bar: &ProgressBar, _lock: &DirLock) -> Result<Option<TrainSummary>> {
    match find_run(dir)? {
        Found::Finished(..) => Ok(None),
        Found::Unstarted(cfg) => run(&cfg, dir, bar, None).map(Some),
        Found::Resumable(cfg) => {
            let saved = resume::load(dir, &cfg)?;
            run(&cfg, dir, bar, Some(saved)).map(Some)
        }
    }
}
