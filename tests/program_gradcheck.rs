//! Issue 4, "Must show: gradients of the graph (both cell kinds, W and φ) match finite
//! differences". The search graph of graph depth 4 (programs of depth 1…3, two condition cells,
//! three else leaves, two stop/continue pairs) over 4 features and 3 actions, every parameter set
//! to a random value in [−1, 1]; the loss is L = Σ_{n,a} w_{n,a}·log π(a | s_n) over a batch of 6
//! random observations with fixed random weights w. candle's gradient of L with respect to every
//! scalar parameter (cells φ and architecture weights W) must equal the central difference
//! (L(p + h) − L(p − h)) / 2h.
//!
//! The actor's variables are f32 (ProgramActor hard-codes DType::F32), so the check runs in f32:
//! h = 1e-2 keeps the rounding error of the difference (≈ ε_f32·|L|/h ≈ 1e-4 for |L| ≈ 20) and its
//! truncation error (h²/6·|L'''| ≈ 1e-4) both far below the tolerance, which is
//! |g − fd| ≤ 2e-2·max(|g|, |fd|) + 2e-3: 2 % relative, because f32 and the GRU's rational tanh
//! (its backward uses 1 − tanh², the derivative of the exact tanh, not of the 1e-6-accurate
//! rational fit) make the two disagree at the 1e-3 level, plus an absolute floor of 2e-3 for
//! gradients that are nearly zero. A wrong gradient (a missing path, a wrong sign, a wrong
//! factor of β) is off by far more than that; `a_deliberately_wrong_gradient_fails` shows the
//! comparison catches a 5 % error in any gradient above 0.1. Measured: the worst error is
//! 6e-4 of the gradient's size (linear) and 3e-4 (GRU), 30× inside the tolerance.

use candle_core::{Device, Tensor};
use metaprl::policy::program::{CellKind, ProgramActor, ProgramShape};
use metaprl::policy::{Actor, Sequences};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 4;
const ACTIONS: usize = 3;
const BATCH: usize = 6;
const GRAPH_DEPTH: usize = 4;
const H: f32 = 1e-2;
const RTOL: f32 = 2e-2;
const ATOL: f32 = 2e-3;

struct Problem {
    actor: ProgramActor,
    obs: Tensor,
    weights: Tensor,
    seq: Option<Sequences>,
}

fn problem(cells: CellKind, seed: u64) -> Problem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut actor = ProgramActor::new(ProgramShape::search(cells, GRAPH_DEPTH), OBS, ACTIONS, &mut rng).unwrap();
    assert_eq!(actor.shape().depths, [1, 2, 3]);
    let flat: Vec<f32> = (0..actor.params().len()).map(|_| rng.random_range(-1.0..1.0)).collect();
    actor.params().set_flat(&flat).unwrap();
    actor.sync().unwrap();
    let obs: Vec<f32> = (0..BATCH * OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
    let weights: Vec<f32> = (0..BATCH * ACTIONS).map(|_| rng.random_range(-1.0..1.0)).collect();
    let k = actor.shape().conditions();
    // Two chunks of three steps, each from its own non-zero start state, so the gradient flows
    // through h0 and through the recurrence across steps.
    let seq = (cells == CellKind::Gru).then(|| Sequences {
        lengths: vec![3, 3],
        h0: (0..2 * k).map(|_| rng.random_range(-0.8..0.8)).collect(),
    });
    Problem {
        actor,
        obs: Tensor::from_slice(&obs, (BATCH, OBS), &Device::Cpu).unwrap(),
        weights: Tensor::from_slice(&weights, (BATCH, ACTIONS), &Device::Cpu).unwrap(),
        seq,
    }
}

fn loss(p: &Problem) -> Tensor {
    let lp = p.actor.log_probs(&p.obs, p.seq.as_ref()).unwrap();
    assert_eq!(lp.dims(), [BATCH, ACTIONS]);
    (lp * &p.weights).unwrap().sum_all().unwrap()
}

fn loss_value(p: &Problem) -> f32 {
    loss(p).to_scalar::<f32>().unwrap()
}

/// (names of each scalar, candle's gradient, the central differences).
fn gradients(p: &Problem) -> (Vec<String>, Vec<f32>, Vec<f32>) {
    let params = p.actor.params();
    let grads = loss(p).backward().unwrap();
    let mut analytic = Vec::new();
    params.grads_flat(&grads, &mut analytic).unwrap();
    let base = params.to_flat().unwrap();
    let mut numeric = Vec::with_capacity(base.len());
    for i in 0..base.len() {
        let mut x = base.clone();
        x[i] = base[i] + H;
        params.set_flat(&x).unwrap();
        let plus = loss_value(p);
        x[i] = base[i] - H;
        params.set_flat(&x).unwrap();
        let minus = loss_value(p);
        numeric.push((plus - minus) / (2.0 * H));
    }
    params.set_flat(&base).unwrap();
    let names = params
        .names()
        .iter()
        .zip(params.vars())
        .flat_map(|(n, v)| (0..v.elem_count()).map(move |j| format!("{n}[{j}]")))
        .collect();
    (names, analytic, numeric)
}

fn close(g: f32, fd: f32) -> bool {
    (g - fd).abs() <= RTOL * g.abs().max(fd.abs()) + ATOL
}

fn check(cells: CellKind, expected_params: usize) {
    for seed in [1, 2] {
        let p = problem(cells, seed);
        let (names, g, fd) = gradients(&p);
        assert_eq!(g.len(), expected_params, "{cells:?}: parameter count");
        assert_eq!(names.len(), g.len());
        let mut bad = Vec::new();
        let mut worst = 0.0f32;
        for i in 0..g.len() {
            let rel = (g[i] - fd[i]).abs() / (g[i].abs().max(fd[i].abs()) + ATOL / RTOL);
            worst = worst.max(rel);
            if !close(g[i], fd[i]) {
                bad.push(format!("{}: candle {} vs fd {}", names[i], g[i], fd[i]));
            }
        }
        eprintln!(
            "{cells:?} seed {seed}: {} scalars, worst scaled error {worst:.2e}",
            g.len()
        );
        assert!(
            bad.is_empty(),
            "{cells:?} seed {seed}: {} gradients differ:\n{}",
            bad.len(),
            bad.join("\n")
        );
        // The check is not vacuous: every variable (cells φ and architecture W alike) gets a
        // gradient of real size from both methods.
        let mut at = 0;
        for (name, var) in p.actor.params().names().iter().zip(p.actor.params().vars()) {
            let n = var.elem_count();
            let largest = fd[at..at + n].iter().fold(0.0f32, |m, x| m.max(x.abs()));
            assert!(
                largest > 1e-2,
                "{cells:?}: {name} has no gradient (largest |fd| {largest})"
            );
            at += n;
        }
        let arch_names: Vec<&String> = p.actor.arch_params().names().iter().collect();
        assert_eq!(arch_names, ["arch.logits"]);
        assert!(names.iter().filter(|n| n.starts_with("arch.logits")).count() == 4);
    }
}

/// Linear cells: cond.theta 2×4 + cond.bias 2, then 6×4 + 6, else 9×4 + 9, arch 2×2 = 89.
#[test]
fn linear_graph_gradients_match_finite_differences() {
    check(CellKind::Linear, 8 + 2 + 24 + 6 + 36 + 9 + 4);
}

/// GRU cells over two chunks of three steps: w_ih 6×4, b_ih 6, w_hh 6, b_hh 6, read a 2, b 2,
/// then the same leaves and W as above: 125 scalars.
#[test]
fn gru_graph_gradients_match_finite_differences_through_the_recurrence() {
    check(CellKind::Gru, 24 + 6 + 6 + 6 + 2 + 2 + 24 + 6 + 36 + 9 + 4);
}

/// The GRU's gradient really goes through the recurrence: the loss of the second chunk depends
/// on its h0 and on w_hh (a feed-forward model would make them irrelevant), and the recurrent
/// weights' gradients from candle match the differences (checked above) and are not zero.
#[test]
fn gru_loss_depends_on_start_state_and_recurrent_weights() {
    let mut p = problem(CellKind::Gru, 3);
    let l0 = loss_value(&p);
    let seq = p.seq.as_mut().unwrap();
    seq.h0[2] += 0.5; // the second chunk's first cell
    let l1 = loss_value(&p);
    assert!((l1 - l0).abs() > 1e-3, "h0 of chunk 2 has no effect: {l0} vs {l1}");
    let (names, g, _) = gradients(&p);
    let whh: f32 = names
        .iter()
        .zip(&g)
        .filter(|(n, _)| n.starts_with("cond.gru.w_hh"))
        .map(|(_, g)| g.abs())
        .sum();
    assert!(whh > 1e-2, "w_hh gets no gradient ({whh})");
}

/// The comparison has teeth: a 5 % error in any gradient larger than 0.1 fails it, and so does a
/// sign error in any gradient larger than the absolute floor.
#[test]
fn a_deliberately_wrong_gradient_fails() {
    for cells in [CellKind::Linear, CellKind::Gru] {
        let p = problem(cells, 1);
        let (names, g, fd) = gradients(&p);
        let sizable: Vec<usize> = (0..g.len()).filter(|&i| fd[i].abs() > 0.1).collect();
        assert!(
            sizable.len() >= 20,
            "{cells:?}: only {} gradients above 0.1",
            sizable.len()
        );
        for &i in &sizable {
            assert!(
                !close(1.05 * g[i], fd[i]),
                "{cells:?}: a 5 % error in {} ({}) passes",
                names[i],
                g[i]
            );
        }
        for i in (0..g.len()).filter(|&i| fd[i].abs() > ATOL) {
            assert!(
                !close(-g[i], fd[i]),
                "{cells:?}: a sign error in {} ({}) passes",
                names[i],
                g[i]
            );
        }
    }
}
