//! Condition cells B_i(s) ∈ (0, 1) of the derivation graph (SPEC §2.2): `linear`, σ(θ·s + c),
//! and `gru`, a one-unit GRU over the observation read out by σ(a·h + b), its hidden state
//! carried from step to step and across episodes within a task.
//!
//! All K cells of a graph are computed together: linear cells as one [K, D] matrix; GRU cells
//! with gate-major rows (r₀…r_K, z₀…z_K, n₀…n_K), as PyTorch's GRU lays its gates out.

use candle_core::{DType, Device, Result, Tensor, Var};
use candle_nn::ops::sigmoid;
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::nn::{ParamSet, dot, fast_tanh, tanh};
use crate::policy::Sequences;

/// Which condition cells a program uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum CellKind {
    /// σ(θ·s + c): ReptilePRL.
    Linear,
    /// One-unit GRU with an affine read-out: the paper's method.
    Gru,
}

#[inline]
pub(crate) fn sigmoid_f32(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The values of a variable, as f32, flat.
pub(crate) fn values(v: &Var) -> Result<Vec<f32>> {
    v.flatten_all()?.to_dtype(DType::F32)?.to_vec1()
}

/// K condition cells over D features.
#[derive(Clone, Debug)]
pub enum Conditions {
    Linear {
        theta: Var,
        c: Var,
        fast_theta: Vec<f32>,
        fast_c: Vec<f32>,
    },
    Gru {
        w_ih: Var,
        b_ih: Var,
        w_hh: Var,
        b_hh: Var,
        read_a: Var,
        read_b: Var,
        fast: [Vec<f32>; 6],
        h: Vec<f32>,
    },
}

impl Conditions {
    /// Fresh cells, their variables added to `params`. Weights N(0, 1/D), biases 0; a GRU
    /// read-out starts at a = 1, b = 0.
    pub fn new(kind: CellKind, k: usize, d: usize, params: &mut ParamSet, rng: &mut impl Rng) -> Result<Self> {
        let normal = Normal::new(0.0f32, 1.0 / (d as f32).sqrt()).expect("valid normal");
        let mut gauss = |n: usize| -> Vec<f32> { (0..n).map(|_| normal.sample(rng)).collect() };
        let dt = DType::F32;
        Ok(match kind {
            CellKind::Linear => {
                let theta = params.add("cond.theta", &gauss(k * d), &[k, d], dt)?;
                let c = params.add("cond.bias", &vec![0.0; k], &[1, k], dt)?;
                Self::Linear {
                    theta,
                    c,
                    fast_theta: Vec::new(),
                    fast_c: Vec::new(),
                }
            }
            CellKind::Gru => {
                let w_ih = params.add("cond.gru.w_ih", &gauss(3 * k * d), &[3 * k, d], dt)?;
                let b_ih = params.add("cond.gru.b_ih", &vec![0.0; 3 * k], &[1, 3 * k], dt)?;
                let w_hh = params.add("cond.gru.w_hh", &gauss(3 * k), &[1, 3 * k], dt)?;
                let b_hh = params.add("cond.gru.b_hh", &vec![0.0; 3 * k], &[1, 3 * k], dt)?;
                let read_a = params.add("cond.read.a", &vec![1.0; k], &[1, k], dt)?;
                let read_b = params.add("cond.read.b", &vec![0.0; k], &[1, k], dt)?;
                Self::Gru {
                    w_ih,
                    b_ih,
                    w_hh,
                    b_hh,
                    read_a,
                    read_b,
                    fast: Default::default(),
                    h: vec![0.0; k],
                }
            }
        })
    }

    pub fn kind(&self) -> CellKind {
        match self {
            Self::Linear { .. } => CellKind::Linear,
            Self::Gru { .. } => CellKind::Gru,
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        match self {
            Self::Linear { c, .. } => c.dims()[1],
            Self::Gru { read_a, .. } => read_a.dims()[1],
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The variables, in the order [`new`](Self::new) created them.
    pub fn vars(&self) -> Vec<&Var> {
        match self {
            Self::Linear { theta, c, .. } => vec![theta, c],
            Self::Gru {
                w_ih,
                b_ih,
                w_hh,
                b_hh,
                read_a,
                read_b,
                ..
            } => vec![w_ih, b_ih, w_hh, b_hh, read_a, read_b],
        }
    }

    /// Copy the variables into the rollout forward pass.
    pub fn sync(&mut self) -> Result<()> {
        match self {
            Self::Linear {
                theta,
                c,
                fast_theta,
                fast_c,
            } => {
                *fast_theta = values(theta)?;
                *fast_c = values(c)?;
            }
            Self::Gru {
                w_ih,
                b_ih,
                w_hh,
                b_hh,
                read_a,
                read_b,
                fast,
                ..
            } => {
                *fast = [
                    values(w_ih)?,
                    values(b_ih)?,
                    values(w_hh)?,
                    values(b_hh)?,
                    values(read_a)?,
                    values(read_b)?,
                ];
            }
        }
        Ok(())
    }

    /// Copy the values of cells `keep` of `src` (same kind) into these cells (extraction).
    pub fn copy_from(&self, src: &Conditions, keep: usize) -> Result<()> {
        let k_src = src.len();
        let idx = |groups: usize| -> Vec<u32> {
            (0..groups)
                .flat_map(|g| (0..keep).map(move |i| (g * k_src + i) as u32))
                .collect()
        };
        for (dst, s) in self.vars().into_iter().zip(src.vars()) {
            // Rows for [·K, D] matrices, columns for [1, ·K] rows.
            let (dim, groups) = if s.dims()[0] == 1 {
                (1, s.dims()[1] / k_src)
            } else {
                (0, s.dims()[0] / k_src)
            };
            let ids = Tensor::from_vec(idx(groups), groups * keep, &Device::Cpu)?;
            dst.set(&s.as_tensor().index_select(&ids, dim)?)?;
        }
        Ok(())
    }

    /// The training graph: `[N, D]` observations → `[N, K]` condition values. GRU cells read
    /// `obs` as the chunks of `seq` (one sequence of all rows from a zero state without it).
    pub fn graph(&self, obs: &Tensor, seq: Option<&Sequences>) -> Result<Tensor> {
        let n = obs.dim(0)?;
        let ones = Tensor::ones((n, 1), obs.dtype(), obs.device())?;
        match self {
            Self::Linear { theta, c, .. } => sigmoid(&(obs.matmul(&theta.t()?)? + ones.matmul(c)?)?),
            Self::Gru {
                w_ih,
                b_ih,
                w_hh,
                b_hh,
                read_a,
                read_b,
                ..
            } => {
                let k = self.len();
                let whole = Sequences {
                    lengths: vec![n],
                    h0: vec![0.0; k],
                };
                let seq = seq.unwrap_or(&whole);
                let x = (obs.matmul(&w_ih.t()?)? + ones.matmul(b_ih)?)?;
                let gate = |t: &Tensor, g: usize| t.narrow(1, g * k, k);
                let (whr, whz, whn) = (gate(w_hh, 0)?, gate(w_hh, 1)?, gate(w_hh, 2)?);
                let (bhr, bhz, bhn) = (gate(b_hh, 0)?, gate(b_hh, 1)?, gate(b_hh, 2)?);
                let mut hs = Vec::with_capacity(n);
                let mut start = 0;
                for (c, &len) in seq.lengths.iter().enumerate() {
                    let mut h =
                        Tensor::from_slice(&seq.h0[c * k..(c + 1) * k], (1, k), obs.device())?.to_dtype(obs.dtype())?;
                    for t in start..start + len {
                        let xt = x.narrow(0, t, 1)?;
                        let r = sigmoid(&(gate(&xt, 0)? + h.mul(&whr)?.add(&bhr)?)?)?;
                        let z = sigmoid(&(gate(&xt, 1)? + h.mul(&whz)?.add(&bhz)?)?)?;
                        let nn = tanh(&(gate(&xt, 2)? + r.mul(&h.mul(&whn)?.add(&bhn)?)?)?)?;
                        // h' = (1 − z)·n + z·h = n + z·(h − n)
                        h = (&nn + z.mul(&(&h - &nn)?)?)?;
                        hs.push(h.clone());
                    }
                    start += len;
                }
                let h = Tensor::cat(&hs, 0)?;
                sigmoid(&h.broadcast_mul(read_a)?.broadcast_add(read_b)?)
            }
        }
    }

    /// The rollout forward pass for one observation (advances a GRU's state).
    #[inline]
    pub fn fast(&mut self, x: &[f32], out: &mut [f32]) {
        match self {
            Self::Linear { fast_theta, fast_c, .. } => {
                let d = x.len();
                for (i, o) in out.iter_mut().enumerate() {
                    *o = sigmoid_f32(dot(&fast_theta[i * d..(i + 1) * d], x) + fast_c[i]);
                }
            }
            Self::Gru { fast, h, .. } => {
                let [w_ih, b_ih, w_hh, b_hh, a, b] = &*fast;
                let (d, k) = (x.len(), h.len());
                for i in 0..k {
                    let xg = |g: usize| dot(&w_ih[(g * k + i) * d..(g * k + i + 1) * d], x) + b_ih[g * k + i];
                    let hg = |g: usize| w_hh[g * k + i] * h[i] + b_hh[g * k + i];
                    let r = sigmoid_f32(xg(0) + hg(0));
                    let z = sigmoid_f32(xg(1) + hg(1));
                    let n = fast_tanh(xg(2) + r * hg(2));
                    h[i] = n + z * (h[i] - n);
                    out[i] = sigmoid_f32(a[i] * h[i] + b[i]);
                }
            }
        }
    }

    /// The recurrent state (empty for linear cells).
    pub fn state(&self) -> &[f32] {
        match self {
            Self::Linear { .. } => &[],
            Self::Gru { h, .. } => h,
        }
    }

    pub fn set_state(&mut self, state: &[f32]) {
        if let Self::Gru { h, .. } = self {
            h.copy_from_slice(state);
        }
    }

    pub fn reset_state(&mut self) {
        if let Self::Gru { h, .. } = self {
            h.fill(0.0);
        }
    }
}
