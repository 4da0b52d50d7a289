//! `metaprl._native`: the Rust half of the `metaprl` Python package.
//!
//! Thin wrappers only: every environment is built from a spec string by the crate's own parser
//! (so new layouts and goals need no change here), policies come from `checkpoint::load`, and
//! evaluation is `eval::evaluate`. Bad input becomes a Python `ValueError` carrying the crate's
//! message; nothing here panics on user input. The Gymnasium classes around these live in the
//! Python half (`metaprl/`).

mod cli;
mod env;
mod episode;
mod policy;
mod vector;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use metaprl::env::EnvSpec;

/// The Python module. Its name must match the library name in Cargo.toml.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env::Env>()?;
    m.add_class::<vector::VecEnv>()?;
    m.add_class::<policy::Policy>()?;
    m.add_function(wrap_pyfunction!(policy::load_policy, m)?)?;
    m.add_function(wrap_pyfunction!(policy::unpickle_policy, m)?)?;
    m.add_function(wrap_pyfunction!(cli::main, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

/// A `ValueError` with `message` (the crate's own wording for what was wrong).
pub(crate) fn value_error(message: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(message.to_string())
}

/// Parse a spec naming one variant, e.g. `hanoi:7` or `stacking:5:random`.
pub(crate) fn parse_spec(text: &str) -> PyResult<EnvSpec> {
    EnvSpec::parse(text).map_err(value_error)
}

/// `action` as an index into `n_actions` actions, or a `ValueError` naming the valid range.
pub(crate) fn action_index(action: i64, n_actions: usize) -> PyResult<usize> {
    usize::try_from(action).ok().filter(|&a| a < n_actions).ok_or_else(|| {
        value_error(format!(
            "action {action} is out of range: actions are 0 to {}",
            n_actions - 1
        ))
    })
}

/// `env`'s state drawn as RGB bytes (row-major) with its (height, width): Gymnasium's
/// `render_mode="rgb_array"`.
pub(crate) fn frame_of(env: &metaprl::env::AnyEnv) -> PyResult<(Vec<u8>, (u32, u32))> {
    use metaprl::env::Env as _;
    use metaprl::report::animation::{FRAME, rgb};
    let bytes = rgb(&env.scene(), &[]).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("{e:#}")))?;
    Ok((bytes, (FRAME.1, FRAME.0)))
}
