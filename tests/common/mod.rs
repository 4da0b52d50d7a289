//! Helpers shared by the integration tests that run the `metaprl` binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Run the `metaprl` binary with `args` then `paths` (one thread).
#[allow(dead_code)]
pub fn metaprl(args: &[&str], paths: &[&Path]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_metaprl"));
    cmd.args(args).args(paths).env("RAYON_NUM_THREADS", "1");
    cmd.output().unwrap()
}

#[allow(dead_code)]
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[allow(dead_code)]
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Assert `o` is a clean user error: exit code 2, no panic, an `error:` line; returns stderr.
#[allow(dead_code)]
pub fn user_error(o: &Output, what: &str) -> String {
    let err = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{what}: expected exit code 2, got {:?}; stderr: {err}",
        o.status
    );
    assert!(!err.contains("panicked"), "{what}: panicked: {err}");
    assert!(err.trim_start().starts_with("error"), "{what}: {err}");
    err
}

/// A fresh, not yet existing directory `<unique temp dir>/<label>`, removed on drop. The parent
/// is a `tempfile` directory of its own, so tests running in parallel never share a path.
pub struct TempDir {
    _root: tempfile::TempDir,
    path: PathBuf,
}

impl TempDir {
    pub fn new(label: &str) -> Self {
        let root = tempfile::Builder::new()
            .prefix("metaprl-test-")
            .tempdir()
            .expect("a temporary directory");
        let path = root.path().join(label);
        TempDir { _root: root, path }
    }

    #[allow(dead_code)] // not every test binary needs every helper
    pub fn path(&self) -> &Path {
        &self.path
    }

    #[allow(dead_code)]
    pub fn join(&self, p: &str) -> PathBuf {
        self.path.join(p)
    }
}
