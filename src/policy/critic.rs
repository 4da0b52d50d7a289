//! The critic PPO trains beside an actor: the paper's MLP (SPEC §2.1) for every policy but
//! `recurrent-ppo`'s, whose critic has a GRU of its own and replays the rollout in pieces from
//! stored states, as its actor does.

use super::Sequences;
use super::mlp::Mlp;
use super::recurrent::GruCritic;
use crate::nn::ParamSet;

/// Any critic (dispatch by `match`).
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)] // one critic per run, never in a collection: boxing buys nothing
pub enum Critic {
    Mlp(Mlp),
    Gru(GruCritic),
}

impl From<Mlp> for Critic {
    fn from(m: Mlp) -> Self {
        Critic::Mlp(m)
    }
}

impl Critic {
    pub fn params(&self) -> &ParamSet {
        match self {
            Critic::Mlp(m) => m.params(),
            Critic::Gru(g) => g.params(),
        }
    }
    pub fn params_mut(&mut self) -> &mut ParamSet {
        match self {
            Critic::Mlp(m) => m.params_mut(),
            Critic::Gru(g) => g.params_mut(),
        }
    }
    /// The training pass: one value per row of `obs` (a recurrent critic reads them as the
    /// pieces of `seq`, each from its stored state), recorded for [`backward`](Self::backward).
    pub fn forward(&mut self, obs: &[f32], seq: Option<&Sequences>) -> &[f32] {
        match self {
            Critic::Mlp(m) => {
                let n = obs.len() / m.inputs();
                m.forward(obs, n)
            }
            Critic::Gru(g) => g.forward(obs, seq),
        }
    }
    /// Backward of the last [`forward`](Self::forward): overwrites `grad` (laid out as the
    /// parameters) given the gradient of the values.
    pub fn backward(&mut self, d_values: &[f32], grad: &mut [f32]) {
        match self {
            Critic::Mlp(m) => m.backward(d_values, grad),
            Critic::Gru(g) => g.backward(d_values, grad),
        }
    }
    /// The rollout's value of `obs` (a recurrent critic advances its state).
    pub fn value(&mut self, obs: &[f32]) -> f32 {
        match self {
            Critic::Mlp(m) => {
                let mut v = [0.0];
                m.forward_fast(obs, &mut v);
                v[0]
            }
            Critic::Gru(g) => g.value(obs),
        }
    }
    /// The value of `obs` from the current state, leaving it as it was: what a rollout
    /// bootstraps from (a truncated episode's final observation, the observation after the
    /// buffer's last step).
    pub fn peek(&mut self, obs: &[f32]) -> f32 {
        match self {
            Critic::Mlp(_) => self.value(obs),
            Critic::Gru(g) => g.peek(obs),
        }
    }
    /// The recurrent state (empty for the MLP).
    pub fn state(&self) -> &[f32] {
        match self {
            Critic::Mlp(_) => &[],
            Critic::Gru(g) => g.state(),
        }
    }
    pub fn set_state(&mut self, state: &[f32]) {
        if let Critic::Gru(g) = self {
            g.set_state(state);
        }
    }
    /// Reset the recurrent state: at every episode start (the GRU critic's state is one
    /// episode's, as its actor's), and at a new task.
    pub fn reset_state(&mut self) {
        if let Critic::Gru(g) = self {
            g.reset_state();
        }
    }
    /// Read raw observations x where the critic was trained on scale ⊙ x + shift.
    pub fn fold_input_affine(&mut self, scale: &[f64], shift: &[f64]) {
        match self {
            Critic::Mlp(m) => m.fold_input_affine(scale, shift),
            Critic::Gru(g) => g.fold_input_affine(scale, shift),
        }
    }
    /// Widths of the MLP's hidden layers (after the GRU, for a recurrent critic).
    pub fn hidden(&self) -> Vec<usize> {
        match self {
            Critic::Mlp(m) => m.hidden(),
            Critic::Gru(g) => g.shape().head_hidden(),
        }
    }
}
