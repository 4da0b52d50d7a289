//! One path from settings to a run: `train` (with the same profile) and `reproduce` resolve
//! the same configuration for the same method, and `metaprl config` prints the bytes a run's
//! config.toml holds.

mod common;

use clap::{CommandFactory, FromArgMatches, Parser};
use metaprl::experiment::config::{Method, TrainConfig, TrainFlags};
use metaprl::experiment::profile::Profile;
use metaprl::experiment::reproduce::{PAPER_METHODS, PlanSpec, plan, settings_grid};
use metaprl::experiment::resolve::resolve_command;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    flags: TrainFlags,
}

/// What `metaprl train ARGS --set SETS --profile PROFILE` resolves.
fn train(args: &[&str], sets: &[&str], profile: Profile) -> TrainConfig {
    let matches = Cli::command()
        .try_get_matches_from(std::iter::once("train").chain(args.iter().copied()))
        .unwrap();
    let cli = Cli::from_arg_matches(&matches).unwrap();
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    resolve_command(&cli.flags, &matches, None, &sets, Some(profile)).unwrap()
}

fn spec(families: &[&str], methods: &[Method], sets: &[&str], profile: Profile) -> PlanSpec {
    PlanSpec {
        profile,
        families: families.iter().map(|s| s.to_string()).collect(),
        methods: methods.to_vec(),
        seeds: vec![3],
        settings: settings_grid(&sets.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap(),
        option: None,
    }
}

#[test]
fn train_and_reproduce_resolve_single_task_gru_prl_alike() {
    let planned = plan(&spec(
        &["stacking"],
        &[Method::Prl],
        &["prl.program.cells=gru"],
        Profile::Quick,
    ))
    .unwrap();
    let run = planned.iter().find(|p| p.cfg.env == "stacking:1").unwrap();
    let trained = train(
        &[
            "--method",
            "prl",
            "--cells",
            "gru",
            "--env",
            "stacking:1",
            "--seed",
            "3",
        ],
        &[],
        Profile::Quick,
    );
    assert_eq!(run.cfg, trained);
    // The GRU cells bring their presets with them, whichever command names them.
    assert_eq!(
        (
            trained.ppo.buffer_size,
            trained.ppo.chunks,
            trained.ppo.chunks_per_minibatch
        ),
        (500, 500, 63)
    );
    // `train --set` is the same layer as reproduce's.
    let via_set = train(
        &["--method", "prl", "--env", "stacking:1", "--seed", "3"],
        &["program.cells=gru"],
        Profile::Quick,
    );
    assert_eq!(via_set, trained);
}

#[test]
fn every_method_of_the_quick_profile_resolves_alike_in_train_and_reproduce() {
    for family in ["hanoi", "stacking", "hiking"] {
        for run in plan(&spec(&[family], &PAPER_METHODS, &[], Profile::Quick)).unwrap() {
            let args = ["--method", run.cfg.method.name(), "--env", &run.cfg.env, "--seed", "3"];
            assert_eq!(train(&args, &[], Profile::Quick), run.cfg, "{}", run.id);
        }
    }
}

#[test]
fn config_prints_what_train_writes() {
    let out = common::TempDir::new("run");
    let args = [
        "--method",
        "prl",
        "--cells",
        "gru",
        "--env",
        "hanoi:1",
        "--steps",
        "500",
        "--set",
        "ppo.epochs=2",
    ];
    let printed = common::metaprl(&[&["config"][..], &args].concat(), &[]);
    assert!(printed.status.success(), "{}", common::stderr(&printed));
    common::train_ok(&args, out.path());
    let written = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert_eq!(common::stdout(&printed), written);
    assert!(
        written.contains("epochs = 2") && written.contains("buffer_size = 500"),
        "{written}"
    );
}

#[test]
fn the_docs_presets_table_is_what_metaprl_presets_prints() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/defaults.md")).unwrap();
    let start = "<!-- presets: the output of `metaprl presets` -->\n";
    let table = readme
        .split_once(start)
        .and_then(|(_, rest)| rest.split_once("<!-- end of presets -->"))
        .map(|(table, _)| table)
        .expect("the presets markers of docs/defaults.md");
    assert_eq!(
        table,
        metaprl::experiment::presets::markdown(),
        "regenerate the table: `metaprl presets`"
    );
}
