//! metaprl: meta-reinforcement learning of programmatic policies.
//!
//! The environments of the paper (Tower of Hanoi, Stacking, Hiking) with exact solvers, and
//! CartPole as a sanity check. See `SPEC.md` §1 for every rule and encoding.

pub mod algo;
pub mod cli;
pub mod env;
pub mod experiment;
pub mod nn;
pub mod policy;
pub mod report;
