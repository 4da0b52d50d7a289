//! The one path from settings to a run's configuration. Every command that starts a run
//! (`train`, `imitate`, `config`, `reproduce` and its `--run`, and so the Python sweep driver)
//! resolves it here, layer over layer, each overriding the ones before:
//!
//! defaults (SPEC) ← the method's presets ([`super::presets`]) ← a profile's budgets ← a
//! `--config` file ← `--set` overrides ← flags given on the command line.
//!
//! The presets are chosen for the method, family and condition cells the upper layers name,
//! so a setting that changes the cells (`--set prl.program.cells=gru`) brings the GRU cells'
//! presets with it, whichever command gives it.

use std::path::Path;

use anyhow::Result;
use clap::ArgMatches;
use clap::parser::ValueSource;

use super::config::{Method, RunArgs, TrainConfig, TrainFlags, family_of};
use super::presets::{preset_cells, presets_for};
use super::profile::Profile;
use super::user_error;
use crate::algo::{ImitateConfig, PpoConfig, ReptileConfig};
use crate::policy::program::{CellKind, ProgramConfig};

/// The sections of config.toml, below its top-level keys.
pub const SECTIONS: [&str; 4] = ["ppo", "program", "reptile", "imitate"];

/// Where a run's settings come from (above the defaults and the presets).
#[derive(Clone, Debug, Default)]
pub struct Sources {
    /// Budgets: the method's steps and the meta-iterations.
    pub profile: Option<Profile>,
    /// A `--config` file's settings.
    pub file: toml::Table,
    /// `--set` overrides, in order.
    pub sets: Vec<Override>,
    /// The flags given on the command line (only those given).
    pub flags: toml::Table,
    /// Flags given with the value config.toml leaves out (`--normalize-obs false`): whatever
    /// a lower layer set for them goes, and the default stands.
    pub cleared: Vec<(String, String)>,
    /// Where the settings came from, for error messages (a file's path, "the command line").
    pub origin: String,
}

/// Resolve `sources` into a validated [`TrainConfig`].
pub fn resolve(sources: &Sources) -> Result<TrainConfig> {
    let origin = &sources.origin;
    let bad = |e: &dyn std::fmt::Display| user_error(format!("{origin}: {e}"));
    let mut user = toml::Table::new();
    merge(&mut user, &sources.file).map_err(|e| bad(&e))?;
    let method = method_of(&user, &sources.flags);
    for o in &sources.sets {
        o.apply(method, &mut user)?;
    }
    merge(&mut user, &sources.flags).map_err(|e| bad(&e))?;
    let Some(env) = user.get("env").and_then(toml::Value::as_str).map(str::to_string) else {
        return Err(user_error(
            "no environment given: pass --env (e.g. --env hanoi:3) or set env in the config file",
        ));
    };
    let family = family_of(&env);
    let cells = user
        .get("program")
        .and_then(|p| p.get("cells"))
        .and_then(|c| c.clone().try_into::<CellKind>().ok())
        .unwrap_or_else(|| preset_cells(method, family));
    let mut table = defaults_table();
    for p in presets_for(method, family, cells) {
        set(&mut table, p.path(), p.value.toml());
    }
    if let Some(profile) = sources.profile {
        let b = profile.budgets();
        set(&mut table, ("", "steps"), toml::Value::Integer(b.steps(method) as i64));
        set(
            &mut table,
            ("reptile", "meta_iterations"),
            toml::Value::Integer(b.meta_iterations as i64),
        );
    }
    merge(&mut table, &user).map_err(|e| bad(&e))?;
    for (section, key) in &sources.cleared {
        match table.get_mut(section.as_str()) {
            Some(toml::Value::Table(t)) => t.remove(key.as_str()),
            _ => table.remove(key.as_str()),
        };
    }
    let mut cfg: TrainConfig = table.clone().try_into().map_err(|e| bad(&with_range(&e, &table)))?;
    // `--cond-features ''` parses as one empty name: the command line's way to say every feature
    // (the paper's class) where a preset restricts the conditions.
    cfg.program.cond_features.retain(|name| !name.is_empty());
    cfg.validate().map_err(|e| bad(&e))?;
    Ok(cfg)
}

/// A setting's deserialisation error (a negative count, a float for an integer) with the range
/// the setting's flag accepts: its own parser's message, so the range has one source.
fn with_range(e: &toml::de::Error, table: &toml::Table) -> String {
    use clap::Args;
    let msg = e.to_string();
    let Some(path) = msg.split("in `").nth(1).and_then(|r| r.split('`').next()) else {
        return msg;
    };
    let (section, key) = path.split_once('.').unwrap_or(("", path));
    let value = match section {
        "" => table.get(key),
        s => table.get(s).and_then(|t| t.get(key)),
    };
    let cmd = TrainFlags::augment_args(clap::Command::new("metaprl"));
    let id = clap_id(section, key);
    let (Some(value), Some(arg)) = (value, cmd.get_arguments().find(|a| a.get_id() == id.as_str())) else {
        return msg;
    };
    let text = match value {
        toml::Value::String(s) => s.clone(),
        toml::Value::Array(a) => a.iter().map(toml::Value::to_string).collect::<Vec<_>>().join(","),
        v => v.to_string(),
    };
    let Some(long) = arg.get_long().map(str::to_string) else {
        return msg;
    };
    match cmd
        .clone()
        .try_get_matches_from(["metaprl".to_string(), format!("--{long}={text}")])
    {
        Err(err) => {
            let why = err.to_string();
            let first = why.lines().next().unwrap_or_default().trim_start_matches("error: ");
            format!("{path}: {first}")
        }
        Ok(_) => msg,
    }
}

/// The method the layers name (the default if none does, or if it is not one: the error
/// comes when the whole is read).
fn method_of(user: &toml::Table, flags: &toml::Table) -> Method {
    flags
        .get("method")
        .or_else(|| user.get("method"))
        .and_then(|m| m.clone().try_into().ok())
        .unwrap_or(RunArgs::default().method)
}

/// Every default, as config.toml would hold it (no environment: each run names its own).
pub fn defaults_table() -> toml::Table {
    let mut t = toml::Table::try_from(RunArgs::default()).expect("the defaults serialise");
    let sections = [
        toml::Value::try_from(PpoConfig::default()),
        toml::Value::try_from(ProgramConfig::default()),
        toml::Value::try_from(ReptileConfig::default()),
        toml::Value::try_from(ImitateConfig::default()),
    ];
    for (name, value) in SECTIONS.into_iter().zip(sections) {
        t.insert(name.into(), value.expect("the defaults serialise"));
    }
    t
}

/// Set `key` of `section` (`""`: the top level) in `table`.
fn set(table: &mut toml::Table, (section, key): (&str, &str), value: toml::Value) {
    let t = if section.is_empty() {
        table
    } else {
        match table
            .entry(section)
            .or_insert_with(|| toml::Value::Table(Default::default()))
        {
            toml::Value::Table(t) => t,
            _ => unreachable!("sections of the defaults are tables"),
        }
    };
    t.insert(key.into(), value);
}

/// Put `layer`'s values into `table`, section by section.
fn merge(table: &mut toml::Table, layer: &toml::Table) -> std::result::Result<(), String> {
    for (key, value) in layer {
        match (SECTIONS.contains(&key.as_str()), value) {
            (true, toml::Value::Table(inner)) => {
                let t = table
                    .entry(key.clone())
                    .or_insert_with(|| toml::Value::Table(Default::default()));
                match t {
                    toml::Value::Table(t) => t.extend(inner.iter().map(|(k, v)| (k.clone(), v.clone()))),
                    _ => return Err(format!("'{key}' must be a table ([{key}])")),
                }
            }
            (true, _) => return Err(format!("'{key}' must be a table ([{key}])")),
            (false, _) => {
                table.insert(key.clone(), value.clone());
            }
        }
    }
    Ok(())
}

/// Read a TOML config file into a table, with errors naming the file.
pub fn read_table(path: &Path) -> Result<toml::Table> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| user_error(format!("{}: cannot read the config file: {e}", path.display())))?;
    text.parse::<toml::Table>()
        .map_err(|e| user_error(format!("{}: {}", path.display(), toml_error(&e))))
}

/// A TOML syntax error, with what bounds an integer the TOML reader itself refuses.
fn toml_error(e: &toml::de::Error) -> String {
    let msg = e.to_string();
    if msg.contains("u64 value was too large") {
        return format!(
            "{}\nTOML integers stop at 2⁶³ − 1, and every integer setting's range is far below that",
            msg.trim_end()
        );
    }
    msg
}

/// The flags given on the command line, as a config table, and those given with a value
/// config.toml leaves out ([`Sources::cleared`]).
pub fn flags_table(flags: &TrainFlags, matches: &ArgMatches) -> Result<(toml::Table, Vec<(String, String)>)> {
    let given = |section: &str, key: &str| {
        matches!(
            matches.value_source(&clap_id(section, key)),
            Some(ValueSource::CommandLine)
        )
    };
    let mut table = toml::Table::new();
    let mut cleared = Vec::new();
    let sections = [
        ("", toml::Table::try_from(&flags.run)?, flag_ids::<RunArgs>()),
        ("ppo", toml::Table::try_from(&flags.ppo)?, flag_ids::<PpoConfig>()),
        (
            "program",
            toml::Table::try_from(&flags.program)?,
            flag_ids::<ProgramConfig>(),
        ),
        (
            "reptile",
            toml::Table::try_from(&flags.reptile)?,
            flag_ids::<ReptileConfig>(),
        ),
        (
            "imitate",
            toml::Table::try_from(&flags.imitate)?,
            flag_ids::<ImitateConfig>(),
        ),
    ];
    for (section, values, keys) in sections {
        let mut picked = toml::Table::new();
        for key in keys.into_iter().filter(|k| given(section, k)) {
            match values.get(&key) {
                Some(v) => {
                    picked.insert(key, v.clone());
                }
                None => cleared.push((section.to_string(), key)),
            }
        }
        if section.is_empty() {
            table.extend(picked);
        } else if !picked.is_empty() {
            table.insert(section.into(), toml::Value::Table(picked));
        }
    }
    Ok((table, cleared))
}

/// The config keys of a section's flags (their clap ids, but for [`clap_id`]'s renaming).
fn flag_ids<T: clap::Args>() -> Vec<String> {
    T::augment_args(clap::Command::new("ids"))
        .get_arguments()
        .map(|a| match a.get_id().as_str() {
            "imitate_l1" => "l1".to_string(),
            id => id.to_string(),
        })
        .collect()
}

/// The id of the flag that sets `key` of `section`: the key itself, but for the one name two
/// sections share (`ppo.l1`, `imitate.l1`).
fn clap_id(section: &str, key: &str) -> String {
    match (section, key) {
        ("imitate", "l1") => "imitate_l1".into(),
        _ => key.into(),
    }
}

/// A command's settings resolved: its flags as clap parsed them, a `--config` file, `--set`
/// overrides (`[method.]section.key=value`, one value each) and a profile's budgets.
pub fn resolve_command(
    flags: &TrainFlags,
    matches: &ArgMatches,
    file: Option<&Path>,
    sets: &[String],
    profile: Option<Profile>,
) -> Result<TrainConfig> {
    let origin = file.map_or("the command line".to_string(), |p| p.display().to_string());
    let (flags, cleared) = flags_table(flags, matches)?;
    resolve(&Sources {
        profile,
        file: file.map(read_table).transpose()?.unwrap_or_default(),
        sets: sets.iter().map(|s| Override::parse(s)).collect::<Result<_>>()?,
        flags,
        cleared,
        origin,
    })
}

/// A config file's TOML text resolved alone (no flags), with errors naming `origin`.
pub fn from_toml_text(text: &str, origin: &str) -> Result<TrainConfig> {
    let file = text
        .parse::<toml::Table>()
        .map_err(|e| user_error(format!("{origin}: {}", toml_error(&e))))?;
    resolve(&Sources {
        file,
        origin: origin.into(),
        ..Sources::default()
    })
}

/// One override of a setting: `[method.]section.key=value` (or `key=value` at the top level).
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    method: Option<Method>,
    path: Vec<String>,
    value: toml::Value,
}

impl Override {
    pub fn parse(text: &str) -> Result<Override> {
        let bad = |why: &str| user_error(format!("--set '{text}': {why} (e.g. reptile-prl.ppo.actor_lr=1e-3)"));
        let (key, value) = text.split_once('=').ok_or_else(|| bad("no '='"))?;
        let mut path: Vec<String> = key.trim().split('.').map(str::to_string).collect();
        // A method prefix, unless the first part is the section of the same name:
        // `ppo.actor_lr` is PPO's section for every method, `ppo.ppo.actor_lr` the ppo method's.
        let top_level = |k: &str| ["steps", "seed", "env"].contains(&k);
        let method = Method::ALL
            .into_iter()
            .find(|m| m.name() == path[0])
            .filter(|_| path.len() >= 3 || (path.len() == 2 && top_level(&path[1])));
        if method.is_some() {
            path.remove(0);
        }
        if path.is_empty() || path.iter().any(String::is_empty) {
            return Err(bad("an empty key"));
        }
        // A TOML value if it is one (numbers, booleans, quoted strings, arrays), else a string.
        let value = format!("v = {}", value.trim())
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.trim().to_string()));
        Ok(Override { method, path, value })
    }

    /// Apply to `table` if it configures this override's method, and only to sections the
    /// method reads (a program setting leaves PPO's runs as they are, so they are shared).
    pub fn apply(&self, method: Method, table: &mut toml::Table) -> Result<()> {
        let reads = match self.path[0].as_str() {
            "program" => method.is_program() || method == Method::Imitate,
            "reptile" => method.is_reptile(),
            "imitate" => method == Method::Imitate,
            _ => true,
        };
        if self.method.is_some_and(|m| m != method) || !reads {
            return Ok(());
        }
        let (last, sections) = self.path.split_last().expect("a non-empty path");
        let mut t = table;
        for s in sections {
            t = match t
                .entry(s.clone())
                .or_insert_with(|| toml::Value::Table(Default::default()))
            {
                toml::Value::Table(inner) => inner,
                _ => return Err(user_error(format!("--set: '{s}' is not a section"))),
            };
        }
        t.insert(last.clone(), self.value.clone());
        Ok(())
    }
}

/// Expand `--set` flags (each `key=v1,v2,…`) into the grid of their combinations.
pub fn settings_grid(sets: &[String]) -> Result<Vec<Vec<String>>> {
    let mut grid: Vec<Vec<String>> = vec![Vec::new()];
    for set in sets {
        let (key, values) = set.split_once('=').ok_or_else(|| {
            user_error(format!(
                "--set '{set}': no '=' (e.g. program.uniform_depth_prior=true,false)"
            ))
        })?;
        let values: Vec<&str> = split_values(values);
        if values.is_empty() {
            return Err(user_error(format!("--set '{set}': no values")));
        }
        grid = grid
            .into_iter()
            .flat_map(|g| {
                values.iter().map(move |v| {
                    let mut g = g.clone();
                    g.push(format!("{}={}", key.trim(), v.trim()));
                    g
                })
            })
            .collect();
    }
    for g in &grid {
        for o in g {
            Override::parse(o)?;
        }
    }
    Ok(grid)
}

/// Split `v1,v2` at top-level commas (a TOML array `[64,64]` stays one value).
pub fn split_values(text: &str) -> Vec<&str> {
    let (mut out, mut depth, mut start) = (Vec::new(), 0i32, 0);
    for (i, c) in text.char_indices() {
        match c {
            '[' => depth += 1,
            ']' => depth -= 1,
            ',' if depth == 0 => {
                out.push(&text[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(&text[start..]);
    out.into_iter().filter(|v| !v.trim().is_empty()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::program::CellKind;
    use clap::{CommandFactory, FromArgMatches, Parser};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        flags: TrainFlags,
    }

    fn resolve_with(args: &[&str], file: Option<&str>) -> Result<TrainConfig> {
        let matches = Cli::command().try_get_matches_from(std::iter::once("x").chain(args.iter().copied()))?;
        let cli = Cli::from_arg_matches(&matches)?;
        // A directory of this call's own: tests run in parallel.
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("config.toml");
        if let Some(text) = file {
            std::fs::write(&path, text)?;
        }
        resolve_command(&cli.flags, &matches, file.map(|_| path.as_path()), &[], None)
    }

    #[test]
    fn flags_override_file_which_overrides_defaults() {
        let file = "env = \"hanoi:3\"\nsteps = 5000\n[ppo]\nepochs = 7\nactor_lr = 0.001\n";
        let cfg = resolve_with(&["--epochs", "3"], Some(file)).unwrap();
        assert_eq!(
            (cfg.env.as_str(), cfg.steps, cfg.ppo.epochs, cfg.ppo.actor_lr),
            ("hanoi:3", 5000, 3, 0.001)
        );
        assert_eq!(cfg.ppo.minibatch_size, 64, "default kept");
        let cfg = resolve_with(&["--env", "stacking:2"], Some(file)).unwrap();
        assert_eq!(cfg.env, "stacking:2");
        assert_eq!(PpoConfig::default().buffer_size, 2048);
    }

    #[test]
    fn gru_preset_sits_under_file_and_flags() {
        let chunking = |env: &str| {
            let cfg = resolve_with(&["--env", env, "--method", "prl", "--cells", "gru"], None).unwrap();
            (cfg.ppo.buffer_size, cfg.ppo.chunks, cfg.ppo.chunks_per_minibatch)
        };
        assert_eq!(chunking("hanoi:2"), (500, 16, 2), "SPEC's chunks on Hanoi");
        for env in ["stacking:2", "hiking:1-4"] {
            assert_eq!(
                chunking(env),
                (500, 500, 63),
                "{env}: one-step chunks, SPEC's steps per minibatch"
            );
        }
        let cfg = resolve_with(
            &[
                "--env",
                "hanoi:2",
                "--method",
                "prl",
                "--cells",
                "gru",
                "--buffer-size",
                "640",
            ],
            None,
        )
        .unwrap();
        assert_eq!(cfg.ppo.buffer_size, 640);
        let file = "env = \"stacking:2\"\nmethod = \"prl\"\n[program]\ncells = \"gru\"\n[ppo]\nchunks = 8\n";
        let err = resolve_with(&[], Some(file)).unwrap_err().to_string();
        assert!(
            err.contains("chunks_per_minibatch (63) must be between 1 and chunks (8): set both"),
            "{err}"
        );
        let file = format!("{file}chunks_per_minibatch = 2\n");
        let cfg = resolve_with(&[], Some(&file)).unwrap();
        assert_eq!(
            (cfg.ppo.buffer_size, cfg.ppo.chunks, cfg.ppo.chunks_per_minibatch),
            (500, 8, 2)
        );
        let cfg = resolve_with(&["--env", "hanoi:2", "--method", "prl"], None).unwrap();
        assert_eq!(cfg.ppo.buffer_size, 2048, "linear cells keep PPO's buffer");
    }

    #[test]
    fn reptile_presets_follow_the_paper_table() {
        let cfg = resolve_with(&["--env", "stacking:1-4", "--method", "reptile-prl-gru"], None).unwrap();
        assert_eq!(
            (cfg.ppo.actor_lr, cfg.ppo.buffer_size, cfg.program.cells),
            (2e-3, 500, CellKind::Gru)
        );
        assert_eq!((cfg.ppo.critic_lr, cfg.program.uniform_depth_prior), (4e-4, true));
        assert!(cfg.ppo.scale_rewards, "the GRU method scales rewards");
        // The SGD outer step of the mixture preset, ε = 1 → 0 (SPEC: 2e-2).
        assert_eq!((cfg.reptile.meta_iterations, cfg.reptile.meta_lr), (250, 1.0));
        let cfg = resolve_with(
            &[
                "--env",
                "stacking:1-4",
                "--method",
                "reptile-ppo",
                "--actor-lr",
                "0.001",
            ],
            None,
        )
        .unwrap();
        assert_eq!(
            (cfg.ppo.actor_lr, cfg.ppo.critic_lr, cfg.ppo.lr_decay),
            (0.001, 3e-4, false)
        );
        let cfg = resolve_with(&["--env", "hanoi:1-4", "--method", "reptile-prl"], None).unwrap();
        assert_eq!(
            (
                cfg.ppo.actor_lr,
                cfg.ppo.critic_lr,
                cfg.program.cells,
                cfg.ppo.buffer_size
            ),
            (2e-3, 1e-4, CellKind::Linear, 2048)
        );
        // PPO on several variants trains one policy on their mixture (`env::Mixture`).
        let cfg = resolve_with(&["--env", "hanoi:1-4"], None).unwrap();
        assert_eq!(
            (cfg.method, cfg.env.as_str(), cfg.ppo.actor_lr),
            (Method::Ppo, "hanoi:1-4", 3e-4)
        );
    }

    #[test]
    fn the_sparsity_preset_is_the_program_methods_on_stacking_only() {
        let l1 = |args: &[&str], file: Option<&str>| resolve_with(args, file).unwrap().ppo.l1;
        let prl = ["--method", "reptile-prl", "--env"];
        assert_eq!(l1(&[&prl[..], &["stacking:1-4"]].concat(), None), 1e-4);
        for env in ["hiking:1-4", "hanoi:1-4"] {
            assert_eq!(l1(&[&prl[..], &[env]].concat(), None), 0.0, "{env}");
        }
        let gru = ["--method", "reptile-prl-gru", "--env"];
        assert_eq!(l1(&[&gru[..], &["stacking:1-4"]].concat(), None), 3e-4);
        for env in ["hiking:1-4", "hanoi:1-4"] {
            assert_eq!(l1(&[&gru[..], &[env]].concat(), None), 0.0, "{env}");
        }
        assert_eq!(l1(&["--method", "prl", "--env", "stacking:2"], None), 0.0);
        // The family is the one trained on, wherever the environment is given.
        let file = "method = \"reptile-prl\"\nenv = \"stacking:1-4\"\n";
        assert_eq!(l1(&[], Some(file)), 1e-4);
        assert_eq!(l1(&["--env", "hiking:1-4"], Some(file)), 0.0, "the flag's env wins");
        // And it sits under the file and the flags like every preset.
        assert_eq!(l1(&[&prl[..], &["stacking:1-4", "--l1", "0"]].concat(), None), 0.0);
        let file0 = "method = \"reptile-prl\"\nenv = \"stacking:1-4\"\n[ppo]\nl1 = 0.0\n";
        assert_eq!(l1(&[], Some(file0)), 0.0);
    }

    #[test]
    fn the_reptile_program_methods_branch_on_the_gripper_on_stacking_only_and_keep_less_margin_on_hiking() {
        let cfg = |args: &[&str]| resolve_with(args, None).unwrap();
        let gripper = vec!["gripper_row".to_string(), "gripper_col".into()];
        for method in ["reptile-prl", "reptile-prl-gru"] {
            let stacking = cfg(&["--method", method, "--env", "stacking:1-4"]);
            assert_eq!(stacking.program.cond_features, gripper, "{method}");
            assert_eq!(stacking.program.simplify_refit_l1, 0.1, "{method}");
            // The GRU method's Stacking programs try the crisp reading first, ReptilePRL's not.
            let gru = method == "reptile-prl-gru";
            let p = &stacking.program;
            assert_eq!((p.simplify_crisp, p.simplify_crisp_first), (gru, gru), "{method}");
            assert_eq!(p.simplify_crisp_margin, if gru { 1.0 } else { 0.0 }, "{method}");
            // Less of the margin kept on Hiking alone.
            assert_eq!(stacking.program.simplify_margin, 0.5, "{method}");
            let hiking = cfg(&["--method", method, "--env", "hiking:1-4"]);
            assert_eq!(hiking.program.simplify_margin, 0.25, "{method}");
            assert_eq!(
                cfg(&["--method", method, "--env", "hanoi:1-4"]).program.simplify_margin,
                0.5
            );
            // SPEC's entropy bonus, on Stacking too.
            assert_eq!(stacking.ppo.ent_coef, 0.01, "{method}");
            for env in ["hiking:1-4", "hanoi:1-4"] {
                let other = cfg(&["--method", method, "--env", env]);
                assert!(other.program.cond_features.is_empty(), "{method} {env}");
                assert_eq!(other.program.simplify_refit_l1, 0.03, "{method} {env}");
            }
            // `--cond-features ''` and an empty list in a study's --set: the paper's class.
            let paper = cfg(&["--method", method, "--env", "stacking:1-4", "--cond-features", ""]);
            assert!(paper.program.cond_features.is_empty(), "{method}");
            let file = format!("method = \"{method}\"\nenv = \"stacking:1-4\"\n[program]\ncond_features = []\n");
            assert!(
                resolve_with(&[], Some(&file)).unwrap().program.cond_features.is_empty(),
                "{method}"
            );
        }
        for method in ["ppo", "reptile-ppo", "program-search"] {
            assert!(
                cfg(&["--method", method, "--env", "stacking:1-4"])
                    .program
                    .cond_features
                    .is_empty(),
                "{method}"
            );
        }
        assert!(
            cfg(&["--method", "prl", "--env", "stacking:2"])
                .program
                .cond_features
                .is_empty()
        );
    }

    #[test]
    fn the_gru_method_normalises_observations_on_stacking_only() {
        let norm = |args: &[&str]| resolve_with(args, None).unwrap().ppo.normalize_obs;
        assert!(norm(&["--method", "reptile-prl-gru", "--env", "stacking:1-4"]));
        // Hanoi and Hiking select θ (reptile.select_every), which the normalisation refuses.
        for env in ["hiking:1-4", "hanoi:1-4"] {
            assert!(!norm(&["--method", "reptile-prl-gru", "--env", env]), "{env}");
        }
        for method in ["reptile-prl", "reptile-ppo", "ppo", "prl"] {
            assert!(!norm(&["--method", method, "--env", "stacking:1-4"]), "{method}");
        }
        let off = [
            "--method",
            "reptile-prl-gru",
            "--env",
            "stacking:1-4",
            "--normalize-obs",
            "false",
        ];
        assert!(!norm(&off), "a flag overrides the preset");
    }

    #[test]
    fn the_reptile_program_methods_clip_their_inputs() {
        let clip = |args: &[&str]| resolve_with(args, None).unwrap().program.clip_to_seen;
        for method in ["reptile-prl", "reptile-prl-gru"] {
            for env in ["stacking:1-4", "hiking:1-4", "hanoi:1-4"] {
                assert!(clip(&["--method", method, "--env", env]), "{method} {env}");
            }
            let flag = ["--method", method, "--env", "stacking:1-4", "--clip-to-seen", "false"];
            assert!(!clip(&flag), "a flag overrides the preset");
        }
        for method in ["prl", "imitate", "reptile-ppo", "ppo"] {
            assert!(!clip(&["--method", method, "--env", "stacking:2"]), "{method}");
        }
    }

    #[test]
    fn reward_scaling_is_preset_for_the_gru_method_and_reptile_prl_on_stacking() {
        let scale = |args: &[&str]| resolve_with(args, None).unwrap().ppo.scale_rewards;
        for env in ["stacking:1-4", "hanoi:1-4", "hiking:1-4"] {
            assert!(scale(&["--method", "reptile-prl-gru", "--env", env]), "{env}");
            assert_eq!(
                scale(&["--method", "reptile-prl", "--env", env]),
                env.starts_with("stacking"),
                "{env}"
            );
            assert!(!scale(&["--method", "reptile-ppo", "--env", env]), "{env}");
        }
        assert!(!scale(&["--method", "prl", "--env", "stacking:2"]));
        assert!(!scale(&[
            "--method",
            "reptile-prl",
            "--env",
            "stacking:1-4",
            "--scale-rewards",
            "false"
        ]));
    }

    #[test]
    fn mixture_inner_runs_are_preset_for_every_reptile_method() {
        use crate::algo::{InnerTask, Outer};
        let reptile = |args: &[&str]| {
            let r = resolve_with(args, None).unwrap().reptile;
            (r.inner_task, r.outer, r.meta_lr)
        };
        for env in ["hanoi:1-4", "stacking:1-4", "hiking:1-4"] {
            assert_eq!(
                reptile(&["--method", "reptile-prl", "--env", env]),
                (InnerTask::Mixture, Outer::Sgd, 1.0),
                "{env}"
            );
        }
        for env in ["hanoi:1-4", "stacking:1-4", "hiking:1-4"] {
            assert_eq!(
                reptile(&["--method", "reptile-prl-gru", "--env", env]),
                (InnerTask::Mixture, Outer::Sgd, 1.0),
                "{env}"
            );
        }
        // ReptilePPO gets the programs' Reptile (results/study/reptile-ppo/).
        assert_eq!(
            reptile(&["--method", "reptile-ppo", "--env", "hanoi:1-4"]),
            (InnerTask::Mixture, Outer::Sgd, 1.0)
        );
        assert_eq!(
            reptile(&["--method", "reptile-prl", "--env", "hiking:1-4", "--inner-task", "one"]).0,
            InnerTask::One
        );
    }

    #[test]
    fn selection_is_preset_for_the_program_methods_on_hanoi_and_hiking() {
        let every = |args: &[&str]| resolve_with(args, None).unwrap().reptile.select_every;
        for method in ["reptile-prl", "reptile-prl-gru"] {
            for env in ["hanoi:1-4", "hiking:1-4"] {
                assert_eq!(every(&["--method", method, "--env", env]), 1, "{method} on {env}");
            }
            assert_eq!(every(&["--method", method, "--env", "stacking:1-4"]), 0, "{method}");
            assert_eq!(
                every(&["--method", method, "--env", "hiking:1-4", "--select-every", "0"]),
                0
            );
        }
        assert_eq!(every(&["--method", "reptile-ppo", "--env", "hiking:1-4"]), 0);
        let file = "method = \"reptile-prl\"\nenv = \"hiking:1-4\"\n[reptile]\nselect_every = 5\n";
        assert_eq!(resolve_with(&[], Some(file)).unwrap().reptile.select_every, 5);
    }

    #[test]
    fn cond_features_come_from_a_flag_or_a_file_and_stay_out_of_a_default_config() {
        let features = |args: &[&str], file| resolve_with(args, file).unwrap().program.cond_features;
        let want = vec!["gripper_row".to_string(), "gripper_col".into()];
        assert_eq!(
            features(
                &[
                    "--method",
                    "prl",
                    "--env",
                    "stacking:2",
                    "--cond-features",
                    "gripper_row,gripper_col"
                ],
                None
            ),
            want
        );
        let file =
            "method = \"prl\"\nenv = \"stacking:2\"\n[program]\ncond_features = [\"gripper_row\", \"gripper_col\"]\n";
        assert_eq!(features(&[], Some(file)), want);
        let default = resolve_with(&["--method", "prl", "--env", "stacking:2"], None).unwrap();
        assert!(default.program.cond_features.is_empty());
        // The runs written before the field keep their config.toml, hence their names.
        assert!(!toml::to_string(&default).unwrap().contains("cond_features"));
    }

    #[test]
    fn normalize_obs_stays_out_of_a_default_config_and_refuses_what_it_cannot_fold() {
        let base = ["--method", "reptile-prl", "--env", "stacking:1-4"];
        let default = resolve_with(&base, None).unwrap();
        assert!(!default.ppo.normalize_obs);
        assert!(!toml::to_string(&default).unwrap().contains("normalize_obs"));
        let on = resolve_with(&[&base[..], &["--normalize-obs", "true"]].concat(), None).unwrap();
        assert!(toml::to_string(&on).unwrap().contains("normalize_obs = true"));
        let refused = |args: &[&str], want: &str| {
            let e = format!("{:#}", resolve_with(args, None).unwrap_err());
            assert!(e.contains(want), "{args:?}: {e}");
        };
        // The GRU method's Hanoi preset selects θ (reptile.select_every = 1).
        refused(
            &[
                "--method",
                "reptile-prl-gru",
                "--env",
                "hanoi:1-4",
                "--normalize-obs",
                "true",
            ],
            "set select_every = 0",
        );
        refused(
            &["--method", "imitate", "--env", "hanoi:1-4", "--normalize-obs", "true"],
            "imitation fits raw features",
        );
        refused(
            &[
                "--method",
                "prl",
                "--env",
                "stacking:2",
                "--normalize-obs",
                "true",
                "--init",
                "somewhere",
            ],
            "needs a fresh policy",
        );
    }

    #[test]
    fn bad_files_are_clear_errors() {
        let e = resolve_with(&[], Some("env = \"hanoi:3\"\n[ppo]\nepoch = 3\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `epoch`"), "{e}");
        let e = resolve_with(&[], Some("env = \"hanoi:3\"\n[ppo]\nepochs = \"five\"\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("epochs") && e.contains(".toml"), "{e}");
        let e = resolve_with(&[], Some("env = \"hanoi:3\"\nlearning = 1\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `learning`"), "{e}");
        let e = resolve_with(&[], None).unwrap_err().to_string();
        assert!(e.contains("--env"), "{e}");
        let e = resolve_with(&["--env", "stacking:9"], None).unwrap_err().to_string();
        assert!(e.contains("1 to 8 plates"), "{e}");
        // A count out of a type's range names the key and the flag's range.
        let e = resolve_with(&[], Some("env = \"hanoi:3\"\n[ppo]\nepochs = -3\n"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("ppo.epochs: invalid value '-3' for '--epochs <EPOCHS>': a whole number from 1 to 1000"),
            "{e}"
        );
        let e = resolve_with(&["--env", "hanoi:2", "--epochs", "0"], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("epochs") && e.contains("1 to 1000"), "{e}");
    }
}
