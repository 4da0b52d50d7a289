//! The command line: argument parsing, dispatch, and the commands that print (tables, the
//! terminal game, benchmarks). The binary's `main` and the Python package's `metaprl` entry
//! point both call [`main_with`].

pub mod bench;
pub mod envs;
pub mod eval;
pub mod out;
pub mod play;
pub mod program;
pub mod reproduce;
pub mod train;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

use crate::experiment::config::seed_parser;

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
        #[arg(long, default_value_t = 0, value_parser = seed_parser())]
        seed: u64,
    },
    /// Play the exact solver's plan and print each step and the return.
    Solve {
        /// Variant, e.g. hanoi:7.
        env: String,
        /// Episode seed (random layouts).
        #[arg(long, default_value_t = 0, value_parser = seed_parser())]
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
        #[arg(long, default_value_t = 0, value_parser = seed_parser())]
        seed: u64,
    },
    /// Train a policy; writes config.toml, metrics.csv, timing.csv and a checkpoint.
    Train(train::TrainArgs),
    /// Print the configuration a run of these settings would train with (the bytes its
    /// config.toml will hold), without training.
    Config(train::SettingsArgs),
    /// Print the methods' presets: every setting a method trains with other than SPEC's
    /// defaults (and SPEC's own per-method values), why, and the study that chose it.
    Presets,
    /// Fit a policy to the exact solver's actions on training variants (supervised), e.g.
    /// `metaprl imitate --env stacking:1-4 --policy program-linear --out DIR`: the same as
    /// `metaprl train --method imitate …`, which lists every setting.
    #[command(disable_help_flag = true)]
    Imitate {
        /// The arguments of `metaprl train --method imitate`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Search for the smallest program that plays training variants optimally (enumeration and
    /// exact fits on the solver's plans, no gradient), e.g. `metaprl synthesize --env hanoi:1-4
    /// --cells gru --leaf shared --out DIR`: the same as `metaprl train --method program-search
    /// …`, which lists every setting.
    #[command(disable_help_flag = true)]
    Synthesize {
        /// The arguments of `metaprl train --method program-search`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Evaluate a checkpoint greedily on variants, against the optimum.
    Eval(eval::EvalArgs),
    /// Train every method on every environment, evaluate zero-shot and few-shot, and write
    /// eval.csv, the figures, programs/ and report.md (resumes an interrupted reproduction); with
    /// --set, a study over a grid of settings.
    Reproduce(reproduce::ReproduceArgs),
    /// Print the goals table of a reproduction: per method, family and seed, whether its
    /// policies generalise (optimal on every nested variant, and on the held-out layouts of the
    /// unseen ones), judged from DIR/eval.csv.
    Goals {
        /// A reproduction's output directory (holding eval.csv), e.g. results/paper.
        dir: PathBuf,
    },
    /// Print the program a programmatic policy learned, or export it as a standalone function.
    Program {
        /// Run directory of a `--method prl` run.
        dir: PathBuf,
        /// text (readable if/else code), rust or python (standalone `act(obs, h)` functions).
        #[arg(long, value_enum, default_value = "text")]
        format: crate::policy::program::print::Format,
    },
    /// Simplify the program of a finished run in place, as training does at its end: choose the
    /// reading, then drop terms and round weights wherever the greedy actions stay the same on
    /// every state of greedy episodes on the training variants (from training seeds of their
    /// own). The weights as trained stay in trained.safetensors (`eval --trained`); a second
    /// call starts again from them.
    Simplify {
        /// Run directory holding an extracted program.
        dir: PathBuf,
        #[command(flatten)]
        set: crate::experiment::simplify::Overrides,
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
        /// the crisp program meta-training still finds its way back). Between 1e-3 and 1e3. The
        /// reference as built plays in the crisp reading, a scaled one in the soft reading.
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
    },
    /// Measure throughput.
    Bench {
        #[command(subcommand)]
        what: bench::BenchCommand,
    },
}

/// The name of the subcommand `matches` holds.
fn sub_name(matches: &clap::ArgMatches) -> &str {
    matches.subcommand_name().unwrap_or_default()
}

fn run(args: Args, matches: &clap::ArgMatches) -> anyhow::Result<()> {
    let sub = |name: &str| matches.subcommand_matches(name).expect("the subcommand's matches");
    match args.command {
        Command::Imitate { args } | Command::Synthesize { args } => {
            let method = if sub_name(matches) == "imitate" {
                "imitate"
            } else {
                "program-search"
            };
            let argv = ["metaprl", "train", "--method", method]
                .into_iter()
                .map(String::from)
                .chain(args);
            let matches = Args::command().get_matches_from(argv);
            let args = Args::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
            run(args, &matches)
        }
        Command::Train(a) => train::train(a, sub("train")),
        Command::Config(a) => train::config(&a, sub("config")),
        Command::Presets => out::outln!("{}", crate::experiment::presets::markdown().trim_end()),
        Command::Reproduce(a) => reproduce::reproduce(a),
        Command::Goals { dir } => reproduce::goals(&dir),
        Command::Program { dir, format } => program::program(&dir, format),
        Command::Simplify { dir, set } => program::simplify(&dir, set),
        Command::Reference { family, out, scale } => program::reference(&family, &out, scale),
        Command::Eval(a) => eval::eval(&a),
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
