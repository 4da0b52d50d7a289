//! The resumable state of a training run, `resume.safetensors`: every f32 array of the learner
//! (parameters, Adam moments, recurrent state, θ) as a tensor, so each value round-trips bit for
//! bit, and the rest (step counts, generator states, the episode being played) as JSON in the
//! file's metadata. One file, written to a temporary name and renamed: a kill at any moment
//! leaves either the previous state or the new one.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{Context, Result};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use serde::{Deserialize, Serialize};

use super::checkpoint::write_atomically;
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
const FORMAT: &str = "1";

/// Save `state` and `arrays` into `dir`'s resume file.
pub fn save(dir: &Path, state: &RunState, arrays: &Arrays) -> Result<()> {
    let bytes: Vec<(&str, Vec<u8>, usize)> = arrays
        .iter()
        .map(|(k, v)| (k.as_str(), v.iter().flat_map(|x| x.to_le_bytes()).collect(), v.len()))
        .collect();
    let views = bytes
        .iter()
        .map(|(k, b, n)| Ok((*k, TensorView::new(Dtype::F32, vec![*n], b)?)))
        .collect::<Result<Vec<_>>>()?;
    let meta = HashMap::from([
        (KEY.to_string(), serde_json::to_string(state)?),
        (FORMAT_KEY.to_string(), FORMAT.to_string()),
    ]);
    write_atomically(&dir.join(FILE), |p| {
        Ok(safetensors::serialize_to_file(views, Some(meta), p)?)
    })
}

/// Read `dir`'s resume file.
pub fn load(dir: &Path) -> Result<(RunState, Arrays)> {
    let path = dir.join(FILE);
    let bad = |why: String| user_error(format!("{}: not a usable resumable state ({why})", path.display()));
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
    let meta = header.metadata().as_ref().ok_or_else(|| bad("no metadata".into()))?;
    if meta.get(FORMAT_KEY).map(String::as_str) != Some(FORMAT) {
        return Err(bad(format!(
            "format {:?}, this metaprl reads {FORMAT}",
            meta.get(FORMAT_KEY)
        )));
    }
    let state: RunState =
        serde_json::from_str(meta.get(KEY).ok_or_else(|| bad("no state".into()))?).map_err(|e| bad(e.to_string()))?;
    let tensors = SafeTensors::deserialize(&bytes).map_err(|e| bad(e.to_string()))?;
    let mut arrays = Arrays::new();
    for (name, t) in tensors.tensors() {
        if t.dtype() != Dtype::F32 {
            return Err(bad(format!("tensor {name} is not f32")));
        }
        let v = t
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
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
