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
    let max = x.iter().copied().fold(F::NEG_INFINITY, F::max);
    let mut sum = F::ZERO;
    for (p, &v) in probs.iter_mut().zip(x) {
        *p = (v - max).exp();
        sum += *p;
    }
    let lse = max + sum.ln();
    let inv = F::ONE / sum;
    for ((o, p), &v) in out.iter_mut().zip(probs.iter_mut()).zip(x) {
        *o = v - lse;
        *p *= inv;
    }
}

/// Backward of [`log_softmax`] for one row: `dx = dy − softmax · Σ dy`.
#[inline]
pub fn log_softmax_backward<F: Float>(probs: &[F], dy: &[F], dx: &mut [F]) {
    let total: F = dy.iter().copied().sum();
    for ((d, &g), &p) in dx.iter_mut().zip(dy).zip(probs) {
        *d = g - p * total;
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
