//! Command implementations behind `main.rs`.

pub mod bench;
pub mod envs;
pub mod out;
pub mod play;
pub mod reproduce;
pub mod train;
