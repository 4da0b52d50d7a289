//! What prints is what plays, through the command line: `eval --as-printed` (the text `metaprl
//! program` prints, read back) plays the same episodes as `eval`, in the crisp and the soft
//! reading; a trained program is simplified at the end of training, `eval --trained` plays the
//! weights as trained, and `metaprl simplify` on a run saved unsimplified writes the same files.

mod common;

use std::path::Path;

use common::{TempDir, metaprl, stderr, stdout, train_ok, user_error};

fn ok(args: &[&str], dir: &Path) -> String {
    let o = metaprl(args, &[dir]);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    stdout(&o)
}

/// `eval DIR --json` with `flags`, on `env`.
fn eval(dir: &Path, env: &str, flags: &[&str]) -> serde_json::Value {
    let args = [
        &["eval", "--env", env, "--episodes", "3", "--seed", "9", "--json"],
        flags,
    ]
    .concat();
    serde_json::from_str(&ok(&args, dir)).unwrap()
}

#[test]
fn the_printed_references_play_as_eval_plays_them() {
    for (family, env) in [
        ("hanoi", "hanoi:1-7"),
        ("stacking", "stacking:1-8"),
        ("hiking", "hiking:1-8"),
    ] {
        for scale in ["1", "0.3"] {
            let tmp = TempDir::new("ref");
            let dir = tmp.path();
            let o = metaprl(&["reference", family, "--scale", scale, "--out"], &[dir]);
            assert!(o.status.success(), "{}", stderr(&o));
            let text = ok(&["program"], dir);
            // The reference as built is crisp; softened, it plays the soft chain.
            let reading = if scale == "1" { "crisp reading" } else { "soft reading" };
            assert!(text.lines().next().unwrap().contains(reading), "{text}");
            let played = eval(dir, env, &[]);
            assert_eq!(eval(dir, env, &["--as-printed"]), played, "{family} × {scale}");
            if scale == "1" {
                assert!(played.as_array().unwrap().iter().all(|v| v["success_rate"] == 1.0));
            }
        }
    }
}

#[test]
fn training_ends_with_the_simplified_program_and_keeps_the_trained_one() {
    let (a, b) = (TempDir::new("simplified"), TempDir::new("as-trained"));
    let (a, b) = (a.path(), b.path());
    let args = [
        "--method",
        "prl",
        "--env",
        "stacking:1",
        "--steps",
        "30000",
        "--seed",
        "3",
    ];
    train_ok(&args, a);
    train_ok(&[&args[..], &["--simplify", "false"]].concat(), b);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("policy.json")).unwrap()).unwrap();
    let record = &meta["simplification"];
    assert!(
        record["size_after"].as_u64().unwrap() < record["size_before"].as_u64().unwrap(),
        "{meta}"
    );
    assert!(record["states"].as_u64().unwrap() > 0);
    assert!(a.join("trained.safetensors").exists());
    assert!(!b.join("trained.safetensors").exists());
    let plain = std::fs::read_to_string(b.join("policy.json")).unwrap();
    assert!(
        !plain.contains("simplification") && !plain.contains("reading"),
        "{plain}"
    );
    // The header names the size the sidecar records.
    let text = ok(&["program"], a);
    let size = record["size_after"].as_u64().unwrap();
    assert!(
        text.lines().nth(1).unwrap().ends_with(&format!(" {size} terms")),
        "{text}"
    );
    for env in ["stacking:1-8:route-nested", "stacking:1-4"] {
        assert_eq!(eval(a, env, &["--as-printed"]), eval(a, env, &[]), "{env}");
        assert_eq!(eval(a, env, &["--trained"]), eval(b, env, &[]), "{env}: as trained");
    }
    // `metaprl simplify` does to the unsimplified run what training did, file for file, and
    // doing it again starts from the trained weights: nothing changes.
    for dir in [b, a] {
        let said = ok(&["simplify"], dir);
        assert!(said.contains("simplified the program from"), "{said}");
    }
    // A setting out of range is refused, naming its flag, before anything is touched.
    for (flag, value) in [
        ("--explore", "1"),
        ("--crisp-margin", "11"),
        ("--margin", "1"),
        ("--episodes", "0"),
    ] {
        let err = user_error(&metaprl(&["simplify", flag, value], &[a]), flag);
        assert!(err.contains(flag), "{flag}: {err}");
    }
    // The weights files' seals name their own run's config, which differs (`--simplify`).
    assert_eq!(
        std::fs::read(a.join("policy.json")).unwrap(),
        std::fs::read(b.join("policy.json")).unwrap()
    );
    for f in ["policy.safetensors", "trained.safetensors"] {
        assert!(common::tensors_of(&a.join(f)) == common::tensors_of(&b.join(f)), "{f}");
    }
}

#[test]
fn printing_flags_refuse_what_they_cannot_do() {
    let tmp = TempDir::new("mlp");
    let dir = tmp.path();
    train_ok(&["--method", "ppo", "--env", "hanoi:1", "--steps", "2048"], dir);
    user_error(&metaprl(&["eval", "--as-printed"], &[dir]), "as-printed on an MLP");
    user_error(&metaprl(&["eval", "--trained"], &[dir]), "trained on an MLP");
    user_error(&metaprl(&["simplify"], &[dir]), "simplify an MLP");
    let o = metaprl(&["eval", "--as-printed", "--crisp"], &[dir]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let missing = TempDir::new("none");
    user_error(&metaprl(&["simplify"], &[missing.path()]), "simplify nothing");
}
