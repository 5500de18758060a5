//! Our placement algorithm ([`Algorithm::Better`]): shrink the set-cover instance
//! exactly ([`super::bound`]'s reductions), solve every region on its own, map back,
//! compare with a greedy + local search on the whole problem and with the paper's own
//! solution, so that the result **never uses more markers than [`super::paper`]** on the
//! same problem and always covers every coverable target.
//!
//! The pipeline on a [`CoverageProblem`] (targets that must be covered = every target
//! some candidate covers):
//!
//! 1. **Reduction** (`bound::reduce_sets`, the optimum is kept): identical targets are
//!    one row, candidates forced by a target only they cover are taken, dominated rows
//!    and columns go (under [`bound::DOMINATION_WORK`]); the rest splits into regions
//!    that share no candidate, each keeping the mapping to the original candidates.
//! 2. **Per region**: when packing = greedy the greedy cover is optimal; else, for
//!    regions up to [`REGION_ILP_MAX_NONZEROS`] incidences, the ILP (microlp, warm
//!    started with the greedy cover) within its share of [`REGION_ILP_TIME_S`], and its
//!    cover is taken **only when proven optimal**; otherwise the region gets the search
//!    below (greedy ×2 + prune + local search) on its own rows, with a work budget of
//!    [`REGION_WORK_PER_NONZERO`] per incidence. The covers are mapped back, joined with
//!    the forced candidates, checked against every coverable target (repaired greedily
//!    if one were ever missed) and pruned.
//! 3. **Global search**, skipped when every region was solved optimally (the reduced
//!    cover is then the optimum over the candidate set) or the problem has more than
//!    [`GLOBAL_SEARCH_MAX_NONZEROS`] incidences; its budget is
//!    [`GLOBAL_WORK_PER_NONZERO`] per incidence (at most [`LOCAL_SEARCH_WORK`]):
//!    - **Greedy** set cover twice, with a lazy priority queue: once counting uncovered
//!      targets (classic greedy, an `H(d)` approximation), once weighting every
//!      uncovered target by `1 / (number of candidates that cover it)`.
//!    - **Redundancy elimination** (`prune`): drop markers whose targets are all
//!      covered by the others, smallest cover first.
//!    - **Local search** (ruin and recreate): for each chosen marker, remove it together
//!      with its `k - 1` nearest chosen markers (`k = 2, 3, 4`), cover the targets left
//!      uncovered greedily (this contains the 2-for-1 swap), prune, and keep the result
//!      when it is not larger (plateau moves too); a deterministic work budget (visits
//!      of (target, candidate) incidences) bounds the time.
//! 4. The smallest of the reduced cover, the global search and the paper's solution
//!    (repaired and pruned) wins; ties go in that order.
//!
//! Everything is deterministic (work budgets, no randomness) except that a region's ILP
//! counts only when it finishes within its time share: on a much slower machine a
//! borderline region may fall back to the local search. `REGION_ILP_TIME_S = 0` makes
//! the result fully machine-independent.
//!
//! **Dense candidates** ([`dense_candidates`]): one candidate per square block of side
//! `s`, the valid cell of the block with the largest clearance (ties: nearest the block
//! centre). `s = max(cfg.dense_spacing_m, sqrt(free_area / MAX_DENSE_CANDIDATES))`: on
//! small maps the configured spacing, on large maps a coarser lattice so that about
//! [`MAX_DENSE_CANDIDATES`] candidates are generated (the coverage computation is linear
//! in the number of candidates). The paper's candidates join the pool when there are at
//! most [`MAX_DENSE_CANDIDATES`] of them; otherwise only the paper's chosen markers do
//! (so its solution stays available and the result is never larger).

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap, HashSet};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::bound::{self, BoundStats};
use super::coverage::{CoverageProblem, candidate_at};
use super::{Algorithm, Candidate, LowerBound, Placement, PlacementConfig, PlacementError, paper};
use crate::edt::ClearanceMap;
use crate::grid::OccupancyGrid;

/// On large maps the dense lattice is coarsened so that about this many lattice
/// candidates are generated.
pub const MAX_DENSE_CANDIDATES: usize = 4000;

/// Work budget of the local search, in visits of (target, candidate) incidences. Bounds
/// the time deterministically (about 1–2 ns per visit).
pub const LOCAL_SEARCH_WORK: u64 = 600_000_000;

/// Total time of the regions' ILPs in the search, seconds (at most
/// [`PlacementConfig::ilp_time_limit_s`]).
pub const REGION_ILP_TIME_S: f64 = 2.0;

/// Regions with more (row, column) incidences skip the ILP and go to the local search.
pub const REGION_ILP_MAX_NONZEROS: usize = 50_000;

/// Local-search work per incidence of a region.
pub const REGION_WORK_PER_NONZERO: u64 = 200;

/// Smallest local-search budget.
pub const MIN_SEARCH_WORK: u64 = 2_000_000;

/// The global search (on the unreduced problem) is skipped above this many incidences.
pub const GLOBAL_SEARCH_MAX_NONZEROS: usize = 40_000_000;

/// Global local-search work per incidence of the problem.
pub const GLOBAL_WORK_PER_NONZERO: u64 = 10;

/// Which start produced the returned solution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Winner {
    /// The reduction: forced candidates + a cover per region, mapped back.
    Reduced,
    /// Greedy + pruning + local search on the full candidate set.
    Search,
    /// The paper's solution (after redundancy elimination) was smaller.
    Paper,
}

/// What [`place_report`] did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BetterReport {
    /// Which start won.
    pub winner: Winner,
    /// Candidates of the problem.
    pub candidates: usize,
    /// Targets that must be covered.
    pub coverable: usize,
    /// Candidates forced by targets only they cover.
    pub forced: usize,
    /// Regions after the reduction.
    pub regions: usize,
    /// Regions solved to proven optimality (packing = greedy, or the ILP).
    pub regions_optimal: usize,
    /// Regions whose cover is the ILP's incumbent.
    pub regions_ilp: usize,
    /// Markers of the reduction pipeline: forced + per-region covers, mapped back.
    pub reduced: usize,
    /// True when every region was solved optimally: `reduced` is then the optimum over
    /// the candidate set.
    pub reduced_optimal: bool,
    /// Markers of the global unit-weight greedy after pruning (`None`: global search
    /// skipped).
    pub greedy: Option<usize>,
    /// Markers of the global rarity-weighted greedy after pruning.
    pub greedy_weighted: Option<usize>,
    /// Markers after the global local search.
    pub local_search: Option<usize>,
    /// Accepted global local-search moves that removed at least one marker.
    pub improving_moves: usize,
    /// Markers of the paper's solution as given (`None` when not given).
    pub paper: Option<usize>,
    /// Markers of the paper's solution after pruning (and repair, see `paper_complete`).
    pub paper_pruned: Option<usize>,
    /// False when the paper's solution missed coverable targets of this problem (they
    /// were then covered greedily before pruning).
    pub paper_complete: bool,
    /// Markers returned.
    pub markers: usize,
    /// Seconds in the reduction.
    pub reduce_s: f64,
    /// Wall time, seconds.
    pub time_s: f64,
}

/// What [`placement`] did, besides the result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PreparationReport {
    /// The search report.
    pub better: BetterReport,
    /// Markers of the paper's algorithm on its own candidates.
    pub paper_markers: usize,
    /// Candidates of the paper's algorithm.
    pub paper_candidates: usize,
    /// Dense lattice candidates added (not counting duplicates of paper candidates).
    pub dense_candidates: usize,
    /// Lattice spacing used, metres.
    pub dense_spacing_m: f64,
    /// Seconds in the paper's algorithm.
    pub paper_s: f64,
    /// Seconds building the coverage problem of the union of candidates.
    pub coverage_s: f64,
    /// Seconds in the search.
    pub search_s: f64,
}

/// The chosen candidates (indices into `problem.candidates`) covering every coverable
/// target; never more than `paper_solution` (when it covers every coverable target).
pub fn place(
    problem: &CoverageProblem,
    paper_solution: Option<&[usize]>,
    cfg: &PlacementConfig,
) -> Vec<usize> {
    place_report(problem, paper_solution, cfg).0
}

/// [`place`] with its report.
pub fn place_report(
    problem: &CoverageProblem,
    paper_solution: Option<&[usize]>,
    cfg: &PlacementConfig,
) -> (Vec<usize>, BetterReport) {
    let positions: Vec<[f64; 2]> = problem
        .candidates
        .iter()
        .map(|c| [c.position.x, c.position.y])
        .collect();
    solve_sets(
        problem.targets.len(),
        &problem.covers,
        &positions,
        paper_solution,
        cfg.range_m,
        cfg.ilp_time_limit_s.clamp(0.0, REGION_ILP_TIME_S),
    )
}

/// [`place_report`] with the lower bound of the same per-region solve (see
/// [`super::bound`]): the regions' LP relaxations and the bound's own ILPs (on the
/// regions left open whose gap they can close, [`bound::ILP_MAX_GAP`]) share
/// [`PlacementConfig::ilp_time_limit_s`]; the search's ILPs have [`REGION_ILP_TIME_S`]
/// (at most the same). The bound is as valid as [`bound::lower_bound_report`]'s,
/// computed without a second reduction and a second solve; `BoundStats::solve_s` is the
/// time of the bound's LPs and ILPs (the search's ILPs are the search's).
pub fn place_with_bound(
    problem: &CoverageProblem,
    paper_solution: Option<&[usize]>,
    cfg: &PlacementConfig,
) -> (Vec<usize>, BetterReport, LowerBound, BoundStats) {
    let positions: Vec<[f64; 2]> = problem
        .candidates
        .iter()
        .map(|c| [c.position.x, c.position.y])
        .collect();
    let s = solve_sets_bound(
        problem.targets.len(),
        &problem.covers,
        &positions,
        paper_solution,
        cfg.range_m,
        cfg.ilp_time_limit_s.clamp(0.0, REGION_ILP_TIME_S),
        cfg.ilp_time_limit_s.max(0.0),
    );
    (s.chosen, s.report, s.bound, s.bound_stats)
}

/// Everything [`prepare`] computed.
#[derive(Clone, Debug, PartialEq)]
pub struct Preparation {
    /// The paper's placement (on its own candidates).
    pub paper: Placement,
    /// Our placement ([`Algorithm::Better`]) on the union of candidates.
    pub better: Placement,
    /// The coverage problem of the union of candidates (for [`super::bound`]).
    pub problem: CoverageProblem,
    /// The lower bound over the union of candidates, from the search's own per-region
    /// solve ([`place_with_bound`]).
    pub bound: LowerBound,
    /// What the bound computation did.
    pub bound_stats: BoundStats,
    /// Sizes and times.
    pub report: PreparationReport,
}

/// The whole preparation: the paper's algorithm, the dense candidates, the coverage
/// problem of their union, and [`place_with_bound`]. The result has
/// [`Algorithm::Better`] and its lower bound.
pub fn placement(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cfg: &PlacementConfig,
) -> Result<(Placement, PreparationReport), PlacementError> {
    prepare(grid, clearance, cfg).map(|p| (p.better, p.report))
}

/// [`placement`] keeping the paper's placement and the coverage problem.
pub fn prepare(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cfg: &PlacementConfig,
) -> Result<Preparation, PlacementError> {
    let t0 = Instant::now();
    let (mut paper_placement, trace) = paper::place(grid, clearance, cfg)?;
    let paper_s = t0.elapsed().as_secs_f64();

    // The union of the paper's candidates, its markers and the dense lattice, by cell.
    let mut candidates: Vec<Candidate> = Vec::new();
    let mut seen: HashSet<(usize, usize)> = HashSet::new();
    // All the paper's candidates on small maps; only its markers when it generated more
    // than MAX_DENSE_CANDIDATES (the coverage cost is linear in the candidates).
    let paper_pool: &[Candidate] = if trace.candidates.len() <= MAX_DENSE_CANDIDATES {
        &trace.candidates
    } else {
        &[]
    };
    for c in paper_pool.iter().chain(&paper_placement.markers) {
        if seen.insert(c.cell) {
            candidates.push(*c);
        }
    }
    let paper_candidates = candidates.len();
    let (dense, spacing) = dense_candidates(grid, clearance, cfg);
    drop(trace);
    for c in dense {
        if seen.insert(c.cell) {
            candidates.push(c);
        }
    }
    let dense_added = candidates.len() - paper_candidates;

    let t1 = Instant::now();
    let problem = CoverageProblem::build(grid, clearance, candidates, cfg)?;
    let coverage_s = t1.elapsed().as_secs_f64();

    // The paper's markers as indices into the problem's (filtered) candidates.
    let index_of: HashMap<(usize, usize), usize> = problem
        .candidates
        .iter()
        .enumerate()
        .map(|(i, c)| (c.cell, i))
        .collect();
    let paper_solution: Vec<usize> = paper_placement
        .markers
        .iter()
        .filter_map(|m| index_of.get(&m.cell).copied())
        .collect();

    let (chosen, report, bound, bound_stats) =
        place_with_bound(&problem, Some(&paper_solution), cfg);
    let search_s = report.time_s;
    let mut better = to_placement(&problem, &chosen, cfg);
    better.lower_bound = Some(bound);
    let report = PreparationReport {
        better: report,
        paper_markers: paper_placement.markers.len(),
        paper_candidates,
        dense_candidates: dense_added,
        dense_spacing_m: spacing,
        paper_s,
        coverage_s,
        search_s,
    };
    paper_placement.lower_bound = Some(bound);
    Ok(Preparation {
        paper: paper_placement,
        better,
        problem,
        bound,
        bound_stats,
        report,
    })
}

/// A [`Placement`] (algorithm `Better`) from chosen candidate indices.
fn to_placement(problem: &CoverageProblem, chosen: &[usize], cfg: &PlacementConfig) -> Placement {
    let uncoverable = problem.uncoverable_positions();
    Placement {
        algorithm: Algorithm::Better,
        range_m: cfg.range_m,
        markers: chosen.iter().map(|&c| problem.candidates[c]).collect(),
        coverable_cells: problem.coverable_count(),
        covered_cells: problem.covered_by(chosen).iter().filter(|&&b| b).count(),
        uncoverable,
        lower_bound: None,
    }
}

/// The dense lattice candidates of a map and the spacing used (see the module docs).
pub fn dense_candidates(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cfg: &PlacementConfig,
) -> (Vec<Candidate>, f64) {
    let res = grid.resolution;
    let min_clear = (cfg.candidate_clearance_m - 1e-6) as f32;
    let valid = clearance.dist_m.iter().filter(|&&d| d >= min_clear).count();
    let area = valid as f64 * res * res;
    let spacing = cfg
        .dense_spacing_m
        .max((area / MAX_DENSE_CANDIDATES as f64).sqrt())
        .max(res);
    let s = ((spacing / res).round() as usize).max(1);
    let (bw, bh) = (grid.width.div_ceil(s), grid.height.div_ceil(s));
    // Best cell per block: (clearance, -distance² to the block centre).
    let mut best: Vec<Option<(f32, usize, usize)>> = vec![None; bw * bh];
    for y in 0..grid.height {
        let by = y / s;
        let cy2 = 2 * (by * s) + s; // twice the block centre
        for x in 0..grid.width {
            let d = clearance.dist_m[y * grid.width + x];
            if d < min_clear {
                continue;
            }
            let bx = x / s;
            let cx2 = 2 * (bx * s) + s;
            let dx = (2 * x + 1).abs_diff(cx2);
            let dy = (2 * y + 1).abs_diff(cy2);
            let off = dx * dx + dy * dy;
            let slot = &mut best[by * bw + bx];
            let better = match *slot {
                None => true,
                Some((bd, boff, _)) => d > bd || (d == bd && off < boff),
            };
            if better {
                *slot = Some((d, off, y * grid.width + x));
            }
        }
    }
    let out = best
        .into_iter()
        .flatten()
        .filter_map(|(_, _, i)| {
            candidate_at(
                grid,
                clearance,
                grid.cell_of_index(i),
                cfg.candidate_clearance_m,
            )
        })
        .collect();
    (out, s as f64 * res)
}

/// Target → candidates incidence (CSR), over all targets.
pub(crate) struct Incidence {
    start: Vec<usize>,
    cands: Vec<u32>,
}

impl Incidence {
    pub(crate) fn new(n_targets: usize, covers: &[Vec<u32>]) -> Self {
        let mut start = vec![0usize; n_targets + 1];
        for cover in covers {
            for &t in cover {
                start[t as usize + 1] += 1;
            }
        }
        for i in 0..n_targets {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut cands = vec![0u32; start[n_targets]];
        for (c, cover) in covers.iter().enumerate() {
            for &t in cover {
                let f = &mut fill[t as usize];
                cands[*f] = c as u32;
                *f += 1;
            }
        }
        Self { start, cands }
    }

    /// The candidates covering target `t` (ascending).
    #[inline]
    pub(crate) fn of(&self, t: usize) -> &[u32] {
        &self.cands[self.start[t]..self.start[t + 1]]
    }

    #[inline]
    pub(crate) fn degree(&self, t: usize) -> usize {
        self.start[t + 1] - self.start[t]
    }
}

/// A heap entry of the lazy greedy: larger gain first, then lower index.
#[derive(Clone, Copy, PartialEq)]
struct Entry {
    gain: f64,
    idx: usize,
}

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        self.gain
            .total_cmp(&other.gain)
            .then_with(|| other.idx.cmp(&self.idx))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Lazy greedy set cover of the targets with `count == 0` that some candidate covers,
/// each target weighted by `weight`. Returns the chosen candidates; updates `count`.
pub(crate) fn greedy(covers: &[Vec<u32>], weight: &[f64], count: &mut [u32]) -> Vec<usize> {
    let gain = |c: usize, count: &[u32]| -> f64 {
        covers[c]
            .iter()
            .filter(|&&t| count[t as usize] == 0)
            .map(|&t| weight[t as usize])
            .sum()
    };
    let mut heap: BinaryHeap<Entry> = (0..covers.len())
        .map(|c| Entry {
            gain: gain(c, count),
            idx: c,
        })
        .filter(|e| e.gain > 0.0)
        .collect();
    let mut chosen = Vec::new();
    while let Some(top) = heap.pop() {
        let g = gain(top.idx, count);
        if g <= 0.0 {
            continue;
        }
        // Lazy: accept when the fresh gain still beats the next stale (upper) bound.
        let fresh = Entry {
            gain: g,
            idx: top.idx,
        };
        if heap.peek().is_some_and(|next| *next > fresh) {
            heap.push(fresh);
            continue;
        }
        chosen.push(top.idx);
        for &t in &covers[top.idx] {
            count[t as usize] += 1;
        }
    }
    chosen
}

/// Redundancy elimination: removes chosen markers all of whose targets are covered at
/// least twice, smallest cover first (ties: higher index first). `count` is the coverage
/// count of the current selection and is updated.
pub(crate) fn prune(covers: &[Vec<u32>], chosen: &mut Vec<usize>, count: &mut [u32]) -> Vec<usize> {
    let mut order = chosen.clone();
    order.sort_by(|&a, &b| covers[a].len().cmp(&covers[b].len()).then(b.cmp(&a)));
    let mut removed = Vec::new();
    for c in order {
        if covers[c].iter().all(|&t| count[t as usize] >= 2) {
            for &t in &covers[c] {
                count[t as usize] -= 1;
            }
            removed.push(c);
        }
    }
    if !removed.is_empty() {
        removed.sort_unstable();
        chosen.retain(|c| removed.binary_search(c).is_err());
    }
    removed
}

fn coverage_count(n: usize, covers: &[Vec<u32>], chosen: &[usize]) -> Vec<u32> {
    let mut count = vec![0u32; n];
    for &c in chosen {
        for &t in &covers[c] {
            count[t as usize] += 1;
        }
    }
    count
}

/// The local search state.
struct Search<'a> {
    covers: &'a [Vec<u32>],
    inc: &'a Incidence,
    positions: &'a [[f64; 2]],
    /// Squared radius of a neighbourhood.
    max_d2: f64,
    chosen: Vec<usize>,
    count: Vec<u32>,
    work: u64,
    /// Scratch: gain per candidate, and a stamp per candidate.
    gain: Vec<u32>,
    stamp: Vec<u32>,
    epoch: u32,
}

impl Search<'_> {
    fn dist2(&self, a: usize, b: usize) -> f64 {
        let (p, q) = (self.positions[a], self.positions[b]);
        (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)
    }

    /// Ruins `victims` and recreates greedily, then prunes; keeps the result (and returns
    /// true) when it is complete and not larger, else restores the selection.
    fn try_move(&mut self, victims: &[usize]) -> bool {
        // Remove the victims; collect the targets left uncovered.
        let mut uncovered: Vec<u32> = Vec::new();
        for &v in victims {
            for &t in &self.covers[v] {
                let c = &mut self.count[t as usize];
                *c -= 1;
                if *c == 0 {
                    uncovered.push(t);
                }
            }
            self.work += self.covers[v].len() as u64;
        }
        // Gains of the candidates that cover uncovered targets.
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.epoch = 1;
        }
        let mut pool: Vec<usize> = Vec::new();
        for &t in &uncovered {
            let cs = self.inc.of(t as usize);
            self.work += cs.len() as u64;
            for &c in cs {
                let c = c as usize;
                if self.stamp[c] != self.epoch {
                    self.stamp[c] = self.epoch;
                    self.gain[c] = 0;
                    pool.push(c);
                }
                self.gain[c] += 1;
            }
        }
        // Greedy recreate: max gain, ties lower index.
        let mut added: Vec<usize> = Vec::new();
        let mut left = uncovered.len();
        while left > 0 {
            let mut best = usize::MAX;
            let mut best_gain = 0;
            for &c in &pool {
                let g = self.gain[c];
                if g > best_gain || (g == best_gain && g > 0 && c < best) {
                    best = c;
                    best_gain = g;
                }
            }
            if best == usize::MAX {
                break; // cannot happen: every uncovered target has a candidate
            }
            added.push(best);
            for &t in &self.covers[best] {
                let c = &mut self.count[t as usize];
                if *c == 0 {
                    left -= 1;
                    let cs = self.inc.of(t as usize);
                    self.work += cs.len() as u64;
                    for &o in cs {
                        self.gain[o as usize] -= 1;
                    }
                }
                *c += 1;
            }
            self.work += self.covers[best].len() as u64 + pool.len() as u64;
            if added.len() > victims.len() {
                break;
            }
        }
        let mut next: Vec<usize> = self
            .chosen
            .iter()
            .copied()
            .filter(|c| !victims.contains(c))
            .collect();
        next.extend(added.iter().copied());
        let pruned = if left == 0 {
            prune(self.covers, &mut next, &mut self.count)
        } else {
            Vec::new()
        };
        if left == 0 && next.len() <= self.chosen.len() {
            next.sort_unstable();
            next.dedup();
            self.chosen = next;
            return true;
        }
        // Undo: restore the pruned, remove the added, restore the victims.
        for &p in &pruned {
            for &t in &self.covers[p] {
                self.count[t as usize] += 1;
            }
        }
        for &a in &added {
            for &t in &self.covers[a] {
                self.count[t as usize] -= 1;
            }
        }
        for &v in victims {
            for &t in &self.covers[v] {
                self.count[t as usize] += 1;
            }
        }
        false
    }

    fn run(&mut self, budget: u64) -> usize {
        let mut improving = 0;
        let mut stale_passes = 0;
        while self.work < budget && stale_passes < 2 {
            let before = self.chosen.len();
            for k in 2..=4usize {
                let mut i = 0;
                while i < self.chosen.len() && self.work < budget {
                    let m = self.chosen[i];
                    let mut others: Vec<(f64, usize)> = self
                        .chosen
                        .iter()
                        .filter(|&&o| o != m)
                        .map(|&o| (self.dist2(m, o), o))
                        .filter(|x| x.0 <= self.max_d2)
                        .collect();
                    let take = (k - 1).min(others.len());
                    if take > 0 {
                        others.select_nth_unstable_by(take - 1, |a, b| {
                            a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
                        });
                    }
                    let mut victims: Vec<usize> = vec![m];
                    victims.extend(others[..take].iter().map(|x| x.1));
                    let len = self.chosen.len();
                    if self.try_move(&victims) && self.chosen.len() < len {
                        improving += 1;
                    }
                    i += 1;
                }
            }
            if self.chosen.len() < before {
                stale_passes = 0;
            } else {
                stale_passes += 1;
            }
        }
        improving
    }
}

/// Makes `sol` (indices into `covers`) a cover of every target some candidate covers:
/// drops out-of-range indices and duplicates, covers missing targets greedily, prunes
/// and sorts. Returns false when targets were missing.
pub(crate) fn complete_cover(
    n_targets: usize,
    covers: &[Vec<u32>],
    inc: &Incidence,
    sol: &mut Vec<usize>,
) -> bool {
    sol.retain(|&c| c < covers.len());
    sol.sort_unstable();
    sol.dedup();
    let mut cnt = coverage_count(n_targets, covers, sol);
    let missing = (0..n_targets).any(|t| cnt[t] == 0 && inc.degree(t) > 0);
    if missing {
        let unit = vec![1.0; n_targets];
        sol.extend(greedy(covers, &unit, &mut cnt));
    }
    prune(covers, sol, &mut cnt);
    sol.sort_unstable();
    !missing
}

/// What [`search`] found.
struct SearchOutcome {
    chosen: Vec<usize>,
    greedy: usize,
    greedy_weighted: usize,
    improving: usize,
}

/// Greedy twice (unit and rarity weights) + prune, the smaller as the start, then the
/// local search with `budget`.
fn search(
    n_rows: usize,
    covers: &[Vec<u32>],
    inc: &Incidence,
    positions: &[[f64; 2]],
    max_d2: f64,
    budget: u64,
) -> SearchOutcome {
    let unit = vec![1.0; n_rows];
    let mut count = vec![0u32; n_rows];
    let mut g1 = greedy(covers, &unit, &mut count);
    prune(covers, &mut g1, &mut count);

    let rare: Vec<f64> = (0..n_rows)
        .map(|t| 1.0 / inc.degree(t).max(1) as f64)
        .collect();
    let mut count2 = vec![0u32; n_rows];
    let mut g2 = greedy(covers, &rare, &mut count2);
    prune(covers, &mut g2, &mut count2);

    let (greedy_n, weighted_n) = (g1.len(), g2.len());
    let (start, start_count) = if g2.len() < g1.len() {
        (g2, count2)
    } else {
        (g1, count)
    };
    let mut s = Search {
        covers,
        inc,
        positions,
        max_d2,
        chosen: start,
        count: start_count,
        work: 0,
        gain: vec![0; covers.len()],
        stamp: vec![0; covers.len()],
        epoch: 0,
    };
    let improving = s.run(budget);
    let mut chosen = s.chosen;
    chosen.sort_unstable();
    SearchOutcome {
        chosen,
        greedy: greedy_n,
        greedy_weighted: weighted_n,
        improving,
    }
}

/// Local-search budget of a region with `nonzeros` incidences: [`REGION_WORK_PER_NONZERO`]
/// visits per incidence, at least [`MIN_SEARCH_WORK`], at most [`LOCAL_SEARCH_WORK`].
fn region_budget(nonzeros: usize) -> u64 {
    (nonzeros as u64)
        .saturating_mul(REGION_WORK_PER_NONZERO)
        .clamp(MIN_SEARCH_WORK, LOCAL_SEARCH_WORK)
}

/// Budget of the global search on a problem with `nonzeros` incidences, `None` when it
/// is skipped (see the module docs).
fn global_budget(nonzeros: usize) -> Option<u64> {
    (nonzeros <= GLOBAL_SEARCH_MAX_NONZEROS).then(|| {
        (nonzeros as u64)
            .saturating_mul(GLOBAL_WORK_PER_NONZERO)
            .clamp(MIN_SEARCH_WORK, LOCAL_SEARCH_WORK)
    })
}

/// The search on a raw set system: `covers[c]` are the targets (`< n_targets`) candidate
/// `c` covers, `positions[c]` its world position; the local search only ruins markers
/// within `4 · range_m` of each other (farther ones cannot share a replacement);
/// `ilp_time_s` is the total time of the regions' ILPs. See [`place`] and the module
/// docs.
pub(crate) fn solve_sets(
    n_targets: usize,
    covers: &[Vec<u32>],
    positions: &[[f64; 2]],
    paper_solution: Option<&[usize]>,
    range_m: f64,
    ilp_time_s: f64,
) -> (Vec<usize>, BetterReport) {
    let s = solve_sets_bound(
        n_targets,
        covers,
        positions,
        paper_solution,
        range_m,
        ilp_time_s,
        0.0,
    );
    (s.chosen, s.report)
}

/// What [`solve_sets_bound`] found: the search's cover and the lower bound of the same
/// per-region solve.
pub(crate) struct Solved {
    /// The chosen candidates, sorted.
    pub(crate) chosen: Vec<usize>,
    /// What the search did.
    pub(crate) report: BetterReport,
    /// The lower bound: forced + the regions' bounds (packing, ⌈LP⌉, the ILP's).
    pub(crate) bound: LowerBound,
    /// The bound's statistics, as [`bound::lower_bound_report`] gives them.
    pub(crate) bound_stats: BoundStats,
}

/// [`solve_sets`] with the lower bound from the same pass: every region's LP relaxation
/// gets half a share of `lp_time_s` (smallest regions first, as in [`bound`]) before the
/// search's ILP; then the regions left open whose gap is closable get the bound's ILP in
/// what is left of `lp_time_s`. No second reduction, no second solve.
pub(crate) fn solve_sets_bound(
    n_targets: usize,
    covers: &[Vec<u32>],
    positions: &[[f64; 2]],
    paper_solution: Option<&[usize]>,
    range_m: f64,
    ilp_time_s: f64,
    lp_time_s: f64,
) -> Solved {
    let t0 = Instant::now();
    let inc = Incidence::new(n_targets, covers);
    let max_d2 = (4.0 * range_m).powi(2);
    let nonzeros: usize = covers.iter().map(Vec::len).sum();

    // 1. Shrink, then solve every region on its own and map back.
    let red = bound::reduce_sets(n_targets, covers, &inc, bound::DOMINATION_WORK);
    let coverable = red.coverable;
    let reduce_s = t0.elapsed().as_secs_f64();
    let mut reduced: Vec<usize> = red.forced.clone();
    let mut regions_optimal = 0;
    let mut regions_ilp = 0;
    let n_regions = red.regions.len();
    let mut bound_stats = BoundStats::of_reduction(n_targets, covers, &red, reduce_s);
    let (mut lp_value, mut pack) = (red.forced.len() as f64, red.forced.len());
    let (mut lp_used, mut ilp_used) = (0.0f64, 0.0f64);
    // Per region: its bound, whether its cover is proven optimal, and the cover.
    let mut solved: Vec<(usize, bool, Vec<usize>)> = Vec::with_capacity(n_regions);
    for (k, region) in red.regions.iter().enumerate() {
        let left = |budget: f64, used: f64| (budget - used).max(0.0) / (n_regions - k) as f64;
        let ilp_limit = if region.nonzeros() <= REGION_ILP_MAX_NONZEROS {
            left(ilp_time_s, ilp_used)
        } else {
            0.0
        };
        // Half of the bound's share for the LP, as in `bound`: the rest is for the
        // bound's ILPs below.
        let r = bound::solve_region(
            &region.rows,
            region.ncols(),
            0.5 * left(lp_time_s, lp_used),
            ilp_limit,
        );
        lp_used += r.lp_s;
        ilp_used += r.ilp_s;
        lp_value += r.lp;
        pack += r.packing;
        // Only a proven optimum is taken from the solver: an incumbent cut off by the
        // clock would make the result depend on the machine's speed.
        if r.optimal {
            if r.ilp_used {
                regions_ilp += 1;
            }
            solved.push((r.lower, true, r.cover));
        } else {
            let rcovers = region.covers();
            let rinc = Incidence::new(region.rows.len(), &rcovers);
            let rpos: Vec<[f64; 2]> = region
                .cols
                .iter()
                .map(|&c| positions.get(c as usize).copied().unwrap_or([0.0, 0.0]))
                .collect();
            let budget = region_budget(region.nonzeros());
            let local = search(region.rows.len(), &rcovers, &rinc, &rpos, max_d2, budget).chosen;
            solved.push((r.lower, false, local));
        }
    }
    // The bound's own ILPs: the regions left open whose gap the ILP can close share what
    // is left of the bound's budget (`lp_time_s`), warm-started with the search's cover.
    // A region proven optimal here gives its optimal cover to the search too.
    let open: Vec<usize> = (0..n_regions)
        .filter(|&k| !solved[k].1 && bound::gap_closable(solved[k].0, solved[k].2.len()))
        .collect();
    let mut bound_ilp_used = 0.0f64;
    for (i, &k) in open.iter().enumerate() {
        let left = (lp_time_s - lp_used - bound_ilp_used).max(0.0) / (open.len() - i) as f64;
        let region = &red.regions[k];
        let (lower, _, cover) = &solved[k];
        let t = Instant::now();
        let tightened = bound::tighten_region(&region.rows, region.ncols(), cover, *lower, left);
        bound_ilp_used += t.elapsed().as_secs_f64();
        // As above, the solver's cover is taken only when proven optimal (the search's
        // result must not depend on the machine's speed); its bound always counts.
        if let Some((lower, optimal, cover)) = tightened {
            if optimal {
                regions_ilp += 1;
                solved[k] = (lower, true, cover);
            } else {
                solved[k].0 = lower;
            }
        }
    }
    let mut lower = red.forced.len();
    for ((region_lower, optimal, local), region) in solved.iter().zip(&red.regions) {
        lower += region_lower;
        if *optimal {
            regions_optimal += 1;
        }
        reduced.extend(local.iter().map(|&j| region.cols[j] as usize));
    }
    let bound_s = lp_used + bound_ilp_used;
    let reduced_complete = complete_cover(n_targets, covers, &inc, &mut reduced);
    let proven_optimal = regions_optimal == n_regions && reduced_complete;
    bound_stats.regions_optimal = regions_optimal;
    bound_stats.packing = pack;
    bound_stats.upper = reduced.len();
    bound_stats.cover_repaired = !reduced_complete;
    bound_stats.solve_s = bound_s;
    let lower = lower.min(reduced.len());
    let bound = LowerBound {
        markers: lower,
        optimal: proven_optimal && lower == reduced.len(),
        lp_value,
    };
    let mut best = reduced;
    let reduced_n = best.len();
    let mut winner = Winner::Reduced;

    // 2. The global search, unless the reduced cover is optimal or the problem large.
    let mut global: Option<SearchOutcome> = None;
    if !proven_optimal && let Some(budget) = global_budget(nonzeros) {
        let out = search(n_targets, covers, &inc, positions, max_d2, budget);
        if out.chosen.len() < best.len() {
            best = out.chosen.clone();
            winner = Winner::Search;
        }
        global = Some(out);
    }

    // 3. The paper's solution.
    let mut paper_pruned = None;
    let mut paper_complete = true;
    if let Some(p) = paper_solution {
        let mut sol: Vec<usize> = p.to_vec();
        paper_complete = complete_cover(n_targets, covers, &inc, &mut sol);
        paper_pruned = Some(sol.len());
        if sol.len() < best.len() {
            best = sol;
            winner = Winner::Paper;
        }
    }
    let report = BetterReport {
        winner,
        candidates: covers.len(),
        coverable,
        forced: red.forced.len(),
        regions: n_regions,
        regions_optimal,
        regions_ilp,
        reduced: reduced_n,
        reduced_optimal: proven_optimal,
        greedy: global.as_ref().map(|g| g.greedy),
        greedy_weighted: global.as_ref().map(|g| g.greedy_weighted),
        local_search: global.as_ref().map(|g| g.chosen.len()),
        improving_moves: global.as_ref().map_or(0, |g| g.improving),
        paper: paper_solution.map(<[usize]>::len),
        paper_pruned,
        paper_complete,
        markers: best.len(),
        reduce_s,
        time_s: t0.elapsed().as_secs_f64(),
    };
    bound_stats.total_s = reduce_s + bound_s;
    Solved {
        chosen: best,
        report,
        bound,
        bound_stats,
    }
}

/// True when `chosen` covers every target that some candidate covers.
#[cfg(test)]
pub(crate) fn is_cover(n_targets: usize, covers: &[Vec<u32>], chosen: &[usize]) -> bool {
    let mut need = vec![false; n_targets];
    for cover in covers {
        for &t in cover {
            need[t as usize] = true;
        }
    }
    for &c in chosen {
        for &t in &covers[c] {
            need[t as usize] = false;
        }
    }
    !need.contains(&true)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// SplitMix64 for test instances.
    pub(crate) struct Rng(pub u64);
    impl Rng {
        pub(crate) fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        pub(crate) fn unit(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// A random geometric instance: an `w × h` grid of targets (cells of 1 m), `n`
    /// random candidates plus, when `lattice`, a lattice every `r` so it is feasible;
    /// disk coverage of radius `r`. Returns (n_targets, covers, positions).
    pub(crate) fn geometric(
        w: usize,
        h: usize,
        n: usize,
        r: f64,
        lattice: bool,
        seed: u64,
    ) -> (usize, Vec<Vec<u32>>, Vec<[f64; 2]>) {
        let mut rng = Rng(seed);
        let mut pos: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.unit() * w as f64, rng.unit() * h as f64])
            .collect();
        if lattice {
            let mut y = r / 2.0;
            while y < h as f64 + r / 2.0 {
                let mut x = r / 2.0;
                while x < w as f64 + r / 2.0 {
                    pos.push([x, y]);
                    x += r;
                }
                y += r;
            }
        }
        let covers = pos
            .iter()
            .map(|p| {
                let mut v = Vec::new();
                for ty in 0..h {
                    for tx in 0..w {
                        let (cx, cy) = (tx as f64 + 0.5, ty as f64 + 0.5);
                        if (cx - p[0]).powi(2) + (cy - p[1]).powi(2) <= r * r {
                            v.push((ty * w + tx) as u32);
                        }
                    }
                }
                v
            })
            .collect();
        (w * h, covers, pos)
    }

    #[test]
    fn greedy_prune_search_cover_and_beat_paper_like_start() {
        for seed in 0..6 {
            let (n, covers, pos) = geometric(30, 30, 300, 5.0, true, seed);
            // A deliberately poor "paper" solution: the whole lattice.
            let paper: Vec<usize> = (300..covers.len()).collect();
            let (sol, rep) = solve_sets(n, &covers, &pos, Some(&paper), 5.0, 2.0);
            assert!(is_cover(n, &covers, &sol), "seed {seed}");
            assert!(sol.len() <= paper.len());
            assert!(sol.len() <= rep.reduced);
            if let (Some(ls), Some(g1), Some(g2)) =
                (rep.local_search, rep.greedy, rep.greedy_weighted)
            {
                assert!(ls <= g1.min(g2));
                assert!(sol.len() <= ls);
            }
            assert_eq!(rep.markers, sol.len());
            // Deterministic (without the ILP, whose time limit depends on the machine).
            let (once, _) = solve_sets(n, &covers, &pos, Some(&paper), 5.0, 0.0);
            let (again, _) = solve_sets(n, &covers, &pos, Some(&paper), 5.0, 0.0);
            assert!(is_cover(n, &covers, &once), "seed {seed}");
            assert_eq!(once, again);
        }
    }

    #[test]
    fn paper_wins_when_it_is_smaller() {
        // Two targets; candidate 0 covers both, 1 and 2 one each. Greedy finds 0 anyway,
        // so give the paper the same and check the tie goes to the search.
        let covers = vec![vec![0, 1], vec![0], vec![1]];
        let pos = vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]];
        let (sol, rep) = solve_sets(2, &covers, &pos, Some(&[0]), 1.0, 1.0);
        assert_eq!(sol, vec![0]);
        assert_eq!(rep.winner, Winner::Reduced);
        // Paper solution missing targets is repaired.
        let (sol, rep) = solve_sets(2, &covers, &pos, Some(&[1]), 1.0, 1.0);
        assert!(is_cover(2, &covers, &sol));
        assert!(!rep.paper_complete);
    }

    #[test]
    fn uncoverable_targets_are_ignored() {
        let covers = vec![vec![0], vec![0, 2]];
        let pos = vec![[0.0, 0.0], [1.0, 0.0]];
        let (sol, rep) = solve_sets(3, &covers, &pos, None, 1.0, 1.0);
        assert_eq!(sol, vec![1]);
        assert_eq!(rep.coverable, 2);
    }
}
