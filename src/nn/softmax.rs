//! Row-wise log-softmax and its backward pass.

use super::Float;

/// `out[r] = x[r] − logsumexp(x[r])` for each row of `cols` values.
pub fn log_softmax_rows<F: Float>(x: &[F], cols: usize, out: &mut [F]) {
    for (row, o) in x.chunks_exact(cols).zip(out.chunks_exact_mut(cols)) {
        log_softmax(row, o);
    }
}

/// `out = x − logsumexp(x)`, stable (the maximum is subtracted first).
#[inline]
pub fn log_softmax<F: Float>(x: &[F], out: &mut [F]) {
    let max = x.iter().copied().fold(F::NEG_INFINITY, F::max);
    let sum: F = x.iter().map(|&v| (v - max).exp()).sum();
    let lse = max + sum.ln();
    out.iter_mut().zip(x).for_each(|(o, &v)| *o = v - lse);
}

/// Backward of [`log_softmax`] for one row: `dx = dy − softmax · Σ dy`, softmax = exp(out).
#[inline]
pub fn log_softmax_backward<F: Float>(out: &[F], dy: &[F], dx: &mut [F]) {
    let total: F = dy.iter().copied().sum();
    for ((d, &g), &l) in dx.iter_mut().zip(dy).zip(out) {
        *d = g - l.exp() * total;
    }
}

/// [`log_softmax_backward`] for each row.
pub fn log_softmax_backward_rows<F: Float>(out: &[F], dy: &[F], cols: usize, dx: &mut [F]) {
    for ((o, g), d) in out.chunks_exact(cols).zip(dy.chunks_exact(cols)).zip(dx.chunks_exact_mut(cols)) {
        log_softmax_backward(o, g, d);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_softmax_and_its_gradient() {
        let x = [1.0f64, 2.0, -0.5];
        let mut lp = [0.0; 3];
        log_softmax(&x, &mut lp);
        let total: f64 = lp.iter().map(|l| l.exp()).sum();
        assert!((total - 1.0).abs() < 1e-15);
        assert!((lp[1] - lp[0] - 1.0).abs() < 1e-15);
        // d lp[0] / d x = e₀ − softmax, by central differences.
        let mut dx = [0.0; 3];
        log_softmax_backward(&lp, &[1.0, 0.0, 0.0], &mut dx);
        for j in 0..3 {
            let h = 1e-6;
            let at = |s: f64| {
                let mut y = x;
                y[j] += s;
                let mut o = [0.0; 3];
                log_softmax(&y, &mut o);
                o[0]
            };
            let fd = (at(h) - at(-h)) / (2.0 * h);
            assert!((fd - dx[j]).abs() < 1e-8, "{j}: {fd} vs {}", dx[j]);
        }
    }
}
