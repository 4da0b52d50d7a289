//! Matrix products of the training passes: a bounds-checked `gemm` over strided views, and the
//! affine layer `Y = X Wᵀ + b` with its backward pass, on row-major flat slices.
//!
//! f32 products go to [`sgemm`](super::sgemm) (a kernel of this crate with matrixmultiply's
//! exact arithmetic, without its per-call allocation and packing of both operands; it falls back
//! to matrixmultiply where the CPU lacks FMA), f64 ones (the finite-difference tests) to
//! matrixmultiply. The one-observation rollout passes keep plain loops.

use super::Float;

/// A strided view of a `rows × cols` matrix in `data`: element (i, j) is
/// `data[i·rs + j·cs]`.
#[derive(Clone, Copy)]
pub struct Mat<'a, F> {
    data: &'a [F],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a, F> Mat<'a, F> {
    /// A row-major matrix.
    pub fn rows(data: &'a [F], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }
    /// The transpose (a view, no copy).
    pub fn t(self) -> Self {
        Self {
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
            ..self
        }
    }
    fn check(&self, len: usize) {
        if self.rows > 0 && self.cols > 0 {
            let last = (self.rows - 1) * self.rs + (self.cols - 1) * self.cs;
            assert!(last < len, "matrix view out of bounds");
        }
    }
}

/// `C ← α·A·B + β·C` with C row-major `a.rows × b.cols` in `c` (β = 0 ignores C's contents).
pub fn gemm<F: Float>(alpha: F, a: Mat<F>, b: Mat<F>, beta: F, c: &mut [F]) {
    assert_eq!(a.cols, b.rows, "inner dimensions differ");
    let (m, k, n) = (a.rows, a.cols, b.cols);
    a.check(a.data.len());
    b.check(b.data.len());
    assert!(c.len() >= m * n, "output too small");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        c[..m * n]
            .iter_mut()
            .for_each(|x| *x = if beta == F::ZERO { F::ZERO } else { *x * beta });
        return;
    }
    // SAFETY: every view was bounds-checked above and `c` holds m·n elements.
    unsafe {
        F::gemm_raw(
            m,
            k,
            n,
            alpha,
            a.data.as_ptr(),
            a.rs as isize,
            a.cs as isize,
            b.data.as_ptr(),
            b.rs as isize,
            b.cs as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        )
    }
}

/// `Y = X Wᵀ + b` for `n` rows of `X` (row-major `[n, in]`), `W` `[out, in]`, `b` `[out]`.
pub fn affine<F: Float>(x: &[F], n: usize, w: &[F], b: &[F], y: &mut [F]) {
    let out = b.len();
    if out == 0 {
        return;
    }
    let inp = w.len() / out;
    for row in y[..n * out].chunks_exact_mut(out) {
        row.copy_from_slice(b);
    }
    gemm(F::ONE, Mat::rows(x, n, inp), Mat::rows(w, out, inp).t(), F::ONE, y);
}

/// Backward of [`affine`]: `dW += dYᵀ X`, `db += Σ_rows dY`, and `dX = dY W` when asked.
pub fn affine_backward<F: Float>(
    x: &[F],
    n: usize,
    w: &[F],
    dy: &[F],
    dw: &mut [F],
    db: &mut [F],
    dx: Option<&mut [F]>,
) {
    let out = db.len();
    if out == 0 {
        return;
    }
    let inp = w.len() / out;
    gemm(F::ONE, Mat::rows(dy, n, out).t(), Mat::rows(x, n, inp), F::ONE, dw);
    for row in dy[..n * out].chunks_exact(out) {
        db.iter_mut().zip(row).for_each(|(d, &g)| *d += g);
    }
    if let Some(dx) = dx {
        gemm(F::ONE, Mat::rows(dy, n, out), Mat::rows(w, out, inp), F::ZERO, dx);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_and_backward_by_hand() {
        // X [2, 3], W [2, 3], b [2].
        let x = [1.0, 2.0, 3.0, -1.0, 0.5, 2.0];
        let w = [0.1, 0.2, 0.3, -0.4, 0.5, -0.6];
        let b = [0.01, -0.02];
        let mut y = [0.0; 4];
        affine(&x, 2, &w, &b, &mut y);
        let want = [1.41, -1.22, 0.61, -0.57];
        assert!(
            y.iter().zip(want).all(|(a, b): (&f64, f64)| (a - b).abs() < 1e-12),
            "{y:?}"
        );
        let dy = [1.0, 2.0, -1.0, 0.5];
        let (mut dw, mut db, mut dx) = ([0.0; 6], [0.0; 2], [0.0; 6]);
        affine_backward(&x, 2, &w, &dy, &mut dw, &mut db, Some(&mut dx));
        // dW[o, i] = Σ_n dY[n, o] X[n, i]
        let dw_want = [2.0, 1.5, 1.0, 1.5, 4.25, 7.0];
        assert!(dw.iter().zip(dw_want).all(|(a, b)| (a - b).abs() < 1e-12), "{dw:?}");
        assert_eq!(db, [0.0, 2.5]);
        // dX[n, i] = Σ_o dY[n, o] W[o, i]
        let dx_want = [-0.7, 1.2, -0.9, -0.3, 0.05, -0.6];
        assert!(dx.iter().zip(dx_want).all(|(a, b)| (a - b).abs() < 1e-12), "{dx:?}");
    }
}
