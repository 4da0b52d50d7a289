//! Policies: the MLP actor and critic of the paper's PPO, and (in `program`) programmatic
//! policies. PPO trains any [`Actor`] with an MLP critic.

mod mlp;
pub mod program;

pub use mlp::Mlp;

use candle_core::{DType, Result, Tensor};
use rand::Rng;

use crate::nn::ParamSet;

/// What PPO needs from a policy: a candle graph for the update, a plain-Rust forward pass for
/// rollouts (copied from the variables by [`sync`](Actor::sync) after each update).
pub trait Actor: Send {
    /// Every variable (checkpoints, Reptile).
    fn params(&self) -> &ParamSet;
    /// The variables PPO updates now, as one or more groups with their own optimiser each
    /// (a programmatic policy alternates between its cells and its architecture weights).
    fn groups(&self) -> Vec<ParamSet> {
        vec![self.params().clone()]
    }
    /// Index into [`groups`](Actor::groups) of the group the next update trains.
    fn active_group(&self) -> usize {
        0
    }
    /// Log-probabilities of every action, `[batch, actions]`. A recurrent actor reads `obs` as
    /// the consecutive chunks that `seq` describes, each replayed from its stored state.
    fn log_probs(&self, obs: &Tensor, seq: Option<&Sequences>) -> Result<Tensor>;
    /// Refresh the rollout forward pass from the variables.
    fn sync(&mut self) -> Result<()>;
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
}

/// How a recurrent actor's minibatch is laid out: chunks of consecutive steps, one after the
/// other in `obs`, with the recurrent state before each chunk's first step.
#[derive(Clone, Debug)]
pub struct Sequences {
    /// Steps in each chunk.
    pub lengths: Vec<usize>,
    /// `[chunks, state]`: the state each chunk starts from.
    pub h0: Vec<f32>,
}

/// The paper's actor: an MLP whose outputs are action logits.
#[derive(Clone, Debug)]
pub struct MlpActor {
    net: Mlp,
}

impl MlpActor {
    /// obs → hidden… → actions, actor-head gain 0.01 (SPEC §2.1).
    pub fn new(obs_dim: usize, hidden: &[usize], n_actions: usize, dtype: DType, rng: &mut impl Rng) -> Result<Self> {
        let sizes: Vec<usize> = std::iter::once(obs_dim)
            .chain(hidden.iter().copied())
            .chain([n_actions])
            .collect();
        Ok(Self {
            net: Mlp::new(&sizes, 0.01, dtype, rng)?,
        })
    }

    pub fn net(&self) -> &Mlp {
        &self.net
    }
}

impl Actor for MlpActor {
    fn params(&self) -> &ParamSet {
        self.net.params()
    }
    fn log_probs(&self, obs: &Tensor, _seq: Option<&Sequences>) -> Result<Tensor> {
        candle_nn::ops::log_softmax(&self.net.forward(obs)?, 1)
    }
    fn sync(&mut self) -> Result<()> {
        self.net.sync()
    }
    fn probs(&mut self, obs: &[f32], out: &mut [f32]) {
        self.net.forward_fast(obs, out);
        softmax_in_place(out);
    }
}

/// The paper's critic: an MLP with one output, head gain 1 (SPEC §2.1).
pub fn critic(obs_dim: usize, hidden: &[usize], dtype: DType, rng: &mut impl Rng) -> Result<Mlp> {
    let sizes: Vec<usize> = std::iter::once(obs_dim)
        .chain(hidden.iter().copied())
        .chain([1])
        .collect();
    Mlp::new(&sizes, 1.0, dtype, rng)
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
    use candle_core::Device;
    use rand::SeedableRng;

    #[test]
    fn fast_forward_equals_candle_forward() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut actor = MlpActor::new(9, &[64, 64], 6, DType::F32, &mut rng).unwrap();
        let mut critic = critic(9, &[64, 64], DType::F32, &mut rng).unwrap();
        // Larger weights than the 0.01 head gain so the comparison is not trivially near zero.
        let mut flat = actor.params().to_flat().unwrap();
        flat.iter_mut().for_each(|w| *w *= 3.0);
        actor.params().set_flat(&flat).unwrap();
        actor.sync().unwrap();
        let obs: Vec<f32> = (0..32 * 9).map(|_| rng.random_range(-2.0..2.0)).collect();
        let t = Tensor::from_slice(&obs, (32, 9), &Device::Cpu).unwrap();
        let lp = actor.log_probs(&t, None).unwrap().to_vec2::<f32>().unwrap();
        let v = critic.forward(&t).unwrap().to_vec2::<f32>().unwrap();
        let mut probs = [0.0; 6];
        let mut value = [0.0; 1];
        let mut worst: f32 = 0.0;
        for (i, row) in obs.chunks(9).enumerate() {
            actor.probs(row, &mut probs);
            critic.forward_fast(row, &mut value);
            for a in 0..6 {
                worst = worst.max((probs[a].ln() - lp[i][a]).abs());
            }
            worst = worst.max((value[0] - v[i][0]).abs());
        }
        assert!(worst < 1e-5, "max difference {worst}");
    }

    #[test]
    fn argmax_and_softmax() {
        let mut x = [1.0, 3.0, 3.0, -1.0];
        assert_eq!(argmax(&x), 1);
        softmax_in_place(&mut x);
        assert!((x.iter().sum::<f32>() - 1.0).abs() < 1e-6 && x[1] == x[2]);
    }
}
