//! CartPole-v1 with Gymnasium's dynamics exactly (SPEC §1.4): a sanity check for PPO, replayed
//! against trajectories recorded from Gymnasium itself (`tests/cartpole_gymnasium.rs`).
//!
//! The state is kept in `f64` as Gymnasium keeps it; the observation is its `f32` cast.

use super::vec_env::mix64;
use super::{Env, Step};

const GRAVITY: f64 = 9.8;
const MASS_CART: f64 = 1.0;
const MASS_POLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASS_CART + MASS_POLE;
/// Half the pole's length.
const LENGTH: f64 = 0.5;
const POLE_MASS_LENGTH: f64 = MASS_POLE * LENGTH;
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
const X_THRESHOLD: f64 = 2.4;
/// Gymnasium's `TimeLimit` for CartPole-v1.
const MAX_STEPS: u32 = 500;
const ACTIONS: [&str; 2] = ["push_left", "push_right"];

/// Cart position, cart velocity, pole angle, pole angular velocity.
pub type CartPoleState = [f64; 4];

#[derive(Clone, Debug, Default)]
pub struct CartPole {
    state: CartPoleState,
    elapsed: u32,
}

impl CartPole {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn state(&self) -> CartPoleState {
        self.state
    }

    /// Start an episode from a given state (used to replay Gymnasium's recorded episodes,
    /// whose start states come from numpy's generator).
    pub fn set_state(&mut self, state: CartPoleState, obs: &mut [f32]) {
        self.state = state;
        self.elapsed = 0;
        self.write_obs(obs);
    }
}

impl Env for CartPole {
    fn obs_dim(&self) -> usize {
        4
    }
    fn n_actions(&self) -> usize {
        2
    }
    fn action_names(&self) -> &'static [&'static str] {
        &ACTIONS
    }
    fn feature_names(&self) -> Vec<String> {
        ["x", "x_dot", "theta", "theta_dot"].map(String::from).to_vec()
    }
    /// Gymnasium's observation space.
    fn obs_bounds(&self) -> Vec<(f32, f32)> {
        let (x, t) = ((2.0 * X_THRESHOLD) as f32, (2.0 * THETA_THRESHOLD) as f32);
        vec![(-x, x), (f32::MIN, f32::MAX), (-t, t), (f32::MIN, f32::MAX)]
    }
    fn max_episode_steps(&self) -> u32 {
        MAX_STEPS
    }
    fn elapsed_steps(&self) -> u32 {
        self.elapsed
    }
    /// Each state variable uniform in [−0.05, 0.05), as Gymnasium draws it, from a SplitMix64
    /// stream of the seed (a ChaCha generator's setup cost a third of the step rate here).
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        let state = std::array::from_fn(|i| {
            let bits = mix64(seed.wrapping_add((i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)));
            // 53 random bits to a float in [0, 1), then to [−0.05, 0.05).
            (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64) * 0.1 - 0.05
        });
        self.set_state(state, obs);
    }
    /// Gymnasium's explicit Euler step; reward 1 on every step, the terminating one included.
    /// (Gymnasium's `TimeLimit` also flags truncation when the pole falls on step 500; here
    /// termination takes precedence, as in the grid worlds.)
    #[inline]
    fn step(&mut self, action: usize, obs: &mut [f32]) -> Step {
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if action == 1 { FORCE_MAG } else { -FORCE_MAG };
        let (sin, cos) = theta.sin_cos();
        let temp = (force + POLE_MASS_LENGTH * (theta_dot * theta_dot) * sin) / TOTAL_MASS;
        let theta_acc = (GRAVITY * sin - cos * temp) / (LENGTH * (4.0 / 3.0 - MASS_POLE * (cos * cos) / TOTAL_MASS));
        let x_acc = temp - POLE_MASS_LENGTH * theta_acc * cos / TOTAL_MASS;
        self.state = [
            x + TAU * x_dot,
            x_dot + TAU * x_acc,
            theta + TAU * theta_dot,
            theta_dot + TAU * theta_acc,
        ];
        self.write_obs(obs);
        self.elapsed += 1;
        let [x, _, theta, _] = self.state;
        let terminated =
            !(-X_THRESHOLD..=X_THRESHOLD).contains(&x) || !(-THETA_THRESHOLD..=THETA_THRESHOLD).contains(&theta);
        Step {
            reward: 1.0,
            terminated,
            truncated: !terminated && self.elapsed >= MAX_STEPS,
        }
    }
    fn write_obs(&self, obs: &mut [f32]) {
        for (o, s) in obs.iter_mut().zip(self.state) {
            *o = s as f32;
        }
    }
    /// The best return is the step limit; no plan is computed.
    fn optimal_steps(&self) -> Option<u32> {
        None
    }
    fn solve(&self) -> Option<Vec<usize>> {
        None
    }
    fn scene(&self) -> super::Scene {
        let [x, _, theta, _] = self.state;
        super::Scene::Cart {
            x: x as f32,
            theta: theta as f32,
        }
    }
    fn render(&self) -> String {
        const WIDTH: usize = 41;
        let [x, _, theta, _] = self.state;
        let pos = (((x + X_THRESHOLD) / (2.0 * X_THRESHOLD)) * (WIDTH - 1) as f64)
            .round()
            .clamp(0.0, (WIDTH - 1) as f64) as usize;
        let lean = if theta > 0.02 {
            '/'
        } else if theta < -0.02 {
            '\\'
        } else {
            '|'
        };
        let mut pole = vec![' '; WIDTH];
        pole[pos] = lean;
        let mut cart = vec!['-'; WIDTH];
        cart[pos] = '#';
        format!(
            "{}\n{}\nx {x:+.3}  theta {theta:+.3} rad\n",
            pole.into_iter().collect::<String>(),
            cart.into_iter().collect::<String>()
        )
    }
}
