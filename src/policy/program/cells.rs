//! Condition cells B_i(s) ∈ (0, 1) of the derivation graph (SPEC §2.2): `linear`, σ(θ·s + c),
//! and `gru`, a one-unit GRU over the observation read out by σ(a·h + b), its hidden state
//! carried from step to step and across episodes within a task.
//!
//! All K cells of a graph are computed together: linear cells as one [K, D] matrix; GRU cells
//! with gate-major rows (r₀…r_K, z₀…z_K, n₀…n_K), as PyTorch's GRU lays its gates out. With one
//! hidden unit per cell, each cell's recurrent weights are three scalars (`w_hh` `[1, 3K]`).
//!
//! The training pass projects every observation of a minibatch at once (one matrix product),
//! then runs the recurrence step by step per chunk from the chunk's stored start state;
//! backward is backpropagation through time over each chunk. The start states are data (the
//! state the rollout stored), not parameters, so no gradient flows into them.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::nn::{Float, ParamSet, affine, affine_backward, dot};
use crate::policy::Sequences;

/// Which condition cells a program uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum CellKind {
    /// σ(θ·s + c): ReptilePRL.
    #[default]
    Linear,
    /// One-unit GRU with an affine read-out: the paper's method.
    Gru,
}

impl CellKind {
    /// The name config.toml and the flags use.
    pub fn name(self) -> &'static str {
        match self {
            CellKind::Linear => "linear",
            CellKind::Gru => "gru",
        }
    }

    /// The cells' tensors in order as (name, groups, matrix): `[groups·K, D]` when `matrix`,
    /// else `[1, groups·K]`; each group holds one entry (row) per cell.
    pub fn params(self) -> &'static [(&'static str, usize, bool)] {
        match self {
            CellKind::Linear => &[("cond.theta", 1, true), ("cond.bias", 1, false)],
            CellKind::Gru => &[
                ("cond.gru.w_ih", 3, true),
                ("cond.gru.b_ih", 3, false),
                ("cond.gru.w_hh", 3, false),
                ("cond.gru.b_hh", 3, false),
                ("cond.read.a", 1, false),
                ("cond.read.b", 1, false),
            ],
        }
    }
}

/// Where K condition cells over D features sit in a flat parameter vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cells {
    pub kind: CellKind,
    pub k: usize,
    pub d: usize,
    /// Offset of the first cell parameter.
    at: usize,
}

/// Offsets of the GRU cells' tensors.
struct GruAt {
    w_ih: usize,
    b_ih: usize,
    w_hh: usize,
    b_hh: usize,
    a: usize,
    b: usize,
}

/// One GRU unit's step: gates and new state (what the backward pass needs).
#[derive(Clone, Copy)]
struct GruStep<F> {
    r: F,
    z: F,
    n: F,
    /// w_hn·h + b_hn, the recurrent part the reset gate scales.
    hn: F,
    h: F,
}

/// `x` the unit's three input projections (r, z, n), `h` its state, `w`, `b` its recurrent
/// weights and biases: r = σ(x_r + w_r·h + b_r), z likewise, n = tanh(x_n + r·(w_n·h + b_n)),
/// h' = (1 − z)·n + z·h, written n + z·(h − n) (PyTorch's GRU).
#[inline]
fn gru_step<F: Float>(x: [F; 3], h: F, w: [F; 3], b: [F; 3]) -> GruStep<F> {
    let r = (x[0] + w[0] * h + b[0]).sigmoid();
    let z = (x[1] + w[1] * h + b[1]).sigmoid();
    let hn = w[2] * h + b[2];
    let n = (x[2] + r * hn).tanh();
    GruStep {
        r,
        z,
        n,
        hn,
        h: n + z * (h - n),
    }
}

/// What the cells' training pass keeps: the condition values, and for GRU cells the input
/// projections and every step's gates and states.
#[derive(Clone, Debug, Default)]
pub struct CellsTape<F> {
    /// Condition values B `[N, K]`.
    pub b: Vec<F>,
    /// GRU: input projections `[N, 3K]`; then the state before each step, the gates r, z, n,
    /// w_hn·h + b_hn and the state after, each `[N, K]`.
    xg: Vec<F>,
    h_prev: Vec<F>,
    r: Vec<F>,
    z: Vec<F>,
    n: Vec<F>,
    hn: Vec<F>,
    h: Vec<F>,
    /// Backward scratch: gradient of the input projections (or of the linear pre-activations).
    d_x: Vec<F>,
}

fn sized<F: Float>(v: &mut Vec<F>, len: usize) -> &mut [F] {
    v.resize(len, F::ZERO);
    v
}

impl Cells {
    /// Fresh cells, their tensors added to `params`. Weights N(0, 1/D), biases 0; a GRU
    /// read-out starts at a = 1, b = 0.
    pub fn new(kind: CellKind, k: usize, d: usize, params: &mut ParamSet, rng: &mut impl Rng) -> Self {
        let normal = Normal::new(0.0f32, 1.0 / (d as f32).sqrt()).expect("valid normal");
        let mut gauss = |n: usize| -> Vec<f32> { (0..n).map(|_| normal.sample(rng)).collect() };
        let at = params.len();
        match kind {
            CellKind::Linear => {
                params.add("cond.theta", &gauss(k * d), &[k, d]);
                params.add("cond.bias", &vec![0.0; k], &[1, k]);
            }
            CellKind::Gru => {
                params.add("cond.gru.w_ih", &gauss(3 * k * d), &[3 * k, d]);
                params.add("cond.gru.b_ih", &vec![0.0; 3 * k], &[1, 3 * k]);
                params.add("cond.gru.w_hh", &gauss(3 * k), &[1, 3 * k]);
                params.add("cond.gru.b_hh", &vec![0.0; 3 * k], &[1, 3 * k]);
                params.add("cond.read.a", &vec![1.0; k], &[1, k]);
                params.add("cond.read.b", &vec![0.0; k], &[1, k]);
            }
        }
        let cells = Self { kind, k, d, at };
        debug_assert_eq!(params.len(), at + cells.n_params());
        cells
    }

    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        let (k, d) = (self.k, self.d);
        match self.kind {
            CellKind::Linear => k * d + k,
            CellKind::Gru => 3 * k * d + 9 * k + 2 * k,
        }
    }

    /// Length of the recurrent state.
    pub fn state_len(&self) -> usize {
        match self.kind {
            CellKind::Linear => 0,
            CellKind::Gru => self.k,
        }
    }

    fn gru_at(&self) -> GruAt {
        let (k, d) = (self.k, self.d);
        let w_ih = self.at;
        let b_ih = w_ih + 3 * k * d;
        let w_hh = b_ih + 3 * k;
        let b_hh = w_hh + 3 * k;
        let a = b_hh + 3 * k;
        GruAt {
            w_ih,
            b_ih,
            w_hh,
            b_hh,
            a,
            b: a + k,
        }
    }

    /// The rollout pass for one observation: condition values into `out`, a GRU's state `h`
    /// advanced.
    #[inline]
    pub fn step(&self, p: &[f32], x: &[f32], h: &mut [f32], out: &mut [f32]) {
        let (k, d) = (self.k, self.d);
        match self.kind {
            CellKind::Linear => {
                let (theta, c) = (&p[self.at..self.at + k * d], &p[self.at + k * d..]);
                for (i, o) in out[..k].iter_mut().enumerate() {
                    *o = (dot(&theta[i * d..(i + 1) * d], x) + c[i]).sigmoid();
                }
            }
            CellKind::Gru => {
                let g = self.gru_at();
                for i in 0..k {
                    let xg = |gate: usize| {
                        let row = gate * k + i;
                        dot(&p[g.w_ih + row * d..g.w_ih + (row + 1) * d], x) + p[g.b_ih + row]
                    };
                    let s = gru_step(
                        [xg(0), xg(1), xg(2)],
                        h[i],
                        gate3(p, g.w_hh, k, i),
                        gate3(p, g.b_hh, k, i),
                    );
                    h[i] = s.h;
                    out[i] = (p[g.a + i] * s.h + p[g.b + i]).sigmoid();
                }
            }
        }
    }

    /// The training pass: condition values `[N, K]` of the `n` rows of `obs` into `tape.b`.
    /// GRU cells read the rows as the chunks of `seq` (one sequence from a zero state without).
    pub fn forward<F: Float>(&self, p: &[F], obs: &[F], n: usize, seq: Option<&Sequences>, tape: &mut CellsTape<F>) {
        let (k, d) = (self.k, self.d);
        sized(&mut tape.b, n * k);
        if k == 0 {
            return;
        }
        match self.kind {
            CellKind::Linear => {
                let (theta, c) = (&p[self.at..self.at + k * d], &p[self.at + k * d..self.at + k * d + k]);
                affine(obs, n, theta, c, &mut tape.b);
                tape.b.iter_mut().for_each(|z| *z = z.sigmoid());
            }
            CellKind::Gru => {
                let g = self.gru_at();
                let xg = sized(&mut tape.xg, n * 3 * k);
                affine(obs, n, &p[g.w_ih..g.b_ih], &p[g.b_ih..g.w_hh], xg);
                for v in [
                    &mut tape.h_prev,
                    &mut tape.r,
                    &mut tape.z,
                    &mut tape.n,
                    &mut tape.hn,
                    &mut tape.h,
                ] {
                    sized(v, n * k);
                }
                for_each_chunk(n, k, seq, |t, h0| {
                    for i in 0..k {
                        let h = match h0 {
                            Some(h0) => F::from_f32(h0[i]),
                            None => tape.h[(t - 1) * k + i],
                        };
                        let x = |gate: usize| tape.xg[t * 3 * k + gate * k + i];
                        let s = gru_step([x(0), x(1), x(2)], h, gate3(p, g.w_hh, k, i), gate3(p, g.b_hh, k, i));
                        let j = t * k + i;
                        tape.h_prev[j] = h;
                        (tape.r[j], tape.z[j], tape.n[j], tape.hn[j], tape.h[j]) = (s.r, s.z, s.n, s.hn, s.h);
                        tape.b[j] = (p[g.a + i] * s.h + p[g.b + i]).sigmoid();
                    }
                });
            }
        }
    }

    /// Backward of the last [`forward`](Self::forward) on the same `obs`, whose chunks had
    /// `lengths`: add the gradient of the cells' parameters to `grad`, given `d_b`, the
    /// gradient of the condition values.
    #[allow(clippy::too_many_arguments)]
    pub fn backward<F: Float>(
        &self,
        p: &[F],
        obs: &[F],
        n: usize,
        lengths: &[usize],
        tape: &mut CellsTape<F>,
        d_b: &[F],
        grad: &mut [F],
    ) {
        let (k, d) = (self.k, self.d);
        if k == 0 {
            return;
        }
        match self.kind {
            CellKind::Linear => {
                // σ' = B(1 − B).
                let dz = sized(&mut tape.d_x, n * k);
                for ((g, &db), &b) in dz.iter_mut().zip(d_b).zip(&tape.b) {
                    *g = db * b * (F::ONE - b);
                }
                let (dw, dc) = grad[self.at..self.at + k * d + k].split_at_mut(k * d);
                affine_backward(obs, n, &p[self.at..self.at + k * d], dz, dw, dc, None);
            }
            CellKind::Gru => self.gru_backward(p, obs, n, lengths, tape, d_b, grad),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn gru_backward<F: Float>(
        &self,
        p: &[F],
        obs: &[F],
        n: usize,
        lengths: &[usize],
        tape: &mut CellsTape<F>,
        d_b: &[F],
        grad: &mut [F],
    ) {
        let (k, d) = (self.k, self.d);
        let g = self.gru_at();
        let mut d_x = std::mem::take(&mut tape.d_x);
        d_x.resize(n * 3 * k, F::ZERO);
        // The gradient carried back through the state, per unit, within the current chunk.
        let mut carry = [F::ZERO; 64];
        assert!(k <= carry.len(), "at most 64 condition cells");
        for_each_chunk_rev(n, lengths, |t, chunk_end| {
            if chunk_end {
                carry[..k].fill(F::ZERO);
            }
            for i in 0..k {
                let j = t * k + i;
                let (h_prev, r, z, nn, hn, h, b) = (
                    tape.h_prev[j],
                    tape.r[j],
                    tape.z[j],
                    tape.n[j],
                    tape.hn[j],
                    tape.h[j],
                    tape.b[j],
                );
                // B = σ(a·h + b).
                let du = d_b[j] * b * (F::ONE - b);
                grad[g.a + i] += du * h;
                grad[g.b + i] += du;
                let dh = carry[i] + du * p[g.a + i];
                // h = n + z·(h_prev − n).
                let dn = dh * (F::ONE - z);
                let dz = dh * (h_prev - nn);
                // n = tanh(x_n + r·hn).
                let dpre_n = dn * (F::ONE - nn * nn);
                let dr = dpre_n * hn;
                let dhn = dpre_n * r;
                let dpre_r = dr * r * (F::ONE - r);
                let dpre_z = dz * z * (F::ONE - z);
                let row = t * 3 * k;
                d_x[row + i] = dpre_r;
                d_x[row + k + i] = dpre_z;
                d_x[row + 2 * k + i] = dpre_n;
                // The recurrent affine parts w·h_prev + b of the three gates.
                for (gate, dg) in [dpre_r, dpre_z, dhn].into_iter().enumerate() {
                    grad[g.w_hh + gate * k + i] += dg * h_prev;
                    grad[g.b_hh + gate * k + i] += dg;
                }
                let w = gate3(p, g.w_hh, k, i);
                carry[i] = dh * z + dpre_r * w[0] + dpre_z * w[1] + dhn * w[2];
            }
        });
        let (dw, rest) = grad[g.w_ih..g.w_hh].split_at_mut(3 * k * d);
        affine_backward(obs, n, &p[g.w_ih..g.b_ih], &d_x, dw, rest, None);
        tape.d_x = d_x;
    }

    /// Copy cells `0..keep` of `src` (same kind) from `from` into these cells in `to`
    /// (extraction of a shallower program).
    pub fn copy_from(&self, to: &mut ParamSet, src: &Cells, from: &ParamSet, keep: usize) {
        assert!(self.kind == src.kind && keep <= self.k && keep <= src.k && self.d == src.d);
        for &(name, groups, matrix) in self.kind.params() {
            let row = if matrix { self.d } else { 1 };
            let (s, t) = (from.get(name), to.get_mut(name));
            for gr in 0..groups {
                let len = keep * row;
                t[gr * self.k * row..][..len].copy_from_slice(&s[gr * src.k * row..][..len]);
            }
        }
    }
}

/// The three per-gate values of unit `i` from a gate-major `[1, 3K]` row at `at`.
#[inline]
fn gate3<F: Float>(p: &[F], at: usize, k: usize, i: usize) -> [F; 3] {
    [p[at + i], p[at + k + i], p[at + 2 * k + i]]
}

/// Call `f(t, h0)` for every row t in order, with `h0 = Some(start state)` on a chunk's first
/// row (`seq` gives the chunks; without it one chunk from zero).
fn for_each_chunk(n: usize, k: usize, seq: Option<&Sequences>, mut f: impl FnMut(usize, Option<&[f32]>)) {
    let zero = [0.0f32; 64];
    assert!(k <= zero.len(), "at most 64 condition cells");
    let whole = [n];
    let (lengths, h0): (&[usize], &[f32]) = match seq {
        Some(s) => (&s.lengths, &s.h0),
        None => (&whole, &zero[..k]),
    };
    let mut t = 0;
    for (c, &len) in lengths.iter().enumerate() {
        for s in 0..len {
            f(t, (s == 0).then(|| &h0[c * k..(c + 1) * k]));
            t += 1;
        }
    }
    assert_eq!(t, n, "the chunks do not cover the minibatch");
}

/// Call `f(t, last_of_chunk)` for every row t of the chunks of `lengths`, in reverse order.
fn for_each_chunk_rev(n: usize, lengths: &[usize], mut f: impl FnMut(usize, bool)) {
    assert_eq!(
        lengths.iter().sum::<usize>(),
        n,
        "the chunks do not cover the minibatch"
    );
    let mut end = n;
    for &len in lengths.iter().rev() {
        for t in (end - len..end).rev() {
            f(t, t + 1 == end);
        }
        end -= len;
    }
}
