//! `metaprl train` and `metaprl eval`.

use std::path::{Path, PathBuf};

use crate::cli::out::{out, outln};
use crate::env::parse_variants;
use crate::experiment::config::TrainConfig;
use crate::experiment::{checkpoint, eval, train as run, user_error};
use crate::policy::program::print::{self, Format};
use anyhow::Result;

pub fn train(cfg: &TrainConfig, out: Option<PathBuf>) -> Result<()> {
    let out = out.unwrap_or_else(|| {
        PathBuf::from("runs").join(format!(
            "{}-{}-s{}",
            cfg.method.name(),
            cfg.env.replace(':', ""),
            cfg.seed
        ))
    });
    let bar = run::progress_bar(cfg.steps, &format!("{} {}", cfg.method.name(), cfg.env));
    let summary = run::train(cfg, &out, &bar);
    bar.finish_and_clear();
    let summary = summary?;
    outln!(
        "trained {} on {} for {} steps in {:.1} s ({:.0} steps/s); last mean return {:.2}; saved in {}",
        cfg.method.name(),
        cfg.env,
        summary.steps,
        summary.seconds,
        summary.steps as f64 / summary.seconds,
        summary.last_mean_return,
        out.display()
    )?;
    next_steps(cfg, &out)
}

/// The commands a user runs next on a finished run, so the output says where the program is.
fn next_steps(cfg: &TrainConfig, dir: &Path) -> Result<()> {
    use crate::algo::ImitatePolicy;
    use crate::experiment::config::Method;
    let program =
        cfg.method.is_program() || (cfg.method == Method::Imitate && cfg.imitate.policy != ImitatePolicy::Mlp);
    let d = dir.display();
    if program {
        outln!(
            "next: `metaprl program {d}` prints the learned program; `metaprl eval {d}` plays it (`--env` for other variants)"
        )
    } else {
        outln!("next: `metaprl eval {d}` plays the policy (`--env` for other variants)")
    }
}

/// `metaprl train --resume DIR`.
pub fn resume(dir: &Path) -> Result<()> {
    let total = match run::find_run(dir)? {
        run::Found::Finished(_, meta) => {
            return outln!(
                "{}: the run is finished ({} steps); nothing to resume",
                dir.display(),
                meta.steps
            );
        }
        run::Found::Resumable(cfg) | run::Found::Unstarted(cfg) => cfg,
    };
    let bar = run::progress_bar(total.steps, &format!("{} {}", total.method.name(), total.env));
    let summary = run::resume(dir, &bar);
    bar.finish_and_clear();
    let summary = summary?.expect("an unfinished run");
    outln!(
        "resumed and finished {} on {}: {} steps, {:.1} s of training in all; last mean return {:.2}; saved in {}",
        total.method.name(),
        total.env,
        summary.steps,
        summary.seconds,
        summary.last_mean_return,
        dir.display()
    )?;
    next_steps(&total, dir)
}

/// How `eval` plays a program: as trained, or as it prints.
#[derive(Clone, Copy, Debug, Default)]
pub struct PlayAs {
    /// `--crisp`: each condition true or false.
    pub crisp: bool,
    /// `--fold-unseen`: the features that never varied in training folded into the biases.
    pub fold_unseen: bool,
}

pub fn eval(dir: &Path, env: Option<&str>, episodes: usize, seed: u64, json: bool, play: PlayAs) -> Result<()> {
    if episodes == 0 {
        return Err(user_error("--episodes must be at least 1"));
    }
    let (meta, mut actor, _) = checkpoint::load(dir)?;
    let not_a_program = |flag: &str| {
        user_error(format!(
            "{flag}: {} holds a {} policy, not a program",
            dir.display(),
            meta.method
        ))
    };
    if play.crisp && !actor.set_crisp(true) {
        return Err(not_a_program("--crisp"));
    }
    if play.fold_unseen {
        let program = actor.program_mut().ok_or_else(|| not_a_program("--fold-unseen"))?;
        program.fold_constant_features(&meta.constant_features);
    }
    let specs = parse_variants(env.unwrap_or(&meta.env)).map_err(|e| user_error(e.to_string()))?;
    for spec in &specs {
        meta.check_env(spec, dir)?;
    }
    let results: Vec<_> = specs
        .iter()
        .map(|s| eval::evaluate(&mut actor, s, episodes, seed))
        .collect();
    if json {
        outln!("{}", serde_json::to_string(&results)?)?;
    } else {
        outln!(
            "{} policy from {} ({} steps on {}), greedy{}{}:",
            meta.method,
            dir.display(),
            meta.steps,
            meta.env,
            if play.crisp { ", conditions crisp" } else { "" },
            if play.fold_unseen {
                ", features unseen in training folded"
            } else {
                ""
            }
        )?;
        out!("{}", eval::table(&results))?;
    }
    Ok(())
}

pub fn program(dir: &Path, format: Format) -> Result<()> {
    let (meta, actor, _) = checkpoint::load(dir)?;
    let Some(program) = actor.program() else {
        return Err(user_error(format!(
            "{}: a {} policy is not a program (train with --method prl)",
            dir.display(),
            meta.method
        )));
    };
    let text = match format {
        Format::Text => checkpoint::program_text(&meta, program)?,
        Format::Rust | Format::Python if program.shape().depths.len() > 1 => {
            return Err(user_error(format!(
                "{}: the run stopped before extraction (a search graph); only extracted programs export",
                dir.display()
            )));
        }
        Format::Rust => print::rust(program, &meta.env)?,
        Format::Python => print::python(program, &meta.env)?,
    };
    out!("{text}")?;
    Ok(())
}

/// `metaprl reference FAMILY --out DIR [--scale A]`: the family's reference program (every
/// weight times A) as a checkpoint whose training variants are its evaluation variants (nested
/// layout), so `eval DIR` plays them all.
pub fn reference(family: &str, out: &Path, scale: f64) -> Result<()> {
    use crate::policy::Actor;
    use crate::policy::agent::{AnyActor, PolicySpec};
    use rand::SeedableRng;
    if !(1e-3..=1e3).contains(&scale) {
        return Err(user_error(format!(
            "--scale {scale}: the factor must be between 1e-3 and 1e3"
        )));
    }
    let family = crate::experiment::reproduce::family_named(family)?;
    let mut program = crate::policy::program::reference::for_family(family)?;
    // In f64, rounded once to f32: the same weights as any other tool's f64 product.
    program
        .params_mut()
        .values_mut()
        .iter_mut()
        .for_each(|w| *w = (*w as f64 * scale) as f32);
    let smallest = crate::env::EnvSpec::parse(&format!("{}:1", family.name()))?;
    let spec = crate::experiment::reproduce::eval_specs(&smallest)[0];
    let (lo, hi) = family.eval_sizes();
    let layout = spec
        .to_string()
        .split(':')
        .nth(2)
        .map_or(String::new(), |l| format!(":{l}"));
    let env_text = format!("{}:{lo}-{hi}{layout}", family.name());
    run::ensure_fresh(out)?;
    let hidden = crate::algo::PpoConfig::default().hidden;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let critic = crate::policy::critic(spec.make_obs_dim(), &hidden, &mut rng);
    let meta = checkpoint::CheckpointMeta::new(
        "reference",
        &env_text,
        &spec,
        0,
        0,
        PolicySpec::Program(program.shape().clone()),
        &hidden,
    );
    checkpoint::save(out, &meta, &AnyActor::Program(program), &critic)?;
    outln!(
        "the {} reference program{} is in {}: `metaprl program {}` prints it, `metaprl eval {}` plays {env_text}",
        family.name(),
        if scale == 1.0 {
            String::new()
        } else {
            format!(" (every weight × {scale})")
        },
        out.display(),
        out.display(),
        out.display()
    )
}
