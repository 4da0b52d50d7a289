//! Issue 8 (reliability), through the binary: a closed or full standard output, numbers out of
//! range and settings that cannot be honoured are clear errors (exit 2, the setting named) or,
//! for a closed pipe, a quiet exit — never a panic, an abort or a silently different run.

use std::process::{Command, Stdio};

mod common;
use common::{TempDir, metaprl, train_ok, user_error};

/// Run with stdout a pipe whose reader is already gone: every write fails with EPIPE.
fn into_closed_pipe(args: &[&str]) -> std::process::Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    Command::new(env!("CARGO_BIN_EXE_metaprl"))
        .args(args)
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

#[test]
fn a_closed_pipe_ends_quietly_and_a_full_disk_is_an_error() {
    let run = TempDir::new("ref");
    let dir = run.path().to_str().unwrap().to_string();
    let o = metaprl(&["reference", "hanoi", "--out", &dir], &[]);
    assert!(o.status.success());
    let cases: [&[&str]; 6] = [
        &["solve", "hanoi:12"],
        &["show", "hiking:3"],
        &["envs"],
        &["eval", &dir],
        &["program", &dir],
        &["solve", "stacking:8", "--json"],
    ];
    for args in cases {
        let o = into_closed_pipe(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{args:?} into a closed pipe: {err}");
        assert!(err.is_empty(), "{args:?}: quiet, not {err}");
        let full = Command::new(env!("CARGO_BIN_EXE_metaprl"))
            .args(args)
            .stdout(std::fs::File::create("/dev/full").unwrap())
            .output()
            .unwrap();
        let err = user_error(&full, &format!("{args:?} > /dev/full"));
        assert!(
            err.contains("writing to standard output: No space left on device"),
            "{err}"
        );
    }
}

#[test]
fn numbers_out_of_range_are_clear_errors_naming_the_setting() {
    let run = TempDir::new("never");
    let out = run.path().to_str().unwrap();
    let cases: [(&[&str], &str); 27] = [
        (
            &["--actor-lr", "inf"],
            "actor_lr (the actor's learning rate) must be in [0, 1] (got inf)",
        ),
        (
            &["--actor-lr", "1e300"],
            "actor_lr (the actor's learning rate) must be in [0, 1] (got 1e300)",
        ),
        (
            &["--actor-lr", "nan"],
            "actor_lr (the actor's learning rate) must be in [0, 1]",
        ),
        (
            &["--critic-lr=-1e-3"],
            "critic_lr (the critic's learning rate) must be in [0, 1] (got -0.001)",
        ),
        (&["--ent-coef", "nan"], "ent_coef must be a finite number in [0, 1]"),
        (&["--ent-coef=-0.1"], "ent_coef must be a finite number in [0, 1]"),
        (
            &["--ent-coef", "1e300"],
            "ent_coef must be a finite number in [0, 1] (got 1e300)",
        ),
        (&["--vf-coef", "nan"], "vf_coef must be a finite number in [0, 100]"),
        (&["--vf-coef=-1"], "vf_coef must be a finite number in [0, 100]"),
        (
            &["--vf-coef", "1e300"],
            "vf_coef must be a finite number in [0, 100] (got 1e300)",
        ),
        (&["--adam-eps", "0"], "adam_eps must be in (0, 1]"),
        (&["--adam-eps=-1"], "adam_eps must be in (0, 1]"),
        (&["--target-kl=-1"], "target_kl must be a finite number ≥ 0"),
        (
            &["--hidden", "1000000000"],
            "invalid value '1000000000' for '--hidden <HIDDEN>': a whole number from 1 to 4096",
        ),
        (
            &["--buffer-size", "4294967296"],
            "invalid value '4294967296' for '--buffer-size <BUFFER_SIZE>': a whole number from 1 to 1048576",
        ),
        (
            &["--minibatch-size", "4096"],
            "minibatch_size must be between 1 and buffer_size (2048) (got 4096)",
        ),
        (&["--search-fraction", "nan"], "search_fraction must be in [0, 1]"),
        (&["--cond-sharpen", "0.5"], "cond_sharpen must be between 1 and 10000"),
        (&["--cond-sharpen", "nan"], "cond_sharpen must be between 1 and 10000"),
        (&["--prune-until", "0"], "prune_until must be in (0, 1]"),
        (&["--prune-until", "nan"], "prune_until must be in (0, 1]"),
        (&["--prune-from", "0.5"], "prune_from must be in [0, prune_until)"),
        (
            &["--simplify-margin-cap=-1"],
            "simplify_margin_cap (--margin-cap) must be in [0, 100]",
        ),
        (
            &["--simplify-crisp-first", "true"],
            "simplify_crisp_first (--crisp-first) tries the crisp reading of the refit",
        ),
        (
            &["--simplify-eliminate", "true"],
            "simplify_eliminate (--eliminate) refits the program without each term",
        ),
        (&["--steps", "0"], "--steps"),
        (&["--seed", "9223372036854775808"], "--seed"),
    ];
    for (extra, want) in cases {
        let mut args = vec!["train", "--env", "hanoi:2", "--method", "prl", "--out", out];
        args.extend_from_slice(extra);
        let err = user_error(&metaprl(&args, &[]), &format!("{extra:?}"));
        assert!(err.contains(want), "{extra:?}: {err}");
        assert!(!run.path().exists(), "{extra:?}: a refused run left a directory");
    }
    // Every integer flag of a run names itself and its range for a value past 2⁶³ (the TOML
    // layer's "u64 value was too large" named neither).
    let flags = [
        ("--buffer-size", "1 to 1048576"),
        ("--minibatch-size", "1 to 1048576"),
        ("--chunks", "1 to 1048576"),
        ("--chunks-per-minibatch", "1 to 1048576"),
        ("--epochs", "1 to 1000"),
        ("--graph-depth", "2 to 10"),
        ("--meta-iterations", "1 to 1000000"),
        ("--inner-runs", "1 to 64"),
        ("--select-every", "0 to 1000000"),
        ("--select-episodes", "1 to 1000"),
        ("--imitate-iterations", "1 to 1000000"),
        ("--hidden", "1 to 4096"),
    ];
    for (flag, range) in flags {
        for value in ["9223372036854775808", "18446744073709551616"] {
            let args = ["train", "--env", "hanoi:2", "--out", out, flag, value];
            let err = user_error(&metaprl(&args, &[]), flag);
            let want = format!("invalid value '{value}' for '{flag} <");
            assert!(
                err.contains(&want) && err.contains(&format!("a whole number from {range}")),
                "{flag}: {err}"
            );
            assert!(!err.contains("too large"), "{flag}: {err}");
        }
    }
    let err = user_error(
        &metaprl(&["eval", out, "--episodes", "9223372036854775808"], &[]),
        "--episodes",
    );
    assert!(
        err.contains("'--episodes <EPISODES>': a whole number from 1 to 1000000"),
        "{err}"
    );
    // The same rule for seeds in every command.
    for args in [
        &["eval", "x", "--seed", "18446744073709551615"][..],
        &["show", "hanoi:2", "--seed", "9223372036854775808"],
        &["solve", "hanoi:2", "--seed=-1"],
    ] {
        let err = user_error(&metaprl(args, &[]), &format!("{args:?}"));
        assert!(err.contains("--seed"), "{args:?}: {err}");
    }
    let o = metaprl(&["show", "hanoi:2", "--seed", "9223372036854775807"], &[]);
    assert!(o.status.success(), "the largest seed is accepted");
}

#[test]
fn reptile_refuses_a_budget_it_cannot_honour() {
    let run = TempDir::new("reptile");
    let out = run.path().to_str().unwrap();
    let o = metaprl(
        &[
            "train",
            "--method",
            "reptile-ppo",
            "--env",
            "hanoi:1-4",
            "--steps",
            "2048",
            "--out",
            out,
        ],
        &[],
    );
    let err = user_error(&o, "reptile with 2048 steps");
    assert!(
        err.contains("250 meta-iterations of at least one 2048-step buffer needs steps ≥ 512000 (got 2048)"),
        "{err}"
    );
    assert!(!run.path().exists());
}

#[test]
fn reproduce_rejects_bad_requests() {
    let run = TempDir::new("rep");
    let out = run.path().to_str().unwrap();
    for (args, want) in [
        (&["--envs", "maze"][..], "unknown environment family 'maze'"),
        (&["--jobs", "0"], "'--jobs <JOBS>': a whole number from 1 to 256"),
        (&["--set", "ppo.actor_lr"], "no '='"),
        (
            &["--set", "ppo.actor_lr=7"],
            "actor_lr (the actor's learning rate) must be in [0, 1] (got 7.0)",
        ),
        (&["--seeds", "0"], "--seeds"),
        (&["--run", "nope"], "no run 'nope' in this plan"),
    ] {
        let mut a = vec!["reproduce", "--profile", "smoke", "--out", out];
        a.extend_from_slice(args);
        let err = user_error(&metaprl(&a, &[]), &format!("{args:?}"));
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

/// A sidecar that does not describe the weights file is refused before anything is built: no
/// assertion, no capacity overflow, no allocation for sizes the file does not hold.
#[test]
fn checkpoint_sidecars_are_checked_before_building() {
    let run = TempDir::new("cp");
    let (prl, mlp) = (run.join("prl"), run.join("mlp"));
    for (dir, method) in [(&prl, "prl"), (&mlp, "ppo")] {
        train_ok(&["--env", "hanoi:2", "--steps", "2048", "--method", method], dir);
    }
    let edit = |dir: &std::path::Path, f: &dyn Fn(&mut serde_json::Value)| {
        let path = dir.join("policy.json");
        let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        f(&mut v);
        std::fs::write(&path, v.to_string()).unwrap();
        // Sealed again, to reach the checks behind the checksum.
        metaprl::experiment::seal::reseal_checkpoint(dir).unwrap();
    };
    type Edit<'a> = (&'a std::path::Path, &'a dyn Fn(&mut serde_json::Value), &'a str);
    let cases: [Edit; 9] = [
        (
            &mlp,
            &|v| v["input_clip"] = serde_json::json!({"lo": vec![0.0; 9], "hi": vec![1.0; 9]}),
            "input_clip is for a program policy only",
        ),
        (
            &prl,
            &|v| v["input_clip"] = serde_json::json!({"lo": vec![0.0; 8], "hi": vec![1.0; 8]}),
            "one (lo, hi) per feature",
        ),
        (
            &prl,
            &|v| {
                v["input_clip"] =
                    serde_json::json!({"lo": [0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "hi": vec![1.0; 9]})
            },
            "feature 1 has lo 2 > hi 1",
        ),
        (
            &prl,
            &|v| v["policy"]["depths"] = serde_json::json!([]),
            "program depths []",
        ),
        (
            &prl,
            &|v| v["policy"]["depths"] = serde_json::json!([0]),
            "program depths [0]",
        ),
        (
            &prl,
            &|v| v["policy"]["depths"] = serde_json::json!([3, 2]),
            "strictly increasing",
        ),
        (
            &mlp,
            &|v| v["policy"]["hidden"] = serde_json::json!([4000000000u64, 64]),
            "hidden [4000000000, 64]",
        ),
        (
            &mlp,
            &|v| v["critic_hidden"] = serde_json::json!([65, 64]),
            "tensor 'critic.l0.weight' has shape [64, 9]",
        ),
        (
            &mlp,
            &|v| v["n_actions"] = serde_json::json!(7),
            "n_actions 7 do not match",
        ),
    ];
    for (dir, change, want) in cases {
        let saved = std::fs::read(dir.join("policy.json")).unwrap();
        edit(dir, change);
        for cmd in ["eval", "program"] {
            let o = metaprl(&[cmd], &[dir]);
            let err = user_error(&o, want);
            assert!(err.contains(want) && err.contains("policy.json"), "{want}: {err}");
        }
        std::fs::write(dir.join("policy.json"), saved).unwrap();
        metaprl::experiment::seal::reseal_checkpoint(dir).unwrap();
    }
    assert!(metaprl(&["eval"], &[&mlp]).status.success());
    let err = user_error(&metaprl(&["eval", "--crisp"], &[&mlp]), "--crisp on an MLP");
    assert!(err.contains("not a program"), "{err}");
    let err = user_error(&metaprl(&["eval", "--fold-unseen"], &[&mlp]), "--fold-unseen on an MLP");
    assert!(err.contains("--fold-unseen") && err.contains("not a program"), "{err}");
}

/// `--clip-to-seen true` saves the range of every feature over the states training saw, and the
/// program plays and prints with it; without it the sidecar has none.
#[test]
fn a_program_trained_with_clip_to_seen_keeps_its_training_range() {
    let run = TempDir::new("clip");
    let (on, off) = (run.join("on"), run.join("off"));
    for (dir, clip) in [(&on, "true"), (&off, "false")] {
        let args = [
            "--env",
            "stacking:2",
            "--steps",
            "4096",
            "--method",
            "prl",
            "--clip-to-seen",
            clip,
        ];
        train_ok(&args, dir);
    }
    let sidecar = |dir: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("policy.json")).unwrap()).unwrap()
    };
    assert!(sidecar(&off).get("input_clip").is_none());
    let clip = sidecar(&on)["input_clip"].clone();
    let (lo, hi) = (clip["lo"].as_array().unwrap(), clip["hi"].as_array().unwrap());
    assert_eq!((lo.len(), hi.len()), (35, 35));
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    // Two plates: sizes 1/2 and 2/2 on the table and at the bottom of the pile; the second
    // pile slot is filled only by the last stack, which ends the episode; the gripper can
    // reach every row and column.
    assert_eq!((f(&lo[25]), f(&hi[25])), (0.0, 1.0), "pile_0");
    assert_eq!((f(&lo[26]), f(&hi[26])), (0.0, 0.0), "pile_1");
    assert_eq!(
        (f(&lo[33]), f(&hi[33]), f(&lo[34]), f(&hi[34])),
        (0.0, 1.0, 0.0, 1.0),
        "gripper"
    );
    let text = String::from_utf8(metaprl(&["program"], &[&on]).stdout).unwrap();
    assert!(text.contains("clipped to the range seen in training"), "{text}");
    let o = metaprl(&["eval", "--env", "stacking:5"], &[&on]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `program.leaf_features`: a pattern that matches no feature, and a restriction of
/// move-shared leaves (which have no weight per feature), are refused before anything is
/// written.
#[test]
fn bad_leaf_features_are_a_clear_error() {
    let run = TempDir::new("leaffeat");
    let train = |extra: &[&str]| {
        let mut args = vec!["train", "--steps", "4096", "--method", "prl"];
        args.extend_from_slice(extra);
        args.push("--out");
        metaprl(&args, &[&run.join("bad")])
    };
    let o = train(&["--env", "stacking:2", "--leaf-features", "deck_*"]);
    let err = user_error(&o, "a pattern matching no feature");
    assert!(
        err.contains(
            "program.leaf_features: \"deck_*\" is not a feature of this environment; its features are cell_0_0"
        ),
        "{err}"
    );
    let o = train(&["--env", "hanoi:2", "--leaf", "shared", "--leaf-features", "top_*"]);
    let err = user_error(&o, "leaf features of move-shared leaves");
    assert!(err.contains("program.leaf_features restricts standard leaves"), "{err}");
    assert!(!run.join("bad").exists(), "no run directory for a refused run");
}

/// An unknown `program.cond_features` name is refused before anything is written, with
/// the environment's feature names (what the features do is `algo::reptile`'s test).
#[test]
fn an_unknown_cond_feature_is_a_clear_error() {
    let run = TempDir::new("condfeat");
    let o = metaprl(
        &[
            "train",
            "--env",
            "stacking:2",
            "--steps",
            "4096",
            "--method",
            "prl",
            "--cond-features",
            "gripper",
            "--out",
        ],
        &[&run.join("bad")],
    );
    let err = user_error(&o, "an unknown feature");
    assert!(
        err.contains("\"gripper\" is not a feature of this environment; its features are cell_0_0"),
        "{err}"
    );
    assert!(!run.join("bad").exists(), "no run directory for a refused run");
    // A study refuses it while planning, before any run trains.
    let o = metaprl(
        &[
            "reproduce",
            "--profile",
            "smoke",
            "--envs",
            "stacking",
            "--methods",
            "reptile-prl",
            "--set",
            "program.cond_features=[\"nope\"]",
            "--out",
        ],
        &[&run.join("study")],
    );
    let err = user_error(&o, "an unknown feature in a study");
    assert!(err.contains("\"nope\" is not a feature of this environment"), "{err}");
    assert!(!run.join("study").exists(), "nothing written for a refused study");
}
