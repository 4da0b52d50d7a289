//! Issue 3, "Must show: gradient check": the gradient candle computes for the PPO loss
//! (clipped surrogate + entropy bonus + value loss) matches central finite differences on a tiny
//! actor-critic in f64, with both branches of the clipped objective exercised; the f32 graph
//! (fast tanh) matches the f64 gradient; and the log-probabilities the update recomputes equal
//! the ones the rollout stored.

use candle_core::{DType, Device, Tensor, Var};
use metaprl::algo::{Ppo, PpoConfig, ppo_loss};
use metaprl::env::{Env, EnvSpec};
use metaprl::experiment::agent::{AnyActor, PolicySpec, build};
use metaprl::policy::{Actor, Mlp, MlpActor, critic};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 3;
const HIDDEN: [usize; 1] = [5];
const ACTIONS: usize = 4;
const BATCH: usize = 8;
/// Finite-difference step.
const H: f64 = 1e-6;
/// Tolerance of the f64 check: |candle − fd| ≤ RTOL·max(|candle|, |fd|) + ATOL. The central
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

struct Batch {
    obs: Tensor,
    actions: Tensor,
    old_log_probs: Tensor,
    advantages: Tensor,
    returns: Tensor,
}

impl Batch {
    fn to_dtype(&self, dtype: DType) -> Batch {
        Batch {
            obs: self.obs.to_dtype(dtype).unwrap(),
            actions: self.actions.clone(),
            old_log_probs: self.old_log_probs.to_dtype(dtype).unwrap(),
            advantages: self.advantages.to_dtype(dtype).unwrap(),
            returns: self.returns.to_dtype(dtype).unwrap(),
        }
    }
}

fn cfg() -> PpoConfig {
    PpoConfig::default()
}

/// actor + critic loss of the batch (a fresh graph from the current variable values).
fn total_loss(actor: &MlpActor, critic: &Mlp, b: &Batch) -> Tensor {
    let log_probs = actor.log_probs(&b.obs, None).unwrap();
    let values = critic.forward(&b.obs).unwrap().squeeze(1).unwrap();
    let l = ppo_loss(
        &log_probs,
        &values,
        &b.actions,
        &b.old_log_probs,
        &b.advantages,
        &b.returns,
        &cfg(),
    )
    .unwrap();
    (&l.actor + &l.critic).unwrap()
}

fn scalar(t: &Tensor) -> f64 {
    t.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap()
}

fn values_f64(t: &Tensor) -> Vec<f64> {
    t.flatten_all()
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

/// A tiny f64 actor-critic with a non-negligible actor head (the 0.01 init gain would make the
/// policy almost uniform), and a batch whose ratios are exactly [`RATIOS`].
fn setup() -> (MlpActor, Mlp, Batch) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let actor = MlpActor::new(OBS, &HIDDEN, ACTIONS, DType::F64, &mut rng).unwrap();
    let critic = critic(OBS, &HIDDEN, DType::F64, &mut rng).unwrap();
    // The actor head to gain 1 (from 0.01) and random biases, so no gradient entry is
    // structurally tiny (zero biases still get gradients, but nonzero ones test more).
    for (name, v) in actor.params().named_tensors().chain(critic.params().named_tensors()) {
        let scale = if name == "l1.weight" && v.dims()[0] == ACTIONS {
            100.0
        } else {
            1.0
        };
        let bias = if name.ends_with("bias") { 0.3 } else { 0.0 };
        let data: Vec<f64> = values_f64(v.as_tensor())
            .iter()
            .map(|w| w * scale + rng.random_range(-1.0..1.0) * bias)
            .collect();
        v.set(&Tensor::from_vec(data, v.shape(), &Device::Cpu).unwrap())
            .unwrap();
    }
    let dev = Device::Cpu;
    let obs: Vec<f64> = (0..BATCH * OBS).map(|_| rng.random_range(-1.5..1.5)).collect();
    let obs = Tensor::from_vec(obs, (BATCH, OBS), &dev).unwrap();
    let actions: Vec<u32> = (0..BATCH).map(|i| (i % ACTIONS) as u32).collect();
    let actions = Tensor::from_vec(actions, (BATCH, 1), &dev).unwrap();
    let now = values_f64(&actor.log_probs(&obs, None).unwrap().gather(&actions, 1).unwrap());
    let old: Vec<f64> = now.iter().zip(RATIOS).map(|(lp, r)| lp - r.ln()).collect();
    let adv: Vec<f64> = ADV_SIGN.iter().map(|s| s * rng.random_range(0.5..2.0)).collect();
    let returns: Vec<f64> = (0..BATCH).map(|_| rng.random_range(-3.0..3.0)).collect();
    let batch = Batch {
        obs,
        actions,
        old_log_probs: Tensor::from_vec(old, BATCH, &dev).unwrap(),
        advantages: Tensor::from_vec(adv, BATCH, &dev).unwrap(),
        returns: Tensor::from_vec(returns, BATCH, &dev).unwrap(),
    };
    (actor, critic, batch)
}

/// Central finite difference of the total loss with respect to element `i` of `var`.
fn finite_difference(actor: &MlpActor, critic: &Mlp, b: &Batch, var: &Var, i: usize) -> f64 {
    let base = values_f64(var.as_tensor());
    let at = |x: f64| {
        let mut data = base.clone();
        data[i] = x;
        var.set(&Tensor::from_vec(data, var.shape(), &Device::Cpu).unwrap())
            .unwrap();
        scalar(&total_loss(actor, critic, b))
    };
    let (plus, minus) = (at(base[i] + H), at(base[i] - H));
    var.set(&Tensor::from_vec(base, var.shape(), &Device::Cpu).unwrap())
        .unwrap();
    (plus - minus) / (2.0 * H)
}

#[test]
fn both_clip_branches_are_exercised() {
    let (actor, _, b) = setup();
    let new = values_f64(&actor.log_probs(&b.obs, None).unwrap().gather(&b.actions, 1).unwrap());
    let old = values_f64(&b.old_log_probs);
    let adv = values_f64(&b.advantages);
    let eps = cfg().clip;
    let (mut inside, mut clipped, mut outside_unclipped) = (0, 0, 0);
    for i in 0..BATCH {
        let r = (new[i] - old[i]).exp();
        assert!((r - RATIOS[i]).abs() < 1e-12, "ratio {r} instead of {}", RATIOS[i]);
        assert!(
            (r - (1.0 - eps)).abs() > 0.05 && (r - (1.0 + eps)).abs() > 0.05,
            "ratio {r} too near a boundary"
        );
        // The max of the negated surrogates picks the clipped one when it is strictly larger.
        let (pg1, pg2) = (-adv[i] * r, -adv[i] * r.clamp(1.0 - eps, 1.0 + eps));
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
    let (actor, critic, b) = setup();
    let lp = actor.log_probs(&b.obs, None).unwrap();
    let v = critic.forward(&b.obs).unwrap().squeeze(1).unwrap();
    let l = ppo_loss(&lp, &v, &b.actions, &b.old_log_probs, &b.advantages, &b.returns, &cfg()).unwrap();
    assert!(
        (l.clip_fraction - 0.5).abs() < 1e-12,
        "clip fraction {}",
        l.clip_fraction
    );
}

#[test]
fn loss_gradient_matches_central_differences_in_f64() {
    let (actor, critic, b) = setup();
    let grads = total_loss(&actor, &critic, &b).backward().unwrap();
    let mut checked = 0;
    let mut nonzero = 0;
    let mut worst = 0.0f64;
    for (net, params) in [("actor", actor.params()), ("critic", critic.params())] {
        for (name, var) in params.named_tensors() {
            let g = values_f64(
                grads
                    .get(var.as_tensor())
                    .unwrap_or_else(|| panic!("no gradient for {net}.{name}")),
            );
            assert_eq!(g.len(), var.elem_count());
            for (i, &gi) in g.iter().enumerate() {
                let fd = finite_difference(&actor, &critic, &b, var, i);
                let err = (gi - fd).abs();
                worst = worst.max(err / (gi.abs().max(fd.abs()) + ATOL / RTOL));
                assert!(
                    err <= RTOL * gi.abs().max(fd.abs()) + ATOL,
                    "{net}.{name}[{i}]: candle {gi:e}, finite difference {fd:e}"
                );
                checked += 1;
                nonzero += usize::from(gi.abs() > 1e-4);
            }
        }
    }
    // 3·5+5 + 5·4+4 actor, 3·5+5 + 5·1+1 critic.
    assert_eq!(checked, 44 + 26);
    assert!(
        nonzero >= 60,
        "only {nonzero} of {checked} gradient entries are not tiny: the check would be weak"
    );
    eprintln!("max relative error {worst:e} over {checked} entries");
}

/// The clipped samples contribute no policy gradient: with only them in the batch and no
/// entropy bonus, the actor's gradient is exactly zero, while the unclipped ones give a gradient.
#[test]
fn clipped_samples_carry_no_policy_gradient() {
    let (actor, critic, b) = setup();
    let cfg = PpoConfig { ent_coef: 0.0, ..cfg() };
    let pick = |idx: &[u32]| {
        let idx = Tensor::from_slice(idx, idx.len(), &Device::Cpu).unwrap();
        Batch {
            obs: b.obs.index_select(&idx, 0).unwrap(),
            actions: b.actions.index_select(&idx, 0).unwrap(),
            old_log_probs: b.old_log_probs.index_select(&idx, 0).unwrap(),
            advantages: b.advantages.index_select(&idx, 0).unwrap(),
            returns: b.returns.index_select(&idx, 0).unwrap(),
        }
    };
    let actor_grad_norm = |sub: &Batch| {
        let lp = actor.log_probs(&sub.obs, None).unwrap();
        let v = critic.forward(&sub.obs).unwrap().squeeze(1).unwrap();
        let l = ppo_loss(
            &lp,
            &v,
            &sub.actions,
            &sub.old_log_probs,
            &sub.advantages,
            &sub.returns,
            &cfg,
        )
        .unwrap();
        let grads = l.actor.backward().unwrap();
        actor
            .params()
            .vars()
            .iter()
            .map(|v| {
                grads
                    .get(v.as_tensor())
                    .map_or(0.0, |g| values_f64(g).iter().map(|x| x * x).sum::<f64>())
            })
            .sum::<f64>()
            .sqrt()
    };
    // Samples 4 (r = 1.5, A > 0) and 5 (r = 0.6, A < 0) are clipped.
    assert_eq!(actor_grad_norm(&pick(&[4, 5])), 0.0);
    // Samples 6 (r = 1.35, A < 0) and 7 (r = 0.7, A > 0) are outside the range but not clipped.
    assert!(actor_grad_norm(&pick(&[6, 7])) > 1e-3);
    assert!(actor_grad_norm(&pick(&[0, 1])) > 1e-3);
}

/// The f32 graph (with the rational fast tanh) gives the f64 gradient to 1e-3 relative.
#[test]
fn f32_gradient_matches_f64_gradient() {
    let (actor64, critic64, b64) = setup();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let actor32 = MlpActor::new(OBS, &HIDDEN, ACTIONS, DType::F32, &mut rng).unwrap();
    let critic32 = critic(OBS, &HIDDEN, DType::F32, &mut rng).unwrap();
    for (from, to) in actor64
        .params()
        .vars()
        .iter()
        .chain(critic64.params().vars())
        .zip(actor32.params().vars().iter().chain(critic32.params().vars()))
    {
        to.set(&from.as_tensor().to_dtype(DType::F32).unwrap()).unwrap();
    }
    // The f64 model rounded to f32, so both graphs see the same parameters and inputs.
    for v in actor64.params().vars().iter().chain(critic64.params().vars()) {
        v.set(
            &v.as_tensor()
                .to_dtype(DType::F32)
                .unwrap()
                .to_dtype(DType::F64)
                .unwrap(),
        )
        .unwrap();
    }
    let b32 = b64.to_dtype(DType::F32);
    let b64 = b32.to_dtype(DType::F64);
    let l64 = total_loss(&actor64, &critic64, &b64);
    let l32 = total_loss(&actor32, &critic32, &b32);
    assert_eq!(l32.dtype(), DType::F32);
    assert!((scalar(&l64) - scalar(&l32)).abs() <= 1e-5 * scalar(&l64).abs().max(1.0));
    let (g64, g32) = (l64.backward().unwrap(), l32.backward().unwrap());
    let pairs = actor64
        .params()
        .vars()
        .iter()
        .chain(critic64.params().vars())
        .zip(actor32.params().vars().iter().chain(critic32.params().vars()));
    let mut worst = 0.0f64;
    for (k, (v64, v32)) in pairs.enumerate() {
        let a = values_f64(g64.get(v64.as_tensor()).unwrap());
        let c = values_f64(g32.get(v32.as_tensor()).unwrap());
        let largest = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        for (i, (x, y)) in a.iter().zip(&c).enumerate() {
            // Relative to the entry, with a floor of 1e-3 of the variable's largest entry.
            let scale = x.abs().max(1e-3 * largest);
            worst = worst.max((x - y).abs() / scale);
            assert!(
                (x - y).abs() <= 1e-3 * scale,
                "variable {k} entry {i}: f64 {x:e}, f32 {y:e}"
            );
        }
    }
    eprintln!("f32 vs f64: max relative difference {worst:e}");
}

/// Before any update on a buffer, the log-probabilities the update recomputes from the stored
/// observations (candle graph) equal the ones the rollout stored (plain-Rust forward pass).
#[test]
fn recomputed_log_probs_equal_rollout_log_probs() {
    let spec = EnvSpec::parse("hanoi:3").unwrap();
    let env = spec.make();
    let (obs_dim, n_actions) = (env.obs_dim(), env.n_actions());
    let (actor, critic) = build(&PolicySpec::Mlp { hidden: vec![64, 64] }, &env, &[64, 64], 11).unwrap();
    let cfg = PpoConfig {
        buffer_size: 256,
        ..Default::default()
    };
    let mut ppo = Ppo::new(actor, critic, env, cfg, 11, 256 * 20).unwrap();

    let check = |ppo: &Ppo<AnyActor>, label: &str| -> f64 {
        let buf = ppo.buffer();
        let n = buf.len();
        assert_eq!(n, 256);
        let obs = Tensor::from_slice(&buf.obs, (n, obs_dim), &Device::Cpu).unwrap();
        let actions = Tensor::from_slice(&buf.actions, (n, 1), &Device::Cpu).unwrap();
        let all = ppo.actor.log_probs(&obs, None).unwrap();
        assert_eq!(all.dims(), [n, n_actions]);
        let lp = all
            .gather(&actions, 1)
            .unwrap()
            .squeeze(1)
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let worst = lp
            .iter()
            .zip(&buf.log_probs)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-5,
            "{label}: recomputed log-probs differ from the rollout's by {worst}"
        );
        // How far from uniform the policy is on this buffer (to show the check is not trivial).
        let uniform = -(n_actions as f32).ln();
        f64::from(buf.log_probs.iter().map(|l| (l - uniform).abs()).fold(0.0f32, f32::max))
    };

    ppo.collect();
    check(&ppo, "fresh policy");
    // A few updates, then a fresh rollout before the next update.
    for _ in 0..3 {
        ppo.update().unwrap();
        ppo.collect();
    }
    check(&ppo, "after 3 updates");
    // A policy far from uniform: the actor head ×100 (gain 0.01 → 1), resync the rollout copy,
    // re-collect.
    for (name, v) in ppo.actor.params().named_tensors() {
        if name == "l2.weight" {
            v.set(&(v.as_tensor() * 100.0).unwrap()).unwrap();
        }
    }
    ppo.actor.sync().unwrap();
    ppo.collect();
    let spread = check(&ppo, "scaled weights");
    assert!(spread > 0.5, "the scaled policy is still nearly uniform ({spread})");
}
