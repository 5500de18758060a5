//! The occupancy grid, with ROS conventions.
//!
//! Cells hold `-1` (unknown) or an occupancy in percent `0..=100`. The grid is stored row
//! by row, **row 0 at the bottom** (smallest y), exactly like ROS `nav_msgs/OccupancyGrid`:
//! the value of cell `(x, y)` is `data[y * width + x]`. `origin` is the world pose of the
//! lower-left corner of cell `(0, 0)`.

use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};

use crate::pose::{Pose2, pose2};

/// The value of an unknown cell.
pub const UNKNOWN: i8 = -1;
/// The value of a certainly free cell.
pub const FREE: i8 = 0;
/// The value of a certainly occupied cell.
pub const OCCUPIED: i8 = 100;
/// Cells with an occupancy in `0..=FREE_MAX` are free (walkable) for every algorithm of
/// waymark. The paper's "possible obstacle" value 50 is therefore *not* free.
pub const FREE_MAX: i8 = 25;
/// Cells with an occupancy of at least `OCCUPIED_MIN` are obstacles.
pub const OCCUPIED_MIN: i8 = 65;

/// A cell index: `(column x, row y)`, row 0 at the bottom.
pub type Cell = (usize, usize);

/// A 2D occupancy grid (ROS conventions, see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
    /// Side of a cell in metres.
    pub resolution: f64,
    /// World pose `[x, y, yaw]` of the lower-left corner of cell `(0, 0)`.
    pub origin: [f64; 3],
    /// `width * height` values, row 0 first (bottom).
    pub data: Vec<i8>,
}

impl OccupancyGrid {
    /// A grid of `width × height` cells all set to `fill`, with its origin at `(x0, y0)`.
    pub fn new(
        width: usize,
        height: usize,
        resolution: f64,
        origin_xy: [f64; 2],
        fill: i8,
    ) -> Self {
        Self {
            width,
            height,
            resolution,
            origin: [origin_xy[0], origin_xy[1], 0.0],
            data: vec![fill; width * height],
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The origin as a floor pose (`world_from_grid`).
    pub fn world_from_grid(&self) -> Pose2 {
        pose2(self.origin[0], self.origin[1], self.origin[2])
    }

    /// Linear index of a cell.
    #[inline]
    pub fn index(&self, (x, y): Cell) -> usize {
        y * self.width + x
    }

    /// The cell of a linear index.
    #[inline]
    pub fn cell_of_index(&self, i: usize) -> Cell {
        (i % self.width, i / self.width)
    }

    /// True when the cell lies inside the grid.
    #[inline]
    pub fn contains(&self, (x, y): Cell) -> bool {
        x < self.width && y < self.height
    }

    /// The value of a cell (`None` outside the grid).
    #[inline]
    pub fn get(&self, c: Cell) -> Option<i8> {
        self.contains(c).then(|| self.data[self.index(c)])
    }

    /// Sets the value of a cell; returns false (and changes nothing) outside the grid.
    pub fn set(&mut self, c: Cell, value: i8) -> bool {
        if !self.contains(c) {
            return false;
        }
        let i = self.index(c);
        self.data[i] = value;
        true
    }

    /// True when the cell is inside and free (`0..=FREE_MAX`).
    #[inline]
    pub fn is_free(&self, c: Cell) -> bool {
        self.get(c).is_some_and(is_free_value)
    }

    /// One boolean per cell: free or not (row 0 at the bottom).
    pub fn free_mask(&self) -> Vec<bool> {
        self.data.iter().map(|&v| is_free_value(v)).collect()
    }

    /// The world position of the centre of a cell.
    pub fn cell_center(&self, (x, y): Cell) -> Point2<f64> {
        let local = Point2::new(
            (x as f64 + 0.5) * self.resolution,
            (y as f64 + 0.5) * self.resolution,
        );
        self.world_from_grid() * local
    }

    /// The continuous grid coordinates (in cells) of a world point.
    pub fn to_grid_coords(&self, p: Point2<f64>) -> Vector2<f64> {
        self.grid_coords_with(&self.world_from_grid().inverse(), p)
    }

    /// [`OccupancyGrid::to_grid_coords`] with the inverse of
    /// [`OccupancyGrid::world_from_grid`] given, for loops over many points.
    fn grid_coords_with(&self, grid_from_world: &Pose2, p: Point2<f64>) -> Vector2<f64> {
        let local = grid_from_world * p;
        Vector2::new(local.x / self.resolution, local.y / self.resolution)
    }

    /// The cell that contains a world point, or `None` outside the grid.
    pub fn cell_at(&self, p: Point2<f64>) -> Option<Cell> {
        self.cell_at_with(&self.world_from_grid().inverse(), p)
    }

    /// [`OccupancyGrid::cell_at`] with `grid_from_world`, the inverse of
    /// [`OccupancyGrid::world_from_grid`], computed once by the caller (the same
    /// arithmetic, so the same cells): for loops over many points.
    pub fn cell_at_with(&self, grid_from_world: &Pose2, p: Point2<f64>) -> Option<Cell> {
        let g = self.grid_coords_with(grid_from_world, p);
        if !(g.x.is_finite() && g.y.is_finite()) || g.x < 0.0 || g.y < 0.0 {
            return None;
        }
        let c = (g.x.floor() as usize, g.y.floor() as usize);
        self.contains(c).then_some(c)
    }

    /// Area of one cell in m².
    pub fn cell_area_m2(&self) -> f64 {
        self.resolution * self.resolution
    }

    /// Counts of (free, occupied, unknown-or-uncertain) cells.
    pub fn census(&self) -> (usize, usize, usize) {
        let mut free = 0;
        let mut occ = 0;
        for &v in &self.data {
            if is_free_value(v) {
                free += 1;
            } else if v >= OCCUPIED_MIN {
                occ += 1;
            }
        }
        (free, occ, self.data.len() - free - occ)
    }

    /// True when the straight segment between two world points crosses only free cells
    /// (both end cells included). Walks every cell the segment touches (Amanatides–Woo).
    pub fn line_is_free(&self, a: Point2<f64>, b: Point2<f64>) -> bool {
        self.cells_on_segment(a, b, |c| self.is_free(c))
    }

    /// Visits every cell the segment `a → b` passes through, in order, until `visit`
    /// returns false. Returns false if a visit returned false or the segment leaves the grid.
    pub fn cells_on_segment(
        &self,
        a: Point2<f64>,
        b: Point2<f64>,
        mut visit: impl FnMut(Cell) -> bool,
    ) -> bool {
        let ga = self.to_grid_coords(a);
        let gb = self.to_grid_coords(b);
        if ![ga.x, ga.y, gb.x, gb.y].iter().all(|v| v.is_finite()) {
            return false;
        }
        let (w, h) = (self.width as i64, self.height as i64);
        let mut cx = ga.x.floor() as i64;
        let mut cy = ga.y.floor() as i64;
        let ex = gb.x.floor() as i64;
        let ey = gb.y.floor() as i64;
        let d = gb - ga;
        let step_x: i64 = if d.x > 0.0 { 1 } else { -1 };
        let step_y: i64 = if d.y > 0.0 { 1 } else { -1 };
        let t_delta_x = if d.x != 0.0 {
            (1.0 / d.x).abs()
        } else {
            f64::INFINITY
        };
        let t_delta_y = if d.y != 0.0 {
            (1.0 / d.y).abs()
        } else {
            f64::INFINITY
        };
        let mut t_max_x = if d.x > 0.0 {
            (cx as f64 + 1.0 - ga.x) * t_delta_x
        } else if d.x < 0.0 {
            (ga.x - cx as f64) * t_delta_x
        } else {
            f64::INFINITY
        };
        let mut t_max_y = if d.y > 0.0 {
            (cy as f64 + 1.0 - ga.y) * t_delta_y
        } else if d.y < 0.0 {
            (ga.y - cy as f64) * t_delta_y
        } else {
            f64::INFINITY
        };
        let max_steps = (ex - cx).abs() + (ey - cy).abs() + 2;
        for _ in 0..=max_steps {
            if cx < 0 || cy < 0 || cx >= w || cy >= h {
                return false;
            }
            if !visit((cx as usize, cy as usize)) {
                return false;
            }
            if cx == ex && cy == ey {
                return true;
            }
            if t_max_x < t_max_y {
                cx += step_x;
                t_max_x += t_delta_x;
            } else {
                cy += step_y;
                t_max_y += t_delta_y;
            }
        }
        true
    }
}

/// True when an occupancy value counts as free (`0..=FREE_MAX`).
#[inline]
pub fn is_free_value(v: i8) -> bool {
    (0..=FREE_MAX).contains(&v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn world_cell_round_trip_with_offset_origin() {
        let g = OccupancyGrid::new(40, 30, 0.05, [-1.0, 2.0], FREE);
        let c = (7, 21);
        let p = g.cell_center(c);
        assert!((p.x - (-1.0 + 7.5 * 0.05)).abs() < 1e-12);
        assert!((p.y - (2.0 + 21.5 * 0.05)).abs() < 1e-12);
        assert_eq!(g.cell_at(p), Some(c));
        assert_eq!(g.cell_at(Point2::new(-1.01, 2.0)), None);
        assert_eq!(g.cell_at(Point2::new(f64::NAN, 2.0)), None);
    }

    proptest! {
        #[test]
        fn cell_center_maps_back(x in 0usize..200, y in 0usize..100, yaw in -3.0f64..3.0) {
            let mut g = OccupancyGrid::new(200, 100, 0.1, [3.0, -4.0], FREE);
            g.origin[2] = yaw;
            prop_assert_eq!(g.cell_at(g.cell_center((x, y))), Some((x, y)));
        }
    }

    #[test]
    fn segment_walk_hits_walls() {
        let mut g = OccupancyGrid::new(20, 20, 1.0, [0.0, 0.0], FREE);
        for y in 0..20 {
            g.set((10, y), OCCUPIED);
        }
        assert!(g.line_is_free(Point2::new(1.5, 1.5), Point2::new(8.5, 18.5)));
        assert!(!g.line_is_free(Point2::new(1.5, 1.5), Point2::new(12.5, 1.5)));
        let mut n = 0;
        g.cells_on_segment(Point2::new(0.5, 0.5), Point2::new(3.5, 0.5), |_| {
            n += 1;
            true
        });
        assert_eq!(n, 4);
    }
}
