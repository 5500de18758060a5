//! The floor: a proven lower bound on the number of markers any placement over the
//! candidate set needs (the set-cover ILP, its LP relaxation, and a packing bound).
//!
//! The ILP: minimise `Σ x_j` subject to `Σ_{j covers t} x_j ≥ 1` for every coverable
//! target `t`, `x_j ∈ {0, 1}`; solved with `good_lp` and the pure-Rust `microlp`.
//!
//! **Shrink first** (every step keeps the optimum value):
//! 1. *Identical rows*: targets covered by exactly the same candidates are one row
//!    (signature hashing). On maps this is the big one: the cells of a face of the
//!    arrangement of visibility regions all share one row.
//! 2. *Forced columns*: a row with a single candidate forces it; its rows are removed.
//! 3. *Dominated rows*: a row whose candidate set contains another row's set is implied.
//! 4. *Dominated columns*: a candidate whose rows are a subset of another candidate's
//!    (identical sets: the lower index stays) can be swapped for it.
//!
//! Steps 3–4 are an optimisation only: they stop after [`DOMINATION_WORK`] visited
//! entries (deterministic), leaving a larger but equivalent instance.
//!
//! Steps 2–4 repeat until nothing changes. The rest splits into **regions** (connected
//! components of rows joined by shared candidates, union-find), solved separately, the
//! smallest first. Each region gets the remaining time divided by the regions left
//! (from [`PlacementConfig::ilp_time_limit_s`]): the LP relaxation first, then the ILP
//! warm-started with a greedy cover (microlp's own deadline stops it) — unless the LP
//! left a gap to the greedy cover larger than [`ILP_MAX_GAP`] markers (and
//! [`ILP_MAX_GAP_FRACTION`] of the bound), which the ILP does not close in seconds.
//! [`super::better`] runs the same per-region solve once for its search and for this
//! bound ([`super::better::prepare`] returns both). Per region the bound is the largest
//! of
//! - a **packing** bound: rows no two of which share a candidate (greedy, rarest first)
//!   each need their own marker;
//! - `⌈LP⌉`, and microlp's best proven bound when the ILP ran out of time;
//! - the optimum when the ILP finished (then the region is *optimal*).
//!
//! The total is the forced count plus the sum over regions: a valid bound because the
//! regions share no candidate.
//!
//! **The cover** ([`lower_bound_cover`]): every region keeps the original candidate of
//! each of its columns, so the forced candidates plus each region's incumbent (the ILP's
//! when it returned a valid one, else greedy + prune) map back to a cover of the
//! original problem; it is checked against every coverable target and pruned. The
//! search of [`super::better`] runs the same reduction first.

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Instant;

use good_lp::solvers::microlp::microlp;
use good_lp::{
    Expression, ProblemVariables, Solution, SolutionStatus, SolverModel, Variable,
    WithInitialSolution, WithTimeLimit, variable,
};
use serde::{Deserialize, Serialize};

use super::better::{Incidence, complete_cover, greedy, prune};
use super::{CoverageProblem, LowerBound, PlacementConfig};

/// Tolerance when rounding LP values up.
const LP_EPS: f64 = 1e-6;

/// Work cap of the domination checks (steps 3–4), in visited list entries over all
/// passes. They only shrink the instance (they are not needed for validity), and on
/// large maps they cost more than they save: past the cap they are skipped, so the time
/// is bounded deterministically (about 1–2 ns per entry; office and willow need about
/// 0.5 · 10⁹).
pub const DOMINATION_WORK: u64 = 1_000_000_000;

/// What [`lower_bound_report`] did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BoundStats {
    /// Targets of the problem.
    pub targets: usize,
    /// Targets some candidate covers (the rows before reduction).
    pub coverable: usize,
    /// Candidates (columns before reduction).
    pub candidates: usize,
    /// Non-zeros (target, candidate) before reduction.
    pub nonzeros: usize,
    /// Rows after merging identical rows.
    pub distinct_rows: usize,
    /// Candidates forced by rows with a single candidate.
    pub forced: usize,
    /// Rows after all reductions.
    pub reduced_rows: usize,
    /// Columns after all reductions.
    pub reduced_cols: usize,
    /// Non-zeros after all reductions.
    pub reduced_nonzeros: usize,
    /// Regions (connected components) after reduction.
    pub regions: usize,
    /// Regions whose optimum is proven.
    pub regions_optimal: usize,
    /// Rows of the largest region.
    pub largest_region_rows: usize,
    /// Columns of the largest region.
    pub largest_region_cols: usize,
    /// The packing bound (forced + per-region packings).
    pub packing: usize,
    /// A feasible cover's size: forced + per-region incumbents (greedy or ILP), mapped
    /// back and pruned.
    pub upper: usize,
    /// True when the domination checks stopped at [`DOMINATION_WORK`].
    pub domination_capped: bool,
    /// True when the mapped-back cover missed a coverable target and was repaired
    /// (never expected).
    pub cover_repaired: bool,
    /// Seconds in the reductions.
    pub reduce_s: f64,
    /// Seconds in the solver.
    pub solve_s: f64,
    /// Total seconds.
    pub total_s: f64,
}

impl BoundStats {
    /// The sizes of a set system (`covers`, over `n_targets` targets) and of its
    /// reduction, which took `reduce_s` seconds; the solver's fields are left at zero.
    pub(crate) fn of_reduction(
        n_targets: usize,
        covers: &[Vec<u32>],
        red: &Reduction,
        reduce_s: f64,
    ) -> Self {
        let largest = red.regions.last();
        BoundStats {
            targets: n_targets,
            coverable: red.coverable,
            candidates: covers.len(),
            nonzeros: covers.iter().map(Vec::len).sum(),
            distinct_rows: red.distinct_rows,
            forced: red.forced.len(),
            reduced_rows: red.regions.iter().map(|r| r.rows.len()).sum(),
            reduced_cols: red.regions.iter().map(Region::ncols).sum(),
            reduced_nonzeros: red.regions.iter().map(Region::nonzeros).sum(),
            regions: red.regions.len(),
            largest_region_rows: largest.map_or(0, |r| r.rows.len()),
            largest_region_cols: largest.map_or(0, Region::ncols),
            domination_capped: red.domination_capped,
            reduce_s,
            ..BoundStats::default()
        }
    }
}

/// The lower bound on the number of markers over the problem's candidate set.
pub fn lower_bound(problem: &CoverageProblem, cfg: &PlacementConfig) -> LowerBound {
    lower_bound_report(problem, cfg).0
}

/// [`lower_bound`] with its statistics.
pub fn lower_bound_report(
    problem: &CoverageProblem,
    cfg: &PlacementConfig,
) -> (LowerBound, BoundStats) {
    bound_sets(problem.targets.len(), &problem.covers, cfg.ilp_time_limit_s)
}

/// [`lower_bound_report`] with the best cover the bound found on the way, as indices
/// into `problem.candidates` (sorted): the forced candidates plus every region's
/// incumbent (the ILP's when it ran, else greedy + prune) mapped back. It always covers
/// every coverable target (checked with [`CoverageProblem::is_covering`]).
pub fn lower_bound_cover(
    problem: &CoverageProblem,
    cfg: &PlacementConfig,
) -> (LowerBound, BoundStats, Vec<usize>) {
    let (lb, mut stats, mut cover) =
        bound_cover_sets(problem.targets.len(), &problem.covers, cfg.ilp_time_limit_s);
    if !problem.is_covering(&cover) {
        // Cannot happen (the cover is completed on the same sets); all candidates do.
        cover = (0..problem.candidates.len()).collect();
        stats.cover_repaired = true;
        stats.upper = cover.len();
    }
    (lb, stats, cover)
}

/// A reduced set-cover instance: rows are sorted lists of (original) column ids.
struct Reduced {
    rows: Vec<Vec<u32>>,
    /// The forced columns, in the order they were forced.
    forced: Vec<u32>,
    distinct_rows: usize,
    /// True when the domination checks stopped at [`DOMINATION_WORK`].
    domination_capped: bool,
}

/// A fast hash of a sorted list (FNV-style over u32 words).
fn hash_list(list: &[u32]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ list.len() as u64;
    for &x in list {
        h ^= u64::from(x);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
        h ^= h >> 29;
    }
    h
}

/// Keeps one copy of every distinct row.
fn dedup_rows<'a>(rows: impl Iterator<Item = &'a [u32]>) -> Vec<Vec<u32>> {
    let mut by_hash: HashMap<u64, Vec<usize>> = HashMap::new();
    let mut out: Vec<Vec<u32>> = Vec::new();
    for row in rows {
        let slot = by_hash.entry(hash_list(row)).or_default();
        if slot.iter().any(|&k| out[k] == row) {
            continue;
        }
        slot.push(out.len());
        out.push(row.to_vec());
    }
    out
}

/// `a ⊆ b` for sorted lists, and the number of entries visited.
fn is_subset(a: &[u32], b: &[u32]) -> (bool, u64) {
    if a.len() > b.len() {
        return (false, 1);
    }
    let mut j = 0;
    for (i, &x) in a.iter().enumerate() {
        while j < b.len() && b[j] < x {
            j += 1;
        }
        if j == b.len() || b[j] != x {
            return (false, (i + j + 1) as u64);
        }
        j += 1;
    }
    (true, (a.len() + j) as u64)
}

/// Column → rows lists of a row system with `ncols` columns.
fn columns(rows: &[Vec<u32>], ncols: usize) -> Vec<Vec<u32>> {
    let mut cols = vec![Vec::new(); ncols];
    for (r, row) in rows.iter().enumerate() {
        for &c in row {
            cols[c as usize].push(r as u32);
        }
    }
    cols
}

/// The reductions of the module docs on rows over `ncols` columns; the domination
/// checks stop once they visited `domination_work` list entries.
fn reduce(mut rows: Vec<Vec<u32>>, ncols: usize, domination_work: u64) -> Reduced {
    let distinct_rows = rows.len();
    let mut forced: Vec<u32> = Vec::new();
    let mut work: u64 = 0;
    let mut dominate = true;
    let mut domination_capped = false;
    loop {
        let cols = columns(&rows, ncols);
        let mut row_gone = vec![false; rows.len()];
        let mut col_gone = vec![false; ncols];
        let mut changed = false;
        // Forced columns.
        for row in &rows {
            if row.len() == 1 && !col_gone[row[0] as usize] {
                let c = row[0] as usize;
                col_gone[c] = true;
                forced.push(c as u32);
                for &r in &cols[c] {
                    row_gone[r as usize] = true;
                }
                changed = true;
            }
        }
        // Dominated rows: t ⊇ u (u strictly smaller, or equal with u < t) → drop t.
        for (u, row_u) in rows.iter().enumerate() {
            if !dominate {
                break;
            }
            if row_u.is_empty() || row_gone[u] {
                continue;
            }
            let Some(&c) = row_u.iter().min_by_key(|&&c| cols[c as usize].len()) else {
                continue;
            };
            work += cols[c as usize].len() as u64;
            for &t in &cols[c as usize] {
                let t = t as usize;
                if t == u || row_gone[t] {
                    continue;
                }
                let row_t = &rows[t];
                let bigger = row_t.len() > row_u.len() || (row_t.len() == row_u.len() && t > u);
                if bigger {
                    let (sub, steps) = is_subset(row_u, row_t);
                    work += steps;
                    if sub {
                        row_gone[t] = true;
                        changed = true;
                    }
                }
            }
            if work > domination_work {
                dominate = false;
                domination_capped = true;
            }
        }
        // Dominated columns: rows(c) ⊆ rows(d) (strictly, or equal with d < c) → drop c.
        // Only live rows count.
        let live_cols: Vec<Vec<u32>> = if !dominate {
            Vec::new()
        } else {
            cols.iter()
                .map(|rs| {
                    rs.iter()
                        .copied()
                        .filter(|&r| !row_gone[r as usize])
                        .collect()
                })
                .collect()
        };
        for (c, rc) in live_cols.iter().enumerate() {
            if !dominate {
                break;
            }
            if col_gone[c] || rc.is_empty() {
                continue;
            }
            let Some(&r) = rc.iter().min_by_key(|&&r| rows[r as usize].len()) else {
                continue;
            };
            for &d in &rows[r as usize] {
                let d = d as usize;
                if d == c || col_gone[d] {
                    continue;
                }
                let rd = &live_cols[d];
                let bigger = rd.len() > rc.len() || (rd.len() == rc.len() && d < c);
                if bigger {
                    let (sub, steps) = is_subset(rc, rd);
                    work += steps;
                    if sub {
                        col_gone[c] = true;
                        changed = true;
                        break;
                    }
                }
            }
            work += rows[r as usize].len() as u64;
            if work > domination_work {
                dominate = false;
                domination_capped = true;
            }
        }
        // Rebuild.
        let next: Vec<Vec<u32>> = rows
            .iter()
            .zip(&row_gone)
            .filter(|(_, g)| !**g)
            .map(|(row, _)| {
                row.iter()
                    .copied()
                    .filter(|&c| !col_gone[c as usize])
                    .collect::<Vec<u32>>()
            })
            .collect();
        rows = next;
        if !changed {
            break;
        }
    }
    Reduced {
        rows,
        forced,
        distinct_rows,
        domination_capped,
    }
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// A region of the reduced instance: rows over local columns, and the original column
/// (candidate) of every local column.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Region {
    /// Rows (one per distinct remaining target class), sorted local column ids.
    pub(crate) rows: Vec<Vec<u32>>,
    /// `cols[j]`: the original candidate index of local column `j`.
    pub(crate) cols: Vec<u32>,
}

impl Region {
    /// Local columns.
    pub(crate) fn ncols(&self) -> usize {
        self.cols.len()
    }

    /// Non-zeros of the rows.
    pub(crate) fn nonzeros(&self) -> usize {
        self.rows.iter().map(Vec::len).sum()
    }

    /// Column → rows lists (the region's cover sets).
    pub(crate) fn covers(&self) -> Vec<Vec<u32>> {
        columns(&self.rows, self.ncols())
    }
}

/// Regions of a row system, each with its rows renumbered over local columns and the
/// mapping back to the original columns.
fn regions(rows: &[Vec<u32>], ncols: usize) -> Vec<Region> {
    let mut parent: Vec<usize> = (0..rows.len()).collect();
    let mut first_row = vec![usize::MAX; ncols];
    for (r, row) in rows.iter().enumerate() {
        for &c in row {
            let c = c as usize;
            if first_row[c] == usize::MAX {
                first_row[c] = r;
            } else {
                let (a, b) = (find(&mut parent, first_row[c]), find(&mut parent, r));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
    }
    let mut region_of_root: HashMap<usize, usize> = HashMap::new();
    let mut out: Vec<Region> = Vec::new();
    let mut local: Vec<(usize, u32)> = vec![(usize::MAX, 0); ncols];
    for (r, row) in rows.iter().enumerate() {
        let root = find(&mut parent, r);
        let k = *region_of_root.entry(root).or_insert_with(|| {
            out.push(Region::default());
            out.len() - 1
        });
        let mut lrow: Vec<u32> = Vec::with_capacity(row.len());
        for &c in row {
            let slot = &mut local[c as usize];
            if slot.0 != k {
                *slot = (k, out[k].cols.len() as u32);
                out[k].cols.push(c);
            }
            lrow.push(slot.1);
        }
        lrow.sort_unstable();
        out[k].rows.push(lrow);
    }
    out
}

/// The shrunk instance of a set system, with its mapping back to the original
/// candidates: any cover of every region plus the forced candidates covers every
/// coverable target, and the optimum is the forced count plus the regions' optima.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Reduction {
    /// Original candidates forced by rows with a single candidate, sorted.
    pub(crate) forced: Vec<usize>,
    /// The regions, smallest (non-zeros, then columns) first.
    pub(crate) regions: Vec<Region>,
    /// Coverable targets.
    pub(crate) coverable: usize,
    /// Rows after merging identical rows.
    pub(crate) distinct_rows: usize,
    /// True when the domination checks hit [`DOMINATION_WORK`].
    pub(crate) domination_capped: bool,
}

/// Shrinks a set system (`covers[c]`: targets `< inc`'s targets of candidate `c`; `inc`
/// its target → candidates incidence): steps 1–4 of the module docs, then regions.
pub(crate) fn reduce_sets(
    n_targets: usize,
    covers: &[Vec<u32>],
    inc: &Incidence,
    domination_work: u64,
) -> Reduction {
    let coverable = (0..n_targets).filter(|&t| inc.degree(t) > 0).count();
    let rows = dedup_rows((0..n_targets).map(|t| inc.of(t)).filter(|r| !r.is_empty()));
    let red = reduce(rows, covers.len(), domination_work);
    let mut regs = regions(&red.rows, covers.len());
    regs.sort_by_key(|r| (r.nonzeros(), r.ncols()));
    let mut forced: Vec<usize> = red.forced.iter().map(|&c| c as usize).collect();
    forced.sort_unstable();
    Reduction {
        forced,
        regions: regs,
        coverable,
        distinct_rows: red.distinct_rows,
        domination_capped: red.domination_capped,
    }
}

/// The packing bound: rows no two of which share a column, greedily, fewest columns
/// first.
fn packing(rows: &[Vec<u32>], ncols: usize) -> usize {
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by_key(|&r| (rows[r].len(), r));
    let mut blocked = vec![false; ncols];
    let mut n = 0;
    for r in order {
        if rows[r].iter().all(|&c| !blocked[c as usize]) {
            n += 1;
            for &c in &rows[r] {
                blocked[c as usize] = true;
            }
        }
    }
    n
}

/// The result of one region.
pub(crate) struct RegionResult {
    /// A proven lower bound on the region's optimum.
    pub(crate) lower: usize,
    /// True when `cover` is proven optimal.
    pub(crate) optimal: bool,
    /// The LP relaxation's value (`lower` when it was not solved).
    pub(crate) lp: f64,
    /// The packing bound.
    pub(crate) packing: usize,
    /// The best cover found (local columns, sorted): the ILP's incumbent when it is
    /// valid and not larger, else greedy + prune.
    pub(crate) cover: Vec<usize>,
    /// True when the ILP ran and returned a valid incumbent.
    pub(crate) ilp_used: bool,
    /// Seconds in the LP relaxation.
    pub(crate) lp_s: f64,
    /// Seconds in the ILP.
    pub(crate) ilp_s: f64,
}

/// True when the local columns `chosen` hit every row.
pub(crate) fn covers_rows(rows: &[Vec<u32>], ncols: usize, chosen: &[usize]) -> bool {
    let mut on = vec![false; ncols];
    for &c in chosen {
        if let Some(o) = on.get_mut(c) {
            *o = true;
        }
    }
    rows.iter().all(|row| row.iter().any(|&c| on[c as usize]))
}

/// Builds the model of one region: `binary` integer or continuous `x ≥ 0`.
fn model(ncols: usize, binary: bool) -> (ProblemVariables, Vec<Variable>, Expression) {
    let mut vars = ProblemVariables::new();
    let x: Vec<Variable> = (0..ncols)
        .map(|_| {
            if binary {
                vars.add(variable().binary())
            } else {
                vars.add(variable().min(0.0))
            }
        })
        .collect();
    let objective: Expression = x.iter().copied().sum();
    (vars, x, objective)
}

/// Solves a region's LP relaxation; `None` when it does not finish in `limit_s`.
fn solve_lp(rows: &[Vec<u32>], ncols: usize, limit_s: f64) -> Option<f64> {
    let (vars, x, objective) = model(ncols, false);
    let mut m = vars
        .minimise(objective)
        .using(microlp)
        .with_time_limit(limit_s.max(0.0));
    for row in rows {
        let lhs: Expression = row.iter().map(|&c| x[c as usize]).sum();
        m.add_constraint(lhs.geq(1.0));
    }
    let out = catch_unwind(AssertUnwindSafe(|| {
        m.solve().ok().map(|s| s.into_inner().objective())
    }));
    out.ok().flatten()
}

/// Solves a region's ILP warm-started with `start` (column indices); returns
/// `(objective, proven optimal, best proven bound, chosen columns)`.
fn solve_ilp(
    rows: &[Vec<u32>],
    ncols: usize,
    start: &[usize],
    limit_s: f64,
) -> Option<(f64, bool, Option<f64>, Vec<usize>)> {
    let (vars, x, objective) = model(ncols, true);
    let mut init = vec![0.0; ncols];
    for &c in start {
        init[c] = 1.0;
    }
    let mut m = vars
        .minimise(objective)
        .using(microlp)
        .with_time_limit(limit_s.max(0.0))
        .with_initial_solution(x.iter().copied().zip(init));
    for row in rows {
        let lhs: Expression = row.iter().map(|&c| x[c as usize]).sum();
        m.add_constraint(lhs.geq(1.0));
    }
    let out = catch_unwind(AssertUnwindSafe(|| {
        m.solve().ok().map(|s| {
            let optimal = matches!(s.status(), SolutionStatus::Optimal);
            let chosen: Vec<usize> = (0..ncols).filter(|&j| s.value(x[j]) > 0.5).collect();
            let inner = s.into_inner();
            (inner.objective(), optimal, inner.stats().best_bound, chosen)
        })
    }));
    out.ok().flatten()
}

/// Ceiling of an LP value, tolerant to round-off.
fn ceil_lp(v: f64) -> usize {
    if v.is_finite() && v > 0.0 {
        (v - LP_EPS).ceil().max(0.0) as usize
    } else {
        0
    }
}

/// The ILP is skipped when the gap between the greedy cover and the LP's bound is more
/// than this many markers and more than [`ILP_MAX_GAP_FRACTION`] of the bound: the
/// solver's branch and bound does not close gaps of that size in seconds (measured on
/// the 21 000 m² synthetic building under the detectability model: a gap of about 170 in
/// the largest region, and 20 s of ILP raised its bound by one marker), so its time is
/// better left to the rest.
pub const ILP_MAX_GAP: usize = 16;

/// See [`ILP_MAX_GAP`].
pub const ILP_MAX_GAP_FRACTION: f64 = 0.02;

/// Whether the ILP can be expected to close the gap between `lower` and `upper`.
pub(crate) fn gap_closable(lower: usize, upper: usize) -> bool {
    let gap = upper.saturating_sub(lower);
    gap <= ILP_MAX_GAP || (gap as f64) <= ILP_MAX_GAP_FRACTION * lower as f64
}

/// Solves one region: packing, greedy + prune, then the LP relaxation within
/// `lp_limit_s` seconds (`0` skips it), then — unless the LP left a gap too large to
/// close ([`ILP_MAX_GAP`]) — the ILP warm-started with the greedy cover within `ilp_limit_s`
/// (`0` skips it).
pub(crate) fn solve_region(
    rows: &[Vec<u32>],
    ncols: usize,
    lp_limit_s: f64,
    ilp_limit_s: f64,
) -> RegionResult {
    let pack = packing(rows, ncols);
    // Greedy + prune over the region's columns.
    let covers = columns(rows, ncols);
    let mut count = vec![0u32; rows.len()];
    let unit = vec![1.0; rows.len()];
    let mut start = greedy(&covers, &unit, &mut count);
    prune(&covers, &mut start, &mut count);
    start.sort_unstable();
    let greedy_n = start.len();
    if pack >= greedy_n {
        // LP ≤ ILP ≤ greedy = packing ≤ LP: all equal.
        return RegionResult {
            lower: greedy_n,
            optimal: true,
            lp: greedy_n as f64,
            packing: pack,
            cover: start,
            ilp_used: false,
            lp_s: 0.0,
            ilp_s: 0.0,
        };
    }
    let t0 = Instant::now();
    let lp = if lp_limit_s > 0.0 {
        solve_lp(rows, ncols, lp_limit_s)
    } else {
        None
    };
    let lp_s = t0.elapsed().as_secs_f64();
    let mut lower = pack.max(lp.map_or(0, ceil_lp));
    let mut cover = start;
    let mut optimal = lower >= cover.len();
    let mut ilp_used = false;
    let t1 = Instant::now();
    if !optimal
        && ilp_limit_s > 0.0
        && (lp.is_none() || gap_closable(lower, cover.len()))
        && let Some((ilp_lower, incumbent)) = run_ilp(rows, ncols, &cover, lower, ilp_limit_s)
    {
        if let Some(chosen) = incumbent {
            cover = chosen;
            ilp_used = true;
        }
        lower = ilp_lower;
        optimal = lower >= cover.len();
    }
    let ilp_s = t1.elapsed().as_secs_f64();
    let lower = lower.min(cover.len());
    RegionResult {
        lower,
        optimal,
        lp: lp.unwrap_or(lower as f64),
        packing: pack,
        cover,
        ilp_used,
        lp_s,
        ilp_s,
    }
}

/// Tries to prove a region's bound up to its `cover` (local columns) with the ILP,
/// warm-started with it, within `limit_s`: `(lower, cover proven optimal, cover)` — the
/// ILP's incumbent when it is valid and smaller — or `None` when the ILP did not run.
pub(crate) fn tighten_region(
    rows: &[Vec<u32>],
    ncols: usize,
    cover: &[usize],
    lower: usize,
    limit_s: f64,
) -> Option<(usize, bool, Vec<usize>)> {
    if limit_s <= 0.0 || lower >= cover.len() {
        return None;
    }
    let (lower, incumbent) = run_ilp(rows, ncols, cover, lower, limit_s)?;
    let cover = match incumbent {
        Some(chosen) if chosen.len() < cover.len() => chosen,
        _ => cover.to_vec(),
    };
    let lower = lower.min(cover.len());
    Some((lower, lower >= cover.len(), cover))
}

/// The ILP warm-started with `cover` within `limit_s`: the bound it proves (at least
/// `lower`: the optimum when it finished, else its best bound) and its incumbent when
/// that is a valid cover no larger than `cover`; `None` when the solver gave nothing.
fn run_ilp(
    rows: &[Vec<u32>],
    ncols: usize,
    cover: &[usize],
    lower: usize,
    limit_s: f64,
) -> Option<(usize, Option<Vec<usize>>)> {
    let (obj, opt, bb, chosen) = solve_ilp(rows, ncols, cover, limit_s)?;
    let valid = covers_rows(rows, ncols, &chosen);
    let lower = if opt && valid {
        lower.max(obj.round().max(0.0) as usize)
    } else if let Some(b) = bb {
        lower.max(ceil_lp(b))
    } else {
        lower
    };
    let incumbent = (valid && chosen.len() <= cover.len()).then_some(chosen);
    Some((lower, incumbent))
}

/// The bound on a raw set system (`covers[c]`: sorted targets `< n_targets` of candidate
/// `c`) with a total solver time of `time_limit_s`.
pub(crate) fn bound_sets(
    n_targets: usize,
    covers: &[Vec<u32>],
    time_limit_s: f64,
) -> (LowerBound, BoundStats) {
    let (lb, stats, _) = bound_cover_sets(n_targets, covers, time_limit_s);
    (lb, stats)
}

/// [`bound_sets`] with the best cover it found, as original candidate indices (sorted):
/// the forced candidates plus every region's incumbent mapped back, checked against
/// every coverable target (repaired greedily if it ever missed one) and pruned.
pub(crate) fn bound_cover_sets(
    n_targets: usize,
    covers: &[Vec<u32>],
    time_limit_s: f64,
) -> (LowerBound, BoundStats, Vec<usize>) {
    let t0 = Instant::now();
    let inc = Incidence::new(n_targets, covers);
    let red = reduce_sets(n_targets, covers, &inc, DOMINATION_WORK);
    let mut stats = BoundStats::of_reduction(n_targets, covers, &red, t0.elapsed().as_secs_f64());

    let t1 = Instant::now();
    let mut lower = red.forced.len();
    let mut lp = red.forced.len() as f64;
    let mut pack = red.forced.len();
    let mut optimal = true;
    let mut cover: Vec<usize> = red.forced.clone();
    let n_regions = red.regions.len();
    for (k, region) in red.regions.iter().enumerate() {
        let left = (time_limit_s - t1.elapsed().as_secs_f64()).max(0.0);
        let share = left / (n_regions - k) as f64;
        let r = solve_region(&region.rows, region.ncols(), share * 0.5, share * 0.5);
        lower += r.lower;
        lp += r.lp;
        pack += r.packing;
        cover.extend(r.cover.iter().map(|&j| region.cols[j] as usize));
        if r.optimal {
            stats.regions_optimal += 1;
        } else {
            optimal = false;
        }
    }
    stats.solve_s = t1.elapsed().as_secs_f64();
    stats.cover_repaired = !complete_cover(n_targets, covers, &inc, &mut cover);
    stats.packing = pack;
    stats.upper = cover.len();
    stats.total_s = t0.elapsed().as_secs_f64();
    (
        LowerBound {
            markers: lower,
            optimal,
            lp_value: lp,
        },
        stats,
        cover,
    )
}

#[cfg(test)]
mod tests {
    use super::super::better::tests::geometric;
    use super::super::better::{is_cover, solve_sets};
    use super::*;

    /// Exhaustive optimum of a small system (≤ 20 candidates).
    fn brute_force(n_targets: usize, covers: &[Vec<u32>]) -> usize {
        let m = covers.len();
        let mut best = usize::MAX;
        for mask in 0u32..(1u32 << m) {
            let k = mask.count_ones() as usize;
            if k >= best {
                continue;
            }
            let chosen: Vec<usize> = (0..m).filter(|&j| mask & (1 << j) != 0).collect();
            if is_cover(n_targets, covers, &chosen) {
                best = k;
            }
        }
        best
    }

    /// [`brute_force`] with an optimal cover.
    fn brute_force_cover(n_targets: usize, covers: &[Vec<u32>]) -> (usize, Vec<usize>) {
        let m = covers.len();
        let mut best = (usize::MAX, Vec::new());
        for mask in 0u32..(1u32 << m) {
            let k = mask.count_ones() as usize;
            if k >= best.0 {
                continue;
            }
            let chosen: Vec<usize> = (0..m).filter(|&j| mask & (1 << j) != 0).collect();
            if is_cover(n_targets, covers, &chosen) {
                best = (k, chosen);
            }
        }
        best
    }

    /// A random small system: `m` candidates, each covering random targets.
    fn random_small(n: usize, m: usize, p: f64, seed: u64) -> Vec<Vec<u32>> {
        let mut rng = super::super::better::tests::Rng(seed);
        (0..m)
            .map(|_| (0..n as u32).filter(|_| rng.unit() < p).collect())
            .collect()
    }

    #[test]
    fn ilp_equals_brute_force_and_lp_is_below() {
        for seed in 0..40 {
            let (n, m) = (25, 8 + (seed as usize % 8));
            let covers = random_small(n, m, 0.2, seed);
            let opt = brute_force(n, &covers);
            let (lb, st) = bound_sets(n, &covers, 10.0);
            assert!(lb.optimal, "seed {seed}: {st:?}");
            assert_eq!(lb.markers, opt, "seed {seed}: {st:?}");
            assert!(lb.lp_value <= opt as f64 + 1e-6, "seed {seed}");
            assert!(st.packing <= opt);
            // The region ILP alone (no reductions) agrees.
            let inc = Incidence::new(n, &covers);
            let rows: Vec<Vec<u32>> = (0..n)
                .map(|t| inc.of(t).to_vec())
                .filter(|r| !r.is_empty())
                .collect();
            let r = solve_region(&rows, m, 5.0, 5.0);
            assert!(r.optimal);
            assert_eq!(r.lower, opt, "unreduced, seed {seed}");
            if let Some(v) = solve_lp(&rows, m, 10.0) {
                assert!(v <= opt as f64 + 1e-6);
            }
        }
    }

    #[test]
    fn reductions_preserve_the_optimum() {
        for seed in 100..130 {
            let covers = random_small(20, 14, 0.25, seed);
            let opt = brute_force(20, &covers);
            let inc = Incidence::new(20, &covers);
            // With and without the domination checks (a zero work cap skips them).
            for work in [u64::MAX, 0] {
                let red = reduce_sets(20, &covers, &inc, work);
                // Optimum of the reduced system by brute force over its columns, and
                // the optimal region covers mapped back cover the original.
                let mut total = red.forced.len();
                let mut mapped = red.forced.clone();
                for region in &red.regions {
                    let cols = region.covers();
                    let (k, best) = brute_force_cover(region.rows.len(), &cols);
                    total += k;
                    mapped.extend(best.iter().map(|&j| region.cols[j] as usize));
                }
                assert_eq!(total, opt, "seed {seed}, work {work}");
                assert!(is_cover(20, &covers, &mapped), "seed {seed}, work {work}");
                assert_eq!(mapped.len(), opt, "seed {seed}, work {work}");
            }
        }
    }

    #[test]
    fn mapped_back_cover_covers_every_coverable_target() {
        // Random geometric instances (some targets uncoverable: no lattice) and random
        // small systems; the cover returned with the bound is a cover of the original.
        for seed in 0..6 {
            let (n, covers, _) = geometric(40, 30, 120, 4.0, seed % 2 == 0, seed);
            let (lb, st, cover) = bound_cover_sets(n, &covers, 2.0);
            assert!(is_cover(n, &covers, &cover), "seed {seed}: {st:?}");
            assert!(!st.cover_repaired, "seed {seed}");
            assert!(lb.markers <= cover.len(), "seed {seed}");
            assert_eq!(st.upper, cover.len());
            assert!(cover.iter().all(|&c| c < covers.len()));
            // The search (which runs the same reduction first) also covers.
            let pos = geometric(40, 30, 120, 4.0, seed % 2 == 0, seed).2;
            let (sol, _) = solve_sets(n, &covers, &pos, None, 4.0, 2.0);
            assert!(is_cover(n, &covers, &sol), "seed {seed}");
            assert!(lb.markers <= sol.len(), "seed {seed}");
        }
        for seed in 200..230 {
            let covers = random_small(25, 12, 0.2, seed);
            let (lb, _, cover) = bound_cover_sets(25, &covers, 2.0);
            assert!(is_cover(25, &covers, &cover), "seed {seed}");
            assert!(lb.optimal);
            assert_eq!(cover.len(), brute_force(25, &covers), "seed {seed}");
        }
    }

    #[test]
    fn lower_bound_cover_on_an_office_is_covering() {
        use crate::edt::clearance_map;
        use crate::placement::better::prepare;
        let grid = crate::synth::office_grid(200, 150, 3);
        let cm = clearance_map(&grid);
        let cfg = PlacementConfig {
            ilp_time_limit_s: 2.0,
            ..PlacementConfig::default()
        };
        let Ok(prep) = prepare(&grid, &cm, &cfg) else {
            return;
        };
        let (lb, _, cover) = lower_bound_cover(&prep.problem, &cfg);
        assert!(prep.problem.is_covering(&cover));
        assert!(lb.markers <= cover.len());
        assert!(lb.markers <= prep.better.markers.len());
    }

    #[test]
    fn bound_below_better_below_paper_on_offices() {
        use crate::edt::clearance_map;
        use crate::placement::better::prepare;
        for seed in 1..3 {
            let grid = crate::synth::office_grid(300, 200, seed);
            let cm = clearance_map(&grid);
            let cfg = PlacementConfig {
                ilp_time_limit_s: 2.0,
                ..PlacementConfig::default()
            };
            let Ok(prep) = prepare(&grid, &cm, &cfg) else {
                continue;
            };
            let lb = lower_bound(&prep.problem, &cfg);
            assert_eq!(prep.better.covered_cells, prep.better.coverable_cells);
            assert!(lb.markers <= prep.better.markers.len(), "seed {seed}");
            assert!(
                prep.better.markers.len() <= prep.paper.markers.len(),
                "seed {seed}"
            );
        }
    }

    #[test]
    fn bound_below_search_on_geometric_instances() {
        for seed in 0..4 {
            let (n, covers, pos) = geometric(30, 30, 300, 5.0, true, seed);
            let (sol, _) = solve_sets(n, &covers, &pos, None, 5.0, 2.0);
            let (lb, st) = bound_sets(n, &covers, 5.0);
            assert!(lb.markers <= sol.len(), "seed {seed}: {lb:?} {st:?}");
            assert!(st.upper >= lb.markers);
            assert!(lb.lp_value <= sol.len() as f64 + 1e-6);
        }
    }

    #[test]
    fn the_search_pass_bounds_like_the_standalone_bound() {
        use super::super::better::solve_sets_bound;
        // Small systems: the bound of the search's own pass is the optimum when it says
        // so, never above it, and its LP value is below it too.
        for seed in 300..340 {
            let (n, m) = (25, 8 + (seed as usize % 8));
            let covers = random_small(n, m, 0.2, seed);
            let opt = brute_force(n, &covers);
            let pos = vec![[0.0, 0.0]; m];
            let s = solve_sets_bound(n, &covers, &pos, None, 1.0, 2.0, 2.0);
            assert!(s.bound.markers <= opt, "seed {seed}: {:?}", s.bound);
            assert!(s.bound.lp_value <= opt as f64 + 1e-6, "seed {seed}");
            assert_eq!(s.chosen.len(), opt, "seed {seed}");
            assert!(s.bound.optimal, "seed {seed}: {:?}", s.bound_stats);
            assert_eq!(s.bound.markers, opt, "seed {seed}");
        }
        // Geometric instances: the same reduction and LP as the standalone computation
        // (whose ILP has more time: its bound may be higher, never lower than the LP's),
        // below the search's cover and the optimum.
        for seed in 0..4 {
            let (n, covers, pos) = geometric(30, 30, 300, 5.0, true, seed);
            let s = solve_sets_bound(n, &covers, &pos, None, 5.0, 2.0, 5.0);
            let (lb, st) = bound_sets(n, &covers, 5.0);
            assert!(s.bound.markers <= s.chosen.len(), "seed {seed}");
            assert!(
                (s.bound.lp_value - lb.lp_value).abs() < 1e-6,
                "seed {seed}: {:?} {lb:?}",
                s.bound
            );
            assert!(s.bound.markers >= ceil_lp(s.bound.lp_value), "seed {seed}");
            if lb.optimal {
                assert!(s.bound.markers <= lb.markers, "seed {seed}: {st:?}");
            }
            assert_eq!(s.bound_stats.forced, st.forced);
            assert_eq!(s.bound_stats.regions, st.regions);
            assert_eq!(s.bound_stats.reduced_nonzeros, st.reduced_nonzeros);
        }
    }

    #[test]
    fn the_ilp_is_skipped_only_for_gaps_it_cannot_close() {
        assert!(gap_closable(100, 100));
        assert!(gap_closable(100, 100 + ILP_MAX_GAP));
        assert!(!gap_closable(100, 101 + ILP_MAX_GAP));
        // Large regions: a relative gap.
        assert!(gap_closable(10_000, 10_150));
        assert!(!gap_closable(1000, 1170));
    }
}
