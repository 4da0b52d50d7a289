//! Issue 4, "Must show: freezing works": during the bilevel search (SPEC §2.2) a PPO update of
//! the cells φ with W frozen changes no W value, and an update of W with φ frozen changes no φ
//! value, bit for bit; the trained group does change. Checked for linear and GRU conditions on
//! Hanoi-2 with a rollout buffer of 256 steps, through the same `Ppo` the training run uses, and
//! through `bilevel_update` (one update of each group per buffer).

use metaprl::algo::bilevel_update;
use metaprl::algo::{Ppo, PpoConfig};
use metaprl::env::EnvSpec;
use metaprl::policy::Actor;
use metaprl::policy::program::{CellKind, Phase, ProgramShape};
use metaprl::policy::spec::{AnyActor, PolicySpec, build};

fn learner(cells: CellKind, seed: u64) -> Ppo<AnyActor> {
    learner_with(cells, seed, 1.0)
}

fn learner_with(cells: CellKind, seed: u64, arch_lr_scale: f64) -> Ppo<AnyActor> {
    let cfg = PpoConfig {
        buffer_size: 256,
        arch_lr_scale,
        ..Default::default()
    };
    let env = EnvSpec::parse("hanoi:2").unwrap().make();
    let spec = PolicySpec::Program(ProgramShape::search(cells, 6));
    let (actor, critic) = build(&spec, &env, &cfg.hidden, seed).unwrap();
    Ppo::new(actor, critic, env, cfg, seed, 100_000).unwrap()
}

/// (φ, W) as flat vectors.
fn snapshot(ppo: &Ppo<AnyActor>) -> (Vec<f32>, Vec<f32>) {
    let p = ppo.actor.program().expect("a program policy");
    (p.cell_params().to_vec(), p.arch_params().to_vec())
}

fn bits(x: &[f32]) -> Vec<u32> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// Number of entries that differ, and the largest difference.
fn changed(a: &[f32], b: &[f32]) -> (usize, f32) {
    assert_eq!(a.len(), b.len());
    let n = a.iter().zip(b).filter(|(x, y)| x.to_bits() != y.to_bits()).count();
    (n, a.iter().zip(b).fold(0.0f32, |m, (x, y)| m.max((x - y).abs())))
}

fn set_phase(ppo: &mut Ppo<AnyActor>, phase: Phase) {
    ppo.actor.program_mut().expect("a program policy").set_phase(phase);
    assert_eq!(ppo.actor.program().unwrap().phase(), phase);
}

fn check_freezing(cells: CellKind) {
    let mut ppo = learner(cells, 3);
    let p = ppo.actor.program().unwrap();
    // The search graph of depth 6: programs of depth 1…5, four stop/continue pairs.
    assert_eq!(p.shape().depths, [1, 2, 3, 4, 5]);
    assert_eq!(p.arch_params().len(), 8);
    assert_eq!(p.cell_params().len() + p.arch_params().len(), ppo.actor.params().len());
    let v_start = p.depth_distribution();

    for round in 0..2 {
        ppo.collect();
        // Cells, W frozen.
        set_phase(&mut ppo, Phase::Cells);
        let (phi0, w0) = snapshot(&ppo);
        let u = ppo.update().unwrap();
        assert!(u.minibatches > 0);
        let (phi1, w1) = snapshot(&ppo);
        assert_eq!(
            bits(&w0),
            bits(&w1),
            "{cells:?} round {round}: the cells' update changed W"
        );
        let (n, max) = changed(&phi0, &phi1);
        eprintln!(
            "{cells:?} round {round}: cells update changed {n}/{} of φ (max {max:.2e})",
            phi0.len()
        );
        assert!(
            n * 2 > phi0.len(),
            "{cells:?}: the cells' update changed only {n} of {} φ values",
            phi0.len()
        );
        // v is a function of W alone: the rollout copy agrees.
        let v1 = ppo.actor.program().unwrap().depth_distribution();
        if round == 0 {
            assert_eq!(bits(&v_start), bits(&v1), "v moved while W was frozen");
        }

        // Architecture, φ frozen (same buffer, as the bilevel loop does).
        set_phase(&mut ppo, Phase::Arch);
        let u = ppo.update().unwrap();
        assert!(u.minibatches > 0);
        let (phi2, w2) = snapshot(&ppo);
        assert_eq!(
            bits(&phi1),
            bits(&phi2),
            "{cells:?} round {round}: the architecture update changed φ"
        );
        let (n, max) = changed(&w1, &w2);
        eprintln!(
            "{cells:?} round {round}: arch update changed {n}/{} of W (max {max:.2e})",
            w1.len()
        );
        assert_eq!(
            n,
            w1.len(),
            "{cells:?}: the architecture update left some W values unchanged"
        );
        let v2 = ppo.actor.program().unwrap().depth_distribution();
        assert_ne!(bits(&v1), bits(&v2), "{cells:?}: v did not move with W");
        assert!((v2.iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }
}

#[test]
fn linear_cells_freeze_bit_exactly() {
    check_freezing(CellKind::Linear);
}

#[test]
fn gru_cells_freeze_bit_exactly() {
    check_freezing(CellKind::Gru);
}

/// `bilevel_update` (what `metaprl train --method prl` runs per buffer) trains both groups, each
/// with the other frozen, and leaves the policy in the cells phase.
#[test]
fn bilevel_update_trains_both_groups_and_returns_to_cells() {
    for cells in [CellKind::Linear, CellKind::Gru] {
        let mut ppo = learner(cells, 5);
        set_phase(&mut ppo, Phase::Arch);
        ppo.collect();
        let (phi0, w0) = snapshot(&ppo);
        let updates = ppo.updates_done();
        bilevel_update(&mut ppo).unwrap();
        assert_eq!(ppo.updates_done(), updates + 2, "{cells:?}: one update per group");
        let (phi1, w1) = snapshot(&ppo);
        assert!(changed(&phi0, &phi1).0 > 0, "{cells:?}: φ unchanged");
        assert_eq!(changed(&w0, &w1).0, w0.len(), "{cells:?}: W unchanged");
        assert_eq!(ppo.actor.program().unwrap().phase(), Phase::Cells);
    }
}

/// An extracted program has no W: it is always in the cells phase, and an update trains it.
#[test]
fn extracted_program_has_no_architecture_phase() {
    let ppo = learner(CellKind::Linear, 7);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let program = ppo.actor.program().unwrap().extract(Some(3), &mut rng).unwrap();
    let mut ppo = ppo;
    ppo.replace_actor(AnyActor::Program(program)).unwrap();
    assert!(ppo.actor.program().unwrap().arch_params().is_empty());
    set_phase_expect(&mut ppo, Phase::Arch, Phase::Cells);
    ppo.collect();
    let (phi0, _) = snapshot(&ppo);
    bilevel_update(&mut ppo).unwrap();
    let (phi1, w1) = snapshot(&ppo);
    assert!(w1.is_empty());
    assert!(changed(&phi0, &phi1).0 * 2 > phi0.len());
}

fn set_phase_expect(ppo: &mut Ppo<AnyActor>, phase: Phase, expect: Phase) {
    ppo.actor.program_mut().unwrap().set_phase(phase);
    assert_eq!(ppo.actor.program().unwrap().phase(), expect);
}

/// `ppo.arch_lr_scale` sets W's learning rate apart from the cells': 0 freezes W (the cells
/// still learn), a larger scale moves W further on the same buffer.
#[test]
fn the_architecture_learning_rate_scales_only_w() {
    let max_w_change = |scale: f64| {
        let mut ppo = learner_with(CellKind::Linear, 9, scale);
        ppo.collect();
        let (phi0, w0) = snapshot(&ppo);
        bilevel_update(&mut ppo).unwrap();
        let (phi1, w1) = snapshot(&ppo);
        assert!(
            changed(&phi0, &phi1).0 * 2 > phi0.len(),
            "scale {scale}: the cells still learn"
        );
        changed(&w0, &w1)
    };
    assert_eq!(max_w_change(0.0), (0, 0.0), "arch_lr_scale 0 freezes W");
    let (one, three) = (max_w_change(1.0).1, max_w_change(3.0).1);
    assert!(three > 2.0 * one, "W moved {three} at scale 3, {one} at scale 1");
}
