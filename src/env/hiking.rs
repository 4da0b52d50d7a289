//! Hiking (SPEC §1.3): a character on a 10×10 map with water collects m stars.
//!
//! Layouts: `trail` (the default) puts the stars on a seeded m-subset of eight slots along one
//! shortest path of the built-in map, so the optimal tour follows the trail for every subset and
//! one program can play every variant; `trail-nested` uses the first m slots. `fixed` uses the
//! first m cells of one fixed ordering of reachable walkable cells, nested: optimal tours reorder
//! as m grows and the cells of stars 5–8 never hold a star in training, so nothing trained on 1–4
//! can be expected to generalise there (SPEC §1.3); `random` puts the stars on any m reachable
//! cells (up to 10), from the episode seed. Both are kept as harder options.

use std::collections::VecDeque;
use std::sync::{Arc, OnceLock};

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::{Env, EpisodeClock, Layout, Reward, Step};

const SIDE: usize = 10;
const CELLS: usize = SIDE * SIDE;
const ACTIONS: [&str; 4] = ["up", "down", "left", "right"];
const MAX_STEPS: u32 = 500;
const BLOCKED: u8 = u8::MAX;
const CHARACTER: f32 = 0.5;
const STAR: f32 = 1.0;

/// The built-in map: a river runs down from the top and turns west across row 4, crossed by two
/// rock bridges; a lake lies in the south. `.` green ground, `#` grey rock path, `~` water,
/// `S` the start, digits `0`–`9` the fixed star cells in their order (on green ground).
pub const BUILTIN_MAP: &str = "\
S..#...~..
.1.#...~.6
...#####..
..0..3.~.#
~~#~~~~~.#
..#.....##
.7#~~~~..#
..#~~~~2.#
.4#~~~.8.#
..#####.95
";

/// The trail of the built-in map, start to end: (0,0)→(0,2), down column 2 over the (4,2)
/// bridge to (5,2), along row 5 to (5,7), then (6,7), (6,8), down to (8,8), (9,8), (9,9). It is a
/// shortest path (18 steps, the Manhattan distance), so every stretch of it is one too.
pub const TRAIL: [u8; 19] = [0, 1, 2, 12, 22, 32, 42, 52, 53, 54, 55, 56, 57, 67, 68, 78, 88, 98, 99];
/// The trail's eight star slots (0,1), (1,2), (3,2), (5,4), (5,7), (6,8), (8,8), (9,9), in trail
/// order: the nested optima are 1, 3, 5, 9, 12, 14, 16, 18 steps.
pub const TRAIL_SLOTS: [u8; 8] = [1, 12, 32, 54, 57, 68, 88, 99];

/// A map: the terrain of every cell, the start, the fixed star ordering and the moves.
#[derive(Debug)]
pub struct HikingMap {
    /// Observation value of each cell's ground: water −1, green 0, grey 0.25.
    ground: [f32; CELLS],
    start: u8,
    /// Star cells of the fixed layout, in order.
    fixed_stars: Vec<u8>,
    /// Walkable cells reachable from the start, other than the start (random layouts).
    reachable: Vec<u8>,
    /// Where each movement leads from each cell, `BLOCKED` when off the map or into water.
    next: [[u8; 4]; CELLS],
}

/// A map text that cannot be used, with the reason.
#[derive(Debug, thiserror::Error)]
#[error("invalid hiking map: {0}")]
pub struct MapError(String);

impl HikingMap {
    /// Parse a 10×10 map in the format of [`BUILTIN_MAP`].
    pub fn parse(text: &str) -> Result<HikingMap, MapError> {
        let rows: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        if rows.len() != SIDE || rows.iter().any(|r| r.chars().count() != SIDE) {
            return Err(MapError(format!("need {SIDE} rows of {SIDE} characters")));
        }
        let mut ground = [0.0; CELLS];
        let mut slots = [None; 10];
        let mut start = None;
        for (cell, ch) in rows.iter().flat_map(|r| r.chars()).enumerate() {
            ground[cell] = match ch {
                '~' => -1.0,
                '#' => 0.25,
                '.' | 'S' | '0'..='9' => 0.0,
                other => return Err(MapError(format!("unknown character '{other}'"))),
            };
            if ch == 'S' {
                start = Some(cell as u8);
            }
            if let Some(d) = ch.to_digit(10) {
                slots[d as usize] = Some(cell as u8);
            }
        }
        let start = start.ok_or_else(|| MapError("no start 'S'".into()))?;
        let fixed_stars: Vec<u8> = slots.iter().map_while(|s| *s).collect();
        if fixed_stars.len() != slots.iter().flatten().count() {
            return Err(MapError("star digits must be 0, 1, 2, … without gaps".into()));
        }
        let mut next = [[BLOCKED; 4]; CELLS];
        for (c, moves) in next.iter_mut().enumerate() {
            let (r, col) = (c / SIDE, c % SIDE);
            let targets = [
                (r > 0).then(|| c - SIDE),
                (r + 1 < SIDE).then(|| c + SIDE),
                (col > 0).then(|| c - 1),
                (col + 1 < SIDE).then(|| c + 1),
            ];
            for (m, t) in moves.iter_mut().zip(targets) {
                if let Some(t) = t.filter(|&t| ground[t] >= 0.0) {
                    *m = t as u8;
                }
            }
        }
        let mut map = HikingMap {
            ground,
            start,
            fixed_stars,
            reachable: Vec::new(),
            next,
        };
        let dist = map.distances(start as usize);
        map.reachable = (0..CELLS as u8)
            .filter(|&c| c != start && dist[c as usize] != u32::MAX)
            .collect();
        if let Some(&c) = map.fixed_stars.iter().find(|&&c| dist[c as usize] == u32::MAX) {
            return Err(MapError(format!(
                "star at row {}, column {} cannot be reached",
                c as usize / SIDE,
                c as usize % SIDE
            )));
        }
        Ok(map)
    }

    /// The built-in map, parsed once.
    pub fn builtin() -> Arc<HikingMap> {
        static MAP: OnceLock<Arc<HikingMap>> = OnceLock::new();
        MAP.get_or_init(|| Arc::new(HikingMap::parse(BUILTIN_MAP).expect("the built-in map is valid")))
            .clone()
    }

    /// Number of stars the fixed layout can place.
    pub fn fixed_star_count(&self) -> usize {
        self.fixed_stars.len()
    }

    /// The observation value of a cell's ground: water −1, green 0, grey 0.25.
    pub fn ground(&self, cell: usize) -> f32 {
        self.ground[cell]
    }

    /// Whether a cell is walkable ground.
    pub fn walkable(&self, cell: usize) -> bool {
        self.ground[cell] >= 0.0
    }

    /// Walkable cells reachable from the start (start excluded).
    pub fn reachable(&self) -> &[u8] {
        &self.reachable
    }

    /// BFS distance from `from` to every cell (`u32::MAX`: unreachable).
    pub fn distances(&self, from: usize) -> Vec<u32> {
        self.bfs(from).0
    }

    /// BFS from `from`: distances and, for each reached cell, the action that entered it.
    fn bfs(&self, from: usize) -> (Vec<u32>, Vec<u8>) {
        let mut dist = vec![u32::MAX; CELLS];
        let mut via = vec![BLOCKED; CELLS];
        let mut queue = VecDeque::from([from]);
        dist[from] = 0;
        while let Some(c) = queue.pop_front() {
            for (a, &t) in self.next[c].iter().enumerate() {
                if t != BLOCKED && dist[t as usize] == u32::MAX {
                    dist[t as usize] = dist[c] + 1;
                    via[t as usize] = a as u8;
                    queue.push_back(t as usize);
                }
            }
        }
        (dist, via)
    }

    /// Actions of a shortest path between two cells.
    fn path(&self, from: usize, to: usize) -> Vec<usize> {
        let (_, via) = self.bfs(from);
        let mut actions = Vec::new();
        let mut at = to;
        while at != from {
            let a = via[at] as usize;
            actions.push(a);
            // Step back against action a: up↔down, left↔right.
            at = self.next[at][a ^ 1] as usize;
        }
        actions.reverse();
        actions
    }
}

#[derive(Clone, Debug)]
pub struct Hiking {
    map: Arc<HikingMap>,
    m: usize,
    layout: Layout,
    pos: u8,
    /// Star cells of this episode, in layout order.
    stars: Vec<u8>,
    /// Bit c set: a star still lies on cell c.
    remaining: u128,
    clock: EpisodeClock,
    /// Scratch copy of the reachable cells, shuffled by random layouts without allocating.
    candidates: Vec<u8>,
}

impl Hiking {
    pub const MAX_STARS: usize = 10;
    pub const OBS_DIM: usize = CELLS;
    /// Stars the trail layouts can place.
    pub const TRAIL_SLOTS: usize = TRAIL_SLOTS.len();

    /// `m` stars (1 ≤ m ≤ 10, ≤ 8 on the trail; checked by the spec parser) on the built-in map.
    pub fn new(m: usize, layout: Layout) -> Self {
        Self::with_map(HikingMap::builtin(), m, layout)
    }

    /// `m` stars on a given map (the trail layouts are defined on the built-in map).
    pub fn with_map(map: Arc<HikingMap>, m: usize, layout: Layout) -> Self {
        let most = match layout {
            Layout::Fixed => map.fixed_star_count(),
            Layout::Trail | Layout::TrailNested => Self::TRAIL_SLOTS,
            Layout::Random => Self::MAX_STARS,
            Layout::Route | Layout::RouteNested => panic!("route layouts are Stacking's"),
        };
        assert!((1..=most).contains(&m), "hiking has 1 to {most} stars in this layout");
        let mut env = Self {
            pos: map.start,
            candidates: map.reachable.clone(),
            map,
            m,
            layout,
            stars: Vec::with_capacity(m),
            remaining: 0,
            clock: EpisodeClock::new(MAX_STEPS),
        };
        env.restart(0);
        env
    }

    fn restart(&mut self, seed: u64) {
        self.stars.clear();
        match self.layout {
            Layout::Fixed => self.stars.extend_from_slice(&self.map.fixed_stars[..self.m]),
            Layout::Random => {
                self.candidates.copy_from_slice(&self.map.reachable);
                let (chosen, _) = self
                    .candidates
                    .partial_shuffle(&mut ChaCha8Rng::seed_from_u64(seed), self.m);
                self.stars.extend_from_slice(chosen);
            }
            Layout::TrailNested => self.stars.extend_from_slice(&TRAIL_SLOTS[..self.m]),
            Layout::Trail => {
                let mut slots = TRAIL_SLOTS;
                let (chosen, _) = slots.partial_shuffle(&mut ChaCha8Rng::seed_from_u64(seed), self.m);
                // In trail order, the order they are collected in.
                chosen.sort_unstable();
                self.stars.extend_from_slice(chosen);
            }
            Layout::Route | Layout::RouteNested => unreachable!("checked in Hiking::with_map"),
        }
        self.remaining = self.stars.iter().fold(0, |m, &c| m | 1u128 << c);
        self.pos = self.map.start;
        self.clock.restart();
    }

    /// Where this variant puts its stars.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The character's (row, column).
    pub fn position(&self) -> (usize, usize) {
        (self.pos as usize / SIDE, self.pos as usize % SIDE)
    }

    /// Stars not yet collected.
    pub fn stars_left(&self) -> usize {
        self.remaining.count_ones() as usize
    }

    pub fn map(&self) -> &HikingMap {
        &self.map
    }
}

impl Env for Hiking {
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
        (0..CELLS).map(|c| format!("cell_{}_{}", c / SIDE, c % SIDE)).collect()
    }
    fn obs_bounds(&self) -> Vec<(f32, f32)> {
        vec![(-1.0, 1.0); CELLS]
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
        let next = match self.map.next[self.pos as usize].get(action) {
            Some(&t) if t != BLOCKED => t,
            _ => return self.clock.invalid(),
        };
        // The cell left behind shows its ground: a star there was collected on arrival.
        obs[self.pos as usize] = self.map.ground[self.pos as usize];
        self.pos = next;
        obs[next as usize] = CHARACTER;
        let bit = 1u128 << next;
        if self.remaining & bit == 0 {
            return self.clock.moved(0.0, false);
        }
        self.remaining &= !bit;
        if self.remaining == 0 {
            self.clock.moved(Reward::COMPLETION, true)
        } else {
            self.clock.moved(Reward::SUBGOAL, false)
        }
    }
    fn write_obs(&self, obs: &mut [f32]) {
        obs[..CELLS].copy_from_slice(&self.map.ground);
        for (c, o) in obs[..CELLS].iter_mut().enumerate() {
            if self.remaining >> c & 1 == 1 {
                *o = STAR;
            }
        }
        obs[self.pos as usize] = CHARACTER;
    }
    fn optimal_steps(&self) -> Option<u32> {
        Some(self.shortest_tour().0)
    }
    /// On the trail layouts the trail itself to the last star (the optimal tour follows it, and
    /// one program can follow the plans of every variant); elsewhere shortest paths between the
    /// stars in the order of the shortest tour.
    fn solve(&self) -> Option<Vec<usize>> {
        if matches!(self.layout, Layout::Trail | Layout::TrailNested) {
            let last = self
                .stars
                .iter()
                .filter_map(|s| TRAIL.iter().position(|t| t == s))
                .max()?;
            let plan = TRAIL[..=last]
                .windows(2)
                .map(|w| if w[1] == w[0] + 1 { 3 } else { 1 })
                .collect();
            return Some(plan);
        }
        let (_, order) = self.shortest_tour();
        let mut at = self.map.start as usize;
        let mut plan = Vec::new();
        for star in order {
            let cell = self.stars[star] as usize;
            plan.extend(self.map.path(at, cell));
            at = cell;
        }
        Some(plan)
    }
    fn scene(&self) -> super::Scene {
        use super::Ground;
        let cells = (0..CELLS)
            .map(|c| super::Cell {
                ground: match self.map.ground[c] {
                    g if g < 0.0 => Ground::Water,
                    g if g > 0.0 => Ground::Grey,
                    _ => Ground::Green,
                },
                item: (self.remaining >> c & 1 == 1).then_some(0),
            })
            .collect();
        super::Scene::Grid {
            rows: SIDE,
            cols: SIDE,
            cells,
            agent: self.pos as usize,
            pile: None,
        }
    }
    fn render(&self) -> String {
        let mut s = String::with_capacity(CELLS * 2 + SIDE);
        for c in 0..CELLS {
            let ch = if c == self.pos as usize {
                '@'
            } else if self.remaining >> c & 1 == 1 {
                '*'
            } else {
                match self.map.ground[c] {
                    g if g < 0.0 => '~',
                    g if g > 0.0 => '#',
                    _ => '.',
                }
            };
            s.push(ch);
            s.push(if c % SIDE == SIDE - 1 { '\n' } else { ' ' });
        }
        s
    }
}

impl Hiking {
    /// Exact shortest open tour from the start through all of this episode's stars: BFS
    /// distances between the points, then Held–Karp over subsets of stars. Returns the length
    /// and the visiting order (indices into `stars`).
    fn shortest_tour(&self) -> (u32, Vec<usize>) {
        let m = self.stars.len();
        let from_start = self.map.distances(self.map.start as usize);
        let between: Vec<Vec<u32>> = self.stars.iter().map(|&s| self.map.distances(s as usize)).collect();
        let d = |i: usize, j: usize| between[i][self.stars[j] as usize];
        let full = (1usize << m) - 1;
        // best[mask][j]: shortest walk from the start visiting the stars in `mask`, ending at j.
        let mut best = vec![vec![u32::MAX; m]; full + 1];
        let mut prev = vec![vec![usize::MAX; m]; full + 1];
        for j in 0..m {
            best[1 << j][j] = from_start[self.stars[j] as usize];
        }
        for mask in 1..=full {
            for j in (0..m).filter(|&j| mask >> j & 1 == 1) {
                let here = best[mask][j];
                if here == u32::MAX {
                    continue;
                }
                for k in (0..m).filter(|&k| mask >> k & 1 == 0) {
                    let cand = here + d(j, k);
                    let next = mask | 1 << k;
                    if cand < best[next][k] {
                        best[next][k] = cand;
                        prev[next][k] = j;
                    }
                }
            }
        }
        let (mut end, &len) = best[full]
            .iter()
            .enumerate()
            .min_by_key(|&(_, v)| *v)
            .expect("at least one star");
        let mut order = Vec::with_capacity(m);
        let mut mask = full;
        while end != usize::MAX {
            order.push(end);
            let p = prev[mask][end];
            mask &= !(1 << end);
            end = p;
        }
        order.reverse();
        (len, order)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start(m: usize) -> (Hiking, Vec<f32>) {
        let mut env = Hiking::new(m, Layout::Fixed);
        let mut obs = vec![0.0; CELLS];
        env.reset(0, &mut obs);
        (env, obs)
    }

    #[test]
    fn builtin_map_every_walkable_cell_is_reachable() {
        let map = HikingMap::builtin();
        let walkable = (0..CELLS).filter(|&c| map.walkable(c)).count();
        assert_eq!(map.reachable().len() + 1, walkable);
        assert_eq!(map.fixed_star_count(), 10);
        // A river and a lake: plenty of water, and ground on both sides of it.
        assert!(
            (20..40).contains(&(CELLS - walkable)),
            "{} water cells",
            CELLS - walkable
        );
    }

    #[test]
    fn observation_encoding() {
        let (_, obs) = start(2);
        assert_eq!(obs[0], 0.5, "character at the start");
        assert_eq!(obs[3], 0.25, "grey path");
        assert_eq!(obs[7], -1.0, "river");
        assert_eq!(obs[1], 0.0, "green");
        assert_eq!((obs[32], obs[11], obs[35]), (1.0, 1.0, 0.0), "stars 0 and 1 only");
    }

    #[test]
    fn moves_water_and_stars() {
        let (mut env, mut obs) = start(2);
        let before = obs.clone();
        assert_eq!(env.step(0, &mut obs).reward, -2.0, "off the map");
        assert_eq!(env.step(2, &mut obs).reward, -2.0, "off the map");
        assert_eq!(obs, before);
        // Star 1 at (1,1): down, right.
        assert_eq!(env.step(1, &mut obs).reward, -1.0);
        assert_eq!((obs[0], obs[10]), (0.0, 0.5));
        assert_eq!(env.step(3, &mut obs).reward, 9.0);
        assert_eq!(env.stars_left(), 1);
        // Back and forth over the collected cell: no second bonus.
        assert_eq!(env.step(2, &mut obs).reward, -1.0);
        assert_eq!(env.step(3, &mut obs).reward, -1.0);
        // Star 0 at (3,2): down, down, right.
        env.step(1, &mut obs);
        env.step(1, &mut obs);
        assert_eq!(
            env.step(3, &mut obs),
            Step {
                reward: 99.0,
                terminated: true,
                truncated: false
            }
        );
        assert_eq!(obs, env.observation());
    }

    #[test]
    fn water_blocks() {
        let (mut env, mut obs) = start(1);
        // (3,0) → down is (4,0): water.
        for a in [1, 1, 1] {
            env.step(a, &mut obs);
        }
        assert_eq!(env.position(), (3, 0));
        let before = obs.clone();
        assert_eq!(env.step(1, &mut obs).reward, -2.0);
        assert_eq!(obs, before);
    }

    #[test]
    fn trail_is_a_walkable_shortest_path_through_the_slots() {
        let map = HikingMap::builtin();
        let from_start = map.distances(0);
        for (i, pair) in TRAIL.windows(2).enumerate() {
            let (a, b) = (pair[0] as usize, pair[1] as usize);
            assert!(map.walkable(b), "trail cell {b}");
            assert!(b == a + 1 || b == a + SIDE, "trail steps right or down ({a} → {b})");
            assert_eq!(from_start[b], i as u32 + 1, "trail cell {b} is at its BFS distance");
        }
        let nested: Vec<u32> = (1..=8)
            .map(|m| {
                let mut env = Hiking::new(m, Layout::TrailNested);
                env.reset(3, &mut [0.0; CELLS]);
                env.optimal_steps().unwrap()
            })
            .collect();
        assert_eq!(nested, [1, 3, 5, 9, 12, 14, 16, 18]);
        // Subsets: the optimum is the trail position of the last star.
        for seed in 0..50 {
            let mut env = Hiking::new(3, Layout::Trail);
            let mut obs = [0.0; CELLS];
            env.reset(seed, &mut obs);
            let last = TRAIL_SLOTS.iter().rposition(|&c| obs[c as usize] == STAR).unwrap();
            let pos = TRAIL.iter().position(|&c| c == TRAIL_SLOTS[last]).unwrap();
            assert_eq!(env.optimal_steps(), Some(pos as u32), "seed {seed}");
            assert_eq!(obs.iter().filter(|&&x| x == STAR).count(), 3);
        }
    }

    #[test]
    fn map_errors_are_clear() {
        assert!(HikingMap::parse("S..").unwrap_err().to_string().contains("10 rows"));
        let walled = BUILTIN_MAP.replacen("S..#", "S~~#", 1).replacen(".1.#", "~1.#", 1);
        assert!(
            HikingMap::parse(&walled)
                .unwrap_err()
                .to_string()
                .contains("cannot be reached")
        );
    }
}
