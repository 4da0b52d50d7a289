//! The printed text of a program is the program: over random programs (linear and GRU
//! conditions, crisp and soft readings, depths 1–5, sparse weights of every magnitude, with and
//! without an input clip) the parser reads back exactly what the printer wrote, weight for
//! weight bit for bit, and the program built from the text plays exactly as the original on
//! every state tested.

use metaprl::policy::Actor;
use metaprl::policy::program::InputClip;
use metaprl::policy::program::ir::{Affine, Conditions, Gate, GruUnit, Program, Reading};
use metaprl::policy::program::{parse, print};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

/// A weight: often 0, else of any sign and magnitude (tiny, ordinary, huge).
fn weight() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => Just(0.0f32),
        1 => Just(-0.0f32),
        3 => -3.0f32..3.0,
        1 => (-30i32..30, -1.0f32..1.0).prop_map(|(e, m)| m * 10f32.powi(e)),
        1 => (-20i32..20).prop_map(|n| n as f32),
    ]
}

fn affine(d: usize) -> impl Strategy<Value = Affine> {
    (prop::collection::vec(weight(), d), weight()).prop_map(|(w, b)| Affine { w, b })
}

fn gate(d: usize) -> impl Strategy<Value = Gate> {
    (affine(d), weight(), weight()).prop_map(|(input, w_h, b_h)| Gate { input, w_h, b_h })
}

fn unit(d: usize) -> impl Strategy<Value = GruUnit> {
    (gate(d), gate(d), gate(d), weight(), weight()).prop_map(|(r, z, n, read_a, read_b)| GruUnit {
        gates: [r, z, n],
        read_a,
        read_b,
    })
}

/// A random program over `d` features and `a` actions.
fn program() -> impl Strategy<Value = Program> {
    (
        1usize..6,
        1usize..5,
        0usize..5,
        any::<bool>(),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_flat_map(|(d, a, k, gru, crisp, clip)| {
            let conditions = if gru {
                prop::collection::vec(unit(d), k).prop_map(Conditions::Gru).boxed()
            } else {
                prop::collection::vec(affine(d), k).prop_map(Conditions::Linear).boxed()
            };
            let leaves = prop::collection::vec(prop::collection::vec(affine(d), a), k + 1);
            let ranges = prop::collection::vec((-2.0f32..0.0, 0.0f32..2.0), d);
            (conditions, leaves, ranges).prop_map(move |(conditions, leaves, ranges)| Program {
                conditions,
                leaves,
                reading: if crisp { Reading::Crisp } else { Reading::Soft },
                clip: clip.then(|| InputClip {
                    lo: ranges.iter().map(|r| r.0).collect(),
                    hi: ranges.iter().map(|r| r.1).collect(),
                }),
            })
        })
}

fn names(p: &Program) -> (Vec<String>, Vec<String>) {
    let features = (0..p.obs_dim()).map(|i| format!("f_{i}")).collect();
    let actions = (0..p.n_actions()).map(|j| format!("act{j}")).collect();
    (features, actions)
}

/// Every value of the program as bits (zero of either sign as +0, which weigh alike).
fn bits(p: &Program) -> Vec<u32> {
    let mut out = Vec::new();
    let mut affine = |a: &Affine| out.extend(a.w.iter().chain([&a.b]).map(|x| (x + 0.0).to_bits()));
    match &p.conditions {
        Conditions::Linear(c) => c.iter().for_each(&mut affine),
        Conditions::Gru(u) => {
            for u in u {
                for g in &u.gates {
                    affine(&g.input);
                    affine(&Affine {
                        w: vec![g.w_h],
                        b: g.b_h,
                    });
                }
                affine(&Affine {
                    w: vec![u.read_a],
                    b: u.read_b,
                });
            }
        }
    }
    p.leaves.iter().flatten().for_each(&mut affine);
    if let Some(c) = &p.clip {
        out.extend(c.lo.iter().chain(&c.hi).map(|x| x.to_bits()));
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn the_parser_reads_back_exactly_what_the_printer_writes(p in program()) {
        let (features, actions) = names(&p);
        let actions: Vec<&str> = actions.iter().map(String::as_str).collect();
        let text = print::render(&p, &features, &actions);
        let back = parse::program(&text, &features, &actions)
            .map_err(|e| TestCaseError::fail(format!("{e:#}\n{text}")))?;
        let want = p.with_printed_clip();
        prop_assert_eq!(bits(&back), bits(&want), "{}", text);
        prop_assert_eq!(back.reading, p.reading);
        prop_assert_eq!(back.conditions.kind(), p.conditions.kind());
        prop_assert_eq!(back.size(), p.size());
        // And the text of what was read is the text that was read.
        prop_assert_eq!(print::render(&back, &features, &actions), text);
    }

    #[test]
    fn the_program_built_from_the_text_plays_as_the_original(p in program(), seed in 0u64..1000) {
        let (features, actions) = names(&p);
        let actions: Vec<&str> = actions.iter().map(String::as_str).collect();
        let text = print::render(&p, &features, &actions);
        let mut original = p.to_actor().unwrap();
        let mut printed = parse::program(&text, &features, &actions).unwrap().to_actor().unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let a = p.n_actions();
        let (mut x, mut y) = (vec![0.0f32; a], vec![0.0f32; a]);
        for _ in 0..50 {
            let obs: Vec<f32> = (0..p.obs_dim()).map(|_| rng.random_range(-3.0f32..3.0)).collect();
            original.probs(&obs, &mut x);
            printed.probs(&obs, &mut y);
            let same = x.iter().zip(&y).all(|(u, v)| u.to_bits() == v.to_bits() || (u.is_nan() && v.is_nan()));
            prop_assert!(same, "{:?} vs {:?}\n{}", x, y, text);
            prop_assert_eq!(original.state(), printed.state());
        }
    }
}

/// The parser refuses a text that is not a program as printed, naming the line.
#[test]
fn a_damaged_text_is_an_error_naming_its_line() {
    let mut p = metaprl::policy::program::reference::stacking().unwrap();
    p.set_crisp(true);
    let env = metaprl::env::EnvSpec::parse("stacking:3").unwrap().make();
    use metaprl::env::Env;
    let (features, actions) = (env.feature_names(), env.action_names());
    let text = print::text(&p, &features, actions).unwrap();
    assert!(parse::program(&text, &features, actions).is_ok());
    for (damage, want) in [
        (text.replace("gripper_row", "gripper_rho"), "not a feature"),
        (text.replace("24 terms", "25 terms"), "the header says 25 terms"),
        (text.replacen("    }\n", "", 1), "line"),
        (text.replace("stack: ", "stock: "), "line"),
        (text.replace("12.5", "12.5.5"), "not a number"),
        (text.clone() + "extra\n", "unexpected"),
    ] {
        assert_ne!(damage, text);
        let e = format!("{:#}", parse::program(&damage, &features, actions).unwrap_err());
        assert!(e.contains(want), "{want:?} not in {e}");
    }
}
