//! The README's generated blocks are what the commands print (`scripts/update_readme.py` fills
//! them): the goals table of `results/paper`, the programs it and docs/programs.md show; and it
//! stays short.

use std::path::Path;

mod common;
use common::{TempDir, metaprl, stderr, stdout};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn readme() -> String {
    std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap()
}

/// The text between `start` (a whole line) and `<!-- end of … -->`.
fn block<'a>(text: &'a str, start: &str) -> &'a str {
    let (_, rest) = text
        .split_once(&format!("{start}\n"))
        .unwrap_or_else(|| panic!("the README's marker {start}"));
    rest.split_once("<!-- end of ").expect("its end marker").0
}

#[test]
fn the_goals_table_is_metaprl_goals_of_results_paper() {
    let csv = std::fs::read_to_string(Path::new(ROOT).join("results/paper/eval.csv")).unwrap();
    let table = metaprl::report::goals::table(&csv).unwrap();
    assert_eq!(
        block(&readme(), "<!-- goals: the output of `metaprl goals results/paper` -->"),
        table,
        "regenerate: python3 scripts/update_readme.py"
    );
    let o = metaprl(&["goals", &format!("{ROOT}/results/paper")], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stdout(&o), table);
    // The report opens with the same table.
    let report = std::fs::read_to_string(Path::new(ROOT).join("results/paper/report.md")).unwrap();
    assert!(report.contains(&table), "results/paper/report.md lacks the goals table");
}

/// What `metaprl program` prints for a block's subject: a run of `results/paper/runs/`, or
/// `reference FAMILY` (the reference written to a checkpoint first).
fn printed(what: &str) -> String {
    let o = match what.strip_prefix("reference ") {
        Some(family) => {
            let dir = TempDir::new("readme-reference");
            let out = dir.join("ref");
            assert!(metaprl(&["reference", family, "--out"], &[&out]).status.success());
            metaprl(&["program"], &[&out])
        }
        None => metaprl(&["program", &format!("{ROOT}/results/paper/runs/{what}")], &[]),
    };
    assert!(o.status.success(), "{what}: {}", stderr(&o));
    format!("```text\n{}```\n", stdout(&o))
}

#[test]
fn the_programs_shown_are_what_metaprl_program_prints() {
    for file in ["README.md", "docs/programs.md"] {
        let text = std::fs::read_to_string(Path::new(ROOT).join(file)).unwrap();
        let subjects: Vec<&str> = text
            .lines()
            .filter_map(|l| l.strip_prefix("<!-- program: ")?.strip_suffix(" -->"))
            .collect();
        assert!(!subjects.is_empty(), "{file} shows no program");
        for what in subjects {
            assert_eq!(
                block(&text, &format!("<!-- program: {what} -->")),
                printed(what),
                "{file}, {what}: regenerate with python3 scripts/update_readme.py"
            );
        }
    }
}

#[test]
fn the_readme_is_at_most_200_lines() {
    let n = readme().lines().count();
    assert!(n <= 200, "README.md has {n} lines: move the rest to docs/");
}
