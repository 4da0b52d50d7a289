//! Environments: one small interface (Gymnasium's shape), four families, a vectorised stepper.
//!
//! Every rule, encoding and reward follows SPEC §1. The grid worlds share the reward scheme of
//! the paper (step −1, invalid −2 with the state unchanged, sub-goal +10 once, completion +100)
//! through [`EpisodeClock`], which also applies the step limit.
//!
//! Observations are written into a caller-owned buffer: [`Env::reset`] writes all of it and
//! [`Env::step`] only the entries that change, so the vectorised stepper can keep every
//! observation in one contiguous `f32` buffer without copying. [`Env::write_obs`] writes the full
//! observation from the state and is what the incremental writes are tested against.

mod cartpole;
mod clock;
mod hanoi;
mod hiking;
mod mixture;
mod previous_action;
mod scene;
mod spec;
mod stacking;
mod vec_env;

pub use cartpole::{CartPole, CartPoleState};
pub use clock::{EpisodeClock, Reward};
pub use hanoi::Hanoi;
pub use hiking::{Hiking, HikingMap, TRAIL, TRAIL_SLOTS};
pub use mixture::Mixture;
pub use previous_action::{PreviousAction, for_policy};
pub use scene::{Cell, Ground, Scene};
pub use spec::{EnvSpec, Family, Goal, Layout, SpecError, make_training_env, parse_variants};
pub use stacking::{ROUTE, Stacking};
pub use vec_env::{TRAINING_SEED_BIT, VecEnv, VecEnvState, episode_seed};

/// What one call to [`Env::step`] returns besides the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// The step's cost plus any bonus it earned.
    pub reward: f32,
    /// The task is complete (no bootstrapping from the next state).
    pub terminated: bool,
    /// The step limit was reached before completion (bootstrap from the next state).
    pub truncated: bool,
}

impl Step {
    /// The episode is over, for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }

    /// The action was invalid (grid worlds): such a step earns no bonus, so its reward is exactly
    /// [`Reward::INVALID`], which no valid step (−1 plus a bonus ≥ 0) or CartPole step (+1) gives.
    /// One place for the rule, so the Python bindings need no flag of their own.
    pub fn invalid(&self) -> bool {
        self.reward == Reward::INVALID
    }
}

/// The environment interface shared by every family.
pub trait Env: Clone + Send + Sync {
    /// Length of the observation vector.
    fn obs_dim(&self) -> usize;
    /// Number of discrete actions.
    fn n_actions(&self) -> usize;
    /// One short name per action, used when printing programs.
    fn action_names(&self) -> &'static [&'static str];
    /// One name per observation feature, used when printing programs.
    fn feature_names(&self) -> Vec<String>;
    /// Declared (low, high) range of every observation feature.
    fn obs_bounds(&self) -> Vec<(f32, f32)>;
    /// Episodes are truncated after this many steps.
    fn max_episode_steps(&self) -> u32;
    /// Steps taken in the current episode (invalid ones included).
    fn elapsed_steps(&self) -> u32;
    /// Start a new episode from `seed` (ignored by fixed layouts) and write the full observation.
    fn reset(&mut self, seed: u64, obs: &mut [f32]);
    /// Apply `action`, updating in `obs` only the entries that change: `obs` must hold this
    /// environment's current observation. In the grid worlds an action index out of range is an
    /// invalid action; CartPole has no invalid actions (anything but 1 pushes left).
    fn step(&mut self, action: usize, obs: &mut [f32]) -> Step;
    /// Write the full observation of the current state.
    fn write_obs(&self, obs: &mut [f32]);
    /// The optimal number of steps for the current episode, from its start state.
    fn optimal_steps(&self) -> Option<u32>;
    /// An optimal action sequence for the current episode, from its start state.
    fn solve(&self) -> Option<Vec<usize>>;
    /// A text picture of the current state.
    fn render(&self) -> String;
    /// What a picture of the current state shows ([`Scene`]), for drawn renderings.
    fn scene(&self) -> Scene;

    /// The full observation as a fresh vector (convenient, allocates).
    fn observation(&self) -> Vec<f32> {
        let mut obs = vec![0.0; self.obs_dim()];
        self.write_obs(&mut obs);
        obs
    }
}

/// Any environment, chosen at run time from an [`EnvSpec`]; dispatch is a `match`, which the
/// compiler inlines, so the vectorised stepper over `AnyEnv` stays as fast as a concrete one.
#[derive(Clone, Debug)]
pub enum AnyEnv {
    Hanoi(Hanoi),
    Stacking(Stacking),
    Hiking(Hiking),
    CartPole(CartPole),
    /// Several variants of one family, one per episode (multi-task training).
    Mixture(Mixture),
    /// Another environment with the previous action appended to its observation.
    PreviousAction(PreviousAction),
}

macro_rules! dispatch {
    ($self:ident, $e:ident => $body:expr) => {
        match $self {
            AnyEnv::Hanoi($e) => $body,
            AnyEnv::Stacking($e) => $body,
            AnyEnv::Hiking($e) => $body,
            AnyEnv::CartPole($e) => $body,
            AnyEnv::Mixture($e) => $body,
            AnyEnv::PreviousAction($e) => $body,
        }
    };
}

impl Env for AnyEnv {
    fn obs_dim(&self) -> usize {
        dispatch!(self, e => e.obs_dim())
    }
    fn n_actions(&self) -> usize {
        dispatch!(self, e => e.n_actions())
    }
    fn action_names(&self) -> &'static [&'static str] {
        dispatch!(self, e => e.action_names())
    }
    fn feature_names(&self) -> Vec<String> {
        dispatch!(self, e => e.feature_names())
    }
    fn obs_bounds(&self) -> Vec<(f32, f32)> {
        dispatch!(self, e => e.obs_bounds())
    }
    fn max_episode_steps(&self) -> u32 {
        dispatch!(self, e => e.max_episode_steps())
    }
    fn elapsed_steps(&self) -> u32 {
        dispatch!(self, e => e.elapsed_steps())
    }
    #[inline]
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        dispatch!(self, e => e.reset(seed, obs))
    }
    #[inline]
    fn step(&mut self, action: usize, obs: &mut [f32]) -> Step {
        dispatch!(self, e => e.step(action, obs))
    }
    fn write_obs(&self, obs: &mut [f32]) {
        dispatch!(self, e => e.write_obs(obs))
    }
    fn optimal_steps(&self) -> Option<u32> {
        dispatch!(self, e => e.optimal_steps())
    }
    fn solve(&self) -> Option<Vec<usize>> {
        dispatch!(self, e => e.solve())
    }
    fn render(&self) -> String {
        dispatch!(self, e => e.render())
    }
    fn scene(&self) -> Scene {
        dispatch!(self, e => e.scene())
    }
}
