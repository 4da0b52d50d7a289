//! Issue 3, "Must show: determinism": two `metaprl train` runs with the same seed write
//! bit-identical `metrics.csv` and `policy.safetensors`; another seed writes a different
//! `metrics.csv`.

use std::path::Path;
use std::process::Command;

mod common;
use common::TempDir;

fn train(out: &Path, seed: u64) {
    let o = Command::new(env!("CARGO_BIN_EXE_metaprl"))
        .args([
            "train",
            "--env",
            "hanoi:2",
            "--steps",
            "8192",
            "--seed",
            &seed.to_string(),
            "--out",
        ])
        .arg(out)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "train failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn read(dir: &Path, file: &str) -> Vec<u8> {
    std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(file).display()))
}

#[test]
fn same_seed_same_bytes_other_seed_other_metrics() {
    let (a, b, c) = (TempDir::new("a"), TempDir::new("b"), TempDir::new("c"));
    // The three runs in parallel (each single-threaded).
    std::thread::scope(|s| {
        s.spawn(|| train(a.path(), 3));
        s.spawn(|| train(b.path(), 3));
        s.spawn(|| train(c.path(), 4));
    });
    let metrics = read(a.path(), "metrics.csv");
    let text = String::from_utf8(metrics.clone()).unwrap();
    // 8192 steps / buffer 2048 = 4 updates: a header and 4 rows.
    assert_eq!(text.lines().count(), 5, "{text}");
    assert!(text.starts_with("update,steps,"), "{text}");
    assert!(text.lines().last().unwrap().starts_with("4,8192,"), "{text}");
    assert!(
        metrics == read(b.path(), "metrics.csv"),
        "same seed, different metrics.csv"
    );
    let weights = read(a.path(), "policy.safetensors");
    assert!(weights.len() > 10_000, "checkpoint only {} bytes", weights.len());
    assert!(
        weights == read(b.path(), "policy.safetensors"),
        "same seed, different policy.safetensors"
    );
    assert_eq!(read(a.path(), "policy.json"), read(b.path(), "policy.json"));
    assert_eq!(read(a.path(), "config.toml"), read(b.path(), "config.toml"));
    assert!(
        metrics != read(c.path(), "metrics.csv"),
        "seeds 3 and 4 gave the same metrics.csv"
    );
    assert!(
        weights != read(c.path(), "policy.safetensors"),
        "seeds 3 and 4 gave the same weights"
    );
}
