//! The derivation graph's computation (SPEC §2.2) on a flat parameter vector, generic over the
//! scalar type: the training pass over a minibatch with its hand-written backward pass, and
//! the per-observation chain that the rollout shares with it.
//!
//! Layout of the parameters: the cells (see [`Cells`]), `then.weight` `[K·A, D]`, `then.bias`
//! `[1, K·A]`, `else.weight` `[E·A, D]`, `else.bias` `[1, E·A]`, then `arch.logits` `[E−1, 2]`
//! for a search graph. Everything before `arch.logits` is the cells group φ, the rest W.

use super::cells::{Cells, CellsTape};
use super::{BETA, ProgramShape};
use crate::nn::{Float, affine, affine_backward, log_softmax, log_softmax_backward};
use crate::policy::{ActorPass, Sequences};

/// Sizes and parameter offsets of a derivation graph (or of one extracted program).
#[derive(Clone, Debug, PartialEq)]
pub struct Graph {
    pub cells: Cells,
    /// Program depths present, ascending.
    pub depths: Vec<usize>,
    /// Observation features, actions.
    pub d: usize,
    pub a: usize,
    then_w: usize,
    else_w: usize,
    /// Offset of `arch.logits` (the start of group W), or the parameter count without it.
    arch: usize,
    len: usize,
}

/// What the graph's training pass keeps, and its backward scratch; reused between minibatches.
#[derive(Clone, Debug, Default)]
pub struct GraphTape<F> {
    n: usize,
    /// The chunk lengths of the minibatch (one chunk of all rows without a `Sequences`).
    lengths: Vec<usize>,
    obs: Vec<F>,
    cells: CellsTape<F>,
    /// Then-leaf logits `[N, K·A]`, else-leaf logits `[N, E·A]`.
    then: Vec<F>,
    els: Vec<F>,
    /// Per row: `reach` after 0…K conditions `[K+1]`, each depth's log π and π `[E·A]`, the
    /// posterior weight of each depth per action `[E·A]` (search graph only), and log π `[A]`.
    reach: Vec<F>,
    lpd: Vec<F>,
    pd: Vec<F>,
    post: Vec<F>,
    out: Vec<F>,
    /// log v and v `[E]`, and the stop/continue log-softmax and softmax `[E−1, 2]`.
    log_v: Vec<F>,
    v: Vec<F>,
    lsm: Vec<F>,
    sm: Vec<F>,
    d_then: Vec<F>,
    d_els: Vec<F>,
    d_b: Vec<F>,
}

/// One row's inputs to the chain: condition values, then-leaf and else-leaf logits.
#[derive(Clone, Copy)]
struct Row<'a, F> {
    b: &'a [F],
    then: &'a [F],
    els: &'a [F],
}

impl Graph {
    /// The layout that [`ProgramActor::new`](super::ProgramActor::new) builds.
    pub fn new(cells: Cells, shape: &ProgramShape, d: usize, a: usize) -> Self {
        let (k, e) = (cells.k, shape.depths.len());
        let then_w = cells.n_params();
        let else_w = then_w + k * a * (d + 1);
        let arch = else_w + e * a * (d + 1);
        let len = arch + if e > 1 { 2 * (e - 1) } else { 0 };
        assert!(shape.depths.windows(2).all(|w| w[0] < w[1]), "depths ascending");
        Self {
            cells,
            depths: shape.depths.clone(),
            d,
            a,
            then_w,
            else_w,
            arch,
            len,
        }
    }
    pub fn k(&self) -> usize {
        self.cells.k
    }
    pub fn e(&self) -> usize {
        self.depths.len()
    }
    pub fn has_arch(&self) -> bool {
        self.len > self.arch
    }
    /// The cells group φ and the architecture group W (empty once extracted).
    pub fn groups(&self) -> [std::ops::Range<usize>; 2] {
        [0..self.arch, self.arch..self.len]
    }
    fn then_b(&self) -> usize {
        self.then_w + self.k() * self.a * self.d
    }
    fn else_b(&self) -> usize {
        self.else_w + self.e() * self.a * self.d
    }

    /// log vᵈ for each depth from the stop/continue logits (stop/continue log-softmax per
    /// depth, the last depth taking the remaining mass); `lsm` and `sm` (`[2·E]`) get the
    /// log-softmaxes and softmaxes.
    pub fn log_v<F: Float>(&self, p: &[F], log_v: &mut [F], lsm: &mut [F], sm: &mut [F]) {
        let e = self.e();
        if !self.has_arch() {
            log_v[0] = F::ZERO;
            return;
        }
        let mut acc = F::ZERO; // log Π continue so far
        for j in 0..e - 1 {
            let logits = &p[self.arch + 2 * j..self.arch + 2 * j + 2];
            log_softmax(logits, &mut lsm[2 * j..2 * j + 2], &mut sm[2 * j..2 * j + 2]);
            log_v[j] = acc + lsm[2 * j];
            acc += lsm[2 * j + 1];
        }
        log_v[e - 1] = acc;
    }

    /// One row's log-probabilities: walk the chain (`reach` = Π_{j<i}(1 − B_j), mixed =
    /// Σ_{j<i} B_j·reach_j·C_j), each depth's log-softmax into `lpd` (and softmax into `pd`),
    /// then with `mix` = (log v, v) the mixture log Σ_d vᵈ πᵈ and the posterior weights
    /// vᵈπᵈ / Σ_d vᵈπᵈ into `post`.
    #[allow(clippy::too_many_arguments)]
    fn chain<F: Float>(
        &self,
        row: Row<F>,
        mix: Option<(&[F], &[F])>,
        reach: &mut [F],
        lpd: &mut [F],
        pd: &mut [F],
        post: &mut [F],
        out: &mut [F],
    ) {
        let a = self.a;
        let mut mixed = [F::ZERO; MAX_ACTIONS];
        let mut logits = [F::ZERO; MAX_ACTIONS];
        reach[0] = F::ONE;
        let mut next = 0;
        let beta = F::from_f32(BETA);
        for (pos, &depth) in self.depths.iter().enumerate() {
            while next < depth - 1 {
                let w = reach[next] * row.b[next];
                for (m, &c) in mixed[..a].iter_mut().zip(&row.then[next * a..(next + 1) * a]) {
                    *m += c * w;
                }
                reach[next + 1] = reach[next] * (F::ONE - row.b[next]);
                next += 1;
            }
            for ((l, &m), &c) in logits[..a]
                .iter_mut()
                .zip(&mixed[..a])
                .zip(&row.els[pos * a..(pos + 1) * a])
            {
                *l = (m + c * reach[next]) / beta;
            }
            let at = pos * a..(pos + 1) * a;
            log_softmax(&logits[..a], &mut lpd[at.clone()], &mut pd[at]);
        }
        let Some((log_v, v)) = mix else {
            out.copy_from_slice(&lpd[..a]);
            return;
        };
        let e = self.e();
        for j in 0..a {
            // Σ_d vᵈ πᵈ(a) in probability space (no exponential), unless it underflows: then
            // logsumexp_d (log vᵈ + log πᵈ(a)). Both give the same value to rounding.
            let mut sum = F::ZERO;
            for pos in 0..e {
                let w = v[pos] * pd[pos * a + j];
                post[pos * a + j] = w;
                sum += w;
            }
            if sum > F::from_f64(1e-30) {
                out[j] = sum.ln();
            } else {
                let joint = |pos: usize| log_v[pos] + lpd[pos * a + j];
                let max = (0..e).map(joint).fold(F::NEG_INFINITY, F::max);
                sum = F::ZERO;
                for pos in 0..e {
                    let w = (joint(pos) - max).exp();
                    post[pos * a + j] = w;
                    sum += w;
                }
                out[j] = max + sum.ln();
            }
            let inv = F::ONE / sum;
            for pos in 0..e {
                post[pos * a + j] *= inv;
            }
        }
    }

    /// Backward of [`chain`](Self::chain) for one row: gradients of its condition values,
    /// leaf logits and log v, given the gradient `d_out` of its log-probabilities.
    #[allow(clippy::too_many_arguments)]
    fn chain_backward<F: Float>(
        &self,
        row: Row<F>,
        reach: &[F],
        pd: &[F],
        post: Option<&[F]>,
        d_out: &[F],
        d_b: &mut [F],
        d_then: &mut [F],
        d_els: &mut [F],
        d_log_v: &mut [F],
    ) {
        let a = self.a;
        let beta = F::from_f32(BETA);
        // Gradients of the running mixed logits and reach, walking the chain backwards.
        let mut dm = [F::ZERO; MAX_ACTIONS];
        let mut dr = F::ZERO;
        let mut d_lpd = [F::ZERO; MAX_ACTIONS];
        let mut d_logits = [F::ZERO; MAX_ACTIONS];
        let mut next = self.k();
        for (pos, &depth) in self.depths.iter().enumerate().rev() {
            while next > depth - 1 {
                next -= 1;
                condition_backward(next, a, row, reach, &dm, &mut dr, d_b, d_then);
            }
            match post {
                Some(post) => {
                    for j in 0..a {
                        d_lpd[j] = d_out[j] * post[pos * a + j];
                    }
                    d_log_v[pos] += d_lpd[..a].iter().copied().sum();
                }
                None => d_lpd[..a].copy_from_slice(d_out),
            }
            log_softmax_backward(&pd[pos * a..(pos + 1) * a], &d_lpd[..a], &mut d_logits[..a]);
            let els = &row.els[pos * a..(pos + 1) * a];
            for j in 0..a {
                let g = d_logits[j] / beta;
                d_els[pos * a + j] = g * reach[next];
                dr += g * els[j];
                dm[j] += g;
            }
        }
        while next > 0 {
            next -= 1;
            condition_backward(next, a, row, reach, &dm, &mut dr, d_b, d_then);
        }
    }

    /// Backward of [`log_v`](Self::log_v): add to the gradient of the stop/continue logits.
    fn log_v_backward<F: Float>(&self, sm: &[F], d_log_v: &[F], grad: &mut [F]) {
        let e = self.e();
        let mut later = F::ZERO; // Σ of d log v over the depths deeper than j
        for j in (0..e - 1).rev() {
            later += d_log_v[j + 1];
            let d = [d_log_v[j], later];
            let at = self.arch + 2 * j;
            let mut g = [F::ZERO; 2];
            log_softmax_backward(&sm[2 * j..2 * j + 2], &d, &mut g);
            grad[at] += g[0];
            grad[at + 1] += g[1];
        }
    }

    /// The rollout pass's chain for one observation, given its condition values `b`, leaf
    /// logits and `v` = (log v, v): log-probabilities into `out` (`scratch` holds
    /// [`rollout_scratch`](Self::rollout_scratch) values).
    #[allow(clippy::too_many_arguments)]
    pub fn row_log_probs(
        &self,
        b: &[f32],
        then: &[f32],
        els: &[f32],
        v: (&[f32], &[f32]),
        scratch: &mut [f32],
        out: &mut [f32],
    ) {
        let (k, e, a) = (self.k(), self.e(), self.a);
        let (reach, rest) = scratch.split_at_mut(k + 1);
        let (lpd, rest) = rest.split_at_mut(e * a);
        let (pd, post) = rest.split_at_mut(e * a);
        let mix = self.has_arch().then_some(v);
        self.chain(Row { b, then, els }, mix, reach, lpd, pd, &mut post[..e * a], out);
    }
    /// Length of [`row_log_probs`](Self::row_log_probs)'s scratch.
    pub fn rollout_scratch(&self) -> usize {
        self.k() + 1 + 3 * self.e() * self.a
    }
    /// Offsets of the then- and else-leaf weights and biases.
    pub fn leaves(&self) -> [usize; 4] {
        [self.then_w, self.then_b(), self.else_w, self.else_b()]
    }
}

/// Largest number of actions the chain handles (stack arrays, no allocation per row).
pub const MAX_ACTIONS: usize = 32;

/// Backward of condition i's step: reach_{i+1} = reach_i(1 − B_i), mixed += reach_i·B_i·C_i;
/// `dm`, `dr` hold the gradients after it and `dr` leaves holding the one before it.
#[allow(clippy::too_many_arguments)]
#[inline]
fn condition_backward<F: Float>(
    i: usize,
    a: usize,
    row: Row<F>,
    reach: &[F],
    dm: &[F],
    dr: &mut F,
    d_b: &mut [F],
    d_then: &mut [F],
) {
    let (b, r) = (row.b[i], reach[i]);
    let w = r * b;
    let c = &row.then[i * a..(i + 1) * a];
    let mut s = F::ZERO; // Σ_a dm·C_i
    for j in 0..a {
        d_then[i * a + j] = dm[j] * w;
        s += dm[j] * c[j];
    }
    d_b[i] = r * s - *dr * r;
    *dr = *dr * (F::ONE - b) + b * s;
}

fn sized<F: Float>(v: &mut Vec<F>, len: usize) -> &mut [F] {
    v.resize(len, F::ZERO);
    v
}

impl ActorPass for Graph {
    type Tape<F: Float> = GraphTape<F>;

    fn n_params(&self) -> usize {
        self.len
    }

    fn log_probs<'t, F: Float>(
        &self,
        p: &[F],
        obs: &[F],
        seq: Option<&Sequences>,
        tape: &'t mut GraphTape<F>,
    ) -> &'t [F] {
        assert_eq!(p.len(), self.len, "parameter vector of the wrong length");
        assert!(self.a <= MAX_ACTIONS, "at most {MAX_ACTIONS} actions");
        let (k, e, a, d) = (self.k(), self.e(), self.a, self.d);
        let n = obs.len() / d;
        tape.n = n;
        tape.lengths.clear();
        match seq {
            Some(s) => tape.lengths.extend_from_slice(&s.lengths),
            None => tape.lengths.push(n),
        }
        sized(&mut tape.obs, n * d).copy_from_slice(&obs[..n * d]);
        self.cells.forward(p, obs, n, seq, &mut tape.cells);
        let [tw, tb, ew, eb] = self.leaves();
        affine(obs, n, &p[tw..tb], &p[tb..ew], sized(&mut tape.then, n * k * a));
        affine(obs, n, &p[ew..eb], &p[eb..self.arch], sized(&mut tape.els, n * e * a));
        sized(&mut tape.log_v, e);
        sized(&mut tape.lsm, 2 * e);
        sized(&mut tape.sm, 2 * e);
        self.log_v(p, &mut tape.log_v, &mut tape.lsm, &mut tape.sm);
        tape.v.clear();
        tape.v.extend(tape.log_v.iter().map(|l| l.exp()));
        sized(&mut tape.reach, n * (k + 1));
        sized(&mut tape.lpd, n * e * a);
        sized(&mut tape.pd, n * e * a);
        sized(&mut tape.post, n * e * a);
        sized(&mut tape.out, n * a);
        let mix = self.has_arch().then_some((&tape.log_v[..], &tape.v[..]));
        for t in 0..n {
            let row = Row {
                b: &tape.cells.b[t * k..(t + 1) * k],
                then: &tape.then[t * k * a..(t + 1) * k * a],
                els: &tape.els[t * e * a..(t + 1) * e * a],
            };
            self.chain(
                row,
                mix,
                &mut tape.reach[t * (k + 1)..(t + 1) * (k + 1)],
                &mut tape.lpd[t * e * a..(t + 1) * e * a],
                &mut tape.pd[t * e * a..(t + 1) * e * a],
                &mut tape.post[t * e * a..(t + 1) * e * a],
                &mut tape.out[t * a..(t + 1) * a],
            );
        }
        &tape.out
    }

    fn backward<F: Float>(&self, p: &[F], tape: &mut GraphTape<F>, d_out: &[F], grad: &mut [F], group: Option<usize>) {
        assert_eq!(grad.len(), self.len, "gradient vector of the wrong length");
        let (k, e, a, n) = (self.k(), self.e(), self.a, tape.n);
        grad.fill(F::ZERO);
        let mut d_log_v = [F::ZERO; MAX_DEPTHS];
        assert!(e <= MAX_DEPTHS, "at most {MAX_DEPTHS} depths");
        sized(&mut tape.d_b, n * k);
        sized(&mut tape.d_then, n * k * a);
        sized(&mut tape.d_els, n * e * a);
        for t in 0..n {
            let row = Row {
                b: &tape.cells.b[t * k..(t + 1) * k],
                then: &tape.then[t * k * a..(t + 1) * k * a],
                els: &tape.els[t * e * a..(t + 1) * e * a],
            };
            self.chain_backward(
                row,
                &tape.reach[t * (k + 1)..(t + 1) * (k + 1)],
                &tape.pd[t * e * a..(t + 1) * e * a],
                self.has_arch().then(|| &tape.post[t * e * a..(t + 1) * e * a]),
                &d_out[t * a..(t + 1) * a],
                &mut tape.d_b[t * k..(t + 1) * k],
                &mut tape.d_then[t * k * a..(t + 1) * k * a],
                &mut tape.d_els[t * e * a..(t + 1) * e * a],
                &mut d_log_v[..e],
            );
        }
        if self.has_arch() && group != Some(0) {
            self.log_v_backward(&tape.sm, &d_log_v[..e], grad);
        }
        if group == Some(1) {
            return;
        }
        let [tw, tb, ew, eb] = self.leaves();
        let (then_g, else_g) = grad[tw..self.arch].split_at_mut(ew - tw);
        let (dtw, dtb) = then_g.split_at_mut(tb - tw);
        affine_backward(&tape.obs, n, &p[tw..tb], &tape.d_then, dtw, dtb, None);
        let (dew, deb) = else_g.split_at_mut(eb - ew);
        affine_backward(&tape.obs, n, &p[ew..eb], &tape.d_els, dew, deb, None);
        self.cells
            .backward(p, &tape.obs, n, &tape.lengths, &mut tape.cells, &tape.d_b, grad);
    }
}

/// Most depths a graph has (stack arrays in the backward pass).
pub const MAX_DEPTHS: usize = 16;
