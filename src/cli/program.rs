//! `metaprl program` and `metaprl reference`.

use std::path::Path;

use anyhow::Result;

use crate::cli::out::{out, outln};
use crate::experiment::{checkpoint, train as run, user_error};
use crate::policy::program::print::{self, Format};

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

/// `metaprl simplify DIR`.
pub fn simplify(dir: &Path, set: crate::experiment::simplify::Overrides) -> Result<()> {
    let s = crate::experiment::simplify::simplify_checkpoint(dir, set)?;
    outln!("{}: {}", dir.display(), s.summary())
}

/// `metaprl reference FAMILY --out DIR [--scale A]`: the family's reference program (every
/// weight times A) as a checkpoint whose training variants are its evaluation variants (nested
/// layout), so `eval DIR` plays them all.
pub fn reference(family: &str, out: &Path, scale: f64) -> Result<()> {
    use crate::policy::Actor;
    use crate::policy::spec::{AnyActor, PolicySpec};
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
    let mut meta = checkpoint::CheckpointMeta::new(
        "reference",
        &env_text,
        &spec,
        0,
        0,
        PolicySpec::Program(program.shape().clone()),
        &hidden,
    );
    // The hand-built program is an if / else-if chain: it plays as one (and is optimal so).
    if scale == 1.0 {
        meta.reading = checkpoint::Reading::Crisp;
    }
    checkpoint::save(out, &meta, &AnyActor::Program(program), &critic.into())?;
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
