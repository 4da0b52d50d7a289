//! Stacking (SPEC §1.2): a gripper on a 5×5 table collects k plates, largest first.
//!
//! Layouts: `route` (the default) puts the plates on a seeded k-subset of the eight route cells,
//! a staircase from the gripper's start, so every route cell holds a plate in some training
//! episode of variants 1–4 and one program can play every variant; `route-nested` uses the first
//! k route cells. `fixed` uses the first k cells of one fixed ordering of the 24 non-start cells,
//! nested: the cells of plates 5–8 never hold a plate in training, so nothing trained on 1–4 can
//! be expected to generalise there (SPEC §1.2); `random` puts the plates on any k of those cells,
//! from the episode seed. Both are kept as harder options.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::{Env, EpisodeClock, Layout, Reward, Step};

const SIDE: usize = 5;
const CELLS: usize = SIDE * SIDE;
const PILE: usize = 8;
const ACTIONS: [&str; 5] = ["up", "down", "left", "right", "stack"];
const STACK: usize = 4;
/// The gripper's start cell: row 0, column 0.
const START: usize = 0;
/// The fixed layout's ordering of the 24 non-start cells (row-major indices): variant k puts
/// plate k on the first, plate k−1 on the second, …, so the pile route of variant k+1 extends
/// that of variant k by one leg.
const FIXED_ORDER: [u8; CELLS - 1] = [
    13, 7, 21, 4, 17, 10, 23, 2, 16, 9, 19, 6, 24, 11, 3, 20, 14, 1, 22, 8, 18, 5, 12, 15,
];
const MAX_STEPS: u32 = 500;
/// The route cells P1…P8 = (0,1), (1,1), (1,2), (2,2), (2,3), (3,3), (3,4), (4,4) (row-major
/// indices): a staircase from the start, right and down in turn.
pub const ROUTE: [u8; PILE] = [1, 6, 7, 12, 13, 18, 19, 24];

#[derive(Clone, Debug)]
pub struct Stacking {
    k: usize,
    layout: Layout,
    /// Plate size on each cell, 0 for none.
    table: [u8; CELLS],
    /// Cells of the plates in stacking order (largest first) at the start of the episode.
    route: [u8; PILE],
    pile_len: usize,
    gripper: usize,
    clock: EpisodeClock,
    inv_k: f32,
}

/// Where a move from each cell leads (`None`: off the table), per movement action.
static NEXT: [[Option<u8>; 4]; CELLS] = {
    let mut t = [[None; 4]; CELLS];
    let mut c = 0;
    while c < CELLS {
        let (r, col) = (c / SIDE, c % SIDE);
        if r > 0 {
            t[c][0] = Some((c - SIDE) as u8);
        }
        if r + 1 < SIDE {
            t[c][1] = Some((c + SIDE) as u8);
        }
        if col > 0 {
            t[c][2] = Some((c - 1) as u8);
        }
        if col + 1 < SIDE {
            t[c][3] = Some((c + 1) as u8);
        }
        c += 1;
    }
    t
};

impl Stacking {
    pub const MAX_PLATES: usize = PILE;
    pub const OBS_DIM: usize = CELLS + PILE + 2;

    /// `k` plates (1 ≤ k ≤ 8, checked by the spec parser) placed by `layout`.
    pub fn new(k: usize, layout: Layout) -> Self {
        assert!((1..=PILE).contains(&k), "stacking has 1 to 8 plates");
        assert!(
            !matches!(layout, Layout::Trail | Layout::TrailNested),
            "trail layouts are Hiking's"
        );
        let mut env = Self {
            k,
            layout,
            table: [0; CELLS],
            route: [0; PILE],
            pile_len: 0,
            gripper: START,
            clock: EpisodeClock::new(MAX_STEPS),
            inv_k: 1.0 / k as f32,
        };
        env.restart(0);
        env
    }

    fn restart(&mut self, seed: u64) {
        // The plate cells in stacking order (largest first), without allocating.
        let mut order = [0u8; PILE];
        match self.layout {
            Layout::Fixed => order.copy_from_slice(&FIXED_ORDER[..PILE]),
            Layout::Random => {
                let mut cells = FIXED_ORDER;
                cells.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
                order.copy_from_slice(&cells[..PILE]);
            }
            Layout::RouteNested => order = ROUTE,
            Layout::Route => {
                let mut slots = [0u8, 1, 2, 3, 4, 5, 6, 7];
                let (chosen, _) = slots.partial_shuffle(&mut ChaCha8Rng::seed_from_u64(seed), self.k);
                // Largest first along the route.
                chosen.sort_unstable();
                for (o, &slot) in order.iter_mut().zip(chosen.iter()) {
                    *o = ROUTE[slot as usize];
                }
            }
            Layout::Trail | Layout::TrailNested => unreachable!("checked in Stacking::new"),
        }
        self.table = [0; CELLS];
        self.route = [0; PILE];
        for (i, &cell) in order[..self.k].iter().enumerate() {
            self.table[cell as usize] = (self.k - i) as u8;
            self.route[i] = cell;
        }
        self.pile_len = 0;
        self.gripper = START;
        self.clock.restart();
    }

    /// Where this variant puts its plates.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The gripper's (row, column).
    pub fn gripper(&self) -> (usize, usize) {
        (self.gripper / SIDE, self.gripper % SIDE)
    }

    /// Plates on the pile, bottom first.
    pub fn pile(&self) -> Vec<usize> {
        (0..self.pile_len).map(|i| self.k - i).collect()
    }

    /// Plate size on each table cell (row-major), 0 for none.
    pub fn table(&self) -> [u8; CELLS] {
        self.table
    }

    /// The plate that must be stacked next (the largest still on the table).
    fn next_plate(&self) -> u8 {
        (self.k - self.pile_len) as u8
    }

    fn write_gripper(&self, obs: &mut [f32]) {
        obs[CELLS + PILE] = (self.gripper / SIDE) as f32 * 0.25;
        obs[CELLS + PILE + 1] = (self.gripper % SIDE) as f32 * 0.25;
    }
}

impl Env for Stacking {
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
        let cells = (0..CELLS).map(|c| format!("cell_{}_{}", c / SIDE, c % SIDE));
        let pile = (0..PILE).map(|i| format!("pile_{i}"));
        cells
            .chain(pile)
            .chain(["gripper_row".into(), "gripper_col".into()])
            .collect()
    }
    fn obs_bounds(&self) -> Vec<(f32, f32)> {
        vec![(0.0, 1.0); Self::OBS_DIM]
    }
    fn max_episode_steps(&self) -> u32 {
        self.clock.max_steps()
    }
    fn elapsed_steps(&self) -> u32 {
        self.clock.elapsed()
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        self.restart(seed);
        self.write_obs(obs);
    }
    #[inline]
    fn step(&mut self, action: usize, obs: &mut [f32]) -> Step {
        if action == STACK {
            let plate = self.table[self.gripper];
            if plate == 0 || plate != self.next_plate() {
                return self.clock.invalid();
            }
            self.table[self.gripper] = 0;
            obs[self.gripper] = 0.0;
            obs[CELLS + self.pile_len] = plate as f32 * self.inv_k;
            self.pile_len += 1;
            // Sub-goals: the pile first reaching heights 2 … k−1; the pile only grows, so
            // each fires exactly once.
            return if self.pile_len == self.k {
                self.clock.moved(Reward::COMPLETION, true)
            } else if self.pile_len >= 2 {
                self.clock.moved(Reward::SUBGOAL, false)
            } else {
                self.clock.moved(0.0, false)
            };
        }
        match NEXT.get(self.gripper).and_then(|n| n.get(action)).copied().flatten() {
            Some(next) => {
                self.gripper = next as usize;
                self.write_gripper(obs);
                self.clock.moved(0.0, false)
            }
            None => self.clock.invalid(),
        }
    }
    fn write_obs(&self, obs: &mut [f32]) {
        for (o, &p) in obs[..CELLS].iter_mut().zip(&self.table) {
            *o = p as f32 * self.inv_k;
        }
        for (i, o) in obs[CELLS..CELLS + PILE].iter_mut().enumerate() {
            *o = if i < self.pile_len {
                (self.k - i) as f32 * self.inv_k
            } else {
                0.0
            };
        }
        self.write_gripper(obs);
    }
    fn optimal_steps(&self) -> Option<u32> {
        self.solve().map(|plan| plan.len() as u32)
    }
    /// The pile order is forced, so the optimum walks the Manhattan legs between the plates in
    /// descending size and stacks each: on the route layouts along the route (right and down in
    /// turn, so one program can follow the plans of every variant), elsewhere rows first.
    fn solve(&self) -> Option<Vec<usize>> {
        let mut plan = Vec::new();
        let mut at = START;
        let on_route = matches!(self.layout, Layout::Route | Layout::RouteNested);
        for &cell in &self.route[..self.k] {
            let cell = cell as usize;
            if on_route {
                // P(i+1) follows P(i) by one step: right from an even row+col, down from an odd.
                while at != cell {
                    let right = (at / SIDE + at % SIDE).is_multiple_of(2);
                    plan.push(if right { 3 } else { 1 });
                    at += if right { 1 } else { SIDE };
                }
            } else {
                let (r0, c0, r1, c1) = (at / SIDE, at % SIDE, cell / SIDE, cell % SIDE);
                plan.extend(std::iter::repeat_n(if r1 > r0 { 1 } else { 0 }, r0.abs_diff(r1)));
                plan.extend(std::iter::repeat_n(if c1 > c0 { 3 } else { 2 }, c0.abs_diff(c1)));
            }
            plan.push(STACK);
            at = cell;
        }
        Some(plan)
    }
    fn scene(&self) -> super::Scene {
        let cells = self
            .table
            .iter()
            .map(|&p| super::Cell {
                ground: super::Ground::Table,
                item: (p > 0).then_some(p as usize),
            })
            .collect();
        super::Scene::Grid {
            rows: SIDE,
            cols: SIDE,
            cells,
            agent: self.gripper,
            pile: Some((self.pile(), self.k)),
        }
    }
    fn render(&self) -> String {
        let mut s = String::new();
        for r in 0..SIDE {
            for c in 0..SIDE {
                let cell = r * SIDE + c;
                let plate = match self.table[cell] {
                    0 => ".".to_string(),
                    p => p.to_string(),
                };
                if cell == self.gripper {
                    s.push_str(&format!("[{plate}]"));
                } else {
                    s.push_str(&format!(" {plate} "));
                }
            }
            s.push('\n');
        }
        let pile: Vec<String> = self.pile().iter().map(|p| p.to_string()).collect();
        s.push_str(&format!("pile (bottom first): [{}]\n", pile.join(" ")));
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start(k: usize) -> (Stacking, Vec<f32>) {
        let mut env = Stacking::new(k, Layout::Fixed);
        let mut obs = vec![0.0; Stacking::OBS_DIM];
        env.reset(0, &mut obs);
        (env, obs)
    }

    #[test]
    fn fixed_order_is_a_permutation_of_non_start_cells() {
        let mut cells: Vec<u8> = FIXED_ORDER.to_vec();
        cells.sort();
        assert_eq!(cells, (1..CELLS as u8).collect::<Vec<_>>());
    }

    #[test]
    fn stacking2_start_observation_and_optimum() {
        let (env, obs) = start(2);
        // Plate 2 on cell 13 (row 2, col 3), plate 1 on cell 7 (row 1, col 2).
        let mut expect = vec![0.0; 35];
        expect[13] = 1.0;
        expect[7] = 0.5;
        assert_eq!(obs, expect);
        // (0,0) → (2,3): 5, stack, (2,3) → (1,2): 2, stack.
        assert_eq!(env.optimal_steps(), Some(9));
    }

    #[test]
    fn moves_stack_and_rewards() {
        let (mut env, mut obs) = start(3);
        for a in [1, 1, 3, 3, 3] {
            assert_eq!(env.step(a, &mut obs).reward, -1.0);
        }
        assert_eq!((obs[33], obs[34]), (0.5, 0.75));
        assert_eq!(env.step(STACK, &mut obs).reward, -1.0); // height 1: no bonus
        assert_eq!((obs[13], obs[25]), (0.0, 1.0));
        let before = obs.clone();
        assert_eq!(env.step(STACK, &mut obs).reward, -2.0, "empty cell");
        assert_eq!(obs, before);
        // Walk to plate 1 at cell 21 (row 4, col 1) first: stacking it now is the wrong plate.
        for a in [1, 1, 2, 2] {
            env.step(a, &mut obs);
        }
        let before = obs.clone();
        assert_eq!(env.step(STACK, &mut obs).reward, -2.0, "wrong plate");
        assert_eq!(obs, before);
        assert_eq!(env.step(1, &mut obs).reward, -2.0, "off the table");
        assert_eq!(obs, before);
        // Plate 2 at cell 7 (row 1, col 2).
        for a in [0, 0, 0, 3] {
            env.step(a, &mut obs);
        }
        assert_eq!(env.step(STACK, &mut obs).reward, 9.0, "height 2 sub-goal");
        for a in [1, 1, 1, 2] {
            env.step(a, &mut obs);
        }
        let s = env.step(STACK, &mut obs);
        assert_eq!(
            s,
            Step {
                reward: 99.0,
                terminated: true,
                truncated: false
            }
        );
        let third = 1.0f32 / 3.0;
        assert_eq!(&obs[25..28], &[3.0 * third, 2.0 * third, third]);
        assert_eq!(env.pile(), [3, 2, 1]);
    }

    #[test]
    fn truncates_at_500() {
        let (mut env, mut obs) = start(1);
        for i in 1..=500 {
            assert_eq!(env.step(0, &mut obs).truncated, i == 500);
        }
    }

    #[test]
    fn route_layouts_put_plates_on_route_cells_largest_first() {
        let mut obs = vec![0.0; Stacking::OBS_DIM];
        // Nested: plate k on P1 = (0,1), plate 1 on Pk; optimum = moves to Pk + k stacks.
        let mut env = Stacking::new(3, Layout::RouteNested);
        env.reset(5, &mut obs);
        let third = 1.0f32 / 3.0;
        assert_eq!((obs[1], obs[6], obs[7]), (3.0 * third, 2.0 * third, third));
        assert_eq!(obs.iter().filter(|&&x| x > 0.0).count(), 3);
        assert_eq!(env.optimal_steps(), Some(3 + 3));
        // Subsets: every seed puts the k plates on route cells, sizes falling along the route,
        // and the optimum is the route distance to the last plate plus k.
        let mut seen = std::collections::HashSet::new();
        for seed in 0..1000 {
            let mut env = Stacking::new(4, Layout::Route);
            env.reset(seed, &mut obs);
            let sizes: Vec<f32> = ROUTE.iter().map(|&c| obs[c as usize]).filter(|&x| x > 0.0).collect();
            assert_eq!(sizes, [1.0, 0.75, 0.5, 0.25], "seed {seed}");
            let last = ROUTE.iter().rposition(|&c| obs[c as usize] > 0.0).unwrap();
            assert_eq!(env.optimal_steps(), Some(last as u32 + 1 + 4));
            seen.insert(env.table());
        }
        assert_eq!(seen.len(), 70, "all 8-choose-4 subsets appear in 1000 seeds");
    }

    #[test]
    fn random_layouts_depend_on_seed_and_avoid_start() {
        let mut env = Stacking::new(8, Layout::Random);
        let mut obs = vec![0.0; 35];
        let mut seen = std::collections::HashSet::new();
        for seed in 0..20 {
            env.reset(seed, &mut obs);
            assert_eq!(obs[START], 0.0);
            assert_eq!(obs[..25].iter().filter(|&&x| x > 0.0).count(), 8);
            seen.insert(env.table());
        }
        assert!(seen.len() > 15);
    }
}
