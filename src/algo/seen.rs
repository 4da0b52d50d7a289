//! The range of every observation feature over the states a learner saw: the features that
//! never varied in training are recorded with the checkpoint (their weights could not learn
//! anything the bias could not: `eval --fold-unseen`), and the range is a program's input clip
//! (`program.clip_to_seen`).

use crate::policy::program::InputClip;

/// Per feature, the smallest and largest value seen.
#[derive(Clone, Debug, PartialEq)]
pub struct SeenFeatures {
    pub lo: Vec<f32>,
    pub hi: Vec<f32>,
}

impl SeenFeatures {
    /// Nothing seen yet over `d` features.
    pub fn new(d: usize) -> Self {
        Self {
            lo: vec![f32::INFINITY; d],
            hi: vec![f32::NEG_INFINITY; d],
        }
    }

    /// Widen the ranges by one observation.
    #[inline]
    pub fn observe(&mut self, obs: &[f32]) {
        for ((lo, hi), &x) in self.lo.iter_mut().zip(self.hi.iter_mut()).zip(obs) {
            *lo = lo.min(x);
            *hi = hi.max(x);
        }
    }

    /// Widen by another learner's ranges.
    pub fn merge(&mut self, other: &SeenFeatures) {
        self.observe(&other.lo);
        self.observe(&other.hi);
    }

    /// Per feature the smallest and the largest value, if every feature was seen at least once.
    pub fn range(&self) -> Option<InputClip> {
        let seen = self.lo.iter().zip(&self.hi).all(|(lo, hi)| lo <= hi);
        seen.then(|| InputClip {
            lo: self.lo.clone(),
            hi: self.hi.clone(),
        })
    }

    /// The features that took one value only, with that value (none if nothing was seen).
    pub fn constant(&self) -> Vec<(usize, f32)> {
        self.lo
            .iter()
            .zip(&self.hi)
            .enumerate()
            .filter(|(_, (lo, hi))| lo == hi)
            .map(|(i, (lo, _))| (i, *lo))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_features_are_those_that_never_moved() {
        let mut s = SeenFeatures::new(3);
        assert!(s.constant().is_empty(), "nothing seen: nothing known to be constant");
        s.observe(&[0.0, 1.0, -1.0]);
        s.observe(&[0.5, 1.0, -1.0]);
        let mut t = SeenFeatures::new(3);
        t.observe(&[0.0, 1.0, 0.25]);
        assert_eq!(s.constant(), [(1, 1.0), (2, -1.0)]);
        let want = InputClip {
            lo: vec![0.0, 1.0, -1.0],
            hi: vec![0.5, 1.0, -1.0],
        };
        assert_eq!(s.range(), Some(want));
        assert_eq!(SeenFeatures::new(2).range(), None, "nothing seen: no range");
        s.merge(&t);
        assert_eq!(s.constant(), [(1, 1.0)]);
        assert_eq!((s.lo[2], s.hi[2]), (-1.0, 0.25));
    }
}
