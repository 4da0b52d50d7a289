//! Issue 3, "Must show: gradient check", and issue 10: the hand-written gradient of the PPO loss
//! (clipped surrogate + entropy bonus + value loss) through the MLP actor and critic matches
//! central finite differences in f64 (the same generic code that trains in f32), with both
//! branches of the clipped objective exercised; the f32 instance (fast tanh) matches the f64
//! gradient; and the log-probabilities the update recomputes equal the ones the rollout stored.

mod common;

use common::grad::{assert_close, central_differences, scalar_names};
use metaprl::algo::{LossInputs, Losses, Ppo, PpoConfig, ppo_loss};
use metaprl::env::{Env, EnvSpec};
use metaprl::nn::Float;
use metaprl::policy::spec::{AnyActor, PolicySpec, build};
use metaprl::policy::{Actor, ActorPass, Mlp, MlpActor, MlpActorTape, MlpShape, MlpTape, critic};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 3;
const HIDDEN: [usize; 1] = [5];
const ACTIONS: usize = 4;
const BATCH: usize = 8;
/// Finite-difference step.
const H: f64 = 1e-6;
/// Tolerance of the f64 check: |analytic − fd| ≤ RTOL·max(|analytic|, |fd|) + ATOL. The central
/// difference's own error here is about eps·|L|/h + h²·|L'''| ≈ 1e-10, far below this.
const RTOL: f64 = 1e-6;
const ATOL: f64 = 1e-9;

/// The probability ratios new/old the old log-probabilities are chosen to give: inside the clip
/// range (1 ± 0.2) and beyond it on both sides, each at least 0.05 from a boundary so the finite
/// differences never cross one.
const RATIOS: [f64; BATCH] = [0.9, 1.1, 1.05, 0.95, 1.5, 0.6, 1.35, 0.7];
/// Advantage signs: with ratios 1.5 (A>0) and 0.6 (A<0) the clipped term is the active one
/// (zero policy gradient); with 1.35 (A<0) and 0.7 (A>0) the unclipped term stays active
/// although the ratio is outside the range.
const ADV_SIGN: [f64; BATCH] = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0, -1.0, 1.0];

#[derive(Clone)]
struct Batch {
    obs: Vec<f64>,
    actions: Vec<u32>,
    old_log_probs: Vec<f64>,
    advantages: Vec<f64>,
    returns: Vec<f64>,
}

impl Batch {
    fn pick(&self, rows: &[usize]) -> Batch {
        Batch {
            obs: rows
                .iter()
                .flat_map(|&r| self.obs[r * OBS..(r + 1) * OBS].to_vec())
                .collect(),
            actions: rows.iter().map(|&r| self.actions[r]).collect(),
            old_log_probs: rows.iter().map(|&r| self.old_log_probs[r]).collect(),
            advantages: rows.iter().map(|&r| self.advantages[r]).collect(),
            returns: rows.iter().map(|&r| self.returns[r]).collect(),
        }
    }
}

/// The tiny actor-critic: shapes and f64 parameters (the f32 models keep the names).
struct Model {
    actor: MlpActor,
    critic: Mlp,
    pa: Vec<f64>,
    pc: Vec<f64>,
}

fn cfg() -> PpoConfig {
    PpoConfig::default()
}

/// The losses and the gradients of their total with respect to the actor's and the critic's
/// parameters, in `F`.
fn loss_and_grads<F: Float>(
    actor: &MlpShape,
    critic: &MlpShape,
    pa: &[F],
    pc: &[F],
    b: &Batch,
    cfg: &PpoConfig,
) -> (Losses, Vec<F>, Vec<F>) {
    let cast = |x: &[f64]| x.iter().map(|&v| F::from_f64(v)).collect::<Vec<F>>();
    let obs = cast(&b.obs);
    let n = b.actions.len();
    let mut tape = MlpActorTape::<F>::default();
    let mut ctape = MlpTape::<F>::default();
    let lp = actor.log_probs(pa, &obs, None, &mut tape).to_vec();
    let values = critic.forward(pc, &obs, n, &mut ctape).to_vec();
    let (old, adv, ret) = (cast(&b.old_log_probs), cast(&b.advantages), cast(&b.returns));
    let inputs = LossInputs {
        log_probs: &lp,
        values: &values,
        actions: &b.actions,
        old_log_probs: &old,
        advantages: &adv,
        returns: &ret,
    };
    let (mut d_lp, mut d_v) = (vec![F::ZERO; lp.len()], vec![F::ZERO; n]);
    let l = ppo_loss(&inputs, cfg, &mut d_lp, &mut d_v);
    let (mut ga, mut gc) = (vec![F::ZERO; pa.len()], vec![F::ZERO; pc.len()]);
    ActorPass::backward(actor, pa, &mut tape, &d_lp, &mut ga, None);
    critic.backward(pc, &mut ctape, &d_v, &mut gc);
    (l, ga, gc)
}

fn log_probs_taken(m: &Model, b: &Batch) -> Vec<f64> {
    let mut tape = MlpActorTape::<f64>::default();
    let lp = m.actor.net().shape().log_probs(&m.pa, &b.obs, None, &mut tape);
    (0..b.actions.len())
        .map(|i| lp[i * ACTIONS + b.actions[i] as usize])
        .collect()
}

/// A tiny actor-critic with a non-negligible actor head (the 0.01 init gain would make the
/// policy almost uniform), and a batch whose ratios are exactly [`RATIOS`].
fn setup() -> (Model, Batch) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let actor = MlpActor::new(OBS, &HIDDEN, ACTIONS, &mut rng);
    let critic = critic(OBS, &HIDDEN, &mut rng);
    // The actor head to gain 1 (from 0.01) and random biases, so no gradient entry is
    // structurally tiny (zero biases still get gradients, but nonzero ones test more).
    let mut spread = |params: &metaprl::nn::ParamSet, is_actor: bool| -> Vec<f64> {
        let mut out = Vec::new();
        for v in params.views() {
            let scale = if is_actor && v.name == "l1.weight" { 100.0 } else { 1.0 };
            let bias = if v.name.ends_with("bias") { 0.3 } else { 0.0 };
            for &w in &params.values()[v.range()] {
                out.push(f64::from(w) * scale + rng.random_range(-1.0..1.0) * bias);
            }
        }
        out
    };
    let pa = spread(actor.params(), true);
    let pc = spread(critic.params(), false);
    let mut m = Model { actor, critic, pa, pc };
    let obs: Vec<f64> = (0..BATCH * OBS).map(|_| rng.random_range(-1.5..1.5)).collect();
    let actions: Vec<u32> = (0..BATCH).map(|i| (i % ACTIONS) as u32).collect();
    let mut b = Batch {
        obs,
        actions,
        old_log_probs: vec![0.0; BATCH],
        advantages: ADV_SIGN.iter().map(|s| s * rng.random_range(0.5..2.0)).collect(),
        returns: (0..BATCH).map(|_| rng.random_range(-3.0..3.0)).collect(),
    };
    let now = log_probs_taken(&m, &b);
    b.old_log_probs = now.iter().zip(RATIOS).map(|(lp, r)| lp - r.ln()).collect();
    // The f32 models hold the f64 parameters rounded (for the f32-vs-f64 test).
    let round = |x: &[f64]| x.iter().map(|&v| v as f32).collect::<Vec<f32>>();
    m.actor.params_mut().set_flat(&round(&m.pa));
    m.critic.params_mut().set_flat(&round(&m.pc));
    (m, b)
}

#[test]
fn both_clip_branches_are_exercised() {
    let (m, b) = setup();
    let new = log_probs_taken(&m, &b);
    let eps = cfg().clip;
    let (mut inside, mut clipped, mut outside_unclipped) = (0, 0, 0);
    for i in 0..BATCH {
        let r = (new[i] - b.old_log_probs[i]).exp();
        assert!((r - RATIOS[i]).abs() < 1e-12, "ratio {r} instead of {}", RATIOS[i]);
        assert!(
            (r - (1.0 - eps)).abs() > 0.05 && (r - (1.0 + eps)).abs() > 0.05,
            "ratio {r} too near a boundary"
        );
        // The max of the negated surrogates picks the clipped one when it is strictly larger.
        let a = b.advantages[i];
        let (pg1, pg2) = (-a * r, -a * r.clamp(1.0 - eps, 1.0 + eps));
        if (r - 1.0).abs() < eps {
            inside += 1;
        } else if pg2 > pg1 {
            clipped += 1;
        } else {
            outside_unclipped += 1;
        }
    }
    assert_eq!((inside, clipped, outside_unclipped), (4, 2, 2));
    // ppo_loss's own clip fraction agrees: 4 of 8 ratios are outside 1 ± 0.2.
    let (l, _, _) = loss_and_grads(m.actor.net().shape(), m.critic.shape(), &m.pa, &m.pc, &b, &cfg());
    assert!(
        (l.clip_fraction - 0.5).abs() < 1e-12,
        "clip fraction {}",
        l.clip_fraction
    );
}

#[test]
fn loss_gradient_matches_central_differences_in_f64() {
    let (m, b) = setup();
    let (sa, sc) = (m.actor.net().shape(), m.critic.shape());
    let (l, ga, gc) = loss_and_grads(sa, sc, &m.pa, &m.pc, &b, &cfg());
    assert!(
        l.total.is_finite() && l.policy != 0.0 && l.value > 0.0 && l.entropy > 0.0,
        "{l:?}"
    );
    let fa = central_differences(&m.pa, H, |p| loss_and_grads(sa, sc, p, &m.pc, &b, &cfg()).0.total);
    let fc = central_differences(&m.pc, H, |p| loss_and_grads(sa, sc, &m.pa, p, &b, &cfg()).0.total);
    let wa = assert_close("actor", &scalar_names(m.actor.params()), &ga, &fa, RTOL, ATOL);
    let wc = assert_close("critic", &scalar_names(m.critic.params()), &gc, &fc, RTOL, ATOL);
    // 3·5+5 + 5·4+4 actor, 3·5+5 + 5·1+1 critic.
    assert_eq!(ga.len() + gc.len(), 44 + 26);
    let nonzero = ga.iter().chain(&gc).filter(|g| g.abs() > 1e-4).count();
    assert!(
        nonzero >= 60,
        "only {nonzero} of 70 gradient entries are not tiny: the check would be weak"
    );
    eprintln!("MLP actor-critic vs finite differences: worst relative error actor {wa:.1e}, critic {wc:.1e}");
}

/// The clipped samples contribute no policy gradient: with only them in the batch and no
/// entropy bonus, the actor's gradient is exactly zero, while the unclipped ones give a gradient.
#[test]
fn clipped_samples_carry_no_policy_gradient() {
    let (m, b) = setup();
    let cfg = PpoConfig { ent_coef: 0.0, ..cfg() };
    let actor_grad_norm = |rows: &[usize]| {
        let (_, ga, _) = loss_and_grads(
            m.actor.net().shape(),
            m.critic.shape(),
            &m.pa,
            &m.pc,
            &b.pick(rows),
            &cfg,
        );
        ga.iter().map(|g| g * g).sum::<f64>().sqrt()
    };
    // Samples 4 (r = 1.5, A > 0) and 5 (r = 0.6, A < 0) are clipped.
    assert_eq!(actor_grad_norm(&[4, 5]), 0.0);
    // Samples 6 (r = 1.35, A < 0) and 7 (r = 0.7, A > 0) are outside the range but not clipped.
    assert!(actor_grad_norm(&[6, 7]) > 1e-3);
    assert!(actor_grad_norm(&[0, 1]) > 1e-3);
}

/// The f32 instance (with the rational fast tanh) gives the f64 gradient to 1e-3 relative.
#[test]
fn f32_gradient_matches_f64_gradient() {
    let (m, b) = setup();
    // Both see the f32-rounded parameters and inputs.
    let pa32 = m.actor.params().to_flat();
    let pc32 = m.critic.params().to_flat();
    let b = Batch {
        obs: b.obs.iter().map(|&x| f64::from(x as f32)).collect(),
        ..b
    };
    let up = |x: &[f32]| x.iter().map(|&v| f64::from(v)).collect::<Vec<f64>>();
    let (sa, sc) = (m.actor.net().shape(), m.critic.shape());
    let (l64, ga64, gc64) = loss_and_grads(sa, sc, &up(&pa32), &up(&pc32), &b, &cfg());
    let (l32, ga32, gc32) = loss_and_grads(sa, sc, &pa32, &pc32, &b, &cfg());
    assert!((l64.total - l32.total).abs() <= 1e-5 * l64.total.abs().max(1.0));
    let mut worst = 0.0f64;
    for (g64, g32) in [(ga64, ga32), (gc64, gc32)] {
        let largest = g64.iter().fold(0.0f64, |mx, x| mx.max(x.abs()));
        for (i, (x, y)) in g64.iter().zip(&g32).enumerate() {
            // Relative to the entry, with a floor of 1e-3 of the network's largest entry.
            let scale = x.abs().max(1e-3 * largest);
            let y = f64::from(*y);
            worst = worst.max((x - y).abs() / scale);
            assert!((x - y).abs() <= 1e-3 * scale, "entry {i}: f64 {x:e}, f32 {y:e}");
        }
    }
    eprintln!("f32 vs f64: max relative difference {worst:e}");
}

/// Before any update on a buffer, the log-probabilities the update recomputes from the stored
/// observations (training pass) equal the ones the rollout stored (plain-Rust forward pass).
#[test]
fn recomputed_log_probs_equal_rollout_log_probs() {
    let spec = EnvSpec::parse("hanoi:3").unwrap();
    let env = spec.make();
    let n_actions = env.n_actions();
    let (actor, critic) = build(&PolicySpec::mlp(&[64, 64]), &env, &[64, 64], 11).unwrap();
    let cfg = PpoConfig {
        buffer_size: 256,
        ..Default::default()
    };
    let mut ppo = Ppo::new(actor, critic, env, cfg, 11, 256 * 20).unwrap();

    let check = |ppo: &mut Ppo<AnyActor>, label: &str| -> f64 {
        let (obs, actions, stored) = {
            let buf = ppo.buffer();
            (buf.obs.clone(), buf.actions.clone(), buf.log_probs.clone())
        };
        let n = actions.len();
        assert_eq!(n, 256);
        let all = ppo.actor.forward(&obs, None);
        assert_eq!(all.len(), n * n_actions);
        let worst = (0..n)
            .map(|i| (all[i * n_actions + actions[i] as usize] - stored[i]).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-5,
            "{label}: recomputed log-probs differ from the rollout's by {worst}"
        );
        // How far from uniform the policy is on this buffer (to show the check is not trivial).
        let uniform = -(n_actions as f32).ln();
        f64::from(stored.iter().map(|l| (l - uniform).abs()).fold(0.0f32, f32::max))
    };

    ppo.collect();
    check(&mut ppo, "fresh policy");
    // A few updates, then a fresh rollout before the next update.
    for _ in 0..3 {
        ppo.update().unwrap();
        ppo.collect();
    }
    check(&mut ppo, "after 3 updates");
    // A policy far from uniform: the actor head ×100 (gain 0.01 → 1), re-collect.
    ppo.actor
        .params_mut()
        .get_mut("l2.weight")
        .iter_mut()
        .for_each(|w| *w *= 100.0);
    ppo.collect();
    let spread = check(&mut ppo, "scaled weights");
    assert!(spread > 0.5, "the scaled policy is still nearly uniform ({spread})");
}
