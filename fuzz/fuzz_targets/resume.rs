//! Any bytes as a run's resumable state (`resume.safetensors` beside the config.toml of one of
//! the small runs in `resume-runs/`): `train --resume` finishes the run or stops with a clear
//! error, never a panic or an abort, and never allocates for sizes the configuration does not
//! allow. The first byte picks the run; the second whether the rest is taken as the file it is
//! (even: the checksum's and format's checks) or sealed again with a correct checksum and the
//! run's configuration hash (odd: the checks behind the seal, on the state's JSON and arrays).
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use metaprl::algo::Arrays;
use metaprl::experiment::config::TrainConfig;
use metaprl::experiment::{resolve, resume, seal, train};
use safetensors::{Dtype, SafeTensors};

const RUNS: [(&str, &str); 4] = [
    ("ppo", include_str!("../resume-runs/ppo.toml")),
    ("prl", include_str!("../resume-runs/prl.toml")),
    ("gru", include_str!("../resume-runs/gru.toml")),
    ("imitate", include_str!("../resume-runs/imitate.toml")),
];

/// Each run's resolved configuration and its config.toml text.
fn runs() -> &'static Vec<(TrainConfig, String)> {
    static RESOLVED: OnceLock<Vec<(TrainConfig, String)>> = OnceLock::new();
    RESOLVED.get_or_init(|| {
        RUNS.iter()
            .map(|(name, text)| {
                let cfg = resolve::from_toml_text(text, name).expect("a valid run");
                let toml = toml::to_string(&cfg).expect("a config serialises");
                (cfg, toml)
            })
            .collect()
    })
}

/// The state's JSON and f32 arrays of a resume file, if it has them.
fn contents(bytes: &[u8]) -> Option<(String, Arrays)> {
    let (_, header) = SafeTensors::read_metadata(bytes).ok()?;
    let json = header.metadata().as_ref()?.get("metaprl.run_state")?.clone();
    let file = SafeTensors::deserialize(bytes).ok()?;
    let mut arrays = Arrays::new();
    for (name, t) in file.tensors() {
        if t.dtype() == Dtype::F32 {
            let v = t.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            arrays.insert(name, v.collect());
        }
    }
    Some((json, arrays))
}

fuzz_target!(|data: &[u8]| {
    let [which, mode, file @ ..] = data else { return };
    let (cfg, toml) = &runs()[usize::from(*which) % RUNS.len()];
    let dir = tempfile::tempdir().expect("a temporary directory");
    std::fs::write(dir.path().join("config.toml"), toml).unwrap();
    if mode % 2 == 0 {
        std::fs::write(dir.path().join(resume::FILE), file).unwrap();
    } else {
        let Some((json, arrays)) = contents(file) else { return };
        resume::save_json(dir.path(), &json, &arrays, &seal::config_hash(cfg)).unwrap();
    }
    let bar = indicatif::ProgressBar::hidden();
    if let Ok(Some(_)) = train::resume(dir.path(), &bar) {
        // An accepted state trains to the end: its checkpoint must load.
        metaprl::experiment::checkpoint::load(dir.path()).expect("a finished run's checkpoint loads");
    }
});
