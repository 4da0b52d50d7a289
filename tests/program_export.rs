//! The exported Rust and Python functions and the printed text (read back) return the same
//! greedy action as the policy, in both readings, on 10,000 states from random-walk rollouts
//! (GRU state carried along, as in evaluation); the GRU programs play with an input clip
//! (`program.clip_to_seen`) that binds on most states.

use std::io::Write;
use std::process::{Command, Stdio};

use metaprl::env::{Env, EnvSpec};
use metaprl::policy::program::{CellKind, ProgramActor, ProgramShape, parse, print};
use metaprl::policy::{Actor, argmax};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const STATES: usize = 10_000;

/// A depth-4 program with spread-out random parameters in the given reading, and states from a
/// random walk.
fn setup(cells: CellKind, env: &str, crisp: bool) -> (ProgramActor, Vec<Vec<f32>>, String) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let spec = EnvSpec::parse(env).unwrap();
    let mut e = spec.make();
    let shape = ProgramShape {
        cells,
        depths: vec![4],
        leaf: Default::default(),
    };
    let mut actor = ProgramActor::new(shape, e.obs_dim(), e.n_actions(), &mut rng);
    actor
        .params_mut()
        .values_mut()
        .iter_mut()
        .for_each(|w| *w = rng.random_range(-2.0..2.0));
    // Conditions near ½ on many states, where the two readings part.
    let names: Vec<String> = actor
        .params()
        .names()
        .filter(|n| n.starts_with("cond."))
        .map(String::from)
        .collect();
    for name in names {
        actor.params_mut().get_mut(&name).iter_mut().for_each(|w| *w *= 0.25);
    }
    actor.set_crisp(crisp);
    if cells == CellKind::Gru {
        let d = e.obs_dim();
        let lo: Vec<f32> = (0..d).map(|i| 0.05 * (i % 3) as f32).collect();
        let hi: Vec<f32> = (0..d).map(|i| 0.3 + 0.1 * (i % 4) as f32).collect();
        actor.set_input_clip(Some(metaprl::policy::program::InputClip { lo, hi }));
    }
    let mut obs = vec![0.0; e.obs_dim()];
    e.reset(0, &mut obs);
    let mut states = Vec::with_capacity(STATES);
    for i in 0..STATES {
        states.push(obs.clone());
        if e.step(rng.random_range(0..e.n_actions()), &mut obs).done() {
            e.reset(i as u64, &mut obs);
        }
    }
    (actor, states, spec.to_string())
}

/// The policy's actions, checked against the program read back from its printed text (which
/// must act the same on every state) and the other reading (which must not, or the test would
/// not tell the readings apart).
fn policy_and_text_actions(actor: &mut ProgramActor, states: &[Vec<f32>], env: &str) -> Vec<usize> {
    let want = policy_actions(actor, states);
    let e = EnvSpec::parse(env).unwrap().make();
    let text = print::text(actor, &e.feature_names(), e.action_names()).unwrap();
    let parsed = parse::program(&text, &e.feature_names(), e.action_names()).unwrap();
    let mut printed = parsed.to_actor().unwrap();
    assert_eq!(
        policy_actions(&mut printed, states),
        want,
        "the printed text plays otherwise"
    );
    let mut other = actor.clone();
    other.set_crisp(!actor.is_crisp());
    let differ = policy_actions(&mut other, states)
        .iter()
        .zip(&want)
        .filter(|(a, b)| a != b)
        .count();
    assert!(differ > 50, "the two readings differ on only {differ} states");
    want
}

fn policy_actions(actor: &mut ProgramActor, states: &[Vec<f32>]) -> Vec<usize> {
    actor.reset_state();
    let mut probs = vec![0.0; actor.n_actions()];
    states
        .iter()
        .map(|s| {
            actor.probs(s, &mut probs);
            argmax(&probs)
        })
        .collect()
}

fn input(states: &[Vec<f32>]) -> String {
    states
        .iter()
        .map(|s| s.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(" ") + "\n")
        .collect()
}

fn run(mut cmd: Command, stdin: &str) -> Vec<usize> {
    let mut child = cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).spawn().expect("start");
    child.stdin.take().unwrap().write_all(stdin.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| l.trim().parse().unwrap())
        .collect()
}

/// A directory of the calling test's own (removed when the guard drops).
fn scratch() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("metaprl-export-").tempdir().unwrap()
}

fn check_rust(cells: CellKind, env: &str, crisp: bool) {
    let (mut actor, states, env) = setup(cells, env, crisp);
    let want = policy_and_text_actions(&mut actor, &states, &env);
    let k = actor.shape().conditions();
    let main = format!(
        "{}\nfn main() {{\n    use std::io::BufRead;\n    let mut h = vec![0.0f32; {k}];\n    \
         for line in std::io::stdin().lock().lines() {{\n        \
         let obs: Vec<f32> = line.unwrap().split_whitespace().map(|x| x.parse().unwrap()).collect();\n        \
         println!(\"{{}}\", act(&obs, &mut h));\n    }}\n}}\n",
        print::rust(&actor, &env).unwrap()
    );
    let tmp = scratch();
    let dir = tmp.path();
    std::fs::write(dir.join("act.rs"), main).unwrap();
    let status = Command::new("rustc")
        .args(["-O", "--edition", "2021", "-o"])
        .arg(dir.join("act"))
        .arg(dir.join("act.rs"))
        .status()
        .unwrap();
    assert!(status.success(), "the Rust export compiles");
    let got = run(Command::new(dir.join("act")), &input(&states));
    let same = got.iter().zip(&want).filter(|(a, b)| a == b).count();
    assert_eq!(
        same, STATES,
        "{cells:?} (crisp {crisp}): {same} of {STATES} actions agree"
    );
}

fn check_python(cells: CellKind, env: &str, crisp: bool) {
    let (mut actor, states, env) = setup(cells, env, crisp);
    let want = policy_and_text_actions(&mut actor, &states, &env);
    let k = actor.shape().conditions();
    let script = format!(
        "{}\nimport sys\nh = [0.0] * {k}\nfor line in sys.stdin:\n    print(act([float(x) for x in line.split()], h))\n",
        print::python(&actor, &env).unwrap()
    );
    let tmp = scratch();
    let dir = tmp.path();
    std::fs::write(dir.join("act.py"), script).unwrap();
    let mut cmd = Command::new("python3");
    cmd.arg(dir.join("act.py"));
    let got = run(cmd, &input(&states));
    let same = got.iter().zip(&want).filter(|(a, b)| a == b).count();
    // Python computes in f64, the policy in f32: only near-ties may differ.
    assert!(
        same >= STATES - 5,
        "{cells:?} (crisp {crisp}): {same} of {STATES} actions agree"
    );
}

#[test]
fn rust_export_matches_linear_program() {
    check_rust(CellKind::Linear, "stacking:3", false);
    check_rust(CellKind::Linear, "stacking:3", true);
}

#[test]
fn rust_export_matches_gru_program() {
    check_rust(CellKind::Gru, "hanoi:3", false);
    check_rust(CellKind::Gru, "hanoi:3", true);
}

#[test]
fn python_export_matches_linear_program() {
    check_python(CellKind::Linear, "stacking:3", false);
    check_python(CellKind::Linear, "stacking:3", true);
}

#[test]
fn python_export_matches_gru_program() {
    check_python(CellKind::Gru, "hanoi:3", false);
    check_python(CellKind::Gru, "hanoi:3", true);
}
