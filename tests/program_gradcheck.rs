//! Issue 4, "Must show: gradients of the graph (both cell kinds, W and φ) match finite
//! differences", and issue 10 (the hand-written backward pass, checked in f64). The search graph
//! of graph depth 4 (programs of depth 1…3, two condition cells, three else leaves, two
//! stop/continue pairs) over 4 features and 3 actions, and an extracted depth-3 program, every
//! parameter set to a random value in [−1, 1]; the loss is L = Σ_{n,a} w_{n,a}·log π(a | s_n)
//! over a batch of 6 random observations with fixed random weights w (PPO reaches an actor only
//! through such a gradient with respect to its log-probabilities). The hand-written gradient of
//! L with respect to every scalar parameter (cells φ and architecture weights W) must equal the
//! central difference (L(p + h) − L(p − h)) / 2h in f64: h = 1e-6, |g − fd| ≤ 1e-6·max(|g|,
//! |fd|) + 1e-9 (the difference's own error is about 1e-10 here). GRU cells run over two chunks
//! of three steps from non-zero start states, so the check covers backpropagation through time.

mod common;

use common::grad::{assert_close, central_differences, scalar_names};
use metaprl::policy::program::{CellKind, Graph, GraphTape, LeafKind, ProgramActor, ProgramShape};
use metaprl::policy::{Actor, ActorPass, Sequences};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 4;
const ACTIONS: usize = 3;
const BATCH: usize = 6;
const GRAPH_DEPTH: usize = 4;
const H: f64 = 1e-6;
const RTOL: f64 = 1e-6;
const ATOL: f64 = 1e-9;

struct Problem {
    actor: ProgramActor,
    actions: usize,
    p: Vec<f64>,
    obs: Vec<f64>,
    weights: Vec<f64>,
    seq: Option<Sequences>,
}

fn problem(cells: CellKind, seed: u64, extracted: Option<usize>) -> Problem {
    problem_of(cells, LeafKind::Standard, (OBS, ACTIONS), seed, extracted)
}

/// A problem of `obs` features and `actions` actions with `leaf` leaves.
fn problem_of(
    cells: CellKind,
    leaf: LeafKind,
    (obs, actions): (usize, usize),
    seed: u64,
    extracted: Option<usize>,
) -> Problem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let shape = ProgramShape::search(cells, GRAPH_DEPTH).with_leaf(leaf);
    let graph = ProgramActor::new(shape, obs, actions, &mut rng);
    assert_eq!(graph.shape().depths, [1, 2, 3]);
    let actor = match extracted {
        Some(depth) => graph.extract(Some(depth), &mut rng).unwrap(),
        None => graph,
    };
    let p: Vec<f64> = (0..actor.params().len()).map(|_| rng.random_range(-1.0..1.0)).collect();
    let obs: Vec<f64> = (0..BATCH * obs).map(|_| rng.random_range(-1.0..1.0)).collect();
    let weights: Vec<f64> = (0..BATCH * actions).map(|_| rng.random_range(-1.0..1.0)).collect();
    let k = actor.shape().conditions();
    // Two chunks of three steps, each from its own non-zero start state, so the gradient flows
    // through the recurrence across steps and the chunk boundary cuts it.
    let seq = (cells == CellKind::Gru).then(|| Sequences {
        lengths: vec![3, 3],
        h0: (0..2 * k).map(|_| rng.random_range(-0.8..0.8)).collect(),
    });
    Problem {
        actor,
        actions,
        p,
        obs,
        weights,
        seq,
    }
}

fn graph(p: &Problem) -> &Graph {
    p.actor.graph()
}

fn loss_at(pr: &Problem, p: &[f64]) -> f64 {
    let mut tape = GraphTape::<f64>::default();
    let lp = graph(pr).log_probs(p, &pr.obs, pr.seq.as_ref(), &mut tape);
    assert_eq!(lp.len(), BATCH * pr.actions);
    lp.iter().zip(&pr.weights).map(|(l, w)| l * w).sum()
}

/// The hand-written gradient of L, restricted to `group` when given.
fn gradient(pr: &Problem, group: Option<usize>) -> Vec<f64> {
    let mut tape = GraphTape::<f64>::default();
    graph(pr).log_probs(&pr.p, &pr.obs, pr.seq.as_ref(), &mut tape);
    let mut g = vec![0.0; pr.p.len()];
    graph(pr).backward(&pr.p, &mut tape, &pr.weights, &mut g, group);
    g
}

fn check(cells: CellKind, extracted: Option<usize>, expected_params: usize) {
    check_leaves(
        cells,
        LeafKind::Standard,
        (OBS, ACTIONS),
        extracted,
        expected_params,
        ATOL,
    );
}

fn check_leaves(
    cells: CellKind,
    leaf: LeafKind,
    sizes: (usize, usize),
    extracted: Option<usize>,
    expected_params: usize,
    atol: f64,
) {
    for seed in [1, 2] {
        let pr = problem_of(cells, leaf, sizes, seed, extracted);
        let g = gradient(&pr, None);
        assert_eq!(g.len(), expected_params, "{cells:?}: parameter count");
        let fd = central_differences(&pr.p, H, |p| loss_at(&pr, p));
        let names = scalar_names(pr.actor.params());
        let what = format!("{cells:?} {leaf:?} leaves, extracted {extracted:?} seed {seed}");
        let worst = assert_close(&what, &names, &g, &fd, RTOL, atol);
        eprintln!(
            "{what}: {} scalars, worst relative error vs finite differences {worst:.2e}",
            g.len()
        );
        // The check is not vacuous: every tensor (cells φ and architecture W alike) gets a
        // gradient of real size.
        for v in pr.actor.params().views().iter().filter(|v| !v.is_empty()) {
            let largest = fd[v.range()].iter().fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(
                largest > 1e-3,
                "{what}: {} has no gradient (largest |fd| {largest})",
                v.name
            );
        }
        // Restricted to one group, the backward pass gives that group's gradient exactly and
        // zeros elsewhere (the bilevel search trains one group at a time).
        let groups = pr.actor.groups();
        for (gi, range) in groups.iter().enumerate() {
            let only = gradient(&pr, Some(gi));
            for i in 0..g.len() {
                let want = if range.contains(&i) { g[i] } else { 0.0 };
                assert_eq!(only[i], want, "{what}: group {gi}, {}", names[i]);
            }
        }
        assert_eq!(groups[1].len(), if extracted.is_some() { 0 } else { 4 }, "{what}: W");
    }
}

/// Linear cells: cond.theta 2×4 + cond.bias 2, then 6×4 + 6, else 9×4 + 9, arch 2×2 = 89.
#[test]
fn linear_graph_gradients_match_finite_differences() {
    check(CellKind::Linear, None, 8 + 2 + 24 + 6 + 36 + 9 + 4);
}

/// GRU cells over two chunks of three steps: w_ih 6×4, b_ih 6, w_hh 6, b_hh 6, read a 2, b 2,
/// then the same leaves and W as above: 125 scalars.
#[test]
fn gru_graph_gradients_match_finite_differences_through_the_recurrence() {
    check(CellKind::Gru, None, 24 + 6 + 6 + 6 + 2 + 2 + 24 + 6 + 36 + 9 + 4);
}

/// The extracted depth-3 programs (the same cells and then-leaves, one else leaf, no W) and
/// depth-1 programs (a single leaf, no condition).
#[test]
fn extracted_program_gradients_match_finite_differences() {
    check(CellKind::Linear, Some(3), 8 + 2 + 24 + 6 + 12 + 3);
    check(CellKind::Gru, Some(3), 24 + 6 + 6 + 6 + 2 + 2 + 24 + 6 + 12 + 3);
    check(CellKind::Linear, Some(1), 12 + 3);
    check(CellKind::Gru, Some(1), 12 + 3);
}

/// Move-shared leaves over Hanoi's 9 features and 6 moves (10 weights per leaf, the leaves'
/// gradient the sum over the moves that share each weight): the search graph and an extracted
/// depth-3 program, both cell kinds. Linear cells: θ 2×9 + 2, then 2×10, else 3×10, W 4. The
/// loss sums twice as many log-probabilities of larger size as the 4-feature problems', so the
/// differences' own rounding (≈ 1e-16·|L|/h) allows an absolute 2e-8.
#[test]
fn move_shared_leaf_gradients_match_finite_differences() {
    let (hanoi, atol) = ((9, 6), 2e-8);
    check_leaves(
        CellKind::Linear,
        LeafKind::Shared,
        hanoi,
        None,
        18 + 2 + 20 + 30 + 4,
        atol,
    );
    check_leaves(
        CellKind::Linear,
        LeafKind::Shared,
        hanoi,
        Some(3),
        18 + 2 + 20 + 10,
        atol,
    );
    let gru = 54 + 6 + 6 + 6 + 2 + 2;
    check_leaves(CellKind::Gru, LeafKind::Shared, hanoi, None, gru + 20 + 30 + 4, atol);
    check_leaves(CellKind::Gru, LeafKind::Shared, hanoi, Some(3), gru + 20 + 10, atol);
}

/// The GRU's gradient really goes through the recurrence: the loss of the second chunk depends
/// on its h0 and on w_hh (a feed-forward model would make them irrelevant), and w_hh's
/// gradient (checked against the differences above) is not zero.
#[test]
fn gru_loss_depends_on_start_state_and_recurrent_weights() {
    let mut pr = problem(CellKind::Gru, 3, None);
    let l0 = loss_at(&pr, &pr.p);
    pr.seq.as_mut().unwrap().h0[2] += 0.5; // the second chunk's first cell
    let l1 = loss_at(&pr, &pr.p);
    assert!((l1 - l0).abs() > 1e-3, "h0 of chunk 2 has no effect: {l0} vs {l1}");
    let g = gradient(&pr, None);
    let whh: f64 = g[pr.actor.params().range("cond.gru.w_hh")]
        .iter()
        .map(|g| g.abs())
        .sum();
    assert!(whh > 1e-2, "w_hh gets no gradient ({whh})");
}

/// The comparison has teeth: a 0.1 % error in any gradient larger than 0.01 fails it.
#[test]
fn a_deliberately_wrong_gradient_fails() {
    for cells in [CellKind::Linear, CellKind::Gru] {
        let pr = problem(cells, 1, None);
        let g = gradient(&pr, None);
        let fd = central_differences(&pr.p, H, |p| loss_at(&pr, p));
        let sizable: Vec<usize> = (0..g.len()).filter(|&i| fd[i].abs() > 0.01).collect();
        assert!(
            sizable.len() >= 40,
            "{cells:?}: only {} gradients above 0.01",
            sizable.len()
        );
        for &i in &sizable {
            let wrong = 1.001 * g[i];
            assert!((wrong - fd[i]).abs() > RTOL * wrong.abs().max(fd[i].abs()) + ATOL);
        }
    }
}

/// The W-only backward (the cells frozen) skips the chain's backward and sums d log v on its
/// own: in the training precision, over a minibatch of 67 rows (eight full 8-row blocks and
/// three single rows, the two paths of the chain), it equals the full backward's W entries bit
/// for bit, and leaves every φ entry zero. Both cell kinds; the GRU over chunks of 30 and 37.
#[test]
fn architecture_only_backward_equals_the_full_one_bit_for_bit() {
    const ROWS: usize = 67;
    for cells in [CellKind::Linear, CellKind::Gru] {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let actor = ProgramActor::new(ProgramShape::search(cells, 6), OBS, ACTIONS, &mut rng);
        let g = actor.graph();
        let p: Vec<f32> = (0..actor.params().len()).map(|_| rng.random_range(-1.0..1.0)).collect();
        let obs: Vec<f32> = (0..ROWS * OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        let d_out: Vec<f32> = (0..ROWS * ACTIONS).map(|_| rng.random_range(-1.0..1.0)).collect();
        let k = actor.shape().conditions();
        let seq = (cells == CellKind::Gru).then(|| Sequences {
            lengths: vec![30, 37],
            h0: (0..2 * k).map(|_| rng.random_range(-0.8..0.8)).collect(),
        });
        let grad = |group: Option<usize>| {
            let mut tape = GraphTape::<f32>::default();
            g.log_probs(&p, &obs, seq.as_ref(), &mut tape);
            let mut out = vec![f32::NAN; p.len()];
            g.backward(&p, &mut tape, &d_out, &mut out, group);
            out
        };
        let (full, w_only) = (grad(None), grad(Some(1)));
        let w = g.groups()[1].clone();
        assert_eq!(w.len(), 8, "{cells:?}: four stop/continue pairs");
        for i in 0..p.len() {
            let want = if w.contains(&i) { full[i] } else { 0.0 };
            assert_eq!(w_only[i].to_bits(), want.to_bits(), "{cells:?}: parameter {i}");
        }
        assert!(full[w].iter().all(|x| x.abs() > 1e-6), "{cells:?}: W has a gradient");
    }
}

/// While W trains alone, PPO computes each depth's π of the whole buffer once
/// (`precompute_depths`) and each minibatch only mixes them with the current W
/// (`log_probs_frozen`): the log-probabilities and W's gradient equal, bit for bit, the full
/// forward and backward on the same rows. A buffer of 4 chunks (GRU: each from its own start
/// state) and a minibatch of chunks 2 and 0 in that order, 67 rows in all.
#[test]
fn precomputed_depths_give_the_full_forward_bit_for_bit() {
    let chunks = [(0, 20), (20, 18), (38, 29), (67, 16)];
    let rows = 83;
    for cells in [CellKind::Linear, CellKind::Gru] {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let actor = ProgramActor::new(ProgramShape::search(cells, 6), OBS, ACTIONS, &mut rng);
        let g = actor.graph();
        let k = actor.shape().conditions();
        let mut p: Vec<f32> = (0..actor.params().len()).map(|_| rng.random_range(-1.0..1.0)).collect();
        let obs: Vec<f32> = (0..rows * OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        let h0: Vec<f32> = (0..chunks.len() * k).map(|_| rng.random_range(-0.8..0.8)).collect();
        let recurrent = cells == CellKind::Gru;
        let seq_of = |picked: &[usize]| {
            recurrent.then(|| Sequences {
                lengths: picked.iter().map(|&c| chunks[c].1).collect(),
                h0: picked.iter().flat_map(|&c| h0[c * k..(c + 1) * k].to_vec()).collect(),
            })
        };
        let mut frozen = GraphTape::<f32>::default();
        g.precompute_depths(&p, &obs, seq_of(&[0, 1, 2, 3]).as_ref(), &mut frozen);
        // W moves between minibatches; the cells do not.
        for w in g.groups()[1].clone() {
            p[w] = rng.random_range(-2.0..2.0);
        }
        let picked = [2, 0];
        let batch_rows: Vec<usize> = picked
            .iter()
            .flat_map(|&c| chunks[c].0..chunks[c].0 + chunks[c].1)
            .collect();
        let batch_obs: Vec<f32> = batch_rows
            .iter()
            .flat_map(|&r| obs[r * OBS..(r + 1) * OBS].to_vec())
            .collect();
        let mut full = GraphTape::<f32>::default();
        let want = g
            .log_probs(&p, &batch_obs, seq_of(&picked).as_ref(), &mut full)
            .to_vec();
        let got = g.log_probs_frozen(&p, &batch_rows, &mut frozen).to_vec();
        assert_eq!(got.len(), 49 * ACTIONS);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&got), bits(&want), "{cells:?}: log-probabilities");
        let d_out: Vec<f32> = (0..got.len()).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (mut g_full, mut g_frozen) = (vec![0.0; p.len()], vec![0.0; p.len()]);
        g.backward(&p, &mut full, &d_out, &mut g_full, Some(1));
        g.backward(&p, &mut frozen, &d_out, &mut g_frozen, Some(1));
        assert_eq!(bits(&g_frozen), bits(&g_full), "{cells:?}: W's gradient");
        assert!(g_full[g.groups()[1].clone()].iter().any(|x| x.abs() > 1e-6));
    }
}
