//! Reporting: figures, tables and the reproduction report.

pub mod comparison;
pub mod markdown;
pub mod plot;
pub mod summary;
