//! Experiments: run configuration, the policies a run can train, checkpoints, training runs
//! with their progress and metrics, and greedy evaluation against the optimum.

pub mod checkpoint;
pub mod config;
pub mod eval;
pub mod interrupt;
pub mod reproduce;
pub mod resume;
pub mod select;
pub mod train;

/// An error the user can act on (bad flag, bad file): `metaprl` exits with code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UserError(pub String);

/// Shorthand for a [`UserError`].
pub fn user_error(msg: impl Into<String>) -> anyhow::Error {
    UserError(msg.into()).into()
}
