//! Issue 3, "Must show: determinism": two `metaprl train` runs with the same seed write
//! bit-identical `metrics.csv` and `policy.safetensors`; another seed writes a different
//! `metrics.csv`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A fresh, not yet existing directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(label: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos();
        let n = COUNTER.fetch_add(1, Ordering::SeqCst);
        let dir = std::env::temp_dir().join(format!("metaprl-det-{label}-{}-{nanos}-{n}", std::process::id()));
        assert!(!dir.exists());
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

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
        s.spawn(|| train(&a.0, 3));
        s.spawn(|| train(&b.0, 3));
        s.spawn(|| train(&c.0, 4));
    });
    let metrics = read(&a.0, "metrics.csv");
    let text = String::from_utf8(metrics.clone()).unwrap();
    // 8192 steps / buffer 2048 = 4 updates: a header and 4 rows.
    assert_eq!(text.lines().count(), 5, "{text}");
    assert!(text.starts_with("update,steps,"), "{text}");
    assert!(text.lines().last().unwrap().starts_with("4,8192,"), "{text}");
    assert!(metrics == read(&b.0, "metrics.csv"), "same seed, different metrics.csv");
    let weights = read(&a.0, "policy.safetensors");
    assert!(weights.len() > 10_000, "checkpoint only {} bytes", weights.len());
    assert!(
        weights == read(&b.0, "policy.safetensors"),
        "same seed, different policy.safetensors"
    );
    assert_eq!(read(&a.0, "policy.json"), read(&b.0, "policy.json"));
    assert_eq!(read(&a.0, "config.toml"), read(&b.0, "config.toml"));
    assert!(
        metrics != read(&c.0, "metrics.csv"),
        "seeds 3 and 4 gave the same metrics.csv"
    );
    assert!(
        weights != read(&c.0, "policy.safetensors"),
        "seeds 3 and 4 gave the same weights"
    );
}
