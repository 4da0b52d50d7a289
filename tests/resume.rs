//! Issue 8: `train --resume` continues a run killed at any moment (SIGKILL after a resumable
//! checkpoint, SIGTERM, SIGINT) so that the finished run's `metrics.csv`, `policy.safetensors`
//! and `eval` output are byte-identical to an uninterrupted run with the same seed — for PPO, a
//! PRL run stopped during its search, and the paper's GRU method under Reptile.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{TempDir, metaprl};

const BIN: &str = env!("CARGO_BIN_EXE_metaprl");

fn spawn(args: &[&str], out: &Path) -> Child {
    Command::new(BIN)
        .args(args)
        .arg("--out")
        .arg(out)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Wait until the run has saved a resumable state (or finished, which fails the test).
fn wait_for_checkpoint(child: &mut Child, out: &Path) {
    let t = Instant::now();
    while !out.join("resume.safetensors").exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before its first checkpoint"
        );
        assert!(t.elapsed() < Duration::from_secs(120), "no checkpoint after 2 minutes");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn eval_json(dir: &Path) -> String {
    let o = metaprl(&["eval", "--json"], &[dir]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Train `args` once straight through and once interrupted by `signal` (after its first
/// checkpoint) then resumed; the two runs' files must be identical.
fn interrupted_run_resumes_identically(args: &[&str], signal: &str, exit: Option<i32>) {
    let (whole, cut) = (TempDir::new("whole"), TempDir::new("cut"));
    let o = Command::new(BIN)
        .args(args)
        .arg("--out")
        .arg(whole.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        !whole.join("resume.safetensors").exists(),
        "a finished run keeps no resume state"
    );

    let mut child = spawn(args, cut.path());
    wait_for_checkpoint(&mut child, cut.path());
    let pid = child.id().to_string();
    assert!(Command::new("kill").args([signal, &pid]).status().unwrap().success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        exit,
        "{signal}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(cut.join("resume.safetensors").exists());
    assert!(!cut.join("policy.safetensors").exists() || signal != "-KILL");

    let o = metaprl(&["train", "--resume"], &[cut.path()]);
    assert!(o.status.success(), "resume: {}", String::from_utf8_lossy(&o.stderr));
    for f in ["metrics.csv", "policy.safetensors", "config.toml"] {
        assert!(
            read(&whole.join(f)) == read(&cut.join(f)),
            "{args:?} after {signal}: {f} differs"
        );
    }
    if whole.join("selection.csv").exists() {
        assert!(
            read(&whole.join("selection.csv")) == read(&cut.join("selection.csv")),
            "{args:?} after {signal}: selection.csv differs"
        );
    }
    assert_eq!(eval_json(whole.path()), eval_json(cut.path()));
    assert!(!cut.join("resume.safetensors").exists());
    // Resuming a finished run changes nothing.
    let o = metaprl(&["train", "--resume"], &[cut.path()]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("nothing to resume"));
    assert!(read(&whole.join("metrics.csv")) == read(&cut.join("metrics.csv")));
}

#[test]
fn ppo_killed_resumes_byte_identically() {
    // With reward scaling, whose running statistics are part of the resumable state.
    interrupted_run_resumes_identically(
        &[
            "train",
            "--env",
            "hanoi:3",
            "--steps",
            "120000",
            "--checkpoint-every",
            "3",
            "--scale-rewards",
            "true",
        ],
        "-KILL",
        None,
    );
}

#[test]
fn prl_killed_during_its_search_resumes_byte_identically() {
    // The search ends after half the steps; the first checkpoint comes after 2 updates.
    interrupted_run_resumes_identically(
        &[
            "train",
            "--method",
            "prl",
            "--env",
            "stacking:2",
            "--steps",
            "61440",
            "--checkpoint-every",
            "2",
        ],
        "-KILL",
        None,
    );
}

#[test]
fn prl_on_a_mixture_of_variants_killed_resumes_byte_identically() {
    // Each slot's episode is rebuilt from its seed, which also picks its variant. With
    // observation normalisation, whose running statistics are part of the resumable state.
    interrupted_run_resumes_identically(
        &[
            "train",
            "--method",
            "prl",
            "--env",
            "stacking:1-4",
            "--steps",
            "61440",
            "--checkpoint-every",
            "2",
            "--normalize-obs",
            "true",
        ],
        "-KILL",
        None,
    );
}

#[test]
fn gru_method_terminated_resumes_byte_identically() {
    interrupted_run_resumes_identically(
        &[
            "train",
            "--method",
            "reptile-prl-gru",
            "--env",
            "hanoi:1-4",
            "--steps",
            "24000",
            "--meta-iterations",
            "12",
            "--checkpoint-every",
            "1",
        ],
        "-TERM",
        Some(143),
    );
}

#[test]
fn reptile_ppo_interrupted_resumes_byte_identically() {
    // With observation normalisation: Reptile's statistics, shared by its inner runs, resume too.
    interrupted_run_resumes_identically(
        &[
            "train",
            "--method",
            "reptile-ppo",
            "--env",
            "stacking:1-2",
            "--steps",
            "61440",
            "--meta-iterations",
            "10",
            "--checkpoint-every",
            "1",
            "--normalize-obs",
            "true",
        ],
        "-INT",
        Some(130),
    );
}

#[test]
fn reptile_prl_selecting_killed_after_its_first_scores_resumes_byte_identically() {
    // 12 meta-iterations, scored from 6 on; the first checkpoint (after 8) holds two scores and
    // the best θ so far, which the resumed run must carry on from. Stacking's preset restricts
    // the conditions to the gripper (`program.cond_features`), and here the leaves to the table
    // and the gripper's row (`program.leaf_features`): the program rebuilt after the
    // extraction must keep both restrictions (it once did not, and the runs diverged).
    interrupted_run_resumes_identically(
        &[
            "train",
            "--method",
            "reptile-prl",
            "--env",
            "stacking:1-2",
            "--steps",
            "24576",
            "--meta-iterations",
            "12",
            "--checkpoint-every",
            "8",
            "--select-every",
            "1",
            "--select-episodes",
            "3",
            "--leaf-features",
            "cell_*,gripper_row",
        ],
        "-KILL",
        None,
    );
}

#[test]
fn resume_refuses_settings_and_unknown_directories() {
    let run = TempDir::new("nothing");
    std::fs::create_dir_all(run.path()).unwrap();
    let o = metaprl(&["train", "--resume"], &[run.path()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("config.toml"));
    let o = metaprl(&["train", "--steps", "5", "--resume"], &[run.path()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--steps cannot be given with it"));
}

#[test]
fn imitation_killed_mid_search_resumes_byte_identically() {
    let args = [
        "imitate",
        "--env",
        "hanoi:1-4",
        "--policy",
        "program-linear",
        "--steps",
        "4096",
        "--imitate-iterations",
        "600",
        "--checkpoint-every",
        "100",
    ];
    interrupted_run_resumes_identically(&args, "-KILL", None);
    // SIGINT saves the state it claims to save, and the resumed run is the same again.
    interrupted_run_resumes_identically(&args, "-INT", Some(130));
}

#[test]
fn recurrent_ppo_killed_resumes_byte_identically() {
    // Hiking's long episodes run across updates: the actor's and the critic's GRU states at the
    // cut are part of the resumable state.
    interrupted_run_resumes_identically(
        &[
            "train",
            "--method",
            "recurrent-ppo",
            "--env",
            "hiking:1-4",
            "--steps",
            "40960",
            "--checkpoint-every",
            "2",
        ],
        "-KILL",
        None,
    );
}

#[test]
fn ppo_mix_killed_resumes_byte_identically() {
    // The previous action of the episode under way comes back with the replayed episode.
    interrupted_run_resumes_identically(
        &[
            "train",
            "--method",
            "ppo-mix",
            "--env",
            "stacking:1-4",
            "--steps",
            "61440",
            "--checkpoint-every",
            "2",
        ],
        "-KILL",
        None,
    );
}

#[test]
fn program_search_killed_mid_search_resumes_to_the_same_program() {
    let args = [
        "synthesize",
        "--env",
        "hanoi:1-4",
        "--cells",
        "gru",
        "--leaf",
        "shared",
        "--steps",
        "240",
        // Every feature (the Hanoi presets' tops alone search in a blink): seconds, so the kill
        // lands mid-search.
        "--cond-features",
        "count_A,top_A,bottom_A,count_B,top_B,bottom_B,count_C,top_C,bottom_C",
        "--max-conditions",
        "40000",
        "--checkpoint-every",
        "1",
    ];
    interrupted_run_resumes_identically(&args, "-KILL", None);
}
