//! `metaprl eval`.

use std::path::{Path, PathBuf};

use anyhow::Result;

use crate::cli::out::{out, outln};
use crate::env::parse_variants;
use crate::experiment::config::seed_parser;
use crate::experiment::{checkpoint, eval, interrupt, user_error};
use crate::policy::spec::AnyActor;

/// `metaprl eval`.
#[derive(Clone, Debug, clap::Args)]
pub struct EvalArgs {
    /// Run directory holding policy.json and policy.safetensors.
    pub dir: PathBuf,
    /// Variants, e.g. hanoi:1-7 [default: the training variant].
    #[arg(long)]
    pub env: Option<String>,
    /// Episodes per variant (1 to 1000000).
    #[arg(long, default_value_t = 10, value_parser = crate::experiment::bounds::bounded(1, eval::MAX_EPISODES))]
    pub episodes: usize,
    /// Base seed: episode j of variant v uses seed base + v + j (SPEC §4).
    #[arg(long, default_value_t = 0, value_parser = seed_parser())]
    pub seed: u64,
    /// Print one JSON array, an object per variant.
    #[arg(long)]
    pub json: bool,
    /// Play a program in the crisp reading, whatever reading it was saved with: each condition
    /// true or false (B > 0.5), the first true condition's leaf acting alone.
    #[arg(long)]
    pub crisp: bool,
    /// Play a program with the features that never varied in training folded into its
    /// biases: on unseen states it acts on their one training value, not on the value it sees.
    #[arg(long)]
    pub fold_unseen: bool,
    /// Also write an animated GIF of one greedy episode (the first of the first variant) to
    /// this file: each step's state, the action, and a program's active branch.
    #[arg(long, value_name = "FILE.gif")]
    pub record: Option<PathBuf>,
    /// Play the text `metaprl program DIR` prints: read back (every weight is printed exactly)
    /// and played in its printed reading. The same episodes as without it.
    #[arg(long, conflicts_with_all = ["crisp", "fold_unseen", "trained"])]
    pub as_printed: bool,
    /// Play a simplified program as it was trained: the weights `trained.safetensors` kept,
    /// in the soft reading (a program saved unsimplified: its own weights, soft).
    #[arg(long)]
    pub trained: bool,
}

pub fn eval(args: &EvalArgs) -> Result<()> {
    let (dir, episodes, seed): (&Path, usize, u64) = (&args.dir, args.episodes, args.seed);
    if episodes == 0 {
        return Err(user_error("--episodes must be at least 1"));
    }
    let (meta, mut actor) = if args.trained {
        checkpoint::load_trained(dir)?
    } else {
        let (meta, actor, _) = checkpoint::load(dir)?;
        (meta, actor)
    };
    let not_a_program = |flag: &str| {
        user_error(format!(
            "{flag}: {} holds a {} policy, not a program",
            dir.display(),
            meta.method
        ))
    };
    if args.as_printed {
        let program = actor.program().ok_or_else(|| not_a_program("--as-printed"))?;
        actor = AnyActor::Program(checkpoint::printed_program(&meta, program)?);
    }
    if args.trained && actor.program().is_none() {
        return Err(not_a_program("--trained"));
    }
    if args.crisp && !actor.set_crisp(true) {
        return Err(not_a_program("--crisp"));
    }
    if args.fold_unseen {
        let program = actor.program_mut().ok_or_else(|| not_a_program("--fold-unseen"))?;
        program.fold_constant_features(&meta.constant_features);
    }
    let specs = parse_variants(args.env.as_deref().unwrap_or(&meta.env)).map_err(|e| user_error(e.to_string()))?;
    for spec in &specs {
        meta.check_env(spec, dir)?;
    }
    if let Some(path) = &args.record {
        let frames = eval::record(&mut actor, &specs[0], seed);
        crate::report::animation::gif(path, &frames, 400)?;
        eprintln!(
            "{}: one episode of {}, {} frames",
            path.display(),
            specs[0],
            frames.len()
        );
    }
    let mut results = Vec::new();
    for s in &specs {
        results.push(eval::evaluate(&mut actor, s, episodes, seed));
        interrupt::check("the evaluation")?;
    }
    if args.json {
        outln!("{}", serde_json::to_string(&results)?)?;
    } else {
        outln!(
            "{} policy from {} ({} steps on {}), greedy{}{}{}:",
            meta.method,
            dir.display(),
            meta.steps,
            meta.env,
            if args.as_printed {
                ", as printed"
            } else if args.trained {
                ", as trained"
            } else {
                ""
            },
            if args.crisp { ", conditions crisp" } else { "" },
            if args.fold_unseen {
                ", features unseen in training folded"
            } else {
                ""
            }
        )?;
        out!("{}", eval::table(&results))?;
    }
    Ok(())
}
