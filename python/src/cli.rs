//! The `metaprl` command line inside the Python package: what the wheel's `metaprl` entry point
//! (and `python -m metaprl`) runs, so the package carries the CLI without a separate binary.

use std::ffi::OsString;
use std::process::ExitCode;

use pyo3::prelude::*;

/// Run `metaprl` with `argv` (the program name first, as `sys.argv`) in this process and return
/// its exit status. The Python lock is released while it runs; the CLI's own handlers take
/// SIGINT, SIGTERM and SIGHUP (a checkpoint, then 130, 143, 129), so the caller must not leave a
/// Python handler on them (a chained one would raise `KeyboardInterrupt` afterwards).
#[pyfunction]
pub fn main(py: Python<'_>, argv: Vec<OsString>) -> u8 {
    let code = py.detach(|| metaprl::cli::main_with(argv));
    // `ExitCode` does not expose its value, but compares: it is one of the 256 statuses.
    (0..=u8::MAX).find(|&n| ExitCode::from(n) == code).unwrap_or(1)
}
