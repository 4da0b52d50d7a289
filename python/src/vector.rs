//! N environments stepped in one call, writing into numpy arrays: the engine of
//! `metaprl.MetaprlVectorEnv`.
//!
//! Gymnasium 1.x vector envs autoreset in the *next* step (`AutoresetMode.NEXT_STEP`): the step
//! that ends an episode returns its final observation, and the following `step` call resets that
//! slot (ignoring its action) and returns the new episode's first observation with reward 0. The
//! crate's `VecEnv` resets within the same step (what PPO wants), so this loop is its own. Episode
//! seeds come from Python, which draws them as a single environment would (Gymnasium's seeding),
//! so the native vector env and `SyncVectorEnv` over single envs agree step for step.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;

use metaprl::env::{AnyEnv, Env as _, Step};

use crate::{action_index, parse_spec, value_error};

/// The slots' environments and the arrays Python reads after every call (shared, not copied).
#[pyclass(module = "metaprl._native")]
pub struct VecEnv {
    envs: Vec<AnyEnv>,
    /// `[n, obs_dim]` float32.
    #[pyo3(get)]
    obs: Py<PyArray2<f32>>,
    /// float64, as `SyncVectorEnv` returns rewards.
    #[pyo3(get)]
    rewards: Py<PyArray1<f64>>,
    #[pyo3(get)]
    terminated: Py<PyArray1<bool>>,
    #[pyo3(get)]
    truncated: Py<PyArray1<bool>>,
    /// The last action of the slot was invalid.
    #[pyo3(get)]
    invalid: Py<PyArray1<bool>>,
    /// The optimum of each slot's current episode (−1 where the family has no solver).
    #[pyo3(get)]
    optimal_steps: Py<PyArray1<i64>>,
    /// Slots whose episode ended: their next `step` resets them.
    #[pyo3(get)]
    autoreset: Py<PyArray1<bool>>,
}

/// Mutable views of one call's arrays.
struct Slots<'a> {
    obs: &'a mut [f32],
    rewards: &'a mut [f64],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    invalid: &'a mut [bool],
    optimal: &'a mut [i64],
    autoreset: &'a mut [bool],
}

impl Slots<'_> {
    /// Start slot `i`'s next episode from `seed`: reward 0, no flags, the new optimum.
    fn reset(&mut self, i: usize, env: &mut AnyEnv, seed: u64) {
        let d = env.obs_dim();
        env.reset(seed, &mut self.obs[i * d..(i + 1) * d]);
        self.record(
            i,
            Step {
                reward: 0.0,
                terminated: false,
                truncated: false,
            },
            false,
        );
        self.optimal[i] = env.optimal_steps().map_or(-1, i64::from);
    }

    fn record(&mut self, i: usize, s: Step, invalid: bool) {
        self.rewards[i] = f64::from(s.reward);
        self.terminated[i] = s.terminated;
        self.truncated[i] = s.truncated;
        self.invalid[i] = invalid;
        self.autoreset[i] = s.done();
    }
}

impl VecEnv {
    /// Borrow every output array mutably for the length of `f`.
    fn with_slots<R>(&mut self, py: Python<'_>, f: impl FnOnce(&mut [AnyEnv], Slots<'_>) -> R) -> PyResult<R> {
        let mut obs = self.obs.bind(py).readwrite();
        let mut rewards = self.rewards.bind(py).readwrite();
        let mut terminated = self.terminated.bind(py).readwrite();
        let mut truncated = self.truncated.bind(py).readwrite();
        let mut invalid = self.invalid.bind(py).readwrite();
        let mut optimal = self.optimal_steps.bind(py).readwrite();
        let mut autoreset = self.autoreset.bind(py).readwrite();
        let slots = Slots {
            obs: obs.as_slice_mut().map_err(value_error)?,
            rewards: rewards.as_slice_mut().map_err(value_error)?,
            terminated: terminated.as_slice_mut().map_err(value_error)?,
            truncated: truncated.as_slice_mut().map_err(value_error)?,
            invalid: invalid.as_slice_mut().map_err(value_error)?,
            optimal: optimal.as_slice_mut().map_err(value_error)?,
            autoreset: autoreset.as_slice_mut().map_err(value_error)?,
        };
        Ok(f(&mut self.envs, slots))
    }

    fn check_len(&self, what: &str, len: usize) -> PyResult<()> {
        if len != self.envs.len() {
            return Err(value_error(format!(
                "{what}: expected {} values, got {len}",
                self.envs.len()
            )));
        }
        Ok(())
    }
}

#[pymethods]
impl VecEnv {
    #[new]
    fn new(py: Python<'_>, spec: &str, n: usize) -> PyResult<Self> {
        if n == 0 {
            return Err(value_error("a vector env needs at least one environment"));
        }
        let env = parse_spec(spec)?.make();
        let d = env.obs_dim();
        Ok(Self {
            envs: vec![env; n],
            obs: PyArray2::zeros(py, [n, d], false).unbind(),
            rewards: PyArray1::zeros(py, n, false).unbind(),
            terminated: PyArray1::zeros(py, n, false).unbind(),
            truncated: PyArray1::zeros(py, n, false).unbind(),
            invalid: PyArray1::zeros(py, n, false).unbind(),
            optimal_steps: PyArray1::zeros(py, n, false).unbind(),
            autoreset: PyArray1::zeros(py, n, false).unbind(),
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Reset the slots where `mask` is true (every slot without a mask), slot i from `seeds[i]`.
    #[pyo3(signature = (seeds, mask = None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        seeds: PyReadonlyArray1<u64>,
        mask: Option<PyReadonlyArray1<bool>>,
    ) -> PyResult<()> {
        let seeds = seeds.as_slice().map_err(value_error)?;
        self.check_len("seeds", seeds.len())?;
        let mask = mask.as_ref().map(|m| m.as_slice().map_err(value_error)).transpose()?;
        if let Some(m) = mask {
            self.check_len("reset_mask", m.len())?;
        }
        self.with_slots(py, |envs, mut slots| {
            for (i, (env, &seed)) in envs.iter_mut().zip(seeds).enumerate() {
                if mask.is_none_or(|m| m[i]) {
                    slots.reset(i, env, seed);
                }
            }
        })
    }

    /// One step of every slot: slots flagged in `autoreset` restart from `seeds[i]` (their action
    /// is ignored), the others apply `actions[i]`. Returns how many slots now await a reset.
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray1<i64>,
        seeds: PyReadonlyArray1<u64>,
    ) -> PyResult<usize> {
        let actions = actions.as_slice().map_err(value_error)?;
        let seeds = seeds.as_slice().map_err(value_error)?;
        self.check_len("actions", actions.len())?;
        self.check_len("seeds", seeds.len())?;
        let n_actions = self.envs[0].n_actions();
        // Check every action first, so a bad one leaves all slots untouched.
        for &a in actions {
            action_index(a, n_actions)?;
        }
        self.with_slots(py, |envs, mut slots| {
            let d = envs[0].obs_dim();
            let mut pending = 0;
            for (i, ((env, &action), &seed)) in envs.iter_mut().zip(actions).zip(seeds).enumerate() {
                if slots.autoreset[i] {
                    slots.reset(i, env, seed);
                } else {
                    let s = env.step(action as usize, &mut slots.obs[i * d..(i + 1) * d]);
                    slots.record(i, s, s.invalid());
                    pending += usize::from(s.done());
                }
            }
            pending
        })
    }

    /// The text picture of slot `i`.
    fn render(&self, i: usize) -> PyResult<String> {
        self.envs
            .get(i)
            .map(|e| e.render())
            .ok_or_else(|| value_error(format!("no environment {i}: there are {}", self.envs.len())))
    }
}
