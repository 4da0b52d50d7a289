//! Issue 10, "verified against the candle graph": the hand-written training passes give the
//! loss and every gradient that the candle graph they replaced gives (kept in
//! `tests/reference`), on random inputs and random parameters: the PPO loss of a minibatch
//! through the MLP actor and critic, and through the program policies (linear and GRU cells,
//! search graph and extracted program) with the MLP critic. In f64 both sides agree to 1e-10;
//! in f32 (fast tanh on both sides) to 1e-5 of each entry, with an absolute floor of 1e-5 of
//! the network's largest gradient entry for entries near zero.

mod common;
mod reference;

use candle_core::{DType, Device, Tensor};
use common::grad::{assert_close, scalar_names};
use metaprl::algo::{LossInputs, PpoConfig, ppo_loss};
use metaprl::nn::{Float, ParamSet};
use metaprl::policy::program::{CellKind, LeafKind, ProgramActor, ProgramShape};
use metaprl::policy::{Actor, ActorPass, Mlp, MlpActor, MlpTape, Sequences, critic};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reference::Vars;

const OBS: usize = 12;
const ACTIONS: usize = 6;

struct Case {
    name: String,
    obs_dim: usize,
    actor_params: ParamSet,
    critic: Mlp,
    /// Random values for every actor and critic parameter.
    pa: Vec<f64>,
    pc: Vec<f64>,
    obs: Vec<f64>,
    seq: Option<Sequences>,
    actions: Vec<u32>,
    ratios: Vec<f64>,
    advantages: Vec<f64>,
    returns: Vec<f64>,
}

/// The loss and both gradients from the hand-written passes, in `F`.
fn hand_written<F: Float, P: ActorPass>(pass: &P, c: &Case, old: &[f64]) -> (f64, Vec<f64>, Vec<f64>) {
    let cast = |x: &[f64]| x.iter().map(|&v| F::from_f64(v)).collect::<Vec<F>>();
    let (pa, pc, obs) = (cast(&c.pa), cast(&c.pc), cast(&c.obs));
    let n = c.actions.len();
    let mut tape = P::Tape::<F>::default();
    let mut ctape = MlpTape::<F>::default();
    let lp = pass.log_probs(&pa, &obs, c.seq.as_ref(), &mut tape).to_vec();
    let values = c.critic.shape().forward(&pc, &obs, n, &mut ctape).to_vec();
    let (old, adv, ret) = (cast(old), cast(&c.advantages), cast(&c.returns));
    let inputs = LossInputs {
        log_probs: &lp,
        values: &values,
        actions: &c.actions,
        old_log_probs: &old,
        advantages: &adv,
        returns: &ret,
    };
    let (mut d_lp, mut d_v) = (vec![F::ZERO; lp.len()], vec![F::ZERO; n]);
    let l = ppo_loss(&inputs, &PpoConfig::default(), &mut d_lp, &mut d_v);
    let (mut ga, mut gc) = (vec![F::ZERO; pa.len()], vec![F::ZERO; pc.len()]);
    pass.backward(&pa, &mut tape, &d_lp, &mut ga, None);
    c.critic.shape().backward(&pc, &mut ctape, &d_v, &mut gc);
    let up = |x: &[F]| x.iter().map(|v| v.to_f64()).collect::<Vec<f64>>();
    (l.total, up(&ga), up(&gc))
}

/// The same from the candle graph in `dtype`; `actor` builds log π from the variables.
fn candle(
    c: &Case,
    dtype: DType,
    old: &[f64],
    actor: impl Fn(&Vars, &Tensor) -> candle_core::Result<Tensor>,
) -> (f64, Vec<f64>, Vec<f64>) {
    let va = Vars::new(&c.actor_params, &c.pa, dtype);
    let vc = Vars::new(c.critic.params(), &c.pc, dtype);
    let n = c.actions.len();
    let obs = Tensor::from_slice(&c.obs, (n, c.obs_dim), &Device::Cpu)
        .unwrap()
        .to_dtype(dtype)
        .unwrap();
    let lp = actor(&va, &obs).unwrap();
    let values = reference::mlp(&vc, &obs).unwrap().squeeze(1).unwrap();
    let total = reference::ppo_total(
        &lp,
        &values,
        &c.actions,
        old,
        &c.advantages,
        &c.returns,
        &PpoConfig::default(),
    )
    .unwrap();
    let grads = total.backward().unwrap();
    let total = reference::flat(&total)[0];
    (total, va.grads(&grads), vc.grads(&grads))
}

/// Old log-probabilities that give the case's ratios under the f64 hand-written policy.
fn old_log_probs<P: ActorPass>(pass: &P, c: &Case) -> Vec<f64> {
    let mut tape = P::Tape::<f64>::default();
    let lp = pass.log_probs(&c.pa, &c.obs, c.seq.as_ref(), &mut tape);
    (0..c.actions.len())
        .map(|i| lp[i * ACTIONS + c.actions[i] as usize] - c.ratios[i].ln())
        .collect()
}

fn compare<P: ActorPass>(pass: &P, c: &Case, actor: impl Fn(&Vars, &Tensor) -> candle_core::Result<Tensor>) {
    let old = old_log_probs(pass, c);
    let names_a = scalar_names(&c.actor_params);
    let names_c = scalar_names(c.critic.params());
    // f64: the same arithmetic up to summation order.
    let (l, ga, gc) = hand_written::<f64, P>(pass, c, &old);
    let (lr, gar, gcr) = candle(c, DType::F64, &old, &actor);
    assert!(
        (l - lr).abs() <= 1e-12 * lr.abs().max(1.0),
        "{}: loss {l} vs {lr}",
        c.name
    );
    let wa64 = assert_close(&format!("{} actor f64", c.name), &names_a, &ga, &gar, 1e-10, 1e-14);
    let wc64 = assert_close(&format!("{} critic f64", c.name), &names_c, &gc, &gcr, 1e-10, 1e-14);
    // f32: both sides round differently; the floor is relative to the largest entry.
    let (l, ga, gc) = hand_written::<f32, P>(pass, c, &old);
    let (lr, gar, gcr) = candle(c, DType::F32, &old, &actor);
    assert!(
        (l - lr).abs() <= 1e-5 * lr.abs().max(1.0),
        "{}: f32 loss {l} vs {lr}",
        c.name
    );
    let floor = |g: &[f64]| 1e-5 * g.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let wa32 = assert_close(&format!("{} actor f32", c.name), &names_a, &ga, &gar, 1e-5, floor(&gar));
    let wc32 = assert_close(
        &format!("{} critic f32", c.name),
        &names_c,
        &gc,
        &gcr,
        1e-5,
        floor(&gcr),
    );
    // Not vacuous: the gradients are of real size, the loss is not trivial.
    assert!(floor(&gar) > 1e-7 && floor(&gcr) > 1e-7, "{}: tiny gradients", c.name);
    eprintln!(
        "{}: worst relative difference vs candle: f64 actor {wa64:.1e} critic {wc64:.1e}; f32 actor {wa32:.1e} critic {wc32:.1e}",
        c.name
    );
}

/// A case with `n` random observations, every parameter uniform in ±`spread`.
fn case(
    name: &str,
    actor_params: &ParamSet,
    seq: Option<Sequences>,
    n: usize,
    spread: f64,
    rng: &mut ChaCha8Rng,
) -> Case {
    case_of(OBS, name, actor_params, seq, (n, spread), rng)
}

/// [`case`] over `obs_dim` features.
fn case_of(
    obs_dim: usize,
    name: &str,
    actor_params: &ParamSet,
    seq: Option<Sequences>,
    (n, spread): (usize, f64),
    rng: &mut ChaCha8Rng,
) -> Case {
    let critic = critic(obs_dim, &[64, 64], rng);
    let mut random = |len: usize, s: f64| -> Vec<f64> { (0..len).map(|_| rng.random_range(-s..s)).collect() };
    let pa = random(actor_params.len(), spread);
    // The critic's weights near their init scale (1/√fan-in), so values stay O(1).
    let pc = random(critic.params().len(), 0.2);
    let obs = random(n * obs_dim, 1.5);
    let returns = random(n, 3.0);
    let advantages = random(n, 2.0);
    Case {
        name: name.into(),
        obs_dim,
        actor_params: actor_params.clone(),
        critic,
        pa,
        pc,
        obs,
        seq,
        actions: (0..n).map(|_| rng.random_range(0..ACTIONS as u32)).collect(),
        ratios: (0..n).map(|_| rng.random_range(0.6..1.5)).collect(),
        advantages,
        returns,
    }
}

#[test]
fn mlp_actor_critic_matches_candle() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let actor = MlpActor::new(OBS, &[64, 64], ACTIONS, &mut rng);
    let c = case("MLP 64-64", actor.params(), None, 64, 0.3, &mut rng);
    compare(actor.net().shape(), &c, |v, obs| {
        candle_nn::ops::log_softmax(&reference::mlp(v, obs)?, 1)
    });
}

fn program_case(cells: CellKind, extracted: bool, seed: u64) {
    program_case_of(cells, LeafKind::Standard, OBS, extracted, seed);
}

fn program_case_of(cells: CellKind, leaf: LeafKind, obs_dim: usize, extracted: bool, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let graph = ProgramActor::new(
        ProgramShape::search(cells, 6).with_leaf(leaf),
        obs_dim,
        ACTIONS,
        &mut rng,
    );
    let actor = if extracted {
        graph.extract(Some(4), &mut rng).unwrap()
    } else {
        graph
    };
    let k = actor.shape().conditions();
    // GRU: two chunks of a 500-step buffer in 16 chunks (31 and 32 steps), from random states.
    let (n, seq) = match cells {
        CellKind::Linear => (64, None),
        CellKind::Gru => (
            63,
            Some(Sequences {
                lengths: vec![31, 32],
                h0: (0..2 * k).map(|_| rng.random_range(-0.9..0.9)).collect(),
            }),
        ),
    };
    let name = format!(
        "{cells:?} {leaf:?} {}",
        if extracted { "program depth 4" } else { "search graph" }
    );
    let c = case_of(obs_dim, &name, actor.params(), seq, (n, 1.0), &mut rng);
    let shape = actor.shape().clone();
    let seq = c.seq.clone();
    compare(actor.graph(), &c, |v, obs| {
        reference::program(v, &shape, ACTIONS, obs, seq.as_ref())
    });
}

#[test]
fn linear_search_graph_matches_candle() {
    program_case(CellKind::Linear, false, 31);
}

#[test]
fn gru_search_graph_matches_candle_through_time() {
    program_case(CellKind::Gru, false, 32);
}

/// Move-shared leaves on Hanoi's 9 features and 6 moves, against candle's leaves built from
/// SPEC §2.2's per-move features (not from the crate's expansion).
#[test]
fn move_shared_leaves_match_candle() {
    program_case_of(CellKind::Linear, LeafKind::Shared, 9, false, 35);
    program_case_of(CellKind::Gru, LeafKind::Shared, 9, false, 36);
    program_case_of(CellKind::Gru, LeafKind::Shared, 9, true, 37);
}

#[test]
fn extracted_programs_match_candle() {
    program_case(CellKind::Linear, true, 33);
    program_case(CellKind::Gru, true, 34);
}
