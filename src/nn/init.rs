//! Weight initialisation (candle has no orthogonal init).

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// An (rows × cols) matrix with orthonormal rows or columns, times `gain`: Gram–Schmidt on a
/// Gaussian matrix, as `torch.nn.init.orthogonal_` does with QR (Saxe et al. 2014; Huang et
/// al. 2022, detail "orthogonal initialisation"). Row-major.
pub fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut impl Rng) -> Vec<f32> {
    // Orthonormalise the longer side's vectors of the transposed-if-needed matrix.
    let (n, m) = if rows >= cols { (rows, cols) } else { (cols, rows) };
    // `m` orthonormal vectors of length `n`.
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(m);
    while basis.len() < m {
        let mut v: Vec<f64> = (0..n).map(|_| StandardNormal.sample(rng)).collect();
        for b in &basis {
            let proj: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
            v.iter_mut().zip(b).for_each(|(x, y)| *x -= proj * y);
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-6 {
            v.iter_mut().for_each(|x| *x /= norm);
            basis.push(v);
        }
    }
    let mut out = vec![0.0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            // rows ≥ cols: the basis vectors are the columns; otherwise they are the rows.
            let x = if rows >= cols { basis[c][r] } else { basis[r][c] };
            out[r * cols + c] = (gain * x) as f32;
        }
    }
    out
}

/// `len` values uniform in [−bound, bound).
pub fn uniform_like(len: usize, bound: f32, rng: &mut impl Rng) -> Vec<f32> {
    (0..len).map(|_| rng.random_range(-bound..bound)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn gram(w: &[f32], rows: usize, cols: usize, by_rows: bool) -> Vec<f64> {
        let (k, len) = if by_rows { (rows, cols) } else { (cols, rows) };
        let at = |i: usize, j: usize| if by_rows { w[i * cols + j] } else { w[j * cols + i] } as f64;
        let mut g = vec![0.0; k * k];
        for a in 0..k {
            for b in 0..k {
                g[a * k + b] = (0..len).map(|j| at(a, j) * at(b, j)).sum();
            }
        }
        g
    }

    #[test]
    fn orthogonal_columns_and_rows_with_gain() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (rows, cols, by_rows) in [(64, 9, false), (6, 64, true), (64, 64, true)] {
            let w = orthogonal(rows, cols, 2f64.sqrt(), &mut rng);
            let g = gram(&w, rows, cols, by_rows);
            let k = (g.len() as f64).sqrt() as usize;
            for a in 0..k {
                for b in 0..k {
                    let want = if a == b { 2.0 } else { 0.0 };
                    assert!(
                        (g[a * k + b] - want).abs() < 1e-5,
                        "{rows}x{cols} ({a},{b}) = {}",
                        g[a * k + b]
                    );
                }
            }
        }
    }
}
