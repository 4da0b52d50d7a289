//! `metaprl reproduce`: the same seed gives a byte-identical eval.csv with one or two jobs, and
//! a second invocation resumes, redoing only unfinished runs.

mod common;

use std::path::Path;
use std::process::Command;

use common::TempDir;

fn reproduce(out: &Path, jobs: &str) {
    let status = Command::new(env!("CARGO_BIN_EXE_metaprl"))
        .args([
            "reproduce",
            "--profile",
            "smoke",
            "--envs",
            "stacking",
            "--jobs",
            jobs,
            "--out",
        ])
        .arg(out)
        .status()
        .unwrap();
    assert!(status.success());
}

#[test]
fn deterministic_across_jobs_and_resumable() {
    let (a, b) = (TempDir::new("a"), TempDir::new("b"));
    let (a, b) = (a.path(), b.path());
    reproduce(a, "1");
    reproduce(b, "2");
    let csv = std::fs::read_to_string(a.join("eval.csv")).unwrap();
    assert_eq!(
        csv,
        std::fs::read_to_string(b.join("eval.csv")).unwrap(),
        "eval.csv differs between --jobs 1 and 2"
    );
    // 7 runs (PPO on 4 variants and 3 Reptile methods) × 8 variants × 2 modes, plus the header.
    assert_eq!(csv.lines().count(), 1 + 7 * 8 * 2);
    assert!(
        csv.lines()
            .nth(1)
            .unwrap()
            .starts_with("PPO-Stacking1,stacking,1,0,zero-shot,")
    );
    for f in ["report.md", "stacking.png", "stacking.svg", "stacking-few-shot.png"] {
        assert!(a.join(f).exists(), "{f} missing");
    }
    assert!(
        std::fs::read_dir(a.join("programs")).unwrap().count() >= 2,
        "two programmatic policies"
    );

    // Resume: a finished run is not redone (its files keep their modification time); a run
    // whose eval.json is gone is redone and the result is the same.
    let kept = a.join("runs/stacking1to4-reptile-prl-s0/policy.safetensors");
    let kept_time = std::fs::metadata(&kept).unwrap().modified().unwrap();
    let redo = a.join("runs/stacking2-ppo-s0");
    std::fs::remove_file(redo.join("eval.json")).unwrap();
    let redo_time = std::fs::metadata(redo.join("policy.safetensors"))
        .unwrap()
        .modified()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    reproduce(a, "2");
    assert_eq!(
        std::fs::metadata(&kept).unwrap().modified().unwrap(),
        kept_time,
        "a finished run was redone"
    );
    assert_ne!(
        std::fs::metadata(redo.join("policy.safetensors"))
            .unwrap()
            .modified()
            .unwrap(),
        redo_time
    );
    assert_eq!(
        std::fs::read_to_string(a.join("eval.csv")).unwrap(),
        csv,
        "resuming changed the results"
    );
}
