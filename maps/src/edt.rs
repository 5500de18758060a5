//! The exact Euclidean distance transform (EDT) and the clearance map built from it.
//!
//! [`squared_edt`] is the algorithm of Felzenszwalb & Huttenlocher, "Distance Transforms
//! of Sampled Functions" (Theory of Computing 8(19), 2012): a 1-D pass along every column,
//! then the lower envelope of parabolas along every row, in time linear in the number of
//! cells. It is exact: the result is the true squared distance, in cells, between cell
//! centres — not the 3×3 chamfer approximation.
//!
//! Two choices make it fast on one thread:
//! - On a binary image the column pass is a plain distance-to-last-obstacle count. It is
//!   done as two sweeps over whole rows (bottom-up, then top-down), so memory is read and
//!   written contiguously and the compiler vectorises it; no transpose is needed.
//! - The row pass reuses two scratch buffers for all rows and skips the inside of obstacle
//!   runs (their parabolas are dominated by the ends of the run).
//!
//! [`clearance_map`] turns an [`OccupancyGrid`] into metres of clearance per cell.

use nalgebra::Point2;

use crate::grid::{Cell, OccupancyGrid, is_free_value};

/// The squared Euclidean distance transform of a binary image.
///
/// `obstacle` holds `width * height` flags, row by row (`obstacle[y * width + x]`). The
/// result holds, for every cell, the squared distance in cells from its centre to the
/// centre of the nearest obstacle cell; obstacle cells get `0.0`. When the image has no
/// obstacle at all every cell gets [`f32::INFINITY`]. Values are exact integers (as long
/// as they are below 2²⁴, i.e. distances up to 4096 cells; beyond that they are the
/// nearest `f32`).
///
/// # Panics
/// When `obstacle.len() != width * height`.
pub fn squared_edt(obstacle: &[bool], width: usize, height: usize) -> Vec<f32> {
    assert_eq!(
        obstacle.len(),
        width * height,
        "squared_edt: the image must hold width * height flags"
    );
    let mut out = vec![0.0f32; obstacle.len()];
    edt_core(obstacle, |&o| o, width, height, false, &mut out);
    out
}

/// Clearance of every cell of a grid: the distance to the nearest obstacle, in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct ClearanceMap {
    /// Number of columns (as the grid).
    pub width: usize,
    /// Number of rows (as the grid).
    pub height: usize,
    /// Side of a cell in metres (as the grid).
    pub resolution: f64,
    /// World pose `[x, y, yaw]` of the lower-left corner of cell `(0, 0)` (as the grid).
    pub origin: [f64; 3],
    /// `width * height` clearances in metres, row 0 at the bottom (`dist_m[y * width + x]`).
    /// Obstacle cells hold `0.0`.
    pub dist_m: Vec<f32>,
}

impl ClearanceMap {
    /// Clearance of a cell in metres; `0.0` outside the grid (the outside is an obstacle).
    #[inline]
    pub fn at(&self, (x, y): Cell) -> f64 {
        if x < self.width && y < self.height {
            f64::from(self.dist_m[y * self.width + x])
        } else {
            0.0
        }
    }

    /// Clearance of the cell that contains a world point, metres; `0.0` outside the grid.
    pub fn at_point(&self, p: Point2<f64>) -> f64 {
        let (s, c) = self.origin[2].sin_cos();
        let dx = p.x - self.origin[0];
        let dy = p.y - self.origin[1];
        let gx = (c * dx + s * dy) / self.resolution;
        let gy = (-s * dx + c * dy) / self.resolution;
        if !(gx.is_finite() && gy.is_finite()) || gx < 0.0 || gy < 0.0 {
            return 0.0;
        }
        self.at((gx.floor() as usize, gy.floor() as usize))
    }

    /// Clearance of a cell in cells (metres divided by the resolution); `0.0` outside.
    #[inline]
    pub fn at_cells(&self, cell: Cell) -> f64 {
        self.at(cell) / self.resolution
    }
}

/// The clearance map of a grid.
///
/// Obstacles are all cells that are not free (`0..=FREE_MAX`): occupied, uncertain and
/// unknown cells alike. The outside of the grid is an obstacle too: it is taken as a ring
/// of obstacle cells just outside the grid, so a free cell on the edge has a clearance of
/// one cell, like a free cell next to a wall cell. Distances are measured between cell
/// centres and converted to metres with the grid resolution.
pub fn clearance_map(grid: &OccupancyGrid) -> ClearanceMap {
    let (w, h) = (grid.width, grid.height);
    let mut sq = vec![0.0f32; w * h];
    if w * h == grid.data.len() {
        edt_core(&grid.data, |&v| !is_free_value(v), w, h, true, &mut sq);
    }
    let res = grid.resolution as f32;
    for d in &mut sq {
        *d = d.sqrt() * res;
    }
    ClearanceMap {
        width: w,
        height: h,
        resolution: grid.resolution,
        origin: grid.origin,
        dist_m: sq,
    }
}

/// The EDT of `src` (obstacle where `is_obstacle`) into `out` (squared cells). With
/// `border`, the outside of the image counts as obstacle.
fn edt_core<T>(
    src: &[T],
    is_obstacle: impl Fn(&T) -> bool + Copy,
    width: usize,
    height: usize,
    border: bool,
    out: &mut [f32],
) {
    if width == 0 || height == 0 {
        return;
    }
    debug_assert_eq!(src.len(), width * height);
    debug_assert_eq!(out.len(), width * height);
    column_pass(src, is_obstacle, width, border, out);
    let mut rows = RowScratch::new(width);
    for row in out.chunks_exact_mut(width) {
        rows.envelope(row, border);
    }
}

/// Vertical distance (in cells) to the nearest obstacle in the same column, into `out`.
fn column_pass<T>(
    src: &[T],
    is_obstacle: impl Fn(&T) -> bool + Copy,
    width: usize,
    border: bool,
    out: &mut [f32],
) {
    let start = if border { 1.0 } else { f32::INFINITY };
    // Bottom-up: distance to the last obstacle below (or the border).
    let h = out.len() / width;
    for (o, s) in out[..width].iter_mut().zip(&src[..width]) {
        *o = if is_obstacle(s) { 0.0 } else { start };
    }
    for y in 1..h {
        let (lower, upper) = out.split_at_mut(y * width);
        let below = &lower[(y - 1) * width..];
        let src_row = &src[y * width..(y + 1) * width];
        for ((o, s), &b) in upper[..width].iter_mut().zip(src_row).zip(below) {
            *o = if is_obstacle(s) { 0.0 } else { b + 1.0 };
        }
    }
    // Top-down: the distance to the nearest obstacle above, if smaller.
    if border && let Some(top) = out.chunks_exact_mut(width).next_back() {
        for o in top {
            *o = o.min(1.0);
        }
    }
    for y in (0..h.saturating_sub(1)).rev() {
        let (lower, upper) = out.split_at_mut((y + 1) * width);
        let row = &mut lower[y * width..];
        for (o, &above) in row.iter_mut().zip(&upper[..width]) {
            *o = o.min(above + 1.0);
        }
    }
}

/// Scratch buffers of the row pass, reused for every row.
struct RowScratch {
    /// Columns of the parabolas of the lower envelope, left to right.
    v: Vec<i64>,
    /// `f(v) + v²` of those parabolas (`f` = squared vertical distance).
    hv: Vec<i64>,
}

impl RowScratch {
    fn new(width: usize) -> Self {
        Self {
            v: vec![0; width],
            hv: vec![0; width],
        }
    }

    /// Replaces a row of vertical distances by the squared 2-D distances.
    ///
    /// The parabolas `y = (x − q)² + f(q)` all have the same shape, so two of them cross
    /// exactly once, at `s = (h_q − h_p) / 2(q − p)` with `h = f + q²`. Every comparison of
    /// crossings is done by cross-multiplying integers: exact, and no division.
    fn envelope(&mut self, row: &mut [f32], border: bool) {
        let n = row.len();
        let v = &mut self.v[..n];
        let hv = &mut self.hv[..n];
        // Build the lower envelope.
        let mut k = 0usize;
        for q in 0..n {
            let g = row[q];
            if g == f32::INFINITY {
                continue;
            }
            // Inside a run of obstacles: dominated by the run's ends.
            if g == 0.0 && q > 0 && q + 1 < n && row[q - 1] == 0.0 && row[q + 1] == 0.0 {
                continue;
            }
            let gi = g as i64;
            let qi = q as i64;
            let hq = gi * gi + qi * qi;
            // Pop the last parabola while the new one crosses it before it starts.
            while k >= 2 {
                let (u, w) = (v[k - 2], v[k - 1]);
                let (hu, hw) = (hv[k - 2], hv[k - 1]);
                // s(q, w) <= s(w, u)
                if (hq - hw) * (w - u) <= (hw - hu) * (qi - w) {
                    k -= 1;
                } else {
                    break;
                }
            }
            v[k] = qi;
            hv[k] = hq;
            k += 1;
        }
        if k == 0 {
            // No obstacle in any column reaches this row.
            if border {
                for (q, o) in row.iter_mut().enumerate() {
                    *o = border_sq(q, n);
                }
            } else {
                row.fill(f32::INFINITY);
            }
            return;
        }
        // Read the envelope back: parabola j owns x while s(j + 1, j) >= x.
        let mut j = 0usize;
        for (q, o) in row.iter_mut().enumerate() {
            if *o == 0.0 {
                continue;
            }
            let qi = q as i64;
            while j + 1 < k && hv[j + 1] - hv[j] < 2 * qi * (v[j + 1] - v[j]) {
                j += 1;
            }
            let d = qi - v[j];
            let mut val = (d * d + hv[j] - v[j] * v[j]) as f32;
            if border {
                val = val.min(border_sq(q, n));
            }
            *o = val;
        }
    }
}

/// Squared distance from column `q` to the nearer of the virtual border columns `-1`, `n`.
#[inline]
fn border_sq(q: usize, n: usize) -> f32 {
    let d = (q + 1).min(n - q) as f32;
    d * d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{FREE, OCCUPIED, UNKNOWN};
    use proptest::prelude::*;

    fn brute(obstacle: &[bool], w: usize, h: usize, border: bool) -> Vec<f32> {
        let mut out = vec![f32::INFINITY; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut best = u64::MAX;
                if border {
                    let dx = (x + 1).min(w - x) as u64;
                    let dy = (y + 1).min(h - y) as u64;
                    best = (dx * dx).min(dy * dy);
                }
                for oy in 0..h {
                    for ox in 0..w {
                        if obstacle[oy * w + ox] {
                            let dx = x.abs_diff(ox) as u64;
                            let dy = y.abs_diff(oy) as u64;
                            best = best.min(dx * dx + dy * dy);
                        }
                    }
                }
                if best != u64::MAX {
                    out[y * w + x] = best as f32;
                }
            }
        }
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn matches_brute_force(
            w in 1usize..24,
            h in 1usize..24,
            density in 0.0f64..0.6,
            seed in any::<u64>(),
        ) {
            let mut state = seed | 1;
            let obstacle: Vec<bool> = (0..w * h)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    ((state >> 11) as f64 / (1u64 << 53) as f64) < density
                })
                .collect();
            prop_assert_eq!(squared_edt(&obstacle, w, h), brute(&obstacle, w, h, false));
            let grid = OccupancyGrid {
                width: w,
                height: h,
                resolution: 1.0,
                origin: [0.0; 3],
                data: obstacle.iter().map(|&o| if o { OCCUPIED } else { FREE }).collect(),
            };
            let cm = clearance_map(&grid);
            let expect: Vec<f32> = brute(&obstacle, w, h, true).iter().map(|d| d.sqrt()).collect();
            prop_assert_eq!(cm.dist_m, expect);
        }
    }

    #[test]
    fn empty_and_full_images() {
        assert!(
            squared_edt(&[false; 12], 4, 3)
                .iter()
                .all(|d| d.is_infinite())
        );
        assert!(squared_edt(&[true; 12], 4, 3).iter().all(|&d| d == 0.0));
        assert!(squared_edt(&[], 0, 0).is_empty());
    }

    #[test]
    fn unknown_and_border_are_obstacles() {
        let mut g = OccupancyGrid::new(7, 1, 0.5, [0.0, 0.0], FREE);
        g.data = vec![FREE, FREE, UNKNOWN, FREE, FREE, FREE, FREE];
        let cm = clearance_map(&g);
        // Every cell of a one-row grid is next to the border above and below.
        assert!(
            cm.dist_m
                .iter()
                .zip(&g.data)
                .all(|(&d, &v)| { if v == FREE { d == 0.5 } else { d == 0.0 } })
        );
        let g = OccupancyGrid::new(9, 9, 0.1, [1.0, 2.0], FREE);
        let cm = clearance_map(&g);
        assert!((cm.at((4, 4)) - 0.5).abs() < 1e-6);
        assert!((cm.at_point(g.cell_center((4, 4))) - 0.5).abs() < 1e-6);
        assert!((cm.at((0, 4)) - 0.1).abs() < 1e-6);
        assert_eq!(cm.at((9, 4)), 0.0);
        assert_eq!(cm.at_point(Point2::new(0.0, 0.0)), 0.0);
    }
}
