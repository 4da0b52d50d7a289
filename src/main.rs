//! The `metaprl` command line: parsing and dispatch only; the work lives in the library and
//! in `cli/` (printing, the terminal game, benchmarks).

mod cli;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Meta-reinforcement learning of programmatic policies (Tower of Hanoi, Stacking, Hiking).
#[derive(Parser)]
#[command(name = "metaprl", version, about, propagate_version = true)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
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
    /// Measure throughput.
    Bench {
        #[command(subcommand)]
        what: cli::bench::BenchCommand,
    },
}

fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Envs => cli::envs::list(),
        Command::Show { env, seed } => cli::envs::show(&env, seed),
        Command::Solve { env, seed, json } => cli::envs::solve(&env, seed, json),
        Command::Play { env, seed } => cli::play::play(&env, seed),
        Command::Bench { what } => cli::bench::run(what),
    }
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
