//! Policies: the MLP actor and critic of the paper's PPO, and (in `program`) programmatic
//! policies. PPO trains any [`Actor`] with an MLP critic.

mod critic;
mod mlp;
pub mod program;
pub mod recurrent;
pub mod spec;

pub use critic::Critic;
pub use mlp::{Mlp, MlpActor, MlpActorTape, MlpShape, MlpTape, critic};

use std::ops::Range;

use crate::nn::{Float, ParamSet};

/// What PPO needs from a policy: flat parameters in optimiser groups, a hand-written training
/// pass (a forward over a minibatch that records a tape, and a backward that turns the loss's
/// gradient with respect to the log-probabilities into the parameters' gradient), and a
/// plain-Rust forward pass for rollouts that reads the same parameters.
pub trait Actor: Send {
    /// Every parameter (checkpoints, Reptile).
    fn params(&self) -> &ParamSet;
    /// Mutable parameters; whatever the policy derives from them is refreshed before its next use.
    fn params_mut(&mut self) -> &mut ParamSet;
    /// The parameters PPO updates as one or more groups (ranges of the flat vector), each with
    /// its own optimiser (a programmatic policy alternates between its cells and its
    /// architecture weights).
    #[allow(clippy::single_range_in_vec_init)] // one group: the whole vector
    fn groups(&self) -> Vec<Range<usize>> {
        vec![0..self.params().len()]
    }
    /// Index into [`groups`](Actor::groups) of the group the next update trains.
    fn active_group(&self) -> usize {
        0
    }
    /// Make group `group` the one the next update trains (bilevel training, SPEC §2.2).
    fn set_active_group(&mut self, _group: usize) {}
    /// The training pass over a minibatch: log-probabilities of every action, `[batch,
    /// actions]`, recorded for [`backward`](Actor::backward). A recurrent actor reads `obs` as
    /// the consecutive chunks that `seq` describes, each replayed from its stored state.
    fn forward(&mut self, obs: &[f32], seq: Option<&Sequences>) -> &[f32];
    /// Backward of the last [`forward`](Actor::forward): the gradient of a loss with respect
    /// to the active group's parameters, written into `grad` (laid out as
    /// [`params`](Actor::params); other groups' entries are left zero), given its gradient
    /// `d_log_probs` with respect to the log-probabilities.
    fn backward(&mut self, d_log_probs: &[f32], grad: &mut [f32]);
    /// Add the gradient of the sparsity penalty `l1 · Σ|w|` over the active group's *weights*
    /// (the subgradient `l1 · sign(w)`, 0 at w = 0) to `grad`, after a
    /// [`backward`](Actor::backward), with `l1 = leaves` on a program's leaf weights and
    /// `l1 = conditions` on its conditions' input weights. Which tensors count as weights is the
    /// policy's choice; the default has none (the MLP: its hidden units have no printed meaning
    /// to make sparse).
    fn add_l1_grad(&self, _leaves: f32, _conditions: f32, _grad: &mut [f32]) {}
    /// Zero the gradient of the weights the actor keeps at 0 (a program's conditions on the
    /// features outside `program.cond_features`), after every other term and before clipping.
    fn restrict_grad(&self, _grad: &mut [f32]) {}
    /// Read raw observations x where the actor was trained on scale ⊙ x + shift (observation
    /// normalisation, `ppo.normalize_obs`): folded into every affine map over the observation.
    fn fold_input_affine(&mut self, scale: &[f64], shift: &[f64]);
    /// A program search graph (architecture weights W over several depths), where the
    /// sparsity penalty is off unless asked for (`ppo.l1_search`).
    fn is_search(&self) -> bool {
        false
    }
    /// Called before an update's epochs with the whole rollout buffer (`seq`: all its chunks):
    /// an actor whose trained group leaves part of its forward pass fixed may compute that part
    /// once here (a search graph training W with its cells frozen: each depth's π of every
    /// row). Returns whether it did; if so, the update's forward passes are
    /// [`forward_rows`](Actor::forward_rows).
    fn precompute_frozen(&mut self, _obs: &[f32], _seq: Option<&Sequences>) -> bool {
        false
    }
    /// The training forward of buffer rows `rows` (in this order) from what
    /// [`precompute_frozen`](Actor::precompute_frozen) kept: bit for bit
    /// [`forward`](Actor::forward) on those rows, for a backward of the active group.
    fn forward_rows(&mut self, _rows: &[usize]) -> &[f32] {
        unreachable!("forward_rows is only called after precompute_frozen returned true")
    }
    /// Action probabilities for one observation (plain Rust, no allocation); a recurrent actor
    /// advances its state.
    fn probs(&mut self, obs: &[f32], out: &mut [f32]);
    /// The recurrent state carried between steps (empty for feed-forward actors).
    fn state(&self) -> &[f32] {
        &[]
    }
    /// Restore a recurrent state (evaluation, chunk replay).
    fn set_state(&mut self, _state: &[f32]) {}
    /// Reset the recurrent state (between tasks).
    fn reset_state(&mut self) {}
    /// Whether the recurrent state is one episode's: reset at every episode start, in rollouts,
    /// replay and evaluation, as sb3-contrib's RecurrentPPO resets it (`recurrent-ppo`). The GRU
    /// programs instead carry theirs across the episodes of a task (SPEC §2.2).
    fn resets_each_episode(&self) -> bool {
        false
    }
    /// Whether the actor reads the previous action too: every environment it plays is then
    /// wrapped in [`crate::env::PreviousAction`] (`ppo-mix`).
    fn reads_previous_action(&self) -> bool {
        false
    }
}

/// An actor's training pass on any parameter vector, generic over the scalar type: the f32
/// instance trains, the f64 one is what the finite-difference tests check.
pub trait ActorPass {
    /// What a forward pass records for its backward pass (reused between minibatches).
    type Tape<F: Float>: Default;
    /// Number of parameters.
    fn n_params(&self) -> usize;
    /// Log-probabilities `[batch, actions]` of the rows of `obs` (see [`Actor::forward`]).
    fn log_probs<'t, F: Float>(
        &self,
        p: &[F],
        obs: &[F],
        seq: Option<&Sequences>,
        tape: &'t mut Self::Tape<F>,
    ) -> &'t [F];
    /// Overwrite `grad` with the gradient of the loss given `d_log_probs`; with `group` set,
    /// only that group's entries (see [`Actor::groups`]) need be computed, the rest are zero.
    fn backward<F: Float>(
        &self,
        p: &[F],
        tape: &mut Self::Tape<F>,
        d_log_probs: &[F],
        grad: &mut [F],
        group: Option<usize>,
    );
}

/// How a recurrent actor's minibatch is laid out: chunks of consecutive steps, one after the
/// other in `obs`, with the recurrent state before each chunk's first step (for an actor whose
/// state is per episode, PPO splits the chunks where episodes start).
#[derive(Clone, Debug, Default)]
pub struct Sequences {
    /// Steps in each chunk.
    pub lengths: Vec<usize>,
    /// `[chunks, state]`: the state each chunk starts from.
    pub h0: Vec<f32>,
}

/// Numerically stable softmax.
pub fn softmax_in_place(x: &mut [f32]) {
    let max = x.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for v in x.iter_mut() {
        *v = (*v - max).exp();
        sum += *v;
    }
    x.iter_mut().for_each(|v| *v /= sum);
}

/// Index of the largest value (the first on ties): the greedy action.
pub fn argmax(x: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in x.iter().enumerate() {
        if v > x[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_and_softmax() {
        let mut x = [1.0, 3.0, 3.0, -1.0];
        assert_eq!(argmax(&x), 1);
        softmax_in_place(&mut x);
        assert!((x.iter().sum::<f32>() - 1.0).abs() < 1e-6 && x[1] == x[2]);
    }
}
