//! Thresholding and thinning: from an occupancy grid to one-cell-wide obstacles.

use nalgebra::Point2;

use crate::grid::OccupancyGrid;

/// A binary image on the cells of a grid (row 0 at the bottom, like the grid).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mask {
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
    /// `width * height` flags, row 0 first.
    pub cells: Vec<bool>,
}

impl Mask {
    /// A mask of `width × height` cells, all clear.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            cells: vec![false; width * height],
        }
    }

    /// The flag of a cell; false outside the mask.
    #[inline]
    pub fn get(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.cells[y as usize * self.width + x as usize]
    }

    /// Sets a cell (ignored outside the mask).
    pub fn set(&mut self, x: usize, y: usize, on: bool) {
        if x < self.width && y < self.height {
            self.cells[y * self.width + x] = on;
        }
    }

    /// Number of set cells.
    pub fn count(&self) -> usize {
        self.cells.iter().filter(|&&c| c).count()
    }
}

/// The obstacles of a grid: a cell is set iff its value is at least `occupied_min`.
///
/// Unknown cells (`-1`) and every value below the threshold count as free, as in
/// Yagfarov et al. (2018). With [`crate::grid::OCCUPIED_MIN`] (65, ROS
/// `occupied_thresh` 0.65) the mapper's 50-valued halo around walls is not an obstacle.
pub fn threshold(grid: &OccupancyGrid, occupied_min: i8) -> Mask {
    Mask {
        width: grid.width,
        height: grid.height,
        cells: grid.data.iter().map(|&v| v >= occupied_min).collect(),
    }
}

/// Guo–Hall thinning (algorithm A1 of Guo and Hall, 1989): peels the obstacle cells
/// layer by layer, in two alternating sub-iterations, until every obstacle is one cell
/// wide (8-connected).
///
/// It keeps the topology of each 8-connected component: isolated cells and the ends of
/// lines are kept, a 2×2 block shrinks to one cell (unlike Zhang–Suen, which erases
/// it). Cells outside the mask count as clear.
pub fn thin(mask: &Mask) -> Mask {
    let mut out = mask.clone();
    let w = mask.width;
    // Only set cells can be deleted: keep their indices and drop them as they go.
    let mut on: Vec<usize> = (0..out.cells.len()).filter(|&i| out.cells[i]).collect();
    let mut delete = Vec::new();
    loop {
        let mut changed = false;
        for pass in 0..2 {
            delete.clear();
            for &i in &on {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                if deletable(&out, x, y, pass == 0) {
                    delete.push(i);
                }
            }
            for &i in &delete {
                out.cells[i] = false;
            }
            if !delete.is_empty() {
                changed = true;
                on.retain(|&i| out.cells[i]);
            }
        }
        if !changed {
            return out;
        }
    }
}

/// The Guo–Hall deletion test of one set cell.
fn deletable(m: &Mask, x: i64, y: i64, first_pass: bool) -> bool {
    // Neighbours clockwise from north (y grows upwards, north up).
    let p = |dx: i64, dy: i64| u8::from(m.get(x + dx, y + dy));
    let (p2, p3, p4, p5) = (p(0, 1), p(1, 1), p(1, 0), p(1, -1));
    let (p6, p7, p8, p9) = (p(0, -1), p(-1, -1), p(-1, 0), p(-1, 1));
    let not = |v: u8| 1 - v;
    let c = (not(p2) & (p3 | p4))
        + (not(p4) & (p5 | p6))
        + (not(p6) & (p7 | p8))
        + (not(p8) & (p9 | p2));
    if c != 1 {
        return false;
    }
    let n1 = (p9 | p2) + (p3 | p4) + (p5 | p6) + (p7 | p8);
    let n2 = (p2 | p3) + (p4 | p5) + (p6 | p7) + (p8 | p9);
    let n = n1.min(n2);
    if !(2..=3).contains(&n) {
        return false;
    }
    let side = if first_pass {
        (p6 | p7 | not(p9)) & p8
    } else {
        (p2 | p3 | not(p5)) & p4
    };
    side == 0
}

/// The world positions (cell centres, metres) of the set cells of a mask laid on the
/// geometry (origin, resolution) of `grid`.
pub fn mask_points(grid: &OccupancyGrid, mask: &Mask) -> Vec<Point2<f64>> {
    (0..mask.cells.len())
        .filter(|&i| mask.cells[i])
        .map(|i| grid.cell_center((i % mask.width, i / mask.width)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask_of(rows_top_first: &[&str]) -> Mask {
        let h = rows_top_first.len();
        let w = rows_top_first[0].len();
        let mut m = Mask::new(w, h);
        for (r, row) in rows_top_first.iter().enumerate() {
            for (x, ch) in row.chars().enumerate() {
                m.set(x, h - 1 - r, ch == '#');
            }
        }
        m
    }

    fn has_2x2_block(m: &Mask) -> bool {
        (0..m.width as i64).any(|x| {
            (0..m.height as i64)
                .any(|y| m.get(x, y) && m.get(x + 1, y) && m.get(x, y + 1) && m.get(x + 1, y + 1))
        })
    }

    /// Number of 8-connected components.
    fn components(m: &Mask) -> usize {
        let mut seen = vec![false; m.cells.len()];
        let mut n = 0;
        for start in 0..m.cells.len() {
            if !m.cells[start] || seen[start] {
                continue;
            }
            n += 1;
            let mut stack = vec![start];
            seen[start] = true;
            while let Some(i) = stack.pop() {
                let (x, y) = ((i % m.width) as i64, (i / m.width) as i64);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        if m.get(x + dx, y + dy) {
                            let j = (y + dy) as usize * m.width + (x + dx) as usize;
                            if !seen[j] {
                                seen[j] = true;
                                stack.push(j);
                            }
                        }
                    }
                }
            }
        }
        n
    }

    #[test]
    fn threshold_keeps_only_occupied_cells() {
        let mut g = OccupancyGrid::new(4, 1, 0.05, [0.0, 0.0], -1);
        g.data = vec![-1, 0, 50, 100];
        let m = threshold(&g, crate::grid::OCCUPIED_MIN);
        assert_eq!(m.cells, vec![false, false, false, true]);
    }

    #[test]
    fn thick_wall_becomes_a_one_cell_line() {
        let mut m = Mask::new(40, 9);
        for y in 2..7 {
            for x in 0..40 {
                m.set(x, y, true);
            }
        }
        let t = thin(&m);
        assert!(!has_2x2_block(&t));
        assert_eq!(components(&t), 1);
        // Away from the ends every column holds exactly one cell, in the middle row.
        for x in 3..37 {
            let col: Vec<usize> = (0..9).filter(|&y| t.get(x, y as i64)).collect();
            assert_eq!(col, vec![4], "column {x}: {col:?}");
        }
    }

    #[test]
    fn thick_l_becomes_a_thin_connected_l() {
        let mut m = Mask::new(30, 30);
        for i in 2..28 {
            for k in 2..5 {
                m.set(i, k, true); // horizontal arm, rows 2..5
                m.set(k, i, true); // vertical arm, columns 2..5
            }
        }
        let t = thin(&m);
        assert!(!has_2x2_block(&t));
        assert_eq!(components(&t), 1);
        assert!(t.cells.iter().zip(&m.cells).all(|(&a, &b)| !a || b));
        // Both arms reach (nearly) their ends.
        assert!((24..30).any(|x| t.get(x, 3)), "horizontal arm lost");
        assert!((24..30).any(|y| t.get(3, y)), "vertical arm lost");
        assert!(t.count() < 60, "{} cells", t.count());
    }

    #[test]
    fn single_cells_dots_and_small_blocks_are_kept() {
        let m = mask_of(&[
            "#.....", //
            "...#..", //
            "......", //
            "....##", //
            "....##",
        ]);
        let t = thin(&m);
        assert!(t.get(0, 4) && t.get(3, 3), "isolated dots kept");
        let block = [(4, 0), (5, 0), (4, 1), (5, 1)];
        assert_eq!(block.iter().filter(|&&(x, y)| t.get(x, y)).count(), 1);
        let one = mask_of(&["#"]);
        assert_eq!(thin(&one), one);
        let line = mask_of(&["#####"]);
        assert_eq!(thin(&line), line, "a one-cell line is already thin");
    }

    #[test]
    fn mask_points_are_cell_centres_in_the_world() {
        let g = OccupancyGrid::new(3, 2, 0.5, [10.0, -1.0], 0);
        let mut m = Mask::new(3, 2);
        m.set(2, 1, true);
        let p = mask_points(&g, &m);
        assert_eq!(p.len(), 1);
        assert!((p[0].x - 11.25).abs() < 1e-12 && (p[0].y - -0.25).abs() < 1e-12);
    }
}
