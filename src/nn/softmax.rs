//! Row-wise log-softmax and its backward pass.

use super::Float;

/// [`log_softmax`] for each row of `cols` values.
pub fn log_softmax_rows<F: Float>(x: &[F], cols: usize, out: &mut [F], probs: &mut [F]) {
    for ((row, o), p) in x
        .chunks_exact(cols)
        .zip(out.chunks_exact_mut(cols))
        .zip(probs.chunks_exact_mut(cols))
    {
        log_softmax(row, o, p);
    }
}

/// `out = x − logsumexp(x)` and `probs = softmax(x)`, stable (the maximum is subtracted
/// first), one exponential per entry: the backward pass reads `probs` instead of
/// exponentiating `out` again (exponentials were a fifth of a program minibatch, profiled).
#[inline]
pub fn log_softmax<F: Float>(x: &[F], out: &mut [F], probs: &mut [F]) {
    log_softmax_lanes::<F, 1>(x, out, probs);
}

/// [`log_softmax`] of `L` rows at once, lane-interleaved (`x[j·L + l]` is entry j of row l).
/// Each row gets the same operations in the same order as alone, so the result is bit for bit
/// that of L one-row calls, while the compiler vectorises across the rows (the exponentials
/// and logarithms are libm's or [`Float::exp_lanes`], which equals it).
#[inline]
pub fn log_softmax_lanes<F: Float, const L: usize>(x: &[F], out: &mut [F], probs: &mut [F]) {
    let mut max = [F::NEG_INFINITY; L];
    for xs in x.chunks_exact(L) {
        for l in 0..L {
            max[l] = max[l].max(xs[l]);
        }
    }
    // The exponentials: a row's entries 8 at a time (the padding's are dropped) when there is
    // one row, else one entry of every row at a time.
    if L == 1 {
        for (ps, xs) in probs.chunks_mut(8).zip(x.chunks(8)) {
            let e = F::exp_lanes::<8>(std::array::from_fn(|i| xs.get(i).map_or(F::ZERO, |&v| v - max[0])));
            ps.copy_from_slice(&e[..ps.len()]);
        }
    } else {
        for (ps, xs) in probs.chunks_exact_mut(L).zip(x.chunks_exact(L)) {
            ps.copy_from_slice(&F::exp_lanes::<L>(std::array::from_fn(|l| xs[l] - max[l])));
        }
    }
    let mut sum = [F::ZERO; L];
    for ps in probs.chunks_exact(L) {
        for l in 0..L {
            sum[l] += ps[l];
        }
    }
    let (mut lse, mut inv) = ([F::ZERO; L], [F::ZERO; L]);
    for l in 0..L {
        lse[l] = max[l] + sum[l].ln();
        inv[l] = F::ONE / sum[l];
    }
    for ((os, ps), xs) in out
        .chunks_exact_mut(L)
        .zip(probs.chunks_exact_mut(L))
        .zip(x.chunks_exact(L))
    {
        for l in 0..L {
            os[l] = xs[l] - lse[l];
            ps[l] *= inv[l];
        }
    }
}

/// Backward of [`log_softmax`] for one row: `dx = dy − softmax · Σ dy`.
#[inline]
pub fn log_softmax_backward<F: Float>(probs: &[F], dy: &[F], dx: &mut [F]) {
    log_softmax_backward_lanes::<F, 1>(probs, dy, dx);
}

/// [`log_softmax_backward`] of `L` lane-interleaved rows (see [`log_softmax_lanes`]).
#[inline]
pub fn log_softmax_backward_lanes<F: Float, const L: usize>(probs: &[F], dy: &[F], dx: &mut [F]) {
    // −0 is the identity of addition (and where Rust's float `Sum` starts).
    let mut total = [-F::ZERO; L];
    for gs in dy.chunks_exact(L) {
        for l in 0..L {
            total[l] += gs[l];
        }
    }
    for ((ds, gs), ps) in dx
        .chunks_exact_mut(L)
        .zip(dy.chunks_exact(L))
        .zip(probs.chunks_exact(L))
    {
        for l in 0..L {
            ds[l] = gs[l] - ps[l] * total[l];
        }
    }
}

/// [`log_softmax_backward`] for each row.
pub fn log_softmax_backward_rows<F: Float>(probs: &[F], dy: &[F], cols: usize, dx: &mut [F]) {
    for ((p, g), d) in probs
        .chunks_exact(cols)
        .zip(dy.chunks_exact(cols))
        .zip(dx.chunks_exact_mut(cols))
    {
        log_softmax_backward(p, g, d);
    }
}

/// An action head's tape: each row's log-probabilities, the softmax the backward pass reads,
/// and the gradient on the logits. The MLP and recurrent actors end in the same head.
#[derive(Clone, Debug, Default)]
pub struct SoftmaxTape<F> {
    log_probs: Vec<F>,
    probs: Vec<F>,
    d_logits: Vec<F>,
}

impl<F: Float> SoftmaxTape<F> {
    /// The log-probabilities of `logits`, rows of `cols` actions (kept for [`Self::backward`]).
    pub fn forward(&mut self, logits: &[F], cols: usize) -> &[F] {
        self.log_probs.resize(logits.len(), F::ZERO);
        self.probs.resize(logits.len(), F::ZERO);
        log_softmax_rows(logits, cols, &mut self.log_probs, &mut self.probs);
        &self.log_probs
    }

    /// The gradient on the logits of the last [`Self::forward`], given `d_lp` on its output.
    pub fn backward(&mut self, d_lp: &[F], cols: usize) -> &[F] {
        self.d_logits.resize(d_lp.len(), F::ZERO);
        log_softmax_backward_rows(&self.probs, d_lp, cols, &mut self.d_logits);
        &self.d_logits
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_softmax_and_its_gradient() {
        let x = [1.0f64, 2.0, -0.5];
        let (mut lp, mut p) = ([0.0; 3], [0.0; 3]);
        log_softmax(&x, &mut lp, &mut p);
        let total: f64 = lp.iter().map(|l| l.exp()).sum();
        assert!((total - 1.0).abs() < 1e-15);
        assert!(p.iter().zip(&lp).all(|(p, l)| (p - l.exp()).abs() < 1e-15));
        assert!((lp[1] - lp[0] - 1.0).abs() < 1e-15);
        // d lp[0] / d x = e₀ − softmax, by central differences.
        let mut dx = [0.0; 3];
        log_softmax_backward(&p, &[1.0, 0.0, 0.0], &mut dx);
        for j in 0..3 {
            let h = 1e-6;
            let at = |s: f64| {
                let mut y = x;
                y[j] += s;
                let (mut o, mut q) = ([0.0; 3], [0.0; 3]);
                log_softmax(&y, &mut o, &mut q);
                o[0]
            };
            let fd = (at(h) - at(-h)) / (2.0 * h);
            assert!((fd - dx[j]).abs() < 1e-8, "{j}: {fd} vs {}", dx[j]);
        }
    }
}
