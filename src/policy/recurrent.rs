//! The recurrent actor-critic of `recurrent-ppo`, built as sb3-contrib's RecurrentPPO builds its
//! policy, with a GRU where it has an LSTM: observation → GRU of H units → the tanh MLP of
//! SPEC §2.1 → action logits (actor) or the value (critic). Actor and critic each have a GRU of
//! their own (sb3-contrib's default, `enable_critic_lstm`), and the state is per episode: zero
//! at every episode start, as sb3-contrib resets it (the GRU programs instead carry theirs across
//! the episodes of a task, SPEC §2.2).
//!
//! The GRU follows PyTorch's equations and gate layout (rows r, z, n of `w_ih` `[3H, D]`, `w_hh`
//! `[3H, H]`): r = σ(W_ir x + b_ir + W_hr h + b_hr), z likewise, n = tanh(W_in x + b_in + r ⊙
//! (W_hn h + b_hn)), h' = n + z ⊙ (h − n); its weights start uniform in ±1/√H (PyTorch's GRU),
//! the MLP after it orthogonal (SPEC §2.1). Training replays the rollout in pieces of consecutive
//! steps, each from the state stored at its start (PPO cuts them: chunks, split at episode
//! starts); backward is backpropagation through time within each piece. The passes are
//! hand-written and generic over the scalar type, like the MLP's.

use rand::Rng;

use super::mlp::{MlpShape, MlpTape};
use super::{Actor, ActorPass, Mlp, Sequences, softmax_in_place};
use crate::nn::{Float, ParamSet, SoftmaxTape, affine, affine_backward, affine_one, fast_tanh, uniform_like};

/// GRU units of `recurrent-ppo`'s actor and critic unless `ppo.gru_hidden` says otherwise
/// (sb3-contrib's LSTM has 256): the tasks need a few bits of memory (Hanoi's parity), and 32
/// units train at 2.5× the steps per second of 64 (`metaprl bench ppo --policy recurrent`).
pub const DEFAULT_GRU_HIDDEN: usize = 32;

/// The sizes of a GRU of `hidden` units over `inputs` features followed by an MLP of widths
/// `[hidden, head…, outputs]`: enough to run it on any parameter vector laid out as
/// `gru.w_ih`, `gru.b_ih`, `gru.w_hh`, `gru.b_hh`, then the MLP's `l{i}.weight`, `l{i}.bias`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecurrentShape {
    inputs: usize,
    hidden: usize,
    head: MlpShape,
}

/// What the training pass keeps for backpropagation through time, and the backward's
/// scratch; buffers grow to the largest minibatch and are reused.
#[derive(Clone, Debug, Default)]
pub struct RecurrentTape<F> {
    n: usize,
    /// Steps in each replayed piece, in row order.
    lengths: Vec<usize>,
    obs: Vec<F>,
    /// Input projections `[N, 3H]`.
    xg: Vec<F>,
    /// The state before each step, then the gates r, z, n and W_hn h + b_hn, each `[N, H]`.
    h_prev: Vec<F>,
    r: Vec<F>,
    z: Vec<F>,
    n_gate: Vec<F>,
    hn: Vec<F>,
    /// The GRU's outputs (the MLP's inputs) `[N, H]`.
    out: Vec<F>,
    head: MlpTape<F>,
    /// Backward: gradients of the outputs, the input and recurrent projections, the carry.
    d_out: Vec<F>,
    d_xg: Vec<F>,
    d_hg: Vec<F>,
    carry: Vec<F>,
    hg: Vec<F>,
}

fn sized<F: Float>(v: &mut Vec<F>, len: usize) -> &mut [F] {
    v.resize(len, F::ZERO);
    v
}

/// A dot product in 8 independent lanes (vectorised for f32), generic over the scalar type.
#[inline]
fn dot<F: Float>(a: &[F], b: &[F]) -> F {
    let mut acc = [F::ZERO; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: F = ca.remainder().iter().zip(cb.remainder()).map(|(&x, &y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    acc.into_iter().sum::<F>() + tail
}

/// `hg = W h + b` for the `[3H, H]` recurrent weights.
#[inline]
fn recurrent_projection<F: Float>(w: &[F], b: &[F], h: &[F], hg: &mut [F]) {
    for ((o, row), &bias) in hg.iter_mut().zip(w.chunks_exact(h.len())).zip(b) {
        *o = bias + dot(row, h);
    }
}

/// One GRU step of every unit from its projections: `h` (the state before) becomes the state
/// after; `gates` receives (r, z, n, W_hn h + b_hn) of each unit when given.
#[inline]
fn gru_update<F: Float>(xg: &[F], hg: &[F], h: &mut [F], mut gates: Option<[&mut [F]; 4]>) {
    let k = h.len();
    for j in 0..k {
        let r = (xg[j] + hg[j]).sigmoid();
        let z = (xg[k + j] + hg[k + j]).sigmoid();
        let hn = hg[2 * k + j];
        let n = (xg[2 * k + j] + r * hn).tanh();
        if let Some([gr, gz, gn, ghn]) = gates.as_mut() {
            (gr[j], gz[j], gn[j], ghn[j]) = (r, z, n, hn);
        }
        h[j] = n + z * (h[j] - n);
    }
}

impl RecurrentShape {
    pub fn new(inputs: usize, hidden: usize, head_hidden: &[usize], outputs: usize) -> Self {
        let sizes: Vec<usize> = std::iter::once(hidden)
            .chain(head_hidden.iter().copied())
            .chain([outputs])
            .collect();
        Self {
            inputs,
            hidden,
            head: MlpShape::new(&sizes),
        }
    }
    pub fn inputs(&self) -> usize {
        self.inputs
    }
    /// GRU units (the length of the recurrent state).
    pub fn hidden(&self) -> usize {
        self.hidden
    }
    /// Widths of the MLP's hidden layers.
    pub fn head_hidden(&self) -> Vec<usize> {
        let s = self.head.sizes();
        s[1..s.len() - 1].to_vec()
    }
    pub fn outputs(&self) -> usize {
        self.head.outputs()
    }
    /// The MLP after the GRU (its parameters start at [`gru_params`](Self::gru_params)).
    pub fn head(&self) -> &MlpShape {
        &self.head
    }
    /// Parameters of the GRU, which come first.
    pub fn gru_params(&self) -> usize {
        let (d, h) = (self.inputs, self.hidden);
        3 * h * (d + h + 2)
    }
    pub fn n_params(&self) -> usize {
        self.gru_params() + self.head.n_params()
    }

    /// The GRU's (w_ih, b_ih, w_hh, b_hh) in `p`.
    fn gru<'p, F>(&self, p: &'p [F]) -> [&'p [F]; 4] {
        let (d, h) = (self.inputs, self.hidden);
        let (w_ih, rest) = p.split_at(3 * h * d);
        let (b_ih, rest) = rest.split_at(3 * h);
        let (w_hh, rest) = rest.split_at(3 * h * h);
        [w_ih, b_ih, w_hh, &rest[..3 * h]]
    }

    /// The training pass: the outputs `[N, outputs]` of the rows of `obs`, read as the pieces
    /// of `seq` (one piece from the zero state without), recorded for
    /// [`backward`](Self::backward).
    pub fn forward<'t, F: Float>(
        &self,
        p: &[F],
        obs: &[F],
        seq: Option<&Sequences>,
        tape: &'t mut RecurrentTape<F>,
    ) -> &'t [F] {
        assert_eq!(p.len(), self.n_params(), "parameter vector of the wrong length");
        let (d, h) = (self.inputs, self.hidden);
        let n = obs.len() / d;
        tape.n = n;
        tape.lengths.clear();
        match seq {
            Some(s) => tape.lengths.extend_from_slice(&s.lengths),
            None => tape.lengths.push(n),
        }
        assert_eq!(tape.lengths.iter().sum::<usize>(), n, "the pieces must cover the rows");
        let [w_ih, b_ih, w_hh, b_hh] = self.gru(p);
        tape.obs.clear();
        tape.obs.extend_from_slice(&obs[..n * d]);
        affine(obs, n, w_ih, b_ih, sized(&mut tape.xg, n * 3 * h));
        for v in [
            &mut tape.h_prev,
            &mut tape.r,
            &mut tape.z,
            &mut tape.n_gate,
            &mut tape.hn,
            &mut tape.out,
        ] {
            sized(v, n * h);
        }
        sized(&mut tape.hg, 3 * h);
        sized(&mut tape.carry, h);
        let mut row = 0;
        for (c, &len) in tape.lengths.iter().enumerate() {
            let state = &mut tape.carry;
            match seq {
                Some(s) => {
                    let h0 = &s.h0[c * h..(c + 1) * h];
                    state.iter_mut().zip(h0).for_each(|(x, &v)| *x = F::from_f32(v));
                }
                None => state.fill(F::ZERO),
            }
            for t in row..row + len {
                let at = t * h..(t + 1) * h;
                tape.h_prev[at.clone()].copy_from_slice(state);
                recurrent_projection(w_hh, b_hh, state, &mut tape.hg);
                let gates = [
                    &mut tape.r[at.clone()],
                    &mut tape.z[at.clone()],
                    &mut tape.n_gate[at.clone()],
                    &mut tape.hn[at.clone()],
                ];
                gru_update(&tape.xg[t * 3 * h..(t + 1) * 3 * h], &tape.hg, state, Some(gates));
                tape.out[at].copy_from_slice(state);
            }
            row += len;
        }
        let g0 = self.gru_params();
        self.head.forward(&p[g0..], &tape.out, n, &mut tape.head)
    }

    /// The gradient of a loss with respect to the parameters, given its gradient `d_out` with
    /// respect to the outputs of the last [`forward`](Self::forward); overwrites `grad`. The
    /// pieces' start states are data (what the rollout stored), so no gradient flows into them.
    pub fn backward<F: Float>(&self, p: &[F], tape: &mut RecurrentTape<F>, d_out: &[F], grad: &mut [F]) {
        assert_eq!(grad.len(), self.n_params(), "gradient vector of the wrong length");
        let (d, h, n) = (self.inputs, self.hidden, tape.n);
        let g0 = self.gru_params();
        let (gru_grad, head_grad) = grad.split_at_mut(g0);
        gru_grad.fill(F::ZERO);
        sized(&mut tape.d_out, n * h);
        self.head
            .backward_to_input(&p[g0..], &mut tape.head, d_out, head_grad, Some(&mut tape.d_out));
        let [w_ih, _, w_hh, _] = self.gru(p);
        sized(&mut tape.d_xg, n * 3 * h);
        sized(&mut tape.d_hg, n * 3 * h);
        let mut end = n;
        for &len in tape.lengths.iter().rev() {
            let start = end - len;
            tape.carry.fill(F::ZERO);
            for t in (start..end).rev() {
                let (dx, dh) = (
                    &mut tape.d_xg[t * 3 * h..(t + 1) * 3 * h],
                    &mut tape.d_hg[t * 3 * h..(t + 1) * 3 * h],
                );
                for j in 0..h {
                    let i = t * h + j;
                    let (r, z, g, hn, before) = (tape.r[i], tape.z[i], tape.n_gate[i], tape.hn[i], tape.h_prev[i]);
                    // The gradient of h' = n + z ⊙ (h − n): from the MLP and from the next step.
                    let dh_out = tape.d_out[i] + tape.carry[j];
                    let da_n = dh_out * (F::ONE - z) * (F::ONE - g * g);
                    let da_r = da_n * hn * r * (F::ONE - r);
                    let da_z = dh_out * (before - g) * z * (F::ONE - z);
                    (dx[j], dx[h + j], dx[2 * h + j]) = (da_r, da_z, da_n);
                    (dh[j], dh[h + j], dh[2 * h + j]) = (da_r, da_z, da_n * r);
                    tape.carry[j] = dh_out * z;
                }
                // Through the recurrent projection into the state before this step, unless it
                // was the piece's stored start.
                if t > start {
                    for (row, &g) in w_hh.chunks_exact(h).zip(dh.iter()) {
                        tape.carry.iter_mut().zip(row).for_each(|(c, &w)| *c += g * w);
                    }
                }
            }
            end = start;
        }
        let (dw_ih, rest) = gru_grad.split_at_mut(3 * h * d);
        let (db_ih, rest) = rest.split_at_mut(3 * h);
        let (dw_hh, db_hh) = rest.split_at_mut(3 * h * h);
        affine_backward(&tape.obs, n, w_ih, &tape.d_xg, dw_ih, db_ih, None);
        affine_backward(&tape.h_prev, n, w_hh, &tape.d_hg, dw_hh, db_hh, None);
    }

    /// The rollout pass for one observation `x` from state `h` (advanced to the next state):
    /// the outputs into `out`. No allocation.
    pub fn step(&self, p: &[f32], x: &[f32], h: &mut [f32], s: &mut StepScratch, out: &mut [f32]) {
        let [w_ih, b_ih, w_hh, b_hh] = self.gru(p);
        for ((o, row), &b) in s.xg.iter_mut().zip(w_ih.chunks_exact(x.len())).zip(b_ih) {
            *o = b + dot(row, x);
        }
        recurrent_projection(w_hh, b_hh, h, &mut s.hg);
        gru_update(&s.xg, &s.hg, h, None);
        let (head, layers) = (&p[self.gru_params()..], self.head.layers());
        let (mut cur, mut next) = (&mut s.a, &mut s.b);
        cur[..h.len()].copy_from_slice(h);
        for l in 0..layers {
            let (inp, o, wo, bo) = self.head.layer(l);
            let dst = if l + 1 == layers { &mut out[..o] } else { &mut next[..o] };
            affine_one(&head[wo..bo], &head[bo..bo + o], &cur[..inp], dst);
            if l + 1 < layers {
                dst.iter_mut().for_each(|v| *v = fast_tanh(*v));
                std::mem::swap(&mut cur, &mut next);
            }
        }
    }

    /// Fresh parameters: the GRU's uniform in ±1/√H (PyTorch's), then the MLP's, orthogonal
    /// with gain √2 and `head_gain` on its last layer (SPEC §2.1).
    fn init(&self, head_gain: f64, rng: &mut impl Rng) -> ParamSet {
        let (d, h) = (self.inputs, self.hidden);
        let bound = 1.0 / (h as f32).sqrt();
        let mut params = ParamSet::new();
        params.add("gru.w_ih", &uniform_like(3 * h * d, bound, rng), &[3 * h, d]);
        params.add("gru.b_ih", &uniform_like(3 * h, bound, rng), &[1, 3 * h]);
        params.add("gru.w_hh", &uniform_like(3 * h * h, bound, rng), &[3 * h, h]);
        params.add("gru.b_hh", &uniform_like(3 * h, bound, rng), &[1, 3 * h]);
        let head = Mlp::new(self.head.sizes(), head_gain, rng);
        for v in head.params().views() {
            params.add(v.name.clone(), &head.params().values()[v.range()], &v.shape);
        }
        debug_assert_eq!(params.len(), self.n_params());
        params
    }

    fn scratch(&self) -> StepScratch {
        let widest = self.head.sizes().iter().copied().max().unwrap_or(0);
        StepScratch {
            xg: vec![0.0; 3 * self.hidden],
            hg: vec![0.0; 3 * self.hidden],
            a: vec![0.0; widest],
            b: vec![0.0; widest],
        }
    }
}

/// The rollout pass's scratch: the GRU's projections and two rows of the widest layer.
#[derive(Clone, Debug)]
pub struct StepScratch {
    xg: Vec<f32>,
    hg: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
}

/// The actor's tape: the network's, and the log-probabilities it ends in.
#[derive(Clone, Debug, Default)]
pub struct RecurrentActorTape<F> {
    net: RecurrentTape<F>,
    head: SoftmaxTape<F>,
}

impl ActorPass for RecurrentShape {
    type Tape<F: Float> = RecurrentActorTape<F>;
    fn n_params(&self) -> usize {
        RecurrentShape::n_params(self)
    }
    fn log_probs<'t, F: Float>(
        &self,
        p: &[F],
        obs: &[F],
        seq: Option<&Sequences>,
        tape: &'t mut RecurrentActorTape<F>,
    ) -> &'t [F] {
        let logits = self.forward(p, obs, seq, &mut tape.net);
        tape.head.forward(logits, self.outputs())
    }
    fn backward<F: Float>(
        &self,
        p: &[F],
        tape: &mut RecurrentActorTape<F>,
        d_lp: &[F],
        grad: &mut [F],
        _group: Option<usize>,
    ) {
        let d_logits = tape.head.backward(d_lp, self.outputs());
        RecurrentShape::backward(self, p, &mut tape.net, d_logits, grad);
    }
}

/// A GRU network with its parameters, state and rollout scratch: the common part of the actor
/// and the critic.
#[derive(Clone, Debug)]
struct Net {
    shape: RecurrentShape,
    params: ParamSet,
    h: Vec<f32>,
    scratch: StepScratch,
}

impl Net {
    fn new(shape: RecurrentShape, head_gain: f64, rng: &mut impl Rng) -> Self {
        Self {
            params: shape.init(head_gain, rng),
            h: vec![0.0; shape.hidden],
            scratch: shape.scratch(),
            shape,
        }
    }
    fn step(&mut self, x: &[f32], out: &mut [f32]) {
        self.shape
            .step(self.params.values(), x, &mut self.h, &mut self.scratch, out);
    }
    fn set_state(&mut self, state: &[f32]) {
        self.h.copy_from_slice(state);
    }
    fn fold_input_affine(&mut self, scale: &[f64], shift: &[f64]) {
        self.params.fold_input_affine("gru.w_ih", "gru.b_ih", scale, shift);
    }
}

/// `recurrent-ppo`'s actor: GRU → MLP → action logits (head gain 0.01, SPEC §2.1).
#[derive(Clone, Debug)]
pub struct RecurrentActor {
    net: Net,
    tape: RecurrentActorTape<f32>,
}

impl RecurrentActor {
    /// A GRU of `gru` units over `obs_dim` features, then the MLP of widths `hidden`.
    pub fn new(obs_dim: usize, gru: usize, hidden: &[usize], n_actions: usize, rng: &mut impl Rng) -> Self {
        Self {
            net: Net::new(RecurrentShape::new(obs_dim, gru, hidden, n_actions), 0.01, rng),
            tape: RecurrentActorTape::default(),
        }
    }
    pub fn shape(&self) -> &RecurrentShape {
        &self.net.shape
    }
}

impl Actor for RecurrentActor {
    fn params(&self) -> &ParamSet {
        &self.net.params
    }
    fn params_mut(&mut self) -> &mut ParamSet {
        &mut self.net.params
    }
    fn forward(&mut self, obs: &[f32], seq: Option<&Sequences>) -> &[f32] {
        self.net
            .shape
            .log_probs(self.net.params.values(), obs, seq, &mut self.tape)
    }
    fn backward(&mut self, d_log_probs: &[f32], grad: &mut [f32]) {
        let p = self.net.params.values();
        ActorPass::backward(&self.net.shape, p, &mut self.tape, d_log_probs, grad, None);
    }
    fn fold_input_affine(&mut self, scale: &[f64], shift: &[f64]) {
        self.net.fold_input_affine(scale, shift);
    }
    fn probs(&mut self, obs: &[f32], out: &mut [f32]) {
        self.net.step(obs, out);
        softmax_in_place(out);
    }
    fn state(&self) -> &[f32] {
        &self.net.h
    }
    fn set_state(&mut self, state: &[f32]) {
        self.net.set_state(state);
    }
    fn reset_state(&mut self) {
        self.net.h.fill(0.0);
    }
    fn resets_each_episode(&self) -> bool {
        true
    }
}

/// `recurrent-ppo`'s critic: GRU → MLP → the value (head gain 1, SPEC §2.1).
#[derive(Clone, Debug)]
pub struct GruCritic {
    net: Net,
    tape: RecurrentTape<f32>,
    /// The state to restore after [`peek`](Self::peek).
    saved: Vec<f32>,
}

impl GruCritic {
    pub fn new(obs_dim: usize, gru: usize, hidden: &[usize], rng: &mut impl Rng) -> Self {
        Self {
            net: Net::new(RecurrentShape::new(obs_dim, gru, hidden, 1), 1.0, rng),
            tape: RecurrentTape::default(),
            saved: vec![0.0; gru],
        }
    }
    pub fn shape(&self) -> &RecurrentShape {
        &self.net.shape
    }
    pub fn params(&self) -> &ParamSet {
        &self.net.params
    }
    pub fn params_mut(&mut self) -> &mut ParamSet {
        &mut self.net.params
    }
    /// The training pass over the rows of `obs` as the pieces of `seq`: one value per row.
    pub fn forward(&mut self, obs: &[f32], seq: Option<&Sequences>) -> &[f32] {
        self.net
            .shape
            .forward(self.net.params.values(), obs, seq, &mut self.tape)
    }
    /// Backward of the last [`forward`](Self::forward), given the gradient of the values.
    pub fn backward(&mut self, d_values: &[f32], grad: &mut [f32]) {
        self.net
            .shape
            .backward(self.net.params.values(), &mut self.tape, d_values, grad);
    }
    /// The value of `obs`, advancing the state (the rollout's step).
    pub fn value(&mut self, obs: &[f32]) -> f32 {
        let mut v = [0.0];
        self.net.step(obs, &mut v);
        v[0]
    }
    /// The value of `obs` from the current state, which is left as it was (a truncated
    /// episode's final observation, the value a rollout bootstraps from).
    pub fn peek(&mut self, obs: &[f32]) -> f32 {
        self.saved.copy_from_slice(&self.net.h);
        let v = self.value(obs);
        self.net.h.copy_from_slice(&self.saved);
        v
    }
    pub fn state(&self) -> &[f32] {
        &self.net.h
    }
    pub fn set_state(&mut self, state: &[f32]) {
        self.net.set_state(state);
    }
    pub fn reset_state(&mut self) {
        self.net.h.fill(0.0);
    }
    pub fn fold_input_affine(&mut self, scale: &[f64], shift: &[f64]) {
        self.net.fold_input_affine(scale, shift);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The rollout pass, step by step from each piece's start state, gives the training pass's
    /// log-probabilities and values, across pieces.
    #[test]
    fn rollout_equals_training_across_pieces() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let (d, a, h) = (9, 6, 16);
        let mut actor = RecurrentActor::new(d, h, &[32], a, &mut rng);
        let mut critic = GruCritic::new(d, h, &[32], &mut rng);
        // Larger actor-head weights than the 0.01 gain, so the comparison is not near uniform.
        let head = actor.shape().gru_params();
        actor.params_mut().values_mut()[head..]
            .iter_mut()
            .for_each(|w| *w *= 30.0);
        let lengths = vec![5, 1, 7];
        let n: usize = lengths.iter().sum();
        let obs: Vec<f32> = (0..n * d).map(|_| rng.random_range(-1.5..1.5)).collect();
        let h0: Vec<f32> = (0..lengths.len() * h).map(|_| rng.random_range(-0.9..0.9)).collect();
        let seq = Sequences {
            lengths: lengths.clone(),
            h0: h0.clone(),
        };
        let lp = actor.forward(&obs, Some(&seq)).to_vec();
        let v = critic.forward(&obs, Some(&seq)).to_vec();
        let (mut worst, mut row) = (0.0f32, 0);
        let mut probs = vec![0.0; a];
        for (c, &len) in lengths.iter().enumerate() {
            actor.set_state(&h0[c * h..(c + 1) * h]);
            critic.set_state(&h0[c * h..(c + 1) * h]);
            for t in row..row + len {
                let x = &obs[t * d..(t + 1) * d];
                let before = critic.state().to_vec();
                let peeked = critic.peek(x);
                assert_eq!(critic.state(), before.as_slice(), "peek leaves the state");
                let value = critic.value(x);
                assert_eq!(peeked.to_bits(), value.to_bits());
                worst = worst.max((value - v[t]).abs());
                actor.probs(x, &mut probs);
                for (i, p) in probs.iter().enumerate() {
                    worst = worst.max((p.ln() - lp[t * a + i]).abs());
                }
            }
            row += len;
        }
        assert!(worst < 2e-5, "rollout and training differ by {worst}");
        let spread = lp.iter().fold(0.0f32, |m, l| m.max((l + (a as f32).ln()).abs()));
        assert!(spread > 0.05, "too close to uniform to mean much: {spread}");
    }

    #[test]
    fn the_state_is_per_episode_and_resets_to_zero() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut actor = RecurrentActor::new(4, 8, &[8], 3, &mut rng);
        assert!(actor.resets_each_episode());
        let mut p = [0.0; 3];
        actor.probs(&[1.0, -1.0, 0.5, 2.0], &mut p);
        assert!(actor.state().iter().any(|&x| x != 0.0), "a step moves the state");
        actor.reset_state();
        assert!(actor.state().iter().all(|&x| x == 0.0));
        assert_eq!(actor.params().len(), 3 * 8 * (4 + 8 + 2) + (8 * 8 + 8) + (3 * 8 + 3));
    }
}
