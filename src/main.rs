//! The `metaprl` command line: parsing and dispatch only; the work lives in the library and
//! in `cli/` (printing, the terminal game, benchmarks).

mod cli;

/// candle allocates a fresh buffer for every tensor operation; mimalloc's thread-local free
/// lists make those small allocations cheaper than glibc's (malloc/free were ~15 % of a PPO
/// update in a profile).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use std::process::ExitCode;

use std::path::PathBuf;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use metaprl::algo::PpoConfig;
use metaprl::experiment::config::RunArgs;
use metaprl::policy::program::ProgramConfig;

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
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Play the exact solver's plan and print each step and the return.
    Solve {
        /// Variant, e.g. hanoi:7.
        env: String,
        /// Episode seed (random layouts).
        #[arg(long, default_value_t = 0)]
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
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Train a policy on one variant; writes config.toml, metrics.csv, timing.csv and a checkpoint.
    Train {
        #[command(flatten)]
        run: RunArgs,
        #[command(flatten)]
        ppo: PpoConfig,
        #[command(flatten)]
        program: ProgramConfig,
        #[command(flatten)]
        reptile: metaprl::algo::ReptileConfig,
        /// TOML file with any of these settings (top level: method, env, steps, seed; sections [ppo], [program], [reptile]).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output directory (must not already hold a run) [default: runs/METHOD-ENV-sSEED].
        #[arg(long)]
        out: Option<PathBuf>,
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
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print one JSON array, an object per variant.
        #[arg(long)]
        json: bool,
    },
    /// Train every method on every environment, evaluate zero-shot and few-shot, and write
    /// eval.csv, the figures, programs/ and report.md (resumes an interrupted reproduction).
    Reproduce {
        /// quick: budgets scaled to minutes; paper: the paper's budgets (hours).
        #[arg(long, value_enum, default_value = "quick")]
        profile: metaprl::experiment::reproduce::Profile,
        /// Environment families.
        #[arg(long, value_delimiter = ',', default_value = "hanoi,stacking,hiking")]
        envs: Vec<String>,
        /// Seeds per method.
        #[arg(long, default_value_t = 1)]
        seeds: u64,
        /// Output directory [default: runs/reproduce-PROFILE]; the same one resumes.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Independent runs at once (each on one thread).
        #[arg(long, default_value_t = 2)]
        jobs: usize,
    },
    /// Print the program a programmatic policy learned, or export it as a standalone function.
    Program {
        /// Run directory of a `--method prl` run.
        dir: PathBuf,
        /// text (readable if/else code), rust or python (standalone `act(obs, h)` functions).
        #[arg(long, value_enum, default_value = "text")]
        format: metaprl::policy::program::print::Format,
    },
    /// Measure throughput.
    Bench {
        #[command(subcommand)]
        what: cli::bench::BenchCommand,
    },
}

fn run(args: Args, matches: &clap::ArgMatches) -> anyhow::Result<()> {
    match args.command {
        Command::Train {
            run,
            ppo,
            program,
            reptile,
            config,
            out,
        } => {
            let matches = matches.subcommand_matches("train").expect("train matches");
            let cfg = metaprl::experiment::config::resolve(&run, &ppo, &program, &reptile, matches, config.as_deref())?;
            cli::train::train(&cfg, out)
        }
        Command::Reproduce {
            profile,
            envs,
            seeds,
            out,
            jobs,
        } => cli::reproduce::reproduce(profile, &envs, seeds, out, jobs),
        Command::Program { dir, format } => cli::train::program(&dir, format),
        Command::Eval {
            dir,
            env,
            episodes,
            seed,
            json,
        } => cli::train::eval(&dir, env.as_deref(), episodes, seed, json),
        Command::Envs => cli::envs::list(),
        Command::Show { env, seed } => cli::envs::show(&env, seed),
        Command::Solve { env, seed, json } => cli::envs::solve(&env, seed, json),
        Command::Play { env, seed } => cli::play::play(&env, seed),
        Command::Bench { what } => cli::bench::run(what),
    }
}

fn main() -> ExitCode {
    metaprl::nn::pin_one_thread();
    metaprl::experiment::train::install_interrupt_handler();
    let matches = Args::command().get_matches();
    let args = match Args::from_arg_matches(&matches) {
        Ok(args) => args,
        Err(e) => e.exit(),
    };
    match run(args, &matches) {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of our output went away (`metaprl solve hanoi:12 | head`): quietly done.
        Err(e) if e.is::<cli::out::BrokenPipe>() => ExitCode::SUCCESS,
        Err(e) if e.is::<metaprl::experiment::train::Interrupted>() => {
            eprintln!("{e}");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
