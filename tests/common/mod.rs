//! Helpers shared by the integration tests that run the `metaprl` binary.

use std::path::{Path, PathBuf};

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
