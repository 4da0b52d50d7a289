//! The README's generated blocks are what the commands print (`scripts/update_readme.py` fills
//! them): the goals table of `results/paper`, the programs it shows; and it stays short.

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

#[test]
fn the_programs_shown_are_what_metaprl_program_prints() {
    let text = readme();
    let run = "hiking1to4-reptile-prl-gru-s1";
    let o = metaprl(&["program", &format!("{ROOT}/results/paper/runs/{run}")], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        block(&text, &format!("<!-- program: {run} -->")),
        format!("```text\n{}```\n", stdout(&o))
    );
    let dir = TempDir::new("readme-reference");
    let out = dir.join("ref");
    assert!(metaprl(&["reference", "hiking", "--out"], &[&out]).status.success());
    let o = metaprl(&["program"], &[&out]);
    assert_eq!(
        block(&text, "<!-- program: reference hiking -->"),
        format!("```text\n{}```\n", stdout(&o))
    );
}

#[test]
fn the_readme_is_at_most_200_lines() {
    let n = readme().lines().count();
    assert!(n <= 200, "README.md has {n} lines: move the rest to docs/");
}
