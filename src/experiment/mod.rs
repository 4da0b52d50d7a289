//! Experiments: the wiring of runs. A run's configuration (`config`) is resolved on one path
//! (`resolve`, over `presets` and `profile`s), trained by the one run loop (`run`, driving
//! `algo`'s learners, with model selection from `select`), saved as checkpoints and resumable
//! states, and evaluated greedily against the optimum (`eval`); `reproduce` plans and runs
//! many.

pub mod bounds;
pub mod checkpoint;
pub mod config;
pub mod eval;
pub mod interrupt;
pub mod lock;
pub mod presets;
pub mod profile;
pub mod reproduce;
pub mod resolve;
pub mod resume;
pub mod run;
pub mod seal;
pub mod select;
pub mod simplify;
pub mod train;

/// An error the user can act on (bad flag, bad file): `metaprl` exits with code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UserError(pub String);

/// Shorthand for a [`UserError`].
pub fn user_error(msg: impl Into<String>) -> anyhow::Error {
    UserError(msg.into()).into()
}
