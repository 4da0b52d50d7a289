//! One writer per run directory, files that prove themselves, every signal honoured: two
//! writers of one directory, a checkpoint with a NaN weight, resumable states that were damaged
//! or edited (a 4e9-wide network, an impossible step count, a config.toml changed since), the
//! first Ctrl-C to `eval`, a signal in the middle of a PPO update, and the budget that rounds
//! up said in the log.

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{TempDir, metaprl, stderr, train_ok, user_error};
use metaprl::algo::Arrays;
use metaprl::experiment::{config::TrainConfig, resume, seal};
use safetensors::SafeTensors;

const BIN: &str = env!("CARGO_BIN_EXE_metaprl");

fn spawn(args: &[&str]) -> Child {
    Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
    let t = Instant::now();
    while !done() {
        assert!(t.elapsed() < Duration::from_secs(120), "no {what} after 2 minutes");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn signal(child: &Child, sig: &str) {
    let pid = child.id().to_string();
    assert!(Command::new("kill").args([sig, &pid]).status().unwrap().success());
}

/// Wait for `child` at most `limit`, else kill it and fail.
fn finish_within(mut child: Child, limit: Duration) -> Output {
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed() > limit {
            child.kill().unwrap();
            panic!("still running {limit:?} after the signal");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.wait_with_output().unwrap()
}

/// A long PPO run into `out` (minutes: it is stopped by the tests).
fn long_run(out: &Path) -> Child {
    let out = out.to_str().unwrap();
    spawn(&[
        "train",
        "--env",
        "hanoi:3",
        "--steps",
        "100000000",
        "--checkpoint-every",
        "1",
        "--out",
        out,
    ])
}

#[test]
fn a_second_writer_is_refused_naming_the_first_and_the_lock_dies_with_it() {
    let run = TempDir::new("run");
    let first = long_run(run.path());
    wait_for("resumable state", || run.join("resume.safetensors").exists());
    let pid = first.id();
    let out = run.path().to_str().unwrap();
    for args in [
        &["train", "--env", "hanoi:3", "--seed", "1", "--out", out][..],
        &["train", "--resume", out],
    ] {
        let err = user_error(&metaprl(args, &[]), &format!("{args:?}"));
        assert!(
            err.contains(&format!("in use by another metaprl process (pid {pid}")),
            "{args:?}: {err}"
        );
        assert!(err.contains(".metaprl.lock"), "{err}");
    }
    // The first run's files are its own: its config still says seed 0.
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(config.contains("seed = 0\n"), "{config}");
    // SIGKILL: the kernel drops the lock, and the next run starts (here: resumes) at once.
    signal(&first, "-KILL");
    let o = finish_within(first, Duration::from_secs(5));
    assert_eq!(o.status.code(), None);
    assert!(run.join(".metaprl.lock").exists(), "the file stays, unlocked");
    let mut next = spawn(&["train", "--resume", out]);
    std::thread::sleep(Duration::from_millis(1500));
    assert!(next.try_wait().unwrap().is_none(), "the resumed run is running");
    signal(&next, "-INT");
    let o = finish_within(next, Duration::from_secs(5));
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
}

#[test]
fn reproduce_output_directories_have_one_whole_reproduction_at_a_time() {
    let run = TempDir::new("rep");
    let out = run.path().to_str().unwrap();
    let _held =
        metaprl::experiment::lock::lock_dir(run.path(), metaprl::experiment::lock::Mode::Exclusive, "test").unwrap();
    let o = metaprl(
        &["reproduce", "--profile", "smoke", "--envs", "hanoi", "--out", out],
        &[],
    );
    let err = user_error(&o, "a second reproduction");
    assert!(
        err.contains(&format!("pid {}", std::process::id())) && err.contains("reproduce into"),
        "{err}"
    );
}

/// The f32 at `index` of tensor `name` in `dir`'s weights file set to `value`, the file
/// otherwise unchanged.
fn poke_weight(dir: &Path, name: &str, index: usize, value: f32) {
    let path = dir.join("policy.safetensors");
    let mut bytes = std::fs::read(&path).unwrap();
    let start = {
        let file = SafeTensors::deserialize(&bytes).unwrap();
        let t = file.tensor(name).unwrap();
        t.data().as_ptr() as usize - bytes.as_ptr() as usize
    };
    let at = start + 4 * index;
    bytes[at..at + 4].copy_from_slice(&value.to_le_bytes());
    std::fs::write(&path, bytes).unwrap();
}

#[test]
fn checkpoints_with_a_flipped_bit_or_a_nan_weight_are_refused() {
    let run = TempDir::new("cp");
    train_ok(&["--env", "hanoi:2", "--steps", "2048", "--method", "prl"], run.path());
    let weights = run.join("policy.safetensors").display().to_string();
    // A NaN as a random edit would make it: the checksum sees it first.
    poke_weight(run.path(), "critic.l0.weight", 3, f32::NAN);
    for cmd in ["eval", "program"] {
        let err = user_error(&metaprl(&[cmd], &[run.path()]), cmd);
        assert!(err.contains(&weights) && err.contains("checksum"), "{err}");
    }
    // Sealed again (as if written so): refused for the weight itself, named.
    metaprl::experiment::seal::reseal_checkpoint(run.path()).unwrap();
    for cmd in ["eval", "program"] {
        let err = user_error(&metaprl(&[cmd], &[run.path()]), cmd);
        assert!(err.contains(&weights), "{err}");
        assert!(err.contains("tensor 'critic.l0.weight' holds NaN at index 3"), "{err}");
    }
    let bytes = std::fs::read(run.join("policy.safetensors")).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let mut names: Vec<String> = file
        .tensors()
        .into_iter()
        .filter(|(n, t)| n.starts_with("actor.") && !t.data().is_empty())
        .map(|(n, _)| n)
        .collect();
    names.sort();
    let actor = &names[0];
    poke_weight(run.path(), "critic.l0.weight", 3, 0.5);
    poke_weight(run.path(), actor, 0, f32::INFINITY);
    metaprl::experiment::seal::reseal_checkpoint(run.path()).unwrap();
    let err = user_error(&metaprl(&["eval"], &[run.path()]), "inf");
    assert!(err.contains(&format!("tensor '{actor}' holds inf at index 0")), "{err}");
    // A sidecar changed after saving.
    let sidecar = run.join("policy.json");
    let text = std::fs::read_to_string(&sidecar).unwrap();
    std::fs::write(&sidecar, text.replace("\"seed\": 0", "\"seed\": 1")).unwrap();
    let err = user_error(&metaprl(&["eval"], &[run.path()]), "edited sidecar");
    assert!(
        err.contains(&sidecar.display().to_string()) && err.contains("checksum"),
        "{err}"
    );
}

#[test]
fn a_checkpoint_whose_config_toml_changed_is_refused_and_plays_alone() {
    let run = TempDir::new("cfg");
    train_ok(&["--env", "hanoi:2", "--steps", "2048"], run.path());
    let config = run.join("config.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    // A comment changes no setting.
    std::fs::write(&config, format!("# tried\n{text}")).unwrap();
    assert!(metaprl(&["eval"], &[run.path()]).status.success());
    std::fs::write(&config, text.replace("gamma = 0.99", "gamma = 0.9")).unwrap();
    let err = user_error(&metaprl(&["eval"], &[run.path()]), "edited config");
    assert!(
        err.contains(&config.display().to_string()) && err.contains("changed since"),
        "{err}"
    );
    // Its two files alone are the policy.
    let alone = TempDir::new("alone");
    std::fs::create_dir_all(alone.path()).unwrap();
    for f in ["policy.json", "policy.safetensors"] {
        std::fs::copy(run.join(f), alone.join(f)).unwrap();
    }
    assert!(metaprl(&["eval"], &[alone.path()]).status.success());
}

/// A run stopped by SIGINT after its first resumable state, in `dir`.
fn interrupted_run(dir: &Path) {
    let out = dir.to_str().unwrap();
    let mut child = spawn(&[
        "train",
        "--env",
        "hanoi:3",
        "--steps",
        "100000",
        "--checkpoint-every",
        "2",
        "--out",
        out,
    ]);
    wait_for("resumable state", || dir.join("resume.safetensors").exists());
    signal(&child, "-INT");
    let o = child.wait().unwrap();
    assert_eq!(o.code(), Some(130));
}

/// The resume file's JSON state and arrays.
fn read_state(dir: &Path) -> (serde_json::Value, Arrays) {
    let bytes = std::fs::read(dir.join(resume::FILE)).unwrap();
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let json = header.metadata().as_ref().unwrap()["metaprl.run_state"].clone();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let arrays = file
        .tensors()
        .into_iter()
        .map(|(n, t)| {
            let v = t
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            (n, v.collect())
        })
        .collect();
    (serde_json::from_str(&json).unwrap(), arrays)
}

/// Every value under `key` in `v` replaced by `with`.
fn replace_all(v: &mut serde_json::Value, key: &str, with: &serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m.iter_mut() {
                if k == key {
                    *x = with.clone();
                } else {
                    replace_all(x, key, with);
                }
            }
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(|x| replace_all(x, key, with)),
        _ => {}
    }
}

/// Save `state` and `arrays` as `dir`'s resume file, sealed as the run would seal it.
fn seal_state(dir: &Path, state: &serde_json::Value, arrays: &Arrays) {
    let cfg: TrainConfig = toml::from_str(&std::fs::read_to_string(dir.join("config.toml")).unwrap()).unwrap();
    resume::save_json(dir, &state.to_string(), arrays, &seal::config_hash(&cfg)).unwrap();
}

#[test]
fn damaged_or_edited_resumable_states_are_refused_before_anything_is_built() {
    let run = TempDir::new("cut");
    interrupted_run(run.path());
    let dir = run.path();
    let file = dir.join(resume::FILE);
    let saved = std::fs::read(&file).unwrap();
    let (state, arrays) = read_state(dir);
    let resume = || metaprl(&["train", "--resume"], &[dir]);

    // One flipped bit, in the arrays and in the JSON.
    for at in [saved.len() - 5, 200] {
        let mut bytes = saved.clone();
        bytes[at] ^= 0x10;
        std::fs::write(&file, bytes).unwrap();
        let err = user_error(&resume(), "a flipped bit");
        assert!(err.contains(&file.display().to_string()), "{err}");
        assert!(err.contains("checksum") || err.contains("not a usable"), "{err}");
    }
    // Sealed again after an edit: the sizes and counts are checked before use. The network 4e9
    // wide would need 32 GB; the refusal needs next to nothing (the process's peak is measured
    // in the README's reliability section).
    type Edit = (&'static str, serde_json::Value, &'static str);
    let edits: [Edit; 4] = [
        (
            "hidden",
            serde_json::json!([4_000_000_000u64]),
            "hidden [4000000000]: 1 to 8 widths",
        ),
        (
            "steps_done",
            serde_json::json!(1_000_000_000_000_000u64),
            "not whole 2048-step buffers",
        ),
        ("updates_done", serde_json::json!(1_000_000u64), "updates for"),
        ("seconds", serde_json::json!(-1.0), "no duration"),
    ];
    for (key, value, want) in edits {
        let mut edited = state.clone();
        replace_all(&mut edited, key, &value);
        seal_state(dir, &edited, &arrays);
        let t = Instant::now();
        let err = user_error(&resume(), key);
        assert!(err.contains(want) && err.contains("resume.safetensors"), "{key}: {err}");
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "{key}: refused in {:?}",
            t.elapsed()
        );
    }
    // A NaN among the Adam moments.
    let mut nan = arrays.clone();
    nan.get_mut("adam.0.v").unwrap()[1] = f32::NAN;
    seal_state(dir, &state, &nan);
    let err = user_error(&resume(), "NaN in the state");
    assert!(err.contains("tensor adam.0.v holds NaN at index 1"), "{err}");

    // The saved state as it was, but config.toml changed since the interrupt.
    std::fs::write(&file, &saved).unwrap();
    let config = dir.join("config.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    std::fs::write(&config, text.replace("steps = 100000", "steps = 200000")).unwrap();
    let err = user_error(&resume(), "config.toml edited");
    assert!(
        err.contains(&config.display().to_string()) && err.contains("changed since the run was interrupted"),
        "{err}"
    );
    // Restored (with a comment, which changes no setting), it resumes and finishes.
    std::fs::write(&config, format!("{text}# looked at\n")).unwrap();
    let o = resume();
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn eval_stops_on_the_first_sigint_within_a_second() {
    let run = TempDir::new("ev");
    train_ok(
        &["--env", "hanoi:7", "--steps", "64", "--buffer-size", "64"],
        run.path(),
    );
    // An untrained policy on hanoi:7 fails most episodes at the step limit: hours of episodes.
    let dir = run.path().to_str().unwrap();
    let child = spawn(&["eval", dir, "--episodes", "1000000"]);
    std::thread::sleep(Duration::from_millis(1000));
    signal(&child, "-INT");
    let t = Instant::now();
    let o = finish_within(child, Duration::from_secs(5));
    assert!(t.elapsed() < Duration::from_secs(1), "stopped after {:?}", t.elapsed());
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("interrupted: the evaluation stopped"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_signal_during_a_ppo_update_abandons_it_and_the_resumed_run_is_the_same() {
    // Updates of 4096 steps × 60 epochs of a 128-128 network, about 0.75 s each on a quiet
    // machine (10 epochs took 0.1 s: the 100 ms wait below then sometimes outlasted the
    // second update, on a loaded machine), so that the signal lands in the second one.
    let args = [
        "train",
        "--env",
        "hanoi:3",
        "--steps",
        "12288",
        "--buffer-size",
        "4096",
        "--epochs",
        "60",
        "--target-kl",
        "0",
        "--hidden",
        "128,128",
        "--checkpoint-every",
        "1",
    ];
    let (whole, cut) = (TempDir::new("whole"), TempDir::new("cut"));
    train_ok(&args[1..], whole.path());
    let child = spawn(&[&args[..], &["--out", cut.path().to_str().unwrap()]].concat());
    wait_for("resumable state", || cut.join("resume.safetensors").exists());
    std::thread::sleep(Duration::from_millis(100));
    signal(&child, "-TERM");
    let t = Instant::now();
    let o = finish_within(child, Duration::from_secs(10));
    assert!(t.elapsed() < Duration::from_secs(1), "stopped after {:?}", t.elapsed());
    assert_eq!(o.status.code(), Some(143), "{}", stderr(&o));
    assert!(stderr(&o).contains("after 4096 steps"), "{}", stderr(&o));
    let o = metaprl(&["train", "--resume"], &[cut.path()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["metrics.csv", "policy.safetensors"] {
        assert!(
            std::fs::read(whole.join(f)).unwrap() == std::fs::read(cut.join(f)).unwrap(),
            "{f} differs"
        );
    }
}

#[test]
fn a_budget_that_rounds_up_to_whole_buffers_is_said_once() {
    let run = TempDir::new("round");
    let o = metaprl(
        &[
            "train",
            "--env",
            "hanoi:2",
            "--steps",
            "3000",
            "--buffer-size",
            "2048",
            "--out",
        ],
        &[&run.join("ppo")],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let want = "steps 3000: PPO collects whole buffers of 2048 steps (2 updates), so the run trains 4096 steps";
    assert_eq!(stderr(&o).matches(want).count(), 1, "{}", stderr(&o));
    let o = metaprl(
        &[
            "train",
            "--method",
            "reptile-ppo",
            "--env",
            "hanoi:1-2",
            "--steps",
            "5000",
            "--meta-iterations",
            "2",
            "--out",
        ],
        &[&run.join("reptile")],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("steps 5000: 2 meta-iterations of 1 inner run(s) of 2500 steps each, rounded up to whole 2048-step buffers (4096), so the run trains 8192 steps"),
        "{}",
        stderr(&o)
    );
    // A budget of whole buffers says nothing.
    let o = metaprl(
        &["train", "--env", "hanoi:2", "--steps", "2048", "--out"],
        &[&run.join("whole")],
    );
    assert!(!stderr(&o).contains("so the run trains"), "{}", stderr(&o));
}

/// Writes fuzz/seeds/resume/: a real resumable state of each run of fuzz/resume-runs/, saved
/// by SIGINT's path in the middle of the run (`cargo test --release --test reliability --
/// --ignored`). Not in the suite: it raises the process's signal flag.
#[test]
#[ignore]
fn write_resume_fuzz_seeds() {
    use metaprl::experiment::{interrupt, resolve, train};
    let seeds = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/resume");
    std::fs::create_dir_all(&seeds).unwrap();
    for (i, name) in ["ppo", "prl", "gru", "imitate"].into_iter().enumerate() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/resume-runs");
        let text = std::fs::read_to_string(root.join(format!("{name}.toml"))).unwrap();
        let cfg = resolve::from_toml_text(&text, name).unwrap();
        let run = TempDir::new(name);
        let dir = run.path().to_path_buf();
        interrupt::raise_for_tests(0);
        let watcher = {
            let dir = dir.clone();
            // Spinning: these runs take milliseconds.
            std::thread::spawn(move || {
                while !dir.join(resume::FILE).exists() {}
                interrupt::raise_for_tests(2);
            })
        };
        let r = train::train(&cfg, &dir, &indicatif::ProgressBar::hidden());
        watcher.join().unwrap();
        assert!(r.is_err(), "{name}: the run ended before the signal");
        let mut seed = vec![i as u8, 0];
        seed.extend(std::fs::read(dir.join(resume::FILE)).unwrap());
        std::fs::write(seeds.join(name), seed).unwrap();
    }
    interrupt::raise_for_tests(0);
}
