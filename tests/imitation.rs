//! Issue 9, the imitation check: a program fitted to the solver's actions on Hiking 1–4 in the
//! `trail` layout is optimal on the unseen 5–8 (`trail-nested` and random subsets of the trail):
//! the task is learnable from variants 1–4 by the paper's program class. In the `fixed` layout
//! the same procedure is not (stars 5–8 lie on cells that never held one in training), which is
//! what makes that layout ill-posed.

use std::process::Command;

mod common;
use common::TempDir;

fn imitate(env: &str, out: &std::path::Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_metaprl"))
        .args(["imitate", "--env", env, "--policy", "program-linear", "--steps", "4096"])
        .args(["--imitate-iterations", "500", "--seed", "3", "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Mean steps / optimum and success of `eval --env ENV` over the variants.
fn eval(dir: &std::path::Path, env: &str) -> Vec<(f64, f64)> {
    let o = Command::new(env!("CARGO_BIN_EXE_metaprl"))
        .args(["eval", "--json", "--env", env])
        .arg(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let ratio = r["mean_steps"].as_f64().unwrap() / r["optimal_steps"].as_f64().unwrap();
            (ratio, r["success_rate"].as_f64().unwrap())
        })
        .collect()
}

#[test]
fn a_program_imitated_on_the_trail_generalises_and_on_the_fixed_layout_does_not() {
    let (trail, fixed) = (TempDir::new("trail"), TempDir::new("fixed"));
    std::thread::scope(|s| {
        s.spawn(|| imitate("hiking:1-4", trail.path()));
        s.spawn(|| imitate("hiking:1-4:fixed", fixed.path()));
    });
    for env in ["hiking:1-8:trail-nested", "hiking:5-8"] {
        for (i, (ratio, success)) in eval(trail.path(), env).into_iter().enumerate() {
            assert_eq!(
                (ratio, success),
                (1.0, 1.0),
                "{env}, variant {}: imitated on the trail",
                i + 1
            );
        }
    }
    let fixed_results = eval(fixed.path(), "hiking:1-8:fixed");
    for (ratio, success) in &fixed_results[..4] {
        assert_eq!(
            (*ratio, *success),
            (1.0, 1.0),
            "the fixed layout's training variants are fitted"
        );
    }
    let unseen_optimal = fixed_results[4..].iter().filter(|r| **r == (1.0, 1.0)).count();
    assert!(unseen_optimal < 4, "fixed layout, 5–8: {fixed_results:?}");
    eprintln!("fixed layout, variants 1–8 (steps/optimal, success): {fixed_results:?}");
}
