//! The exact solvers (SPEC §1.1–1.3): every variant's plan is as long as `optimal_steps()`,
//! replays validly, terminates exactly on its last action and earns the predicted return; a
//! brute-force breadth-first search over the state space confirms the optimum on the smaller
//! variants; a few optima are checked by hand.

use std::collections::HashSet;

use metaprl::env::{AnyEnv, Env, EnvSpec, Hanoi, Hiking, Layout, Stacking};

/// Seeds for the random layouts (spread over the whole u64 range, and small ones).
fn seeds(count: u64) -> impl Iterator<Item = u64> {
    (0..count).map(|j| {
        if j % 2 == 0 {
            j / 2
        } else {
            j.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        }
    })
}

/// Every layout of a family with the largest size it allows, and whether it follows the seed.
const STACKING_LAYOUTS: [(&str, usize, bool); 4] = [
    ("", 8, true),
    (":route-nested", 8, false),
    (":fixed", 8, false),
    (":random", 8, true),
];
const HIKING_LAYOUTS: [(&str, usize, bool); 4] = [
    ("", 8, true),
    (":trail-nested", 8, false),
    (":fixed", 10, false),
    (":random", 10, true),
];

/// The seeds to try for a layout: many where the seed places things, one where it does not.
fn layout_seeds(seeded: bool, count: u64) -> Vec<u64> {
    if seeded { seeds(count).collect() } else { vec![0] }
}

fn make(spec: &str) -> AnyEnv {
    EnvSpec::parse(spec).unwrap_or_else(|e| panic!("{spec}: {e}")).make()
}

/// Reset `env` with `seed`, replay `solve()` and check it against `optimal_steps()` and the
/// predicted return −optimal + 10·subgoals + 100. Returns the optimum.
fn replay_plan<E: Env>(env: &mut E, seed: u64, subgoals: u32, label: &str) -> u32 {
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(seed, &mut obs);
    let plan = env.solve().unwrap_or_else(|| panic!("{label}: no plan"));
    let optimal = env.optimal_steps().unwrap_or_else(|| panic!("{label}: no optimum"));
    assert_eq!(plan.len(), optimal as usize, "{label}: plan length vs optimal_steps()");
    assert!(
        optimal <= env.max_episode_steps(),
        "{label}: the optimum {optimal} does not fit the step limit"
    );
    let mut ret = 0.0f64;
    let mut bonuses = 0;
    for (i, &a) in plan.iter().enumerate() {
        assert!(a < env.n_actions(), "{label}: plan action {a} out of range");
        let s = env.step(a, &mut obs);
        let last = i + 1 == plan.len();
        assert_ne!(s.reward, -2.0, "{label}: plan step {} (action {a}) is invalid", i + 1);
        assert_eq!(
            s.terminated,
            last,
            "{label}: step {} of {}: terminated = {}",
            i + 1,
            plan.len(),
            s.terminated
        );
        assert!(!s.truncated, "{label}: truncated at step {}", i + 1);
        if s.reward == 9.0 {
            bonuses += 1;
        }
        ret += f64::from(s.reward);
    }
    assert_eq!(bonuses, subgoals, "{label}: sub-goal bonuses on the optimal plan");
    let predicted = -f64::from(optimal) + 10.0 * f64::from(subgoals) + 100.0;
    assert_eq!(ret, predicted, "{label}: return of the optimal plan");
    // The plan and the optimum describe the episode from its start, whatever happened since.
    let mut again = env.clone();
    again.reset(seed, &mut obs);
    for a in [1, 1, 0, 3, 2, 2, 1] {
        again.step(a % again.n_actions(), &mut obs);
    }
    assert_eq!(again.solve(), Some(plan), "{label}: solve() changed after stepping");
    assert_eq!(
        again.optimal_steps(),
        Some(optimal),
        "{label}: optimal_steps() changed after stepping"
    );
    optimal
}

/// The bit patterns of the full observation.
fn obs_key<E: Env>(env: &E) -> Vec<u32> {
    env.observation().iter().map(|x| x.to_bits()).collect()
}

/// Breadth-first search over the full state space from the reset state: states are keyed by
/// `key` (normally [`obs_key`]); every action is expanded on a clone; the answer is the depth
/// of the first step that terminates. Also returns the number of distinct states discovered.
fn bfs_optimum<E: Env>(start: &E, key: impl Fn(&E) -> Vec<u32>) -> (Option<u32>, usize) {
    let mut seen = HashSet::from([key(start)]);
    let mut frontier = vec![start.clone()];
    let mut obs = vec![0.0; start.obs_dim()];
    let mut depth = 0;
    while !frontier.is_empty() {
        depth += 1;
        let mut next = Vec::new();
        for state in &frontier {
            for a in 0..state.n_actions() {
                let mut child = state.clone();
                child.write_obs(&mut obs);
                let s = child.step(a, &mut obs);
                if s.terminated {
                    return (Some(depth), seen.len());
                }
                if !s.truncated && seen.insert(key(&child)) {
                    next.push(child);
                }
            }
        }
        frontier = next;
    }
    (None, seen.len())
}

fn bfs_check(spec: &str, seed: u64) -> u32 {
    let mut env = make(spec);
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(seed, &mut obs);
    let (found, states) = bfs_optimum(&env, obs_key);
    let optimal = env.optimal_steps().expect("an optimum");
    assert_eq!(
        found,
        Some(optimal),
        "{spec} seed {seed}: BFS optimum ({states} states seen) vs optimal_steps()"
    );
    optimal
}

#[test]
fn hanoi_plans_are_optimal_and_earn_the_predicted_return() {
    for goal in ["", ":b"] {
        for n in 1..=10 {
            let subgoals = if n >= 2 { 2 } else { 0 };
            let spec = format!("hanoi:{n}{goal}");
            let opt = replay_plan(&mut make(&spec), 0, subgoals, &spec);
            assert_eq!(opt, (1 << n) - 1, "{spec}: 2^n − 1");
        }
    }
}

#[test]
fn stacking_plans_are_optimal_and_earn_the_predicted_return() {
    for (layout, most, seeded) in STACKING_LAYOUTS {
        for k in 1..=most as u32 {
            let spec = format!("stacking:{k}{layout}");
            for seed in layout_seeds(seeded, 20) {
                replay_plan(
                    &mut make(&spec),
                    seed,
                    k.saturating_sub(2),
                    &format!("{spec} seed {seed}"),
                );
            }
        }
    }
}

#[test]
fn hiking_plans_are_optimal_and_earn_the_predicted_return() {
    for (layout, most, seeded) in HIKING_LAYOUTS {
        for m in 1..=most as u32 {
            let spec = format!("hiking:{m}{layout}");
            for seed in layout_seeds(seeded, 20) {
                replay_plan(&mut make(&spec), seed, m - 1, &format!("{spec} seed {seed}"));
            }
        }
    }
}

/// Stacking's optimum, recomputed from the layout alone: the Manhattan route from (0, 0)
/// through the plates in descending size, plus one stack action per plate.
#[test]
fn stacking_optimum_is_the_manhattan_route() {
    for k in 1..=8 {
        let layouts = [Layout::Fixed, Layout::RouteNested, Layout::Random, Layout::Route];
        let cases = layouts
            .into_iter()
            .flat_map(|l| layout_seeds(l.from_seed(), 20).into_iter().map(move |s| (l, s)));
        for (layout, seed) in cases {
            let mut env = Stacking::new(k, layout);
            let mut obs = vec![0.0; env.obs_dim()];
            env.reset(seed, &mut obs);
            let table = env.table();
            let (mut at, mut total) = ((0usize, 0usize), 0);
            for plate in (1..=k as u8).rev() {
                let cell = table
                    .iter()
                    .position(|&p| p == plate)
                    .expect("every plate is on the table");
                let to = (cell / 5, cell % 5);
                total += at.0.abs_diff(to.0) + at.1.abs_diff(to.1) + 1;
                at = to;
            }
            assert_eq!(
                env.optimal_steps(),
                Some(total as u32),
                "stacking:{k} {layout:?} seed {seed}"
            );
        }
    }
}

#[test]
fn bfs_confirms_hanoi_optima() {
    for n in 1..=5 {
        assert_eq!(bfs_check(&format!("hanoi:{n}"), 0), (1 << n) - 1);
        assert_eq!(bfs_check(&format!("hanoi:{n}:b"), 0), (1 << n) - 1);
    }
    // From six discs on, two states can share an observation (see below), which would make an
    // observation-keyed search incomplete: key by the observation and the pegs.
    for n in 6..=7 {
        let env = Hanoi::new(n);
        let key = |e: &Hanoi| {
            let mut k = obs_key(e);
            for peg in e.pegs() {
                k.push(u32::MAX);
                k.extend(peg.iter().map(|&d| d as u32));
            }
            k
        };
        let (found, states) = bfs_optimum(&env, key);
        assert_eq!(found, Some((1 << n) - 1), "hanoi:{n}: BFS optimum ({states} states)");
        assert_eq!(env.optimal_steps(), found);
    }
}

#[test]
fn bfs_confirms_stacking_optima() {
    for (layout, _, seeded) in STACKING_LAYOUTS {
        for k in 1..=8 {
            for seed in layout_seeds(seeded, if k <= 4 { 6 } else { 2 }) {
                bfs_check(&format!("stacking:{k}{layout}"), seed);
            }
        }
    }
}

#[test]
fn bfs_confirms_hiking_optima() {
    for (layout, _, seeded) in HIKING_LAYOUTS {
        for m in 1..=8 {
            for seed in layout_seeds(seeded, if m <= 4 { 6 } else { 1 }) {
                bfs_check(&format!("hiking:{m}{layout}"), seed);
            }
        }
    }
}

/// The BFS keys Hanoi states by their observation, which is exact only if no two states share
/// one: check that for n ≤ 5 over all 3^n assignments of discs to pegs. (For n = 6 it is not:
/// A = [6, 3, 2], B = [5, 4, 1] and A = [6, 4, 2], B = [5, 3, 1] read the same, since a peg
/// shows only its count, top and bottom disc.)
#[test]
fn hanoi_observation_identifies_the_state_up_to_five_discs() {
    for n in 1..=5usize {
        let mut env = Hanoi::new(n);
        let mut seen = HashSet::new();
        for code in 0..3usize.pow(n as u32) {
            let mut pegs: [Vec<usize>; 3] = Default::default();
            for disc in (1..=n).rev() {
                pegs[code / 3usize.pow(disc as u32 - 1) % 3].push(disc);
            }
            env.set_pegs([&pegs[0], &pegs[1], &pegs[2]]);
            assert_eq!(env.pegs(), pegs);
            let key: Vec<u32> = env.observation().iter().map(|x| x.to_bits()).collect();
            assert!(
                seen.insert(key),
                "hanoi:{n}: two states share the observation of {pegs:?}"
            );
        }
    }
}

#[test]
fn hand_checked_optima() {
    assert_eq!(make("hanoi:7").optimal_steps(), Some(127));
    assert_eq!(make("hanoi:7").solve().map(|p| p.len()), Some(127));
    assert_eq!(make("hanoi:1").solve(), Some(vec![0]), "one disc: A→B");

    // Stacking-1: the plate on row 2, column 3; from (0, 0): 2 down, 3 right, stack.
    let mut s1 = Stacking::new(1, Layout::Fixed);
    let mut obs = vec![0.0; s1.obs_dim()];
    s1.reset(0, &mut obs);
    assert_eq!(s1.gripper(), (0, 0));
    assert_eq!(s1.table()[2 * 5 + 3], 1, "plate 1 at row 2, column 3");
    assert_eq!(s1.optimal_steps(), Some(6));
    let mut plan = s1.solve().unwrap();
    assert_eq!(plan.pop(), Some(4), "the plan ends with stack");
    plan.sort_unstable();
    assert_eq!(plan, [1, 1, 3, 3, 3], "2 down, 3 right");
    // Stacking-2: then plate 1 at row 1, column 2: 2 more moves and a stack.
    assert_eq!(make("stacking:2:fixed").optimal_steps(), Some(9));
    // Route-nested: plate k on (0,1) … plate 1 on the k-th route cell, k steps along the route
    // and k stacks.
    for k in 1..=8 {
        assert_eq!(make(&format!("stacking:{k}:route-nested")).optimal_steps(), Some(2 * k));
    }

    // Hiking-1: star 0 at (3, 2): 5 steps down the west bank; Hiking-2 adds star 1 at (1, 1)
    // on the way: (0,0) → (1,1) 2 steps, → (3,2) 3 steps.
    assert_eq!(make("hiking:1:fixed").optimal_steps(), Some(5));
    assert_eq!(make("hiking:2:fixed").optimal_steps(), Some(5));
    // The trail's nested optima (SPEC §1.3).
    let trail: Vec<u32> = (1..=8)
        .map(|m| make(&format!("hiking:{m}:trail-nested")).optimal_steps().unwrap())
        .collect();
    assert_eq!(trail, [1, 3, 5, 9, 12, 14, 16, 18]);
    let h = Hiking::new(2, Layout::Fixed);
    assert_eq!(h.observation()[11], 1.0, "star 1 at (1, 1)");
    assert_eq!(h.observation()[32], 1.0, "star 0 at (3, 2)");
}

/// Layouts nest, so optima can only grow with the number of plates / stars on fixed layouts.
#[test]
fn fixed_optima_grow_with_the_variant() {
    let opt = |spec: String| make(&spec).optimal_steps().unwrap();
    for k in 1..8 {
        assert!(
            opt(format!("stacking:{k}:fixed")) < opt(format!("stacking:{}:fixed", k + 1)),
            "stacking {k}"
        );
    }
    for m in 1..10 {
        assert!(
            opt(format!("hiking:{m}:fixed")) <= opt(format!("hiking:{}:fixed", m + 1)),
            "hiking {m}"
        );
    }
}
