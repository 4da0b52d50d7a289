//! The exported Rust and Python functions return the same greedy action as the policy, on
//! 10,000 states from random-walk rollouts (GRU state carried along, as in evaluation); the GRU
//! programs play with an input clip (`program.clip_to_seen`) that binds on most states.

use std::io::Write;
use std::process::{Command, Stdio};

use metaprl::env::{Env, EnvSpec};
use metaprl::policy::program::{CellKind, ProgramActor, ProgramShape, print};
use metaprl::policy::{Actor, argmax};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const STATES: usize = 10_000;

/// A depth-4 program with spread-out random parameters, and states from a random walk.
fn setup(cells: CellKind, env: &str) -> (ProgramActor, Vec<Vec<f32>>, String) {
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

fn check_rust(cells: CellKind, env: &str) {
    let (mut actor, states, env) = setup(cells, env);
    let want = policy_actions(&mut actor, &states);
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
    assert_eq!(same, STATES, "{cells:?}: {same} of {STATES} actions agree");
}

fn check_python(cells: CellKind, env: &str) {
    let (mut actor, states, env) = setup(cells, env);
    let want = policy_actions(&mut actor, &states);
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
    assert!(same >= STATES - 5, "{cells:?}: {same} of {STATES} actions agree");
}

#[test]
fn rust_export_matches_linear_program() {
    check_rust(CellKind::Linear, "hanoi:3");
}

#[test]
fn rust_export_matches_gru_program() {
    check_rust(CellKind::Gru, "stacking:3");
}

#[test]
fn python_export_matches_linear_program() {
    check_python(CellKind::Linear, "hanoi:3");
}

#[test]
fn python_export_matches_gru_program() {
    check_python(CellKind::Gru, "stacking:3");
}
