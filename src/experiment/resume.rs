//! The resumable state of a training run, `resume.safetensors`: every f32 array of the learner
//! (parameters, Adam moments, recurrent state, θ) as a tensor, so each value round-trips bit for
//! bit, and the rest (step counts, generator states, the episode being played) as JSON in the
//! file's metadata. One file, written to a temporary name and renamed: a kill at any moment
//! leaves either the previous state or the new one. Sealed ([`super::seal`]): a damaged or
//! edited file, or a config.toml changed since, is refused.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{Context, Result};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use serde::{Deserialize, Serialize};

use super::checkpoint::write_atomically;
use super::config::TrainConfig;
use super::seal;
use super::select::SelectionState;
use super::user_error;
use crate::algo::{Arrays, LearnerState};

/// The JSON part of a resumable state.
#[derive(Serialize, Deserialize)]
pub struct RunState {
    /// Bytes of `metrics.csv` and `timing.csv` that belong to the state (later rows are redone).
    pub metrics_bytes: u64,
    pub timing_bytes: u64,
    /// Wall-clock seconds trained before the interruption.
    pub seconds: f64,
    /// The last mean episode return (none before the first episode ends, and in imitation).
    pub last_return: Option<f64>,
    pub learner: LearnerState,
    /// A Reptile run's model selection so far, when it selects.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selection: Option<SelectionState>,
}

pub const FILE: &str = "resume.safetensors";
/// The metadata key of the JSON state, and the version of its layout.
const KEY: &str = "metaprl.run_state";
const FORMAT_KEY: &str = "metaprl.run_state_format";
/// 2: sealed ([`super::seal`]): a checksum and the configuration's hash.
const FORMAT: &str = "2";

/// Save `state` and `arrays` into `dir`'s resume file, sealed with `cfg`'s hash.
pub fn save(dir: &Path, state: &RunState, arrays: &Arrays, cfg: &TrainConfig) -> Result<()> {
    save_json(dir, &serde_json::to_string(state)?, arrays, &seal::config_hash(cfg))
}

/// Write a resume file of the JSON state `json` and `arrays`, sealed: its checksum over both,
/// and `config_hash`. [`save`]'s last step; tests and the fuzz target seal edited states with
/// it, to reach the checks behind the checksum.
pub fn save_json(dir: &Path, json: &str, arrays: &Arrays, config_hash: &str) -> Result<()> {
    let bytes: Vec<(&str, Vec<u8>, [usize; 1])> = arrays
        .iter()
        .map(|(k, v)| (k.as_str(), v.iter().flat_map(|x| x.to_le_bytes()).collect(), [v.len()]))
        .collect();
    let checksum = seal::digest(
        bytes.iter().map(|(k, b, n)| (*k, &n[..], &b[..])).collect(),
        &[json.as_bytes(), FORMAT.as_bytes()],
    );
    let views = bytes
        .iter()
        .map(|(k, b, n)| Ok((*k, TensorView::new(Dtype::F32, n.to_vec(), b)?)))
        .collect::<Result<Vec<_>>>()?;
    let meta = HashMap::from([
        (KEY.to_string(), json.to_string()),
        (FORMAT_KEY.to_string(), FORMAT.to_string()),
        (seal::CHECKSUM_KEY.to_string(), checksum),
        (seal::CONFIG_KEY.to_string(), config_hash.to_string()),
    ]);
    write_atomically(&dir.join(FILE), |p| {
        Ok(safetensors::serialize_to_file(views, Some(meta), p)?)
    })
}

/// Read `dir`'s resume file, saved by a run of `cfg` (the run's config.toml as it is now): its
/// checksum verified, its configuration's hash `cfg`'s, every value a number (the features'
/// ranges may be infinite: nothing seen yet).
pub fn load(dir: &Path, cfg: &TrainConfig) -> Result<(RunState, Arrays)> {
    let path = dir.join(FILE);
    let bad = |why: String| user_error(format!("{}: not a usable resumable state ({why})", path.display()));
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
    let meta = header.metadata().as_ref().ok_or_else(|| bad("no metadata".into()))?;
    let format = meta.get(FORMAT_KEY).map(String::as_str);
    if format != Some(FORMAT) {
        return Err(bad(format!(
            "format {format:?}, this metaprl reads {FORMAT:?}: saved by another version; finish it with \
             that version, or start the run again"
        )));
    }
    let json = seal::get(meta, KEY).map_err(&bad)?;
    let tensors = SafeTensors::deserialize(&bytes).map_err(|e| bad(e.to_string()))?;
    let want = seal::get(meta, seal::CHECKSUM_KEY).map_err(&bad)?;
    let have = seal::digest_file(&tensors, &[json.as_bytes(), FORMAT.as_bytes()]);
    if have != want {
        return Err(bad(format!(
            "checksum {have}, saved as {want}: the file is damaged or was edited; start the run again \
             (`metaprl train` with its config.toml)"
        )));
    }
    let saved_cfg = seal::get(meta, seal::CONFIG_KEY).map_err(&bad)?;
    let now = seal::config_hash(cfg);
    if saved_cfg != now {
        return Err(user_error(format!(
            "{}: changed since the run was interrupted (its settings hash to {now}, the resumable state \
             {} was saved under {saved_cfg}); continuing would give neither run's result: restore the \
             file's settings, or start a new run (--init DIR starts from a finished run's policy)",
            dir.join("config.toml").display(),
            path.display()
        )));
    }
    let state: RunState = serde_json::from_str(json).map_err(|e| bad(e.to_string()))?;
    let mut arrays = Arrays::new();
    for (name, t) in tensors.tensors() {
        if t.dtype() != Dtype::F32 {
            return Err(bad(format!("tensor {name} is not f32")));
        }
        let v: Vec<f32> = t
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        // A range over features nothing has been seen of yet is (+∞, −∞); nothing else may be.
        let range = name.starts_with("seen.");
        if let Some(i) = v.iter().position(|x| x.is_nan() || (!range && x.is_infinite())) {
            return Err(bad(format!("tensor {name} holds {} at index {i}", v[i])));
        }
        arrays.insert(name, v);
    }
    Ok((state, arrays))
}
/// Remove `dir`'s resume file (the run finished), if any.
pub fn remove(dir: &Path) -> Result<()> {
    match std::fs::remove_file(dir.join(FILE)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(anyhow::Error::new(e).context(format!("removing {}", dir.join(FILE).display())))
        }
        _ => Ok(()),
    }
}
