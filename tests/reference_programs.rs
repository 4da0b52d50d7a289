//! The hand-built reference programs (SPEC §1, issue "well-posed generalisation"): one program
//! per family, of the paper's class, optimal on every evaluation variant of the default layouts
//! — Hanoi goal `any` on 1–10 discs, Stacking on all 255 subsets of the route and on
//! `route-nested` 1–8, Hiking on all 255 subsets of the trail and on `trail-nested` 1–8 — and
//! the layouts where one program cannot be optimal everywhere, as controls.

use std::collections::BTreeMap;

use metaprl::env::{Env, EnvSpec, Family};
use metaprl::experiment::checkpoint::Reading;
use metaprl::experiment::eval::evaluate;
use metaprl::experiment::simplify;
use metaprl::policy::program::{ProgramActor, ir, parse, print, reference};
use metaprl::policy::{Actor, argmax};

/// Play one greedy episode from `seed`: (steps, completed, optimum).
fn play(p: &mut ProgramActor, spec: &EnvSpec, seed: u64) -> (u32, bool, u32) {
    let mut env = spec.make();
    let mut obs = vec![0.0; env.obs_dim()];
    let mut probs = vec![0.0; env.n_actions()];
    env.reset(seed, &mut obs);
    let optimum = env.optimal_steps().unwrap();
    p.reset_state();
    let mut steps = 0;
    loop {
        p.probs(&obs, &mut probs);
        let s = env.step(argmax(&probs), &mut obs);
        steps += 1;
        if s.done() {
            return (steps, s.terminated, optimum);
        }
    }
}

/// For every subset of the eight route / trail cells, a seed whose episode draws it (found by
/// trying seeds in order: the layouts come from the episode seed).
fn seeds_for_every_subset(family: &str) -> BTreeMap<Vec<u32>, (usize, u64)> {
    let mut found = BTreeMap::new();
    for size in 1..=8 {
        let spec = EnvSpec::parse(&format!("{family}:{size}")).unwrap();
        let mut env = spec.make();
        let mut obs = vec![0.0; env.obs_dim()];
        let want = (0..size).fold(1, |c, i| c * (8 - i) / (i + 1));
        let mut seen = 0;
        for seed in 0..200_000u64 {
            env.reset(seed, &mut obs);
            let key: Vec<u32> = obs.iter().map(|x| x.to_bits()).collect();
            if let std::collections::btree_map::Entry::Vacant(e) = found.entry(key) {
                e.insert((size, seed));
                seen += 1;
                if seen == want {
                    break;
                }
            }
        }
        assert_eq!(seen, want, "{family}:{size}: found {seen} of {want} subsets");
    }
    assert_eq!(found.len(), 255);
    found
}

fn optimal_on_every_subset(family: &str, mut p: ProgramActor) {
    for (size, seed) in seeds_for_every_subset(family).into_values() {
        let spec = EnvSpec::parse(&format!("{family}:{size}")).unwrap();
        let (steps, done, optimum) = play(&mut p, &spec, seed);
        assert!(
            done && steps == optimum,
            "{spec} seed {seed}: {steps} steps (optimum {optimum}), done {done}"
        );
    }
    for size in 1..=8 {
        let layout = if family == "stacking" {
            "route-nested"
        } else {
            "trail-nested"
        };
        let spec = EnvSpec::parse(&format!("{family}:{size}:{layout}")).unwrap();
        let r = evaluate(&mut p, &spec, 10, 0);
        assert_eq!(
            (r.success_rate, Some(r.mean_steps)),
            (1.0, r.optimal_steps),
            "{spec}: {r:?}"
        );
    }
}

#[test]
fn stacking_reference_is_optimal_on_every_route_subset() {
    let p = reference::stacking().unwrap();
    assert_eq!(p.shape().depths, [5]);
    let mut crisp = p.clone();
    optimal_on_every_subset("stacking", p);
    // Its conditions are crisp (gain 100), so it plays the same as it prints (`eval --crisp`).
    crisp.set_crisp(true);
    optimal_on_every_subset("stacking", crisp);
}

#[test]
fn hiking_reference_is_optimal_on_every_trail_subset() {
    let p = reference::hiking().unwrap();
    assert_eq!(p.shape().depths, [1], "a single leaf");
    optimal_on_every_subset("hiking", p);
}

#[test]
fn hanoi_reference_is_optimal_for_1_to_10_discs_with_the_state_carried() {
    let mut p = reference::hanoi().unwrap();
    assert_eq!(p.shape().depths, [4]);
    for n in 1..=10 {
        let spec = EnvSpec::parse(&format!("hanoi:{n}")).unwrap();
        // Ten episodes in a row, the GRU state carried across them (SPEC §4).
        let r = evaluate(&mut p, &spec, 10, 0);
        assert_eq!(r.optimal_steps, Some(f64::from((1u32 << n) - 1)));
        assert_eq!(
            (r.success_rate, Some(r.mean_steps)),
            (1.0, r.optimal_steps),
            "{spec}: {r:?}"
        );
    }
}

/// Controls: the same programs on the layouts the references are not made for. Goal `b` needs
/// the tower on B, which the fixed cycle direction gives only for odd n; the `fixed` layouts
/// put plates and stars off the route and trail.
#[test]
fn references_are_not_optimal_off_their_layouts() {
    let mut hanoi = reference::hanoi().unwrap();
    let even = evaluate(&mut hanoi, &EnvSpec::parse("hanoi:4:b").unwrap(), 1, 0);
    assert!(even.success_rate < 1.0 || even.mean_steps > 15.0, "{even:?}");
    let odd = evaluate(&mut hanoi, &EnvSpec::parse("hanoi:5:b").unwrap(), 1, 0);
    assert_eq!(
        (odd.success_rate, odd.mean_steps),
        (1.0, 31.0),
        "odd n ends on B: {odd:?}"
    );
    for (p, spec) in [
        (reference::stacking().unwrap(), "stacking:3:fixed"),
        (reference::hiking().unwrap(), "hiking:3:fixed"),
    ] {
        let mut p = p;
        let r = evaluate(&mut p, &EnvSpec::parse(spec).unwrap(), 1, 0);
        assert!(r.success_rate < 1.0, "{spec}: {r:?}");
    }
}

/// Hanoi 1–10 from the start state, ten episodes each in a row (the GRU state carried).
fn optimal_on_hanoi(mut p: ProgramActor) {
    for n in 1..=10 {
        let spec = EnvSpec::parse(&format!("hanoi:{n}")).unwrap();
        let r = evaluate(&mut p, &spec, 10, 0);
        assert_eq!(
            (r.success_rate, Some(r.mean_steps)),
            (1.0, r.optimal_steps),
            "{spec}: {r:?}"
        );
    }
}

fn optimal_everywhere(family: Family, p: ProgramActor) {
    match family {
        Family::Hanoi => optimal_on_hanoi(p),
        _ => optimal_on_every_subset(family.name(), p),
    }
}

/// The references print as readable programs of 28 (Hanoi: 3 GRU units), 24 (Stacking) and 18
/// (Hiking) weighted terms, and the text read back plays optimally in the crisp reading
/// (`metaprl reference` saves them crisp).
#[test]
fn references_print_as_readable_programs_that_play_optimally_as_printed() {
    for (family, size) in [(Family::Hanoi, 28), (Family::Stacking, 24), (Family::Hiking, 18)] {
        let mut p = reference::for_family(family).unwrap();
        p.set_crisp(true);
        let env = EnvSpec::parse(&format!("{}:3", family.name())).unwrap().make();
        let names = env.feature_names();
        let text = print::text(&p, &names, env.action_names()).unwrap();
        eprintln!("{}:\n{text}", family.name());
        let header = text.lines().next().unwrap();
        assert!(header.ends_with(&format!(", crisp reading, {size} terms")), "{header}");
        assert_eq!(ir::Program::from_actor(&p).unwrap().size(), size);
        match family {
            Family::Hiking => assert!(!text.contains("if ") && text.contains("cell_5_4"), "{text}"),
            Family::Stacking => assert_eq!(text.matches("if ").count(), 4, "{text}"),
            _ => assert_eq!(text.matches("update h").count(), 3, "{text}"),
        }
        let printed = parse::program(&text, &names, env.action_names())
            .unwrap()
            .to_actor()
            .unwrap();
        assert!(printed.is_crisp());
        optimal_everywhere(family, printed);
    }
}

/// Simplified on greedy episodes of every variant of 1–8 (Hanoi 1–10) from random training
/// layouts, the references stay optimal on every subset and variant, and lose terms.
#[test]
fn simplified_references_stay_optimal() {
    for (family, variants, size) in [
        (Family::Hanoi, "hanoi:1-10", 28),
        (Family::Stacking, "stacking:1-8", 24),
        (Family::Hiking, "hiking:1-8", 18),
    ] {
        let p = reference::for_family(family).unwrap();
        let variants = metaprl::env::parse_variants(variants).unwrap();
        let s = simplify::simplify_program(
            &p,
            &variants,
            0,
            simplify::Settings {
                episodes: 20,
                explore: 0.0,
                pass: Default::default(),
            },
        )
        .unwrap();
        assert_eq!(s.reading, Reading::Crisp, "{family:?}: the references are crisp");
        assert_eq!(s.record.crisp_disagreement, 0.0);
        assert_eq!(s.record.size_before, size);
        assert!(s.record.size_after < size, "{family:?}: {} terms", s.record.size_after);
        eprintln!("{family:?}: {}", s.summary());
        optimal_everywhere(family, s.actor);
    }
}
