//! Multi-layer perceptrons: the paper's actor and critic (SPEC §2.1: obs → 64 → 64 → out, tanh,
//! orthogonal init with gain √2 on hidden layers, 0.01 on the actor head, 1 on the critic head),
//! and the actor that reads action logits from one ([`MlpActor`]).
//!
//! Hand-written forward and backward passes over a flat parameter vector (layer i's
//! `l{i}.weight` `[out, in]` then `l{i}.bias` `[1, out]`), generic over the scalar type: the
//! candle graph they replace spent most of a 64-step minibatch in per-operation overhead.

use rand::Rng;

use super::{Actor, ActorPass, Sequences, softmax_in_place};
use crate::nn::{Float, ParamSet, SoftmaxTape, affine, affine_backward, fast_tanh, orthogonal, with_avx2};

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
    pub(crate) fn layers(&self) -> usize {
        self.sizes.len() - 1
    }
    /// (input width, output width, offset of the weight, offset of the bias) of layer `l`.
    pub(crate) fn layer(&self, l: usize) -> (usize, usize, usize, usize) {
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
        self.backward_to_input(p, tape, d_out, grad, None);
    }

    /// [`backward`](Self::backward), and the gradient with respect to the inputs into `d_in`
    /// (`[n, in]`) when given: what a network feeding this one (a recurrent trunk) needs.
    pub fn backward_to_input<F: Float>(
        &self,
        p: &[F],
        tape: &mut MlpTape<F>,
        d_out: &[F],
        grad: &mut [F],
        mut d_in: Option<&mut [F]>,
    ) {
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
            let dx = if l > 0 {
                Some(&mut g_prev[..n * inp])
            } else {
                d_in.as_deref_mut().map(|d| &mut d[..n * inp])
            };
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

/// The paper's actor: an MLP whose outputs are action logits.
#[derive(Clone, Debug)]
pub struct MlpActor {
    net: Mlp,
    tape: MlpActorTape<f32>,
    /// It reads the previous action's one-hot after the observation (`ppo-mix`).
    previous_action: bool,
}

/// The MLP's tape, and the log-probabilities it ends in.
#[derive(Clone, Debug, Default)]
pub struct MlpActorTape<F> {
    net: MlpTape<F>,
    head: SoftmaxTape<F>,
}

impl ActorPass for MlpShape {
    type Tape<F: Float> = MlpActorTape<F>;
    fn n_params(&self) -> usize {
        MlpShape::n_params(self)
    }
    fn log_probs<'t, F: Float>(
        &self,
        p: &[F],
        obs: &[F],
        _seq: Option<&Sequences>,
        tape: &'t mut MlpActorTape<F>,
    ) -> &'t [F] {
        let n = obs.len() / self.inputs();
        let logits = self.forward(p, obs, n, &mut tape.net);
        tape.head.forward(logits, self.outputs())
    }
    fn backward<F: Float>(
        &self,
        p: &[F],
        tape: &mut MlpActorTape<F>,
        d_lp: &[F],
        grad: &mut [F],
        _group: Option<usize>,
    ) {
        let d_logits = tape.head.backward(d_lp, self.outputs());
        MlpShape::backward(self, p, &mut tape.net, d_logits, grad);
    }
}

impl MlpActor {
    /// obs → hidden… → actions, actor-head gain 0.01 (SPEC §2.1).
    pub fn new(obs_dim: usize, hidden: &[usize], n_actions: usize, rng: &mut impl Rng) -> Self {
        let sizes: Vec<usize> = std::iter::once(obs_dim)
            .chain(hidden.iter().copied())
            .chain([n_actions])
            .collect();
        Self {
            net: Mlp::new(&sizes, 0.01, rng),
            tape: MlpActorTape::default(),
            previous_action: false,
        }
    }

    /// The same over the observation and the previous action's one-hot (`n_actions` more
    /// inputs): the actor of `ppo-mix`, played in [`crate::env::PreviousAction`].
    pub fn with_previous_action(obs_dim: usize, hidden: &[usize], n_actions: usize, rng: &mut impl Rng) -> Self {
        Self {
            previous_action: true,
            ..Self::new(obs_dim + n_actions, hidden, n_actions, rng)
        }
    }

    pub fn net(&self) -> &Mlp {
        &self.net
    }
}

impl Actor for MlpActor {
    fn params(&self) -> &ParamSet {
        self.net.params()
    }
    fn params_mut(&mut self) -> &mut ParamSet {
        self.net.params_mut()
    }
    fn fold_input_affine(&mut self, scale: &[f64], shift: &[f64]) {
        self.net.fold_input_affine(scale, shift);
    }
    fn forward(&mut self, obs: &[f32], seq: Option<&Sequences>) -> &[f32] {
        self.net
            .shape()
            .log_probs(self.net.params().values(), obs, seq, &mut self.tape)
    }
    fn backward(&mut self, d_log_probs: &[f32], grad: &mut [f32]) {
        ActorPass::backward(
            self.net.shape(),
            self.net.params().values(),
            &mut self.tape,
            d_log_probs,
            grad,
            None,
        );
    }
    fn probs(&mut self, obs: &[f32], out: &mut [f32]) {
        self.net.forward_fast(obs, out);
        softmax_in_place(out);
    }
    fn reads_previous_action(&self) -> bool {
        self.previous_action
    }
}

/// The paper's critic: an MLP with one output, head gain 1 (SPEC §2.1).
pub fn critic(obs_dim: usize, hidden: &[usize], rng: &mut impl Rng) -> Mlp {
    let sizes: Vec<usize> = std::iter::once(obs_dim)
        .chain(hidden.iter().copied())
        .chain([1])
        .collect();
    Mlp::new(&sizes, 1.0, rng)
}

#[cfg(test)]
mod actor_tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn rollout_forward_equals_training_forward() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut actor = MlpActor::new(9, &[64, 64], 6, &mut rng);
        let mut critic = critic(9, &[64, 64], &mut rng);
        // Larger weights than the 0.01 head gain so the comparison is not trivially near zero.
        actor.params_mut().values_mut().iter_mut().for_each(|w| *w *= 3.0);
        let obs: Vec<f32> = (0..32 * 9).map(|_| rng.random_range(-2.0..2.0)).collect();
        let lp = actor.forward(&obs, None).to_vec();
        let v = critic.forward(&obs, 32).to_vec();
        let mut probs = [0.0; 6];
        let mut value = [0.0; 1];
        let mut worst: f32 = 0.0;
        for (i, row) in obs.chunks(9).enumerate() {
            actor.probs(row, &mut probs);
            critic.forward_fast(row, &mut value);
            for a in 0..6 {
                worst = worst.max((probs[a].ln() - lp[i * 6 + a]).abs());
            }
            worst = worst.max((value[0] - v[i]).abs());
        }
        assert!(worst < 1e-5, "max difference {worst}");
        let spread = lp.iter().fold(0.0f32, |m, l| m.max((l + 6f32.ln()).abs()));
        assert!(
            spread > 0.05,
            "policy too close to uniform for the check to mean much: {spread}"
        );
    }
}
