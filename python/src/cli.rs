//! The `metaprl` command line inside the Python package: what the wheel's `metaprl` entry point
//! (and `python -m metaprl`) runs, so the package carries the CLI without a separate binary.

use std::ffi::OsString;
use std::process::ExitCode;

use pyo3::prelude::*;

/// Run `metaprl` with `argv` (the program name first, as `sys.argv`) in this process and return
/// its exit status, with the Python lock released. It acts on the whole process as the binary's
/// `main` does, so it is for a process's main only (`metaprl.cli.main`): it installs the CLI's
/// handlers of SIGINT, SIGTERM and SIGHUP (a checkpoint, then 130, 143, 129; a Python handler
/// left on them would be chained and raise `KeyboardInterrupt` afterwards), sets
/// `RAYON_NUM_THREADS`, and exits the process itself on a usage error or `--help`.
#[pyfunction]
pub fn main(py: Python<'_>, argv: Vec<OsString>) -> u8 {
    let code = py.detach(|| metaprl::cli::main_with(argv));
    // `ExitCode` does not expose its value, but compares: it is one of the 256 statuses.
    (0..=u8::MAX).find(|&n| ExitCode::from(n) == code).unwrap_or(1)
}
