//! Hand-built reference programs, one per family, of the paper's class (SPEC §2.2: an if /
//! else-if chain of depth ≤ 5 with linear leaves, linear or GRU conditions): the existence proof
//! that one program plays every evaluation variant optimally, in the default layouts (Stacking
//! `route`, Hiking `trail`, Hanoi goal `any`), so that a learner trained on variants 1–4 *can* be
//! optimal on the unseen 5–8. `metaprl reference FAMILY --out DIR` writes one as a checkpoint.
//!
//! Every weight below is chosen by hand, with the margin argument in the comments; the tests
//! (tests/reference_programs.rs) play them on every layout subset and variant.

use anyhow::{Result, ensure};
use rand::SeedableRng;

use super::{CellKind, ProgramActor, ProgramShape};
use crate::env::{Family, ROUTE, TRAIL, TRAIL_SLOTS};
use crate::policy::Actor;

/// A program of the given shape with every parameter set from `values` (name → flat values in
/// the layout of `params().names()`, each name given once with its exact size).
pub fn program_from_values(
    shape: ProgramShape,
    obs_dim: usize,
    n_actions: usize,
    values: &[(&str, Vec<f32>)],
) -> Result<ProgramActor> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut p = ProgramActor::new(shape, obs_dim, n_actions, &mut rng);
    let names: Vec<String> = p.params().names().map(str::to_string).collect();
    ensure!(
        names.len() == values.len(),
        "values for {:?}, the program has {names:?}",
        values.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
    );
    for name in &names {
        let (_, v) = values
            .iter()
            .find(|(n, _)| n == name)
            .ok_or_else(|| anyhow::anyhow!("no values for {name}"))?;
        let dst = p.params_mut().get_mut(name);
        ensure!(
            v.len() == dst.len(),
            "{name}: {} values for {} parameters",
            v.len(),
            dst.len()
        );
        dst.copy_from_slice(v);
    }
    Ok(p)
}

/// The reference program of a family (CartPole has none).
pub fn for_family(family: Family) -> Result<ProgramActor> {
    match family {
        Family::Hanoi => hanoi(),
        Family::Stacking => stacking(),
        Family::Hiking => hiking(),
        Family::CartPole => anyhow::bail!("cartpole has no reference program"),
    }
}

/// A bias that rules an action out of a leaf.
const NEVER: f32 = -1000.0;

// ---------------------------------------------------------------------------------------------
// Hiking: one leaf

const H_CELLS: usize = 100;
const UP: usize = 0;
const DOWN: usize = 1;
const LEFT: usize = 2;
const RIGHT: usize = 3;

/// Hiking `trail`, depth 1: a single linear leaf that votes the trail's next move at every trail
/// cell (right or down: the trail is monotone).
///
/// Only `down − right` matters: `right` is the constant 0, `up` and `left` are ruled out, and
/// `down = Σ_c u_c·obs_c − G` with `u` nonzero on trail cells only and `G = Σ_c u_c·ground_c`,
/// so `down` reads `(0.5 − ground_p)·u_p` for the character's cell p plus `u_s` for every star
/// still on a slot s (slots are green: a star adds 1 − 0 there). Stars still out lie ahead on
/// the trail, so each weight must outvote the worst sum of the slots after it:
/// slots 5–7 (down) weigh 3 and slot 8 nothing; slot 4 (right) −20 outvotes 2·9; slots 2, 3
/// (down) 45 outvote 2·20; slot 1 (right) −200 outvotes 2·(45 + 45 + 9); the cells between
/// likewise (a grey cell only counts a quarter).
pub fn hiking() -> Result<ProgramActor> {
    let map = crate::env::HikingMap::builtin();
    let slot_weight = [-200.0, 45.0, 45.0, -20.0, 3.0, 3.0, 3.0, 0.0];
    // Weights of the trail cells between slots, by trail index: the move there is right (−) or
    // down (+), strong enough for the slots ahead.
    let between = |i: usize| -> f32 {
        match i {
            0 => -200.0,          // (0,0) → right; slot 1 may be gone, slots 2–7 may add 99
            2 | 4 => 45.0,        // (0,2), (2,2) → down; slot 4 alone ahead subtracts 20
            6 => 100.0,           // (4,2), grey (¼) → down; against slot 4's −20
            7 => -45.0,           // (5,2), grey → right; against slots 5–7's +9
            8 | 10 | 11 => -20.0, // (5,3), (5,5), (5,6) → right; against +9
            13 => -20.0,          // (6,7) → right; against slots 6, 7's +6
            15 => 10.0,           // (7,8) → down
            17 => -10.0,          // (9,8) → right
            _ => unreachable!("trail index {i} is a slot"),
        }
    };
    let mut u = vec![0.0f32; H_CELLS];
    for (i, &cell) in TRAIL.iter().enumerate() {
        u[cell as usize] = match TRAIL_SLOTS.iter().position(|&s| s == cell) {
            Some(slot) => slot_weight[slot],
            None => between(i),
        };
    }
    let ground = (0..H_CELLS).map(|c| map.ground(c)).collect::<Vec<_>>();
    let g: f32 = u.iter().zip(&ground).map(|(w, g)| w * g).sum();
    let mut w = vec![0.0f32; 4 * H_CELLS];
    w[DOWN * H_CELLS..(DOWN + 1) * H_CELLS].copy_from_slice(&u);
    let mut b = vec![0.0f32; 4];
    b[DOWN] = -g;
    b[UP] = NEVER;
    b[LEFT] = NEVER;
    let _ = RIGHT;
    program_from_values(
        ProgramShape {
            cells: CellKind::Linear,
            depths: vec![1],
            leaf: Default::default(),
        },
        H_CELLS,
        4,
        &[
            ("cond.theta", vec![]),
            ("cond.bias", vec![]),
            ("then.weight", vec![]),
            ("then.bias", vec![]),
            ("else.weight", w),
            ("else.bias", b),
        ],
    )
}

// ---------------------------------------------------------------------------------------------
// Stacking: four conditions, a leaf per pair of route cells

const S_D: usize = 35;
const S_A: usize = 5;
const STACK: usize = 4;
const ROW: usize = 33;
const COL: usize = 34;

/// Stacking `route`, depth 5. The route cells are P(2m−1) = (m−1, m) and P(2m) = (m, m),
/// m = 1…4, so the gripper's position along the route is t = row + col, and four linear
/// conditions on t pick the start (t = 0) or the pair {P(2m−1), P(2m)} (t ≤ 2m):
/// ```text
/// if t ≤ 0 then right
/// else if t ≤ 2 then pair 1 … else if t ≤ 6 then pair 3 else pair 4
/// ```
/// In pair m, ρ = row − (m − 1) tells P(2m−1) (ρ = 0, next move down) from P(2m) (ρ = 1, next
/// move right), and with x, y the plate sizes on the two cells (0, or 1/k … 1):
/// `stack = 320·x + 32·y`, `down = 36 − 36·ρ`, `right = 2·ρ`. At P(2m−1) stack wins iff x > 0
/// (x ≥ 1/8 gives 40 > 36, x = 0 at most 32 < 36); at P(2m) the plate on P(2m−1) is gone
/// (larger plates lie earlier on the route and were stacked there), and stack wins iff y > 0
/// (y ≥ 1/8 gives 4 > 2).
pub fn stacking() -> Result<ProgramActor> {
    // Conditions σ(GAIN·((2j + ½)/4 − row/4 − col/4)): margins ½/4 · 100 = 12.5.
    const GAIN: f32 = 100.0;
    let mut theta = vec![0.0f32; 4 * S_D];
    let mut bias = vec![0.0f32; 4];
    for j in 0..4 {
        theta[j * S_D + ROW] = -GAIN;
        theta[j * S_D + COL] = -GAIN;
        bias[j] = GAIN * (2 * j) as f32 / 4.0 + GAIN * 0.125;
    }
    // Leaves in chain order: the start, then pairs 1–3 as then-leaves, pair 4 the else leaf.
    let mut leaves: Vec<(Vec<f32>, Vec<f32>)> = Vec::new();
    let mut start = (vec![0.0f32; S_A * S_D], vec![NEVER; S_A]);
    start.1[RIGHT] = 10.0;
    leaves.push(start);
    for m in 1..=4usize {
        let (a, b) = (ROUTE[2 * m - 2] as usize, ROUTE[2 * m - 1] as usize);
        let mut w = vec![0.0f32; S_A * S_D];
        let mut bias = vec![NEVER; S_A];
        w[STACK * S_D + a] = 320.0;
        w[STACK * S_D + b] = 32.0;
        bias[STACK] = 0.0;
        // ρ = 4·gripper_row − (m − 1).
        let rho = |w: &mut [f32], bias: &mut [f32], action: usize, scale: f32, offset: f32| {
            w[action * S_D + ROW] = 4.0 * scale;
            bias[action] = offset - scale * (m - 1) as f32;
        };
        rho(&mut w, &mut bias, DOWN, -36.0, 36.0);
        rho(&mut w, &mut bias, RIGHT, 2.0, 0.0);
        leaves.push((w, bias));
    }
    let (else_w, else_b) = leaves.pop().expect("five leaves");
    let then_w: Vec<f32> = leaves.iter().flat_map(|(w, _)| w.clone()).collect();
    let then_b: Vec<f32> = leaves.iter().flat_map(|(_, b)| b.clone()).collect();
    program_from_values(
        ProgramShape {
            cells: CellKind::Linear,
            depths: vec![5],
            leaf: Default::default(),
        },
        S_D,
        S_A,
        &[
            ("cond.theta", theta),
            ("cond.bias", bias),
            ("then.weight", then_w),
            ("then.bias", then_b),
            ("else.weight", else_w),
            ("else.bias", else_b),
        ],
    )
}

// ---------------------------------------------------------------------------------------------
// Hanoi: three GRU conditions

const T_D: usize = 9;
const T_A: usize = 6;
const COUNT_A: usize = 0;
const TOP: [usize; 3] = [1, 4, 7];

/// The action moving the top disc of peg `from` onto peg `to` (SPEC §1.1's numbering).
fn hanoi_move(from: usize, to: usize) -> usize {
    [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)]
        .iter()
        .position(|&m| m == (from, to))
        .expect("two different pegs")
}

/// Hanoi goal `any`, depth 4, one program for every n (1 to 12): the iterative rule. Odd moves
/// move the smallest disc one peg along the cycle A→B→C→A (the tower ends on B for odd n, on C
/// for even n: both are the goal); even moves make the only legal move between the two other
/// pegs. GRU units (PyTorch's gates; update gates closed, z ≈ 2e−9, so h ← n):
/// ```text
/// h0 ← tanh(5 − 15·r·h0),  r = σ(400·(0.96 − count_A))
///     a toggle +1, −1, +1, …; at the start state (count_A = 1, and only there: otherwise
///     count_A ≤ 11/12) r ≈ 0 forces h0 = +1, so each episode starts on an odd move whatever
///     state the last one left (the hidden state is carried across episodes)
/// h1 ← tanh(60·(top_B − top_A) − 130 + 130·r),  r = σ(200·(top_C − top_A))
///     > 0 iff the smallest disc is on A: the reset gate makes the AND of top_A < top_C and
///     top_A < top_B (tops differ by ≥ 1/12, 60/12 = 5)
/// h2 ← the same for B: > 0 iff the smallest disc is on B
/// if h0 > 0 then the smallest disc along the cycle (score of X→next(X): −10·top_X)
/// else if h1 > 0 then the legal one of B→C, C→B (score of X→Y: 10·(top_Y − top_X))
/// else if h2 > 0 then the legal one of A→C, C→A
/// else the legal one of A→B, B→A
/// ```
pub fn hanoi() -> Result<ProgramActor> {
    const K: usize = 3;
    let row = |gate: usize, unit: usize| gate * K + unit;
    let (mut w_ih, mut b_ih) = (vec![0.0f32; 3 * K * T_D], vec![0.0f32; 3 * K]);
    let (mut w_hh, mut b_hh) = (vec![0.0f32; 3 * K], vec![0.0f32; 3 * K]);
    let (r, z, n) = (0, 1, 2);
    for unit in 0..K {
        b_ih[row(z, unit)] = -20.0;
    }
    // Unit 0: the parity toggle.
    w_ih[row(r, 0) * T_D + COUNT_A] = -400.0;
    b_ih[row(r, 0)] = 400.0 * 0.96;
    b_ih[row(n, 0)] = 5.0;
    w_hh[row(n, 0)] = -15.0;
    // Units 1 and 2: the smallest disc is on A (resp. B).
    for (unit, here, other, third) in [(1, 0, 1, 2), (2, 1, 0, 2)] {
        w_ih[row(n, unit) * T_D + TOP[other]] = 60.0;
        w_ih[row(n, unit) * T_D + TOP[here]] = -60.0;
        b_ih[row(n, unit)] = -130.0;
        b_hh[row(n, unit)] = 130.0;
        w_ih[row(r, unit) * T_D + TOP[third]] = 200.0;
        w_ih[row(r, unit) * T_D + TOP[here]] = -200.0;
    }
    // Leaves: linear scores; unlisted actions are ruled out.
    let leaf = |scores: &[(usize, &[(usize, f32)])]| -> (Vec<f32>, Vec<f32>) {
        let mut w = vec![0.0f32; T_A * T_D];
        let mut b = vec![-100.0f32; T_A];
        for &(action, terms) in scores {
            b[action] = 0.0;
            for &(feature, weight) in terms {
                w[action * T_D + feature] += weight;
            }
        }
        (w, b)
    };
    let cycle: Vec<(usize, Vec<(usize, f32)>)> = [(0, 1), (1, 2), (2, 0)]
        .iter()
        .map(|&(x, y)| (hanoi_move(x, y), vec![(TOP[x], -10.0)]))
        .collect();
    let between = |x: usize, y: usize| -> Vec<(usize, Vec<(usize, f32)>)> {
        vec![
            (hanoi_move(x, y), vec![(TOP[y], 10.0), (TOP[x], -10.0)]),
            (hanoi_move(y, x), vec![(TOP[x], 10.0), (TOP[y], -10.0)]),
        ]
    };
    let as_refs = |v: &[(usize, Vec<(usize, f32)>)]| -> (Vec<f32>, Vec<f32>) {
        let refs: Vec<(usize, &[(usize, f32)])> = v.iter().map(|(a, t)| (*a, t.as_slice())).collect();
        leaf(&refs)
    };
    let leaves = [
        as_refs(&cycle),
        as_refs(&between(1, 2)),
        as_refs(&between(0, 2)),
        as_refs(&between(0, 1)),
    ];
    let then_w: Vec<f32> = leaves[..3].iter().flat_map(|(w, _)| w.clone()).collect();
    let then_b: Vec<f32> = leaves[..3].iter().flat_map(|(_, b)| b.clone()).collect();
    let (else_w, else_b) = leaves[3].clone();
    program_from_values(
        ProgramShape {
            cells: CellKind::Gru,
            depths: vec![K + 1],
            leaf: Default::default(),
        },
        T_D,
        T_A,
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
