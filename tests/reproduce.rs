//! `metaprl reproduce`: the same seed gives a byte-identical eval.csv with one or two jobs, and
//! run by run (`--plan-only`, `--run`, `--collect`); a second invocation resumes, redoing only
//! unfinished runs and ones finished under another configuration; a directory made with another
//! plan is refused.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::TempDir;

fn metaprl(args: &[&str], out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_metaprl"))
        .args(["reproduce", "--profile", "smoke"])
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn reproduce(out: &Path, args: &[&str]) -> String {
    let o = metaprl(args, out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

#[test]
fn deterministic_across_jobs_and_resumable() {
    let (a, b, c) = (TempDir::new("a"), TempDir::new("b"), TempDir::new("c"));
    let (a, b, c) = (a.path(), b.path(), c.path());
    reproduce(a, &["--envs", "stacking", "--jobs", "1"]);
    reproduce(b, &["--envs", "stacking", "--jobs", "2"]);
    let csv = std::fs::read_to_string(a.join("eval.csv")).unwrap();
    assert_eq!(
        csv,
        std::fs::read_to_string(b.join("eval.csv")).unwrap(),
        "eval.csv differs between --jobs 1 and 2"
    );
    // 10 trained runs (PPO on 4 variants, 3 Reptile methods, PPO-Mix, RecurrentPPO, the program
    // search) × 8 variants × 2 layouts (nested, random subsets) × 2 modes, PPO-Scratch's
    // few-shot rows (8 × 2), the held-out rows of the 10 (random layouts of the 4 unseen
    // variants), plus the header.
    assert_eq!(csv.lines().count(), 1 + 10 * 8 * 2 * 2 + 8 * 2 + 10 * 4);
    assert_eq!(csv.lines().filter(|l| l.contains(",held-out,")).count(), 10 * 4);
    assert!(
        csv.lines().next().unwrap()
            == "setting,method,env,variant,layout,seed,mode,mean_steps,success,return,optimal,program_size,crisp_agreement"
    );
    let first = csv.lines().nth(1).unwrap();
    assert!(
        first.starts_with("defaults,PPO-Stacking1,stacking,1,nested,0,zero-shot,"),
        "{first}"
    );
    // The nested optimum of Stacking-1 is 2: one step to (0, 1) and a stack; an MLP has no
    // program size or crisp agreement.
    assert!(first.ends_with(",2,,"), "{first}");
    // A simplified program's row has both: its size (terms) and the share of agreeing states.
    let prl = csv.lines().find(|l| l.contains(",ReptilePRL,")).unwrap();
    let fields: Vec<&str> = prl.split(',').collect();
    let (size, agree) = (fields[fields.len() - 2], fields[fields.len() - 1]);
    assert!(size.parse::<usize>().is_ok(), "{prl}");
    assert!(agree.parse::<f64>().is_ok_and(|a| (0.0..=1.0).contains(&a)), "{prl}");
    // Random layouts: the 10 trained runs' two modes, PPO-Scratch's few-shot, the held-out rows.
    assert_eq!(
        csv.lines().filter(|l| l.contains(",random,")).count(),
        10 * 8 * 2 + 8 + 10 * 4
    );
    for f in ["report.md", "stacking.svg", "stacking-few-shot.svg", "plan.json"] {
        assert!(a.join(f).exists(), "{f} missing");
    }
    assert!(!a.join("stacking.png").exists(), "each figure once, as SVG");
    assert!(
        std::fs::read_dir(a.join("programs")).unwrap().count() >= 2,
        "two programmatic policies"
    );

    // Run by run, as a cluster would: the same eval.csv byte for byte.
    let ids = reproduce(c, &["--envs", "stacking", "--plan-only"]);
    let ids: Vec<&str> = ids.lines().collect();
    assert_eq!(ids.len(), 11);
    assert!(ids.contains(&"stacking1to4-reptile-prl-s0"), "{ids:?}");
    let o = metaprl(&["--envs", "stacking", "--collect"], c);
    assert_eq!(o.status.code(), Some(2), "collecting unfinished runs is an error");
    assert!(String::from_utf8_lossy(&o.stderr).contains("11 of 11 runs are not finished"));
    for id in &ids {
        reproduce(c, &["--envs", "stacking", "--run", id]);
    }
    reproduce(c, &["--envs", "stacking", "--collect"]);
    assert_eq!(
        std::fs::read_to_string(c.join("eval.csv")).unwrap(),
        csv,
        "--run + --collect differs"
    );

    // Resume: a finished run is not redone (its files keep their modification time); a trained
    // run whose eval.json is gone is evaluated again, not retrained, with the same result.
    // `--envs` repeated names the same plan.
    let kept = a.join("runs/stacking1to4-reptile-prl-s0/policy.safetensors");
    let kept_time = std::fs::metadata(&kept).unwrap().modified().unwrap();
    let redo = a.join("runs/stacking2-ppo-s0");
    std::fs::remove_file(redo.join("eval.json")).unwrap();
    let redo_time = std::fs::metadata(redo.join("policy.safetensors"))
        .unwrap()
        .modified()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    reproduce(a, &["--envs", "stacking,stacking", "--jobs", "2"]);
    assert_eq!(
        std::fs::metadata(&kept).unwrap().modified().unwrap(),
        kept_time,
        "a finished run was redone"
    );
    assert_eq!(
        std::fs::metadata(redo.join("policy.safetensors"))
            .unwrap()
            .modified()
            .unwrap(),
        redo_time,
        "a trained run was retrained"
    );
    assert!(redo.join("eval.json").exists());
    assert_eq!(
        std::fs::read_to_string(a.join("eval.csv")).unwrap(),
        csv,
        "resuming changed the results"
    );

    // Another plan into the same directory is refused, and nothing is written.
    for other in [&["--envs", "stacking", "--seeds", "2"][..], &["--envs", "hanoi"]] {
        let o = metaprl(other, a);
        assert_eq!(o.status.code(), Some(2));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("holds a reproduction with another plan"), "{err}");
    }
    assert_eq!(std::fs::read_to_string(a.join("eval.csv")).unwrap(), csv);
}

/// The paper profile reports over 5 seeds unless told otherwise; the others default to one.
#[test]
fn paper_profile_defaults_to_five_seeds() {
    let plan = |profile: &str, out: &Path| -> Vec<String> {
        let o = Command::new(env!("CARGO_BIN_EXE_metaprl"))
            .args([
                "reproduce",
                "--profile",
                profile,
                "--envs",
                "hanoi",
                "--methods",
                "reptile-prl",
            ])
            .arg("--plan-only")
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap().lines().map(String::from).collect()
    };
    let (p, q) = (TempDir::new("paper-seeds"), TempDir::new("quick-seeds"));
    let want: Vec<String> = (0..5).map(|s| format!("hanoi1to4-reptile-prl-s{s}")).collect();
    assert_eq!(plan("paper", p.path()), want);
    assert_eq!(plan("quick", q.path()), ["hanoi1to4-reptile-prl-s0"]);
}

/// A run that finished under another configuration than the plan's (its preset changed since,
/// so the same id now means other settings) is not reported: `--collect` refuses it by name,
/// and the next invocation trains it again, to the plan's result.
#[test]
fn a_run_finished_under_another_configuration_is_trained_again() {
    let dir = TempDir::new("stale");
    let out = dir.path();
    let args = ["--envs", "stacking", "--methods", "ppo"];
    reproduce(out, &args);
    let csv = std::fs::read_to_string(out.join("eval.csv")).unwrap();
    let (stale, kept) = (out.join("runs/stacking2-ppo-s0"), out.join("runs/stacking3-ppo-s0"));
    let config = std::fs::read_to_string(stale.join("config.toml")).unwrap();
    assert!(config.contains("ent_coef = 0.01\n"), "{config}");
    std::fs::write(
        stale.join("config.toml"),
        config.replace("ent_coef = 0.01\n", "ent_coef = 0.02\n"),
    )
    .unwrap();
    let time = |p: &Path| {
        std::fs::metadata(p.join("policy.safetensors"))
            .unwrap()
            .modified()
            .unwrap()
    };
    let (stale_time, kept_time) = (time(&stale), time(&kept));

    let o = metaprl(&[&args[..], &["--collect"]].concat(), out);
    assert_eq!(o.status.code(), Some(2), "collecting a stale run is an error");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("another configuration") && err.contains("stacking2-ppo-s0"),
        "{err}"
    );

    std::thread::sleep(std::time::Duration::from_millis(20));
    let o = metaprl(&args, out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stderr) + String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("training them again: stacking2-ppo-s0"), "{said}");
    assert_ne!(time(&stale), stale_time, "the stale run was not trained again");
    assert_eq!(time(&kept), kept_time, "a current run was redone");
    assert_eq!(std::fs::read_to_string(stale.join("config.toml")).unwrap(), config);
    assert_eq!(std::fs::read_to_string(out.join("eval.csv")).unwrap(), csv);
}
