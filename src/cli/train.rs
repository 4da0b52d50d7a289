//! `metaprl train` (and `imitate`, `train --resume`) and `metaprl config`.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::ArgMatches;
use clap::parser::ValueSource;

use crate::cli::out::outln;
use crate::experiment::config::{TrainConfig, TrainFlags};
use crate::experiment::profile::Profile;
use crate::experiment::resolve::resolve_command;
use crate::experiment::run::progress_bar;
use crate::experiment::{train as run, user_error};

/// The settings of a run, as `train` and `config` take them.
#[derive(Clone, Debug, clap::Args)]
pub struct SettingsArgs {
    #[command(flatten)]
    pub flags: TrainFlags,
    /// TOML file with any of these settings (top level: method, env, steps, seed,
    /// checkpoint_every; sections [ppo], [program], [reptile], [imitate]).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a setting, `[method.]section.key=value` as `reproduce --set` takes it (one
    /// value; applied over the config file, under the flags). Repeatable.
    #[arg(long, value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Train with a reproduction profile's budgets (the method's steps and the
    /// meta-iterations): the same run as `reproduce --profile P` makes [default: the method's
    /// preset budget].
    #[arg(long, value_enum)]
    pub profile: Option<Profile>,
}

impl SettingsArgs {
    /// The resolved configuration (`matches`: the subcommand's, to tell given flags apart).
    pub fn resolve(&self, matches: &ArgMatches) -> Result<TrainConfig> {
        resolve_command(&self.flags, matches, self.config.as_deref(), &self.set, self.profile)
    }
}

/// `metaprl train`.
#[derive(Clone, Debug, clap::Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub settings: SettingsArgs,
    /// Output directory (must not already hold a run) [default: runs/METHOD-ENV-sSEED].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the interrupted run in DIR from its last resumable checkpoint, as configured
    /// in DIR/config.toml (no other setting may be given); the finished run is byte-identical
    /// to an uninterrupted one.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
}

/// `metaprl config`: the resolved config.toml, as a run would write it.
pub fn config(args: &SettingsArgs, matches: &ArgMatches) -> Result<()> {
    let cfg = args.resolve(matches)?;
    crate::cli::out::out!("{}", toml::to_string(&cfg)?)
}

pub fn train(args: TrainArgs, matches: &ArgMatches) -> Result<()> {
    if let Some(dir) = &args.resume {
        let cmd = <TrainArgs as clap::Args>::augment_args(clap::Command::new("train"));
        let given: Vec<String> = cmd
            .get_arguments()
            .map(|a| a.get_id().as_str())
            .filter(|&id| id != "resume")
            .filter(|&id| matches!(matches.value_source(id), Some(ValueSource::CommandLine)))
            .map(|id| format!("--{}", id.replace('_', "-")))
            .collect();
        if !given.is_empty() {
            return Err(user_error(format!(
                "--resume continues the run as {}/config.toml configures it: {} cannot be given with it",
                dir.display(),
                given.join(", ")
            )));
        }
        return resume(dir);
    }
    let cfg = args.settings.resolve(matches)?;
    let out = args.out.unwrap_or_else(|| {
        PathBuf::from("runs").join(format!(
            "{}-{}-s{}",
            cfg.method.name(),
            cfg.env.replace(':', ""),
            cfg.seed
        ))
    });
    let bar = progress_bar(cfg.steps, &format!("{} {}", cfg.method.name(), cfg.env));
    let summary = run::train(&cfg, &out, &bar);
    bar.finish_and_clear();
    let summary = summary?;
    // Imitation plays no episode: no return to report.
    let ret = Some(summary.last_mean_return)
        .filter(|r| r.is_finite())
        .map_or(String::new(), |r| format!("; last mean return {r:.2}"));
    outln!(
        "trained {} on {} for {} steps in {:.1} s ({:.0} steps/s){ret}; saved in {}",
        cfg.method.name(),
        cfg.env,
        summary.steps,
        summary.seconds,
        summary.steps as f64 / summary.seconds,
        out.display()
    )?;
    next_steps(&cfg, &out)
}

/// The commands a user runs next on a finished run, so the output says where the program is.
fn next_steps(cfg: &TrainConfig, dir: &Path) -> Result<()> {
    use crate::algo::ImitatePolicy;
    use crate::experiment::config::Method;
    let program = cfg.method.is_program()
        || cfg.method == Method::ProgramSearch
        || (cfg.method == Method::Imitate && cfg.imitate.policy != ImitatePolicy::Mlp);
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
fn resume(dir: &Path) -> Result<()> {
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
    let bar = progress_bar(total.steps, &format!("{} {}", total.method.name(), total.env));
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
