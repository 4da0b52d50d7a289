//! The stages of the smallest-first search, each a pure function of the training set and its
//! inputs (so a resumed search repeats nothing and changes nothing):
//! - depth 1: the smallest leaf that plays every plan step;
//! - depth 2, exhaustively: every condition of the space, smallest first (threshold functions
//!   of ≤ `cond_support` features with grid weights and every threshold between two training
//!   values; for GRU cells also the one-bit automata over them: toggles that the function sets
//!   or resets, and a pure toggle), each splitting the plan's states into the then-leaf's and the
//!   else-leaf's, which are fitted exactly;
//! - depths 3 and up, greedily (a decision list, Rivest 1987): each condition in turn takes as
//!   many of the remaining states as one leaf can play.
//!
//! Every program found is scored by playing the training episodes; the best is the one with the
//! most optimal episodes, then the highest return, then the fewest terms.

use std::collections::{BTreeSet, HashSet};

use serde::{Deserialize, Serialize};

use super::candidate::{Candidate, Condition, Leaf, Ltf, Memory, terms};
use super::data::{Score, TrainingSet, score};
use super::fit::{Bits, SharedPool, best_threshold, fit_standard, margin, sparse_vectors, thresholds};
use crate::policy::program::{CellKind, LeafKind, MoveFeatures, ProgramActor};

/// The program space searched.
#[derive(Clone, Debug)]
pub struct Space {
    pub cells: CellKind,
    pub leaf: LeafKind,
    /// The features conditions may read.
    pub cond_features: Vec<usize>,
    pub cond_support: usize,
    pub leaf_support: usize,
    pub max_depth: usize,
    pub max_conditions: usize,
    pub max_fits: usize,
}

/// A program found, with its score and size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Found {
    pub candidate: Candidate,
    pub score: Score,
    pub terms: usize,
    /// The smallest margin of its conditions' inputs over the training states, per unit of
    /// their weights' L1 norm (the distance of the nearest state from a threshold).
    pub margin: f32,
    /// Which stage found it.
    pub stage: String,
}

impl Found {
    /// Depth, terms, optimal episodes, episodes and return, as text (a metrics row's columns).
    pub fn columns(&self) -> [String; 5] {
        [
            (self.candidate.conditions.len() + 1).to_string(),
            self.terms.to_string(),
            self.score.optimal.to_string(),
            self.score.episodes.to_string(),
            self.score.total_return.to_string(),
        ]
    }

    /// Better: more optimal training episodes, then a higher return, then fewer terms, then a
    /// larger margin (among thresholds that split the training states alike, the one midway
    /// in the widest gap, as a maximum-margin classifier).
    pub fn beats(&self, other: &Found) -> bool {
        let key = |f: &Found| {
            (
                f.score.optimal,
                f.score.total_return,
                -(f.terms as f64),
                f64::from(f.margin),
            )
        };
        key(self) > key(other)
    }
}

/// The search over one training set.
pub struct Searcher {
    pub set: TrainingSet,
    pub space: Space,
    pool: Option<SharedPool>,
    /// Depth 2's conditions, smallest first.
    pub conditions: Vec<Condition>,
}

/// A greedy decision list under construction.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Greedy {
    pub conditions: Vec<Condition>,
    pub then: Vec<Leaf>,
    /// The rows no condition has taken yet (None before the first position).
    pub rest: Option<Bits>,
    pub done: bool,
}

impl Searcher {
    pub fn new(set: TrainingSet, space: Space) -> Self {
        let moves = (space.leaf == LeafKind::Shared)
            .then(|| MoveFeatures::for_sizes(set.obs_dim, set.n_actions))
            .flatten();
        let pool = moves.as_ref().map(|m| SharedPool::new(&set, m, space.leaf_support));
        let conditions = depth_two_conditions(&set, &space);
        Searcher {
            set,
            space,
            pool,
            conditions,
        }
    }

    fn all_rows(&self) -> Bits {
        Bits::full(self.set.len())
    }

    /// The smallest leaf right on every row of `rows`.
    fn fit_leaf(&self, rows: &Bits, fits: &mut usize) -> Option<Leaf> {
        match &self.pool {
            Some(pool) => pool.covering(rows),
            None => {
                *fits += 1;
                let rows: Vec<usize> = rows.ones(self.set.len()).collect();
                fit_standard(&self.set, &rows, false)
            }
        }
    }

    /// The program as an actor, and its size.
    pub fn build(&self, c: &Candidate) -> ProgramActor {
        let margins: Vec<f32> = c.conditions.iter().map(|c| margin(&self.set, &c.input)).collect();
        c.build(
            self.space.cells,
            self.space.leaf,
            (self.set.obs_dim, self.set.n_actions),
            &margins,
        )
    }

    /// What `c` reads on the training states: its value per distinct state (no memory), or at
    /// every step of every plan chunk.
    fn trace(&self, c: &Condition) -> Vec<bool> {
        if c.memory == Memory::Feed {
            return (0..self.set.len())
                .map(|r| c.reads(c.next(0, self.set.row(r))))
                .collect();
        }
        let mut out = Vec::new();
        for seq in &self.set.sequences {
            let mut h = 0i8;
            for &r in seq {
                h = c.next(h, self.set.row(r as usize));
                out.push(c.reads(h));
            }
        }
        out
    }

    /// `c` with each condition's threshold moved to the middle of the widest gap that reads
    /// every training state alike (what plays on the training episodes does not change; the
    /// unseen states are judged by the maximum-margin threshold).
    fn widen(&self, mut c: Candidate) -> Candidate {
        for cond in &mut c.conditions {
            if cond.input.terms.is_empty() {
                continue;
            }
            let trace = self.trace(cond);
            let mut best = (margin(&self.set, &cond.input), cond.input.clone());
            for ltf in thresholds(&self.set, &cond.input.terms) {
                let trial = Condition {
                    input: ltf.clone(),
                    ..cond.clone()
                };
                let m = margin(&self.set, &ltf);
                if m > best.0 && self.trace(&trial) == trace {
                    best = (m, ltf);
                }
            }
            cond.input = best.1;
        }
        c
    }

    /// Score a program by playing the training episodes (its thresholds widened first).
    pub fn judge(&self, c: Candidate, stage: &str) -> anyhow::Result<Found> {
        let c = self.widen(c);
        let mut actor = self.build(&c);
        let score = score(&self.set, &mut actor)?;
        let margin = c
            .conditions
            .iter()
            .map(|c| margin(&self.set, &c.input) / c.input.terms.iter().map(|t| t.1.abs()).sum::<f32>().max(1.0))
            .fold(f32::INFINITY, f32::min);
        Ok(Found {
            terms: terms(&actor),
            margin: if margin.is_finite() { margin } else { 0.0 },
            candidate: c,
            score,
            stage: stage.into(),
        })
    }

    /// Depth 1: one leaf for every plan step.
    pub fn depth_one(&self) -> Option<Candidate> {
        let mut fits = 0;
        self.fit_leaf(&self.all_rows(), &mut fits).map(|els| Candidate {
            conditions: Vec::new(),
            then: Vec::new(),
            els,
        })
    }

    /// The rows where `c` is true at some step of the plans, and where it is false at some step.
    fn split(&self, c: &Condition) -> (Bits, Bits) {
        let n = self.set.len();
        let (mut yes, mut no) = (Bits::new(n), Bits::new(n));
        if c.memory == Memory::Feed {
            for r in 0..n {
                let h = c.next(0, self.set.row(r));
                if c.reads(h) { yes.set(r) } else { no.set(r) }
            }
            return (yes, no);
        }
        for seq in &self.set.sequences {
            let mut h = 0i8;
            for &r in seq {
                h = c.next(h, self.set.row(r as usize));
                if c.reads(h) {
                    yes.set(r as usize)
                } else {
                    no.set(r as usize)
                }
            }
        }
        (yes, no)
    }

    /// Depth 2 over the conditions `range` of [`conditions`](Self::conditions): every one that
    /// splits the plan's states into two sets a leaf each can play (`seen` holds the splits
    /// already tried; `fits` counts the linear programmes solved).
    pub fn depth_two(
        &self,
        range: std::ops::Range<usize>,
        seen: &mut BTreeSet<u64>,
        fits: &mut usize,
    ) -> Vec<Candidate> {
        let mut out = Vec::new();
        for c in &self.conditions[range] {
            let (yes, no) = self.split(c);
            if yes.is_empty() || no.is_empty() || !seen.insert(Bits::split_hash(&yes, &no)) {
                continue;
            }
            if self.pool.is_none() && *fits >= self.space.max_fits {
                break;
            }
            let Some(then) = self.fit_leaf(&yes, fits) else {
                continue;
            };
            let Some(els) = self.fit_leaf(&no, fits) else { continue };
            out.push(Candidate {
                conditions: vec![c.clone()],
                then: vec![then],
                els,
            });
        }
        out
    }

    /// One position of the greedy decision list: the final leaf if one plays every remaining
    /// row (or the list is as deep as allowed), else the condition and leaf that take the most
    /// remaining rows. Returns the finished program once there is one.
    pub fn greedy_step(&self, g: &mut Greedy) -> Option<Candidate> {
        let n = self.set.len();
        let rest = g.rest.clone().unwrap_or_else(|| self.all_rows());
        let mut fits = 0;
        let last = g.conditions.len() + 2 >= self.space.max_depth;
        let finish = |g: &mut Greedy, els: Leaf| {
            g.done = true;
            Some(Candidate {
                conditions: g.conditions.clone(),
                then: g.then.clone(),
                els,
            })
        };
        if let Some(els) = self.fit_leaf(&rest, &mut fits) {
            return finish(g, els);
        }
        let taken = if last { None } else { self.best_split(&rest) };
        let Some((ltf, leaf, yes)) = taken else {
            let els = self.best_effort(&rest)?;
            return finish(g, els);
        };
        g.conditions.push(Condition {
            memory: Memory::Feed,
            input: ltf,
            negate: false,
        });
        g.then.push(leaf);
        g.rest = Some(rest.minus(&yes));
        let _ = n;
        None
    }

    /// A leaf for rows no leaf plays all of: the one right on the most (move-shared), or the
    /// LP's with a cost per violated row (standard).
    fn best_effort(&self, rows: &Bits) -> Option<Leaf> {
        match &self.pool {
            Some(pool) => pool.best_on(rows).map(|(l, _)| l),
            None => {
                let rows: Vec<usize> = rows.ones(self.set.len()).collect();
                fit_standard(&self.set, &rows, true)
            }
        }
    }

    /// The threshold function and leaf that take the most rows of `rest` (the function false
    /// wherever the leaf is wrong), and the rows taken.
    fn best_split(&self, rest: &Bits) -> Option<(Ltf, Leaf, Bits)> {
        let n = self.set.len();
        let rows: Vec<usize> = rest.ones(n).collect();
        let vectors = sparse_vectors(self.space.cond_features.len(), self.space.cond_support.min(2));
        let vectors: Vec<Vec<(usize, f32)>> = vectors
            .into_iter()
            .map(|v| v.into_iter().map(|(i, w)| (self.space.cond_features[i], w)).collect())
            .collect();
        let mut best: Option<(usize, Ltf, Leaf, Bits)> = None;
        let mut consider = |cover: usize, ltf: Ltf, leaf: Leaf, yes: Bits| {
            if best.as_ref().is_none_or(|(c, ..)| cover > *c) {
                best = Some((cover, ltf, leaf, yes));
            }
        };
        match &self.pool {
            Some(pool) => {
                let mut tried = HashSet::new();
                for (w, bits) in &pool.leaves {
                    let right = bits.and(rest);
                    if right.is_empty() || !tried.insert(right.clone()) {
                        continue;
                    }
                    let wrong = rest.minus(&right);
                    for v in &vectors {
                        if let Some((ltf, yes)) = best_threshold(&self.set, v, &rows, &wrong, &right) {
                            let taken = yes.and(rest);
                            consider(taken.count(), ltf, Leaf::Shared(w.clone()), taken);
                        }
                    }
                }
            }
            None => {
                // Each single feature in both directions: the rows above a threshold are nested,
                // so the largest a leaf can play is found by bisection.
                let mut fits = 0;
                for v in vectors.iter().filter(|v| v.len() == 1) {
                    let u = |r: usize| v[0].1 * self.set.row(r)[v[0].0];
                    let mut order = rows.clone();
                    order.sort_by(|&a, &b| u(b).total_cmp(&u(a)));
                    // Cut points: where the projection changes.
                    let cuts: Vec<usize> = (1..=order.len())
                        .filter(|&i| i == order.len() || u(order[i]) < u(order[i - 1]))
                        .collect();
                    let (mut lo, mut hi, mut got) = (0usize, cuts.len(), None);
                    while lo < hi && fits < self.space.max_fits {
                        let mid = (lo + hi) / 2;
                        fits += 1;
                        match fit_standard(&self.set, &order[..cuts[mid]], false) {
                            Some(leaf) => {
                                got = Some((mid, leaf));
                                lo = mid + 1;
                            }
                            None => hi = mid,
                        }
                    }
                    let Some((mid, leaf)) = got else { continue };
                    let cut = cuts[mid];
                    let above = u(order[cut - 1]);
                    let below = order.get(cut).map_or(above - 2.0, |&r| u(r));
                    let ltf = Ltf {
                        terms: v.clone(),
                        bias: -(above + below) / 2.0,
                    };
                    let mut yes = Bits::new(n);
                    order[..cut].iter().for_each(|&r| yes.set(r));
                    consider(cut, ltf, leaf, yes);
                }
            }
        }
        best.map(|(_, l, leaf, yes)| (l, leaf, yes))
    }
}

/// Depth 2's conditions, smallest first, at most `max_conditions`: for GRU cells the pure
/// toggles, then per threshold function (by support, then weight) its automata.
fn depth_two_conditions(set: &TrainingSet, space: &Space) -> Vec<Condition> {
    let memories: &[(Memory, bool)] = match space.cells {
        CellKind::Linear => &[(Memory::Feed, false)],
        CellKind::Gru => &[
            (Memory::Feed, false),
            (Memory::SetAt, false),
            (Memory::SetAt, true),
            (Memory::ResetAt, false),
            (Memory::ResetAt, true),
        ],
    };
    let mut out = Vec::new();
    if space.cells == CellKind::Gru {
        for negate in [false, true] {
            out.push(Condition {
                memory: Memory::SetAt,
                input: Ltf::never(),
                negate,
            });
        }
    }
    for v in sparse_vectors(space.cond_features.len(), space.cond_support) {
        let v: Vec<(usize, f32)> = v.into_iter().map(|(i, w)| (space.cond_features[i], w)).collect();
        for ltf in thresholds(set, &v) {
            for &(memory, negate) in memories {
                if out.len() >= space.max_conditions {
                    return out;
                }
                out.push(Condition {
                    memory,
                    input: ltf.clone(),
                    negate,
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::parse_variants;
    use crate::policy::{Actor, argmax};

    /// The actor a condition compiles to reads, at every step of every plan chunk, what the
    /// automaton reads: its then-leaf (action 0) exactly where the automaton's bit holds.
    #[test]
    fn compiled_conditions_play_as_their_automata() {
        let set = TrainingSet::collect(&parse_variants("hanoi:1-4").unwrap(), 120, 1).unwrap();
        let space = Space {
            cells: CellKind::Gru,
            leaf: LeafKind::Standard,
            cond_features: (0..9).collect(),
            cond_support: 2,
            leaf_support: 1,
            max_depth: 2,
            max_conditions: 5000,
            max_fits: 1,
        };
        let searcher = Searcher::new(set.clone(), space);
        let bias = |a: usize| {
            let mut b = vec![0.0f32; 6];
            b[a] = 1.0;
            Leaf::Standard { w: vec![0.0; 54], b }
        };
        let mut kinds = HashSet::new();
        for c in searcher.conditions.iter().step_by(7) {
            let cand = Candidate {
                conditions: vec![c.clone()],
                then: vec![bias(0)],
                els: bias(1),
            };
            let mut actor = searcher.build(&cand);
            let trace = searcher.trace(c);
            // A memoryless condition's trace is per distinct state; the actor's, per step.
            let want: Vec<bool> = match c.memory {
                Memory::Feed => set.sequences.iter().flatten().map(|&r| trace[r as usize]).collect(),
                _ => trace,
            };
            let mut got = Vec::new();
            let mut probs = [0.0f32; 6];
            for seq in &set.sequences {
                actor.reset_state();
                for &r in seq {
                    actor.probs(set.row(r as usize), &mut probs);
                    got.push(argmax(&probs) == 0);
                }
            }
            assert_eq!(got, want, "{c:?}");
            kinds.insert((
                format!("{:?}", c.memory),
                c.negate,
                want.iter().any(|&b| b) && want.iter().any(|&b| !b),
            ));
        }
        // Every automaton, both readings, and conditions that are true and false, were tested.
        assert!(kinds.len() >= 5 && kinds.iter().any(|k| k.2), "{kinds:?}");
    }
}
