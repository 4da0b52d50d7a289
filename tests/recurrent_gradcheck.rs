//! The recurrent actor-critic of `recurrent-ppo` (GRU → MLP, actor and critic each with a GRU):
//! its hand-written training passes against central differences in f64 and against candle's
//! autograd (the GRU written out in candle ops, PyTorch's equations), through the PPO loss of a
//! minibatch of three pieces of consecutive steps, each replayed from a random stored state, so
//! the check covers backpropagation through time and its cut at every piece's start.
//!
//! Finite differences: h = 1e-6, |g − fd| ≤ 1e-6·max(|g|, |fd|) + 1e-9 on every scalar of both
//! networks. candle: 1e-10 in f64; in f32 (fast tanh on both sides) 1e-5 with a floor of 1e-5
//! of the network's largest gradient entry, as for the other policies (`candle_reference.rs`).

mod common;
mod reference;

use candle_core::{DType, Device, Tensor};
use common::grad::{assert_close, central_differences, scalar_names};
use metaprl::algo::{LossInputs, PpoConfig, ppo_loss};
use metaprl::nn::{Float, ParamSet};
use metaprl::policy::recurrent::{GruCritic, RecurrentActor, RecurrentShape, RecurrentTape};
use metaprl::policy::{Actor, ActorPass, Sequences};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reference::Vars;

const OBS: usize = 7;
const ACTIONS: usize = 4;
const GRU: usize = 5;

struct Case {
    actor: RecurrentActor,
    critic: GruCritic,
    pa: Vec<f64>,
    pc: Vec<f64>,
    obs: Vec<f64>,
    /// The actor's and the critic's pieces (the same lengths, their own start states).
    seq_a: Sequences,
    seq_c: Sequences,
    actions: Vec<u32>,
    old: Vec<f64>,
    advantages: Vec<f64>,
    returns: Vec<f64>,
}

fn case(seed: u64, spread: f64) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let actor = RecurrentActor::new(OBS, GRU, &[6, 5], ACTIONS, &mut rng);
    let critic = GruCritic::new(OBS, GRU, &[6], &mut rng);
    let mut random = |len: usize, s: f64| -> Vec<f64> { (0..len).map(|_| rng.random_range(-s..s)).collect() };
    let lengths = vec![4, 1, 5];
    let n: usize = lengths.iter().sum();
    let pa = random(actor.params().len(), spread);
    let pc = random(critic.params().len(), spread);
    let obs = random(n * OBS, 1.5);
    let h0a = random(lengths.len() * GRU, 0.9);
    let h0c = random(lengths.len() * GRU, 0.9);
    let advantages = random(n, 2.0);
    let returns = random(n, 3.0);
    let old = random(n, 1.0).iter().map(|x| x - 1.5).collect();
    let to_f32 = |x: &[f64]| x.iter().map(|&v| v as f32).collect::<Vec<f32>>();
    let actions = (0..n).map(|i| (i * 3 % ACTIONS) as u32).collect();
    Case {
        actor,
        critic,
        pa,
        pc,
        obs,
        seq_a: Sequences {
            lengths: lengths.clone(),
            h0: to_f32(&h0a),
        },
        seq_c: Sequences {
            lengths,
            h0: to_f32(&h0c),
        },
        actions,
        old,
        advantages,
        returns,
    }
}

fn actor_shape(c: &Case) -> &RecurrentShape {
    c.actor.shape()
}

/// The PPO loss and both gradients from the hand-written passes in `F`, at parameters `pa`, `pc`.
fn hand_written<F: Float>(c: &Case, pa: &[f64], pc: &[f64]) -> (f64, Vec<f64>, Vec<f64>) {
    let cast = |x: &[f64]| x.iter().map(|&v| F::from_f64(v)).collect::<Vec<F>>();
    let (pa, pc, obs) = (cast(pa), cast(pc), cast(&c.obs));
    let n = c.actions.len();
    let mut tape = <RecurrentShape as ActorPass>::Tape::<F>::default();
    let mut ctape = RecurrentTape::<F>::default();
    let lp = actor_shape(c).log_probs(&pa, &obs, Some(&c.seq_a), &mut tape).to_vec();
    let values = c.critic.shape().forward(&pc, &obs, Some(&c.seq_c), &mut ctape).to_vec();
    let (old, adv, ret) = (cast(&c.old), cast(&c.advantages), cast(&c.returns));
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
    ActorPass::backward(actor_shape(c), &pa, &mut tape, &d_lp, &mut ga, None);
    c.critic.shape().backward(&pc, &mut ctape, &d_v, &mut gc);
    let up = |x: &[F]| x.iter().map(|v| v.to_f64()).collect::<Vec<f64>>();
    (l.total, up(&ga), up(&gc))
}

fn names(params: &ParamSet) -> Vec<String> {
    scalar_names(params)
}

#[test]
fn gradients_match_finite_differences_through_time() {
    for seed in [1, 2] {
        let c = case(seed, 0.8);
        let (_, ga, gc) = hand_written::<f64>(&c, &c.pa, &c.pc);
        let fd_a = central_differences(&c.pa, 1e-6, |p| hand_written::<f64>(&c, p, &c.pc).0);
        let fd_c = central_differences(&c.pc, 1e-6, |p| hand_written::<f64>(&c, &c.pa, p).0);
        let wa = assert_close(
            &format!("actor seed {seed}"),
            &names(c.actor.params()),
            &ga,
            &fd_a,
            1e-6,
            1e-9,
        );
        let wc = assert_close(
            &format!("critic seed {seed}"),
            &names(c.critic.params()),
            &gc,
            &fd_c,
            1e-6,
            1e-9,
        );
        eprintln!("seed {seed}: worst relative error vs finite differences: actor {wa:.1e}, critic {wc:.1e}");
        // Not vacuous: every tensor of both networks gets a gradient of real size.
        for (params, fd) in [(c.actor.params(), &fd_a), (c.critic.params(), &fd_c)] {
            for v in params.views() {
                let largest = fd[v.range()].iter().fold(0.0f64, |m, x| m.max(x.abs()));
                assert!(largest > 1e-4, "seed {seed}: {} has no gradient ({largest})", v.name);
            }
        }
    }
}

/// The loss depends on the stored start states and on the recurrence (so the check above
/// covers the recurrent path), and a piece's start cuts it: changing the state a later piece
/// starts from changes nothing in the earlier pieces' rows.
#[test]
fn pieces_replay_from_their_stored_states() {
    let c = case(3, 0.8);
    let p: Vec<f32> = c.pa.iter().map(|&x| x as f32).collect();
    let obs: Vec<f32> = c.obs.iter().map(|&x| x as f32).collect();
    let mut tape = <RecurrentShape as ActorPass>::Tape::<f32>::default();
    let base = actor_shape(&c).log_probs(&p, &obs, Some(&c.seq_a), &mut tape).to_vec();
    let mut moved = c.seq_a.clone();
    moved.h0[2 * GRU..].iter_mut().for_each(|h| *h = -*h);
    let other = actor_shape(&c).log_probs(&p, &obs, Some(&moved), &mut tape).to_vec();
    let first = 5 * ACTIONS; // rows of the first two pieces
    assert_eq!(&base[..first], &other[..first], "earlier pieces are untouched");
    assert!(
        base[first..]
            .iter()
            .zip(&other[first..])
            .any(|(a, b)| (a - b).abs() > 1e-3),
        "the third piece reads its start state"
    );
    // The same rows as one piece from zero differ: the recurrence carries information.
    let whole = actor_shape(&c).log_probs(&p, &obs, None, &mut tape).to_vec();
    assert!(base.iter().zip(&whole).any(|(a, b)| (a - b).abs() > 1e-3));
}

#[test]
fn a_deliberately_wrong_gradient_fails() {
    let c = case(4, 0.8);
    let (_, mut ga, _) = hand_written::<f64>(&c, &c.pa, &c.pc);
    let fd = central_differences(&c.pa, 1e-6, |p| hand_written::<f64>(&c, p, &c.pc).0);
    // One entry of the recurrent weights off by 1 %.
    let i = c.actor.params().range("gru.w_hh").start + 3;
    ga[i] *= 1.01;
    let names = names(c.actor.params());
    let failed = std::panic::catch_unwind(|| assert_close("wrong", &names, &ga, &fd, 1e-6, 1e-9));
    assert!(failed.is_err(), "a 1 % error in one entry must fail the check");
}

/// The same loss and gradients from candle's autograd.
fn candle(c: &Case, dtype: DType) -> (f64, Vec<f64>, Vec<f64>) {
    let va = Vars::new(c.actor.params(), &c.pa, dtype);
    let vc = Vars::new(c.critic.params(), &c.pc, dtype);
    let n = c.actions.len();
    let obs = Tensor::from_slice(&c.obs, (n, OBS), &Device::Cpu)
        .unwrap()
        .to_dtype(dtype)
        .unwrap();
    let logits = reference::recurrent(&va, GRU, &obs, &c.seq_a).unwrap();
    let lp = candle_nn::ops::log_softmax(&logits, 1).unwrap();
    let values = reference::recurrent(&vc, GRU, &obs, &c.seq_c)
        .unwrap()
        .squeeze(1)
        .unwrap();
    let total = reference::ppo_total(
        &lp,
        &values,
        &c.actions,
        &c.old,
        &c.advantages,
        &c.returns,
        &PpoConfig::default(),
    )
    .unwrap();
    let grads = total.backward().unwrap();
    (reference::flat(&total)[0], va.grads(&grads), vc.grads(&grads))
}

#[test]
fn gradients_match_candle_through_time() {
    let c = case(5, 0.8);
    let (na, nc) = (names(c.actor.params()), names(c.critic.params()));
    let (l, ga, gc) = hand_written::<f64>(&c, &c.pa, &c.pc);
    let (lr, gar, gcr) = candle(&c, DType::F64);
    assert!((l - lr).abs() <= 1e-12 * lr.abs().max(1.0), "loss {l} vs {lr}");
    assert_close("actor f64", &na, &ga, &gar, 1e-10, 1e-14);
    assert_close("critic f64", &nc, &gc, &gcr, 1e-10, 1e-14);
    let (l, ga, gc) = hand_written::<f32>(&c, &c.pa, &c.pc);
    let (lr, gar, gcr) = candle(&c, DType::F32);
    assert!((l - lr).abs() <= 1e-5 * lr.abs().max(1.0), "f32 loss {l} vs {lr}");
    let floor = |g: &[f64]| 1e-5 * g.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let wa = assert_close("actor f32", &na, &ga, &gar, 1e-5, floor(&gar));
    let wc = assert_close("critic f32", &nc, &gc, &gcr, 1e-5, floor(&gcr));
    assert!(floor(&gar) > 1e-7 && floor(&gcr) > 1e-7, "tiny gradients");
    eprintln!("f32 against candle: worst relative difference actor {wa:.1e}, critic {wc:.1e}");
}
