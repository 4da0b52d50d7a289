//! The simplification after training never changes an action on the states it was checked on
//! (a property over random programs and recorded sequences), chooses the crisp reading exactly
//! when it acts as the trained soft chain on every recorded state, and folds the features that
//! never varied.

use metaprl::env::{Env, EnvSpec};
use metaprl::policy::Actor;
use metaprl::policy::program::ir::{Program, Reading};
use metaprl::policy::program::simplify::{
    Options, Recorded, Sequence, actions, least_condition_margin, margins, simplify, simplify_keeping, simplify_with,
};
use metaprl::policy::program::{CellKind, ProgramActor, ProgramShape, reference};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random program of `depth` on `env`: weights in ±2, a share of them 0.
fn random_program(cells: CellKind, depth: usize, env: &str, sparsity: f64, seed: u64) -> ProgramActor {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let e = EnvSpec::parse(env).unwrap().make();
    let shape = ProgramShape {
        cells,
        depths: vec![depth],
        leaf: metaprl::policy::program::LeafKind::Standard,
    };
    let mut p = ProgramActor::new(shape, e.obs_dim(), e.n_actions(), &mut rng);
    p.params_mut().values_mut().iter_mut().for_each(|w| {
        *w = if rng.random_bool(sparsity) {
            0.0
        } else {
            rng.random_range(-2.0..2.0)
        };
    });
    p
}

/// `n` random-walk sequences of `len` states on `env`, with `p`'s soft actions recorded.
fn record(p: &ProgramActor, env: &str, n: usize, len: usize, seed: u64) -> Recorded {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut e = EnvSpec::parse(env).unwrap().make();
    let mut obs = vec![0.0; e.obs_dim()];
    let mut rec = Recorded::default();
    for s in 0..n {
        let mut seq = Sequence::default();
        e.reset(seed + s as u64, &mut obs);
        for _ in 0..len {
            seq.obs.extend_from_slice(&obs);
            if e.step(rng.random_range(0..e.n_actions()), &mut obs).done() {
                e.reset(rng.random(), &mut obs);
            }
        }
        rec.sequences.push(seq);
    }
    let mut soft = p.clone();
    soft.set_crisp(false);
    let all = actions(&mut soft, &rec);
    let mut at = 0;
    for seq in &mut rec.sequences {
        seq.actions = all[at..at + len].to_vec();
        at += len;
    }
    rec
}

/// A dense random program of depth 3 on `env` and 3 recorded random walks of 80 states.
fn dense(cells: CellKind, env: &str, seed: u64) -> (Program, Recorded) {
    let trained = random_program(cells, 3, env, 0.0, seed);
    let rec = record(&trained, env, 3, 80, seed);
    (Program::from_actor(&trained).unwrap(), rec)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn simplification_never_changes_an_action_on_the_states_it_was_checked_on(
        gru in any::<bool>(),
        depth in 1usize..5,
        env in prop::sample::select(vec!["hanoi:3", "stacking:2", "hiking:2"]),
        sparsity in 0.0f64..0.9,
        seed in 0u64..10_000,
    ) {
        let cells = if gru { CellKind::Gru } else { CellKind::Linear };
        let trained = random_program(cells, depth, env, sparsity, seed);
        let rec = record(&trained, env, 3, 60, seed);
        let ir = Program::from_actor(&trained).unwrap();
        let out = simplify(&ir, &rec).unwrap();
        let want: Vec<usize> = rec.sequences.iter().flat_map(|s| s.actions.clone()).collect();
        let mut simplified = out.program.to_actor().unwrap();
        prop_assert_eq!(actions(&mut simplified, &rec), want.clone());
        prop_assert!(out.size_after <= out.size_before);
        prop_assert_eq!(out.size_before, ir.size());
        prop_assert_eq!(out.states, want.len());
        // The reading: crisp exactly when the crisp reading of the trained program acts as
        // the soft one on every recorded state.
        let mut crisp = trained.clone();
        crisp.set_crisp(true);
        let differ = actions(&mut crisp, &rec).iter().zip(&want).filter(|(a, b)| a != b).count();
        prop_assert_eq!(out.crisp_disagreements, differ);
        let reading = if differ == 0 { Reading::Crisp } else { Reading::Soft };
        prop_assert_eq!(out.program.reading, reading);
        prop_assert_eq!(simplified.is_crisp(), differ == 0);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Every change the pass keeps, the refit between rounds of dropping and the crisp reading
    /// it may try included, passes the check: every recorded action and the kept share of each
    /// state's margin in the reading the pass chose first (at most the cap); a program the crisp try made crisp
    /// reads every condition at least the crisp margin from its threshold.
    #[test]
    fn a_kept_margin_is_kept_on_every_state_checked(
        gru in any::<bool>(),
        depth in 1usize..4,
        env in prop::sample::select(vec!["hanoi:3", "stacking:2", "hiking:2"]),
        seed in 0u64..10_000,
        keep in 0.0f32..0.9,
        refit_l1 in prop::sample::select(vec![0.0f32, 0.01, 0.3]),
        crisp in any::<bool>(),
        crisp_margin in prop::sample::select(vec![0.0f32, 1.0]),
        margin_cap in prop::sample::select(vec![0.0f32, 0.5, 2.0]),
        crisp_first in any::<bool>(),
        eliminate in any::<bool>(),
    ) {
        let cells = if gru { CellKind::Gru } else { CellKind::Linear };
        let trained = random_program(cells, depth, env, 0.3, seed);
        let rec = record(&trained, env, 2, 50, seed);
        let ir = Program::from_actor(&trained).unwrap();
        let out = simplify_with(&ir, &rec, Options { keep, refit_l1, crisp, crisp_margin, margin_cap, crisp_first, eliminate }).unwrap();
        // The crisp reading first where it acts as the soft one; the refit may then move a
        // soft program to the crisp reading (a decision list).
        let first = if out.crisp_disagreements == 0 { Reading::Crisp } else { Reading::Soft };
        prop_assert!((crisp && refit_l1 > 0.0) || out.program.reading == first);
        let mut start = Program { reading: first, ..ir.clone() }.to_actor().unwrap();
        let before = margins(&mut start, &rec);
        let mut simplified = out.program.to_actor().unwrap();
        let want: Vec<usize> = rec.sequences.iter().flat_map(|s| s.actions.clone()).collect();
        prop_assert_eq!(actions(&mut simplified, &rec), want);
        let cap = if margin_cap > 0.0 { margin_cap } else { f32::INFINITY };
        for (after, before) in margins(&mut simplified, &rec).iter().zip(&before) {
            prop_assert!(*after >= (keep * before).min(cap), "margin {} < min({} × {}, {})", after, keep, before, cap);
        }
        if first == Reading::Soft && out.program.reading == Reading::Crisp {
            let least = least_condition_margin(&out.program, &rec).unwrap();
            prop_assert!(least >= crisp_margin, "a condition read at |logit| {} < {}", least, crisp_margin);
        }
        prop_assert!(out.size_after <= out.size_before);
    }
}

/// On a dense random program the refit finds a smaller program than dropping alone (the same
/// recorded actions): the weights it moves let more terms go.
#[test]
fn the_refit_shrinks_a_dense_program_further_than_dropping_alone() {
    for (cells, env) in [(CellKind::Linear, "hiking:2"), (CellKind::Gru, "stacking:2")] {
        let trained = random_program(cells, 3, env, 0.0, 11);
        let rec = record(&trained, env, 3, 80, 11);
        let ir = Program::from_actor(&trained).unwrap();
        let plain = simplify_keeping(&ir, &rec, 0.5).unwrap();
        let refit = simplify_with(
            &ir,
            &rec,
            Options {
                keep: 0.5,
                refit_l1: 0.1,
                crisp: false,
                crisp_margin: 0.0,
                margin_cap: 0.0,
                crisp_first: false,
                eliminate: false,
            },
        )
        .unwrap();
        assert!(
            refit.size_after * 4 <= plain.size_after * 3,
            "{cells:?} {env}: {} terms with the refit, {} without",
            refit.size_after,
            plain.size_after
        );
    }
}

/// On 6 dense random programs (linear conditions on hiking:2 and GRU ones on stacking:2 in
/// turn) the pass at `with` keeps every recorded action and is never larger than at `without`:
/// on how many it is smaller.
fn smaller_than(with: Options, without: Options) -> usize {
    (0..6)
        .filter(|&seed| {
            let (cells, env) = if seed % 2 == 0 {
                (CellKind::Linear, "hiking:2")
            } else {
                (CellKind::Gru, "stacking:2")
            };
            let (ir, rec) = dense(cells, env, seed);
            let (a, b) = (
                simplify_with(&ir, &rec, with).unwrap(),
                simplify_with(&ir, &rec, without).unwrap(),
            );
            let want: Vec<usize> = rec.sequences.iter().flat_map(|s| s.actions.clone()).collect();
            assert_eq!(actions(&mut a.program.to_actor().unwrap(), &rec), want, "seed {seed}");
            assert!(
                a.size_after <= b.size_after,
                "seed {seed}: {} terms, {} without",
                a.size_after,
                b.size_after
            );
            a.size_after < b.size_after
        })
        .count()
}

/// Backward elimination (each term held at 0 and the rest refitted) removes terms the rounds of
/// refit and dropping leave: smaller on most dense random programs.
#[test]
fn backward_elimination_removes_terms_the_rounds_leave() {
    let refit = Options {
        keep: 0.5,
        refit_l1: 0.1,
        ..Options::default()
    };
    let smaller = smaller_than(
        Options {
            eliminate: true,
            ..refit
        },
        refit,
    );
    assert!(smaller >= 4, "smaller on {smaller} of 6");
}

/// Capping the margin a state keeps lets terms go that half of a wide margin held: on dense
/// random programs (whose margins are mostly below 1 nat) the pass at a cap of 0.3 nats is
/// smaller on most.
#[test]
fn a_margin_cap_lets_more_terms_go() {
    let keep = Options {
        keep: 0.5,
        ..Options::default()
    };
    let smaller = smaller_than(
        Options {
            margin_cap: 0.3,
            ..keep
        },
        keep,
    );
    assert!(smaller >= 4, "smaller on {smaller} of 6");
}

/// The crisp try from the weights as trained (`crisp_first`) finds decision lists where the
/// try after dropping, left with the soft program's few terms, mostly does not: on 12 dense
/// random programs (soft, their readings acting otherwise on some recorded states), at least
/// twice as many and 6 or more, each acting as recorded with every condition read at least
/// the crisp margin from its threshold.
#[test]
fn the_crisp_try_first_makes_more_decision_lists() {
    let (mut first, mut late) = (0, 0);
    for (cells, env) in [
        (CellKind::Linear, "stacking:2"),
        (CellKind::Gru, "stacking:2"),
        (CellKind::Linear, "hanoi:3"),
    ] {
        for seed in 0..4 {
            let (ir, rec) = dense(cells, env, seed);
            let at = |crisp_first| {
                let opts = Options {
                    keep: 0.5,
                    refit_l1: 0.1,
                    crisp: true,
                    crisp_margin: 1.0,
                    crisp_first,
                    ..Options::default()
                };
                simplify_with(&ir, &rec, opts).unwrap()
            };
            let out = at(true);
            assert!(out.crisp_disagreements > 0, "{cells:?} {env} {seed}: soft first");
            if out.program.reading == Reading::Crisp {
                first += 1;
                let want: Vec<usize> = rec.sequences.iter().flat_map(|s| s.actions.clone()).collect();
                assert_eq!(
                    actions(&mut out.program.to_actor().unwrap(), &rec),
                    want,
                    "{cells:?} {env} {seed}"
                );
                assert!(
                    least_condition_margin(&out.program, &rec).unwrap() >= 1.0,
                    "{cells:?} {env} {seed}"
                );
            }
            late += usize::from(at(false).program.reading == Reading::Crisp);
        }
    }
    assert!(
        first >= 2 * late && first >= 6,
        "crisp: {first} trying first, {late} after dropping"
    );
}

/// A crisp program (the Stacking reference, conditions at gain 100) reads crisp; the same
/// program with every weight × 0.02 no longer acts alike in its two readings and stays soft.
#[test]
fn the_reading_is_crisp_only_where_both_readings_act_alike() {
    let sharp = reference::stacking().unwrap();
    let mut soft = sharp.clone();
    soft.params_mut().values_mut().iter_mut().for_each(|w| *w *= 0.02);
    for (p, crisp) in [(sharp, true), (soft, false)] {
        let rec = record(&p, "stacking:4", 4, 200, 3);
        let out = simplify(&Program::from_actor(&p).unwrap(), &rec).unwrap();
        assert_eq!(
            out.program.reading == Reading::Crisp,
            crisp,
            "{} disagreements",
            out.crisp_disagreements
        );
        assert_eq!(out.crisp_disagreements == 0, crisp);
    }
}

/// The weights on features that never varied over the recorded states go (folded into the
/// biases); the simplification is deterministic.
#[test]
fn features_that_never_varied_are_folded_and_the_pass_is_deterministic() {
    for cells in [CellKind::Linear, CellKind::Gru] {
        // Stacking with 2 plates: the piles 2… and most cells never change.
        let trained = random_program(cells, 3, "stacking:2", 0.0, 5);
        let rec = record(&trained, "stacking:2", 3, 80, 5);
        let out = simplify(&Program::from_actor(&trained).unwrap(), &rec).unwrap();
        let d = trained.obs_dim();
        let varied: Vec<bool> = (0..d)
            .map(|i| {
                let mut x = rec.sequences.iter().flat_map(|s| s.obs.chunks(d).map(move |o| o[i]));
                let first = x.next().unwrap();
                x.any(|v| v != first)
            })
            .collect();
        let reads = out.program.reads();
        let constant_read = (0..d).filter(|&i| !varied[i] && reads[i]).count();
        assert_eq!(
            constant_read, 0,
            "{cells:?}: {constant_read} constant features still read"
        );
        assert!(
            varied.iter().filter(|&&v| !v).count() > 20,
            "most Stacking features are constant here"
        );
        assert!(
            out.size_after < out.size_before / 2,
            "{cells:?}: {} of {}",
            out.size_after,
            out.size_before
        );
        let again = simplify(&Program::from_actor(&trained).unwrap(), &rec).unwrap();
        assert_eq!(again.program, out.program, "{cells:?}: not deterministic");
    }
}

/// The crisp try's condition margin: a random soft program (Hanoi-3, seed 7, whose crisp try
/// succeeds either way) refitted crisp with a margin of 2 reads every condition at least that
/// far from its threshold on the recorded states; without it, one condition sits within 0.5.
#[test]
fn the_crisp_try_keeps_its_conditions_off_their_thresholds() {
    let soft = random_program(CellKind::Linear, 2, "hanoi:3", 0.3, 7);
    let rec = record(&soft, "hanoi:3", 2, 50, 7);
    let ir = Program::from_actor(&soft).unwrap();
    let least = |crisp_margin: f32| {
        let opts = Options {
            keep: 0.5,
            refit_l1: 0.03,
            crisp: true,
            crisp_margin,
            margin_cap: 0.0,
            crisp_first: false,
            eliminate: false,
        };
        let out = simplify_with(&ir, &rec, opts).unwrap();
        assert!(out.crisp_disagreements > 0, "the soft reading is chosen first");
        assert_eq!(
            out.program.reading,
            Reading::Crisp,
            "the crisp try fails at {crisp_margin}"
        );
        least_condition_margin(&out.program, &rec).unwrap()
    };
    let (without, with) = (least(0.0), least(2.0));
    assert!(without < 0.5, "without the margin: {without}");
    assert!((2.0..f32::INFINITY).contains(&with), "with the margin: {with}");
}

/// A condition without a term, in the soft reading (B = σ(b) weighs its leaf by a constant):
/// one far below ½ goes with its leaf, one far above ends the chain there, each kept only
/// because the check passes. The programs: random, with condition 1 made constant and the
/// leaves it (nearly) silences zeroed, the first seed whose reading is soft.
#[test]
fn a_soft_condition_without_a_term_goes_with_its_branch() {
    use metaprl::policy::program::ir::Conditions;
    for (cells, b, left) in [
        (CellKind::Linear, -10.0, 2),
        (CellKind::Linear, 10.0, 1),
        (CellKind::Gru, -10.0, 2),
    ] {
        let (ir, rec, out) = (0..50)
            .map(|seed| {
                let mut ir = Program::from_actor(&random_program(cells, 4, "hiking:2", 0.0, seed)).unwrap();
                match &mut ir.conditions {
                    Conditions::Linear(c) => {
                        c[1].w.iter_mut().for_each(|w| *w = 0.0);
                        c[1].b = b;
                    }
                    Conditions::Gru(u) => (u[1].read_a, u[1].read_b) = (0.0, b),
                }
                let silenced = if b < 0.0 { 1..2 } else { 2..ir.leaves.len() };
                for leaf in &mut ir.leaves[silenced] {
                    leaf.iter_mut().for_each(|a| {
                        a.w.iter_mut().for_each(|w| *w = 0.0);
                        a.b = 0.0;
                    });
                }
                let rec = record(&ir.to_actor().unwrap(), "hiking:2", 3, 80, seed);
                let out = simplify(&ir, &rec).unwrap();
                (ir, rec, out)
            })
            .find(|(_, _, out)| out.crisp_disagreements > 0)
            .expect("a soft program");
        assert_eq!(out.program.reading, Reading::Soft);
        assert_eq!(ir.conditions.len(), 3);
        assert!(
            out.program.conditions.len() <= left,
            "{cells:?} {b}: {} conditions left",
            out.program.conditions.len()
        );
        let want: Vec<usize> = rec.sequences.iter().flat_map(|s| s.actions.clone()).collect();
        assert_eq!(
            actions(&mut out.program.to_actor().unwrap(), &rec),
            want,
            "{cells:?} {b}"
        );
    }
}
