//! Reporting: figures, tables, the reproduction report, and drawn frames of episodes.

pub mod animation;
pub mod comparison;
pub mod goals;
pub mod markdown;
pub mod plot;
pub mod summary;
