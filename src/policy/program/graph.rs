//! The derivation graph's computation (SPEC §2.2) on a flat parameter vector, generic over the
//! scalar type: the training pass over a minibatch with its hand-written backward pass, and
//! the per-observation chain that the rollout shares with it.
//!
//! Layout of the parameters: the cells (see [`Cells`]), `then.weight` `[K·A, D]`, `then.bias`
//! `[1, K·A]`, `else.weight` `[E·A, D]`, `else.bias` `[1, E·A]`, then `arch.logits` `[E−1, 2]`
//! for a search graph. Everything before `arch.logits` is the cells group φ, the rest W.
//! Move-shared leaves (`program.leaf = shared`) hold `then.shared` `[K, F]` and `else.shared`
//! `[E, F]` instead of the four leaf tensors: the passes expand them into the standard layout
//! ([`MoveFeatures::expand`]) and project the leaves' gradient back.

use super::cells::{Cells, CellsTape};
use super::shared::{LeafKind, MoveFeatures};
use super::{BETA, ProgramShape};
use crate::nn::{
    Float, affine, affine_backward, log_softmax, log_softmax_backward, log_softmax_backward_lanes, log_softmax_lanes,
};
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
    /// Move-shared leaves: how their weights expand into the standard layout.
    pub shared: Option<MoveFeatures>,
    /// Offset of `arch.logits` (the start of group W), or the parameter count without it.
    arch: usize,
    len: usize,
    /// How crisp the conditions are, h ∈ [0, 1]: the chain reads B + h·(B̂ − B), where B̂ is 1
    /// if the condition holds (B > 0.5) and 0 if not, in the training pass as in the rollout,
    /// and passes its gradient to the soft B unchanged (straight through, Bengio et al. 2013).
    /// 0: the paper's soft chain; 1: the crisp program, as it prints.
    pub hardness: f32,
}

/// What the graph's training pass keeps, and its backward scratch; reused between minibatches.
#[derive(Clone, Debug, Default)]
pub struct GraphTape<F> {
    n: usize,
    /// The chunk lengths of the minibatch (one chunk of all rows without a `Sequences`).
    lengths: Vec<usize>,
    obs: Vec<F>,
    cells: CellsTape<F>,
    /// Move-shared leaves expanded into the standard layout, and that layout's gradient.
    leaf: Vec<F>,
    d_leaf: Vec<F>,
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
    /// The chain's inputs, its output and their gradients, lane-interleaved per block (see
    /// [`blocks`]): what [`Graph::chain`] reads and writes; `reach`, `lpd`, `pd` and `post` are
    /// kept in that layout too.
    lanes: [Vec<F>; 4],
    d_lanes: [Vec<F>; 4],
    /// Each depth's log π and π `[rows, E·A]` of every row of a rollout buffer, kept by
    /// [`Graph::precompute_depths`] while the cells are frozen.
    frozen_lpd: Vec<F>,
    frozen_pd: Vec<F>,
    /// Whether the last forward was [`Graph::log_probs_frozen`] (whose tape only W's backward
    /// can use).
    frozen_forward: bool,
}

/// A block of rows' inputs to the chain: condition values `[K]`, then-leaf logits `[K·A]` and
/// else-leaf logits `[E·A]` per row, lane-interleaved (entry i of row l at `i·L + l`; one row
/// alone is just its values).
#[derive(Clone, Copy)]
struct Row<'a, F> {
    b: &'a [F],
    then: &'a [F],
    els: &'a [F],
}

/// The gradients of a [`Row`], in the same layout.
struct RowGrad<'a, F> {
    b: &'a mut [F],
    then: &'a mut [F],
    els: &'a mut [F],
}

impl Graph {
    /// The layout that [`ProgramActor::new`](super::ProgramActor::new) builds.
    pub fn new(cells: Cells, shape: &ProgramShape, d: usize, a: usize) -> Self {
        let (k, e) = (cells.k, shape.depths.len());
        let shared = match shape.leaf {
            LeafKind::Standard => None,
            LeafKind::Shared => Some(
                MoveFeatures::for_sizes(d, a)
                    .unwrap_or_else(|| panic!("move-shared leaves are for Hanoi, not {d} features and {a} actions")),
            ),
        };
        // Parameters per leaf.
        let per_leaf = shared.as_ref().map_or(a * (d + 1), MoveFeatures::n_features);
        let then_w = cells.n_params();
        let else_w = then_w + k * per_leaf;
        let arch = else_w + e * per_leaf;
        let len = arch + if e > 1 { 2 * (e - 1) } else { 0 };
        assert!(shape.depths.windows(2).all(|w| w[0] < w[1]), "depths ascending");
        Self {
            cells,
            depths: shape.depths.clone(),
            d,
            a,
            then_w,
            else_w,
            shared,
            arch,
            len,
            hardness: 0.0,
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

    /// [`log_v`](Self::log_v) into the tape, with v = exp(log v).
    fn tape_log_v<F: Float>(&self, p: &[F], tape: &mut GraphTape<F>) {
        let e = self.e();
        sized(&mut tape.log_v, e);
        sized(&mut tape.lsm, 2 * e);
        sized(&mut tape.sm, 2 * e);
        self.log_v(p, &mut tape.log_v, &mut tape.lsm, &mut tape.sm);
        tape.v.clear();
        tape.v.extend(tape.log_v.iter().map(|l| l.exp()));
    }

    /// The log-probabilities of a block of `L` rows, lane-interleaved (see [`Row`]): walk the
    /// chain (`reach` = Π_{j<i}(1 − B_j), mixed = Σ_{j<i} B_j·reach_j·C_j), each depth's
    /// log-softmax into `lpd` (and softmax into `pd`), then with `mix` = (log v, v) the mixture
    /// log Σ_d vᵈ πᵈ and the posterior weights vᵈπᵈ / Σ_d vᵈπᵈ into `post`.
    ///
    /// Every row gets the same operations in the same order whatever `L`, so a block of 8 rows
    /// equals 8 one-row calls bit for bit; the compiler vectorises across the rows (the chain and
    /// its backward were a third of a linear-graph update as scalar code, profiled).
    #[allow(clippy::too_many_arguments)]
    fn chain<F: Float, const L: usize>(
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
        let mut mixed = [[F::ZERO; L]; MAX_ACTIONS];
        let mut logits = [[F::ZERO; L]; MAX_ACTIONS];
        reach[..L].fill(F::ONE);
        let mut next = 0;
        let beta = F::from_f32(BETA);
        for (pos, &depth) in self.depths.iter().enumerate() {
            while next < depth - 1 {
                let (r, b) = (lanes::<F, L>(reach, next), lanes::<F, L>(row.b, next));
                let w: [F; L] = std::array::from_fn(|l| r[l] * b[l]);
                for (j, m) in mixed[..a].iter_mut().enumerate() {
                    let c = lanes::<F, L>(row.then, next * a + j);
                    for l in 0..L {
                        m[l] += c[l] * w[l];
                    }
                }
                for l in 0..L {
                    reach[(next + 1) * L + l] = r[l] * (F::ONE - b[l]);
                }
                next += 1;
            }
            let r = lanes::<F, L>(reach, next);
            for (j, (lg, m)) in logits[..a].iter_mut().zip(&mixed[..a]).enumerate() {
                let c = lanes::<F, L>(row.els, pos * a + j);
                for l in 0..L {
                    lg[l] = (m[l] + c[l] * r[l]) / beta;
                }
            }
            let at = pos * a * L..(pos + 1) * a * L;
            log_softmax_lanes::<F, L>(logits[..a].as_flattened(), &mut lpd[at.clone()], &mut pd[at]);
        }
        match mix {
            Some(mix) => self.mix::<F, L>(mix, lpd, pd, post, out),
            None => out.copy_from_slice(&lpd[..a * L]),
        }
    }

    /// The end of [`chain`](Self::chain) for a search graph, on a block of `L` rows: from each
    /// depth's log π and π (`lpd`, `pd`) and `mix` = (log v, v), the mixture log Σ_d vᵈ πᵈ
    /// into `out` and the posterior weights vᵈπᵈ / Σ_d vᵈπᵈ into `post`.
    fn mix<F: Float, const L: usize>(
        &self,
        (log_v, v): (&[F], &[F]),
        lpd: &[F],
        pd: &[F],
        post: &mut [F],
        out: &mut [F],
    ) {
        let (e, a) = (self.e(), self.a);
        for j in 0..a {
            // Σ_d vᵈ πᵈ(a) in probability space (no exponential), unless it underflows: then
            // logsumexp_d (log vᵈ + log πᵈ(a)). Both give the same value to rounding.
            let mut sum = [F::ZERO; L];
            for pos in 0..e {
                let p = lanes::<F, L>(pd, pos * a + j);
                for l in 0..L {
                    let w = v[pos] * p[l];
                    post[(pos * a + j) * L + l] = w;
                    sum[l] += w;
                }
            }
            for l in 0..L {
                if sum[l] > F::from_f64(1e-30) {
                    out[j * L + l] = sum[l].ln();
                    continue;
                }
                let joint = |pos: usize| log_v[pos] + lpd[(pos * a + j) * L + l];
                let max = (0..e).map(joint).fold(F::NEG_INFINITY, F::max);
                sum[l] = F::ZERO;
                for pos in 0..e {
                    let w = (joint(pos) - max).exp();
                    post[(pos * a + j) * L + l] = w;
                    sum[l] += w;
                }
                out[j * L + l] = max + sum[l].ln();
            }
            let inv: [F; L] = std::array::from_fn(|l| F::ONE / sum[l]);
            for pos in 0..e {
                for l in 0..L {
                    post[(pos * a + j) * L + l] *= inv[l];
                }
            }
        }
    }

    /// Backward of [`chain`](Self::chain) for a block of rows: gradients of their condition
    /// values, leaf logits and log v, given the gradient `d_out` of their log-probabilities
    /// (all lane-interleaved; `d_log_v` gets the rows' terms in row order).
    #[allow(clippy::too_many_arguments)]
    fn chain_backward<F: Float, const L: usize>(
        &self,
        row: Row<F>,
        reach: &[F],
        pd: &[F],
        post: Option<&[F]>,
        d_out: &[F],
        d: RowGrad<F>,
        d_log_v: &mut [F],
    ) {
        let a = self.a;
        let beta = F::from_f32(BETA);
        // Gradients of the running mixed logits and reach, walking the chain backwards.
        let mut dm = [[F::ZERO; L]; MAX_ACTIONS];
        let mut dr = [F::ZERO; L];
        let mut d_lpd = [[F::ZERO; L]; MAX_ACTIONS];
        let mut d_logits = [[F::ZERO; L]; MAX_ACTIONS];
        let mut next = self.k();
        let RowGrad {
            b: d_b,
            then: d_then,
            els: d_els,
        } = d;
        for (pos, &depth) in self.depths.iter().enumerate().rev() {
            while next > depth - 1 {
                next -= 1;
                condition_backward::<F, L>(next, a, row, reach, &dm, &mut dr, d_b, d_then);
            }
            match post {
                Some(post) => {
                    // −0 is the identity of addition (and where Rust's float `Sum` starts).
                    let mut total = [-F::ZERO; L];
                    for (j, g) in d_lpd[..a].iter_mut().enumerate() {
                        for l in 0..L {
                            g[l] = d_out[j * L + l] * post[(pos * a + j) * L + l];
                            total[l] += g[l];
                        }
                    }
                    for t in total {
                        d_log_v[pos] += t;
                    }
                }
                None => d_lpd[..a].as_flattened_mut().copy_from_slice(d_out),
            }
            let at = pos * a * L..(pos + 1) * a * L;
            log_softmax_backward_lanes::<F, L>(&pd[at], d_lpd[..a].as_flattened(), d_logits[..a].as_flattened_mut());
            let r = lanes::<F, L>(reach, next);
            for (j, (dl, m)) in d_logits[..a].iter().zip(&mut dm[..a]).enumerate() {
                let c = lanes::<F, L>(row.els, pos * a + j);
                for l in 0..L {
                    let g = dl[l] / beta;
                    d_els[(pos * a + j) * L + l] = g * r[l];
                    dr[l] += g * c[l];
                    m[l] += g;
                }
            }
        }
        while next > 0 {
            next -= 1;
            condition_backward::<F, L>(next, a, row, reach, &dm, &mut dr, d_b, d_then);
        }
    }

    /// Keep each depth's log π and π of every row of `obs` (a whole rollout buffer, its chunks
    /// as `seq` describes), computed as [`log_probs`](ActorPass::log_probs) computes them: while
    /// the cells are frozen (W's half of the bilevel pair) they are the same in every epoch, so
    /// [`log_probs_frozen`](Self::log_probs_frozen) only mixes them with the current W. (The
    /// cells and leaves were about half of a search graph's forward; the GRU's replay of its
    /// chunks the larger part.)
    pub fn precompute_depths<F: Float>(&self, p: &[F], obs: &[F], seq: Option<&Sequences>, tape: &mut GraphTape<F>) {
        self.log_probs(p, obs, seq, tape);
        let (n, ea) = (tape.n, self.e() * self.a);
        sized(&mut tape.frozen_lpd, n * ea);
        sized(&mut tape.frozen_pd, n * ea);
        for (t0, len) in blocks(n) {
            let at = t0 * ea..(t0 + len) * ea;
            from_lanes(&tape.lpd[at.clone()], ea, t0, len, &mut tape.frozen_lpd);
            from_lanes(&tape.pd[at], ea, t0, len, &mut tape.frozen_pd);
        }
        tape.frozen_forward = false;
    }

    /// The log-probabilities `[rows, A]` of the buffer rows `rows` (in this order) from what
    /// [`precompute_depths`](Self::precompute_depths) kept and the current W: bit for bit what
    /// [`log_probs`](ActorPass::log_probs) gives on those rows' observations with the same cells
    /// (every row's chain is the same arithmetic whatever block it is in), for the W-only
    /// backward.
    pub fn log_probs_frozen<'t, F: Float>(&self, p: &[F], rows: &[usize], tape: &'t mut GraphTape<F>) -> &'t [F] {
        assert!(self.has_arch(), "only a search graph has a W to train alone");
        let (e, a, n) = (self.e(), self.a, rows.len());
        let ea = e * a;
        tape.n = n;
        tape.frozen_forward = true;
        self.tape_log_v(p, tape);
        sized(&mut tape.lpd, n * ea);
        sized(&mut tape.pd, n * ea);
        sized(&mut tape.post, n * ea);
        sized(&mut tape.out, n * a);
        sized(&mut tape.lanes[3], n * a);
        let mix = (&tape.log_v[..], &tape.v[..]);
        for (t0, len) in blocks(n) {
            let at = t0 * ea..(t0 + len) * ea;
            for (l, &r) in rows[t0..t0 + len].iter().enumerate() {
                assert!((r + 1) * ea <= tape.frozen_pd.len(), "row {r} was not precomputed");
                for i in 0..ea {
                    tape.lpd[at.start + i * len + l] = tape.frozen_lpd[r * ea + i];
                    tape.pd[at.start + i * len + l] = tape.frozen_pd[r * ea + i];
                }
            }
            let (lpd, pd, post) = (&tape.lpd[at.clone()], &tape.pd[at.clone()], &mut tape.post[at]);
            let out = &mut tape.lanes[3][t0 * a..(t0 + len) * a];
            if len == LANES {
                self.mix::<F, LANES>(mix, lpd, pd, post, out);
            } else {
                self.mix::<F, 1>(mix, lpd, pd, post, out);
            }
            from_lanes(out, a, t0, len, &mut tape.out);
        }
        &tape.out
    }

    /// The rows' terms of d log v, Σ_a d_out · posterior, summed exactly as
    /// [`chain_backward`](Self::chain_backward) sums them (per block, each lane's total over the
    /// actions from −0, then the lanes in order), so the W-only backward is bit for bit the full
    /// one's (about half a linear graph's backward, measured, is the chain that W does not need).
    fn log_v_terms<F: Float>(&self, tape: &GraphTape<F>, d_out: &[F], d_log_v: &mut [F]) {
        let (e, a) = (self.e(), self.a);
        for (t0, len) in blocks(tape.n) {
            for pos in (0..e).rev() {
                for l in 0..len {
                    let mut total = -F::ZERO;
                    for j in 0..a {
                        total += d_out[(t0 + l) * a + j] * tape.post[(t0 * e * a) + (pos * a + j) * len + l];
                    }
                    d_log_v[pos] += total;
                }
            }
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
        self.chain::<f32, 1>(Row { b, then, els }, mix, reach, lpd, pd, &mut post[..e * a], out);
    }
    /// Length of [`row_log_probs`](Self::row_log_probs)'s scratch.
    pub fn rollout_scratch(&self) -> usize {
        self.k() + 1 + 3 * self.e() * self.a
    }
    /// Per-row widths of the chain's lane-interleaved inputs (condition values, then- and
    /// else-leaf logits) and output ([`GraphTape::lanes`]).
    fn lane_widths(&self) -> [usize; 4] {
        let (k, e, a) = (self.k(), self.e(), self.a);
        [k, k * a, e * a, a]
    }
    /// Offsets of the then- and else-leaf weights and biases (standard leaves; shared leaves'
    /// are those of [`expand_leaves`](Self::expand_leaves)'s buffer).
    pub fn leaves(&self) -> [usize; 4] {
        match self.shared {
            None => [self.then_w, self.then_b(), self.else_w, self.else_b()],
            Some(_) => {
                let (k, e, a, d) = (self.k(), self.e(), self.a, self.d);
                [0, k * a * d, k * a * (d + 1), k * a * (d + 1) + e * a * d]
            }
        }
    }
    /// Move-shared leaves: write them into `buf` in the standard layout (then weights, then
    /// biases, else weights, else biases); nothing for standard leaves, which are `p`'s own.
    pub fn expand_leaves<F: Float>(&self, p: &[F], buf: &mut Vec<F>) {
        let Some(mf) = &self.shared else { return };
        let (k, e, a, d) = (self.k(), self.e(), self.a, self.d);
        let buf = sized(buf, (k + e) * a * (d + 1));
        let (then, els) = buf.split_at_mut(k * a * (d + 1));
        let (tw, tb) = then.split_at_mut(k * a * d);
        let (ew, eb) = els.split_at_mut(e * a * d);
        mf.expand(&p[self.then_w..self.else_w], tw, tb);
        mf.expand(&p[self.else_w..self.arch], ew, eb);
    }
    /// The leaves' weights and biases in the standard layout: `p`'s own, or the shared
    /// leaves expanded in `buf` by [`expand_leaves`](Self::expand_leaves).
    pub fn leaf_slices<'a, F: Float>(&self, p: &'a [F], buf: &'a [F]) -> [&'a [F]; 4] {
        let [tw, tb, ew, eb] = self.leaves();
        let (src, end) = match self.shared {
            None => (p, self.arch),
            Some(_) => (buf, buf.len()),
        };
        [&src[tw..tb], &src[tb..ew], &src[ew..eb], &src[eb..end]]
    }
}

impl Graph {
    /// The condition values B `[N, K]` of the last training pass on `tape`.
    pub fn conditions_of<F: Float>(tape: &GraphTape<F>) -> &[F] {
        &tape.cells.b
    }

    /// After a training pass on `tape` (an extracted program): add to `grad` the gradient of
    /// Σ over its rows of Σ ½·max(0, want − |zᵢ|)² over the conditions the crisp program reads
    /// there (each up to the first that holds), zᵢ = logit Bᵢ, and return that loss: a hinge
    /// that moves each read condition a logit `want` away from flipping (the simplification's
    /// crisp try, [`super::simplify`]).
    pub fn add_condition_hinge_grad<F: Float>(&self, p: &[F], tape: &mut GraphTape<F>, want: F, grad: &mut [F]) -> F {
        let (k, n) = (self.k(), tape.n);
        if k == 0 {
            return F::ZERO;
        }
        let mut d_b = vec![F::ZERO; n * k];
        let mut loss = F::ZERO;
        for (b, d) in tape.cells.b[..n * k].chunks_exact(k).zip(d_b.chunks_exact_mut(k)) {
            for (&bi, di) in b.iter().zip(d.iter_mut()) {
                let z = logit(bi);
                let short = want - if z >= F::ZERO { z } else { -z };
                if short > F::ZERO {
                    loss += F::from_f32(0.5) * short * short;
                    // d/dz of ½·short² is −sign(z)·short; the cells' backward takes d/dB.
                    let dz = if z >= F::ZERO { -short } else { short };
                    *di = dz / (bi * (F::ONE - bi));
                }
                if bi > F::from_f32(0.5) {
                    break;
                }
            }
        }
        self.cells
            .backward(p, &tape.obs, n, &tape.lengths, &mut tape.cells, &d_b, grad);
        loss
    }
}

/// A condition's logit z from its value B = σ(z).
#[inline]
pub fn logit<F: Float>(b: F) -> F {
    b.ln() - (F::ONE - b).ln()
}

/// A condition's crisp value: 1 where it holds (B > 0.5), else 0.
#[inline]
pub fn crisp_value<F: Float>(b: F) -> F {
    if b > F::from_f32(0.5) { F::ONE } else { F::ZERO }
}

/// B + h·(B̂ − B) ([`Graph::hardness`]); exactly B̂ at h = 1.
#[inline]
pub fn harden<F: Float>(b: F, h: F) -> F {
    if h >= F::ONE {
        crisp_value(b)
    } else {
        b + h * (crisp_value(b) - b)
    }
}

/// Largest number of actions the chain handles (stack arrays, no allocation per row).
pub const MAX_ACTIONS: usize = 32;

/// Backward of condition i's step for a block of `L` rows: reach_{i+1} = reach_i(1 − B_i),
/// mixed += reach_i·B_i·C_i; `dm`, `dr` hold the gradients after it and `dr` leaves holding
/// the one before it.
#[allow(clippy::too_many_arguments)]
#[inline]
fn condition_backward<F: Float, const L: usize>(
    i: usize,
    a: usize,
    row: Row<F>,
    reach: &[F],
    dm: &[[F; L]],
    dr: &mut [F; L],
    d_b: &mut [F],
    d_then: &mut [F],
) {
    let (b, r) = (lanes::<F, L>(row.b, i), lanes::<F, L>(reach, i));
    let w: [F; L] = std::array::from_fn(|l| r[l] * b[l]);
    let mut s = [F::ZERO; L]; // Σ_a dm·C_i
    for (j, m) in dm[..a].iter().enumerate() {
        let c = lanes::<F, L>(row.then, i * a + j);
        for l in 0..L {
            d_then[(i * a + j) * L + l] = m[l] * w[l];
            s[l] += m[l] * c[l];
        }
    }
    for l in 0..L {
        d_b[i * L + l] = r[l] * s[l] - dr[l] * r[l];
        dr[l] = dr[l] * (F::ONE - b[l]) + b[l] * s[l];
    }
}

/// Entry `i` of each of the `L` lane-interleaved rows in `x`.
#[inline(always)]
fn lanes<F: Float, const L: usize>(x: &[F], i: usize) -> [F; L] {
    x[i * L..(i + 1) * L].try_into().expect("L lanes")
}

/// Rows per block of the training passes' chain: AVX2's 8 f32 lanes (a minibatch's last rows
/// that do not fill a block go one at a time).
const LANES: usize = 8;

/// The blocks of a minibatch of `n` rows: `(first row, rows)`.
fn blocks(n: usize) -> impl Iterator<Item = (usize, usize)> {
    let full = n / LANES * LANES;
    (0..full)
        .step_by(LANES)
        .map(|t| (t, LANES))
        .chain((full..n).map(|t| (t, 1)))
}

/// Copy rows `t0 .. t0 + len` of the row-major `[_, width]` matrix `x` into `out`, lane-interleaved
/// (`out[i·len + l]` = `x[t0 + l, i]`).
fn to_lanes<F: Copy>(x: &[F], width: usize, t0: usize, len: usize, out: &mut [F]) {
    for l in 0..len {
        for (i, &v) in x[(t0 + l) * width..(t0 + l + 1) * width].iter().enumerate() {
            out[i * len + l] = v;
        }
    }
}

/// The inverse of [`to_lanes`]: write the lane-interleaved block `x` back as rows `t0 ..`.
fn from_lanes<F: Copy>(x: &[F], width: usize, t0: usize, len: usize, out: &mut [F]) {
    for l in 0..len {
        for (i, o) in out[(t0 + l) * width..(t0 + l + 1) * width].iter_mut().enumerate() {
            *o = x[i * len + l];
        }
    }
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
        tape.frozen_forward = false;
        tape.lengths.clear();
        match seq {
            Some(s) => tape.lengths.extend_from_slice(&s.lengths),
            None => tape.lengths.push(n),
        }
        sized(&mut tape.obs, n * d).copy_from_slice(&obs[..n * d]);
        self.cells.forward(p, obs, n, seq, &mut tape.cells);
        self.expand_leaves(p, &mut tape.leaf);
        let [tw, tb, ew, eb] = self.leaf_slices(p, &tape.leaf);
        affine(obs, n, tw, tb, sized(&mut tape.then, n * k * a));
        affine(obs, n, ew, eb, sized(&mut tape.els, n * e * a));
        self.tape_log_v(p, tape);
        sized(&mut tape.reach, n * (k + 1));
        sized(&mut tape.lpd, n * e * a);
        sized(&mut tape.pd, n * e * a);
        sized(&mut tape.post, n * e * a);
        sized(&mut tape.out, n * a);
        for (v, w) in tape.lanes.iter_mut().zip(self.lane_widths()) {
            sized(v, n * w);
        }
        let mix = self.has_arch().then_some((&tape.log_v[..], &tape.v[..]));
        let [lb, lthen, lels, lout] = &mut tape.lanes;
        for (t0, len) in blocks(n) {
            let [kk, ka, ea, aa] = self.lane_widths().map(|w| t0 * w..(t0 + len) * w);
            to_lanes(&tape.cells.b, k, t0, len, &mut lb[kk.clone()]);
            if self.hardness > 0.0 {
                // Straight through: the chain (and its backward) at the hardened values; the
                // cells' backward then takes that gradient as the soft B's.
                let h = F::from_f32(self.hardness);
                lb[kk.clone()].iter_mut().for_each(|b| *b = harden(*b, h));
            }
            to_lanes(&tape.then, k * a, t0, len, &mut lthen[ka.clone()]);
            to_lanes(&tape.els, e * a, t0, len, &mut lels[ea.clone()]);
            let row = Row {
                b: &lb[kk],
                then: &lthen[ka],
                els: &lels[ea.clone()],
            };
            let reach = &mut tape.reach[t0 * (k + 1)..(t0 + len) * (k + 1)];
            let (lpd, pd, post) = (&mut tape.lpd[ea.clone()], &mut tape.pd[ea.clone()], &mut tape.post[ea]);
            let out = &mut lout[aa];
            if len == LANES {
                self.chain::<F, LANES>(row, mix, reach, lpd, pd, post, out);
            } else {
                self.chain::<F, 1>(row, mix, reach, lpd, pd, post, out);
            }
            from_lanes(out, a, t0, len, &mut tape.out);
        }
        &tape.out
    }

    fn backward<F: Float>(&self, p: &[F], tape: &mut GraphTape<F>, d_out: &[F], grad: &mut [F], group: Option<usize>) {
        assert_eq!(grad.len(), self.len, "gradient vector of the wrong length");
        let (k, e, a, n) = (self.k(), self.e(), self.a, tape.n);
        grad.fill(F::ZERO);
        let mut d_log_v = [F::ZERO; MAX_DEPTHS];
        assert!(e <= MAX_DEPTHS, "at most {MAX_DEPTHS} depths");
        assert!(
            !tape.frozen_forward || group == Some(1),
            "after log_probs_frozen only W's gradient can be computed"
        );
        if self.has_arch() && group == Some(1) {
            // W alone (the cells frozen): only d log v is needed, so skip the chain's backward.
            self.log_v_terms(tape, d_out, &mut d_log_v[..e]);
            self.log_v_backward(&tape.sm, &d_log_v[..e], grad);
            return;
        }
        sized(&mut tape.d_b, n * k);
        sized(&mut tape.d_then, n * k * a);
        sized(&mut tape.d_els, n * e * a);
        for (v, w) in tape.d_lanes.iter_mut().zip(self.lane_widths()) {
            sized(v, n * w);
        }
        let [lb, lthen, lels, _] = &tape.lanes;
        let [db, dthen, dels, dout] = &mut tape.d_lanes;
        for (t0, len) in blocks(n) {
            let [kk, ka, ea, aa] = self.lane_widths().map(|w| t0 * w..(t0 + len) * w);
            let row = Row {
                b: &lb[kk.clone()],
                then: &lthen[ka.clone()],
                els: &lels[ea.clone()],
            };
            let reach = &tape.reach[t0 * (k + 1)..(t0 + len) * (k + 1)];
            let (pd, post) = (&tape.pd[ea.clone()], self.has_arch().then(|| &tape.post[ea.clone()]));
            let d_out_l = &mut dout[aa];
            to_lanes(d_out, a, t0, len, d_out_l);
            let d = RowGrad {
                b: &mut db[kk.clone()],
                then: &mut dthen[ka.clone()],
                els: &mut dels[ea.clone()],
            };
            if len == LANES {
                self.chain_backward::<F, LANES>(row, reach, pd, post, d_out_l, d, &mut d_log_v[..e]);
            } else {
                self.chain_backward::<F, 1>(row, reach, pd, post, d_out_l, d, &mut d_log_v[..e]);
            }
            from_lanes(&db[kk], k, t0, len, &mut tape.d_b);
            from_lanes(&dthen[ka], k * a, t0, len, &mut tape.d_then);
            from_lanes(&dels[ea], e * a, t0, len, &mut tape.d_els);
        }
        if self.has_arch() && group != Some(0) {
            self.log_v_backward(&tape.sm, &d_log_v[..e], grad);
        }
        if group == Some(1) {
            return;
        }
        let [tw, tb, ew, eb] = self.leaves();
        let [w_then, _, w_else, _] = self.leaf_slices(p, &tape.leaf);
        let d_leaf = match self.shared {
            None => &mut grad[..self.arch],
            Some(_) => {
                let d_leaf = sized(&mut tape.d_leaf, tape.leaf.len());
                d_leaf.fill(F::ZERO);
                d_leaf
            }
        };
        let (then_g, else_g) = d_leaf[tw..].split_at_mut(ew - tw);
        let (dtw, dtb) = then_g.split_at_mut(tb - tw);
        affine_backward(&tape.obs, n, w_then, &tape.d_then, dtw, dtb, None);
        let (dew, deb) = else_g[..].split_at_mut(eb - ew);
        affine_backward(&tape.obs, n, w_else, &tape.d_els, dew, &mut deb[..e * a], None);
        if let Some(mf) = &self.shared {
            let (d, ka) = (self.d, k * a);
            let (gt, ge) = grad[self.then_w..self.arch].split_at_mut(self.else_w - self.then_w);
            mf.project(&tape.d_leaf[..ka * d], &tape.d_leaf[ka * d..ka * (d + 1)], gt);
            let at = ka * (d + 1);
            mf.project(&tape.d_leaf[at..at + e * a * d], &tape.d_leaf[at + e * a * d..], ge);
        }
        self.cells
            .backward(p, &tape.obs, n, &tape.lengths, &mut tape.cells, &tape.d_b, grad);
    }
}

/// Most depths a graph has (stack arrays in the backward pass).
pub const MAX_DEPTHS: usize = 16;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::Actor;
    use crate::policy::program::{CellKind, ProgramActor};
    use rand::{Rng, SeedableRng};

    /// `grad` is the gradient of `f` at `p`, by central differences (step 1e-6) in every
    /// parameter, to a relative 1e-6.
    fn assert_central_differences(p: &[f64], grad: &[f64], what: &str, f: impl Fn(&[f64]) -> f64) {
        let h = 1e-6;
        for i in 0..p.len() {
            let at = |x: f64| {
                let mut q = p.to_vec();
                q[i] = x;
                f(&q)
            };
            let fd = (at(p[i] + h) - at(p[i] - h)) / (2.0 * h);
            assert!(
                (grad[i] - fd).abs() <= 1e-6 * grad[i].abs().max(fd.abs()) + 1e-8,
                "{what}, parameter {i}: gradient {} against {fd}",
                grad[i]
            );
        }
    }

    /// Σ w·log π over the rows, the chain fed the condition values `b` (`[N, K]`) instead of
    /// the cells' own, with the leaf logits of `tape` (from a forward at the same parameters).
    fn loss_with_b(g: &Graph, tape: &GraphTape<f64>, b: &[f64], w: &[f64]) -> f64 {
        let (k, e, a) = (g.k(), g.e(), g.a);
        let mut total = 0.0;
        for n in 0..tape.n {
            let row = Row {
                b: &b[n * k..(n + 1) * k],
                then: &tape.then[n * k * a..(n + 1) * k * a],
                els: &tape.els[n * e * a..(n + 1) * e * a],
            };
            let (mut reach, mut lpd, mut pd, mut post, mut out) = (
                vec![0.0; k + 1],
                vec![0.0; e * a],
                vec![0.0; e * a],
                vec![0.0; e * a],
                vec![0.0; a],
            );
            g.chain::<f64, 1>(row, None, &mut reach, &mut lpd, &mut pd, &mut post, &mut out);
            total += out.iter().zip(&w[n * a..(n + 1) * a]).map(|(l, w)| l * w).sum::<f64>();
        }
        total
    }

    /// The straight-through gradient is exactly the gradient of the chain evaluated at the
    /// hardened condition values B_h = B + h·(B̂ − B), passed to the soft B: d/dθ of
    /// L(B_h(θ₀) + B(θ) − B(θ₀)) at θ₀, checked by central differences in f64 for every
    /// parameter (cells, leaves), both cells, crisp (h = 1) and part of the way (h < 1).
    #[test]
    fn straight_through_gradient_is_the_crisp_chains_gradient_through_the_soft_conditions() {
        for (cells, hardness) in [
            (CellKind::Linear, 1.0),
            (CellKind::Gru, 1.0),
            (CellKind::Linear, 0.4),
            (CellKind::Gru, 0.7),
        ] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
            let graph = ProgramActor::new(ProgramShape::search(cells, 5), 4, 3, &mut rng);
            let mut actor = graph.extract(Some(4), &mut rng).unwrap();
            actor.set_hardness(hardness);
            let g = actor.graph().clone();
            assert_eq!(g.hardness, hardness);
            let p: Vec<f64> = (0..actor.params().len()).map(|_| rng.random_range(-2.0..2.0)).collect();
            let n = 12;
            let obs: Vec<f64> = (0..n * 4).map(|_| rng.random_range(-1.0..1.0)).collect();
            let w: Vec<f64> = (0..n * 3).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut tape = GraphTape::<f64>::default();
            g.log_probs(&p, &obs, None, &mut tape);
            let b0 = tape.cells.b.clone();
            let hard: Vec<f64> = b0.iter().map(|&b| harden(b, f64::from(hardness))).collect();
            let crisp: Vec<f64> = b0.iter().map(|&b| crisp_value(b)).collect();
            assert!(crisp.contains(&1.0) && crisp.contains(&0.0), "{crisp:?}");
            let mut grad = vec![0.0; p.len()];
            g.backward(&p, &mut tape, &w, &mut grad, None);
            let mut soft = g.clone();
            soft.hardness = 0.0;
            assert_central_differences(&p, &grad, &format!("{cells:?} at hardness {hardness}"), |q| {
                let mut t = GraphTape::<f64>::default();
                soft.log_probs(q, &obs, None, &mut t);
                let b: Vec<f64> = t
                    .cells
                    .b
                    .iter()
                    .zip(&b0)
                    .zip(&hard)
                    .map(|((b, b0), c)| c + b - b0)
                    .collect();
                loss_with_b(&soft, &t, &b, &w)
            });
        }
    }

    /// The condition hinge's gradient is that of its loss (a function of the soft B alone),
    /// by central differences in f64 for every parameter, both cells, over chunks of a GRU's
    /// sequence; the loss is positive (some read condition is within `want` of flipping) and
    /// counts only the conditions read up to the first that holds.
    #[test]
    fn condition_hinge_gradient_matches_finite_differences() {
        let want = 1.5;
        let hinge = |b: &[f64], k: usize| -> f64 {
            let mut loss = 0.0;
            for row in b.chunks_exact(k) {
                for &bi in row {
                    let short = want - (bi.ln() - (1.0 - bi).ln()).abs();
                    loss += 0.5 * short.max(0.0).powi(2);
                    if bi > 0.5 {
                        break;
                    }
                }
            }
            loss
        };
        for cells in [CellKind::Linear, CellKind::Gru] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
            let graph = ProgramActor::new(ProgramShape::search(cells, 5), 4, 3, &mut rng);
            let actor = graph.extract(Some(4), &mut rng).unwrap();
            let mut g = actor.graph().clone();
            g.hardness = 1.0;
            let k = g.k();
            let p: Vec<f64> = (0..actor.params().len()).map(|_| rng.random_range(-1.0..1.0)).collect();
            let n = 12;
            let obs: Vec<f64> = (0..n * 4).map(|_| rng.random_range(-1.0..1.0)).collect();
            let seq = (cells == CellKind::Gru).then(|| Sequences {
                lengths: vec![5, 7],
                h0: vec![0.0; 2 * k],
            });
            let mut tape = GraphTape::<f64>::default();
            g.log_probs(&p, &obs, seq.as_ref(), &mut tape);
            let mut grad = vec![0.0; p.len()];
            let loss = g.add_condition_hinge_grad(&p, &mut tape, want, &mut grad);
            assert!(loss > 0.0, "{cells:?}: no condition within the margin");
            assert!((loss - hinge(&tape.cells.b, k)).abs() < 1e-12);
            assert_central_differences(&p, &grad, &format!("{cells:?}, the hinge"), |q| {
                let mut t = GraphTape::<f64>::default();
                g.log_probs(q, &obs, seq.as_ref(), &mut t);
                hinge(&t.cells.b, k)
            });
        }
    }

    /// A crisp program's training pass gives the log-probabilities its crisp rollout plays.
    #[test]
    fn crisp_training_forward_equals_crisp_rollout() {
        for cells in [CellKind::Linear, CellKind::Gru] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(22);
            let graph = ProgramActor::new(ProgramShape::search(cells, 6), 9, 6, &mut rng);
            let mut actor = graph.extract(Some(5), &mut rng).unwrap();
            actor
                .params_mut()
                .values_mut()
                .iter_mut()
                .for_each(|w| *w = rng.random_range(-1.5..1.5));
            actor.set_crisp(true);
            let obs: Vec<f32> = (0..40 * 9).map(|_| rng.random_range(-1.0..2.0)).collect();
            let seq = Sequences {
                lengths: vec![40],
                h0: vec![0.0; actor.shape().conditions()],
            };
            let lp = actor.forward(&obs, (cells == CellKind::Gru).then_some(&seq)).to_vec();
            actor.reset_state();
            let mut probs = [0.0f32; 6];
            let mut worst = 0.0f32;
            for (row, o) in obs.chunks(9).enumerate() {
                actor.probs(o, &mut probs);
                for a in 0..6 {
                    worst = worst.max((probs[a].ln() - lp[row * 6 + a]).abs());
                }
            }
            assert!(worst < 1e-5, "{cells:?}: {worst}");
        }
    }
}
