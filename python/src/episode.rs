//! An episode as its seed and actions: what a pickled environment holds. The environments are
//! deterministic, so replaying the actions from the seed restores the state exactly, without a
//! serialised form of each environment's internals.

use pyo3::prelude::*;

use metaprl::env::{AnyEnv, Env as _, Step};

use crate::action_index;

/// How the current episode was played: from `seed`, these actions.
#[derive(Clone, Debug, Default)]
pub(crate) struct Episode {
    seed: u64,
    actions: Vec<usize>,
}

/// An episode in a pickle: (seed, actions).
pub(crate) type Pickled = (u64, Vec<usize>);

impl Episode {
    /// A new episode from `seed`.
    pub(crate) fn start(seed: u64) -> Self {
        Self {
            seed,
            actions: Vec::new(),
        }
    }

    pub(crate) fn push(&mut self, action: usize) {
        self.actions.push(action);
    }

    pub(crate) fn pickled(&self) -> Pickled {
        (self.seed, self.actions.clone())
    }

    /// Replay a pickled episode in `env`, writing its observation into `obs`: the episode, and
    /// its last step's outcome (None if no action was taken). Actions are checked as `step`
    /// checks them, so a damaged pickle is a `ValueError`.
    pub(crate) fn replay(
        (seed, actions): Pickled,
        env: &mut AnyEnv,
        obs: &mut [f32],
    ) -> PyResult<(Self, Option<Step>)> {
        env.reset(seed, obs);
        let mut last = None;
        for &a in &actions {
            let a = action_index(i64::try_from(a).unwrap_or(i64::MAX), env.n_actions())?;
            last = Some(env.step(a, obs));
        }
        Ok((Self { seed, actions }, last))
    }
}
