//! A trained policy loaded from a run directory: acting, its program as text, evaluation.
//!
//! Only the crate's high-level APIs are used (`checkpoint::load`, `Actor::probs` and the state
//! methods, `checkpoint::program_text`, `eval::evaluate`), so the binding does not depend on how policies are
//! computed or stored.

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

use metaprl::env::parse_variants;
use metaprl::experiment::checkpoint::{self, CheckpointMeta};
use metaprl::experiment::eval;
use metaprl::policy::spec::AnyActor;
use metaprl::policy::{Actor, argmax};

use crate::value_error;

/// What `act` returns: (greedy action, action probabilities, next recurrent state).
type Acted<'py> = (usize, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>);

/// The loaded actor (its critic is not needed to act).
#[pyclass(module = "metaprl._native")]
pub struct Policy {
    dir: PathBuf,
    meta: CheckpointMeta,
    /// Python objects must be `Sync`; acting advances the actor's recurrent state.
    actor: Mutex<AnyActor>,
    /// The checkpoint's two files as loaded, what a pickle holds: restored through
    /// `checkpoint::load` itself, so a pickled policy is the checkpoint, on any machine.
    files: CheckpointFiles,
}

/// The bytes of `policy.json` and `policy.safetensors`.
type CheckpointFiles = (Vec<u8>, Vec<u8>);

/// Load the checkpoint in `dir` (what `metaprl eval DIR` loads).
#[pyfunction]
pub fn load_policy(dir: PathBuf) -> PyResult<Policy> {
    let (meta, actor, _critic) = checkpoint::load(&dir).map_err(|e| value_error(format!("{e:#}")))?;
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read(&path).map_err(|e| value_error(format!("{}: {e}", path.display())))
    };
    let files = (read(checkpoint::SIDECAR)?, read(checkpoint::WEIGHTS)?);
    Ok(Policy {
        dir,
        meta,
        actor: Mutex::new(actor),
        files,
    })
}

/// A pickled policy: its checkpoint files written into a temporary directory and loaded from
/// there; `dir` stays the directory it was first loaded from (for messages).
#[pyfunction]
pub fn unpickle_policy(dir: PathBuf, files: CheckpointFiles) -> PyResult<Policy> {
    let tmp = tempfile::tempdir().map_err(value_error)?;
    std::fs::write(tmp.path().join(checkpoint::SIDECAR), &files.0).map_err(value_error)?;
    std::fs::write(tmp.path().join(checkpoint::WEIGHTS), &files.1).map_err(value_error)?;
    let policy = load_policy(tmp.path().to_path_buf())?;
    Ok(Policy { dir, ..policy })
}

impl Policy {
    fn actor(&self) -> MutexGuard<'_, AnyActor> {
        // A panic while acting cannot leave the actor half-updated in a way that matters here.
        self.actor.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[pymethods]
impl Policy {
    /// Pickling and `copy.deepcopy`: the checkpoint, restored by [`unpickle_policy`].
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (PathBuf, CheckpointFiles))> {
        let restore = py.import("metaprl._native")?.getattr("unpickle_policy")?;
        Ok((restore, (self.dir.clone(), self.files.clone())))
    }

    /// The checkpoint's sidecar (`policy.json`) as JSON text.
    #[getter]
    fn meta_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.meta).map_err(value_error)
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.meta.obs_dim
    }
    #[getter]
    fn n_actions(&self) -> usize {
        self.meta.n_actions
    }

    /// The recurrent state an episode sequence starts from (empty for a feed-forward policy).
    fn initial_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let mut actor = self.actor();
        actor.reset_state();
        PyArray1::from_slice(py, actor.state())
    }

    /// Act on `obs` from recurrent `state` (the initial state if None): the greedy action (the
    /// crate's `argmax`, as `metaprl eval` acts), the action probabilities and the next state.
    #[pyo3(signature = (obs, state = None))]
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray1<f32>,
        state: Option<PyReadonlyArray1<f32>>,
    ) -> PyResult<Acted<'py>> {
        let obs = obs.as_slice().map_err(value_error)?;
        if obs.len() != self.meta.obs_dim {
            return Err(value_error(format!(
                "the policy takes observations of {} values, got {}",
                self.meta.obs_dim,
                obs.len()
            )));
        }
        let mut actor = self.actor();
        if actor.reads_previous_action() {
            return Err(value_error(
                "this policy reads the previous action too (ppo-mix), which act() is not given; \
                 play it with evaluate() or `metaprl eval`",
            ));
        }
        actor.reset_state();
        if let Some(state) = state {
            let state = state.as_slice().map_err(value_error)?;
            if state.len() != actor.state().len() {
                return Err(value_error(format!(
                    "the policy's recurrent state has {} values, got {}",
                    actor.state().len(),
                    state.len()
                )));
            }
            actor.set_state(state);
        }
        let mut probs = vec![0.0; self.meta.n_actions];
        actor.probs(obs, &mut probs);
        let next = PyArray1::from_slice(py, actor.state());
        Ok((argmax(&probs), PyArray1::from_vec(py, probs), next))
    }

    /// The learned program as `metaprl program DIR` prints it; None for an MLP policy.
    fn program_text(&self) -> PyResult<Option<String>> {
        let actor = self.actor();
        let Some(program) = actor.program() else {
            return Ok(None);
        };
        let text = checkpoint::program_text(&self.meta, program).map_err(value_error)?;
        Ok(Some(text))
    }

    /// `metaprl eval DIR --env ENV --episodes N --seed S --json [--crisp]`: greedy episodes with
    /// seeds base + variant + j, as a JSON array (one object per variant), in the reading the
    /// checkpoint was saved with (`crisp`: the crisp reading whatever it was saved with).
    #[pyo3(signature = (env = None, episodes = 10, seed = 0, crisp = false))]
    fn evaluate(&self, env: Option<&str>, episodes: usize, seed: u64, crisp: bool) -> PyResult<String> {
        if episodes == 0 {
            return Err(value_error("episodes must be at least 1"));
        }
        let specs = parse_variants(env.unwrap_or(&self.meta.env)).map_err(value_error)?;
        for spec in &specs {
            self.meta
                .check_env(spec, &self.dir)
                .map_err(|e| value_error(format!("{e:#}")))?;
        }
        let mut actor = self.actor();
        if crisp && !actor.set_crisp(true) {
            return Err(value_error(format!(
                "crisp: {} holds a {} policy, not a program",
                self.dir.display(),
                self.meta.method
            )));
        }
        let results: Vec<_> = specs
            .iter()
            .map(|s| eval::evaluate(&mut *actor, s, episodes, seed))
            .collect();
        // Acting (`act`) keeps playing the reading the checkpoint was saved with.
        actor.set_crisp(self.meta.reading == checkpoint::Reading::Crisp);
        serde_json::to_string(&results).map_err(value_error)
    }
}
