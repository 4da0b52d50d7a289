//! The rollout buffer and generalised advantage estimation.

/// One rollout of consecutive steps from one environment.
#[derive(Clone, Debug)]
pub struct RolloutBuffer {
    obs_dim: usize,
    state_dim: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<u32>,
    pub log_probs: Vec<f32>,
    pub values: Vec<f32>,
    /// The step's reward; for a truncated episode plus γ·V(final observation), so that the
    /// time limit is not mistaken for a terminal state (Huang et al. 2022, "truncation").
    pub rewards: Vec<f32>,
    /// The episode ended after this step (terminated or truncated).
    pub dones: Vec<bool>,
    /// The actor's recurrent state before each step (empty for feed-forward actors).
    pub states: Vec<f32>,
    /// The critic's, likewise (empty but for a recurrent critic).
    pub critic_states: Vec<f32>,
    critic_state_dim: usize,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
}

impl RolloutBuffer {
    pub fn new(capacity: usize, obs_dim: usize, state_dim: usize) -> Self {
        Self {
            obs_dim,
            state_dim,
            obs: Vec::with_capacity(capacity * obs_dim),
            actions: Vec::with_capacity(capacity),
            log_probs: Vec::with_capacity(capacity),
            values: Vec::with_capacity(capacity),
            rewards: Vec::with_capacity(capacity),
            dones: Vec::with_capacity(capacity),
            states: Vec::with_capacity(capacity * state_dim),
            critic_states: Vec::new(),
            critic_state_dim: 0,
            advantages: Vec::with_capacity(capacity),
            returns: Vec::with_capacity(capacity),
        }
    }

    pub fn clear(&mut self) {
        self.obs.clear();
        self.actions.clear();
        self.log_probs.clear();
        self.values.clear();
        self.rewards.clear();
        self.dones.clear();
        self.states.clear();
        self.critic_states.clear();
    }

    /// Keep the critic's recurrent state of `dim` values before each step too.
    pub fn with_critic_state(mut self, dim: usize) -> Self {
        self.critic_state_dim = dim;
        self.critic_states = Vec::with_capacity(self.actions.capacity() * dim);
        self
    }

    pub fn len(&self) -> usize {
        self.actions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }
    pub fn obs_row(&self, t: usize) -> &[f32] {
        &self.obs[t * self.obs_dim..(t + 1) * self.obs_dim]
    }
    pub fn state_row(&self, t: usize) -> &[f32] {
        &self.states[t * self.state_dim..(t + 1) * self.state_dim]
    }

    pub fn critic_state_dim(&self) -> usize {
        self.critic_state_dim
    }
    pub fn critic_state_row(&self, t: usize) -> &[f32] {
        &self.critic_states[t * self.critic_state_dim..(t + 1) * self.critic_state_dim]
    }
    /// Record the critic's recurrent state before the next step.
    pub fn push_critic_state(&mut self, state: &[f32]) {
        debug_assert_eq!(state.len(), self.critic_state_dim);
        self.critic_states.extend_from_slice(state);
    }

    /// Record the actor's recurrent state before the next step.
    pub fn push_state(&mut self, state: &[f32]) {
        debug_assert_eq!(state.len(), self.state_dim);
        self.states.extend_from_slice(state);
    }

    /// Record one step (its outcome follows with [`finish`](Self::finish)).
    pub fn push(&mut self, obs: &[f32], action: usize, log_prob: f32, value: f32) {
        self.obs.extend_from_slice(obs);
        self.actions.push(action as u32);
        self.log_probs.push(log_prob);
        self.values.push(value);
    }

    /// The outcome of the last pushed step.
    pub fn finish(&mut self, reward: f32, done: bool) {
        self.rewards.push(reward);
        self.dones.push(done);
    }

    /// GAE(λ) advantages and λ-returns (Schulman et al. 2016), given V of the observation that
    /// follows the last step.
    pub fn compute_gae(&mut self, last_value: f32, gamma: f32, lambda: f32) {
        let n = self.len();
        self.advantages.clear();
        self.advantages.resize(n, 0.0);
        let mut gae = 0.0f32;
        for t in (0..n).rev() {
            let next_value = if t + 1 == n { last_value } else { self.values[t + 1] };
            let not_done = if self.dones[t] { 0.0 } else { 1.0 };
            let delta = self.rewards[t] + gamma * next_value * not_done - self.values[t];
            gae = delta + gamma * lambda * not_done * gae;
            self.advantages[t] = gae;
        }
        self.returns.clear();
        self.returns
            .extend(self.advantages.iter().zip(&self.values).map(|(a, v)| a + v));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_by_hand() {
        let mut b = RolloutBuffer::new(3, 1, 0);
        for (v, r, d) in [(1.0, 1.0, false), (2.0, 2.0, true), (3.0, 3.0, false)] {
            b.push(&[0.0], 0, 0.0, v);
            b.finish(r, d);
        }
        b.compute_gae(4.0, 0.5, 0.5);
        // t=2: δ = 3 + 0.5·4 − 3 = 2 → A = 2.
        // t=1: done → δ = 2 − 2 = 0 → A = 0.
        // t=0: δ = 1 + 0.5·2 − 1 = 1 → A = 1 + 0.25·0 = 1.
        assert_eq!(b.advantages, [1.0, 0.0, 2.0]);
        assert_eq!(b.returns, [2.0, 2.0, 5.0]);
    }

    #[test]
    fn lambda_one_gives_discounted_returns() {
        let mut b = RolloutBuffer::new(3, 1, 0);
        for r in [1.0, 1.0, 1.0] {
            b.push(&[0.0], 0, 0.0, 0.5);
            b.finish(r, false);
        }
        b.compute_gae(0.0, 0.9, 1.0);
        let want = [1.0 + 0.9 + 0.81, 1.9, 1.0];
        for (r, w) in b.returns.iter().zip(want) {
            assert!((r - w).abs() < 1e-6);
        }
    }
}
