//! The program search (`metaprl synthesize`): given the Hanoi training variants 1–4 only, it
//! returns a program optimal on every evaluation variant 1–10, and that program is the general
//! rule (a GRU toggle, the smallest disc along the cycle, else the other legal move); the same
//! seed gives the same program byte for byte. (That the score plays training episodes only is
//! tested beside it, in `src/algo/synthesize/data.rs`; resuming after SIGKILL in
//! `tests/resume.rs`.)

mod common;

use common::{TempDir, metaprl, stderr, stdout};

/// `metaprl synthesize ARGS --out DIR`, asserting it succeeds.
fn synthesize(args: &[&str], out: &std::path::Path) {
    let o = metaprl(&[&["synthesize"], args, &["--out"]].concat(), &[out]);
    assert!(o.status.success(), "synthesize {args:?}: {}", stderr(&o));
}

const HANOI: [&str; 10] = [
    "--env",
    "hanoi:1-4",
    "--cells",
    "gru",
    "--leaf",
    "shared",
    "--steps",
    "240",
    "--cond-features",
    "top_A,top_B,top_C",
];

#[test]
fn search_on_hanoi_1_to_4_is_optimal_on_1_to_10_with_the_general_rule() {
    let dir = TempDir::new("hanoi");
    synthesize(&HANOI, dir.path());
    let o = metaprl(&["eval", "--json", "--env", "hanoi:1-10"], &[dir.path()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let results: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let results = results.as_array().unwrap();
    assert_eq!(results.len(), 10);
    for r in results {
        let (steps, optimum) = (r["mean_steps"].as_f64().unwrap(), r["optimal_steps"].as_f64().unwrap());
        assert_eq!(r["success_rate"].as_f64(), Some(1.0), "{r}");
        assert_eq!(steps, optimum, "{}: {steps} steps, optimum {optimum}", r["variant"]);
    }
    let o = metaprl(&["program"], &[dir.path()]);
    let text = stdout(&o);
    assert!(o.status.success(), "{}", stderr(&o));
    // Depth 2: one GRU condition, the then-leaf moves the smallest disc along the cycle, the
    // else-leaf makes the move onto the larger top (the move-shared leaves print as the
    // standard leaves they expand to: one row per move X→Y).
    assert!(text.contains("program of depth 2: 1 GRU condition"), "{text}");
    for row in [
        "A_to_B: −1·top_A + 1,",
        "B_to_C: −1·top_B + 1,",
        "A_to_B: 1·top_B − 1·top_C,",
    ] {
        assert!(text.lines().any(|l| l.trim() == row), "no row {row} in\n{text}");
    }
    // The toggle's reset reads both other pegs' tops (empty at the start alone).
    assert!(
        text.contains("top_B") && text.contains("top_C") && text.contains("h0"),
        "{text}"
    );
}

#[test]
fn the_same_seed_gives_the_same_program() {
    let (a, b) = (TempDir::new("a"), TempDir::new("b"));
    let args = [
        "--env",
        "stacking:1-2",
        "--steps",
        "256",
        "--seed",
        "3",
        "--search-depth",
        "2",
    ];
    synthesize(&args, a.path());
    synthesize(&args, b.path());
    for f in ["policy.safetensors", "policy.json", "metrics.csv", "config.toml"] {
        let read = |d: &TempDir| std::fs::read(d.join(f)).unwrap();
        assert!(read(&a) == read(&b), "{f} differs between two runs of one seed");
    }
}

#[test]
fn move_shared_leaves_elsewhere_and_an_init_are_user_errors() {
    let dir = TempDir::new("err");
    let o = metaprl(
        &["synthesize", "--env", "stacking:1-4", "--leaf", "shared", "--out"],
        &[dir.path()],
    );
    let err = common::user_error(&o, "shared leaves on stacking");
    assert!(err.contains("program.leaf = shared is for Hanoi"), "{err}");
    let o = metaprl(
        &["synthesize", "--env", "hanoi:1-4", "--init", "/nonexistent", "--out"],
        &[dir.path()],
    );
    let err = common::user_error(&o, "an init");
    assert!(err.contains("takes no --init"), "{err}");
}
