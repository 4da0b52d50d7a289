//! A training run's configuration: defaults, then a TOML file, then command-line flags, each
//! overriding the one before; the resolved whole is written beside the results.

use std::path::Path;

use anyhow::Result;
use clap::ArgMatches;
use clap::parser::ValueSource;
use serde::{Deserialize, Serialize};

use super::user_error;
use crate::algo::PpoConfig;
use crate::policy::program::{CellKind, ProgramConfig};

/// The training methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// PPO with the paper's MLP actor-critic, trained on one variant.
    Ppo,
    /// A programmatic policy trained with PPO on one variant: bilevel search, extraction,
    /// fine-tuning ([program] cells = linear | gru).
    Prl,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Ppo => "ppo",
            Method::Prl => "prl",
        }
    }
}

/// What every run names: method, environment, budget, seed.
#[derive(Clone, Debug, Serialize, Deserialize, clap::Args)]
pub struct RunArgs {
    /// Training method.
    #[arg(long, value_enum, default_value = "ppo")]
    pub method: Method,
    /// Variant to train on, e.g. hanoi:3, stacking:2, cartpole.
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub env: Option<String>,
    /// Environment steps to train for.
    #[arg(long, default_value_t = 200_000)]
    pub steps: u64,
    /// Seed of the weights, the sampling and the episodes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// The resolved configuration of a training run (`config.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub method: Method,
    pub env: String,
    pub steps: u64,
    pub seed: u64,
    #[serde(default)]
    pub ppo: PpoConfig,
    #[serde(default)]
    pub program: ProgramConfig,
}

/// Put `cli`'s values into `table` where the flag was given or the table lacks the key.
fn overlay<T: Serialize>(cli: &T, matches: &ArgMatches, table: &mut toml::Table) -> Result<()> {
    let cli = toml::Table::try_from(cli)?;
    for (key, value) in cli {
        let from_flag = matches!(matches.value_source(&key), Some(ValueSource::CommandLine));
        if from_flag || !table.contains_key(&key) {
            table.insert(key, value);
        }
    }
    Ok(())
}

/// Read a TOML config file into a table, with errors naming the file.
pub fn read_table(path: &Path) -> Result<toml::Table> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| user_error(format!("{}: cannot read the config file: {e}", path.display())))?;
    text.parse::<toml::Table>().map_err(|e| user_error(format!("{}: {e}", path.display())))
}

/// Take section `name` out of `table` (empty if absent).
fn section(table: &mut toml::Table, name: &str, origin: &str) -> Result<toml::Table> {
    match table.remove(name) {
        Some(toml::Value::Table(t)) => Ok(t),
        Some(_) => Err(user_error(format!("{origin}: '{name}' must be a table ([{name}])"))),
        None => Ok(toml::Table::new()),
    }
}

/// A value chosen by a flag, else by the file, else the default.
fn chosen<T: for<'de> Deserialize<'de>>(flag: Option<T>, file: Option<&toml::Value>, default: T) -> T {
    flag.or_else(|| file.and_then(|v| v.clone().try_into().ok())).unwrap_or(default)
}

/// Method presets, applied under the file and the flags: the paper's recurrent buffer for the
/// GRU method (SPEC §3.1: 500 steps in 16 chunks, 2 chunks a minibatch).
fn preset(method: Method, cells: CellKind, ppo: &mut toml::Table) {
    if method == Method::Prl && cells == CellKind::Gru {
        for (k, v) in [("buffer_size", 500), ("chunks", 16), ("chunks_per_minibatch", 2)] {
            ppo.entry(k).or_insert(toml::Value::Integer(v));
        }
    }
}

/// Resolve defaults ← method preset ← `file` ← flags into a [`TrainConfig`].
pub fn resolve(
    run: &RunArgs,
    ppo: &PpoConfig,
    program: &ProgramConfig,
    matches: &ArgMatches,
    file: Option<&Path>,
) -> Result<TrainConfig> {
    let mut table = match file {
        Some(path) => read_table(path)?,
        None => toml::Table::new(),
    };
    let origin = file.map_or("the command line".to_string(), |p| p.display().to_string());
    let flag = |id: &str| matches!(matches.value_source(id), Some(ValueSource::CommandLine));
    let mut ppo_table = section(&mut table, "ppo", &origin)?;
    let mut program_table = section(&mut table, "program", &origin)?;
    let method = chosen(flag("method").then_some(run.method), table.get("method"), run.method);
    let cells = chosen(flag("cells").then_some(program.cells), program_table.get("cells"), program.cells);
    preset(method, cells, &mut ppo_table);
    overlay(run, matches, &mut table)?;
    overlay(ppo, matches, &mut ppo_table)?;
    overlay(program, matches, &mut program_table)?;
    table.insert("ppo".into(), toml::Value::Table(ppo_table));
    table.insert("program".into(), toml::Value::Table(program_table));
    if !table.contains_key("env") {
        return Err(user_error("no environment given: pass --env (e.g. --env hanoi:3) or set env in the config file"));
    }
    let cfg: TrainConfig = table.try_into().map_err(|e| user_error(format!("{origin}: {e}")))?;
    cfg.ppo.validate().map_err(|e| user_error(format!("{origin}: {e}")))?;
    cfg.program.validate().map_err(|e| user_error(format!("{origin}: {e}")))?;
    crate::env::EnvSpec::parse(&cfg.env).map_err(|e| user_error(e.to_string()))?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{CommandFactory, FromArgMatches, Parser};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        run: RunArgs,
        #[command(flatten)]
        ppo: PpoConfig,
        #[command(flatten)]
        program: ProgramConfig,
    }

    fn resolve_with(args: &[&str], file: Option<&str>) -> Result<TrainConfig> {
        let matches = Cli::command().try_get_matches_from(std::iter::once("x").chain(args.iter().copied()))?;
        let cli = Cli::from_arg_matches(&matches)?;
        let dir = std::env::temp_dir().join(format!("metaprl-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let path = dir.join(format!("c{}.toml", args.len()));
        if let Some(text) = file {
            std::fs::write(&path, text)?;
        }
        resolve(&cli.run, &cli.ppo, &cli.program, &matches, file.map(|_| path.as_path()))
    }

    #[test]
    fn flags_override_file_which_overrides_defaults() {
        let file = "env = \"hanoi:3\"\nsteps = 5000\n[ppo]\nepochs = 7\nactor_lr = 0.001\n";
        let cfg = resolve_with(&["--epochs", "3"], Some(file)).unwrap();
        assert_eq!((cfg.env.as_str(), cfg.steps, cfg.ppo.epochs, cfg.ppo.actor_lr), ("hanoi:3", 5000, 3, 0.001));
        assert_eq!(cfg.ppo.minibatch_size, 64, "default kept");
        let cfg = resolve_with(&["--env", "stacking:2"], Some(file)).unwrap();
        assert_eq!(cfg.env, "stacking:2");
        assert_eq!(PpoConfig::default().buffer_size, 2048);
    }

    #[test]
    fn gru_preset_sits_under_file_and_flags() {
        let cfg = resolve_with(&["--env", "hanoi:2", "--method", "prl", "--cells", "gru"], None).unwrap();
        assert_eq!((cfg.ppo.buffer_size, cfg.ppo.chunks, cfg.ppo.chunks_per_minibatch), (500, 16, 2));
        let cfg = resolve_with(&["--env", "hanoi:2", "--method", "prl", "--cells", "gru", "--buffer-size", "640"], None).unwrap();
        assert_eq!(cfg.ppo.buffer_size, 640);
        let file = "env = \"hanoi:2\"\nmethod = \"prl\"\n[program]\ncells = \"gru\"\n[ppo]\nchunks = 8\n";
        let cfg = resolve_with(&[], Some(file)).unwrap();
        assert_eq!((cfg.ppo.buffer_size, cfg.ppo.chunks), (500, 8));
        let cfg = resolve_with(&["--env", "hanoi:2", "--method", "prl"], None).unwrap();
        assert_eq!(cfg.ppo.buffer_size, 2048, "linear cells keep PPO's buffer");
    }

    #[test]
    fn bad_files_are_clear_errors() {
        let e = resolve_with(&[], Some("env = \"hanoi:3\"\n[ppo]\nepoch = 3\n")).unwrap_err().to_string();
        assert!(e.contains("unknown field `epoch`"), "{e}");
        let e = resolve_with(&[], Some("env = \"hanoi:3\"\n[ppo]\nepochs = \"five\"\n")).unwrap_err().to_string();
        assert!(e.contains("epochs") && e.contains(".toml"), "{e}");
        let e = resolve_with(&[], Some("env = \"hanoi:3\"\nlearning = 1\n")).unwrap_err().to_string();
        assert!(e.contains("unknown field `learning`"), "{e}");
        let e = resolve_with(&[], None).unwrap_err().to_string();
        assert!(e.contains("--env"), "{e}");
        let e = resolve_with(&["--env", "stacking:9"], None).unwrap_err().to_string();
        assert!(e.contains("1 to 8 plates"), "{e}");
        let e = resolve_with(&["--env", "hanoi:2", "--epochs", "0"], None).unwrap_err().to_string();
        assert!(e.contains("epochs must be at least 1"), "{e}");
    }
}
