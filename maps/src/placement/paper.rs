//! The paper's marker placement, faithfully ([`Algorithm::Paper`]): rectangular
//! decomposition (Algorithm 1), candidate generation (Algorithm 2) and selective marker
//! removal (Algorithm 3). [`place`] runs all three; [`PaperTrace`] keeps every
//! intermediate result for pictures and tests.
//!
//! # Algorithm 1 — rectangular decomposition
//! 1. **Threshold** the grid to a binary image: free (`0..=FREE_MAX`) or not.
//! 2. **Thin the boundaries**: the one-cell boundary of the obstacles is the set of
//!    non-free cells with a free 4-neighbour (the obstacle image minus its erosion, the
//!    paper's "erode the map boundaries to obtain single pixel width boundaries"). It is
//!    kept in the trace; the scan below finds exactly its vertical pieces as edges.
//! 3. **Scan left to right.** Every column is cut into maximal vertical runs of one class
//!    (free / not free). A *vertical edge* is where a run starts that the previous column
//!    does not have identically (same bottom, same top, same class); it opens a
//!    rectangle. The rectangle is extended column by column while the next column holds
//!    the identical run, and is closed at the first column that does not (the *closing
//!    edge*) or at the end of the map. The result partitions the whole map into
//!    rectangles: maximal vertical strips merged horizontally.
//! 4. **Prune** the rectangles in non-traversable space (the non-free class).
//! 5. **Trim** every remaining rectangle to the traversable region — the targets, free
//!    cells with [`PlacementConfig::target_clearance_m`] clearance, where a person can
//!    stand: it shrinks to the bounding box of its traversable cells, and disappears
//!    when it holds none (slivers in door frames, scan noise).
//!
//! Where the paper is ambiguous, and what we decided:
//! - "Edge" and "closing edge" are not defined; step 3 makes them precise and
//!   deterministic. On a scanned map with ragged walls this yields many narrow strips
//!   (each change of a wall by one cell is an edge); the paper assumes an orthogonal map.
//! - "Traversable region" is taken to be the target cells (so the trimmed rectangles
//!   are where people walk, and a 2.16 m corridor trims to 1.66 m with the default
//!   0.25 m target clearance).
//!
//! # Algorithm 2 — candidates
//! A trimmed rectangle wider than the range `r` (extent in metres, `cells × resolution`)
//! is cut along x into `⌊w / r⌋ + 1` near-equal pieces, each narrower than `r`
//! (Lines 3–4); likewise along y (Lines 6–7); a rectangle longer than `r` in both is cut
//! into the grid of pieces. Every piece contributes its centroid cell (the lower/left
//! middle cell when the middle falls on a cell border), and a piece smaller than `r` in
//! both dimensions also its four corner cells (the algorithm's line
//! `if width < r and height < r`; the prose says "less than half of the range", the
//! pseudo-code wins). A generated cell that is not free with
//! [`PlacementConfig::candidate_clearance_m`] is **snapped** to the nearest valid cell
//! within [`SNAP_RADIUS_M`] (corners of trimmed rectangles sit at the target clearance,
//! just short of the candidate clearance, so dropping them would lose the paper's corner
//! candidates altogether); if there is none it is dropped (counted in the trace).
//! Candidates falling on the same cell are kept once.
//!
//! # Algorithm 3 — selective removal
//! The candidates are sorted by clearance, farthest from obstacles first (stable: ties
//! keep generation order), and the cells each covers are computed with the coverage
//! model ([`super::coverage`]). Then, repeatedly, among the markers whose removal keeps
//! 100 % coverage of the coverable targets (every target some candidate covers), the one
//! is removed that leaves the **maximum overlap** among the remaining markers — the
//! prose's "the combination that has the maximum amount of overlap is retained". The
//! pseudo-code's line "maximum coverage and minimum overlap" contradicts the prose; we
//! follow the prose. Since the union is unchanged by a removal that keeps coverage, the
//! remaining overlap is largest when the removed marker covers the fewest cells; ties go
//! to the marker last in the clearance order (nearest an obstacle). It stops when no
//! marker can be removed. Cover sizes do not change and a marker that cannot be removed
//! never becomes removable later (coverage counts only fall), so the iteration is
//! computed exactly by one pass over the markers in (cover size, reverse clearance rank)
//! order.

use super::cover_sets::{CoverSets, RunCovers};
use super::coverage::{self, CoverageProblem, PlacementError, check_grid, range_cells_sq};
use super::{Algorithm, Candidate, Placement, PlacementConfig};
use crate::edt::ClearanceMap;
use crate::grid::{Cell, OccupancyGrid, is_free_value};

/// How far (metres) a generated candidate may be moved to the nearest cell that is free
/// with the candidate clearance.
pub const SNAP_RADIUS_M: f64 = 0.5;

/// An axis-aligned rectangle of cells, bounds inclusive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Rect {
    /// Left column.
    pub x0: usize,
    /// Bottom row.
    pub y0: usize,
    /// Right column (inclusive).
    pub x1: usize,
    /// Top row (inclusive).
    pub y1: usize,
}

impl Rect {
    /// Width in cells.
    pub fn width(&self) -> usize {
        self.x1 - self.x0 + 1
    }

    /// Height in cells.
    pub fn height(&self) -> usize {
        self.y1 - self.y0 + 1
    }

    /// Number of cells.
    pub fn area(&self) -> usize {
        self.width() * self.height()
    }

    /// True when the cell lies inside.
    pub fn contains(&self, (x, y): Cell) -> bool {
        (self.x0..=self.x1).contains(&x) && (self.y0..=self.y1).contains(&y)
    }

    /// The centroid cell (lower/left middle cell for even sizes).
    pub fn centroid(&self) -> Cell {
        ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)
    }

    /// The four corner cells: lower-left, lower-right, upper-left, upper-right.
    pub fn corners(&self) -> [Cell; 4] {
        [
            (self.x0, self.y0),
            (self.x1, self.y0),
            (self.x0, self.y1),
            (self.x1, self.y1),
        ]
    }
}

/// A rectangle of the left-to-right scan, with its class.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScanRect {
    /// The rectangle.
    pub rect: Rect,
    /// True for free space, false for non-traversable space (pruned).
    pub free: bool,
}

/// Why a candidate was generated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CandidateSource {
    /// The centroid of a piece.
    Centroid,
    /// A corner of a piece smaller than the range in both dimensions.
    Corner,
}

/// Everything the paper's pipeline computed on the way.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperTrace {
    /// Linear indices of the one-cell obstacle boundary (Algorithm 1, Line 1).
    pub boundary: Vec<u32>,
    /// The rectangles of the scan, both classes, partitioning the map.
    pub scanned: Vec<ScanRect>,
    /// The free rectangles left after pruning.
    pub pruned: Vec<Rect>,
    /// The pruned rectangles trimmed to the traversable region (empty ones dropped).
    pub trimmed: Vec<Rect>,
    /// The pieces after segmentation by the range (Algorithm 2).
    pub segments: Vec<Rect>,
    /// Generated cells with their source, before snapping.
    pub generated: Vec<(Cell, CandidateSource)>,
    /// Number of generated cells moved to a valid cell.
    pub snapped: usize,
    /// Number of generated cells with no valid cell within [`SNAP_RADIUS_M`].
    pub dropped: usize,
    /// The candidates, deduplicated and sorted by clearance (farthest first); the
    /// indices below refer to this list.
    pub candidates: Vec<Candidate>,
    /// Number of targets each candidate covers.
    pub cover_sizes: Vec<usize>,
    /// Candidates in the order Algorithm 3 removed them.
    pub removed: Vec<usize>,
    /// The candidates kept (sorted by index).
    pub chosen: Vec<usize>,
}

/// The one-cell obstacle boundary: non-free cells with a free 4-neighbour.
pub fn obstacle_boundary(grid: &OccupancyGrid) -> Vec<u32> {
    let (w, h) = (grid.width, grid.height);
    let free = |x: usize, y: usize| is_free_value(grid.data[y * w + x]);
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if free(x, y) {
                continue;
            }
            let near = (x > 0 && free(x - 1, y))
                || (x + 1 < w && free(x + 1, y))
                || (y > 0 && free(x, y - 1))
                || (y + 1 < h && free(x, y + 1));
            if near {
                out.push((y * w + x) as u32);
            }
        }
    }
    out
}

/// Maximal vertical runs `(y0, y1, free)` of one class in column `x`.
fn column_runs(grid: &OccupancyGrid, x: usize, out: &mut Vec<(usize, usize, bool)>) {
    out.clear();
    let w = grid.width;
    let mut y0 = 0;
    let mut class = is_free_value(grid.data[x]);
    for y in 1..grid.height {
        let c = is_free_value(grid.data[y * w + x]);
        if c != class {
            out.push((y0, y - 1, class));
            y0 = y;
            class = c;
        }
    }
    out.push((y0, grid.height - 1, class));
}

/// Algorithm 1, Lines 2–13: the left-to-right scan (module docs, step 3). The
/// rectangles partition the map; they are listed in order of their closing column.
pub fn scan_rectangles(grid: &OccupancyGrid) -> Vec<ScanRect> {
    let mut out = Vec::new();
    if grid.width == 0 || grid.height == 0 || grid.data.len() != grid.width * grid.height {
        return out;
    }
    // Open rectangles of the previous column: (y0, y1, free, x_start), sorted by y0.
    let mut open: Vec<(usize, usize, bool, usize)> = Vec::new();
    let mut next: Vec<(usize, usize, bool, usize)> = Vec::new();
    let mut runs = Vec::new();
    for x in 0..grid.width {
        column_runs(grid, x, &mut runs);
        next.clear();
        let mut i = 0;
        for &(y0, y1, free) in &runs {
            // Close every open rectangle that starts below this run.
            while i < open.len() && open[i].0 < y0 {
                let (a, b, f, xs) = open[i];
                out.push(close(a, b, f, xs, x - 1));
                i += 1;
            }
            if i < open.len() && open[i].0 == y0 && open[i].1 == y1 && open[i].2 == free {
                next.push(open[i]);
                i += 1;
            } else {
                if i < open.len() && open[i].0 == y0 {
                    let (a, b, f, xs) = open[i];
                    out.push(close(a, b, f, xs, x - 1));
                    i += 1;
                }
                next.push((y0, y1, free, x));
            }
        }
        for &(a, b, f, xs) in &open[i..] {
            out.push(close(a, b, f, xs, x - 1));
        }
        std::mem::swap(&mut open, &mut next);
    }
    for &(a, b, f, xs) in &open {
        out.push(close(a, b, f, xs, grid.width - 1));
    }
    out
}

fn close(y0: usize, y1: usize, free: bool, x0: usize, x1: usize) -> ScanRect {
    ScanRect {
        rect: Rect { x0, y0, x1, y1 },
        free,
    }
}

/// Algorithm 1, Lines 14–20: prunes the non-free rectangles and trims the others to the
/// bounding box of their traversable cells (`traversable[linear index]`). Returns
/// (pruned, trimmed).
pub fn prune_and_trim(
    scanned: &[ScanRect],
    width: usize,
    traversable: &[bool],
) -> (Vec<Rect>, Vec<Rect>) {
    let pruned: Vec<Rect> = scanned.iter().filter(|s| s.free).map(|s| s.rect).collect();
    let trimmed = pruned
        .iter()
        .filter_map(|r| {
            let mut b: Option<Rect> = None;
            for y in r.y0..=r.y1 {
                for x in r.x0..=r.x1 {
                    if traversable[y * width + x] {
                        b = Some(match b {
                            None => Rect {
                                x0: x,
                                y0: y,
                                x1: x,
                                y1: y,
                            },
                            Some(b) => Rect {
                                x0: b.x0.min(x),
                                y0: b.y0.min(y),
                                x1: b.x1.max(x),
                                y1: b.y1.max(y),
                            },
                        });
                    }
                }
            }
            b
        })
        .collect();
    (pruned, trimmed)
}

/// Number of pieces along a side of `cells` cells so that each is shorter than the
/// range (`r_cells`, in cells): 1 when the side is not longer than the range.
fn pieces(cells: usize, r_cells: f64) -> usize {
    let len = cells as f64;
    if r_cells < len {
        ((len / r_cells).floor() as usize + 1).min(cells)
    } else {
        1
    }
}

/// Algorithm 2, Lines 1–8: segments rectangles longer than the range (`range_cells`,
/// in cells) into near-equal pieces shorter than it.
pub fn segment(rects: &[Rect], range_cells: f64) -> Vec<Rect> {
    let mut out = Vec::new();
    for r in rects {
        let (nx, ny) = (
            pieces(r.width(), range_cells),
            pieces(r.height(), range_cells),
        );
        let (w, h) = (r.width(), r.height());
        for j in 0..ny {
            let ya = r.y0 + j * h / ny;
            let yb = r.y0 + (j + 1) * h / ny - 1;
            for i in 0..nx {
                let xa = r.x0 + i * w / nx;
                let xb = r.x0 + (i + 1) * w / nx - 1;
                out.push(Rect {
                    x0: xa,
                    y0: ya,
                    x1: xb,
                    y1: yb,
                });
            }
        }
    }
    out
}

/// Algorithm 2, Lines 9–15: corners (of pieces smaller than the range in both
/// dimensions) and centroids, in that order per piece.
pub fn generate(segments: &[Rect], range_cells: f64) -> Vec<(Cell, CandidateSource)> {
    let mut out = Vec::new();
    for r in segments {
        if (r.width() as f64) < range_cells && (r.height() as f64) < range_cells {
            out.extend(r.corners().iter().map(|&c| (c, CandidateSource::Corner)));
        }
        out.push((r.centroid(), CandidateSource::Centroid));
    }
    out
}

/// The nearest cell to `cell` (within `radius` cells, by distance between centres; ties
/// by row, then column) that is free with `min_clearance_m`.
pub fn snap(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cell: Cell,
    min_clearance_m: f64,
    radius: usize,
) -> Option<Candidate> {
    if let Some(c) = coverage::candidate_at(grid, clearance, cell, min_clearance_m) {
        return Some(c);
    }
    let r = radius as i64;
    let (cx, cy) = (cell.0 as i64, cell.1 as i64);
    let mut best: Option<(i64, Candidate)> = None;
    for dy in -r..=r {
        for dx in -r..=r {
            let d2 = dx * dx + dy * dy;
            if d2 > r * r || best.as_ref().is_some_and(|(b, _)| d2 >= *b) {
                continue;
            }
            let (x, y) = (cx + dx, cy + dy);
            if x < 0 || y < 0 {
                continue;
            }
            if let Some(c) =
                coverage::candidate_at(grid, clearance, (x as usize, y as usize), min_clearance_m)
            {
                best = Some((d2, c));
            }
        }
    }
    best.map(|(_, c)| c)
}

/// Algorithm 3 on a built problem: the candidates kept and the removal order (indices
/// into `problem.candidates`, which must be sorted by clearance, farthest first). The
/// covers are runs of targets ([`RunCovers`]): the paper's candidates are many (50 221 on
/// the 21 000 m² synthetic building), and the pass only counts.
pub fn selective_removal(problem: &CoverageProblem<RunCovers>) -> (Vec<usize>, Vec<usize>) {
    let n = problem.candidates.len();
    let covers = &problem.covers;
    let mut count = vec![0u32; problem.targets.len()];
    for k in 0..n {
        for r in covers.runs(k) {
            count[r.range()].iter_mut().for_each(|c| *c += 1);
        }
    }
    let sizes: Vec<usize> = (0..n).map(|k| covers.size(k)).collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| (sizes[i], std::cmp::Reverse(i)));
    let mut kept = vec![true; n];
    let mut removed = Vec::new();
    for m in order {
        let runs = covers.runs(m);
        if runs
            .iter()
            .all(|r| count[r.range()].iter().all(|&c| c >= 2))
        {
            for r in runs {
                count[r.range()].iter_mut().for_each(|c| *c -= 1);
            }
            kept[m] = false;
            removed.push(m);
        }
    }
    let chosen = (0..n).filter(|&i| kept[i]).collect();
    (chosen, removed)
}

/// The paper's placement (module docs): markers covering every coverable target, and
/// the trace of every step.
pub fn place(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cfg: &PlacementConfig,
) -> Result<(Placement, PaperTrace), PlacementError> {
    check_grid(grid)?;
    range_cells_sq(cfg.range_m, grid.resolution)?;
    if clearance.dist_m.len() != grid.data.len() {
        return Err(PlacementError::InvalidGrid(
            "the clearance map does not match the grid".into(),
        ));
    }
    if !grid.data.iter().any(|&v| is_free_value(v)) {
        return Err(PlacementError::NoFreeCells);
    }
    let targets = coverage::target_cells(grid, clearance, cfg);
    if targets.is_empty() {
        return Err(PlacementError::NoTargets {
            target_clearance_m: cfg.target_clearance_m,
        });
    }
    let mut traversable = vec![false; grid.data.len()];
    for &t in &targets {
        traversable[t as usize] = true;
    }
    drop(targets);

    // Algorithm 1.
    let boundary = obstacle_boundary(grid);
    let scanned = scan_rectangles(grid);
    let (pruned, trimmed) = prune_and_trim(&scanned, grid.width, &traversable);
    drop(traversable);

    // Algorithm 2.
    let range_cells = cfg.range_m / grid.resolution;
    let segments = segment(&trimmed, range_cells);
    let generated = generate(&segments, range_cells);
    let snap_cells = (SNAP_RADIUS_M / grid.resolution).floor() as usize;
    let (mut snapped, mut dropped) = (0, 0);
    let mut seen = std::collections::HashSet::new();
    let mut candidates = Vec::new();
    for &(cell, _) in &generated {
        match snap(grid, clearance, cell, cfg.candidate_clearance_m, snap_cells) {
            Some(c) => {
                if c.cell != cell {
                    snapped += 1;
                }
                if seen.insert(c.cell) {
                    candidates.push(c);
                }
            }
            None => dropped += 1,
        }
    }
    if candidates.is_empty() {
        return Err(PlacementError::NoCandidates {
            candidate_clearance_m: cfg.candidate_clearance_m,
        });
    }

    // Algorithm 3.
    candidates.sort_by(|a, b| b.clearance_m.total_cmp(&a.clearance_m));
    let problem = CoverageProblem::<RunCovers>::build_stored(
        grid,
        clearance,
        candidates,
        cfg,
        coverage::DEFAULT_MAX_COVER_BYTES,
    )?;
    let (chosen, removed) = selective_removal(&problem);
    let covered = problem.covered_by(&chosen).iter().filter(|&&c| c).count();
    let placement = Placement {
        algorithm: Algorithm::Paper,
        range_m: cfg.range_m,
        markers: chosen.iter().map(|&i| problem.candidates[i]).collect(),
        coverable_cells: problem.coverable_count(),
        covered_cells: covered,
        uncoverable: problem.uncoverable_positions(),
        lower_bound: None,
    };
    tracing::debug!(
        rectangles = trimmed.len(),
        segments = segments.len(),
        candidates = problem.candidates.len(),
        cover_runs = problem.covers.run_count(),
        cover_bytes = problem.covers.heap_bytes(),
        markers = chosen.len(),
        "paper placement"
    );
    let trace = PaperTrace {
        boundary,
        scanned,
        pruned,
        trimmed,
        segments,
        generated,
        snapped,
        dropped,
        cover_sizes: (0..problem.candidates.len())
            .map(|k| problem.covers.size(k))
            .collect(),
        candidates: problem.candidates,
        removed,
        chosen,
    };
    Ok((placement, trace))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edt::clearance_map;
    use crate::grid::{FREE, OCCUPIED};
    use crate::placement::detection::Detection;
    use proptest::prelude::*;

    /// Independent exact test: does the closed square of cell `(x, y)` meet the segment
    /// between the centres of `a` and `b`? Doubled coordinates (centres odd), separating
    /// axes: the box's axes via the bounding boxes, the segment's normal via the signs
    /// of the four corners.
    fn square_meets(x: i64, y: i64, a: Cell, b: Cell) -> bool {
        let (px, py) = (2 * a.0 as i64 + 1, 2 * a.1 as i64 + 1);
        let (qx, qy) = (2 * b.0 as i64 + 1, 2 * b.1 as i64 + 1);
        if px.max(qx) < 2 * x
            || px.min(qx) > 2 * x + 2
            || py.max(qy) < 2 * y
            || py.min(qy) > 2 * y + 2
        {
            return false;
        }
        let (dx, dy) = (qx - px, qy - py);
        let mut pos = false;
        let mut neg = false;
        for (cx, cy) in [(0, 0), (2, 0), (0, 2), (2, 2)] {
            let s = dx * (2 * y + cy - py) - dy * (2 * x + cx - px);
            pos |= s >= 0;
            neg |= s <= 0;
        }
        pos && neg
    }

    /// Brute-force coverage, independent of the code under test.
    fn brute_covers(g: &OccupancyGrid, range_m: f64, c: Cell, t: Cell) -> bool {
        let r = range_m / g.resolution;
        let (dx, dy) = (t.0 as f64 - c.0 as f64, t.1 as f64 - c.1 as f64);
        if dx * dx + dy * dy > r * r + 1e-9 {
            return false;
        }
        for y in c.1.min(t.1)..=c.1.max(t.1) {
            for x in c.0.min(t.0)..=c.0.max(t.0) {
                if square_meets(x as i64, y as i64, c, t) && !g.is_free((x, y)) {
                    return false;
                }
            }
        }
        true
    }

    /// A corridor of `width_m` × `length_m` along x with one crossing corridor of the same
    /// width, `cross_m` long, in the middle; walls one cell thick, all else occupied.
    fn corridor(res: f64, width_m: f64, length_m: f64, cross_m: f64) -> OccupancyGrid {
        let cells = |m: f64| (m / res).round() as usize;
        let (cw, cl, cc) = (cells(width_m), cells(length_m), cells(cross_m));
        let (gw, gh) = (cl + 2, cc + 2);
        let mut g = OccupancyGrid::new(gw, gh, res, [0.0, 0.0], OCCUPIED);
        let ym = (gh - cw) / 2;
        let xm = (gw - cw) / 2;
        for y in 0..gh {
            for x in 0..gw {
                let horiz = x >= 1 && x <= cl && y >= ym && y < ym + cw;
                let vert = y >= 1 && y <= cc && x >= xm && x < xm + cw;
                if horiz || vert {
                    g.set((x, y), FREE);
                }
            }
        }
        g
    }

    /// The paper's model: these tests are about the paper's algorithm.
    fn cfg(range_m: f64) -> PlacementConfig {
        PlacementConfig {
            range_m,
            detection: Detection::paper(),
            ..PlacementConfig::default()
        }
    }

    fn check_full_coverage(g: &OccupancyGrid, cfg: &PlacementConfig) -> (Placement, PaperTrace) {
        let cl = clearance_map(g);
        let (p, trace) = place(g, &cl, cfg).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.covered_cells, p.coverable_cells);
        // Every target (free with the target clearance) not reported uncoverable is
        // covered by some marker, by brute force.
        let unc: std::collections::HashSet<Cell> =
            p.uncoverable.iter().filter_map(|&q| g.cell_at(q)).collect();
        let mut n = 0;
        for i in 0..g.len() {
            let t = g.cell_of_index(i);
            if !g.is_free(t) || cl.at(t) < cfg.target_clearance_m - 1e-6 || unc.contains(&t) {
                continue;
            }
            n += 1;
            assert!(
                p.markers
                    .iter()
                    .any(|m| brute_covers(g, cfg.range_m, m.cell, t)),
                "target {t:?} not covered"
            );
        }
        assert_eq!(n, p.coverable_cells);
        // Markers stand in free space with the candidate clearance.
        for m in &p.markers {
            assert!(g.is_free(m.cell) && cl.at(m.cell) >= cfg.candidate_clearance_m - 1e-6);
        }
        (p, trace)
    }

    #[test]
    fn full_coverage_on_corridor_brute_force() {
        let g = corridor(0.1, 2.15, 20.0, 10.0);
        for r in [1.0, 2.0, 3.0] {
            let (p, _) = check_full_coverage(&g, &cfg(r));
            assert!(p.uncoverable.is_empty());
        }
    }

    #[test]
    fn full_coverage_on_office_with_pockets() {
        let g = crate::synth::office_grid(240, 200, 3);
        let g = OccupancyGrid {
            resolution: 0.1,
            ..g
        };
        let (p, _) = check_full_coverage(&g, &cfg(2.5));
        assert!(!p.markers.is_empty());
    }

    #[test]
    fn rectangles_partition_and_cover_the_free_space() {
        let g = crate::synth::office_grid(300, 240, 5);
        let cl = clearance_map(&g);
        let c = cfg(4.25);
        let (_, tr) = place(&g, &cl, &c).unwrap_or_else(|e| panic!("{e}"));
        // The scan partitions the map, classes agree with the cells.
        let mut owner = vec![0u32; g.len()];
        for s in &tr.scanned {
            for y in s.rect.y0..=s.rect.y1 {
                for x in s.rect.x0..=s.rect.x1 {
                    owner[g.index((x, y))] += 1;
                    assert_eq!(g.is_free((x, y)), s.free);
                }
            }
        }
        assert!(owner.iter().all(|&n| n == 1));
        // Pruned rectangles are exactly the free space.
        let free: usize = tr.pruned.iter().map(Rect::area).sum();
        assert_eq!(free, g.census().0);
        // Trimmed rectangles lie inside their pruned ones, in free space, and hold every
        // traversable cell.
        let targets = coverage::target_cells(&g, &cl, &c);
        let mut inside = vec![false; g.len()];
        for r in &tr.trimmed {
            for y in r.y0..=r.y1 {
                for x in r.x0..=r.x1 {
                    assert!(g.is_free((x, y)));
                    inside[g.index((x, y))] = true;
                }
            }
        }
        assert!(targets.iter().all(|&t| inside[t as usize]));
        // Segments tile the trimmed rectangles and are shorter than the range.
        let seg_area: usize = tr.segments.iter().map(Rect::area).sum();
        let trim_area: usize = tr.trimmed.iter().map(Rect::area).sum();
        assert_eq!(seg_area, trim_area);
        let rc = c.range_m / g.resolution;
        assert!(
            tr.segments
                .iter()
                .all(|s| (s.width() as f64) < rc && (s.height() as f64) < rc)
        );
        // Candidates sorted by clearance, farthest first.
        assert!(
            tr.candidates
                .windows(2)
                .all(|w| w[0].clearance_m >= w[1].clearance_m)
        );
        assert_eq!(tr.chosen.len() + tr.removed.len(), tr.candidates.len());
    }

    #[test]
    fn scan_on_a_simple_l_shape() {
        // Free: columns 0..4 rows 0..2, plus column 2..4 rows 2..5 (an L).
        let mut g = OccupancyGrid::new(4, 5, 1.0, [0.0, 0.0], OCCUPIED);
        for y in 0..2 {
            for x in 0..4 {
                g.set((x, y), FREE);
            }
        }
        for y in 2..5 {
            for x in 2..4 {
                g.set((x, y), FREE);
            }
        }
        let s = scan_rectangles(&g);
        let free: Vec<Rect> = s.iter().filter(|r| r.free).map(|r| r.rect).collect();
        assert_eq!(
            free,
            vec![
                Rect {
                    x0: 0,
                    y0: 0,
                    x1: 1,
                    y1: 1
                },
                Rect {
                    x0: 2,
                    y0: 0,
                    x1: 3,
                    y1: 4
                }
            ]
        );
        assert_eq!(s.iter().filter(|r| !r.free).count(), 1);
        assert_eq!(obstacle_boundary(&g).len(), 4);
    }

    #[test]
    fn segmentation_and_corners() {
        let r = Rect {
            x0: 0,
            y0: 0,
            x1: 99,
            y1: 32,
        };
        // 100 × 33 cells, range 20 cells: 6 × 2 pieces.
        let s = segment(&[r], 20.0);
        assert_eq!(s.len(), 12);
        assert!(s.iter().all(|p| p.width() < 20 && p.height() < 20));
        let g = generate(&s, 20.0);
        assert_eq!(g.len(), 12 * 5);
        // Not longer than the range: kept whole, centroid only when not smaller.
        let s = segment(&[r], 100.0);
        assert_eq!(s, vec![r]);
        assert_eq!(generate(&s, 100.0).len(), 1);
    }

    #[test]
    fn degenerate_inputs() {
        let g = OccupancyGrid::new(10, 10, 0.1, [0.0, 0.0], OCCUPIED);
        let cl = clearance_map(&g);
        assert_eq!(place(&g, &cl, &cfg(1.0)), Err(PlacementError::NoFreeCells));
        let g = OccupancyGrid::new(10, 10, 0.1, [0.0, 0.0], FREE);
        let cl = clearance_map(&g);
        assert!(matches!(
            place(&g, &cl, &cfg(0.05)),
            Err(PlacementError::RangeTooSmall { .. })
        ));
        // A tiny map: 3 × 3 free cells have no cell with 0.25 m clearance.
        let g = OccupancyGrid::new(3, 3, 0.1, [0.0, 0.0], FREE);
        let cl = clearance_map(&g);
        assert!(matches!(
            place(&g, &cl, &cfg(1.0)),
            Err(PlacementError::NoTargets { .. })
        ));
        // Targets but no candidate clearance.
        let g = OccupancyGrid::new(7, 7, 0.1, [0.0, 0.0], FREE);
        let cl = clearance_map(&g);
        let mut c = cfg(1.0);
        c.target_clearance_m = 0.1;
        c.candidate_clearance_m = 1.0;
        assert!(matches!(
            place(&g, &cl, &c),
            Err(PlacementError::NoCandidates { .. })
        ));
        let empty = OccupancyGrid::new(0, 0, 0.1, [0.0, 0.0], FREE);
        assert!(matches!(
            place(&empty, &clearance_map(&empty), &c),
            Err(PlacementError::InvalidGrid(_))
        ));
        // A single free cell with no clearance demands: one marker.
        let mut g = OccupancyGrid::new(3, 3, 1.0, [0.0, 0.0], OCCUPIED);
        g.set((1, 1), FREE);
        let c = PlacementConfig {
            range_m: 1.0,
            candidate_clearance_m: 0.0,
            target_clearance_m: 0.0,
            detection: Detection::paper(),
            ..PlacementConfig::default()
        };
        let (p, _) = place(&g, &clearance_map(&g), &c).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.markers.len(), 1);
        assert_eq!(p.covered_cells, 1);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(40))]
        #[test]
        fn random_maps_are_fully_covered(seed in any::<u64>(), range in 1.0f64..6.0) {
            let mut g = OccupancyGrid::new(24, 18, 0.5, [0.0, 0.0], FREE);
            let mut s = seed | 1;
            for v in &mut g.data {
                s ^= s << 13; s ^= s >> 7; s ^= s << 17;
                if s % 6 == 0 { *v = OCCUPIED; }
            }
            let c = PlacementConfig { range_m: range, candidate_clearance_m: 0.0, target_clearance_m: 0.0, detection: Detection::paper(), ..PlacementConfig::default() };
            let cl = clearance_map(&g);
            let (p, _) = place(&g, &cl, &c).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let unc: std::collections::HashSet<Cell> = p.uncoverable.iter().filter_map(|&q| g.cell_at(q)).collect();
            for i in 0..g.len() {
                let t = g.cell_of_index(i);
                if g.is_free(t) && !unc.contains(&t) {
                    prop_assert!(p.markers.iter().any(|m| brute_covers(&g, range, m.cell, t)));
                }
            }
        }
    }

    #[test]
    fn corridor_marker_counts() {
        // 2.15 m wide, 40 m long, crossed in the middle by a 20 m corridor; 5 cm cells.
        let g = corridor(0.05, 2.15, 40.0, 20.0);
        let cl = clearance_map(&g);
        let free_m2 = g.census().0 as f64 * g.cell_area_m2();
        println!(
            "corridor: {} × {} cells, {free_m2:.1} m² free",
            g.width, g.height
        );
        println!("range_m  rects  segments  candidates  markers  coverable  uncoverable  ms");
        let mut counts = Vec::new();
        for r in [1.0, 2.0, 3.0, 4.25, 5.0, 6.0, 7.0] {
            let t0 = std::time::Instant::now();
            let (p, tr) = place(&g, &cl, &cfg(r)).unwrap_or_else(|e| panic!("{e}"));
            let ms = t0.elapsed().as_secs_f64() * 1e3;
            println!(
                "{r:7.2}  {:5}  {:8}  {:10}  {:7}  {:9}  {:11}  {ms:.0}",
                tr.trimmed.len(),
                tr.segments.len(),
                tr.candidates.len(),
                p.markers.len(),
                p.coverable_cells,
                p.uncoverable.len()
            );
            assert_eq!(p.covered_cells, p.coverable_cells);
            assert!(p.uncoverable.is_empty());
            counts.push(p.markers.len());
        }
        assert!(counts[0] > counts[6]);
    }
}
