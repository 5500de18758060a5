//! How a [`CoverageProblem`](super::CoverageProblem) stores its cover sets: per
//! candidate, the sorted indices of the targets it covers.
//!
//! | storage | bytes per cover | for |
//! |---|---|---|
//! | `Vec<Vec<u32>>` | 4 per target + 24 | the searches and the bound, which walk the sets as slices |
//! | [`RunCovers`] | 8 per run of consecutive targets + 16 | the paper's selective removal, which only counts |
//!
//! A marker's disk crosses each grid row in a few runs of visible cells, and consecutive
//! target cells of a row have consecutive target indices, so a cover of thousands of
//! targets is a few hundred runs: on the 21 000 m² synthetic building (50 221 paper
//! candidates at 4.25 m) the sets take 53 MB as runs and 1.3 GB as plain vectors.
//! Both hold exactly the same sets.

use std::ops::Range;

/// Where [`CoverageProblem::build_stored`](super::CoverageProblem::build_stored) puts
/// each candidate's cover.
pub trait CoverSets {
    /// Storage for `n` candidates, every cover empty.
    fn with_candidates(n: usize) -> Self;

    /// Sets the cover of candidate `k` (`< n`) to `targets`, sorted and distinct. Called
    /// once per candidate, in any order.
    fn set(&mut self, k: usize, targets: &[u32]);

    /// Number of candidates.
    fn candidates(&self) -> usize;

    /// Number of targets candidate `k` covers.
    fn size(&self, k: usize) -> usize;

    /// Calls `f` with every target candidate `k` covers, in increasing order.
    fn for_each_target(&self, k: usize, f: impl FnMut(u32));
}

impl CoverSets for Vec<Vec<u32>> {
    fn with_candidates(n: usize) -> Self {
        vec![Vec::new(); n]
    }

    fn set(&mut self, k: usize, targets: &[u32]) {
        self[k] = targets.to_vec();
    }

    fn candidates(&self) -> usize {
        self.len()
    }

    fn size(&self, k: usize) -> usize {
        self[k].len()
    }

    fn for_each_target(&self, k: usize, f: impl FnMut(u32)) {
        self[k].iter().copied().for_each(f);
    }
}

/// A run of consecutive target indices, `first .. first + len`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Run {
    /// The first target of the run.
    pub first: u32,
    /// Number of targets in the run (at least 1).
    pub len: u32,
}

impl Run {
    /// The targets of the run, as a range of indices.
    #[inline]
    pub fn range(self) -> Range<usize> {
        self.first as usize..self.first as usize + self.len as usize
    }
}

/// Cover sets as runs of consecutive target indices (see the [module docs](self)): one
/// array of runs, and per candidate the span of its runs in it.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RunCovers {
    /// `runs[spans[k].0 .. spans[k].1]` are the runs of candidate `k`, increasing.
    spans: Vec<(usize, usize)>,
    runs: Vec<Run>,
}

impl RunCovers {
    /// The runs of candidate `k`'s cover, increasing and separated by at least one
    /// target it does not cover.
    #[inline]
    pub fn runs(&self, k: usize) -> &[Run] {
        let (a, b) = self.spans[k];
        &self.runs[a..b]
    }

    /// Runs over all candidates.
    pub fn run_count(&self) -> usize {
        self.runs.len()
    }

    /// Memory held, bytes (the used part of the arrays).
    pub fn heap_bytes(&self) -> usize {
        self.spans.len() * std::mem::size_of::<(usize, usize)>()
            + self.runs.len() * std::mem::size_of::<Run>()
    }
}

impl CoverSets for RunCovers {
    fn with_candidates(n: usize) -> Self {
        Self {
            spans: vec![(0, 0); n],
            runs: Vec::new(),
        }
    }

    fn set(&mut self, k: usize, targets: &[u32]) {
        let start = self.runs.len();
        let mut rest = targets.iter().copied();
        if let Some(first) = rest.next() {
            let mut run = Run { first, len: 1 };
            for t in rest {
                if Some(t) == run.first.checked_add(run.len) {
                    run.len += 1;
                } else {
                    self.runs.push(run);
                    run = Run { first: t, len: 1 };
                }
            }
            self.runs.push(run);
        }
        self.spans[k] = (start, self.runs.len());
    }

    fn candidates(&self) -> usize {
        self.spans.len()
    }

    fn size(&self, k: usize) -> usize {
        self.runs(k).iter().map(|r| r.len as usize).sum()
    }

    fn for_each_target(&self, k: usize, mut f: impl FnMut(u32)) {
        for r in self.runs(k) {
            // Inclusive: a run may end at u32::MAX.
            (r.first..=r.first + (r.len - 1)).for_each(&mut f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn targets_of<S: CoverSets>(s: &S, k: usize) -> Vec<u32> {
        let mut v = Vec::new();
        s.for_each_target(k, |t| v.push(t));
        v
    }

    #[test]
    fn runs_hold_the_same_sets_as_vectors() {
        let sets: Vec<Vec<u32>> = vec![
            vec![],
            vec![7],
            vec![0, 1, 2, 3],
            vec![1, 3, 5],
            vec![4, 5, 6, 10, 11, 20, u32::MAX - 1, u32::MAX],
        ];
        // Set in an order other than the candidates', as the spatial build does.
        let order = [3, 0, 4, 1, 2];
        let mut runs = RunCovers::with_candidates(sets.len());
        let mut vecs = <Vec<Vec<u32>>>::with_candidates(sets.len());
        for &k in &order {
            runs.set(k, &sets[k]);
            vecs.set(k, &sets[k]);
        }
        assert_eq!(runs.candidates(), sets.len());
        for (k, set) in sets.iter().enumerate() {
            assert_eq!(&targets_of(&runs, k), set, "runs of {k}");
            assert_eq!(&targets_of(&vecs, k), set, "vector of {k}");
            assert_eq!(runs.size(k), set.len());
            assert_eq!(vecs.size(k), set.len());
        }
        assert_eq!(runs.runs(2), &[Run { first: 0, len: 4 }]);
        assert_eq!(runs.runs(3).len(), 3);
        assert_eq!(runs.runs(4).len(), 4);
        assert_eq!(runs.run_count(), 1 + 1 + 3 + 4);
    }
}
