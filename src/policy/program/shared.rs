//! Move-shared leaves (SPEC §2.2, beyond the paper): for a family whose actions move something
//! from one object to another (Hanoi: X→Y over the pegs, Z the third), one weight vector scores
//! every action over that action's own features, [top_X, top_Y, top_Z, count_X, count_Y,
//! count_Z, bottom_X, bottom_Y, bottom_Z, cyclic(X→Y)] — a relational, permutation-equivariant
//! leaf, in the manner of general policies over objects (Ståhlberg, Bonet & Geffner, KR 2022).
//!
//! Each per-move feature is one observation entry (or a constant), so a shared leaf *is* a
//! standard leaf (SPEC §2.2's `W·s + b`, one row per action) with its weights tied: row X→Y,
//! column `top_X` holds the weight of `top_X`, and so on. [`MoveFeatures::expand`] writes that
//! standard leaf, and [`MoveFeatures::project`] is its adjoint (the gradient of the tied weights
//! is the sum of their copies' gradients): the chain, the rollout, the training pass and the
//! exports all run on the expanded leaf, unchanged. A constant feature would be the same for
//! every move and change no probability (softmax is shift-invariant), so there is none.

use serde::{Deserialize, Serialize};

use crate::nn::Float;

/// The leaves of a program (`program.leaf`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum LeafKind {
    /// One affine map per action over the observation: the paper's class.
    #[default]
    Standard,
    /// One weight vector over per-move features scores every move (Hanoi only).
    Shared,
}

impl LeafKind {
    pub fn is_standard(&self) -> bool {
        *self == LeafKind::Standard
    }
}

/// How a family's actions read as moves: which standard-leaf entry copies which shared weight.
#[derive(Clone, Debug, PartialEq)]
pub struct MoveFeatures {
    /// Actions and observation features.
    a: usize,
    d: usize,
    /// Per action, its D weights then its bias: the shared feature each copies (None: 0).
    source: Vec<Option<usize>>,
    names: &'static [&'static str],
    /// Per action, the move's pegs (X, Y, Z), for printing.
    moves: Vec<[usize; 3]>,
}

/// The per-move features of Hanoi, in the order of a shared leaf's weights.
pub const HANOI_FEATURES: [&str; 10] = [
    "top_X", "top_Y", "top_Z", "count_X", "count_Y", "count_Z", "bottom_X", "bottom_Y", "bottom_Z", "cyclic",
];

/// Hanoi's actions as (from, to) pegs (SPEC §1.1: 0 A→B, 1 A→C, 2 B→A, 3 B→C, 4 C→A, 5 C→B).
const HANOI_MOVES: [(usize, usize); 6] = [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)];

impl MoveFeatures {
    /// Hanoi: observation `count/n, top/n, bottom/n` per peg A, B, C (SPEC §1.1); a move X→Y is
    /// cyclic when Y follows X on A→B→C→A.
    pub fn hanoi() -> Self {
        let (a, d) = (HANOI_MOVES.len(), 9);
        let mut source = vec![None; a * (d + 1)];
        let mut moves = Vec::with_capacity(a);
        for (m, &(x, y)) in HANOI_MOVES.iter().enumerate() {
            let z = 3 - x - y;
            for (role, peg) in [x, y, z].into_iter().enumerate() {
                // Observation entry peg·3 + kind (count 0, top 1, bottom 2); shared feature
                // kind-major: top_{X,Y,Z} 0–2, count 3–5, bottom 6–8.
                for (kind, group) in [(0, 3), (1, 0), (2, 6)] {
                    source[m * (d + 1) + peg * 3 + kind] = Some(group + role);
                }
            }
            if y == (x + 1) % 3 {
                source[m * (d + 1) + d] = Some(9);
            }
            moves.push([x, y, z]);
        }
        Self {
            a,
            d,
            source,
            names: &HANOI_FEATURES,
            moves,
        }
    }

    /// The move features of an environment with `obs_dim` features and `n_actions` actions:
    /// Hanoi's are the only ones (its sizes, 9 and 6, are what a shared program is built for).
    pub fn for_sizes(obs_dim: usize, n_actions: usize) -> Option<Self> {
        (obs_dim == 9 && n_actions == HANOI_MOVES.len()).then(Self::hanoi)
    }

    /// Weights of one shared leaf.
    pub fn n_features(&self) -> usize {
        self.names.len()
    }
    pub fn names(&self) -> &'static [&'static str] {
        self.names
    }

    /// The standard leaves of `w` (`[L, F]`, L leaves): weights `[L·A, D]` and biases `[L·A]`.
    pub fn expand<F: Float>(&self, w: &[F], weights: &mut [F], bias: &mut [F]) {
        let (a, d, f) = (self.a, self.d, self.n_features());
        for (l, lw) in w.chunks_exact(f).enumerate() {
            for m in 0..a {
                let row = l * a + m;
                let src = &self.source[m * (d + 1)..(m + 1) * (d + 1)];
                for (o, s) in weights[row * d..(row + 1) * d].iter_mut().zip(src) {
                    *o = s.map_or(F::ZERO, |i| lw[i]);
                }
                bias[row] = src[d].map_or(F::ZERO, |i| lw[i]);
            }
        }
    }

    /// The adjoint of [`expand`](Self::expand): adds to `d_w` (`[L, F]`) the gradients of the
    /// standard leaves' weights and biases that copy each shared weight.
    pub fn project<F: Float>(&self, d_weights: &[F], d_bias: &[F], d_w: &mut [F]) {
        let (a, d, f) = (self.a, self.d, self.n_features());
        for (l, gw) in d_w.chunks_exact_mut(f).enumerate() {
            for m in 0..a {
                let row = l * a + m;
                let src = &self.source[m * (d + 1)..(m + 1) * (d + 1)];
                for (&g, s) in d_weights[row * d..(row + 1) * d].iter().zip(src) {
                    if let Some(i) = s {
                        gw[*i] += g;
                    }
                }
                if let Some(i) = src[d] {
                    gw[i] += d_bias[row];
                }
            }
        }
    }

    /// The features of `action` in the state `obs` (`[F]`), for the search.
    pub fn features(&self, obs: &[f32], action: usize, out: &mut [f32]) {
        out.fill(0.0);
        let src = &self.source[action * (self.d + 1)..(action + 1) * (self.d + 1)];
        for (j, s) in src.iter().enumerate() {
            if let Some(i) = s {
                out[*i] += if j < self.d { obs[j] } else { 1.0 };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The expanded leaf of Hanoi's general rule scores each move as the per-move features say,
    /// and `features` reads the same values as the expansion computes.
    #[test]
    fn expansion_scores_every_move_by_its_own_features() {
        let mf = MoveFeatures::hanoi();
        let f = mf.n_features();
        let mut rng = 7u64;
        let mut next = || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (rng >> 40) as f32 / (1u64 << 24) as f32 * 4.0 - 2.0
        };
        let w: Vec<f32> = (0..2 * f).map(|_| next()).collect();
        let (mut weights, mut bias) = (vec![0.0f32; 2 * 6 * 9], vec![0.0f32; 12]);
        mf.expand(&w, &mut weights, &mut bias);
        let obs: Vec<f32> = (0..9).map(|_| next()).collect();
        let mut phi = vec![0.0f32; f];
        for l in 0..2 {
            for m in 0..6 {
                let row = l * 6 + m;
                let expanded = bias[row] + (0..9).map(|j| weights[row * 9 + j] * obs[j]).sum::<f32>();
                mf.features(&obs, m, &mut phi);
                let direct: f32 = (0..f).map(|i| w[l * f + i] * phi[i]).sum();
                assert!(
                    (expanded - direct).abs() < 1e-5,
                    "leaf {l} move {m}: {expanded} vs {direct}"
                );
            }
        }
        // A→C (action 1): X = A, Y = C, Z = B; not cyclic.
        let obs: Vec<f32> = (0..9).map(|j| j as f32).collect();
        mf.features(&obs, 1, &mut phi);
        assert_eq!(phi, [1.0, 7.0, 4.0, 0.0, 6.0, 3.0, 2.0, 8.0, 5.0, 0.0]);
        // C→A (action 4) is cyclic.
        mf.features(&obs, 4, &mut phi);
        assert_eq!(phi[9], 1.0);
    }

    /// `project` is the adjoint of `expand`: ⟨expand(w), g⟩ = ⟨w, project(g)⟩.
    #[test]
    fn projection_is_the_adjoint_of_the_expansion() {
        let mf = MoveFeatures::hanoi();
        let f = mf.n_features();
        let w: Vec<f64> = (0..3 * f).map(|i| (i as f64 * 0.37).sin()).collect();
        let gw: Vec<f64> = (0..3 * 6 * 9).map(|i| (i as f64 * 0.11).cos()).collect();
        let gb: Vec<f64> = (0..3 * 6).map(|i| (i as f64 * 0.53).sin()).collect();
        let (mut weights, mut bias) = (vec![0.0; 3 * 6 * 9], vec![0.0; 18]);
        mf.expand(&w, &mut weights, &mut bias);
        let lhs: f64 = weights.iter().zip(&gw).map(|(a, b)| a * b).sum::<f64>()
            + bias.iter().zip(&gb).map(|(a, b)| a * b).sum::<f64>();
        let mut d_w = vec![0.0; 3 * f];
        mf.project(&gw, &gb, &mut d_w);
        let rhs: f64 = w.iter().zip(&d_w).map(|(a, b)| a * b).sum();
        assert!((lhs - rhs).abs() < 1e-12, "{lhs} vs {rhs}");
    }
}
