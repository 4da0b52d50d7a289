//! The sparsity penalty l1·Σ|w| (`ppo.l1`, `imitate.l1`): its gradient is l1·sign(w) on exactly
//! an extracted program's printed weights (leaves, linear θ or GRU input weights) and nothing
//! else, never in a search graph; and fitting with it gives a program with smaller weights that
//! still fits.

use metaprl::algo::{Demonstrations, Fitter, Ppo, PpoConfig};
use metaprl::env::{EnvSpec, parse_variants};
use metaprl::policy::program::{CellKind, Phase, ProgramActor, ProgramShape};
use metaprl::policy::spec::{PolicySpec, build};
use metaprl::policy::{Actor, argmax};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A program of depth 3 (2 conditions) or the search graph of depth 4 over 5 features and 3
/// actions, every parameter random in [−1, 1].
fn random_program(cells: CellKind, search: bool, seed: u64) -> ProgramActor {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let shape = match search {
        true => ProgramShape::search(cells, 4),
        false => ProgramShape {
            cells,
            depths: vec![3],
            leaf: Default::default(),
        },
    };
    let mut p = ProgramActor::new(shape, 5, 3, &mut rng);
    for w in p.params_mut().values_mut() {
        *w = rng.random_range(-1.0..1.0);
    }
    // One exact zero: the subgradient there is 0 (a weight the data never moved stays put).
    p.params_mut().get_mut("then.weight")[1] = 0.0;
    p
}

#[test]
fn the_penalty_gradient_is_l1_sign_w_on_the_printed_weights_only() {
    for (cells, cond) in [(CellKind::Linear, "cond.theta"), (CellKind::Gru, "cond.gru.w_ih")] {
        // One penalty on every printed weight, the leaves alone, and the conditions alone.
        for (leaves, conditions) in [(0.125f32, 0.125f32), (0.125, 0.0), (0.0, 0.5)] {
            let p = random_program(cells, false, 7);
            let mut grad = vec![0.25f32; p.params().len()];
            p.add_l1_grad(leaves, conditions, &mut grad);
            let mut penalised_count = 0;
            for view in p.params().views() {
                let r = p.params().range(&view.name);
                let l1 = match view.name.as_str() {
                    "then.weight" | "else.weight" => leaves,
                    n if n == cond => conditions,
                    _ => 0.0,
                };
                for (g, w) in grad[r.clone()].iter().zip(&p.params().values()[r]) {
                    let expected = if l1 > 0.0 && *w != 0.0 {
                        penalised_count += 1;
                        0.25 + l1 * w.signum()
                    } else {
                        0.25
                    };
                    assert_eq!(*g, expected, "{cells:?} {}: w = {w}", view.name);
                }
            }
            // 2 then-leaves and 1 else leaf of 3 actions over 5 features (less the zero), 2
            // conditions over 5 (GRU: its input weights, 3 gates).
            let leaf_weights = if leaves > 0.0 { (2 + 1) * 3 * 5 - 1 } else { 0 };
            let cond_weights = match (conditions > 0.0, cells) {
                (false, _) => 0,
                (true, CellKind::Linear) => 2 * 5,
                (true, CellKind::Gru) => 2 * 3 * 5,
            };
            assert_eq!(penalised_count, leaf_weights + cond_weights, "{leaves} {conditions}");
        }

        // A search graph: its cells are penalised while they train, W never; PPO and imitation
        // ask for it only with `ppo.l1_search` (never, in imitation).
        let mut p = random_program(cells, true, 7);
        assert!(p.is_search() && !random_program(cells, false, 7).is_search());
        let mut grad = vec![0.25f32; p.params().len()];
        p.add_l1_grad(0.125, 0.125, &mut grad);
        let arch = p.params().range("arch.logits");
        assert!(grad[arch.clone()].iter().all(|&g| g == 0.25), "W is never penalised");
        let moved = grad.iter().filter(|&&g| g != 0.25).count();
        assert!(moved > 0, "the search graph's cells are penalised while they train");
        p.set_phase(Phase::Arch);
        let mut grad = vec![0.25f32; p.params().len()];
        p.add_l1_grad(0.125, 0.125, &mut grad);
        assert!(grad.iter().all(|&g| g == 0.25), "nothing while W trains");
    }
}

/// Σ|w| over a linear program's printed weights (the penalised tensors).
fn printed_weight_norm(p: &ProgramActor) -> f64 {
    ["then.weight", "else.weight", "cond.theta"]
        .iter()
        .flat_map(|n| p.params().get(n).iter())
        .map(|w| f64::from(w.abs()))
        .sum()
}

/// Σ|w| over the penalised tensors and the greedy accuracy on the demonstrations.
fn fit(l1: f64, data: &Demonstrations) -> (f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let shape = ProgramShape {
        cells: CellKind::Linear,
        depths: vec![3],
        leaf: Default::default(),
    };
    let mut p = ProgramActor::new(shape, data.obs_dim, 5, &mut rng);
    let mut fitter = Fitter::new(&p, data);
    for _ in 0..600 {
        fitter.step(&mut p, data, &[0], 0.01, l1);
    }
    let lp = p.forward(&data.obs, None).to_vec();
    let right = data
        .actions
        .iter()
        .enumerate()
        .filter(|&(i, &a)| argmax(&lp[i * 5..(i + 1) * 5]) == a as usize)
        .count();
    (printed_weight_norm(&p), right as f64 / data.len() as f64)
}

#[test]
fn fitting_with_the_penalty_keeps_the_fit_with_smaller_weights() {
    let variants = parse_variants("stacking:1-2").unwrap();
    let data = Demonstrations::collect(&variants, 400, 5).unwrap();
    let (plain, plain_accuracy) = fit(0.0, &data);
    let (sparse, sparse_accuracy) = fit(1e-3, &data);
    eprintln!("plain: Σ|w| {plain}, accuracy {plain_accuracy}; l1 1e-3: {sparse}, {sparse_accuracy}");
    assert_eq!(plain_accuracy, 1.0, "the plain fit");
    assert_eq!(
        sparse_accuracy, 1.0,
        "the penalised fit still plays the solver's actions"
    );
    assert!(
        sparse < 0.5 * plain,
        "Σ|w|: {sparse} with l1 = 1e-3 against {plain} without"
    );
}

/// The actor's parameters after one PPO update on Hanoi-2 from the same buffer (same seed), a
/// linear program of depth 3 or (`search`) the search graph of depth 4, with `ppo.l1 = l1`.
fn after_one_update(l1: f64, search: bool, l1_search: bool) -> ProgramActor {
    let cfg = PpoConfig {
        buffer_size: 256,
        l1,
        l1_search,
        ..Default::default()
    };
    let env = EnvSpec::parse("hanoi:2").unwrap().make();
    let spec = PolicySpec::Program(match search {
        true => ProgramShape::search(CellKind::Linear, 4),
        false => ProgramShape {
            cells: CellKind::Linear,
            depths: vec![3],
            leaf: Default::default(),
        },
    });
    let (actor, critic) = build(&spec, &env, &cfg.hidden, 11).unwrap();
    let mut ppo = Ppo::new(actor, critic, env, cfg, 11, 100_000).unwrap();
    ppo.collect();
    ppo.update().unwrap();
    ppo.actor.program().unwrap().clone()
}

#[test]
fn ppo_applies_the_penalty_to_an_extracted_program() {
    let plain = printed_weight_norm(&after_one_update(0.0, false, false));
    let penalised = printed_weight_norm(&after_one_update(0.5, false, false));
    assert!(
        penalised < plain - 1e-3,
        "Σ|w| after one update: {penalised} with l1 = 0.5, {plain} without"
    );
}

#[test]
fn ppo_penalises_a_search_graph_only_with_l1_search() {
    let values = |p: ProgramActor| p.params().values().to_vec();
    let plain = values(after_one_update(0.0, true, false));
    assert_eq!(values(after_one_update(0.5, true, false)), plain, "off by default");
    let penalised = after_one_update(0.5, true, true);
    assert!(
        printed_weight_norm(&penalised) < printed_weight_norm(&after_one_update(0.0, true, true)) - 1e-3,
        "with l1_search the search graph's cells shrink"
    );
}
