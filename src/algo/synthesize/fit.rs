//! Exact fits on the training states: leaves that make the plan's action the strict argmax on a
//! set of states (move-shared leaves from an enumerated pool of sparse grid weights, standard
//! leaves by a minimum-L1 linear programme, then pruned and rounded), and linear threshold
//! functions of few features (grid weights, the threshold midway between the two classes).

use microlp::{ComparisonOp, OptimizationDirection, Problem};

use super::candidate::{Leaf, Ltf};
use super::data::TrainingSet;
use crate::policy::program::MoveFeatures;

/// A set of training rows.
#[derive(Clone, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct Bits(Vec<u64>);

impl Bits {
    pub fn new(n: usize) -> Self {
        Bits(vec![0; n.div_ceil(64)])
    }
    pub fn full(n: usize) -> Self {
        let mut b = Bits::new(n);
        (0..n).for_each(|i| b.set(i));
        b
    }
    pub fn set(&mut self, i: usize) {
        self.0[i / 64] |= 1 << (i % 64);
    }
    pub fn has(&self, i: usize) -> bool {
        self.0[i / 64] >> (i % 64) & 1 == 1
    }
    pub fn count(&self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }
    pub fn is_empty(&self) -> bool {
        self.0.iter().all(|&w| w == 0)
    }
    /// Whether every row of `other` is in `self`.
    pub fn contains(&self, other: &Bits) -> bool {
        self.0.iter().zip(&other.0).all(|(a, b)| b & !a == 0)
    }
    pub fn and(&self, other: &Bits) -> Bits {
        Bits(self.0.iter().zip(&other.0).map(|(a, b)| a & b).collect())
    }
    pub fn minus(&self, other: &Bits) -> Bits {
        Bits(self.0.iter().zip(&other.0).map(|(a, b)| a & !b).collect())
    }
    /// A 64-bit FNV-1a hash of the pair (a split's true and false rows): what a search keeps
    /// of the splits it has tried.
    pub fn split_hash(yes: &Bits, no: &Bits) -> u64 {
        yes.0
            .iter()
            .chain([&u64::MAX])
            .chain(&no.0)
            .fold(0xcbf2_9ce4_8422_2325u64, |h, w| {
                w.to_le_bytes()
                    .iter()
                    .fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
            })
    }
    pub fn ones(&self, n: usize) -> impl Iterator<Item = usize> + '_ {
        (0..n).filter(|&i| self.has(i))
    }
}

/// The relative weights of a sparse expression (with signs): small integers, so that printed
/// programs read as `top_B + top_C − 3.4` times a gain.
const GRID: [f32; 4] = [1.0, 2.0, 3.0, 5.0];

/// Every sparse weight vector over `n` slots, smallest first: support 1, 2, … `max_support`,
/// within a support by the sum of |w|; vectors that are a multiple of a smaller one are left
/// out, and support-1 vectors are ±1 (a single weight's size only scales).
pub fn sparse_vectors(n: usize, max_support: usize) -> Vec<Vec<(usize, f32)>> {
    let mut out = Vec::new();
    for support in 1..=max_support.min(n) {
        let mut of_support: Vec<Vec<(usize, f32)>> = Vec::new();
        for slots in combinations(n, support) {
            let grid: &[f32] = if support == 1 { &GRID[..1] } else { &GRID };
            let mut values = vec![Vec::new()];
            for _ in 0..support {
                values = values
                    .into_iter()
                    .flat_map(|v: Vec<f32>| {
                        grid.iter().flat_map(move |&g| {
                            [g, -g].map(|x| {
                                let mut v = v.clone();
                                v.push(x);
                                v
                            })
                        })
                    })
                    .collect();
            }
            for v in values {
                let ints: Vec<u32> = v.iter().map(|x| x.abs() as u32).collect();
                if ints.iter().copied().reduce(gcd).unwrap_or(1) != 1 {
                    continue;
                }
                of_support.push(slots.iter().copied().zip(v).collect());
            }
        }
        // Stable: ties keep the slots' order.
        of_support.sort_by(|a, b| l1(a).total_cmp(&l1(b)));
        out.extend(of_support);
    }
    out
}

fn l1(v: &[(usize, f32)]) -> f32 {
    v.iter().map(|(_, w)| w.abs()).sum()
}

fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// The k-subsets of 0..n in lexicographic order.
fn combinations(n: usize, k: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut idx: Vec<usize> = (0..k).collect();
    if k > n {
        return out;
    }
    loop {
        out.push(idx.clone());
        let Some(i) = (0..k).rev().find(|&i| idx[i] != i + n - k) else {
            return out;
        };
        idx[i] += 1;
        for j in i + 1..k {
            idx[j] = idx[j - 1] + 1;
        }
    }
}

/// Whether `scores` has `action` as its strict argmax.
fn strict_argmax(scores: &[f32], action: usize) -> bool {
    scores
        .iter()
        .enumerate()
        .all(|(a, &s)| a == action || s < scores[action])
}

/// Every move-shared leaf of support ≤ `max_support` over the grid, with the rows it plays
/// right, keeping the smallest leaf per set of rows, smallest first.
pub struct SharedPool {
    pub leaves: Vec<(Vec<f32>, Bits)>,
}

impl SharedPool {
    pub fn new(set: &TrainingSet, moves: &MoveFeatures, max_support: usize) -> Self {
        let (f, a, n) = (moves.n_features(), set.n_actions, set.len());
        // Per row and move, the move's features.
        let mut phi = vec![0.0f32; n * a * f];
        for r in 0..n {
            for m in 0..a {
                moves.features(set.row(r), m, &mut phi[(r * a + m) * f..(r * a + m + 1) * f]);
            }
        }
        let mut seen = std::collections::HashSet::new();
        let mut leaves = Vec::new();
        let mut scores = vec![0.0f32; a];
        for v in sparse_vectors(f, max_support) {
            let mut bits = Bits::new(n);
            for r in 0..n {
                for (m, s) in scores.iter_mut().enumerate() {
                    let p = &phi[(r * a + m) * f..];
                    *s = v.iter().map(|&(i, w)| w * p[i]).sum();
                }
                if strict_argmax(&scores, set.actions[r]) {
                    bits.set(r);
                }
            }
            if !bits.is_empty() && seen.insert(bits.clone()) {
                let mut w = vec![0.0f32; f];
                v.iter().for_each(|&(i, x)| w[i] = x);
                leaves.push((w, bits));
            }
        }
        SharedPool { leaves }
    }

    /// The smallest leaf right on every row of `rows`.
    pub fn covering(&self, rows: &Bits) -> Option<Leaf> {
        self.leaves
            .iter()
            .find(|(_, b)| b.contains(rows))
            .map(|(w, _)| Leaf::Shared(w.clone()))
    }

    /// The leaf right on the most rows of `rows` (the smallest among equals).
    pub fn best_on(&self, rows: &Bits) -> Option<(Leaf, Bits)> {
        let mut best: Option<(usize, usize)> = None;
        for (i, (_, b)) in self.leaves.iter().enumerate() {
            let c = b.and(rows).count();
            if best.is_none_or(|(_, bc)| c > bc) {
                best = Some((i, c));
            }
        }
        best.map(|(i, _)| {
            let (w, b) = &self.leaves[i];
            (Leaf::Shared(w.clone()), b.and(rows))
        })
    }
}

/// Most linear programmes one standard-leaf fit solves while pruning its terms.
const PRUNE_SOLVES: usize = 12;

/// The smallest standard leaf the LP finds right on every row of `rows` (margin 1 between the
/// plan's action and each other action): minimum L1 over the features that vary on those rows,
/// then its smallest terms removed while a fit remains, then rounded to two significant digits
/// where that keeps every row right. With `soft`, rows may be violated at a cost (always a leaf:
/// the best effort when no exact one exists).
pub fn fit_standard(set: &TrainingSet, rows: &[usize], soft: bool) -> Option<Leaf> {
    if rows.is_empty() {
        return None;
    }
    let (d, a) = (set.obs_dim, set.n_actions);
    let varying: Vec<usize> = (0..d)
        .filter(|&j| rows.iter().any(|&r| set.row(r)[j] != set.row(rows[0])[j]))
        .collect();
    // Terms allowed: (action, feature or None for the bias).
    let mut allowed: Vec<(usize, Option<usize>)> = (0..a)
        .flat_map(|x| varying.iter().map(move |&j| (x, Some(j))).chain([(x, None)]))
        .collect();
    let mut best = solve_leaf(set, rows, &allowed, soft)?;
    for _ in 0..PRUNE_SOLVES {
        let mut support: Vec<(usize, f64)> = allowed
            .iter()
            .enumerate()
            .map(|(i, _)| (i, best[i].abs()))
            .filter(|&(_, v)| v > 1e-7)
            .collect();
        if support.len() < allowed.len() {
            // Drop what the optimum left at zero.
            let keep: Vec<usize> = support.iter().map(|&(i, _)| i).collect();
            allowed = keep.iter().map(|&i| allowed[i]).collect();
            best = keep.iter().map(|&i| best[i]).collect();
            continue;
        }
        support.sort_by(|x, y| x.1.total_cmp(&y.1));
        let drop = (support.len() / 3).max(1);
        let trial: Vec<(usize, Option<usize>)> = support[drop..].iter().map(|&(i, _)| allowed[i]).collect();
        match solve_leaf(set, rows, &trial, soft) {
            Some(sol) if !soft => {
                allowed = trial;
                best = sol;
            }
            _ => break,
        }
    }
    let mut w = vec![0.0f32; a * d];
    let mut b = vec![0.0f32; a];
    let place = |w: &mut [f32], b: &mut [f32], round: bool| {
        for (&(x, j), &v) in allowed.iter().zip(&best) {
            let v = if round { two_digits(v) } else { v as f32 };
            match j {
                Some(j) => w[x * d + j] = v,
                None => b[x] = v,
            }
        }
    };
    place(&mut w, &mut b, true);
    let rounded = Leaf::Standard {
        w: w.clone(),
        b: b.clone(),
    };
    if soft || right_on(set, &rounded, rows) {
        return Some(rounded);
    }
    place(&mut w, &mut b, false);
    Some(Leaf::Standard { w, b })
}

fn two_digits(v: f64) -> f32 {
    if v == 0.0 {
        return 0.0;
    }
    let scale = 10f64.powi(1 - v.abs().log10().floor() as i32);
    ((v * scale).round() / scale) as f32
}

/// Whether `leaf` has the plan's action as the strict argmax on every row of `rows`.
pub fn right_on(set: &TrainingSet, leaf: &Leaf, rows: &[usize]) -> bool {
    let mut scores = vec![0.0f32; set.n_actions];
    rows.iter().all(|&r| {
        leaf.scores(set.row(r), None, &mut scores);
        strict_argmax(&scores, set.actions[r])
    })
}

/// The LP of [`fit_standard`] over the `allowed` terms: their values, or None if infeasible.
fn solve_leaf(set: &TrainingSet, rows: &[usize], allowed: &[(usize, Option<usize>)], soft: bool) -> Option<Vec<f64>> {
    let mut lp = Problem::new(OptimizationDirection::Minimize);
    let vars: Vec<_> = allowed
        .iter()
        .map(|_| {
            (
                lp.add_var(1.0, (0.0, f64::INFINITY)),
                lp.add_var(1.0, (0.0, f64::INFINITY)),
            )
        })
        .collect();
    for &r in rows {
        let (obs, target) = (set.row(r), set.actions[r]);
        for other in (0..set.n_actions).filter(|&x| x != target) {
            let mut expr = Vec::new();
            for (&(x, j), &(pos, neg)) in allowed.iter().zip(&vars) {
                let value = j.map_or(1.0, |j| f64::from(obs[j]));
                let sign = if x == target {
                    1.0
                } else if x == other {
                    -1.0
                } else {
                    continue;
                };
                if value != 0.0 {
                    expr.push((pos, sign * value));
                    expr.push((neg, -sign * value));
                }
            }
            if soft {
                expr.push((lp.add_var(100.0, (0.0, f64::INFINITY)), 1.0));
            }
            lp.add_constraint(expr.as_slice(), ComparisonOp::Ge, 1.0);
        }
    }
    let solution = lp.solve().ok()?.into_solution().ok()?;
    Some(
        vars.iter()
            .map(|&(p, n)| solution.var_value(p) - solution.var_value(n))
            .collect(),
    )
}

/// The threshold function over weights `w` that is false on every row of `no` and true on as
/// many rows of `want` as it can: its threshold midway between `no`'s largest projection and
/// the next larger projection of any row in `rows`; with the rows it makes true (None if none
/// of `want`).
pub fn best_threshold(
    set: &TrainingSet,
    w: &[(usize, f32)],
    rows: &[usize],
    no: &Bits,
    want: &Bits,
) -> Option<(Ltf, Bits)> {
    let u = |r: usize| w.iter().map(|&(i, x)| x * set.row(r)[i]).sum::<f32>();
    let floor = rows
        .iter()
        .filter(|&&r| no.has(r))
        .map(|&r| u(r))
        .fold(f32::NEG_INFINITY, f32::max);
    let above = rows
        .iter()
        .map(|&r| u(r))
        .filter(|&x| x > floor + SAME)
        .fold(f32::INFINITY, f32::min);
    if !above.is_finite() {
        return None;
    }
    let theta = if floor.is_finite() {
        (floor + above) / 2.0
    } else {
        above - 1.0
    };
    let ltf = Ltf {
        terms: w.to_vec(),
        bias: -theta,
    };
    let mut yes = Bits::new(set.len());
    for &r in rows {
        if ltf.holds(set.row(r)) {
            yes.set(r);
        }
    }
    (!yes.and(want).is_empty()).then_some((ltf, yes))
}

/// Projections closer than this are one value (1/3 computed two ways), not a gap to split.
const SAME: f32 = 1e-4;

/// Every threshold of weights `w` between two consecutive distinct projections of the rows
/// (midway), as threshold functions.
pub fn thresholds(set: &TrainingSet, w: &[(usize, f32)]) -> Vec<Ltf> {
    let mut u: Vec<f32> = (0..set.len())
        .map(|r| w.iter().map(|&(i, x)| x * set.row(r)[i]).sum())
        .collect();
    u.sort_by(f32::total_cmp);
    u.dedup_by(|b, a| *b - *a < SAME);
    u.windows(2)
        .map(|p| Ltf {
            terms: w.to_vec(),
            bias: -(p[0] + p[1]) / 2.0,
        })
        .collect()
}

/// The smallest |φ| of `ltf` over the training states (its gain saturates the gate there).
pub fn margin(set: &TrainingSet, ltf: &Ltf) -> f32 {
    (0..set.len())
        .map(|r| ltf.value(set.row(r)).abs())
        .fold(f32::INFINITY, f32::min)
        .max(1e-6)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::parse_variants;

    #[test]
    fn sparse_vectors_are_smallest_first_and_reduced() {
        let v = sparse_vectors(3, 2);
        assert_eq!(v[0], vec![(0, 1.0)]);
        assert_eq!(&v[..6].iter().map(|x| x.len()).collect::<Vec<_>>(), &[1; 6]);
        assert!(v.iter().all(|x| x.len() <= 2));
        // (2, 2) is (1, 1) scaled: left out; (2, 3) is kept.
        assert!(!v.contains(&vec![(0, 2.0), (1, 2.0)]));
        assert!(v.contains(&vec![(0, 2.0), (1, -3.0)]));
        assert!(
            v.windows(2)
                .all(|w| w[0].len() < w[1].len() || (w[0].len() == w[1].len() && l1(&w[0]) <= l1(&w[1])))
        );
    }

    /// The LP's leaf plays the plan's action on every row it was fitted on (Stacking 1–2,
    /// standard leaves); a row asking two actions of one state has no leaf.
    #[test]
    fn standard_leaves_fit_exactly_or_not_at_all() {
        let set = TrainingSet::collect(&parse_variants("stacking:1-2").unwrap(), 200, 0).unwrap();
        let all: Vec<usize> = (0..set.len()).collect();
        let leaf = fit_standard(&set, &all, false).expect("one leaf plays stacking 1–2");
        assert!(right_on(&set, &leaf, &all));
        let mut clash = set.clone();
        clash.obs.extend_from_slice(set.row(0));
        clash.actions.push((set.actions[0] + 1) % set.n_actions);
        let rows = [0, clash.len() - 1];
        assert!(fit_standard(&clash, &rows, false).is_none());
        // With a cost per violated row there is always a leaf, right on most rows.
        let mut with_clash: Vec<usize> = all.clone();
        with_clash.push(clash.len() - 1);
        let soft = fit_standard(&clash, &with_clash, true).expect("a best effort");
        let right = with_clash.iter().filter(|&&r| right_on(&clash, &soft, &[r])).count();
        assert!(
            right * 5 >= with_clash.len() * 4,
            "{right} of {} rows right",
            with_clash.len()
        );
    }
}
