//! Issue 10, "old checkpoints load": checkpoints written by the candle version of metaprl
//! (`tests/fixtures/candle-checkpoints`: an MLP and an extracted depth-4 GRU program on
//! Hanoi-2, with what that version's `metaprl eval --json` and `metaprl program` printed) load
//! into the flat parameters under the same tensor names: saving them again writes the same
//! bytes, and evaluation is what the candle version printed. The program prints as
//! `program.txt` (the exact printout, whose format the parser reads), reads back into the
//! same weights, and plays as printed what `eval` plays.

use std::path::{Path, PathBuf};
use std::process::Command;

use metaprl::experiment::checkpoint::{self, WEIGHTS};

mod common;
use common::TempDir;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/candle-checkpoints")
        .join(name)
}

fn metaprl(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_metaprl")).args(args).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

#[test]
fn candle_checkpoints_load_and_save_back_byte_identical() {
    for name in ["mlp", "gru"] {
        let dir = fixture(name);
        let (meta, actor, critic) = checkpoint::load(&dir).unwrap();
        let out = TempDir::new(name);
        checkpoint::save(out.path(), &meta, &actor, &critic).unwrap();
        let (old, new) = (
            std::fs::read(dir.join(WEIGHTS)).unwrap(),
            std::fs::read(out.join(WEIGHTS)).unwrap(),
        );
        assert!(old.len() > 10_000, "{name}: fixture of {} bytes", old.len());
        // The same tensors in the same bytes; the new header adds the seal (metadata).
        let data = |b: &[u8]| b[8 + u64::from_le_bytes(b[..8].try_into().unwrap()) as usize..].to_vec();
        let tensors = |b: &[u8]| {
            let mut t: Vec<_> = safetensors::SafeTensors::deserialize(b)
                .unwrap()
                .tensors()
                .into_iter()
                .map(|(n, v)| (n, v.shape().to_vec(), v.data().to_vec()))
                .collect();
            t.sort();
            t
        };
        assert!(
            data(&old) == data(&new) && tensors(&old) == tensors(&new),
            "{name}: the checkpoint saved back differs from the one loaded"
        );
    }
}

#[test]
fn candle_checkpoints_evaluate_and_print_as_before() {
    for name in ["mlp", "gru"] {
        let dir = fixture(name);
        // The fixtures were made when `hanoi:2` meant goal B (now `hanoi:2:b`; goal any is the
        // default): evaluate them on that goal.
        let eval =
            metaprl(&["eval", dir.to_str().unwrap(), "--env", "hanoi:2:b", "--json"]).replace("hanoi:2:b", "hanoi:2");
        let want = std::fs::read_to_string(dir.join("eval.json")).unwrap();
        assert_eq!(eval, want, "{name}: eval --json");
    }
    let dir = fixture("gru");
    let text = metaprl(&["program", dir.to_str().unwrap()]);
    assert!(
        text.contains("program of depth 4: 3 GRU conditions, soft reading, 309 terms"),
        "{text}"
    );
    assert_eq!(text, std::fs::read_to_string(dir.join("program.txt")).unwrap());
    let (meta, actor, _) = checkpoint::load(&dir).unwrap();
    let program = actor.program().unwrap();
    let printed = checkpoint::printed_program(&meta, program).unwrap();
    use metaprl::policy::Actor;
    assert_eq!(printed.params(), program.params(), "the text reads back as the weights");
    let as_printed = metaprl(&[
        "eval",
        dir.to_str().unwrap(),
        "--env",
        "hanoi:2:b",
        "--json",
        "--as-printed",
    ])
    .replace("hanoi:2:b", "hanoi:2");
    assert_eq!(as_printed, std::fs::read_to_string(dir.join("eval.json")).unwrap());
}
