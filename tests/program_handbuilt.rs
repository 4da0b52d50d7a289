//! Issue 4, "Must show: a hand-built program reaches the optimum, proving the representation
//! can": programs whose weights are set by hand (through `params_mut().set_flat`, laid out by
//! `params().views()`) to a known optimal rule, played greedily by `experiment::eval::evaluate`,
//! take exactly the optimal number of steps with success 1.
//!
//! - Stacking-1 and Stacking-2 (fixed layout: plate k on cell 13 = row 2 col 3, plate k−1 on
//!   cell 7 = row 1 col 2) with linear conditions on the gripper position and the pile height.
//! - Hanoi-n, n = 1…10, with GRU conditions: the classic iterative rule alternates "move the
//!   smallest disc one peg along its cycle" (odd moves) with "make the only legal move that does
//!   not involve the smallest disc" (even moves). One GRU unit is the parity toggle; two more,
//!   made feed-forward by closing their update gate, tell which peg holds the smallest disc.

use metaprl::env::{Env, EnvSpec};
use metaprl::experiment::eval::{VariantResult, evaluate};
use metaprl::policy::program::{CellKind, ProgramActor, ProgramShape};
use metaprl::policy::{Actor, Sequences, argmax};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A program with the given depths and every parameter set from `values` (name → flat values,
/// every name of `params().views()` given once, with its exact size).
fn program(
    cells: CellKind,
    depths: Vec<usize>,
    obs: usize,
    actions: usize,
    values: &[(&str, Vec<f32>)],
) -> ProgramActor {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut p = ProgramActor::new(
        ProgramShape {
            cells,
            depths,
            leaf: Default::default(),
        },
        obs,
        actions,
        &mut rng,
    );
    let mut flat = Vec::new();
    let params = p.params();
    let names: Vec<&str> = params.names().collect();
    assert_eq!(names.len(), values.len(), "names {names:?}");
    for var in params.views() {
        let name = &var.name;
        let (_, v) = values
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no values for {name}"));
        assert_eq!(v.len(), var.len(), "{name}: shape {:?}", var.shape);
        flat.extend_from_slice(v);
    }
    p.params_mut().set_flat(&flat);
    p
}

fn assert_optimal(r: &VariantResult, what: &str) {
    eprintln!(
        "{what} on {}: mean steps {} (optimum {:?}), success {}",
        r.variant, r.mean_steps, r.optimal_steps, r.success_rate
    );
    assert_eq!(r.success_rate, 1.0, "{what} on {}: {r:?}", r.variant);
    assert_eq!(Some(r.mean_steps), r.optimal_steps, "{what} on {}: {r:?}", r.variant);
}

// ---------------------------------------------------------------------------------------------
// Stacking

const S_D: usize = 35;
const S_A: usize = 5;
const PILE0: usize = 25;
const ROW: usize = 33;
const COL: usize = 34;
const UP: usize = 0;
const DOWN: usize = 1;
const LEFT: usize = 2;
const RIGHT: usize = 3;
const STACK: usize = 4;
/// Gain of the linear conditions: every test has a margin of at least 1/8 in feature units, so
/// σ(±12.5) is crisp.
const GAIN: f32 = 100.0;
/// Logit of the action a leaf chooses (the others get 0).
const PICK: f32 = 10.0;

/// A linear condition σ(GAIN·(Σ w·s + c)) as a row of θ and its bias.
fn linear(terms: &[(usize, f32)], c: f32) -> (Vec<f32>, f32) {
    let mut row = vec![0.0; S_D];
    for &(i, w) in terms {
        row[i] = GAIN * w;
    }
    (row, GAIN * c)
}

/// Constant leaves: leaf i picks `picks[i]`.
fn constant_leaves(picks: &[usize]) -> (Vec<f32>, Vec<f32>) {
    let mut b = vec![0.0; picks.len() * S_A];
    for (i, &a) in picks.iter().enumerate() {
        b[i * S_A + a] = PICK;
    }
    (vec![0.0; picks.len() * S_A * S_D], b)
}

/// A linear-condition program: conditions, a leaf per condition, the final else leaf.
fn stacking_program(conds: &[(Vec<f32>, f32)], then: &[usize], els: usize) -> ProgramActor {
    let k = conds.len();
    assert_eq!(then.len(), k);
    let theta: Vec<f32> = conds.iter().flat_map(|(row, _)| row.clone()).collect();
    let bias: Vec<f32> = conds.iter().map(|(_, c)| *c).collect();
    let (tw, tb) = constant_leaves(then);
    let (ew, eb) = constant_leaves(&[els]);
    program(
        CellKind::Linear,
        vec![k + 1],
        S_D,
        S_A,
        &[
            ("cond.theta", theta),
            ("cond.bias", bias),
            ("then.weight", tw),
            ("then.bias", tb),
            ("else.weight", ew),
            ("else.bias", eb),
        ],
    )
}

/// Stacking-1, depth 3: walk to row 2, then to column 3, then stack.
/// ```text
/// if row ≤ 1 (0.375 − gripper_row > 0) then down
/// else if col ≤ 2 (0.625 − gripper_col > 0) then right
/// else stack
/// ```
fn stacking1_program() -> ProgramActor {
    stacking_program(
        &[linear(&[(ROW, -1.0)], 0.375), linear(&[(COL, -1.0)], 0.625)],
        &[DOWN, RIGHT],
        STACK,
    )
}

/// Stacking-2 (and Stacking-1), depth 6: while the pile is empty, walk to (2, 3) and stack;
/// then walk up to row 1, left to column 2, and stack.
/// ```text
/// if 0.375 − gripper_row − pile_0 > 0 then down      (pile empty, row ≤ 1)
/// else if 0.625 − gripper_col − pile_0 > 0 then right (pile empty, col ≤ 2)
/// else if 0.5 − pile_0 > 0 then stack                 (pile empty, at (2, 3))
/// else if gripper_row − 0.375 > 0 then up             (row ≥ 2)
/// else if gripper_col − 0.625 > 0 then left           (col ≥ 3)
/// else stack
/// ```
fn stacking2_conditions() -> Vec<(Vec<f32>, f32)> {
    vec![
        linear(&[(ROW, -1.0), (PILE0, -1.0)], 0.375),
        linear(&[(COL, -1.0), (PILE0, -1.0)], 0.625),
        linear(&[(PILE0, -1.0)], 0.5),
        linear(&[(ROW, 1.0)], -0.375),
        linear(&[(COL, 1.0)], -0.625),
    ]
}
const STACKING2_THEN: [usize; 5] = [DOWN, RIGHT, STACK, UP, LEFT];

#[test]
fn handbuilt_stacking1_is_optimal() {
    let spec = EnvSpec::parse("stacking:1:fixed").unwrap();
    let mut p = stacking1_program();
    assert_eq!(p.shape().conditions(), 2);
    let r = evaluate(&mut p, &spec, 10, 0);
    assert_eq!(r.optimal_steps, Some(6.0)); // 2 down, 3 right, stack
    assert_optimal(&r, "depth-3 linear program");
}

#[test]
fn handbuilt_stacking2_is_optimal_on_stacking1_and_stacking2() {
    let mut p = stacking_program(&stacking2_conditions(), &STACKING2_THEN, STACK);
    assert_eq!(p.shape().depths, [6]);
    let r2 = evaluate(&mut p, &EnvSpec::parse("stacking:2:fixed").unwrap(), 10, 0);
    assert_eq!(r2.optimal_steps, Some(9.0)); // 5 moves, stack, 2 moves, stack
    assert_optimal(&r2, "depth-6 linear program");
    // Its first phase is the Stacking-1 program: the same weights solve Stacking-1.
    let r1 = evaluate(&mut p, &EnvSpec::parse("stacking:1:fixed").unwrap(), 10, 0);
    assert_optimal(&r1, "depth-6 linear program");
    // The test can fail: swap the last two then-leaves (left where up belongs) and it is not optimal.
    let mut wrong = stacking_program(&stacking2_conditions(), &[DOWN, RIGHT, STACK, LEFT, UP], STACK);
    let r = evaluate(&mut wrong, &EnvSpec::parse("stacking:2:fixed").unwrap(), 1, 0);
    assert!(
        r.success_rate < 1.0 || r.mean_steps > 9.0,
        "a wrong program was optimal: {r:?}"
    );
}

/// The same rule put into the depth-7 search graph (programs of depth 1…6), with W set so that
/// v puts all its mass on depth 6: the graph plays optimally, `extract` picks depth 6, and the
/// extracted program (copies of the cells) plays optimally too.
#[test]
fn handbuilt_rule_in_the_search_graph_survives_extraction() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut graph = ProgramActor::new(ProgramShape::search(CellKind::Linear, 7), S_D, S_A, &mut rng);
    assert_eq!(graph.shape().depths, [1, 2, 3, 4, 5, 6]);
    let conds = stacking2_conditions();
    let theta: Vec<f32> = conds.iter().flat_map(|(row, _)| row.clone()).collect();
    let bias: Vec<f32> = conds.iter().map(|(_, c)| *c).collect();
    let (tw, tb) = constant_leaves(&STACKING2_THEN);
    // Six else leaves: the depth-6 one stacks; the others pick "up", which is never optimal
    // from the start, so a graph that listened to them would fail.
    let (ew, eb) = constant_leaves(&[UP, UP, UP, UP, UP, STACK]);
    // Stop/continue logits for depths 1…5: continue everywhere, so depth 6 takes the mass.
    let arch: Vec<f32> = (0..5).flat_map(|_| [-20.0, 20.0]).collect();
    // The extracted depth-6 program should hold exactly these values: the cells, and the sixth
    // else leaf only.
    let want: Vec<f32> = [
        &theta,
        &bias,
        &tw,
        &tb,
        &ew[5 * S_A * S_D..].to_vec(),
        &eb[5 * S_A..].to_vec(),
    ]
    .iter()
    .flat_map(|v| v.iter().copied())
    .collect();
    let parts = [
        ("cond.theta", theta),
        ("cond.bias", bias),
        ("then.weight", tw),
        ("then.bias", tb),
        ("else.weight", ew),
        ("else.bias", eb),
        ("arch.logits", arch),
    ];
    let names: Vec<&str> = graph.params().names().collect();
    assert_eq!(names, parts.iter().map(|(n, _)| *n).collect::<Vec<_>>());
    let mut flat = Vec::new();
    for ((name, part), var) in parts.into_iter().zip(graph.params().views()) {
        assert_eq!(var.len(), part.len(), "{name}");
        flat.extend(part);
    }
    graph.params_mut().set_flat(&flat);
    let v = graph.depth_distribution();
    assert!(v[5] > 0.999_999, "v = {v:?}");
    assert_eq!(graph.best_depth(), 6);
    let spec = EnvSpec::parse("stacking:2:fixed").unwrap();
    assert_optimal(&evaluate(&mut graph, &spec, 10, 0), "search graph");
    let mut program = graph.extract(None, &mut rng).unwrap();
    assert_eq!(program.shape().depths, [6]);
    assert!(program.arch_params().is_empty());
    assert_optimal(&evaluate(&mut program, &spec, 10, 0), "extracted depth-6 program");
    // The extracted program holds exactly the values set by hand (no W).
    assert_eq!(program.params().to_flat(), want);
}

// ---------------------------------------------------------------------------------------------
// Hanoi with GRU conditions

const H_D: usize = 9;
const H_A: usize = 6;
const K: usize = 3;
const COUNT_A: usize = 0;
const TOP: [usize; 3] = [1, 4, 7];
/// Actions by (source, destination) peg.
fn mv(from: usize, to: usize) -> usize {
    [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)]
        .iter()
        .position(|&m| m == (from, to))
        .unwrap()
}
/// Scale of the leaf scores, and the score of actions a leaf rules out.
const SCORE: f32 = 10.0;
const NEVER: f32 = -100.0;

/// The GRU program for Hanoi-n (depth 4, three GRU conditions), in PyTorch's gate-major layout
/// (rows r₀ r₁ r₂, z₀ z₁ z₂, n₀ n₁ n₂). With `resync` false the parity unit ignores the
/// observation (a pure toggle), which the negative control uses.
///
/// ```text
/// h0 ← tanh(5 + r·(−15·h0)), r = σ(40n·(1 − 0.5/n − count_A))  (z ≈ 0)
///     a toggle: +1, −1, +1, …; at the start state (count_A = 1) r ≈ 0 forces h0 = +1,
///     so every episode starts on an odd move whatever the state carried from the last one
/// h1 ← tanh(30 − 20n·top_A)   (+1 iff the smallest disc, size 1/n, is on A)
/// h2 ← tanh(30 − 20n·top_B)   (+1 iff it is on B)
/// if 20·h0 > 0 then move the smallest disc along its cycle (n odd A→B→C→A, n even A→C→B→A)
/// else if 20·h1 > 0 then the legal one of B→C, C→B
/// else if 20·h2 > 0 then the legal one of A→C, C→A
/// else the legal one of A→B, B→A
/// ```
/// Leaves are linear scores: the smallest-disc leaf scores the cyclic move off peg X by
/// −10·top_X (the smallest disc is the smallest top); "the legal one of X→Y, Y→X" scores X→Y by
/// 10·(top_Y − top_X) (an empty peg's top is 2, larger than any disc); every other action −100.
fn hanoi_program(n: usize, resync: bool) -> ProgramActor {
    let nf = n as f32;
    let (mut w_ih, mut b_ih) = (vec![0.0f32; 3 * K * H_D], vec![0.0f32; 3 * K]);
    let (mut w_hh, b_hh) = (vec![0.0f32; 3 * K], vec![0.0f32; 3 * K]);
    let row = |g: usize, i: usize| g * K + i;
    // Update gates closed (z ≈ 2e-9): h ← n for all three units.
    for i in 0..K {
        b_ih[row(1, i)] = -20.0;
    }
    // Unit 0, the parity toggle.
    if resync {
        let p = 40.0 * nf;
        w_ih[row(0, 0) * H_D + COUNT_A] = -p;
        b_ih[row(0, 0)] = p * (1.0 - 0.5 / nf);
    } else {
        b_ih[row(0, 0)] = 20.0; // r ≈ 1 always
    }
    b_ih[row(2, 0)] = 5.0;
    w_hh[row(2, 0)] = -15.0;
    // Units 1 and 2: is the smallest disc on A, on B.
    for (i, peg) in [(1, 0), (2, 1)] {
        w_ih[row(2, i) * H_D + TOP[peg]] = -20.0 * nf;
        b_ih[row(2, i)] = 30.0;
    }
    // Leaves.
    let leaf = |scores: &[(usize, usize, usize, f32)]| -> (Vec<f32>, Vec<f32>) {
        // (action, feature plus, feature minus, ...) → w rows, biases; unlisted actions NEVER.
        let mut w = vec![0.0f32; H_A * H_D];
        let mut b = vec![NEVER; H_A];
        for &(a, plus, minus, scale) in scores {
            b[a] = 0.0;
            if plus < H_D {
                w[a * H_D + plus] += scale;
            }
            w[a * H_D + minus] -= scale;
        }
        (w, b)
    };
    let none = usize::MAX;
    let cycle: [(usize, usize); 3] = if n % 2 == 1 {
        [(0, 1), (1, 2), (2, 0)]
    } else {
        [(0, 2), (2, 1), (1, 0)]
    };
    let smallest: Vec<_> = cycle.iter().map(|&(x, y)| (mv(x, y), none, TOP[x], SCORE)).collect();
    let between = |x: usize, y: usize| [(mv(x, y), TOP[y], TOP[x], SCORE), (mv(y, x), TOP[x], TOP[y], SCORE)];
    let leaves = [
        leaf(&smallest),
        leaf(&between(1, 2)),
        leaf(&between(0, 2)),
        leaf(&between(0, 1)),
    ];
    let then_w: Vec<f32> = leaves[..3].iter().flat_map(|(w, _)| w.clone()).collect();
    let then_b: Vec<f32> = leaves[..3].iter().flat_map(|(_, b)| b.clone()).collect();
    let (else_w, else_b) = leaves[3].clone();
    program(
        CellKind::Gru,
        vec![K + 1],
        H_D,
        H_A,
        &[
            ("cond.gru.w_ih", w_ih),
            ("cond.gru.b_ih", b_ih),
            ("cond.gru.w_hh", w_hh),
            ("cond.gru.b_hh", b_hh),
            ("cond.read.a", vec![20.0; K]),
            ("cond.read.b", vec![0.0; K]),
            ("then.weight", then_w),
            ("then.bias", then_b),
            ("else.weight", else_w),
            ("else.bias", else_b),
        ],
    )
}

/// Hanoi-1…10, three greedy episodes each with the GRU state carried across them (SPEC §4):
/// 2ⁿ − 1 moves every episode.
#[test]
fn handbuilt_gru_hanoi_is_optimal_for_1_to_10_discs() {
    for n in 1..=10 {
        let spec = EnvSpec::parse(&format!("hanoi:{n}")).unwrap();
        let mut p = hanoi_program(n, true);
        assert_eq!(p.shape().conditions(), 3);
        let r = evaluate(&mut p, &spec, 3, 0);
        assert_eq!(r.optimal_steps, Some(f64::from((1u32 << n) - 1)));
        assert_optimal(&r, "depth-4 GRU program");
    }
}

/// The memory is what makes it work, and the test can fail: with a pure toggle (no re-sync at
/// the start state) the first episode is still optimal, but each later one starts on the wrong
/// parity (the last move of an episode, move 2ⁿ − 1, is odd) and wastes one invalid step.
#[test]
fn gru_toggle_without_resync_loses_one_step_per_later_episode() {
    for n in 1..=5 {
        let spec = EnvSpec::parse(&format!("hanoi:{n}")).unwrap();
        let optimum = f64::from((1u32 << n) - 1);
        let mut p = hanoi_program(n, false);
        let first = evaluate(&mut p, &spec, 1, 0);
        assert_optimal(&first, "pure toggle, first episode");
        let three = evaluate(&mut p, &spec, 3, 0);
        assert_eq!(three.success_rate, 1.0);
        // Steps over the three episodes: 3·(2ⁿ − 1) + 2.
        assert_eq!(three.mean_steps * 3.0, 3.0 * optimum + 2.0, "n = {n}: {three:?}");
    }
}

/// The training pass (`forward` over one sequence from h = 0) represents the same
/// program the rollout forward pass plays: along the optimal Hanoi-4 episode its greedy actions
/// are the moves played, each with probability above 0.99.
#[test]
fn handbuilt_gru_hanoi_graph_agrees_with_rollout_along_the_episode() {
    let n = 4;
    let spec = EnvSpec::parse(&format!("hanoi:{n}")).unwrap();
    let mut p = hanoi_program(n, true);
    let mut env = spec.make();
    let mut obs = vec![0.0; H_D];
    env.reset(0, &mut obs);
    let (mut all_obs, mut actions) = (Vec::new(), Vec::new());
    let mut probs = [0.0f32; H_A];
    p.reset_state();
    loop {
        all_obs.extend_from_slice(&obs);
        p.probs(&obs, &mut probs);
        let a = argmax(&probs);
        actions.push(a);
        if env.step(a, &mut obs).done() {
            break;
        }
    }
    assert_eq!(actions.len(), 15);
    let seq = Sequences {
        lengths: vec![actions.len()],
        h0: vec![0.0; K],
    };
    let lp = p.forward(&all_obs, Some(&seq)).to_vec();
    for (step, (row, &a)) in lp.chunks(H_A).zip(&actions).enumerate() {
        assert_eq!(argmax(row), a, "step {step}: graph {row:?} vs rollout action {a}");
        assert!(row[a].exp() > 0.99, "step {step}: π(a) = {}", row[a].exp());
    }
}
