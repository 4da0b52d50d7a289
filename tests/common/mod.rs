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

/// `metaprl train ARGS --out OUT`, asserting it succeeds.
#[allow(dead_code)]
pub fn train_ok(args: &[&str], out: &Path) {
    let o = metaprl(&[&["train"], args, &["--out"]].concat(), &[out]);
    assert!(o.status.success(), "train {args:?}: {}", stderr(&o));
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
    #[allow(dead_code)]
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

/// Gradient-check helpers: central differences and a scaled comparison.
#[allow(dead_code)]
pub mod grad {
    use metaprl::nn::ParamSet;

    /// `(f(p + h·eᵢ) − f(p − h·eᵢ)) / 2h` for every coordinate i.
    pub fn central_differences(p: &[f64], h: f64, mut f: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
        let mut x = p.to_vec();
        (0..p.len())
            .map(|i| {
                x[i] = p[i] + h;
                let plus = f(&x);
                x[i] = p[i] - h;
                let minus = f(&x);
                x[i] = p[i];
                (plus - minus) / (2.0 * h)
            })
            .collect()
    }

    /// "name[j]" for every scalar of `params`.
    pub fn scalar_names(params: &ParamSet) -> Vec<String> {
        params
            .views()
            .iter()
            .flat_map(|v| (0..v.len()).map(move |j| format!("{}[{j}]", v.name)))
            .collect()
    }

    /// Assert |a − b| ≤ rtol·max(|a|, |b|) + atol for every entry; returns the worst
    /// |a − b| / (max(|a|, |b|) + atol/rtol), the relative error with the absolute floor.
    pub fn assert_close(what: &str, names: &[String], a: &[f64], b: &[f64], rtol: f64, atol: f64) -> f64 {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        assert_eq!(names.len(), a.len(), "{what}: names");
        let mut worst = 0.0f64;
        let mut bad = Vec::new();
        for i in 0..a.len() {
            let scale = a[i].abs().max(b[i].abs());
            let err = (a[i] - b[i]).abs();
            worst = worst.max(err / (scale + atol / rtol));
            // Written so that a NaN on either side fails too.
            if err.is_nan() || err > rtol * scale + atol {
                bad.push(format!("{}: {:e} vs {:e}", names[i], a[i], b[i]));
            }
        }
        assert!(
            bad.is_empty(),
            "{what}: {} entries differ:\n{}",
            bad.len(),
            bad.join("\n")
        );
        worst
    }
}

/// A safetensors file's tensors (names, shapes and bytes), sorted by name: what two checkpoints
/// share when their seals differ by design (each seal names its own sidecar and config).
#[allow(dead_code)]
pub fn tensors_of(path: &std::path::Path) -> Vec<(String, Vec<usize>, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut t: Vec<_> = safetensors::SafeTensors::deserialize(&bytes)
        .unwrap()
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, v.shape().to_vec(), v.data().to_vec()))
        .collect();
    t.sort();
    t
}
