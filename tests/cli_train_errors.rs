//! Issue 3, deliverables 4 and 5, through the binary: `metaprl train` / `metaprl eval` report a
//! checkpoint that does not fit the env, a truncated or corrupted weights file, a bad config file
//! and an occupied run directory as clear errors (exit code 2, the file and the problem named, no
//! panic, earlier results untouched); `eval --json` prints the documented objects; the written
//! `config.toml` reproduces its run.

use std::path::Path;

mod common;
use common::{TempDir, metaprl, stderr, stdout, user_error};

/// `metaprl train --env ENV --steps 2048 --seed SEED [extra] --out DIR`, which must succeed.
fn train(dir: &Path, env: &str, seed: u64, extra: &[&str]) {
    let seed = seed.to_string();
    let mut args = vec!["train", "--env", env, "--steps", "2048", "--seed", &seed];
    args.extend_from_slice(extra);
    args.push("--out");
    let o = metaprl(&args, &[dir]);
    assert!(o.status.success(), "train failed: {}", stderr(&o));
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// (a) A hanoi checkpoint evaluated on stacking: the sidecar and both sizes are named.
#[test]
fn eval_on_an_env_of_other_sizes_is_a_clear_error() {
    let run = TempDir::new("sizes");
    train(run.path(), "hanoi:2", 0, &[]);
    let o = metaprl(&["eval"], &[run.path()]);
    assert!(o.status.success(), "eval on the training env failed: {}", stderr(&o));
    let o = metaprl(&["eval", "--env", "stacking:2"], &[run.path()]);
    let err = user_error(&o, "hanoi checkpoint on stacking:2");
    assert!(
        err.contains(&run.join("policy.json").display().to_string()),
        "names no policy.json: {err}"
    );
    // Hanoi: 9 observations, 6 actions; Stacking: 35 observations, 5 actions.
    assert!(err.contains("hanoi:2") && err.contains("stacking:2"), "{err}");
    assert!(err.contains("observation 9, 6 actions"), "hanoi's sizes missing: {err}");
    assert!(
        err.contains("observation 35, 5 actions"),
        "stacking's sizes missing: {err}"
    );
    assert!(stdout(&o).is_empty(), "printed results anyway: {}", stdout(&o));
    // A range with one mismatching variant also fails before evaluating any.
    let o = metaprl(&["eval", "--env", "hiking:1-2", "--json"], &[run.path()]);
    let err = user_error(&o, "hanoi checkpoint on hiking");
    assert!(err.contains("observation 100, 4 actions"), "{err}");
    // No checkpoint at all.
    let empty = TempDir::new("empty");
    std::fs::create_dir_all(empty.path()).unwrap();
    let err = user_error(&metaprl(&["eval"], &[empty.path()]), "empty directory");
    assert!(err.contains(&empty.join("policy.json").display().to_string()), "{err}");
}

/// (b) A truncated, and a corrupted, `policy.safetensors`: exit 2 naming the file.
#[test]
fn truncated_or_corrupted_weights_are_clear_errors() {
    let run = TempDir::new("trunc");
    train(run.path(), "hanoi:2", 0, &[]);
    let weights = run.join("policy.safetensors");
    let bytes = read(&weights);
    assert!(bytes.len() > 1000);

    std::fs::write(&weights, &bytes[..bytes.len() / 2]).unwrap();
    let err = user_error(&metaprl(&["eval"], &[run.path()]), "truncated weights");
    assert!(
        err.contains(&weights.display().to_string()),
        "does not name the file: {err}"
    );

    // The header length (first 8 bytes) made absurd.
    let mut bad = bytes.clone();
    bad[..8].copy_from_slice(&u64::MAX.to_le_bytes());
    std::fs::write(&weights, &bad).unwrap();
    let err = user_error(&metaprl(&["eval"], &[run.path()]), "corrupted header length");
    assert!(
        err.contains(&weights.display().to_string()),
        "does not name the file: {err}"
    );

    // The JSON header garbled.
    let mut bad = bytes.clone();
    bad[8..40].fill(b'#');
    std::fs::write(&weights, &bad).unwrap();
    let err = user_error(&metaprl(&["eval"], &[run.path()]), "corrupted header");
    assert!(
        err.contains(&weights.display().to_string()),
        "does not name the file: {err}"
    );

    // Restored, it evaluates again.
    std::fs::write(&weights, &bytes).unwrap();
    assert!(metaprl(&["eval"], &[run.path()]).status.success());
}

/// (c) Config files with an unknown key or a wrong type: exit 2 naming the file and the key,
/// and no run directory is created.
#[test]
fn bad_config_files_are_clear_errors() {
    let dir = TempDir::new("config");
    std::fs::create_dir_all(dir.path()).unwrap();
    // (file, contents, what the message must say about the key).
    let cases = [
        (
            "unknown-ppo.toml",
            "env = \"hanoi:2\"\nsteps = 2048\n[ppo]\nepoch = 3\n",
            "unknown field `epoch`",
        ),
        (
            "unknown-top.toml",
            "env = \"hanoi:2\"\nlearning_rate = 0.1\n",
            "unknown field `learning_rate`",
        ),
        (
            "type-ppo.toml",
            "env = \"hanoi:2\"\n[ppo]\nepochs = \"five\"\n",
            "`ppo.epochs`",
        ),
        ("type-top.toml", "env = \"hanoi:2\"\nsteps = \"many\"\n", "`steps`"),
        (
            "type-hidden.toml",
            "env = \"hanoi:2\"\n[ppo]\nhidden = 64\n",
            "`ppo.hidden`",
        ),
        (
            "type-bool.toml",
            "env = \"hanoi:2\"\n[ppo]\nlr_decay = 1\n",
            "`ppo.lr_decay`",
        ),
    ];
    for (name, text, key) in cases {
        let file = dir.join(name);
        std::fs::write(&file, text).unwrap();
        let out = dir.join(&format!("run-{name}"));
        let o = metaprl(&["train", "--config"], &[&file, Path::new("--out"), &out]);
        let err = user_error(&o, name);
        assert!(
            err.contains(&file.display().to_string()),
            "{name}: does not name the file: {err}"
        );
        // A type error names the key as a path (`ppo.epochs`, or `ppo.epochs:` with the range
        // its flag accepts).
        let bare = key.trim_matches('`');
        assert!(
            err.contains(key) || (name.starts_with("type") && err.contains(&format!("{bare}: "))),
            "{name}: does not say {key}: {err}"
        );
        if name.starts_with("type") {
            assert!(
                err.contains("invalid type") || err.contains("invalid value"),
                "{name}: {err}"
            );
        }
        assert!(!out.exists(), "{name}: created {}", out.display());
    }
    // A file that is not TOML at all, and one that does not exist.
    let file = dir.join("broken.toml");
    std::fs::write(&file, "env = \"hanoi:2\n[ppo\n").unwrap();
    let err = user_error(&metaprl(&["train", "--config"], &[&file]), "broken toml");
    assert!(err.contains(&file.display().to_string()), "{err}");
    let file = dir.join("missing.toml");
    let err = user_error(&metaprl(&["train", "--config"], &[&file]), "missing file");
    assert!(err.contains(&file.display().to_string()), "{err}");
}

/// (d) Training into a directory that holds a run: exit 2, nothing of the earlier run changed.
#[test]
fn training_into_an_existing_run_changes_nothing() {
    let run = TempDir::new("exists");
    train(run.path(), "hanoi:2", 0, &[]);
    let files = ["metrics.csv", "policy.safetensors", "policy.json", "config.toml"];
    let before: Vec<Vec<u8>> = files.iter().map(|f| read(&run.join(f))).collect();
    // Another seed and env, so any overwrite would show.
    let o = metaprl(
        &["train", "--env", "hanoi:3", "--steps", "2048", "--seed", "9", "--out"],
        &[run.path()],
    );
    let err = user_error(&o, "existing run");
    assert!(
        err.contains(&run.path().display().to_string()) && err.contains("already holds a run"),
        "{err}"
    );
    for (f, b) in files.iter().zip(&before) {
        assert!(&read(&run.join(f)) == b, "{f} changed");
    }
    // Only metrics.csv left (say a run killed before its first checkpoint): still refused.
    let partial = TempDir::new("partial");
    std::fs::create_dir_all(partial.path()).unwrap();
    std::fs::write(partial.join("metrics.csv"), "earlier\n").unwrap();
    user_error(
        &metaprl(
            &["train", "--env", "hanoi:2", "--steps", "2048", "--out"],
            &[partial.path()],
        ),
        "partial run",
    );
    assert_eq!(read(&partial.join("metrics.csv")), b"earlier\n");
}

/// (e) `eval --json`: one JSON array, an object per variant with the documented fields.
#[test]
fn eval_json_has_the_documented_fields() {
    let run = TempDir::new("json");
    train(run.path(), "hanoi:2", 0, &[]);
    let o = metaprl(
        &["eval", "--env", "hanoi:1-3", "--episodes", "4", "--json"],
        &[run.path()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("stdout is one JSON value");
    let arr = v.as_array().expect("a JSON array");
    assert_eq!(arr.len(), 3);
    for (i, obj) in arr.iter().enumerate() {
        let n = i + 1;
        let obj = obj.as_object().expect("an object per variant");
        for key in [
            "env",
            "variant",
            "episodes",
            "mean_steps",
            "success_rate",
            "mean_return",
            "optimal_steps",
        ] {
            assert!(obj.contains_key(key), "missing {key}: {obj:?}");
        }
        assert_eq!(obj["env"], "hanoi");
        assert_eq!(obj["variant"], format!("hanoi:{n}"));
        assert_eq!(obj["episodes"], 4);
        assert_eq!(obj["optimal_steps"].as_f64(), Some(f64::from((1u32 << n) - 1)));
        let (steps, success) = (
            obj["mean_steps"].as_f64().unwrap(),
            obj["success_rate"].as_f64().unwrap(),
        );
        assert!((0.0..=1.0).contains(&success), "{obj:?}");
        assert!(
            steps >= obj["optimal_steps"].as_f64().unwrap() && steps <= 500.0,
            "{obj:?}"
        );
        assert!(obj["mean_return"].is_number(), "{obj:?}");
    }
    // CartPole has no optimum (null) and counts reaching the 500-step limit as success.
    let cp = TempDir::new("json-cp");
    train(cp.path(), "cartpole", 0, &[]);
    let o = metaprl(&["eval", "--json", "--episodes", "2"], &[cp.path()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    let obj = &v.as_array().unwrap()[0];
    assert_eq!(obj["env"], "cartpole");
    assert_eq!(obj["variant"], "cartpole");
    assert!(obj["optimal_steps"].is_null(), "{obj:?}");
    // +1 per step: the return equals the length.
    assert_eq!(obj["mean_return"].as_f64(), obj["mean_steps"].as_f64());
}

/// (f) The written config.toml, fed back with --config alone, reproduces the run.
#[test]
fn written_config_reproduces_the_run() {
    let (first, second, default) = (TempDir::new("rt1"), TempDir::new("rt2"), TempDir::new("rt3"));
    // Non-default settings, so the round trip has to carry them.
    let extra = [
        "--epochs",
        "3",
        "--minibatch-size",
        "32",
        "--ent-coef",
        "0.02",
        "--hidden",
        "32,16",
        "--buffer-size",
        "1024",
    ];
    train(first.path(), "hanoi:3", 5, &extra);
    let config = read(&first.join("config.toml"));
    let text = String::from_utf8(config.clone()).unwrap();
    for want in [
        "env = \"hanoi:3\"",
        "steps = 2048",
        "seed = 5",
        "epochs = 3",
        "minibatch_size = 32",
        "ent_coef = 0.02",
    ] {
        assert!(text.contains(want), "config.toml lacks {want}:\n{text}");
    }
    let o = metaprl(
        &["train", "--config"],
        &[&first.join("config.toml"), Path::new("--out"), second.path()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let metrics = read(&first.join("metrics.csv"));
    // 2048 steps with a 1024-step buffer: a header and 2 rows.
    assert_eq!(String::from_utf8_lossy(&metrics).lines().count(), 3);
    assert!(
        metrics == read(&second.join("metrics.csv")),
        "metrics.csv differs after the round trip"
    );
    assert!(read(&first.join("policy.safetensors")) == read(&second.join("policy.safetensors")));
    assert_eq!(read(&second.join("config.toml")), config, "the resolved config changed");
    // Without the settings the run differs, so the comparison above is not vacuous.
    train(default.path(), "hanoi:3", 5, &[]);
    assert!(read(&default.join("metrics.csv")) != metrics);
}
