//! Issue 4, "Must show: PRL with linear cells trained with PPO solves Hanoi-2 and Stacking-2
//! optimally and prints a readable program", in release mode
//! (`cargo test --release --test program_learning`). Each run goes through the command line as a
//! user would: `metaprl train --method prl --env ENV --steps N --seed S --out DIR` (bilevel search
//! of the depth-6 graph for half the steps, extraction of d* = argmax v, fine-tuning of the
//! extracted program), then `metaprl eval DIR --json` (10 greedy episodes) and `metaprl program
//! DIR`. Runs are separate processes, two at a time (the machine has two cores; each run is
//! single-threaded).

mod common;

use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::Instant;

use common::TempDir;
use metaprl::env::EnvSpec;
use metaprl::experiment::{checkpoint, eval::evaluate};
use metaprl::policy::program::CellKind;

const BIN: &str = env!("CARGO_BIN_EXE_metaprl");

/// The tests take turns: each already keeps both cores busy with its two runs.
static CORES: Mutex<()> = Mutex::new(());

struct Run {
    env: &'static str,
    seed: u64,
    dir: TempDir,
}

fn spawn_train(run: &Run, steps: u64, extra: &[&str]) -> Child {
    let (steps, seed) = (steps.to_string(), run.seed.to_string());
    let dir = run.dir.path().to_str().unwrap();
    let mut args = vec![
        "train", "--method", "prl", "--env", run.env, "--steps", &steps, "--seed", &seed, "--out", dir,
    ];
    args.extend_from_slice(extra);
    Command::new(BIN)
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("metaprl runs")
}

fn output(args: &[&str]) -> String {
    let out = Command::new(BIN).args(args).output().expect("metaprl runs");
    assert!(
        out.status.success(),
        "metaprl {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Train one PRL run per seed (two at a time) and check each: greedy-optimal through the CLI's
/// eval, an extracted program in the checkpoint that plays the same through the library, a
/// printed if/else program, and metrics that show the search and the extraction.
fn assert_prl_solves(env: &'static str, steps: u64, seeds: &[u64], extra: &[&str], optimum: f64) {
    let _cores = CORES.lock().unwrap_or_else(|e| e.into_inner());
    let t = Instant::now();
    let runs: Vec<Run> = seeds
        .iter()
        .map(|&seed| Run {
            env,
            seed,
            dir: TempDir::new(&format!("{}-s{seed}", env.replace(':', "-"))),
        })
        .collect();
    for pair in runs.chunks(2) {
        let children: Vec<(&Run, Child)> = pair.iter().map(|r| (r, spawn_train(r, steps, extra))).collect();
        for (r, child) in children {
            let out = child.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "{env} seed {}: train failed: {}",
                r.seed,
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }
    let mut printed = false;
    let mut failures = Vec::new();
    for r in &runs {
        let dir = r.dir.path().to_str().unwrap();
        let json: serde_json::Value = serde_json::from_str(&output(&["eval", dir, "--json"])).unwrap();
        let res = &json[0];
        let (steps_taken, success) = (
            res["mean_steps"].as_f64().unwrap(),
            res["success_rate"].as_f64().unwrap(),
        );
        let seconds: f64 = std::fs::read_to_string(r.dir.join("timing.csv"))
            .unwrap()
            .lines()
            .last()
            .and_then(|l| l.split(',').nth(2).map(|s| s.parse().unwrap()))
            .unwrap();
        let text = output(&["program", dir]);
        // The first line names v at extraction; the program's own header follows.
        let mut lines = text.lines();
        let v_line = lines.next().unwrap_or_default().to_string();
        assert!(
            v_line.starts_with("// architecture distribution v at extraction: [depth 1: "),
            "{v_line}"
        );
        let header = lines.next().unwrap_or_default().to_string();
        eprintln!(
            "{env} seed {}: greedy mean steps {steps_taken}, success {success} ({seconds:.1} s); {header}",
            r.seed
        );
        assert_eq!(res["optimal_steps"].as_f64(), Some(optimum), "{env}: {res}");
        assert_eq!(res["episodes"].as_u64(), Some(10));
        if success != 1.0 || steps_taken != optimum {
            failures.push(format!("seed {}: mean steps {steps_taken}, success {success}", r.seed));
            continue;
        }
        // The checkpoint holds the extracted program (one depth, no W), of the cells asked for,
        // and it plays the same through the library.
        let (meta, mut actor, _) = checkpoint::load(r.dir.path()).unwrap();
        assert_eq!(meta.method, "prl");
        let p = actor.program().expect("a programmatic policy");
        assert_eq!(p.shape().depths.len(), 1, "{env} seed {}: not extracted", r.seed);
        let cells = if extra.contains(&"gru") {
            CellKind::Gru
        } else {
            CellKind::Linear
        };
        assert_eq!(p.shape().cells, cells);
        assert!(p.arch_params().is_empty());
        let depth = p.shape().depths[0];
        let lib = evaluate(&mut actor, &EnvSpec::parse(env).unwrap(), 10, 0);
        assert_eq!((lib.mean_steps, lib.success_rate), (steps_taken, success));
        // A readable program: its header, one `if` (crisp) or `Bᵢ = σ(…)` (soft) per condition,
        // the final else, and leaves over the environment's action names.
        assert!(header.starts_with(&format!("program of depth {depth}: ")), "{header}");
        if header.contains("crisp reading") {
            assert_eq!(text.matches("if ").count(), depth - 1, "{text}");
            assert_eq!(text.matches("} else {").count(), usize::from(depth > 1), "{text}");
        } else {
            let conditions = text
                .lines()
                .filter(|l| l.starts_with('B') && l.contains(" = σ("))
                .count();
            assert_eq!(conditions, depth - 1, "{text}");
        }
        let action = if env.starts_with("hanoi") { "A_to_B:" } else { "stack:" };
        assert_eq!(text.matches(action).count(), depth, "{text}");
        // metrics.csv: the search's v over depths 1…5 first, then the extracted program's 1.
        let metrics = std::fs::read_to_string(r.dir.join("metrics.csv")).unwrap();
        let v = |line: &str| line.rsplit(',').next().unwrap().split(' ').count();
        assert_eq!(v(metrics.lines().nth(1).unwrap()), 5);
        assert_eq!(metrics.lines().last().unwrap().rsplit(',').next().unwrap(), "1.0000");
        if !printed {
            eprintln!("{env} seed {} program:\n{text}", r.seed);
            printed = true;
        }
    }
    eprintln!("{env}: {} runs in {:.1} s", runs.len(), t.elapsed().as_secs_f64());
    assert!(
        failures.is_empty(),
        "{env} after {steps} steps, not solved optimally: {}",
        failures.join("; ")
    );
}

/// Hanoi-2 (optimum 3 moves) with the paper's defaults (SPEC §3.1) and 100k steps.
/// Measured (100k steps, defaults): greedy-optimal (3 moves) for 6 of 6 seeds (0–5), every run
/// extracting a depth-5 program; 7 s a run on an idle core (~22 s with the machine loaded).
#[test]
fn prl_linear_solves_hanoi_2_optimally() {
    assert_prl_solves("hanoi:2", 100_000, &[0, 1], &[], 3.0);
}

/// Stacking-2 in the `fixed` layout (one start state, optimum 9 steps), with the actor's learning rate raised to 2e-3 (critic and
/// everything else at the defaults). Measured greedy-optimal runs, seeds 0–5 unless noted:
/// - defaults (actor lr 3e-4): 0 of 2 at 200k, 0 of 4 at 400k, 2 of 2 at 800k (184 s a run,
///   loaded machine). Learning is slow rather than wrong: at 400k the sampled policy completes
///   every episode in ~37 steps, but its entropy is still 1.33 (uniform: ln 5 = 1.61) and the
///   greedy one loops until the 500-step limit;
/// - ent_coef 0 at 200k: 0 of 2 (the search collapses onto depth 1, a single linear leaf);
/// - actor lr 1e-3: 1 of 2 at 200k, 4 of 4 at 300k;
/// - actor lr 2e-3: 5 of 6 at 100k, 6 of 6 at 150k, 6 of 6 at 200k (18 s a run idle);
/// - actor lr 3e-3: 4 of 4 at 200k.
#[test]
fn prl_linear_solves_stacking_2_optimally() {
    assert_prl_solves("stacking:2:fixed", 200_000, &[0, 1], &["--actor-lr", "2e-3"], 9.0);
}

/// The same with GRU conditions, under the GRU programs' preset (buffer 500, each step
/// replayed from its stored state: `experiment::config::gru_chunks`). Measured (200k steps,
/// actor lr 2e-3): greedy-optimal for 4 of 4 seeds (0–3), 5 s a run on an idle core; the same
/// two runs with `--chunks 16 --chunks-per-minibatch 2` (SPEC's) end at 500 steps, success 0. With
/// SPEC's 16 chunks of 31–32 steps (backpropagation through time over each) such runs on
/// `stacking:2` unlearn in 3 of 5 seeds: success falls to 0 by 80k steps (issue 11,
/// `results/study/one-step-replay/single-runs.txt`).
#[test]
fn prl_gru_solves_stacking_2_optimally() {
    assert_prl_solves(
        "stacking:2:fixed",
        200_000,
        &[0, 1],
        &["--cells", "gru", "--actor-lr", "2e-3"],
        9.0,
    );
}
