//! One environment, stepped from Python: the object behind `metaprl.MetaprlEnv`.

use numpy::PyArray1;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyType;

use metaprl::env::{AnyEnv, Env as _, EnvSpec};

use crate::episode::{Episode, Pickled};
use crate::{action_index, parse_spec};

/// What `step` returns: (observation, reward, terminated, truncated, invalid action).
type StepResult<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, bool, bool);

/// A variant's environment and its current observation.
#[pyclass(module = "metaprl._native")]
pub struct Env {
    spec: EnvSpec,
    env: AnyEnv,
    obs: Vec<f32>,
    /// The episode so far (what a pickle holds); None before the first `reset`.
    episode: Option<Episode>,
}

#[pymethods]
impl Env {
    #[new]
    fn new(spec: &str) -> PyResult<Self> {
        let spec = parse_spec(spec)?;
        let env = spec.make();
        let obs = vec![0.0; env.obs_dim()];
        Ok(Self {
            spec,
            env,
            obs,
            episode: None,
        })
    }

    /// Pickling and `copy.deepcopy`: the spec and the episode so far, replayed on loading.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> (Bound<'py, PyType>, (String,), Option<Pickled>) {
        let this = slf.borrow();
        (
            slf.get_type(),
            (this.spec(),),
            this.episode.as_ref().map(Episode::pickled),
        )
    }

    fn __setstate__(&mut self, state: Option<Pickled>) -> PyResult<()> {
        self.episode = match state {
            Some(episode) => Some(Episode::replay(episode, &mut self.env, &mut self.obs)?.0),
            None => None,
        };
        Ok(())
    }

    /// The canonical spec string of the variant, e.g. `stacking:5:random`.
    #[getter]
    fn spec(&self) -> String {
        self.spec.to_string()
    }
    #[getter]
    fn family(&self) -> &'static str {
        self.spec.family.name()
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }
    #[getter]
    fn n_actions(&self) -> usize {
        self.env.n_actions()
    }
    #[getter]
    fn action_names(&self) -> Vec<&'static str> {
        self.env.action_names().to_vec()
    }
    #[getter]
    fn feature_names(&self) -> Vec<String> {
        self.env.feature_names()
    }
    #[getter]
    fn max_episode_steps(&self) -> u32 {
        self.env.max_episode_steps()
    }
    #[getter]
    fn elapsed_steps(&self) -> u32 {
        self.env.elapsed_steps()
    }

    /// The declared (low, high) of every observation feature, as two arrays.
    fn obs_bounds<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let (low, high): (Vec<f32>, Vec<f32>) = self.env.obs_bounds().into_iter().unzip();
        (PyArray1::from_vec(py, low), PyArray1::from_vec(py, high))
    }

    /// Start an episode from `seed` (the CLI's `--seed`); returns a fresh observation array.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> Bound<'py, PyArray1<f32>> {
        self.env.reset(seed, &mut self.obs);
        self.episode = Some(Episode::start(seed));
        PyArray1::from_slice(py, &self.obs)
    }

    /// Apply `action`: (observation, reward, terminated, truncated, invalid action).
    fn step<'py>(&mut self, py: Python<'py>, action: i64) -> PyResult<StepResult<'py>> {
        let Some(episode) = self.episode.as_mut() else {
            return Err(PyRuntimeError::new_err("call reset() before step()"));
        };
        let action = action_index(action, self.env.n_actions())?;
        episode.push(action);
        let s = self.env.step(action, &mut self.obs);
        let obs = PyArray1::from_slice(py, &self.obs);
        Ok((obs, f64::from(s.reward), s.terminated, s.truncated, s.invalid()))
    }

    /// The optimal number of steps of the current episode (None for CartPole).
    fn optimal_steps(&self) -> Option<u32> {
        self.env.optimal_steps()
    }

    /// An optimal action sequence from the current episode's start (None for CartPole).
    fn solve(&self) -> Option<Vec<usize>> {
        self.env.solve()
    }

    /// The CLI's text picture of the current state.
    fn render(&self) -> String {
        self.env.render()
    }

    /// The drawn picture of the current state: RGB bytes, row-major, and (height, width).
    fn frame(&self) -> PyResult<(Vec<u8>, (u32, u32))> {
        crate::frame_of(&self.env)
    }
}
