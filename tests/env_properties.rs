//! Property tests of every environment family and variant (SPEC §1): random action sequences
//! (mixed with prefixes of the exact solver's plan, so sub-goals and completions happen too),
//! checking after every step that
//!
//! * the state is legal and the full observation encodes it (per family, [`Rules`]);
//! * the step follows the family's rules: which actions are valid, what they change, and the
//!   reward, termination and truncation they earn;
//! * every observation feature lies within `obs_bounds()`;
//! * the observation updated incrementally by `step` equals `observation()` bit for bit;
//! * an invalid action (−2) leaves the observation bit-identical;
//! * `elapsed_steps` counts every step; done episodes are reset with a new seed.
//!
//! One generic driver ([`drive`]) runs any `E: Rules` (every family, and `AnyEnv` built from
//! spec strings).

use std::collections::HashSet;

use metaprl::env::{
    AnyEnv, CartPole, Env, EnvSpec, Goal, Hanoi, Hiking, Layout, ROUTE, Stacking, Step, TRAIL_SLOTS, episode_seed,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const HANOI_MOVES: [(usize, usize); 6] = [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)];
const GRID_REWARDS: [f32; 4] = [-1.0, -2.0, 9.0, 99.0];
const CARTPOLE_REWARDS: [f32; 1] = [1.0];

/// Family-specific legality and transition rules (SPEC §1.1–1.4). `size` is the variant number
/// (discs, plates, stars; 0 for CartPole).
trait Rules: Env {
    /// The rewards a step may earn.
    fn rewards(&self) -> &'static [f32];
    /// The start state of an episode is the one the spec describes.
    fn check_reset(&self, size: usize);
    /// The state is legal and `obs` (the full observation) encodes it.
    fn check_state(&self, size: usize, obs: &[f32]);
    /// The step from `before` to `self` by `action` follows the rules; `seen` holds the
    /// sub-goals already rewarded in this episode.
    fn check_step(&self, before: &Self, action: usize, step: &Step, size: usize, seen: &mut HashSet<u32>);
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

// ---------------------------------------------------------------------------------------------
// Hanoi

impl Rules for Hanoi {
    fn rewards(&self) -> &'static [f32] {
        &GRID_REWARDS
    }

    fn check_reset(&self, n: usize) {
        let tower: Vec<usize> = (1..=n).rev().collect();
        assert_eq!(
            self.pegs(),
            [tower, vec![], vec![]],
            "hanoi:{n} starts with every disc on A"
        );
    }

    fn check_state(&self, n: usize, obs: &[f32]) {
        let pegs = self.pegs();
        for (p, peg) in pegs.iter().enumerate() {
            assert!(
                peg.windows(2).all(|w| w[0] > w[1]),
                "peg {p} not strictly decreasing bottom→top: {pegs:?}"
            );
        }
        let mut all: Vec<usize> = pegs.iter().flatten().copied().collect();
        all.sort_unstable();
        assert_eq!(all, (1..=n).collect::<Vec<_>>(), "discs 1..={n} exactly once: {pegs:?}");
        // Encoding (SPEC §1.1): count/n, top/n, bottom/n; an empty peg reads 0, 2.0, 0.
        let nf = n as f32;
        for (p, peg) in pegs.iter().enumerate() {
            let expect = match (peg.first(), peg.last()) {
                (Some(&bottom), Some(&top)) => [peg.len() as f32 / nf, top as f32 / nf, bottom as f32 / nf],
                _ => [0.0, 2.0, 0.0],
            };
            for (f, (&got, want)) in obs[3 * p..3 * p + 3].iter().zip(expect).enumerate() {
                assert!(
                    (got - want).abs() <= 1e-6,
                    "peg {p} feature {f}: {got} != {want}, pegs {pegs:?}"
                );
            }
        }
    }

    fn check_step(&self, before: &Self, action: usize, step: &Step, n: usize, seen: &mut HashSet<u32>) {
        let (b, a) = (before.pegs(), self.pegs());
        let mv = HANOI_MOVES
            .get(action)
            .copied()
            .filter(|&(s, d)| match (b[s].last(), b[d].last()) {
                (Some(top), Some(onto)) => top < onto,
                (Some(_), None) => true,
                (None, _) => false,
            });
        let Some((s, d)) = mv else {
            assert_eq!(step.reward, -2.0, "hanoi:{n} action {action} on {b:?} is invalid");
            assert_eq!(a, b, "an invalid action changed the pegs");
            assert!(!step.terminated);
            return;
        };
        let mut expect = b.clone();
        let disc = expect[s].pop().expect("source has a disc");
        expect[d].push(disc);
        assert_eq!(a, expect, "hanoi:{n} action {action} from {b:?}");
        // Goal any: the tower on B or C; goal b: on B (SPEC §1.1).
        let any = self.goal() == Goal::Any;
        let complete = a[1].len() == n || (any && a[2].len() == n);
        let rest: Vec<usize> = (1..n).rev().collect();
        let alone = |p: usize| a[p] == [n];
        let subgoal = if n < 2 {
            None
        } else if any {
            if alone(0) && (a[1] == rest || a[2] == rest) {
                Some(0)
            } else if (alone(1) && a[2] == rest) || (alone(2) && a[1] == rest) {
                Some(1)
            } else {
                None
            }
        } else if a[2] == rest && alone(0) {
            Some(0)
        } else if a[2] == rest && alone(1) {
            Some(1)
        } else {
            None
        };
        let want = if complete {
            99.0
        } else if subgoal.is_some_and(|g| seen.insert(g)) {
            9.0
        } else {
            -1.0
        };
        assert_eq!(
            step.reward, want,
            "hanoi:{n} reward of action {action} from {b:?} to {a:?}"
        );
        assert_eq!(
            step.terminated, complete,
            "hanoi:{n} terminates exactly when every disc is on the goal peg(s)"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Stacking

impl Rules for Stacking {
    fn rewards(&self) -> &'static [f32] {
        &GRID_REWARDS
    }

    fn check_reset(&self, k: usize) {
        assert_eq!(self.gripper(), (0, 0), "the gripper starts at row 0, column 0");
        assert!(self.pile().is_empty(), "the pile starts empty");
        assert_eq!(self.table()[0], 0, "no plate on the start cell");
        assert_eq!(
            self.table().iter().filter(|&&p| p > 0).count(),
            k,
            "{k} plates on the table"
        );
        // Route layouts: the plates on route cells, largest first along the route; nested on
        // the first k route cells (SPEC §1.2).
        let on_route: Vec<u8> = ROUTE
            .iter()
            .map(|&c| self.table()[c as usize])
            .filter(|&p| p > 0)
            .collect();
        match self.layout() {
            Layout::Route => assert_eq!(on_route, (1..=k as u8).rev().collect::<Vec<_>>()),
            Layout::RouteNested => {
                let want: Vec<u8> = ROUTE
                    .iter()
                    .enumerate()
                    .map(|(i, _)| (k as u8).saturating_sub(i as u8))
                    .collect();
                assert_eq!(ROUTE.map(|c| self.table()[c as usize]).to_vec(), want);
            }
            _ => {}
        }
    }

    fn check_state(&self, k: usize, obs: &[f32]) {
        let (table, pile) = (self.table(), self.pile());
        let mut all: Vec<usize> = table
            .iter()
            .filter(|&&p| p > 0)
            .map(|&p| p as usize)
            .chain(pile.iter().copied())
            .collect();
        all.sort_unstable();
        assert_eq!(
            all,
            (1..=k).collect::<Vec<_>>(),
            "plates 1..={k} once each: table {table:?}, pile {pile:?}"
        );
        let descending: Vec<usize> = (1..=k).rev().take(pile.len()).collect();
        assert_eq!(
            pile, descending,
            "the pile holds the largest plates in descending order"
        );
        let (r, c) = self.gripper();
        assert!(r < 5 && c < 5, "gripper off the table: {:?}", (r, c));
        // Encoding (SPEC §1.2): 25 cells size/k, 8 pile slots size/k, gripper row/4, col/4.
        let kf = k as f32;
        let mut expect: Vec<f32> = table.iter().map(|&p| p as f32 / kf).collect();
        expect.extend((0..8).map(|i| pile.get(i).map_or(0.0, |&p| p as f32 / kf)));
        expect.extend([r as f32 / 4.0, c as f32 / 4.0]);
        assert_eq!(obs.len(), 35);
        for (i, (&got, &want)) in obs.iter().zip(&expect).enumerate() {
            assert!((got - want).abs() <= 1e-6, "stacking:{k} feature {i}: {got} != {want}");
        }
    }

    fn check_step(&self, before: &Self, action: usize, step: &Step, k: usize, _seen: &mut HashSet<u32>) {
        let (r, c) = before.gripper();
        let (bt, bp) = (before.table(), before.pile());
        let moved = match action {
            0 => (r > 0).then(|| (r - 1, c)),
            1 => (r < 4).then_some((r + 1, c)),
            2 => (c > 0).then(|| (r, c - 1)),
            3 => (c < 4).then_some((r, c + 1)),
            _ => None,
        };
        let plate = bt[r * 5 + c] as usize;
        let stack_ok = action == 4 && plate != 0 && plate == k - bp.len();
        if let Some(to) = moved {
            assert_eq!(self.gripper(), to, "stacking:{k} action {action} from {:?}", (r, c));
            assert_eq!((self.table(), self.pile()), (bt, bp), "a move changed the plates");
            assert_eq!(step.reward, -1.0);
            assert!(!step.terminated);
        } else if stack_ok {
            let mut table = bt;
            table[r * 5 + c] = 0;
            let mut pile = bp.clone();
            pile.push(plate);
            assert_eq!(
                (self.table(), self.pile()),
                (table, pile.clone()),
                "stacking:{k} stack at {:?}",
                (r, c)
            );
            assert_eq!(self.gripper(), (r, c));
            let want = if pile.len() == k {
                99.0
            } else if pile.len() >= 2 {
                9.0
            } else {
                -1.0
            };
            assert_eq!(step.reward, want, "stacking:{k} reward for pile height {}", pile.len());
            assert_eq!(step.terminated, pile.len() == k);
        } else {
            assert_eq!(
                step.reward,
                -2.0,
                "stacking:{k} action {action} at {:?} (plate {plate}, pile {bp:?})",
                (r, c)
            );
            assert_eq!(
                (self.table(), self.pile(), self.gripper()),
                (bt, bp, (r, c)),
                "an invalid action changed the state"
            );
            assert!(!step.terminated);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Hiking

impl Rules for Hiking {
    fn rewards(&self) -> &'static [f32] {
        &GRID_REWARDS
    }

    fn check_reset(&self, m: usize) {
        assert_eq!(self.position(), (0, 0), "the character starts at row 0, column 0");
        assert_eq!(self.stars_left(), m, "hiking:{m} starts with {m} stars");
        // Trail layouts: the stars on trail slots; nested on the first m (SPEC §1.3).
        let obs = self.observation();
        let stars: Vec<u8> = (0..100u8).filter(|&c| obs[c as usize] == 1.0).collect();
        match self.layout() {
            Layout::Trail => assert!(stars.iter().all(|c| TRAIL_SLOTS.contains(c)), "{stars:?}"),
            Layout::TrailNested => assert_eq!(stars, TRAIL_SLOTS[..m]),
            _ => {}
        }
    }

    fn check_state(&self, m: usize, obs: &[f32]) {
        let (r, c) = self.position();
        let pos = r * 10 + c;
        let map = self.map();
        assert!(
            r < 10 && c < 10 && map.walkable(pos),
            "character on a non-walkable cell {:?}",
            (r, c)
        );
        assert!(self.stars_left() <= m);
        // Encoding (SPEC §1.3): character 0.5, star 1.0 (on walkable ground), water −1,
        // green 0, grey 0.25.
        assert_eq!(obs.len(), 100);
        let mut stars = 0;
        for (cell, &v) in obs.iter().enumerate() {
            if cell == pos {
                assert_eq!(v, 0.5, "the character's cell");
            } else if v == 1.0 {
                assert!(map.walkable(cell), "a star on water at cell {cell}");
                stars += 1;
            } else if map.walkable(cell) {
                assert!(v == 0.0 || v == 0.25, "walkable cell {cell} reads {v}");
            } else {
                assert_eq!(v, -1.0, "water cell {cell}");
            }
        }
        assert_eq!(stars, self.stars_left(), "stars shown vs stars_left()");
    }

    fn check_step(&self, before: &Self, action: usize, step: &Step, m: usize, seen: &mut HashSet<u32>) {
        let (r, c) = before.position();
        let target = match action {
            0 => (r > 0).then(|| (r - 1, c)),
            1 => (r < 9).then_some((r + 1, c)),
            2 => (c > 0).then(|| (r, c - 1)),
            3 => (c < 9).then_some((r, c + 1)),
            _ => None,
        }
        .filter(|&(r, c)| before.map().walkable(r * 10 + c));
        assert!(self.stars_left() <= before.stars_left(), "stars_left increased");
        let Some(to) = target else {
            assert_eq!(
                step.reward,
                -2.0,
                "hiking:{m} action {action} at {:?} is invalid",
                (r, c)
            );
            assert_eq!((self.position(), self.stars_left()), ((r, c), before.stars_left()));
            assert!(!step.terminated);
            return;
        };
        assert_eq!(self.position(), to, "hiking:{m} action {action} from {:?}", (r, c));
        let cell = to.0 * 10 + to.1;
        let star = before.observation()[cell] == 1.0;
        assert_eq!(
            self.stars_left(),
            before.stars_left() - star as usize,
            "a star is collected by stepping on it"
        );
        if star {
            assert!(seen.insert(cell as u32), "star at cell {cell} collected twice");
        }
        let want = match (star, self.stars_left()) {
            (true, 0) => 99.0,
            (true, _) => 9.0,
            (false, _) => -1.0,
        };
        assert_eq!(
            step.reward,
            want,
            "hiking:{m} reward of action {action} from {:?}",
            (r, c)
        );
        assert_eq!(step.terminated, self.stars_left() == 0);
    }
}

// ---------------------------------------------------------------------------------------------
// CartPole

impl Rules for CartPole {
    fn rewards(&self) -> &'static [f32] {
        &CARTPOLE_REWARDS
    }

    fn check_reset(&self, _size: usize) {
        let s = self.state();
        assert!(
            s.iter().all(|v| (-0.05..0.05).contains(v)),
            "start state uniform in [-0.05, 0.05): {s:?}"
        );
    }

    fn check_state(&self, _size: usize, obs: &[f32]) {
        let s = self.state();
        assert!(s.iter().all(|v| v.is_finite()), "{s:?}");
        for (i, (&o, v)) in obs.iter().zip(s).enumerate() {
            assert_eq!(
                o.to_bits(),
                (v as f32).to_bits(),
                "observation {i} is the f32 cast of the state"
            );
        }
    }

    fn check_step(&self, _before: &Self, _action: usize, step: &Step, _size: usize, _seen: &mut HashSet<u32>) {
        let [x, _, theta, _] = self.state();
        let limit = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
        assert_eq!(
            step.terminated,
            x.abs() > 2.4 || theta.abs() > limit,
            "termination at x {x}, theta {theta}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// AnyEnv: dispatch to the family.

impl Rules for AnyEnv {
    fn rewards(&self) -> &'static [f32] {
        match self {
            AnyEnv::Hanoi(e) => e.rewards(),
            AnyEnv::Stacking(e) => e.rewards(),
            AnyEnv::Hiking(e) => e.rewards(),
            AnyEnv::CartPole(e) => e.rewards(),
            AnyEnv::Mixture(_) | AnyEnv::PreviousAction(_) => unreachable!("the properties are checked per variant"),
        }
    }
    fn check_reset(&self, size: usize) {
        match self {
            AnyEnv::Hanoi(e) => e.check_reset(size),
            AnyEnv::Stacking(e) => e.check_reset(size),
            AnyEnv::Hiking(e) => e.check_reset(size),
            AnyEnv::CartPole(e) => e.check_reset(size),
            AnyEnv::Mixture(_) | AnyEnv::PreviousAction(_) => unreachable!("the properties are checked per variant"),
        }
    }
    fn check_state(&self, size: usize, obs: &[f32]) {
        match self {
            AnyEnv::Hanoi(e) => e.check_state(size, obs),
            AnyEnv::Stacking(e) => e.check_state(size, obs),
            AnyEnv::Hiking(e) => e.check_state(size, obs),
            AnyEnv::CartPole(e) => e.check_state(size, obs),
            AnyEnv::Mixture(_) | AnyEnv::PreviousAction(_) => unreachable!("the properties are checked per variant"),
        }
    }
    fn check_step(&self, before: &Self, action: usize, step: &Step, size: usize, seen: &mut HashSet<u32>) {
        match (self, before) {
            (AnyEnv::Hanoi(e), AnyEnv::Hanoi(b)) => e.check_step(b, action, step, size, seen),
            (AnyEnv::Stacking(e), AnyEnv::Stacking(b)) => e.check_step(b, action, step, size, seen),
            (AnyEnv::Hiking(e), AnyEnv::Hiking(b)) => e.check_step(b, action, step, size, seen),
            (AnyEnv::CartPole(e), AnyEnv::CartPole(b)) => e.check_step(b, action, step, size, seen),
            _ => panic!("a step changed the environment's family"),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The generic driver.

/// What a drive went through (so tests can assert that the interesting cases happened).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Stats {
    steps: u64,
    episodes: u64,
    invalid: u64,
    subgoals: u64,
    terminated: u64,
    truncated: u64,
}

impl std::ops::AddAssign for Stats {
    fn add_assign(&mut self, o: Stats) {
        self.steps += o.steps;
        self.episodes += o.episodes;
        self.invalid += o.invalid;
        self.subgoals += o.subgoals;
        self.terminated += o.terminated;
        self.truncated += o.truncated;
    }
}

/// How many of the solver's actions an episode starts with: the top bit set means the whole
/// plan, otherwise the value modulo (plan length + 1).
fn plan_prefix(choice: u16, plan_len: usize) -> usize {
    if choice & 0x8000 != 0 {
        plan_len
    } else {
        choice as usize % (plan_len + 1)
    }
}

/// Observation, bounds and legality checks common to every state.
fn check_observation<E: Rules>(env: &E, size: usize, obs: &[f32], bounds: &[(f32, f32)], what: &str) {
    let full = env.observation();
    assert_eq!(obs.len(), env.obs_dim());
    assert_eq!(
        bits(obs),
        bits(&full),
        "{what}: incremental observation differs from observation()\n{obs:?}\n{full:?}"
    );
    for (i, (&v, &(lo, hi))) in obs.iter().zip(bounds).enumerate() {
        assert!(
            lo <= v && v <= hi,
            "{what}: feature {i} = {v} outside its bounds [{lo}, {hi}]"
        );
    }
    env.check_state(size, &full);
}

/// Run `env` (variant number `size`) from a reset with `seed` over `actions` (indices taken
/// modulo `n_actions + 1` for the grid worlds, so out-of-range actions occur, and modulo
/// `n_actions` for CartPole). Episode j first follows `plan_prefix(prefixes[j % len], ·)`
/// actions of the solver's plan. Finished episodes are reset with a new seed.
fn drive<E: Rules>(env: &mut E, size: usize, seed: u64, actions: &[u8], prefixes: &[u16]) -> Stats {
    let bounds = env.obs_bounds();
    assert_eq!(bounds.len(), env.obs_dim(), "one (low, high) per feature");
    assert_eq!(env.feature_names().len(), env.obs_dim(), "one name per feature");
    assert_eq!(env.action_names().len(), env.n_actions(), "one name per action");
    let grid = env.rewards() == GRID_REWARDS;
    let modulus = env.n_actions() + usize::from(grid);
    let mut stats = Stats::default();
    let mut obs = vec![f32::NAN; env.obs_dim()];
    let mut seen = HashSet::new();
    let mut episode = 0u64;

    let start = |env: &mut E, obs: &mut Vec<f32>, seen: &mut HashSet<u32>, episode: u64| {
        obs.fill(f32::NAN);
        env.reset(episode_seed(seed, 0, episode), obs);
        assert_eq!(env.elapsed_steps(), 0, "reset restarts the step count");
        env.check_reset(size);
        check_observation(env, size, obs, &bounds, "after reset");
        seen.clear();
        let plan = env.solve().unwrap_or_default();
        let follow = if prefixes.is_empty() {
            0
        } else {
            plan_prefix(prefixes[episode as usize % prefixes.len()], plan.len())
        };
        (plan, follow)
    };
    let (mut plan, mut follow) = start(env, &mut obs, &mut seen, episode);
    let mut t = 0;
    for &raw in actions {
        let action = if t < follow { plan[t] } else { raw as usize % modulus };
        let before = env.clone();
        let obs_before = obs.clone();
        let step = env.step(action, &mut obs);
        t += 1;
        stats.steps += 1;
        let what = format!("step {t} of episode {episode}, action {action}, {step:?}");

        assert!(
            env.rewards().contains(&step.reward),
            "{what}: reward not in {:?}",
            env.rewards()
        );
        assert_eq!(
            env.elapsed_steps(),
            before.elapsed_steps() + 1,
            "{what}: elapsed_steps counts every step"
        );
        assert!(
            env.elapsed_steps() <= env.max_episode_steps(),
            "{what}: stepped past the limit"
        );
        assert!(!(step.terminated && step.truncated), "{what}: terminated and truncated");
        assert_eq!(
            step.truncated,
            !step.terminated && env.elapsed_steps() == env.max_episode_steps(),
            "{what}: truncated exactly at the step limit"
        );
        if t <= follow {
            assert_ne!(step.reward, -2.0, "{what}: the solver's plan made an invalid move");
        }
        check_observation(env, size, &obs, &bounds, &what);
        env.check_step(&before, action, &step, size, &mut seen);
        if step.reward == -2.0 {
            stats.invalid += 1;
            assert_eq!(
                bits(&obs),
                bits(&obs_before),
                "{what}: an invalid action changed the observation"
            );
        } else if grid {
            assert_ne!(
                bits(&obs),
                bits(&obs_before),
                "{what}: a valid move left the observation unchanged"
            );
        }
        stats.subgoals += u64::from(step.reward == 9.0);
        stats.terminated += u64::from(step.terminated);
        stats.truncated += u64::from(step.truncated);
        if step.done() {
            stats.episodes += 1;
            episode += 1;
            t = 0;
            (plan, follow) = start(env, &mut obs, &mut seen, episode);
        }
    }
    stats
}

/// Every variant's spec string: hanoi 1–12 (both goals), stacking 1–8 (every layout), hiking
/// 1–10 (1–8 on the trail), cartpole.
fn all_specs() -> Vec<String> {
    let mut specs: Vec<String> = (1..=12).map(|n| format!("hanoi:{n}")).collect();
    specs.extend((1..=12).map(|n| format!("hanoi:{n}:b")));
    for layout in ["", ":route-nested", ":fixed", ":random"] {
        specs.extend((1..=8).map(|k| format!("stacking:{k}{layout}")));
    }
    for (layout, most) in [("", 8), (":trail-nested", 8), (":fixed", 10), (":random", 10)] {
        specs.extend((1..=most).map(|m| format!("hiking:{m}{layout}")));
    }
    specs.push("cartpole".into());
    specs
}

/// Whether a spec's layout is drawn from the episode seed.
fn seeded(spec: &str) -> bool {
    EnvSpec::parse(spec).unwrap().layout.from_seed() || spec == "cartpole"
}

fn make(spec: &str) -> (AnyEnv, usize) {
    let s = EnvSpec::parse(spec).unwrap_or_else(|e| panic!("{spec}: {e}"));
    (s.make(), s.size)
}

fn drive_spec(spec: &str, seed: u64, actions: &[u8], prefixes: &[u16]) -> Stats {
    let (mut env, size) = make(spec);
    drive(&mut env, size, seed, actions, prefixes)
}

fn actions() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(any::<u8>(), 0..=300)
}

fn prefixes() -> impl Strategy<Value = Vec<u16>> {
    prop::collection::vec(any::<u16>(), 1..8)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn hanoi_random_play(n in 1usize..=12, goal in prop::sample::select(vec!["", ":b"]), seed in any::<u64>(), actions in actions(), prefixes in prefixes()) {
        drive_spec(&format!("hanoi:{n}{goal}"), seed, &actions, &prefixes);
    }

    #[test]
    fn stacking_random_play(k in 1usize..=8, layout in prop::sample::select(vec!["", ":route-nested", ":fixed", ":random"]), seed in any::<u64>(), actions in actions(), prefixes in prefixes()) {
        drive_spec(&format!("stacking:{k}{layout}"), seed, &actions, &prefixes);
    }

    #[test]
    fn hiking_random_play(m in 1usize..=10, layout in prop::sample::select(vec!["", ":trail-nested", ":fixed", ":random"]), seed in any::<u64>(), actions in actions(), prefixes in prefixes()) {
        let layout = if m > 8 && !matches!(layout, ":fixed" | ":random") { ":random" } else { layout };
        drive_spec(&format!("hiking:{m}{layout}"), seed, &actions, &prefixes);
    }

    #[test]
    fn cartpole_random_play(seed in any::<u64>(), actions in actions()) {
        drive_spec("cartpole", seed, &actions, &[]);
    }

    /// The driver is generic: concrete environments and their `AnyEnv` wrapper agree step by step.
    #[test]
    fn concrete_and_any_env_agree(which in 0usize..4, size in 1usize..=6, seed in any::<u64>(), actions in actions()) {
        let (spec, stats) = match which {
            0 => (format!("hanoi:{size}"), drive(&mut Hanoi::new(size), size, seed, &actions, &[0x8000, 3])),
            1 => (format!("stacking:{size}:random"), drive(&mut Stacking::new(size, metaprl::env::Layout::Random), size, seed, &actions, &[0x8000, 3])),
            2 => (format!("hiking:{size}:random"), drive(&mut Hiking::new(size, metaprl::env::Layout::Random), size, seed, &actions, &[0x8000, 3])),
            _ => ("cartpole".to_string(), drive(&mut CartPole::new(), 0, seed, &actions, &[])),
        };
        let any = drive_spec(&spec, seed, &actions, if which == 3 { &[] } else { &[0x8000, 3] });
        prop_assert_eq!(stats, any, "{}", spec);
    }
}

/// Every variant, deterministically: 6000 + 2 × step limit steps each, the first
/// episode following the whole plan, later ones a random part of it. Also checks that the
/// interesting cases (invalid actions, sub-goals, completions, truncations) actually happened.
#[test]
fn every_variant_long_random_play() {
    let mut per_family = std::collections::BTreeMap::<String, Stats>::new();
    for (i, spec) in all_specs().iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + i as u64);
        let n_steps = 6000 + 2 * make(spec).0.max_episode_steps() as u64;
        let actions: Vec<u8> = (0..n_steps).map(|_| rng.random()).collect();
        // The whole plan first, then random parts of it.
        let mut prefixes: Vec<u16> = (0..16).map(|_| rng.random::<u16>() & 0x7fff).collect();
        prefixes[0] = 0x8000;
        let stats = drive_spec(spec, rng.random(), &actions, &prefixes);
        assert_eq!(stats.steps, n_steps);
        assert!(stats.terminated >= 1, "{spec}: no episode completed: {stats:?}");
        if !spec.starts_with("cartpole") {
            assert!(stats.invalid >= 1, "{spec}: no invalid action tried: {stats:?}");
        }
        let (_, size) = make(spec);
        if (spec.starts_with("hanoi") && size >= 2)
            || (spec.starts_with("stacking") && size >= 3)
            || (spec.starts_with("hiking") && size >= 2)
        {
            assert!(stats.subgoals >= 1, "{spec}: no sub-goal reached: {stats:?}");
        }
        *per_family
            .entry(spec.split(':').next().unwrap().to_string())
            .or_default() += stats;
    }
    for family in ["hanoi", "stacking", "hiking"] {
        assert!(
            per_family[family].truncated >= 1,
            "{family}: no episode was truncated: {:?}",
            per_family[family]
        );
    }
}

/// Fixed layouts ignore the seed; random layouts follow it (deterministically) and vary.
#[test]
fn layouts_and_seeds() {
    for spec in all_specs() {
        let (mut env, _) = make(&spec);
        let mut obs = vec![0.0; env.obs_dim()];
        let starts: Vec<Vec<u32>> = (0..12u64)
            .map(|s| {
                env.reset(s * 7919, &mut obs);
                bits(&obs)
            })
            .collect();
        env.reset(0, &mut obs);
        assert_eq!(bits(&obs), starts[0], "{spec}: the same seed gives the same start");
        let distinct = starts.iter().collect::<HashSet<_>>().len();
        let parsed = EnvSpec::parse(&spec).unwrap();
        // Route and trail layouts choose a subset of eight cells: C(8, size) starts at most.
        let subsets = matches!(parsed.layout, Layout::Route | Layout::Trail);
        let possible = if subsets {
            (0..parsed.size).fold(1, |c, i| c * (8 - i) / (i + 1))
        } else {
            usize::MAX
        };
        if seeded(&spec) {
            let want = 6.min(possible.div_ceil(2));
            assert!(distinct >= want, "{spec}: only {distinct} distinct starts in 12 seeds");
        } else {
            assert_eq!(distinct, 1, "{spec}: a fixed layout depends on the seed");
        }
    }
}

/// Fixed and nested layouts nest (SPEC §1.2, §1.3): variant k+1 is variant k plus one plate / star.
#[test]
fn fixed_and_nested_layouts_nest() {
    for (k, layout) in (1..8).flat_map(|k| [(k, Layout::Fixed), (k, Layout::RouteNested)]) {
        let (a, b) = (Stacking::new(k, layout), Stacking::new(k + 1, layout));
        let cells = |e: &Stacking| {
            e.table()
                .iter()
                .enumerate()
                .filter(|(_, p)| **p > 0)
                .map(|(c, _)| c)
                .collect::<HashSet<_>>()
        };
        let (ca, cb) = (cells(&a), cells(&b));
        assert!(
            ca.is_subset(&cb) && cb.len() == ca.len() + 1,
            "stacking {k} → {}",
            k + 1
        );
    }
    let cases = (1..10)
        .map(|m| (m, Layout::Fixed))
        .chain((1..8).map(|m| (m, Layout::TrailNested)));
    for (m, layout) in cases {
        let stars = |e: &Hiking| {
            e.observation()
                .iter()
                .enumerate()
                .filter(|(_, v)| **v == 1.0)
                .map(|(c, _)| c)
                .collect::<HashSet<_>>()
        };
        let (a, b) = (stars(&Hiking::new(m, layout)), stars(&Hiking::new(m + 1, layout)));
        assert!(a.is_subset(&b) && b.len() == a.len() + 1, "hiking {m} → {}", m + 1);
    }
}
