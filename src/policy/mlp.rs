//! Multi-layer perceptrons: the paper's actor and critic (SPEC §2.1: obs → 64 → 64 → out, tanh,
//! orthogonal init with gain √2 on hidden layers, 0.01 on the actor head, 1 on the critic head).
//!
//! Hand-written forward and backward passes over a flat parameter vector (layer i's
//! `l{i}.weight` `[out, in]` then `l{i}.bias` `[1, out]`), generic over the scalar type: the
//! candle graph they replace spent most of a 64-step minibatch in per-operation overhead.

use rand::Rng;

use crate::nn::{Float, ParamSet, affine, affine_backward, fast_tanh, orthogonal, with_avx2};

/// The layer sizes `[in, hidden…, out]` of an MLP: enough to run it on any parameter vector
/// laid out as [`Mlp::params`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MlpShape {
    sizes: Vec<usize>,
}

/// What a batch forward pass keeps for its backward pass, and the backward pass's scratch.
/// Buffers grow to the largest batch seen and are reused: no allocation per minibatch.
#[derive(Clone, Debug, Default)]
pub struct MlpTape<F> {
    n: usize,
    /// `acts[0]` the input, `acts[l]` the output of layer l (after tanh for hidden layers).
    acts: Vec<Vec<F>>,
    grad: [Vec<F>; 2],
}

impl MlpShape {
    pub fn new(sizes: &[usize]) -> Self {
        assert!(sizes.len() >= 2, "an MLP needs input and output sizes");
        Self { sizes: sizes.to_vec() }
    }
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }
    pub fn inputs(&self) -> usize {
        self.sizes[0]
    }
    pub fn outputs(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }
    fn layers(&self) -> usize {
        self.sizes.len() - 1
    }
    /// (input width, output width, offset of the weight, offset of the bias) of layer `l`.
    fn layer(&self, l: usize) -> (usize, usize, usize, usize) {
        let mut at = 0;
        for pair in self.sizes.windows(2).take(l) {
            at += pair[1] * (pair[0] + 1);
        }
        let (i, o) = (self.sizes[l], self.sizes[l + 1]);
        (i, o, at, at + o * i)
    }
    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.sizes.windows(2).map(|p| p[1] * (p[0] + 1)).sum()
    }

    /// `[n, in] → [n, out]` for `n` rows of `x`, recorded in `tape`.
    pub fn forward<'t, F: Float>(&self, p: &[F], x: &[F], n: usize, tape: &'t mut MlpTape<F>) -> &'t [F] {
        assert_eq!(p.len(), self.n_params(), "parameter vector of the wrong length");
        let layers = self.layers();
        tape.n = n;
        tape.acts.resize_with(layers + 1, Vec::new);
        for (a, &w) in tape.acts.iter_mut().zip(&self.sizes) {
            a.resize(n * w, F::ZERO);
        }
        tape.acts[0].copy_from_slice(&x[..n * self.sizes[0]]);
        for l in 0..layers {
            let (_, _, wo, bo) = self.layer(l);
            let (prev, next) = tape.acts.split_at_mut(l + 1);
            let out = &mut next[0];
            affine(&prev[l], n, &p[wo..bo], &p[bo..bo + self.sizes[l + 1]], out);
            if l + 1 < layers {
                F::tanh_in_place(out);
            }
        }
        &tape.acts[layers]
    }

    /// The gradient of a loss with respect to the parameters, given its gradient `d_out` with
    /// respect to the outputs of the last [`forward`](Self::forward); overwrites `grad`.
    pub fn backward<F: Float>(&self, p: &[F], tape: &mut MlpTape<F>, d_out: &[F], grad: &mut [F]) {
        assert_eq!(grad.len(), self.n_params(), "gradient vector of the wrong length");
        let n = tape.n;
        grad.fill(F::ZERO);
        let widest = self.sizes.iter().copied().max().unwrap_or(0);
        let [ga, gb] = &mut tape.grad;
        ga.resize(n * widest, F::ZERO);
        gb.resize(n * widest, F::ZERO);
        let (mut g, mut g_prev) = (ga, gb);
        g[..d_out.len()].copy_from_slice(d_out);
        for l in (0..self.layers()).rev() {
            let (inp, out, wo, bo) = self.layer(l);
            let (dw, rest) = grad[wo..].split_at_mut(bo - wo);
            let x = &tape.acts[l];
            let dx = (l > 0).then(|| &mut g_prev[..n * inp]);
            affine_backward(x, n, &p[wo..bo], &g[..n * out], dw, &mut rest[..out], dx);
            if l > 0 {
                // Through tanh: d/dz tanh(z) = 1 − tanh(z)².
                for (d, &h) in g_prev[..n * inp].iter_mut().zip(x) {
                    *d *= F::ONE - h * h;
                }
                std::mem::swap(&mut g, &mut g_prev);
            }
        }
    }
}

/// A tanh MLP: its parameters, its training tape (f32), and for the rollout pass transposed
/// copies of the weights and scratch.
#[derive(Clone, Debug)]
pub struct Mlp {
    shape: MlpShape,
    params: ParamSet,
    tape: MlpTape<f32>,
    scratch: [Vec<f32>; 2],
    /// Each layer's weights transposed (`[in, out]`), laid out as the parameters (the bias
    /// slots unused); rebuilt before the next rollout step once the parameters may have changed.
    transposed: Vec<f32>,
    transposed_stale: bool,
}

impl Mlp {
    /// Layer sizes `sizes = [in, hidden…, out]`; hidden layers orthogonal with gain √2, the last
    /// with `head_gain`; biases zero (Huang et al. 2022, "orthogonal initialisation").
    pub fn new(sizes: &[usize], head_gain: f64, rng: &mut impl Rng) -> Self {
        let shape = MlpShape::new(sizes);
        let mut params = ParamSet::new();
        for (i, pair) in sizes.windows(2).enumerate() {
            let (inp, out) = (pair[0], pair[1]);
            let gain = if i + 2 == sizes.len() { head_gain } else { 2f64.sqrt() };
            params.add(format!("l{i}.weight"), &orthogonal(out, inp, gain, rng), &[out, inp]);
            params.add(format!("l{i}.bias"), &vec![0.0; out], &[1, out]);
        }
        debug_assert_eq!(params.len(), shape.n_params());
        let widest = sizes.iter().copied().max().unwrap_or(0);
        Self {
            params,
            tape: MlpTape::default(),
            scratch: [vec![0.0; widest], vec![0.0; widest]],
            transposed: vec![0.0; shape.n_params()],
            transposed_stale: true,
            shape,
        }
    }

    pub fn shape(&self) -> &MlpShape {
        &self.shape
    }
    pub fn params(&self) -> &ParamSet {
        &self.params
    }
    pub fn params_mut(&mut self) -> &mut ParamSet {
        self.transposed_stale = true;
        &mut self.params
    }
    pub fn inputs(&self) -> usize {
        self.shape.inputs()
    }
    /// Read x instead of scale ⊙ x + shift: folded into the first layer.
    pub fn fold_input_affine(&mut self, scale: &[f64], shift: &[f64]) {
        self.params_mut()
            .fold_input_affine("l0.weight", "l0.bias", scale, shift);
    }
    /// Widths of the hidden layers.
    pub fn hidden(&self) -> Vec<usize> {
        let s = self.shape.sizes();
        s[1..s.len() - 1].to_vec()
    }
    pub fn outputs(&self) -> usize {
        self.shape.outputs()
    }

    /// The training pass over `n` rows of `x`: `[n, out]`, recorded for [`backward`](Self::backward).
    pub fn forward(&mut self, x: &[f32], n: usize) -> &[f32] {
        self.shape.forward(self.params.values(), x, n, &mut self.tape)
    }

    /// Backward of the last [`forward`](Self::forward): overwrites `grad` (laid out as the
    /// parameters) with the gradient, given the gradient `d_out` of the outputs.
    pub fn backward(&mut self, d_out: &[f32], grad: &mut [f32]) {
        self.shape.backward(self.params.values(), &mut self.tape, d_out, grad);
    }

    /// The rollout forward pass for one input, without allocating; same tanh as training.
    pub fn forward_fast(&mut self, x: &[f32], out: &mut [f32]) {
        let p = self.params.values();
        if self.transposed_stale {
            for l in 0..self.shape.layers() {
                let (inp, o, wo, _) = self.shape.layer(l);
                for (r, row) in p[wo..wo + o * inp].chunks_exact(inp).enumerate() {
                    for (c, &w) in row.iter().enumerate() {
                        self.transposed[wo + c * o + r] = w;
                    }
                }
            }
            self.transposed_stale = false;
        }
        let [a, b] = &mut self.scratch;
        rollout(&self.shape, p, &self.transposed, x, out, a, b);
    }
}

with_avx2! {
    /// [`Mlp::forward_fast`] on parameters `p` with weights transposed in `wt`, and two scratch
    /// rows of the widest layer. Each layer accumulates `out += xᵢ · Wᵀ[i]` over the inputs:
    /// independent lanes over the outputs, where a dot product per output spent most of its
    /// time in horizontal sums (profiled).
    fn rollout(shape: &MlpShape, p: &[f32], wt: &[f32], x: &[f32], out: &mut [f32], a: &mut [f32], b: &mut [f32]) {
        let (mut cur, mut next) = (a, b);
        cur[..x.len()].copy_from_slice(x);
        let layers = shape.layers();
        for l in 0..layers {
            let (inp, o, wo, bo) = shape.layer(l);
            let dst = if l + 1 == layers { &mut out[..o] } else { &mut next[..o] };
            dst.copy_from_slice(&p[bo..bo + o]);
            for (&xi, row) in cur[..inp].iter().zip(wt[wo..bo].chunks_exact(o)) {
                dst.iter_mut().zip(row).for_each(|(d, &w)| *d += xi * w);
            }
            if l + 1 < layers {
                dst.iter_mut().for_each(|v| *v = fast_tanh(*v));
                std::mem::swap(&mut cur, &mut next);
            }
        }
    }
}
