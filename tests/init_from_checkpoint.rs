//! `train --init DIR`: a run starts from a checkpoint's actor and critic (issue 11's question
//! whether meta-training keeps a program that generalises), and refuses one it could not train.

mod common;
use common::{TempDir, metaprl, stdout, user_error};

/// The reference Stacking program (linear cells, depth 5) in a fresh directory.
fn reference(run: &TempDir) -> String {
    let dir = run.path().join("ref").to_str().unwrap().to_string();
    let o = metaprl(&["reference", "stacking", "--out", &dir], &[]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    dir
}

#[test]
fn a_run_with_learning_rates_zero_ends_on_its_init_weights() {
    // Learning rates 0 leave every weight where it starts, so the final checkpoint's tensors must
    // be the init checkpoint's, bit for bit (unsimplified): a fresh start (init ignored) would be
    // a search graph of other shape and values. The extracted program also skips the search.
    let run = TempDir::new("init");
    let init = reference(&run);
    let cases: [(&str, &[&str]); 2] = [
        (
            "reptile",
            &[
                "--method",
                "reptile-prl",
                "--env",
                "stacking:1-2",
                "--steps",
                "512",
                "--buffer-size",
                "256",
                "--meta-iterations",
                "2",
                "--meta-lr",
                "0",
                "--simplify",
                "false",
            ],
        ),
        (
            "single",
            &[
                "--method",
                "prl",
                "--env",
                "stacking:2",
                "--steps",
                "512",
                "--buffer-size",
                "256",
                "--actor-lr",
                "0",
                "--critic-lr",
                "0",
                "--simplify",
                "false",
            ],
        ),
    ];
    // The tensors, names and bytes (the files' seals differ: each names its own sidecar).
    let weights = |dir: &str| common::tensors_of(&std::path::Path::new(dir).join("policy.safetensors"));
    for (name, args) in cases {
        let out = run.path().join(name).to_str().unwrap().to_string();
        let o = metaprl(&[&["train", "--init", &init, "--out", &out][..], args].concat(), &[]);
        assert!(o.status.success(), "{name}: {}", common::stderr(&o));
        assert!(!stdout(&o).contains("extracted"), "{name}: searched: {}", stdout(&o));
        assert!(
            weights(&out) == weights(&init),
            "{name}: the weights moved from the init checkpoint's"
        );
        let meta = std::fs::read_to_string(std::path::Path::new(&out).join("policy.json")).unwrap();
        assert!(meta.contains("\"depths\": [\n      5\n    ]"), "{name}: {meta}");
        let config = std::fs::read_to_string(std::path::Path::new(&out).join("config.toml")).unwrap();
        let absolute = std::fs::canonicalize(&init).unwrap();
        assert!(
            config.contains(&format!("init = \"{}\"", absolute.display())),
            "{name}: {config}"
        );
    }
}

#[test]
fn imitation_from_a_checkpoint_fine_tunes_its_program() {
    // Imitation started from the reference program fits the solver's actions from there: no
    // search (the same depth-5 program, not a graph), and every weight within Adam's reach of
    // the reference's (6 steps at lr 0.01, each at most lr·(1 − β₁)/√(1 − β₂) ≈ 3.2·lr), while
    // some weight moved. A fresh start would be a search graph; an ignored step, no change.
    use metaprl::experiment::checkpoint;
    use metaprl::policy::Actor;
    let run = TempDir::new("imitate-init");
    let init = reference(&run);
    let out = run.path().join("imitated");
    let o = metaprl(
        &[
            "train",
            "--method",
            "imitate",
            "--env",
            "stacking:1-2",
            "--steps",
            "200",
            "--imitate-iterations",
            "3",
            "--imitate-lr",
            "0.01",
            "--simplify",
            "false",
            "--init",
            &init,
            "--out",
        ],
        &[&out],
    );
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert!(!stdout(&o).contains("extracted"), "searched: {}", stdout(&o));
    let (_, before, _) = checkpoint::load(std::path::Path::new(&init)).unwrap();
    let (_, after, _) = checkpoint::load(&out).unwrap();
    let (b, a) = (before.program().unwrap(), after.program().unwrap());
    assert_eq!(a.shape(), b.shape());
    let moved = a
        .params()
        .values()
        .iter()
        .zip(b.params().values())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(moved > 0.0 && moved <= 6.0 * 0.01 * 3.2, "largest change {moved}");
}

#[test]
fn init_refuses_a_checkpoint_the_run_could_not_train() {
    let run = TempDir::new("init-bad");
    let init = reference(&run);
    let missing = run.path().join("missing").to_str().unwrap().to_string();
    let cases: [(&[&str], &str); 6] = [
        (
            // (Its Stacking preset normalises observations, which a checkpoint cannot start.)
            &["--method", "reptile-prl-gru", "--env", "stacking:1-4", "--init", &init],
            "set --normalize-obs false",
        ),
        (
            &[
                "--method",
                "reptile-prl-gru",
                "--env",
                "stacking:1-4",
                "--normalize-obs",
                "false",
                "--init",
                &init,
            ],
            "holds a program with linear cells, but reptile-prl-gru trains a program with gru cells",
        ),
        (
            &["--method", "ppo", "--env", "stacking:2", "--init", &init],
            "holds a program with linear cells, but ppo trains an MLP of hidden widths [64, 64]",
        ),
        (
            &["--method", "reptile-prl", "--env", "hanoi:1-4", "--init", &init],
            "cannot act in hanoi:1",
        ),
        (
            &["--method", "prl", "--env", "stacking:2", "--init", &missing],
            "holds no checkpoint",
        ),
        (
            &[
                "--method",
                "imitate",
                "--env",
                "stacking:1-4",
                "--policy",
                "program-gru",
                "--init",
                &init,
            ],
            "holds a program with linear cells, but imitate trains a program with gru cells",
        ),
    ];
    for (i, (args, want)) in cases.iter().enumerate() {
        let out = run.path().join(format!("never{i}")).to_str().unwrap().to_string();
        let o = metaprl(&[&["train", "--out", &out][..], args].concat(), &[]);
        let err = user_error(&o, &format!("{args:?}"));
        assert!(err.contains(want), "{args:?}: want '{want}' in: {err}");
        assert!(
            !std::path::Path::new(&out).exists(),
            "{args:?}: left a run directory behind"
        );
    }
}

#[test]
fn a_scaled_reference_is_the_reference_times_its_factor() {
    use metaprl::policy::Actor;
    let run = TempDir::new("scaled");
    let plain = reference(&run);
    let scaled = run.path().join("scaled");
    let o = metaprl(&["reference", "stacking", "--scale", "0.3", "--out"], &[&scaled]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert!(stdout(&o).contains("every weight × 0.3"), "{}", stdout(&o));
    let (_, a, ca) = metaprl::experiment::checkpoint::load(std::path::Path::new(&plain)).unwrap();
    let (_, b, cb) = metaprl::experiment::checkpoint::load(&scaled).unwrap();
    let want: Vec<f32> = a.params().values().iter().map(|&w| (w as f64 * 0.3) as f32).collect();
    assert_eq!(b.params().values(), &want[..]);
    assert!(
        a.params().values().iter().any(|w| w.abs() >= 100.0),
        "the reference's crisp gains"
    );
    assert_eq!(ca.params().values(), cb.params().values(), "the critic is not scaled");
    for bad in ["0", "-1", "nan", "1e4"] {
        let out = run.path().join(format!("never-{bad}"));
        let o = metaprl(&["reference", "stacking", &format!("--scale={bad}"), "--out"], &[&out]);
        let err = user_error(&o, bad);
        assert!(err.contains("between 1e-3 and 1e3"), "{bad}: {err}");
    }
}
