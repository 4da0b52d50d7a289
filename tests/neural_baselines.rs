//! The neural baselines through the binary: `ppo-mix` (the MLP reading the previous action) and
//! `recurrent-ppo` (the GRU actor-critic) train, save, load and play; their checkpoints are what
//! `--init` and `eval` accept; `ppo-scratch`, the few-shot reference of `reproduce`, is refused
//! by `train` with a clear error.

use std::path::Path;

mod common;
use common::{TempDir, metaprl, stderr, stdout, user_error};

fn train(method: &str, env: &str, out: &Path, extra: &[&str]) {
    let args = [
        &["train", "--method", method, "--env", env, "--steps", "4096"][..],
        extra,
        &["--out"],
    ]
    .concat();
    let o = metaprl(&args, &[out]);
    assert!(o.status.success(), "train {method}: {}", stderr(&o));
}

fn eval_json(dir: &Path, env: &str) -> String {
    let o = metaprl(&["eval", "--env", env, "--json"], &[dir]);
    assert!(o.status.success(), "eval {}: {}", dir.display(), stderr(&o));
    stdout(&o)
}

#[test]
fn the_baselines_train_save_load_and_play() {
    for (method, kind) in [
        ("ppo-mix", "\"previous_action\": true"),
        ("recurrent-ppo", "\"kind\": \"recurrent\""),
    ] {
        let run = TempDir::new(method);
        train(method, "hanoi:1-3", run.path(), &[]);
        let sidecar = std::fs::read_to_string(run.join("policy.json")).unwrap();
        assert!(sidecar.contains(kind), "{method}: {sidecar}");
        // The sidecar keeps the environment's sizes: the policy plays hanoi of any size.
        assert!(sidecar.contains("\"obs_dim\": 9"), "{method}: {sidecar}");
        let first = eval_json(run.path(), "hanoi:1-5");
        assert_eq!(
            first,
            eval_json(run.path(), "hanoi:1-5"),
            "{method}: eval is deterministic"
        );
        assert_eq!(first.matches("\"variant\"").count(), 5, "{method}: {first}");
        // It continues from its own checkpoint, and refuses to start from another policy's.
        let again = TempDir::new("again");
        let init = run.path().display().to_string();
        train(method, "hanoi:1-3", again.path(), &["--init", &init]);
        let mlp = TempDir::new("mlp");
        train("ppo", "hanoi:2", mlp.path(), &[]);
        let mlp_dir = mlp.path().display().to_string();
        let other = TempDir::new("other");
        let o = metaprl(
            &[
                "train",
                "--method",
                method,
                "--env",
                "hanoi:1-3",
                "--steps",
                "4096",
                "--init",
                &mlp_dir,
                "--out",
            ],
            &[other.path()],
        );
        let err = user_error(&o, "init from an MLP");
        assert!(
            err.contains("an MLP of hidden widths [64, 64]") && err.contains(method),
            "{err}"
        );
    }
}

#[test]
fn the_few_shot_reference_is_refused_by_train() {
    let run = TempDir::new("scratch");
    let o = metaprl(
        &["train", "--method", "ppo-scratch", "--env", "hanoi:2", "--out"],
        &[run.path()],
    );
    let err = user_error(&o, "train ppo-scratch");
    assert!(err.contains("reproduce") && err.contains("--method ppo"), "{err}");
}

#[test]
fn the_presets_give_the_budget_and_the_recurrent_chunks() {
    // One-step pieces on Stacking (and Hiking), 32-step chunks on Hanoi: the screened presets.
    for (env, chunks, per_minibatch) in [("stacking:1-4", "2048", "64"), ("hanoi:1-4", "64", "2")] {
        let o = metaprl(&["config", "--method", "recurrent-ppo", "--env", env], &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        let cfg = stdout(&o);
        let want = [
            "steps = 5000000".to_string(),
            "buffer_size = 2048".to_string(),
            format!("chunks = {chunks}"),
            format!("chunks_per_minibatch = {per_minibatch}"),
        ];
        for line in want {
            assert!(cfg.lines().any(|l| l == line), "{line} in:\n{cfg}");
        }
    }
    let o = metaprl(&["config", "--method", "ppo-mix", "--env", "hiking:1-4"], &[]);
    let cfg = stdout(&o);
    for line in ["steps = 5000000", "actor_lr = 0.001", "critic_lr = 0.001"] {
        assert!(cfg.lines().any(|l| l == line), "{line} in:\n{cfg}");
    }
    // A width of the GRU other than the default is written to config.toml; the default is not.
    let o = metaprl(
        &[
            "config",
            "--method",
            "recurrent-ppo",
            "--env",
            "hanoi:1-4",
            "--gru-hidden",
            "8",
        ],
        &[],
    );
    assert!(stdout(&o).contains("gru_hidden = 8"), "{}", stdout(&o));
    assert!(!cfg.contains("gru_hidden"), "{cfg}");
}
