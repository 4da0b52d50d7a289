//! N environments stepped in one call, writing their observations into one numpy buffer: the
//! engine of `metaprl.MetaprlVectorEnv`.
//!
//! Gymnasium 1.x vector envs autoreset in the *next* step (`AutoresetMode.NEXT_STEP`): the step
//! that ends an episode returns its final observation, and the following `step` call resets that
//! slot (ignoring its action) and returns the new episode's first observation with reward 0. The
//! crate's `VecEnv` resets within the same step (what PPO wants), so this loop is its own. Episode
//! seeds come from Python, which draws them as a single environment would (Gymnasium's seeding),
//! so the native vector env and `SyncVectorEnv` over single envs agree step for step.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyType;

use metaprl::env::{AnyEnv, Env as _, Step};

use crate::episode::{Episode, Pickled};
use crate::{action_index, parse_spec, value_error};

/// What one call reports per slot besides the observations (fresh arrays, as `SyncVectorEnv`
/// returns): rewards (float64), terminated, truncated, optimal steps of the current episode
/// (−1 where the family has no solver), invalid action.
type Outcome<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<bool>>,
);

/// The slots' environments, the shared observation buffer and the last call's outcome.
#[pyclass(module = "metaprl._native")]
pub struct VecEnv {
    /// The canonical spec string of the slots' variant.
    spec: String,
    envs: Vec<AnyEnv>,
    /// `[n, obs_dim]` float32, written in place by every call (read it, or copy it, in Python).
    #[pyo3(get)]
    obs: Py<PyArray2<f32>>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    optimal: Vec<i64>,
    invalid: Vec<bool>,
    /// Slots whose episode ended: their next `step` resets them.
    autoreset: Vec<bool>,
    /// Each slot's episode so far (what a pickle holds); empty until the first `reset`, which
    /// resets every slot.
    episodes: Vec<Episode>,
}

impl VecEnv {
    fn check_len(&self, what: &str, len: usize) -> PyResult<()> {
        if len != self.envs.len() {
            return Err(value_error(format!(
                "{what}: expected {} values, got {len}",
                self.envs.len()
            )));
        }
        Ok(())
    }

    fn record(&mut self, i: usize, s: Step) {
        self.rewards[i] = f64::from(s.reward);
        self.terminated[i] = s.terminated;
        self.truncated[i] = s.truncated;
        self.invalid[i] = s.invalid();
        self.autoreset[i] = s.done();
    }

    /// Start slot `i`'s next episode from `seed`, writing its first observation into `obs`:
    /// reward 0, no flags, the new episode's optimum.
    fn reset_slot(&mut self, i: usize, seed: u64, obs: &mut [f32]) {
        let env = &mut self.envs[i];
        env.reset(seed, obs);
        self.episodes[i] = Episode::start(seed);
        self.record_start(i);
    }

    /// Slot `i` at the start of its episode: reward 0, no flags, the episode's optimum.
    fn record_start(&mut self, i: usize) {
        self.optimal[i] = self.envs[i].optimal_steps().map_or(-1, i64::from);
        let start = Step {
            reward: 0.0,
            terminated: false,
            truncated: false,
        };
        self.record(i, start);
    }

    fn outcome<'py>(&self, py: Python<'py>) -> Outcome<'py> {
        (
            PyArray1::from_slice(py, &self.rewards),
            PyArray1::from_slice(py, &self.terminated),
            PyArray1::from_slice(py, &self.truncated),
            PyArray1::from_slice(py, &self.optimal),
            PyArray1::from_slice(py, &self.invalid),
        )
    }
}

#[pymethods]
impl VecEnv {
    #[new]
    fn new(py: Python<'_>, spec: &str, n: usize) -> PyResult<Self> {
        if n == 0 {
            return Err(value_error("a vector env needs at least one environment"));
        }
        let spec = parse_spec(spec)?;
        let env = spec.make();
        let d = env.obs_dim();
        Ok(Self {
            spec: spec.to_string(),
            envs: vec![env; n],
            obs: PyArray2::zeros(py, [n, d], false).unbind(),
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            optimal: vec![0; n],
            invalid: vec![false; n],
            autoreset: vec![false; n],
            episodes: Vec::new(),
        })
    }

    /// Pickling and `copy.deepcopy`: the spec, the size and every slot's episode so far, replayed
    /// on loading (the observations and the last outcome follow from them).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> (Bound<'py, PyType>, (String, usize), Vec<Pickled>) {
        let this = slf.borrow();
        let episodes = this.episodes.iter().map(Episode::pickled).collect();
        (slf.get_type(), (this.spec.clone(), this.envs.len()), episodes)
    }

    fn __setstate__(&mut self, py: Python<'_>, episodes: Vec<Pickled>) -> PyResult<()> {
        if episodes.is_empty() {
            return Ok(());
        }
        self.check_len("pickled episodes", episodes.len())?;
        let obs = self.obs.clone_ref(py);
        let mut obs = obs.bind(py).readwrite();
        let obs = obs.as_slice_mut().map_err(value_error)?;
        let d = self.envs[0].obs_dim();
        self.episodes = vec![Episode::default(); self.envs.len()];
        for (i, (slot, pickled)) in obs.chunks_exact_mut(d).zip(episodes).enumerate() {
            let (episode, last) = Episode::replay(pickled, &mut self.envs[i], slot)?;
            self.episodes[i] = episode;
            self.record_start(i);
            if let Some(s) = last {
                self.record(i, s);
            }
        }
        Ok(())
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// The slots whose next `step` resets them (their episode just ended).
    fn autoreset_slots(&self) -> Vec<usize> {
        (0..self.envs.len()).filter(|&i| self.autoreset[i]).collect()
    }

    /// Reset the slots where `mask` is true (every slot without a mask), slot i from `seeds[i]`.
    #[pyo3(signature = (seeds, mask = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: PyReadonlyArray1<u64>,
        mask: Option<PyReadonlyArray1<bool>>,
    ) -> PyResult<Outcome<'py>> {
        let seeds = seeds.as_slice().map_err(value_error)?;
        self.check_len("seeds", seeds.len())?;
        let mask = mask.as_ref().map(|m| m.as_slice().map_err(value_error)).transpose()?;
        if let Some(m) = mask {
            self.check_len("reset_mask", m.len())?;
            if self.episodes.is_empty() {
                return Err(PyRuntimeError::new_err(
                    "the first reset() resets every environment: no reset_mask",
                ));
            }
        }
        if self.episodes.is_empty() {
            self.episodes = vec![Episode::default(); self.envs.len()];
        }
        let obs = self.obs.clone_ref(py);
        let mut obs = obs.bind(py).readwrite();
        let obs = obs.as_slice_mut().map_err(value_error)?;
        let d = self.envs[0].obs_dim();
        for (i, (slot, &seed)) in obs.chunks_exact_mut(d).zip(seeds).enumerate() {
            if mask.is_none_or(|m| m[i]) {
                self.reset_slot(i, seed, slot);
            }
        }
        Ok(self.outcome(py))
    }

    /// One step of every slot: slots whose episode ended restart from `seeds[i]` (their action
    /// is ignored), the others apply `actions[i]`. Returns the outcome and how many slots now
    /// await a reset.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<i64>,
        seeds: PyReadonlyArray1<u64>,
    ) -> PyResult<(Outcome<'py>, usize)> {
        if self.episodes.is_empty() {
            return Err(PyRuntimeError::new_err("call reset() before step()"));
        }
        let actions = actions.as_slice().map_err(value_error)?;
        let seeds = seeds.as_slice().map_err(value_error)?;
        self.check_len("actions", actions.len())?;
        self.check_len("seeds", seeds.len())?;
        let n_actions = self.envs[0].n_actions();
        // Check every action first, so a bad one leaves all slots untouched.
        for &a in actions {
            action_index(a, n_actions)?;
        }
        let obs = self.obs.clone_ref(py);
        let mut obs = obs.bind(py).readwrite();
        let obs = obs.as_slice_mut().map_err(value_error)?;
        let d = self.envs[0].obs_dim();
        let mut pending = 0;
        for (i, ((slot, &action), &seed)) in obs.chunks_exact_mut(d).zip(actions).zip(seeds).enumerate() {
            if self.autoreset[i] {
                self.reset_slot(i, seed, slot);
            } else {
                let s = self.envs[i].step(action as usize, slot);
                self.episodes[i].push(action as usize);
                self.record(i, s);
                pending += usize::from(s.done());
            }
        }
        Ok((self.outcome(py), pending))
    }

    /// The drawn picture of slot `i`: RGB bytes, row-major, and (height, width).
    fn frame(&self, i: usize) -> PyResult<(Vec<u8>, (u32, u32))> {
        let env = self
            .envs
            .get(i)
            .ok_or_else(|| value_error(format!("no environment {i}: there are {}", self.envs.len())))?;
        crate::frame_of(env)
    }

    /// The text picture of slot `i`.
    fn render(&self, i: usize) -> PyResult<String> {
        self.envs
            .get(i)
            .map(|e| e.render())
            .ok_or_else(|| value_error(format!("no environment {i}: there are {}", self.envs.len())))
    }
}
