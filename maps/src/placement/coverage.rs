//! The coverage model: line of sight, the cells a marker sees, and the set-cover problem.
//!
//! # Definition
//! Work in grid coordinates, one unit per cell, with the centre of cell `(x, y)` at
//! `(x + ½, y + ½)`. A **target** cell `t` is **covered** by a candidate standing in cell
//! `c` when
//! 1. the distance between the two cell centres is at most the range:
//!    `(tx − cx)² + (ty − cy)² ≤ (range_m / resolution)²` (compared as integers against
//!    `⌊(range_m / resolution)²⌋`), and
//! 2. every cell whose **closed** square the straight segment from the centre of `c` to
//!    the centre of `t` meets is free ([`is_free_value`]: occupancy `0..=FREE_MAX`);
//!    occupied, uncertain and unknown cells block, and so does the outside of the grid.
//!    Both end cells are included.
//! 3. when [`PlacementConfig::detection`] is enabled (the default), the wearer's camera
//!    standing at the target's centre detects one of the faces the cuboid would carry
//!    there ([`super::detection`]; the layout from [`face_layout`]): the face turned
//!    towards the camera and large enough in the image. The paper's model stops at 2.
//!
//! A segment between two cell centres never runs *along* a grid line (its end points sit
//! on half-integer coordinates), so the closed squares it meets are the cells whose
//! interior it crosses plus, wherever it passes **exactly through a cell corner**, the
//! two cells beside that corner (the ones it only touches). Requiring those two to be
//! free too is the conservative choice: a ray never squeezes diagonally between two
//! wall cells that touch at a corner. [`line_of_sight`] is the reference implementation
//! of this definition; it walks the segment with exact integer arithmetic.
//!
//! # Fast visibility
//! Walking every segment costs about `π r² · r` cell visits per candidate (1.3 M at an
//! 85-cell range). [`RayTable`] instead precomputes, once per range, a *visibility DAG*
//! over the offsets of the disk, ordered by distance: for every offset `o` the cells
//! `S(o)` of its segment (by [`supercover`], the same walk as [`line_of_sight`]), one
//! **ancestor** `a ∈ S(o)` whose own segment lies on ours, `S(a) ⊆ S(o)` (the longest
//! such; the origin always qualifies), and the **rest** `S(o) ∖ S(a) ∖ {a, o}`. Then
//! exactly
//!
//! > `o` visible ⇔ `o` free ∧ `a` visible ∧ every cell of the rest free,
//!
//! since the three parts make up the whole closed segment. Whether a cell of one
//! segment is on another is the exact integer test `on_segment` (a cell inside the
//! segment's bounding box meets it iff `2 |dx·by − dy·bx| ≤ |dx| + |dy|`).
//!
//! The pass is pure boolean AND, so [`Visibility`] runs it for up to [`LANES`] = 64
//! candidates at once, one bit each: the free flags of every candidate's disk are
//! copied into a window of `u64` masks (the outside of the grid is a clear bit, so the
//! border needs no special case), one pass over the offsets ANDs masks (about 20 reads
//! per offset for 64 candidates), and each candidate's visible cells are read back row
//! by row, in increasing linear index. No branch depends on the map, nothing is
//! allocated, and every step is exact, so the result equals [`covers_reference`] cell
//! for cell: sound (never reports a cell the definition denies) and complete (recall
//! 100 %). Single candidates go through the same pass (a batch of one) and are several
//! times slower per candidate than batches. Tests compare it with an independent brute
//! force on random grids and with [`line_of_sight`] on a noisy office map.

use std::sync::{Arc, Mutex, PoisonError};

use nalgebra::Point2;
use thiserror::Error;

use super::cover_sets::CoverSets;
use super::detection::Detection;
use super::faces::{FaceConfig, face_layout};
use super::{Candidate, PlacementConfig};
use crate::edt::ClearanceMap;
use crate::grid::{Cell, OccupancyGrid, is_free_value};
use crate::pose::pose2;

/// Default ceiling on the estimated size of [`CoverageProblem::covers`] (3 GiB).
pub const DEFAULT_MAX_COVER_BYTES: u64 = 3 << 30;

/// Height in cells of the strips of the spatial order of candidates in
/// [`CoverageProblem::build_with_limit`].
const SPATIAL_STRIP: usize = 16;

/// Tolerance on clearance comparisons (clearances are `f32` metres).
const CLEARANCE_EPS: f64 = 1e-6;

/// What can go wrong when setting up or running a placement.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum PlacementError {
    /// The grid is malformed: zero size, `data.len() != width * height`, a resolution
    /// that is not a positive number, or more cells than fit a `u32` index.
    #[error("invalid grid: {0}")]
    InvalidGrid(String),
    /// The grid has no free cell at all.
    #[error("the map has no free cells")]
    NoFreeCells,
    /// No free cell has the clearance a target needs.
    #[error(
        "no target cells: no free cell has {target_clearance_m} m clearance (lower \
         target_clearance_m or check the map)"
    )]
    NoTargets {
        /// The clearance asked of a target, metres.
        target_clearance_m: f64,
    },
    /// The range is not a number or shorter than one cell.
    #[error("marker range {range_m} m is smaller than one cell ({resolution} m)")]
    RangeTooSmall {
        /// The range asked for, metres.
        range_m: f64,
        /// The grid's cell size, metres.
        resolution: f64,
    },
    /// The coverage sets would not fit the memory limit.
    #[error(
        "coverage problem too large: the cover sets of {candidates} candidates over \
         {targets} targets need up to {estimated_bytes} bytes (~{:.1} GiB), above the \
         limit of {limit_bytes} bytes; use a smaller range, fewer candidates (a coarser \
         candidate spacing) or a coarser map",
        *estimated_bytes as f64 / f64::from(1u32 << 30)
    )]
    TooLarge {
        /// Estimated size of the cover sets, bytes (an upper bound).
        estimated_bytes: u64,
        /// The limit, bytes.
        limit_bytes: u64,
        /// Number of target cells.
        targets: usize,
        /// Number of candidates.
        candidates: usize,
    },
    /// No candidate stands in free space with the required clearance.
    #[error(
        "no candidates: no candidate position is free with {candidate_clearance_m} m \
         clearance"
    )]
    NoCandidates {
        /// The clearance asked of a candidate, metres.
        candidate_clearance_m: f64,
    },
}

/// Checks the grid's shape; the error says what is wrong.
pub(crate) fn check_grid(grid: &OccupancyGrid) -> Result<(), PlacementError> {
    if grid.width == 0 || grid.height == 0 {
        return Err(PlacementError::InvalidGrid("the grid has no cells".into()));
    }
    if grid.data.len() != grid.width * grid.height {
        return Err(PlacementError::InvalidGrid(format!(
            "{} values for {} × {} cells",
            grid.data.len(),
            grid.width,
            grid.height
        )));
    }
    if !(grid.resolution.is_finite() && grid.resolution > 0.0) {
        return Err(PlacementError::InvalidGrid(format!(
            "resolution {} m",
            grid.resolution
        )));
    }
    if grid.data.len() >= u32::MAX as usize {
        return Err(PlacementError::InvalidGrid(format!(
            "{} cells do not fit a u32 index",
            grid.data.len()
        )));
    }
    Ok(())
}

/// The squared range in cells, `⌊(range_m / resolution)²⌋`, or an error when the range
/// is shorter than one cell.
pub fn range_cells_sq(range_m: f64, resolution: f64) -> Result<i64, PlacementError> {
    let r = range_m / resolution;
    if !(r.is_finite() && r >= 1.0) {
        return Err(PlacementError::RangeTooSmall {
            range_m,
            resolution,
        });
    }
    Ok((r * r + 1e-9).floor() as i64)
}

/// Visits, in order from `(0, 0)` to `(dx, dy)`, every cell (as an offset) whose closed
/// square the segment between the two cell centres meets: the cells it crosses and, at
/// an exact corner crossing, the two cells beside the corner (visited just before the
/// diagonal step). Stops early, returning false, when `visit` returns false.
pub fn supercover(dx: i64, dy: i64, mut visit: impl FnMut(i64, i64) -> bool) -> bool {
    let (nx, ny) = (dx.abs(), dy.abs());
    let (sx, sy) = (dx.signum(), dy.signum());
    let (mut ix, mut iy) = (0i64, 0i64);
    let (mut x, mut y) = (0i64, 0i64);
    if !visit(0, 0) {
        return false;
    }
    while ix < nx || iy < ny {
        // Next vertical line crossed at t = (ix + ½)/nx, next horizontal at (iy + ½)/ny.
        let tx = (1 + 2 * ix) * ny;
        let ty = (1 + 2 * iy) * nx;
        if tx == ty {
            // Exactly through a corner: both cells beside it must be free.
            if !visit(x + sx, y) || !visit(x, y + sy) {
                return false;
            }
            x += sx;
            y += sy;
            ix += 1;
            iy += 1;
        } else if tx < ty {
            x += sx;
            ix += 1;
        } else {
            y += sy;
            iy += 1;
        }
        if !visit(x, y) {
            return false;
        }
    }
    true
}

/// The reference definition of line of sight (module docs): true when every cell whose
/// closed square the segment between the centres of `a` and `b` meets — both end cells
/// included — lies inside the grid and is free. Distance is not checked here.
pub fn line_of_sight(grid: &OccupancyGrid, a: Cell, b: Cell) -> bool {
    let (ax, ay) = (a.0 as i64, a.1 as i64);
    let dx = b.0 as i64 - ax;
    let dy = b.1 as i64 - ay;
    let (w, h) = (grid.width as i64, grid.height as i64);
    supercover(dx, dy, |ox, oy| {
        let (x, y) = (ax + ox, ay + oy);
        x >= 0 && y >= 0 && x < w && y < h && grid.is_free((x as usize, y as usize))
    })
}

/// True when `t` is within `range_m` of `c` (cell centres) and in line of sight: the
/// reference definition of coverage.
pub fn covers_reference(grid: &OccupancyGrid, range_m: f64, c: Cell, t: Cell) -> bool {
    let Ok(r2) = range_cells_sq(range_m, grid.resolution) else {
        return false;
    };
    let dx = t.0 as i64 - c.0 as i64;
    let dy = t.1 as i64 - c.1 as i64;
    dx * dx + dy * dy <= r2 && line_of_sight(grid, c, t)
}

/// The visibility DAG over the offsets of a disk (module docs, "Fast visibility").
/// Depends only on the range in cells; reuse it for every candidate.
#[derive(Clone, Debug)]
pub struct RayTable {
    r2: i64,
    radius: i64,
    /// Side of the square window around a candidate, `2 · radius + 1`.
    side: usize,
    /// Offsets `(dx, dy)`, by increasing distance; index 0 is `(0, 0)`.
    offsets: Vec<(i32, i32)>,
    /// Window index (`(dy + r) · side + dx + r`) of each offset.
    win: Vec<u32>,
    /// Window index of the ancestor of each offset (the origin's for the origin).
    anc_win: Vec<u32>,
    /// `rest[rest_start[i]..rest_start[i + 1]]`: the window indices of the cells of the
    /// segment to `i` that are neither on the ancestor's segment nor `i` itself.
    rest_start: Vec<u32>,
    rest: Vec<u32>,
    /// Half width of the disk in each window row: row `dy + r` spans `|dx| ≤ half`.
    half: Vec<u32>,
}

impl RayTable {
    /// [`RayTable::new`], reusing the table of the last call with the same `r2`: a
    /// preparation builds two coverage problems at one range (the paper's and the union
    /// of candidates), a sweep two per range, and building the table is most of a small
    /// map's coverage time. One table is kept (the most recent).
    pub fn shared(r2: i64) -> Self {
        static LAST: Mutex<Option<(i64, Arc<RayTable>)>> = Mutex::new(None);
        let r2 = r2.max(0);
        // A poisoned lock only means another build panicked; the table is still whole.
        let mut last = LAST.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((k, t)) = last.as_ref()
            && *k == r2
        {
            return RayTable::clone(t);
        }
        let table = Arc::new(RayTable::new(r2));
        *last = Some((r2, Arc::clone(&table)));
        RayTable::clone(&table)
    }

    /// The table for a disk of squared radius `r2` cells² (see [`range_cells_sq`]).
    pub fn new(r2: i64) -> Self {
        let r2 = r2.max(0);
        let radius = (r2 as f64).sqrt().floor() as i64;
        let side = (2 * radius + 1) as usize;
        let mut offsets: Vec<(i32, i32)> = Vec::new();
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                if dx * dx + dy * dy <= r2 {
                    offsets.push((dx as i32, dy as i32));
                }
            }
        }
        offsets.sort_by_key(|&(dx, dy)| {
            (
                i64::from(dx) * i64::from(dx) + i64::from(dy) * i64::from(dy),
                dy,
                dx,
            )
        });
        let n = offsets.len();
        let key = |dx: i64, dy: i64| ((dy + radius) as usize) * side + (dx + radius) as usize;
        let mut index_of = vec![u32::MAX; side * side];
        for (i, &(dx, dy)) in offsets.iter().enumerate() {
            index_of[key(i64::from(dx), i64::from(dy))] = i as u32;
        }
        let win: Vec<u32> = offsets
            .iter()
            .map(|&(dx, dy)| key(i64::from(dx), i64::from(dy)) as u32)
            .collect();
        let mut anc_win = Vec::with_capacity(n);
        let mut rest_start = Vec::with_capacity(n + 1);
        let mut rest = Vec::new();
        // Every segment (without its end), as offset indices sorted by distance — the
        // order of the walk; only needed while building.
        let mut seg_start = Vec::with_capacity(n + 1);
        let mut seg: Vec<u32> = Vec::new();
        let mut cur: Vec<u32> = Vec::new();
        for (i, &(dx, dy)) in offsets.iter().enumerate() {
            rest_start.push(rest.len() as u32);
            seg_start.push(seg.len() as u32);
            if i == 0 {
                anc_win.push(win[0]);
                continue;
            }
            cur.clear();
            // The walk is monotone towards the end point, so every cell of it lies in
            // the disk and has a smaller distance (hence a smaller index) than the end.
            supercover(i64::from(dx), i64::from(dy), |ox, oy| {
                cur.push(index_of[key(ox, oy)]);
                true
            });
            cur.retain(|&j| j != i as u32);
            cur.sort_unstable();
            cur.dedup();
            // Ancestor: the cell of our segment with the longest segment lying on ours.
            // Its cells are inside our bounding box, so `on_segment` decides; segments
            // leave ours at their far end, so test from there.
            let mut anc = (0usize, 0u32);
            for &q in cur.iter().rev() {
                let q = q as usize;
                let sq = &seg[seg_start[q] as usize..seg_start[q + 1] as usize];
                if sq.len() + 1 > anc.0
                    && sq.iter().rev().all(|&c| {
                        let (bx, by) = offsets[c as usize];
                        on_segment(dx, dy, bx, by)
                    })
                {
                    anc = (sq.len() + 1, q as u32);
                }
            }
            let a = anc.1 as usize;
            let sa = &seg[seg_start[a] as usize..seg_start[a + 1] as usize];
            for &j in &cur {
                if j != anc.1 && sa.binary_search(&j).is_err() {
                    rest.push(win[j as usize]);
                }
            }
            anc_win.push(win[a]);
            seg.extend_from_slice(&cur);
        }
        rest_start.push(rest.len() as u32);
        let half = (-radius..=radius)
            .map(|dy| {
                // The largest |dx| in the row (exact, whatever the rounding of sqrt).
                let room = r2 - dy * dy;
                let mut h = (room as f64).sqrt().floor() as i64;
                while h * h > room {
                    h -= 1;
                }
                while (h + 1) * (h + 1) <= room {
                    h += 1;
                }
                h as u32
            })
            .collect();
        Self {
            r2,
            radius,
            side,
            offsets,
            win,
            anc_win,
            rest_start,
            rest,
            half,
        }
    }

    /// The table for a range in metres on a grid of `resolution` metres per cell.
    pub fn for_range(range_m: f64, resolution: f64) -> Result<Self, PlacementError> {
        Ok(Self::new(range_cells_sq(range_m, resolution)?))
    }

    /// Number of offsets in the disk.
    pub fn len(&self) -> usize {
        self.offsets.len()
    }

    /// True when the disk is empty (never: it holds at least the centre).
    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }

    /// The squared radius in cells².
    pub fn radius_sq(&self) -> i64 {
        self.r2
    }

    /// Number of offsets whose segment is not just their ancestor's plus themselves
    /// (those that read free flags besides their own).
    pub fn off_segment_offsets(&self) -> usize {
        self.rest_start.windows(2).filter(|w| w[1] > w[0]).count()
    }

    /// Total number of free flags read per batch besides the offsets' own (the cells of
    /// the segments not on the ancestors' segments).
    pub fn extra_checks(&self) -> usize {
        self.rest.len()
    }

    /// Memory held by the table, bytes (about).
    pub fn heap_bytes(&self) -> usize {
        4 * (self.offsets.len() * 2
            + self.win.len()
            + self.anc_win.len()
            + self.rest_start.len()
            + self.rest.len()
            + self.half.len())
    }
}

/// True when the closed square of cell `(bx, by)` meets the segment from the centre of
/// `(0, 0)` to the centre of `(dx, dy)`, for a cell inside the segment's bounding box of
/// cells (`bx` between 0 and `dx`, `by` between 0 and `dy`): the line's side values at
/// the square's corners are `c ± (|dx| + |dy|) / 2` with `c = dx · by − dy · bx`, so the
/// square meets the line iff `2 |c| ≤ |dx| + |dy|`, and the box overlaps the segment's
/// extent on both axes.
#[inline]
fn on_segment(dx: i32, dy: i32, bx: i32, by: i32) -> bool {
    let c = i64::from(dx) * i64::from(by) - i64::from(dy) * i64::from(bx);
    2 * c.abs() <= i64::from(dx.unsigned_abs()) + i64::from(dy.unsigned_abs())
}

/// Number of candidates evaluated together, one bit each.
pub const LANES: usize = 64;

/// Fast visibility from candidate cells of one grid: a [`RayTable`] plus scratch space.
/// Candidates are evaluated in batches of up to [`LANES`], one bit per candidate.
#[derive(Clone, Debug)]
pub struct Visibility<'g> {
    grid: &'g OccupancyGrid,
    table: RayTable,
    /// Scratch window around the batch (side `table.side`): bit `k` is set where the
    /// cell seen from candidate `k` is inside the grid and free.
    free: Vec<u64>,
    /// Scratch window: bit `k` is set where the cell is visible from candidate `k`.
    vis: Vec<u64>,
    /// The cells of the current batch.
    batch: Vec<Cell>,
}

impl<'g> Visibility<'g> {
    /// Visibility on `grid` at `range_m`.
    pub fn new(grid: &'g OccupancyGrid, range_m: f64) -> Result<Self, PlacementError> {
        check_grid(grid)?;
        let table = RayTable::for_range(range_m, grid.resolution)?;
        Ok(Self::with_table(grid, table))
    }

    /// Visibility on `grid` with a prebuilt table.
    pub fn with_table(grid: &'g OccupancyGrid, table: RayTable) -> Self {
        let cells = table.side * table.side;
        Self {
            grid,
            free: vec![0; cells],
            vis: vec![0; cells],
            table,
            batch: Vec::with_capacity(LANES),
        }
    }

    /// The table in use.
    pub fn table(&self) -> &RayTable {
        &self.table
    }

    /// Number of fallback walks done so far: always 0 (the pass has none; kept for
    /// compatibility).
    pub fn fallback_walks(&self) -> u64 {
        0
    }

    /// Appends to `out` the linear indices of the cells visible from `from` within the
    /// range — exactly the cells [`covers_reference`] accepts — in increasing order.
    /// Nothing when `from` is outside the grid or not free. Batches are much faster per
    /// candidate: see [`Visibility::visible_cells_batch`].
    pub fn visible_cells(&mut self, from: Cell, out: &mut Vec<u32>) {
        self.compute(&[from]);
        self.emit(0, None, |i| out.push(i as u32));
    }

    /// Calls `f(k, cell)` with the linear index of every cell visible from `from[k]`
    /// (as [`Visibility::visible_cells`]), candidate after candidate, each in increasing
    /// order of cells.
    pub fn visible_cells_batch(&mut self, from: &[Cell], mut f: impl FnMut(usize, u32)) {
        for (c, chunk) in from.chunks(LANES).enumerate() {
            self.compute(chunk);
            for k in 0..chunk.len() {
                self.emit(k, None, |i| f(c * LANES + k, i as u32));
            }
        }
    }

    /// Computes the visibility masks of up to [`LANES`] candidates.
    fn compute(&mut self, from: &[Cell]) {
        let g = self.grid;
        let t = &self.table;
        let (w, h) = (g.width as i64, g.height as i64);
        self.batch.clear();
        self.batch.extend_from_slice(&from[..from.len().min(LANES)]);
        // Free flags of the disk around every candidate; the outside of the grid is
        // blocked. A candidate outside the grid or not free sees nothing: its centre
        // bit stays clear, and every offset descends from the centre.
        self.free.fill(0);
        for (k, &(x, y)) in self.batch.iter().enumerate() {
            if !g.is_free((x, y)) {
                continue;
            }
            let bit = 1u64 << k;
            for (grid_start, win_start, len) in disk_rows(t, w, h, (x, y)) {
                let row = &mut self.free[win_start..win_start + len];
                let src = &g.data[grid_start..grid_start + len];
                for (m, &v) in row.iter_mut().zip(src) {
                    *m |= bit & 0u64.wrapping_sub(u64::from(is_free_value(v)));
                }
            }
        }
        // One pass over the offsets by distance: an offset is visible iff it is free,
        // its ancestor is visible and the rest of its segment is free.
        let (free, vis) = (&self.free[..], &mut self.vis[..]);
        vis[t.win[0] as usize] = free[t.win[0] as usize];
        let per_offset = t
            .win
            .iter()
            .zip(&t.anc_win)
            .zip(t.rest_start.windows(2))
            .skip(1);
        for ((&wi, &aw), rs) in per_offset {
            let mut m = free[wi as usize] & vis[aw as usize];
            for &c in &t.rest[rs[0] as usize..rs[1] as usize] {
                m &= free[c as usize];
            }
            vis[wi as usize] = m;
        }
    }

    /// Calls `f` with the linear index of every cell visible from candidate `k` of the
    /// current batch, in increasing order; with `keep` (indexed as the window, side
    /// `2 · radius + 1` of the table) only the cells where it is true.
    fn emit(&self, k: usize, keep: Option<&[bool]>, mut f: impl FnMut(usize)) {
        let Some(&(x, y)) = self.batch.get(k) else {
            return;
        };
        let g = self.grid;
        let t = &self.table;
        let (w, h) = (g.width as i64, g.height as i64);
        if x as i64 >= w || y as i64 >= h || keep.is_some_and(|m| m.len() != self.vis.len()) {
            return;
        }
        for (first, win_start, len) in disk_rows(t, w, h, (x, y)) {
            let row = &self.vis[win_start..win_start + len];
            match keep {
                None => {
                    for (i, &m) in row.iter().enumerate() {
                        if (m >> k) & 1 != 0 {
                            f(first + i);
                        }
                    }
                }
                Some(keep) => {
                    let keep = &keep[win_start..win_start + len];
                    for (i, (&m, &s)) in row.iter().zip(keep).enumerate() {
                        if s && (m >> k) & 1 != 0 {
                            f(first + i);
                        }
                    }
                }
            }
        }
    }
}

/// The rows of the disk around a candidate cell `(x, y)` (inside a `w × h` grid),
/// clipped to the grid: `(linear index of the row's first grid cell, its index in the
/// candidate's window, cells in the row)`. The one place where disk rows meet the grid,
/// for loading free flags and for reading visible cells back.
fn disk_rows(
    t: &RayTable,
    w: i64,
    h: i64,
    (x, y): Cell,
) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
    let (cx, cy) = (x as i64, y as i64);
    let (r, side) = (t.radius, t.side);
    t.half.iter().enumerate().filter_map(move |(j, &hw)| {
        let y = cy + j as i64 - r;
        if y < 0 || y >= h {
            return None;
        }
        let hw = i64::from(hw);
        // The candidate is inside the grid, so lo ≤ cx < hi.
        let (lo, hi) = ((cx - hw).max(0), (cx + hw + 1).min(w));
        Some((
            (y * w + lo) as usize,
            j * side + (lo - cx + r) as usize,
            (hi - lo) as usize,
        ))
    })
}

/// Appends to `out` the indices (into the target list) of the targets visible from
/// `from`, sorted. `target_of_cell[linear cell index]` is the target index of a cell or
/// `u32::MAX` when the cell is not a target.
pub fn visible_targets(
    vis: &mut Visibility<'_>,
    target_of_cell: &[u32],
    from: Cell,
    out: &mut Vec<u32>,
) {
    vis.compute(&[from]);
    push_targets(vis, 0, None, target_of_cell, out);
}

/// Appends to `out` the targets visible from candidate `k` of the current batch; with
/// `mask`, only those whose offset from the candidate the detectability mask accepts.
fn push_targets(
    vis: &Visibility<'_>,
    k: usize,
    mask: Option<&DiskMask>,
    target_of_cell: &[u32],
    out: &mut Vec<u32>,
) {
    let start = out.len();
    vis.emit(k, mask.map(|m| &m.seen[..]), |c| {
        let t = target_of_cell[c];
        if t != u32::MAX {
            out.push(t);
        }
    });
    // Cells come in increasing linear index and targets are sorted by it.
    debug_assert!(out[start..].windows(2).all(|w| w[0] < w[1]));
}

/// The target cells of a grid: free cells with at least `cfg.target_clearance_m`
/// clearance, as sorted linear indices.
pub fn target_cells(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cfg: &PlacementConfig,
) -> Vec<u32> {
    let need = cfg.target_clearance_m - CLEARANCE_EPS;
    grid.data
        .iter()
        .enumerate()
        .filter(|&(i, &v)| {
            is_free_value(v)
                && clearance
                    .dist_m
                    .get(i)
                    .is_some_and(|&d| f64::from(d) >= need)
        })
        .map(|(i, _)| i as u32)
        .collect()
}

/// The candidate standing in `cell`, or `None` when the cell is outside the grid, not
/// free, or has less than `min_clearance_m` clearance.
pub fn candidate_at(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cell: Cell,
    min_clearance_m: f64,
) -> Option<Candidate> {
    let c = clearance.at(cell);
    (grid.is_free(cell) && c >= min_clearance_m - CLEARANCE_EPS).then(|| Candidate {
        cell,
        position: grid.cell_center(cell),
        clearance_m: c,
    })
}

/// The detectability model over a candidate's disk ([`super::detection`]): per face
/// layout, which offsets of the disk see one of the faces. Layouts come from the grid
/// ([`faces::face_layout`] with [`FaceConfig::for_placement`]), so a candidate covers only
/// where the faces it would carry are detectable. Eye and cuboid stand at cell centres,
/// as in the rest of the coverage model. There are few distinct layouts (two kinds times
/// [`FaceConfig::axes`] axes), so the masks are computed once each.
struct FaceMasks {
    faces: FaceConfig,
    detection: Detection,
    radius: i64,
    resolution: f64,
    masks: Vec<(Vec<u64>, DiskMask)>,
}

/// Which offsets of the visibility window (radius `⌊√r2⌋` cells, indexed as the
/// [`RayTable`]'s window: `(dy + r) · side + dx + r`) see a layout.
struct DiskMask {
    seen: Vec<bool>,
}

impl FaceMasks {
    fn new(grid: &OccupancyGrid, cfg: &PlacementConfig, r2: i64) -> Self {
        Self {
            faces: FaceConfig::for_placement(cfg.range_m, cfg.marker_length_m()),
            detection: cfg.detection,
            // The window's radius: offsets farther out are outside the range.
            radius: (r2.max(0) as f64).sqrt().floor() as i64,
            resolution: grid.resolution,
            masks: Vec::new(),
        }
    }

    fn mask_at(&mut self, grid: &OccupancyGrid, at: Point2<f64>) -> &DiskMask {
        let yaws = face_layout(grid, at, &self.faces).normal_yaws();
        let same = |k: &[u64]| k.iter().copied().eq(yaws.iter().map(|y| y.to_bits()));
        let i = match self.masks.iter().position(|(k, _)| same(k)) {
            Some(i) => i,
            None => {
                let key: Vec<u64> = yaws.iter().map(|y| y.to_bits()).collect();
                let r = self.radius;
                let side = 2 * r + 1;
                let mut seen = vec![false; (side * side) as usize];
                let origin = Point2::origin();
                // Grid offsets to world directions: the grid may be turned (ROS origin yaw).
                let (sin, cos) = grid.origin[2].sin_cos();
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (gx, gy) = (dx as f64 * self.resolution, dy as f64 * self.resolution);
                        let eye = Point2::new(cos * gx - sin * gy, sin * gx + cos * gy);
                        seen[((dy + r) * side + dx + r) as usize] = self.detection.sees_layout(
                            eye,
                            origin,
                            &yaws,
                            self.faces.hanging_height_m,
                            self.faces.half_depth_m,
                            self.faces.marker_length_m,
                        );
                    }
                }
                self.masks.push((key, DiskMask { seen }));
                self.masks.len() - 1
            }
        };
        &self.masks[i].1
    }
}

/// Batches of [`LANES`] candidates a worker computes per block of a parallel build.
const BLOCK_BATCHES: usize = 4;

/// At most this many threads build the cover sets.
pub const MAX_BUILD_THREADS: usize = 8;

/// Threads of a cover-set build: the machine's parallelism (at most
/// [`MAX_BUILD_THREADS`]), or `WAYMARK_THREADS` when set (`1`: sequential).
pub fn build_threads() -> usize {
    let available = std::thread::available_parallelism().map_or(1, usize::from);
    std::env::var("WAYMARK_THREADS")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .unwrap_or(available)
        .clamp(1, MAX_BUILD_THREADS)
}

/// One thread's share of a cover-set build: its own visibility scratch and face masks,
/// and the targets of the candidates of its part of a block.
struct CoverWorker<'g> {
    vis: Visibility<'g>,
    masks: Option<FaceMasks>,
    /// One set per candidate of the last part, in its order (reused between blocks).
    bufs: Vec<Vec<u32>>,
}

impl CoverWorker<'_> {
    /// The targets every candidate of `part` (indices into `candidates`) covers, into
    /// `self.bufs`.
    fn run(
        &mut self,
        grid: &OccupancyGrid,
        candidates: &[Candidate],
        part: &[u32],
        target_of_cell: &[u32],
    ) {
        self.bufs.resize_with(part.len(), Vec::new);
        self.bufs.truncate(part.len());
        let mut cells = Vec::with_capacity(LANES);
        for (b, chunk) in part.chunks(LANES).enumerate() {
            cells.clear();
            cells.extend(chunk.iter().map(|&k| candidates[k as usize].cell));
            self.vis.compute(&cells);
            for (lane, &k) in chunk.iter().enumerate() {
                let buf = &mut self.bufs[b * LANES + lane];
                buf.clear();
                let mask = self
                    .masks
                    .as_mut()
                    .map(|m| m.mask_at(grid, candidates[k as usize].position));
                push_targets(&self.vis, lane, mask, target_of_cell, buf);
            }
        }
    }
}

/// The set-cover instance of a placement: which candidate covers which target. The
/// cover sets are plain vectors unless another [`CoverSets`] storage is asked for
/// ([`CoverageProblem::build_stored`]).
#[derive(Clone, Debug, PartialEq)]
pub struct CoverageProblem<S = Vec<Vec<u32>>> {
    /// Grid columns.
    pub width: usize,
    /// Grid rows.
    pub height: usize,
    /// Cell side, metres.
    pub resolution: f64,
    /// Grid origin `[x, y, yaw]`.
    pub origin: [f64; 3],
    /// Linear cell indices of the target cells, sorted.
    pub targets: Vec<u32>,
    /// The valid candidates (free, with the candidate clearance), in the order given.
    pub candidates: Vec<Candidate>,
    /// Per candidate: sorted indices into `targets` of the targets it covers.
    pub covers: S,
    /// Indices into `targets` that no candidate covers, sorted.
    pub uncoverable: Vec<u32>,
}

impl CoverageProblem {
    /// Builds the problem with the [`DEFAULT_MAX_COVER_BYTES`] memory limit. Candidates
    /// that are outside the grid, not free or below `cfg.candidate_clearance_m` are
    /// dropped.
    pub fn build(
        grid: &OccupancyGrid,
        clearance: &ClearanceMap,
        candidates: Vec<Candidate>,
        cfg: &PlacementConfig,
    ) -> Result<Self, PlacementError> {
        Self::build_with_limit(grid, clearance, candidates, cfg, DEFAULT_MAX_COVER_BYTES)
    }

    /// As [`CoverageProblem::build`] with an explicit limit on the size of the cover sets
    /// in bytes. Before any ray is cast an upper bound is computed: for every candidate
    /// the number of targets within range (ignoring walls) × 4 bytes. When it is within
    /// the limit the sets are built; otherwise (the bound is loose where walls hide most
    /// of the disk) they are built while their actual size is counted, and the build is
    /// refused with [`PlacementError::TooLarge`] (an extrapolated size) as soon as the
    /// limit is passed — memory never grows past the limit.
    pub fn build_with_limit(
        grid: &OccupancyGrid,
        clearance: &ClearanceMap,
        candidates: Vec<Candidate>,
        cfg: &PlacementConfig,
        max_bytes: u64,
    ) -> Result<Self, PlacementError> {
        Self::build_stored(grid, clearance, candidates, cfg, max_bytes)
    }
}

impl<S: CoverSets> CoverageProblem<S> {
    /// As [`CoverageProblem::build_with_limit`], with the cover sets stored as `S` (for
    /// example [`RunCovers`](super::cover_sets::RunCovers), far less memory). The
    /// sets, and which problems the limit refuses, are the same whatever the storage:
    /// the limit counts the bytes of the plain vectors (an upper bound for runs of at
    /// least two targets on average).
    ///
    /// The sets are computed on the machine's cores ([`build_threads`]: at most
    /// [`MAX_BUILD_THREADS`], `WAYMARK_THREADS` overrides); the result does not depend on
    /// their number.
    pub fn build_stored(
        grid: &OccupancyGrid,
        clearance: &ClearanceMap,
        candidates: Vec<Candidate>,
        cfg: &PlacementConfig,
        max_bytes: u64,
    ) -> Result<Self, PlacementError> {
        Self::build_threads(grid, clearance, candidates, cfg, max_bytes, build_threads())
    }

    /// [`CoverageProblem::build_stored`] on `threads` threads (at least one).
    fn build_threads(
        grid: &OccupancyGrid,
        clearance: &ClearanceMap,
        candidates: Vec<Candidate>,
        cfg: &PlacementConfig,
        max_bytes: u64,
        threads: usize,
    ) -> Result<Self, PlacementError> {
        let threads = threads.max(1);
        check_grid(grid)?;
        let r2 = range_cells_sq(cfg.range_m, grid.resolution)?;
        if clearance.dist_m.len() != grid.data.len() {
            return Err(PlacementError::InvalidGrid(
                "the clearance map does not match the grid".into(),
            ));
        }
        if !grid.data.iter().any(|&v| is_free_value(v)) {
            return Err(PlacementError::NoFreeCells);
        }
        let targets = target_cells(grid, clearance, cfg);
        if targets.is_empty() {
            return Err(PlacementError::NoTargets {
                target_clearance_m: cfg.target_clearance_m,
            });
        }
        let candidates: Vec<Candidate> = candidates
            .into_iter()
            .filter_map(|c| {
                candidate_at(grid, clearance, c.cell, cfg.candidate_clearance_m).map(|v| {
                    Candidate {
                        position: c.position,
                        ..v
                    }
                })
            })
            .collect();
        if candidates.is_empty() {
            return Err(PlacementError::NoCandidates {
                candidate_clearance_m: cfg.candidate_clearance_m,
            });
        }
        // The bound ignores walls and is loose on maps with many rooms; when it is above
        // the limit the sets are built with their actual size watched instead.
        let bound = estimate_cover_bytes(grid, &targets, &candidates, r2);
        let watch = bound > max_bytes;
        let mut target_of_cell = vec![u32::MAX; grid.data.len()];
        for (k, &c) in targets.iter().enumerate() {
            target_of_cell[c as usize] = k as u32;
        }
        let table = RayTable::shared(r2);
        let mut workers: Vec<CoverWorker<'_>> = (0..threads)
            .map(|_| CoverWorker {
                vis: Visibility::with_table(grid, table.clone()),
                masks: cfg.detection.enabled.then(|| FaceMasks::new(grid, cfg, r2)),
                bufs: Vec::new(),
            })
            .collect();
        drop(table);
        let mut covers = S::with_candidates(candidates.len());
        let mut seen = vec![false; targets.len()];
        let mut bytes: u64 = 0;
        // Unless the size is watched (the running total decides when to stop), the
        // candidates are evaluated in a spatial order, strips of rows then columns, so
        // that the disks of a batch and of consecutive batches overlap in the caches.
        let mut order: Vec<u32> = (0..candidates.len() as u32).collect();
        if !watch {
            order.sort_by_key(|&k| {
                let (x, y) = candidates[k as usize].cell;
                (y / SPATIAL_STRIP, x, y)
            });
        }
        // Blocks of BLOCK_BATCHES batches per worker, computed in parallel (one scoped
        // thread per extra worker), then stored in order: the sets, and where a watched
        // build stops, are the same for any number of threads.
        let per_block = LANES * BLOCK_BATCHES * threads;
        let mut done = 0usize;
        for block in order.chunks(per_block) {
            let parts: Vec<&[u32]> = block.chunks(LANES * BLOCK_BATCHES).collect();
            let cands = &candidates[..];
            let toc = &target_of_cell[..];
            std::thread::scope(|scope| {
                let mut rest = workers.iter_mut().zip(&parts);
                let first = rest.next();
                let handles: Vec<_> = rest
                    .map(|(w, part)| scope.spawn(move || w.run(grid, cands, part, toc)))
                    .collect();
                if let Some((w, part)) = first {
                    w.run(grid, cands, part, toc);
                }
                for h in handles {
                    if let Err(panic) = h.join() {
                        std::panic::resume_unwind(panic);
                    }
                }
            });
            for (w, part) in workers.iter().zip(&parts) {
                for (&k, buf) in part.iter().zip(&w.bufs) {
                    done += 1;
                    for &t in buf {
                        seen[t as usize] = true;
                    }
                    bytes += buf.len() as u64 * 4 + 24;
                    if watch && bytes > max_bytes {
                        // Extrapolate from the candidates done so far, never below the
                        // limit.
                        let done = done as f64 / candidates.len() as f64;
                        let estimated_bytes = ((bytes as f64 / done) as u64).max(max_bytes + 1);
                        return Err(PlacementError::TooLarge {
                            estimated_bytes,
                            limit_bytes: max_bytes,
                            targets: targets.len(),
                            candidates: candidates.len(),
                        });
                    }
                    covers.set(k as usize, buf);
                }
            }
        }
        drop(workers);
        let uncoverable = (0..targets.len() as u32)
            .filter(|&t| !seen[t as usize])
            .collect();
        Ok(Self {
            width: grid.width,
            height: grid.height,
            resolution: grid.resolution,
            origin: grid.origin,
            targets,
            candidates,
            covers,
            uncoverable,
        })
    }

    /// Number of targets some candidate covers.
    pub fn coverable_count(&self) -> usize {
        self.targets.len() - self.uncoverable.len()
    }

    /// Per target: covered by one of the `chosen` candidates (indices into
    /// `candidates`; out-of-range indices are ignored).
    pub fn covered_by(&self, chosen: &[usize]) -> Vec<bool> {
        let mut cov = vec![false; self.targets.len()];
        for &c in chosen {
            if c < self.covers.candidates() {
                self.covers.for_each_target(c, |t| cov[t as usize] = true);
            }
        }
        cov
    }

    /// True when the `chosen` candidates cover every coverable target.
    pub fn is_covering(&self, chosen: &[usize]) -> bool {
        let cov = self.covered_by(chosen);
        let mut unc = self.uncoverable.iter().peekable();
        cov.iter().enumerate().all(|(t, &c)| {
            if unc.peek().is_some_and(|&&u| u as usize == t) {
                unc.next();
                true
            } else {
                c
            }
        })
    }

    /// The grid cell of target `t` (index into `targets`).
    pub fn target_cell(&self, t: usize) -> Cell {
        let i = self.targets[t] as usize;
        (i % self.width, i / self.width)
    }

    /// The world position (cell centre) of target `t` (index into `targets`).
    pub fn target_position(&self, t: usize) -> Point2<f64> {
        let (x, y) = self.target_cell(t);
        let local = Point2::new(
            (x as f64 + 0.5) * self.resolution,
            (y as f64 + 0.5) * self.resolution,
        );
        pose2(self.origin[0], self.origin[1], self.origin[2]) * local
    }

    /// World positions of the uncoverable targets.
    pub fn uncoverable_positions(&self) -> Vec<Point2<f64>> {
        self.uncoverable
            .iter()
            .map(|&t| self.target_position(t as usize))
            .collect()
    }
}

/// Upper bound on the bytes of the cover sets: per candidate, targets within range
/// (ignoring walls) × 4 bytes, plus the vector headers.
fn estimate_cover_bytes(
    grid: &OccupancyGrid,
    targets: &[u32],
    candidates: &[Candidate],
    r2: i64,
) -> u64 {
    let (w, h) = (grid.width, grid.height);
    // Row prefix sums of the target mask: prefix[y * (w + 1) + x] = targets in row y < x.
    let mut prefix = vec![0u32; (w + 1) * h];
    let mut mask = vec![false; w * h];
    for &t in targets {
        mask[t as usize] = true;
    }
    for y in 0..h {
        let row = &mask[y * w..(y + 1) * w];
        let p = &mut prefix[y * (w + 1)..(y + 1) * (w + 1)];
        for x in 0..w {
            p[x + 1] = p[x] + u32::from(row[x]);
        }
    }
    let radius = (r2 as f64).sqrt().floor() as i64;
    let half: Vec<i64> = (0..=radius)
        .map(|dy| ((r2 - dy * dy) as f64).sqrt().floor() as i64)
        .collect();
    let mut total: u64 = 0;
    for c in candidates {
        let (cx, cy) = (c.cell.0 as i64, c.cell.1 as i64);
        for dy in -radius..=radius {
            let y = cy + dy;
            if y < 0 || y >= h as i64 {
                continue;
            }
            let hw = half[dy.unsigned_abs() as usize];
            let x0 = (cx - hw).max(0) as usize;
            let x1 = ((cx + hw + 1).min(w as i64)).max(0) as usize;
            if x1 > x0 {
                let p = &prefix[y as usize * (w + 1)..];
                total += u64::from(p[x1] - p[x0]);
            }
        }
    }
    total * 4 + candidates.len() as u64 * 24
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edt::clearance_map;
    use crate::grid::{FREE, OCCUPIED, UNKNOWN};
    use proptest::prelude::*;

    /// Independent brute force: does the closed square of cell (x, y) (grid units,
    /// corners at integers) meet the segment p → q? Exact in rationals via i128: the
    /// segment meets the box iff it is not separated by one of the box's axes or by the
    /// segment's own normal (separating axis theorem), with coordinates doubled so that
    /// centres are odd integers.
    fn square_meets_segment(x: i64, y: i64, p: (i64, i64), q: (i64, i64)) -> bool {
        // Doubled coordinates: box [2x, 2x + 2] × [2y, 2y + 2].
        let (bx0, bx1, by0, by1) = (2 * x, 2 * x + 2, 2 * y, 2 * y + 2);
        if p.0.max(q.0) < bx0 || p.0.min(q.0) > bx1 || p.1.max(q.1) < by0 || p.1.min(q.1) > by1 {
            return false;
        }
        let (dx, dy) = (i128::from(q.0 - p.0), i128::from(q.1 - p.1));
        let side = |cx: i64, cy: i64| dx * i128::from(cy - p.1) - dy * i128::from(cx - p.0);
        let s = [
            side(bx0, by0),
            side(bx1, by0),
            side(bx0, by1),
            side(bx1, by1),
        ];
        !(s.iter().all(|&v| v > 0) || s.iter().all(|&v| v < 0))
    }

    /// Brute-force line of sight: every cell in the bounding box whose closed square
    /// meets the segment must be free.
    fn brute_los(g: &OccupancyGrid, a: Cell, b: Cell) -> bool {
        let p = (2 * a.0 as i64 + 1, 2 * a.1 as i64 + 1);
        let q = (2 * b.0 as i64 + 1, 2 * b.1 as i64 + 1);
        let (x0, x1) = (a.0.min(b.0), a.0.max(b.0));
        let (y0, y1) = (a.1.min(b.1), a.1.max(b.1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                if square_meets_segment(x as i64, y as i64, p, q) && !g.is_free((x, y)) {
                    return false;
                }
            }
        }
        true
    }

    /// The paper's model (range and line of sight), which most of these tests are
    /// about; `detection_removes_the_blind_stretch_under_a_corridor_cuboid` turns the
    /// camera model on.
    fn cfg(range_m: f64) -> PlacementConfig {
        PlacementConfig {
            range_m,
            candidate_clearance_m: 0.0,
            target_clearance_m: 0.0,
            detection: Detection::paper(),
            ..PlacementConfig::default()
        }
    }

    #[test]
    fn the_sets_do_not_depend_on_the_number_of_threads() {
        // An office with rooms, the dense lattice, the camera model on: one thread, and
        // more threads than a block of this map fills (a short last block).
        let g = crate::synth::office_grid(300, 200, 3);
        let cm = clearance_map(&g);
        let cfg = PlacementConfig::default();
        let (cands, _) = super::super::better::dense_candidates(&g, &cm, &cfg);
        assert!(cands.len() > 2 * LANES * BLOCK_BATCHES, "{}", cands.len());
        let build = |threads, max_bytes| {
            CoverageProblem::<Vec<Vec<u32>>>::build_threads(
                &g,
                &cm,
                cands.clone(),
                &cfg,
                max_bytes,
                threads,
            )
        };
        let one = build(1, DEFAULT_MAX_COVER_BYTES).unwrap();
        assert!(one.covers.iter().map(Vec::len).sum::<usize>() > 0);
        for threads in [2, 3, 5] {
            assert_eq!(
                build(threads, DEFAULT_MAX_COVER_BYTES).unwrap(),
                one,
                "{threads}"
            );
        }
        // A watched build stops at the same candidate with the same estimate.
        let limit = one
            .covers
            .iter()
            .map(|c| c.len() as u64 * 4 + 24)
            .sum::<u64>()
            / 3;
        let refused = build(1, limit).unwrap_err();
        assert!(
            matches!(refused, PlacementError::TooLarge { .. }),
            "{refused:?}"
        );
        assert_eq!(build(3, limit).unwrap_err(), refused);
    }

    #[test]
    fn detection_removes_the_blind_stretch_under_a_corridor_cuboid() {
        // A 20 m × 2 m corridor at 5 cm, walls around; one candidate in the middle.
        let (w, h) = (400, 40);
        let mut g = OccupancyGrid::new(w + 2, h + 2, 0.05, [0.0, 0.0], FREE);
        for x in 0..w + 2 {
            g.set((x, 0), OCCUPIED);
            g.set((x, h + 1), OCCUPIED);
        }
        for y in 0..h + 2 {
            g.set((0, y), OCCUPIED);
            g.set((w + 1, y), OCCUPIED);
        }
        let cl = clearance_map(&g);
        let at = (201, 21);
        let c: Vec<Candidate> = candidate_at(&g, &cl, at, 0.0).into_iter().collect();
        let paper = CoverageProblem::build(&g, &cl, c.clone(), &cfg(4.25)).unwrap();
        let camera_cfg = PlacementConfig {
            detection: Detection::default(),
            ..cfg(4.25)
        };
        let camera = CoverageProblem::build(&g, &cl, c, &camera_cfg).unwrap();
        let cells = |p: &CoverageProblem| -> Vec<Cell> {
            p.covers[0]
                .iter()
                .map(|&t| {
                    let i = p.targets[t as usize] as usize;
                    (i % p.width, i / p.width)
                })
                .collect()
        };
        let (seen_paper, seen_camera) = (cells(&paper), cells(&camera));
        // The camera sees a subset: nothing right under the cuboid, the far ends of its
        // disk along the corridor still.
        assert!(seen_camera.iter().all(|c| seen_paper.contains(c)));
        assert!(seen_paper.contains(&at) && !seen_camera.contains(&at));
        assert!(seen_camera.contains(&(at.0 + 60, at.1)));
        assert!(seen_camera.contains(&(at.0 - 60, at.1)));
        let blind = seen_paper.len() - seen_camera.len();
        let blind_m2 = blind as f64 * 0.05 * 0.05;
        // About half a metre of the 2 m wide corridor.
        assert!((0.6..=2.0).contains(&blind_m2), "{blind_m2} m² blind");
        // Every cell the problem counts, the model agrees with cell by cell.
        let faces = FaceConfig::for_placement(4.25, 0.2);
        let yaws = face_layout(&g, g.cell_center(at), &faces).normal_yaws();
        assert_eq!(yaws.len(), 2, "a corridor cuboid");
        for &t in &seen_paper {
            let model = Detection::default().sees_layout(
                g.cell_center(t),
                g.cell_center(at),
                &yaws,
                faces.hanging_height_m,
                faces.half_depth_m,
                0.2,
            );
            assert_eq!(model, seen_camera.contains(&t), "{t:?}");
        }
    }

    #[test]
    fn corner_rule_is_conservative() {
        let mut g = OccupancyGrid::new(5, 5, 1.0, [0.0, 0.0], FREE);
        assert!(line_of_sight(&g, (0, 0), (2, 2)));
        // One wall cell beside the corner (1, 1)-(0.5..) blocks the diagonal.
        g.set((1, 0), OCCUPIED);
        assert!(!line_of_sight(&g, (0, 0), (2, 2)));
        assert!(!brute_los(&g, (0, 0), (2, 2)));
        g.set((1, 0), FREE);
        g.set((0, 1), UNKNOWN);
        assert!(!line_of_sight(&g, (0, 0), (2, 2)));
        g.set((0, 1), 50);
        assert!(!line_of_sight(&g, (0, 0), (1, 1)));
        // A shallow line does not touch (0, 1).
        assert!(line_of_sight(&g, (0, 0), (4, 1)));
        assert!(line_of_sight(&g, (2, 2), (2, 2)));
        assert!(!line_of_sight(&g, (0, 0), (7, 0)));
    }

    #[test]
    fn reference_matches_brute_force_exhaustively() {
        let mut rng = 12345u64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng
        };
        let mut g = OccupancyGrid::new(13, 11, 1.0, [0.0, 0.0], FREE);
        for v in &mut g.data {
            if next() % 7 == 0 {
                *v = OCCUPIED;
            }
        }
        for a in 0..g.len() {
            for b in 0..g.len() {
                let (ca, cb) = (g.cell_of_index(a), g.cell_of_index(b));
                assert_eq!(
                    line_of_sight(&g, ca, cb),
                    brute_los(&g, ca, cb),
                    "{ca:?}->{cb:?}"
                );
            }
        }
    }

    fn brute_visible(g: &OccupancyGrid, range_m: f64, c: Cell) -> Vec<u32> {
        let r = range_m / g.resolution;
        let mut out = Vec::new();
        for i in 0..g.len() {
            let t = g.cell_of_index(i);
            let dx = t.0 as f64 - c.0 as f64;
            let dy = t.1 as f64 - c.1 as f64;
            if dx * dx + dy * dy <= r * r + 1e-9 && brute_los(g, c, t) {
                out.push(i as u32);
            }
        }
        out
    }

    #[test]
    fn on_segment_is_supercover_membership() {
        // Every cell of the bounding box of every segment of a disk of radius 20.
        for dy in -20i64..=20 {
            for dx in -20i64..=20 {
                let mut cells = Vec::new();
                supercover(dx, dy, |x, y| {
                    cells.push((x, y));
                    true
                });
                for by in dy.min(0)..=dy.max(0) {
                    for bx in dx.min(0)..=dx.max(0) {
                        assert_eq!(
                            on_segment(dx as i32, dy as i32, bx as i32, by as i32),
                            cells.contains(&(bx, by)),
                            "({bx}, {by}) on 0 → ({dx}, {dy})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn batches_equal_single_candidates() {
        let mut g = crate::synth::office_grid(120, 90, 3);
        g.set((0, 0), FREE);
        let mut vis = Visibility::new(&g, 1.5).unwrap_or_else(|e| panic!("{e}"));
        // Free and blocked cells, the border, and more than one batch.
        let cells: Vec<Cell> = (0..g.len())
            .step_by(61)
            .map(|i| g.cell_of_index(i))
            .chain([(0, 0), (119, 89), (500, 3)])
            .collect();
        assert!(cells.len() > LANES);
        let mut batched = vec![Vec::new(); cells.len()];
        vis.visible_cells_batch(&cells, |k, i| batched[k].push(i));
        for (k, &c) in cells.iter().enumerate() {
            let mut single = Vec::new();
            vis.visible_cells(c, &mut single);
            assert_eq!(single, batched[k], "{c:?}");
            assert_eq!(single.is_empty(), !g.is_free(c), "{c:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn fast_visibility_equals_brute_force_on_random_grids(
            w in 3usize..24, h in 3usize..24, density in 0u32..40, seed in any::<u64>(),
            range in 1.0f64..12.0, cx in 0usize..24, cy in 0usize..24,
        ) {
            let mut g = OccupancyGrid::new(w, h, 1.0, [0.0, 0.0], FREE);
            let mut s = seed | 1;
            for v in &mut g.data {
                s ^= s << 13; s ^= s >> 7; s ^= s << 17;
                if (s % 100) < u64::from(density) { *v = if s % 3 == 0 { UNKNOWN } else { OCCUPIED }; }
            }
            let c = (cx % w, cy % h);
            let mut vis = Visibility::new(&g, range).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let mut fast = Vec::new();
            vis.visible_cells(c, &mut fast);
            fast.sort_unstable();
            let truth = brute_visible(&g, range, c);
            for f in &fast {
                prop_assert!(truth.binary_search(f).is_ok(), "unsound: {:?}", g.cell_of_index(*f as usize));
            }
            prop_assert_eq!(fast, truth, "incomplete");
        }
    }

    #[test]
    fn fast_visibility_recall_on_office() {
        // A crop of a synthetic office, with 1 % speckle noise (unknown cells) to make it
        // look like a scanned map.
        let full = crate::synth::office_grid(400, 300, 7);
        let mut g = full.clone();
        let mut s = 99u64;
        for v in &mut g.data {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            if s.is_multiple_of(100) {
                *v = UNKNOWN;
            }
        }
        let range = 2.0;
        let mut vis = Visibility::new(&g, range).unwrap_or_else(|e| panic!("{e}"));
        let (mut fast_n, mut true_n) = (0usize, 0usize);
        let mut buf = Vec::new();
        let mut k = 0;
        for i in (0..g.len()).step_by(997) {
            let c = g.cell_of_index(i);
            if !g.is_free(c) {
                continue;
            }
            k += 1;
            buf.clear();
            vis.visible_cells(c, &mut buf);
            buf.sort_unstable();
            // Reference visibility from the definition.
            let r2 = range_cells_sq(range, g.resolution).unwrap_or(0);
            let rr = (r2 as f64).sqrt() as i64;
            let mut truth = Vec::new();
            for dy in -rr..=rr {
                for dx in -rr..=rr {
                    let (x, y) = (c.0 as i64 + dx, c.1 as i64 + dy);
                    if dx * dx + dy * dy > r2 || x < 0 || y < 0 {
                        continue;
                    }
                    let t = (x as usize, y as usize);
                    if g.contains(t) && line_of_sight(&g, c, t) {
                        truth.push(g.index(t) as u32);
                    }
                }
            }
            truth.sort_unstable();
            for f in &buf {
                assert!(truth.binary_search(f).is_ok(), "unsound");
            }
            fast_n += buf.len();
            true_n += truth.len();
        }
        let recall = fast_n as f64 / true_n as f64;
        println!(
            "recall on noisy office crop, {k} candidates, 2 m: {fast_n}/{true_n} = {:.4}% \
             (table: {} offsets, {} rest cells)",
            100.0 * recall,
            vis.table().len(),
            vis.table().extra_checks()
        );
        assert_eq!(fast_n, true_n, "recall {recall}");
    }

    #[test]
    fn errors() {
        let g = OccupancyGrid::new(10, 10, 0.1, [0.0, 0.0], OCCUPIED);
        let cl = clearance_map(&g);
        assert_eq!(
            CoverageProblem::build(&g, &cl, vec![], &cfg(1.0)),
            Err(PlacementError::NoFreeCells)
        );
        let g = OccupancyGrid::new(10, 10, 0.1, [0.0, 0.0], FREE);
        let cl = clearance_map(&g);
        assert!(matches!(
            CoverageProblem::build(&g, &cl, vec![], &cfg(0.05)),
            Err(PlacementError::RangeTooSmall { .. })
        ));
        assert!(matches!(
            CoverageProblem::build(&g, &cl, vec![], &cfg(f64::NAN)),
            Err(PlacementError::RangeTooSmall { .. })
        ));
        let mut c = cfg(1.0);
        c.target_clearance_m = 5.0;
        assert!(matches!(
            CoverageProblem::build(&g, &cl, vec![], &c),
            Err(PlacementError::NoTargets { .. })
        ));
        assert!(matches!(
            CoverageProblem::build(&g, &cl, vec![], &cfg(1.0)),
            Err(PlacementError::NoCandidates { .. })
        ));
        let cand = |x, y| candidate_at(&g, &cl, (x, y), 0.0);
        let cands: Vec<_> = [cand(5, 5), cand(2, 2)].into_iter().flatten().collect();
        let err = CoverageProblem::build_with_limit(&g, &cl, cands.clone(), &cfg(1.0), 100);
        match err {
            Err(e @ PlacementError::TooLarge { .. }) => {
                let msg = e.to_string();
                assert!(msg.contains("smaller range"), "{msg}");
            }
            other => panic!("{other:?}"),
        }
        let mut bad = g.clone();
        bad.data.pop();
        assert!(matches!(
            CoverageProblem::build(&bad, &cl, cands.clone(), &cfg(1.0)),
            Err(PlacementError::InvalidGrid(_))
        ));
        let p = CoverageProblem::build(&g, &cl, cands, &cfg(1.0)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.candidates.len(), 2);
        assert!(p.uncoverable.len() < p.targets.len());
        assert!(p.is_covering(&[0, 1]) || !p.uncoverable.is_empty() || !p.is_covering(&[0]));
    }

    #[test]
    fn problem_reports_uncoverable_pockets() {
        // Two rooms separated by a wall; the only candidate is in the left room.
        let mut g = OccupancyGrid::new(30, 10, 0.1, [1.0, 2.0], FREE);
        for y in 0..10 {
            g.set((15, y), OCCUPIED);
        }
        let cl = clearance_map(&g);
        let c: Vec<Candidate> = candidate_at(&g, &cl, (7, 5), 0.0).into_iter().collect();
        // The wall-blind bound (290 targets, 1184 bytes) is above 800 bytes, the actual
        // size (150 targets, 624 bytes) is not: built. Below 624 bytes: refused.
        assert!(CoverageProblem::build_with_limit(&g, &cl, c.clone(), &cfg(5.0), 800).is_ok());
        assert!(matches!(
            CoverageProblem::build_with_limit(&g, &cl, c.clone(), &cfg(5.0), 600),
            Err(PlacementError::TooLarge { .. })
        ));
        let p = CoverageProblem::build(&g, &cl, c, &cfg(5.0)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.targets.len(), 290);
        assert_eq!(p.uncoverable.len(), 140);
        assert_eq!(p.coverable_count(), 150);
        assert!(p.is_covering(&[0]));
        assert!(!p.is_covering(&[]));
        let pos = p.uncoverable_positions();
        assert!(pos.iter().all(|q| q.x > 1.0 + 1.5));
        let t = p.targets.iter().position(|&i| i == 5 * 30 + 3).unwrap_or(0);
        let w = p.target_position(t);
        assert!((w.x - 1.35).abs() < 1e-9 && (w.y - 2.55).abs() < 1e-9);
    }
}
