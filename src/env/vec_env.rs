//! N environments stepped together, with auto-reset and one contiguous observation buffer.
//!
//! After a step that ends an episode, the slot's observation is already the next episode's
//! first one; the final observation is kept in `final_obs` so a truncated episode can be
//! bootstrapped from V(s_final) (Huang et al. 2022, "truncation vs termination").
//! Nothing here allocates after construction.
//!
//! [`VecEnv::snapshot`] and [`VecEnv::restore`] carry the environments across a process restart
//! (`train --resume`) without any environment having to serialise itself: each slot's episode
//! is its seed and the actions taken since, and replaying them rebuilds the state exactly.

use serde::{Deserialize, Serialize};

use super::Env;

/// Seed of episode `episode` of slot `slot` under `base`: distinct streams per slot and
/// episode ([`mix64`] over the combined index). Training episodes draw their layouts from these
/// seeds, which all have the top bit set; evaluation seeds (SPEC §4: base + variant + j, at most
/// 2⁶³ − 1 like every seed a command takes) never do, so no evaluation layout of a random subset
/// is one a training episode drew from the same seed.
pub fn episode_seed(base: u64, slot: usize, episode: u64) -> u64 {
    TRAINING_SEED_BIT
        | mix64(base ^ (slot as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ episode.wrapping_mul(0xD1B5_4A32_D192_ED03))
}

/// The bit every training episode seed has and no evaluation seed has.
pub const TRAINING_SEED_BIT: u64 = 1 << 63;

/// SplitMix64's finaliser: a cheap, well-tested bijective mixer of 64-bit values. Hand-written
/// because it is a few lines and sits on the reset path (CartPole resets every ~20 steps).
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[derive(Clone, Debug)]
pub struct VecEnv<E: Env> {
    envs: Vec<E>,
    obs_dim: usize,
    base_seed: u64,
    episodes: Vec<u64>,
    obs: Vec<f32>,
    final_obs: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    running_return: Vec<f32>,
    running_length: Vec<u32>,
    final_return: Vec<f32>,
    final_length: Vec<u32>,
    /// The actions of each slot's current episode (capacity: the step limit, so recording
    /// never allocates).
    actions: Vec<Vec<u32>>,
}

/// Where every slot of a [`VecEnv`] is: its episode and the actions taken in it so far.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VecEnvState {
    pub base_seed: u64,
    pub episodes: Vec<u64>,
    pub running_return: Vec<f32>,
    pub running_length: Vec<u32>,
    pub actions: Vec<Vec<u32>>,
}

impl<E: Env> VecEnv<E> {
    /// `n` copies of `env`.
    pub fn new(env: E, n: usize) -> Self {
        assert!(n > 0, "a vectorised env needs at least one environment");
        let obs_dim = env.obs_dim();
        let limit = env.max_episode_steps() as usize;
        Self {
            envs: vec![env; n],
            obs_dim,
            base_seed: 0,
            episodes: vec![0; n],
            obs: vec![0.0; n * obs_dim],
            final_obs: vec![0.0; n * obs_dim],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            running_return: vec![0.0; n],
            running_length: vec![0; n],
            final_return: vec![0.0; n],
            final_length: vec![0; n],
            actions: (0..n).map(|_| Vec::with_capacity(limit)).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// Reset every slot; slot i's episodes are seeded by [`episode_seed`]`(seed, i, ·)`.
    pub fn reset(&mut self, seed: u64) {
        self.base_seed = seed;
        for (i, env) in self.envs.iter_mut().enumerate() {
            self.episodes[i] = 0;
            env.reset(
                episode_seed(seed, i, 0),
                &mut self.obs[i * self.obs_dim..(i + 1) * self.obs_dim],
            );
        }
        self.running_return.fill(0.0);
        self.running_length.fill(0);
        self.actions.iter_mut().for_each(Vec::clear);
    }

    /// Where every slot is, to continue exactly from here in another process.
    pub fn snapshot(&self) -> VecEnvState {
        VecEnvState {
            base_seed: self.base_seed,
            episodes: self.episodes.clone(),
            running_return: self.running_return.clone(),
            running_length: self.running_length.clone(),
            actions: self.actions.clone(),
        }
    }

    /// Put every slot where `state` says, by resetting to its episode's seed and replaying its
    /// actions; the observations are then bit-identical to the snapshotted ones.
    pub fn restore(&mut self, state: &VecEnvState) -> Result<(), String> {
        let n = self.envs.len();
        if [
            state.episodes.len(),
            state.running_return.len(),
            state.running_length.len(),
            state.actions.len(),
        ]
        .iter()
        .any(|&l| l != n)
        {
            return Err(format!(
                "the saved environment state has the wrong number of slots (need {n})"
            ));
        }
        let d = self.obs_dim;
        for (i, env) in self.envs.iter_mut().enumerate() {
            let obs = &mut self.obs[i * d..(i + 1) * d];
            env.reset(episode_seed(state.base_seed, i, state.episodes[i]), obs);
            if state.actions[i].len() >= env.max_episode_steps() as usize {
                return Err("the saved episode is longer than the step limit".into());
            }
            for &a in &state.actions[i] {
                if env.step(a as usize, obs).done() {
                    return Err("the saved actions end the episode early (another environment?)".into());
                }
            }
            self.actions[i].clear();
            self.actions[i].extend_from_slice(&state.actions[i]);
        }
        self.base_seed = state.base_seed;
        self.episodes.clone_from(&state.episodes);
        self.running_return.clone_from(&state.running_return);
        self.running_length.clone_from(&state.running_length);
        Ok(())
    }

    /// Step slot i with `actions[i]`; finished episodes restart at once.
    pub fn step(&mut self, actions: &[usize]) {
        assert_eq!(actions.len(), self.envs.len(), "one action per environment");
        let d = self.obs_dim;
        // Zipped iterators rather than indexing: no bounds checks in the hot loop.
        let slots = self
            .envs
            .iter_mut()
            .zip(self.obs.chunks_exact_mut(d))
            .zip(actions)
            .zip(
                self.rewards
                    .iter_mut()
                    .zip(self.terminated.iter_mut().zip(self.truncated.iter_mut())),
            )
            .zip(self.running_return.iter_mut().zip(self.running_length.iter_mut()))
            .zip(self.actions.iter_mut());
        for (i, (((((env, obs), &action), (reward, (term, trunc))), (ret, len)), taken)) in slots.enumerate() {
            let s = env.step(action, obs);
            taken.push(action as u32);
            *reward = s.reward;
            *term = s.terminated;
            *trunc = s.truncated;
            *ret += s.reward;
            *len += 1;
            if s.done() {
                self.final_obs[i * d..(i + 1) * d].copy_from_slice(obs);
                self.final_return[i] = std::mem::take(ret);
                self.final_length[i] = std::mem::take(len);
                self.episodes[i] += 1;
                taken.clear();
                env.reset(episode_seed(self.base_seed, i, self.episodes[i]), obs);
            }
        }
    }

    /// All observations, slot after slot (`len() × obs_dim()`).
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }
    /// The last observation of the episode that slot i just ended (valid where `done(i)`).
    pub fn final_obs(&self, i: usize) -> &[f32] {
        &self.final_obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }
    pub fn done(&self, i: usize) -> bool {
        self.terminated[i] || self.truncated[i]
    }
    /// Return and length of the episode slot i just ended (valid where `done(i)`).
    pub fn finished_episode(&self, i: usize) -> (f32, u32) {
        (self.final_return[i], self.final_length[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, Hanoi};

    #[test]
    fn auto_reset_keeps_final_observation_and_episode_stats() {
        // Goal B, so that A→C does not complete.
        let mut v = VecEnv::new(Hanoi::with_goal(1, crate::env::Goal::B), 3);
        v.reset(7);
        // Slot 0 completes (A→B), slot 1 moves A→C, slot 2 makes an invalid move.
        v.step(&[0, 1, 2]);
        assert_eq!(v.rewards(), [99.0, -1.0, -2.0]);
        assert_eq!(v.terminated(), [true, false, false]);
        // Slot 0 restarted: disc back on A; its final observation has it on B.
        assert_eq!(&v.obs()[..9], &[1.0, 1.0, 1.0, 0.0, 2.0, 0.0, 0.0, 2.0, 0.0]);
        assert_eq!(v.final_obs(0), &[0.0, 2.0, 0.0, 1.0, 1.0, 1.0, 0.0, 2.0, 0.0]);
        assert_eq!(v.finished_episode(0), (99.0, 1));
        assert_eq!(&v.obs()[9..18], &[0.0, 2.0, 0.0, 0.0, 2.0, 0.0, 1.0, 1.0, 1.0]);
        assert_eq!(v.envs()[0].elapsed_steps(), 0);
    }

    #[test]
    fn restore_replays_to_the_same_state_and_continues_identically() {
        use crate::env::EnvSpec;
        for spec in ["hanoi:3", "stacking:4", "hiking:3", "cartpole", "stacking:3:random"] {
            let env = EnvSpec::parse(spec).unwrap().make();
            let mut a = VecEnv::new(env.clone(), 3);
            a.reset(11);
            let actions = |t: usize| -> Vec<usize> { (0..3).map(|i| (t * 7 + i * 3) % env.n_actions()).collect() };
            for t in 0..137 {
                a.step(&actions(t));
            }
            let state = a.snapshot();
            let json = serde_json::to_string(&state).unwrap();
            let mut b = VecEnv::new(env.clone(), 3);
            b.restore(&serde_json::from_str(&json).unwrap()).unwrap();
            assert_eq!(a.obs(), b.obs(), "{spec}: observations after restore");
            for t in 137..400 {
                a.step(&actions(t));
                b.step(&actions(t));
                assert_eq!(
                    (a.obs(), a.rewards(), a.terminated()),
                    (b.obs(), b.rewards(), b.terminated()),
                    "{spec} step {t}"
                );
                assert_eq!(a.truncated(), b.truncated());
                for i in (0..3).filter(|&i| a.done(i)) {
                    assert_eq!(
                        a.finished_episode(i),
                        b.finished_episode(i),
                        "{spec} step {t}: episode stats"
                    );
                }
            }
            let mut wrong = VecEnv::new(env, 2);
            assert!(wrong.restore(&state).is_err());
        }
    }

    #[test]
    fn seeds_differ_per_slot_and_episode() {
        let a = episode_seed(1, 0, 0);
        assert_ne!(a, episode_seed(1, 1, 0));
        assert_ne!(a, episode_seed(1, 0, 1));
        assert_ne!(a, episode_seed(2, 0, 0));
        assert_eq!(a, episode_seed(1, 0, 0));
        assert!((0..1000).all(|e| episode_seed(e, 3, e) & TRAINING_SEED_BIT != 0));
    }
}
