//! The command line: argument parsing, dispatch, and the commands that print (tables, the
//! terminal game, benchmarks). The binary's `main` and the Python package's `metaprl` entry
//! point both call [`main_with`].

pub mod bench;
pub mod envs;
pub mod out;
pub mod play;
pub mod reproduce;
pub mod train;

use std::process::ExitCode;

use std::path::PathBuf;

use crate::experiment::config::TrainFlags;
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// Meta-reinforcement learning of programmatic policies (Tower of Hanoi, Stacking, Hiking).
#[derive(Parser)]
#[command(name = "metaprl", version, about, propagate_version = true)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
// Parsed once per process: the size of the largest variant does not matter.
#[allow(clippy::large_enum_variant)]
enum Command {
    /// List the environment families, their variants, observation and action sizes.
    Envs,
    /// Show a variant's start state, its observation with feature names, and the optimum.
    Show {
        /// Variant, e.g. hanoi:3, stacking:5, hiking:3:random, cartpole.
        env: String,
        /// Episode seed (random layouts, CartPole's start state).
        #[arg(long, default_value_t = 0, value_parser = crate::experiment::config::seed_parser())]
        seed: u64,
    },
    /// Play the exact solver's plan and print each step and the return.
    Solve {
        /// Variant, e.g. hanoi:7.
        env: String,
        /// Episode seed (random layouts).
        #[arg(long, default_value_t = 0, value_parser = crate::experiment::config::seed_parser())]
        seed: u64,
        /// Print one JSON object (steps, return, optimal_steps, terminated) instead.
        #[arg(long)]
        json: bool,
    },
    /// Play a variant yourself in the terminal with the keyboard.
    Play {
        /// Variant, e.g. hanoi:3.
        env: String,
        /// Episode seed (random layouts, CartPole's start state).
        #[arg(long, default_value_t = 0, value_parser = crate::experiment::config::seed_parser())]
        seed: u64,
    },
    /// Train a policy on one variant; writes config.toml, metrics.csv, timing.csv and a checkpoint.
    Train {
        #[command(flatten)]
        flags: TrainFlags,
        /// TOML file with any of these settings (top level: method, env, steps, seed,
        /// checkpoint_every; sections [ppo], [program], [reptile], [imitate]).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output directory (must not already hold a run) [default: runs/METHOD-ENV-sSEED].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the interrupted run in DIR from its last resumable checkpoint, as configured
        /// in DIR/config.toml (no other setting may be given); the finished run is byte-identical
        /// to an uninterrupted one.
        #[arg(long, value_name = "DIR")]
        resume: Option<PathBuf>,
    },
    /// Fit a policy to the exact solver's actions on training variants (supervised), e.g.
    /// `metaprl imitate --env stacking:1-4 --policy program-linear --out DIR`: the same as
    /// `metaprl train --method imitate …`, which lists every setting.
    #[command(disable_help_flag = true)]
    Imitate {
        /// The arguments of `metaprl train --method imitate`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Evaluate a checkpoint greedily on variants, against the optimum.
    Eval {
        /// Run directory holding policy.json and policy.safetensors.
        dir: PathBuf,
        /// Variants, e.g. hanoi:1-7 [default: the training variant].
        #[arg(long)]
        env: Option<String>,
        /// Episodes per variant.
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// Base seed: episode j of variant v uses seed base + v + j (SPEC §4).
        #[arg(long, default_value_t = 0, value_parser = crate::experiment::config::seed_parser())]
        seed: u64,
        /// Print one JSON array, an object per variant.
        #[arg(long)]
        json: bool,
        /// Play a program as it prints: each condition true or false (B > 0.5), the first true
        /// condition's leaf acting alone, instead of the trained soft chain.
        #[arg(long)]
        crisp: bool,
        /// Play a program with the features that never varied in training folded into its
        /// biases (as it prints): on unseen states it acts on their one training value, not on
        /// the value it sees.
        #[arg(long)]
        fold_unseen: bool,
    },
    /// Train every method on every environment, evaluate zero-shot and few-shot, and write
    /// eval.csv, the figures, programs/ and report.md (resumes an interrupted reproduction); with
    /// --set, a study over a grid of settings.
    Reproduce {
        /// quick: budgets scaled to minutes; paper: the paper's budgets (hours).
        #[arg(long, value_enum, default_value = "quick")]
        profile: crate::experiment::reproduce::Profile,
        /// Environment families.
        #[arg(long, value_delimiter = ',', default_value = "hanoi,stacking,hiking")]
        envs: Vec<String>,
        /// Methods [default: ppo (one per training variant), reptile-ppo, reptile-prl, reptile-prl-gru].
        #[arg(long, value_enum, value_delimiter = ',')]
        methods: Vec<crate::experiment::config::Method>,
        /// Seeds per method: first-seed, first-seed + 1, … [default: 5 for the paper profile, 1
        /// for the others].
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1000))]
        seeds: Option<u64>,
        /// The first seed.
        #[arg(long, default_value_t = 0, value_parser = crate::experiment::config::seed_parser())]
        first_seed: u64,
        /// A study: `[method.]section.key=v1,v2,…` (e.g. reptile-prl.ppo.actor_lr=1e-3,3e-3 or
        /// program.uniform_depth_prior=true,false); several --set make the grid of their values.
        #[arg(long)]
        set: Vec<String>,
        /// Output directory [default: runs/reproduce-PROFILE]; the same one resumes.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Independent runs at once (each on one thread).
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// The training variants' layout (stacking: route, route-nested, fixed, random; hiking:
        /// trail, trail-nested, fixed, random) or goal (hanoi: any, b) [default: route, trail,
        /// any]. Evaluation takes its nested and random layouts from it.
        #[arg(long = "layout", value_name = "LAYOUT_OR_GOAL")]
        option: Option<String>,
        /// Write plan.json and list the run ids, one per line (to run them elsewhere with --run).
        #[arg(long, conflicts_with_all = ["run", "collect"])]
        plan_only: bool,
        /// Run only this run of the plan (an id from --plan-only).
        #[arg(long, conflicts_with = "collect")]
        run: Option<String>,
        /// Assemble eval.csv, the figures and report.md from the finished runs only.
        #[arg(long)]
        collect: bool,
    },
    /// Print the program a programmatic policy learned, or export it as a standalone function.
    Program {
        /// Run directory of a `--method prl` run.
        dir: PathBuf,
        /// text (readable if/else code), rust or python (standalone `act(obs, h)` functions).
        #[arg(long, value_enum, default_value = "text")]
        format: crate::policy::program::print::Format,
    },
    /// Write a family's hand-built reference program (optimal on every evaluation variant of
    /// the default layout) as a checkpoint, for `metaprl program` and `metaprl eval`.
    Reference {
        /// hanoi, stacking or hiking.
        family: String,
        /// Output directory (must not already hold a run).
        #[arg(long)]
        out: PathBuf,
        /// Multiply every weight of the program by this factor: below 1 a softened reference,
        /// less crisp in its conditions and leaves, as a start for `train --init` (how far from
        /// the crisp program meta-training still finds its way back). Between 1e-3 and 1e3.
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
    },
    /// Measure throughput.
    Bench {
        #[command(subcommand)]
        what: bench::BenchCommand,
    },
}

fn run(args: Args, matches: &clap::ArgMatches) -> anyhow::Result<()> {
    match args.command {
        Command::Imitate { args } => {
            let argv = ["metaprl", "train", "--method", "imitate"]
                .into_iter()
                .map(String::from)
                .chain(args);
            let matches = Args::command().get_matches_from(argv);
            let args = Args::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
            run(args, &matches)
        }
        Command::Train {
            flags,
            config,
            out,
            resume,
        } => {
            let matches = matches.subcommand_matches("train").expect("train matches");
            if let Some(dir) = resume {
                let cmd = Args::command();
                let train = cmd.find_subcommand("train").expect("a train subcommand");
                let given: Vec<String> = train
                    .get_arguments()
                    .map(|a| a.get_id().as_str())
                    .filter(|&id| id != "resume")
                    .filter(|&id| matches!(matches.value_source(id), Some(clap::parser::ValueSource::CommandLine)))
                    .map(|id| format!("--{}", id.replace('_', "-")))
                    .collect();
                if !given.is_empty() {
                    return Err(crate::experiment::user_error(format!(
                        "--resume continues the run as {}/config.toml configures it: {} cannot be given with it",
                        dir.display(),
                        given.join(", ")
                    )));
                }
                return train::resume(&dir);
            }
            let cfg = crate::experiment::config::resolve(&flags, matches, config.as_deref())?;
            train::train(&cfg, out)
        }
        Command::Reproduce {
            profile,
            envs,
            methods,
            seeds,
            first_seed,
            set,
            out,
            jobs,
            option,
            plan_only,
            run,
            collect,
        } => reproduce::reproduce(reproduce::Request {
            profile,
            envs,
            methods,
            seeds: seeds.unwrap_or(profile.default_seeds()),
            first_seed,
            sets: set,
            out,
            jobs,
            option,
            plan_only,
            run,
            collect,
        }),
        Command::Program { dir, format } => train::program(&dir, format),
        Command::Reference { family, out, scale } => train::reference(&family, &out, scale),
        Command::Eval {
            dir,
            env,
            episodes,
            seed,
            json,
            crisp,
            fold_unseen,
        } => train::eval(
            &dir,
            env.as_deref(),
            episodes,
            seed,
            json,
            train::PlayAs { crisp, fold_unseen },
        ),
        Command::Envs => envs::list(),
        Command::Show { env, seed } => envs::show(&env, seed),
        Command::Solve { env, seed, json } => envs::solve(&env, seed, json),
        Command::Play { env, seed } => play::play(&env, seed),
        Command::Bench { what } => bench::run(what),
    }
}

/// The `metaprl` command line over `args` (the program name first, as `std::env::args_os`):
/// what the binary's `main` runs, and the Python package's `metaprl` entry point.
pub fn main_with<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    crate::nn::pin_one_thread();
    if let Err(e) = crate::experiment::interrupt::install_handler() {
        eprintln!("warning: cannot handle interrupt signals ({e}); Ctrl-C will not save a checkpoint");
    }
    let matches = match Args::command().try_get_matches_from(args) {
        Ok(m) => m,
        Err(e) => e.exit(),
    };
    let args = match Args::from_arg_matches(&matches) {
        Ok(args) => args,
        Err(e) => e.exit(),
    };
    match run(args, &matches) {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of our output went away (`metaprl solve hanoi:12 | head`): quietly done.
        Err(e) if e.is::<out::BrokenPipe>() => ExitCode::SUCCESS,
        Err(e)
            if e.is::<crate::experiment::interrupt::Interrupted>() || crate::experiment::interrupt::interrupted() =>
        {
            eprintln!("{e:#}");
            ExitCode::from(crate::experiment::interrupt::exit_code())
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
