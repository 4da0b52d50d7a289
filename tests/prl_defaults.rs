//! Issue 11, deliverable 3: `metaprl train --method prl --env stacking:2` with its defaults
//! (seed 1, not one of the seeds 100–104 the preset was chosen on) learns a program with
//! conditions that plays Stacking-2 optimally on the route layout's random plate placements.

mod common;
use common::{TempDir, metaprl, stderr, stdout};

#[test]
fn single_task_prl_with_defaults_solves_stacking_2_with_a_program_with_conditions() {
    let dir = TempDir::new("prl-defaults");
    let run = dir.path().join("run");
    let o = metaprl(
        &[
            "train",
            "--method",
            "prl",
            "--env",
            "stacking:2",
            "--seed",
            "1",
            "--out",
        ],
        &[&run],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // The run's last line tells a newcomer how to see the program.
    let next = format!("`metaprl program {}` prints the learned program", run.display());
    assert!(stdout(&o).contains(&next), "{}", stdout(&o));
    let program = stdout(&metaprl(&["program"], &[&run]));
    let header = program
        .lines()
        .find(|l| l.starts_with("program of depth "))
        .unwrap_or_default();
    assert!(
        !header.starts_with("program of depth 1:"),
        "a program without conditions:\n{program}"
    );
    let o = metaprl(&["eval", "--json", "--episodes", "50"], &[&run]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let (steps, optimal, success) = (
        v[0]["mean_steps"].as_f64().unwrap(),
        v[0]["optimal_steps"].as_f64().unwrap(),
        v[0]["success_rate"].as_f64().unwrap(),
    );
    assert_eq!(
        (steps, success),
        (optimal, 1.0),
        "stacking:2 over 50 placements:\n{program}"
    );
}
