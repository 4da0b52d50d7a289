//! Any bytes as a checkpoint (`policy.json` + `policy.safetensors`, split at the first NUL): a
//! policy or a clear error, never a panic or an abort; a loaded policy acts and prints.
#![no_main]

use libfuzzer_sys::fuzz_target;
use metaprl::env::{Env, parse_variants};
use metaprl::experiment::checkpoint;
use metaprl::policy::Actor;

fuzz_target!(|data: &[u8]| {
    let split = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    let (json, weights) = (&data[..split], data.get(split + 1..).unwrap_or(&[]));
    let dir = tempfile::tempdir().expect("a temporary directory");
    std::fs::write(dir.path().join(checkpoint::SIDECAR), json).unwrap();
    std::fs::write(dir.path().join(checkpoint::WEIGHTS), weights).unwrap();
    let Ok((meta, mut actor, _critic)) = checkpoint::load(dir.path()) else { return };
    let env = parse_variants(&meta.env).expect("load checked the env")[0];
    let mut env = env.make();
    let mut obs = vec![0.0; env.obs_dim()];
    let mut probs = vec![0.0; env.n_actions()];
    env.reset(0, &mut obs);
    for _ in 0..16 {
        actor.probs(&obs, &mut probs);
        let a = metaprl::policy::argmax(&probs);
        if env.step(a, &mut obs).done() {
            break;
        }
    }
    if let Some(p) = actor.program() {
        let _ = checkpoint::program_text(&meta, p);
    }
});
