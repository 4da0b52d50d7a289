//! Tower of Hanoi (SPEC §1.1): discs 1 (smallest) … n start on peg A; the goal is the whole
//! tower on another peg (B or C, the default) or on B only.
//!
//! Each peg is a bit set of discs (bit i = disc i+1), so a move, its validity check and the
//! observation update are a handful of bit operations.

use std::sync::OnceLock;

use super::{Env, EpisodeClock, Goal, Reward, Step};

const PEGS: [&str; 3] = ["A", "B", "C"];
const ACTIONS: [&str; 6] = ["A_to_B", "A_to_C", "B_to_A", "B_to_C", "C_to_A", "C_to_B"];
/// (source, destination) peg of each action *(paper)*.
const MOVES: [(usize, usize); 6] = [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)];
/// The `top` feature of an empty peg: larger than any disc's `size/n`, so "X can move onto Y"
/// reads `top_X < top_Y`.
const EMPTY_TOP: f32 = 2.0;

#[derive(Clone, Debug)]
pub struct Hanoi {
    n: usize,
    goal: Goal,
    pegs: [u16; 3],
    /// Sub-goals (1) and (2) of SPEC §1.1 already rewarded this episode.
    reached: [bool; 2],
    clock: EpisodeClock,
    inv_n: f32,
    /// (count, top, bottom) features of every possible peg content, indexed by its bit set:
    /// a table look-up instead of bit counting and conversions (measured ~1.3× faster steps).
    features: &'static [[f32; 3]],
}

/// The feature tables for n = 1 … 12 discs, built on first use.
fn feature_table(n: usize) -> &'static [[f32; 3]] {
    static TABLES: OnceLock<Vec<Vec<[f32; 3]>>> = OnceLock::new();
    let tables = TABLES.get_or_init(|| {
        (0..=Hanoi::MAX_DISCS)
            .map(|n| {
                let inv_n = 1.0 / n.max(1) as f32;
                (0..1u32 << n)
                    .map(|p| match p {
                        0 => [0.0, EMPTY_TOP, 0.0],
                        p => [
                            p.count_ones() as f32 * inv_n,
                            (p.trailing_zeros() + 1) as f32 * inv_n,
                            (32 - p.leading_zeros()) as f32 * inv_n,
                        ],
                    })
                    .collect()
            })
            .collect()
    });
    &tables[n]
}

impl Hanoi {
    pub const MAX_DISCS: usize = 12;
    pub const OBS_DIM: usize = 9;

    /// A tower of `n` discs, 1 ≤ n ≤ 12 (checked by the spec parser), goal [`Goal::Any`].
    pub fn new(n: usize) -> Self {
        Self::with_goal(n, Goal::Any)
    }

    /// A tower of `n` discs with the given goal.
    pub fn with_goal(n: usize, goal: Goal) -> Self {
        assert!((1..=Self::MAX_DISCS).contains(&n), "hanoi has 1 to 12 discs");
        let optimum = (1u32 << n) - 1;
        let mut env = Self {
            n,
            goal,
            pegs: [0; 3],
            reached: [false; 2],
            clock: EpisodeClock::new(500.max(2 * optimum)),
            inv_n: 1.0 / n as f32,
            features: feature_table(n),
        };
        env.restart();
        env
    }

    fn full(&self) -> u16 {
        ((1u32 << self.n) - 1) as u16
    }

    fn restart(&mut self) {
        self.pegs = [self.full(), 0, 0];
        self.reached = [false; 2];
        self.clock.restart();
    }

    /// Discs on each peg, bottom first (for tests and rendering).
    pub fn pegs(&self) -> [Vec<usize>; 3] {
        self.pegs
            .map(|p| (0..self.n).rev().filter(|i| p >> i & 1 == 1).map(|i| i + 1).collect())
    }

    /// Put the discs on the pegs as given (bottom first); for tests and tools.
    pub fn set_pegs(&mut self, pegs: [&[usize]; 3]) {
        self.pegs = pegs.map(|discs| discs.iter().fold(0u16, |m, d| m | 1 << (d - 1)));
        debug_assert_eq!(self.pegs.iter().fold(0, |a, p| a | p), self.full());
    }

    #[inline]
    fn write_peg(&self, peg: usize, obs: &mut [f32]) {
        obs[3 * peg..3 * peg + 3].copy_from_slice(&self.features[self.pegs[peg] as usize]);
    }

    /// The goal this variant is played for.
    pub fn goal(&self) -> Goal {
        self.goal
    }

    /// The bonus earned by arriving in the current state (SPEC §1.1).
    #[inline]
    fn bonus(&mut self) -> (f32, bool) {
        let full = self.full();
        let [a, b, c] = self.pegs;
        if b == full || (self.goal == Goal::Any && c == full) {
            return (Reward::COMPLETION, true);
        }
        if self.n < 2 {
            return (0.0, false);
        }
        let largest = 1u16 << (self.n - 1);
        let rest = full ^ largest;
        // Sub-goal (1): disc n alone on A, the others together on another peg; (2): disc n
        // alone on another peg, the others together on the third. Goal B: "another" is C for
        // the others and B for disc n (the paper's Figure 1 (b), (c)).
        let reached = match self.goal {
            Goal::Any if a == largest && (b == rest || c == rest) => Some(0),
            Goal::Any if (b == largest && c == rest) || (c == largest && b == rest) => Some(1),
            Goal::B if c == rest && a == largest => Some(0),
            Goal::B if c == rest && b == largest => Some(1),
            _ => None,
        };
        match reached {
            Some(i) if !self.reached[i] => {
                self.reached[i] = true;
                (Reward::SUBGOAL, false)
            }
            _ => (0.0, false),
        }
    }

    fn plan(n: usize, from: usize, to: usize, via: usize, out: &mut Vec<usize>) {
        if n == 0 {
            return;
        }
        Self::plan(n - 1, from, via, to, out);
        out.push(
            MOVES
                .iter()
                .position(|&m| m == (from, to))
                .expect("every peg pair is an action"),
        );
        Self::plan(n - 1, via, to, from, out);
    }
}

impl Env for Hanoi {
    fn obs_dim(&self) -> usize {
        Self::OBS_DIM
    }
    fn n_actions(&self) -> usize {
        ACTIONS.len()
    }
    fn action_names(&self) -> &'static [&'static str] {
        &ACTIONS
    }
    fn feature_names(&self) -> Vec<String> {
        PEGS.iter()
            .flat_map(|p| ["count", "top", "bottom"].map(|f| format!("{f}_{p}")))
            .collect()
    }
    fn obs_bounds(&self) -> Vec<(f32, f32)> {
        [(0.0, 1.0), (self.inv_n, EMPTY_TOP), (0.0, 1.0)].repeat(3)
    }
    fn max_episode_steps(&self) -> u32 {
        self.clock.max_steps()
    }
    fn elapsed_steps(&self) -> u32 {
        self.clock.elapsed()
    }
    fn reset(&mut self, _seed: u64, obs: &mut [f32]) {
        self.restart();
        self.write_obs(obs);
    }
    #[inline]
    fn step(&mut self, action: usize, obs: &mut [f32]) -> Step {
        let Some(&(from, to)) = MOVES.get(action) else {
            return self.clock.invalid();
        };
        let (src, dst) = (self.pegs[from], self.pegs[to]);
        // Invalid: empty source, or the moving disc is larger than the destination's top.
        if src == 0 || (dst != 0 && src.trailing_zeros() > dst.trailing_zeros()) {
            return self.clock.invalid();
        }
        let disc = src & src.wrapping_neg();
        self.pegs[from] ^= disc;
        self.pegs[to] |= disc;
        self.write_peg(from, obs);
        self.write_peg(to, obs);
        let (bonus, done) = self.bonus();
        self.clock.moved(bonus, done)
    }
    fn write_obs(&self, obs: &mut [f32]) {
        (0..3).for_each(|p| self.write_peg(p, obs));
    }
    fn optimal_steps(&self) -> Option<u32> {
        Some((1 << self.n) - 1)
    }
    /// The recursive optimum. For goal `any` it moves the tower to B for odd n and to C for even
    /// n: the plan in which the smallest disc always cycles A→B→C→A (the iterative rule with one
    /// direction for every n), so one program can follow the plans of every variant.
    fn solve(&self) -> Option<Vec<usize>> {
        let mut out = Vec::with_capacity((1 << self.n) - 1);
        let (to, via) = match self.goal {
            Goal::Any if self.n.is_multiple_of(2) => (2, 1),
            _ => (1, 2),
        };
        Self::plan(self.n, 0, to, via, &mut out);
        Some(out)
    }
    fn scene(&self) -> super::Scene {
        super::Scene::Pegs {
            discs: self.n,
            pegs: self.pegs(),
        }
    }
    fn render(&self) -> String {
        let pegs = self.pegs();
        let w = 2 * self.n + 1;
        let mut s = String::new();
        for level in (0..=self.n).rev() {
            for peg in &pegs {
                let cell = match peg.get(level) {
                    Some(&d) => {
                        let half = "=".repeat(d);
                        format!("{half}{d:>1}{half}")
                    }
                    None => "|".to_string(),
                };
                s.push_str(&format!(" {cell:^w$} "));
            }
            s.push('\n');
        }
        for p in PEGS {
            s.push_str(&format!(" {p:^w$} "));
        }
        s.push('\n');
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn play(env: &mut Hanoi, actions: &[usize]) -> (Vec<f32>, Vec<Step>) {
        let mut obs = vec![0.0; 9];
        env.reset(0, &mut obs);
        let steps = actions.iter().map(|&a| env.step(a, &mut obs)).collect();
        (obs, steps)
    }

    #[test]
    fn hanoi3_after_moves_1_0_5() {
        let mut env = Hanoi::new(3);
        let (obs, steps) = play(&mut env, &[1, 0, 5]);
        let t = 1.0 / 3.0;
        // A = [3], B = [2, 1], C = [].
        assert_eq!(obs, [t, 3.0 * t, 3.0 * t, 2.0 * t, t, 2.0 * t, 0.0, 2.0, 0.0]);
        // Disc 3 alone on A with the others on B: sub-goal (1) for goal any, not for goal B.
        let rewards: Vec<f32> = steps.iter().map(|s| s.reward).collect();
        assert_eq!(rewards, [-1.0, -1.0, 9.0]);
        assert!(steps.iter().all(|s| !s.done()));
        let (_, steps) = play(&mut Hanoi::with_goal(3, Goal::B), &[1, 0, 5]);
        assert!(steps.iter().all(|s| s.reward == -1.0 && !s.done()));
        assert_eq!(env.pegs(), [vec![3], vec![2, 1], vec![]]);
    }

    #[test]
    fn start_observation() {
        let mut env = Hanoi::new(4);
        let mut obs = vec![9.0; 9];
        env.reset(0, &mut obs);
        assert_eq!(obs, [1.0, 0.25, 1.0, 0.0, 2.0, 0.0, 0.0, 2.0, 0.0]);
    }

    #[test]
    fn invalid_moves_cost_two_and_change_nothing() {
        let mut env = Hanoi::new(3);
        let (mut obs, _) = play(&mut env, &[1]); // A = [3, 2], C = [1]
        let before = obs.clone();
        // B is empty (2, 3 invalid); A's top 2 onto C's top 1 (1) invalid; out of range (6).
        for a in [2, 3, 1, 6, 99] {
            let s = env.step(a, &mut obs);
            assert_eq!(
                s,
                Step {
                    reward: -2.0,
                    terminated: false,
                    truncated: false
                }
            );
            assert_eq!(
                obs.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                before.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
            assert_eq!(env.pegs(), [vec![3, 2], vec![], vec![1]]);
        }
        assert_eq!(env.elapsed_steps(), 6);
    }

    #[test]
    fn subgoals_fire_once_and_completion_terminates() {
        let mut env = Hanoi::new(2);
        // A→C (1 on C), A→B: disc 2 on B, 1 on C = sub-goal (2); but sub-goal (1) is
        // "1 on C, 2 alone on A", reached after the first move.
        let (mut obs, steps) = play(&mut env, &[1]);
        assert_eq!(steps[0].reward, 9.0);
        // Leave and come back to sub-goal (1): no second bonus.
        assert_eq!(env.step(4, &mut obs).reward, -1.0); // C→A
        assert_eq!(env.step(1, &mut obs).reward, -1.0); // A→C again
        assert_eq!(env.step(0, &mut obs).reward, 9.0); // sub-goal (2)
        assert_eq!(
            env.step(5, &mut obs),
            Step {
                reward: 99.0,
                terminated: true,
                truncated: false
            }
        );
    }

    #[test]
    fn goal_any_completes_on_c_and_rewards_subgoals_on_either_peg() {
        // Hanoi-2 to C: A→B (sub-goal 1: disc 2 alone on A, disc 1 on B), A→C (sub-goal 2:
        // disc 2 alone on C, disc 1 on B), B→C completes.
        let mut env = Hanoi::new(2);
        let (_, steps) = play(&mut env, &[0, 1, 3]);
        let rewards: Vec<f32> = steps.iter().map(|s| s.reward).collect();
        assert_eq!(rewards, [9.0, 9.0, 99.0]);
        assert!(steps[2].terminated);
        // Goal B: the same moves earn nothing and the tower on C is not the goal.
        let mut b = Hanoi::with_goal(2, Goal::B);
        let (mut obs, steps) = play(&mut b, &[0, 1, 3]);
        assert!(steps.iter().all(|s| s.reward == -1.0 && !s.done()), "{steps:?}");
        // C→A, C→B (disc 2 alone on B, disc 1 on A: not a sub-goal for B, which wants 1 on C),
        // A→B completes.
        let more: Vec<f32> = [4, 5, 0].iter().map(|&a| b.step(a, &mut obs).reward).collect();
        assert_eq!(more, [-1.0, -1.0, 99.0]);
        // Goal any: disc 2 alone on B with disc 1 on A is not sub-goal (2) either.
        let mut any = Hanoi::new(2);
        let (_, steps) = play(&mut any, &[1, 0, 4]);
        assert_eq!(steps.iter().map(|s| s.reward).collect::<Vec<_>>(), [9.0, 9.0, -1.0]);
    }

    #[test]
    fn one_disc_completes_in_one_move_without_subgoals() {
        let mut env = Hanoi::new(1);
        let (_, steps) = play(&mut env, &[0]);
        assert_eq!(
            steps[0],
            Step {
                reward: 99.0,
                terminated: true,
                truncated: false
            }
        );
    }

    #[test]
    fn step_limit_truncates() {
        let mut env = Hanoi::new(3);
        assert_eq!(env.max_episode_steps(), 500);
        assert_eq!(Hanoi::new(10).max_episode_steps(), 2046);
        let (mut obs, _) = play(&mut env, &[]);
        for i in 1..=500 {
            let s = env.step(2, &mut obs); // B→A, always invalid here
            assert_eq!(s.truncated, i == 500, "step {i}");
            assert!(!s.terminated);
        }
    }

    #[test]
    fn render_shows_discs_on_pegs() {
        let mut env = Hanoi::new(2);
        play(&mut env, &[1]);
        let r = env.render();
        assert!(r.contains("==2=="), "{r}");
        assert!(r.lines().last().unwrap().contains('A'));
    }
}
