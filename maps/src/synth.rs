//! Synthetic office floors: deterministic, seeded occupancy grids for tests and benchmarks.
//!
//! # Layout rule
//! The building is a rectangle with an outer wall. From the bottom up it is cut into
//! horizontal bands: a row of rooms, a corridor, a row of rooms, then (back to back, behind
//! a shared wall) the next row of rooms, corridor, row of rooms, and so on; the last row
//! of rooms stretches to the top wall. Vertical corridors cross all bands every 24–40 m
//! (at least one), so the corridors form a grid of `+` and `T` junctions. Every row of
//! rooms between two vertical corridors is split into rooms 3–6 m wide; each room has
//! one 0.9 m door onto its corridor and 0–3 furniture blobs (desks, cabinets, round
//! tables) in the half away from the door. Corridors are 1.8–2.4 m wide, rooms 4–6 m deep,
//! walls 0.10–0.15 m thick (at least one cell). Cells are [`FREE`] or [`OCCUPIED`].
//!
//! Everything is drawn in metres and rasterised at the requested resolution, so the same
//! seed gives the same plan at every resolution. The random generator is a SplitMix64 of
//! our own, so results do not change with a dependency's version.

use crate::grid::{FREE, OCCUPIED, OccupancyGrid};

/// The resolution of [`office_grid`], metres per cell (the paper's 20 cells/m).
pub const OFFICE_RESOLUTION: f64 = 0.05;

/// A synthetic office of `width × height` cells at 5 cm (see the module docs for the
/// layout rule). The origin is `(0, 0)`.
pub fn office_grid(width: usize, height: usize, seed: u64) -> OccupancyGrid {
    generate(width, height, OFFICE_RESOLUTION, seed)
}

/// A synthetic multi-corridor building of about `area_m2` square metres at `resolution`
/// metres per cell, with the layout of [`office_grid`]. The floor is a 3:2 rectangle
/// (`sqrt(1.5 · area)` by `sqrt(area / 1.5)` metres). 21 000 m² at 0.05 m (NavCog3's site)
/// is 3550 × 2367 cells, about 8.4 M.
pub fn building_m2(area_m2: f64, resolution: f64, seed: u64) -> OccupancyGrid {
    let area = area_m2.max(0.0);
    let res = if resolution > 0.0 { resolution } else { 0.05 };
    let w = ((1.5 * area).sqrt() / res).round() as usize;
    let h = ((area / 1.5).sqrt() / res).round() as usize;
    generate(w, h, res, seed)
}

/// SplitMix64: small, fast, and stable across versions.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)`.
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }

    /// Uniform integer in `0..n` (`0` when `n == 0`).
    fn below(&mut self, n: u64) -> u64 {
        if n == 0 { 0 } else { self.next_u64() % n }
    }
}

/// Rasteriser in metres.
struct Canvas {
    grid: OccupancyGrid,
    res: f64,
}

impl Canvas {
    fn cell(&self, m: f64) -> i64 {
        (m / self.res).round() as i64
    }

    /// Fills the rectangle `[x0, x1) × [y0, y1)` (metres) with `value`.
    fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, value: i8) {
        let (w, h) = (self.grid.width as i64, self.grid.height as i64);
        let cx0 = self.cell(x0.min(x1)).clamp(0, w);
        let cx1 = self.cell(x0.max(x1)).clamp(0, w);
        let cy0 = self.cell(y0.min(y1)).clamp(0, h);
        let cy1 = self.cell(y0.max(y1)).clamp(0, h);
        for y in cy0..cy1 {
            let row = y as usize * self.grid.width;
            for x in cx0..cx1 {
                self.grid.data[row + x as usize] = value;
            }
        }
    }

    /// A wall rectangle at least one cell thick.
    fn wall(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) {
        let min = self.res;
        let (x1, y1) = (x1.max(x0 + min), y1.max(y0 + min));
        self.rect(x0, y0, x1, y1, OCCUPIED);
    }

    /// Fills a disc (metres) with `value`.
    fn disc(&mut self, cx: f64, cy: f64, r: f64, value: i8) {
        let (w, h) = (self.grid.width as i64, self.grid.height as i64);
        let x0 = self.cell(cx - r).clamp(0, w);
        let x1 = (self.cell(cx + r) + 1).clamp(0, w);
        let y0 = self.cell(cy - r).clamp(0, h);
        let y1 = (self.cell(cy + r) + 1).clamp(0, h);
        for y in y0..y1 {
            let py = (y as f64 + 0.5) * self.res - cy;
            for x in x0..x1 {
                let px = (x as f64 + 0.5) * self.res - cx;
                if px * px + py * py <= r * r {
                    self.grid.data[y as usize * self.grid.width + x as usize] = value;
                }
            }
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Band {
    /// A row of rooms; the door side is `+1` (corridor above) or `-1` (below).
    Rooms {
        door_up: bool,
    },
    Corridor,
}

fn generate(width: usize, height: usize, res: f64, seed: u64) -> OccupancyGrid {
    let mut rng = Rng(seed ^ 0x5741_594D_4152_4B00);
    let mut c = Canvas {
        grid: OccupancyGrid::new(width, height, res, [0.0, 0.0], FREE),
        res,
    };
    let w_m = width as f64 * res;
    let h_m = height as f64 * res;
    let wall = |rng: &mut Rng| rng.range(0.10, 0.15);
    let outer = 0.15f64.max(res);
    // Outer walls.
    c.wall(0.0, 0.0, w_m, outer);
    c.wall(0.0, h_m - outer, w_m, h_m);
    c.wall(0.0, 0.0, outer, h_m);
    c.wall(w_m - outer, 0.0, w_m, h_m);

    // Horizontal bands, bottom up.
    let mut bands: Vec<(Band, f64, f64)> = Vec::new();
    let mut y = outer;
    let top = h_m - outer;
    loop {
        let d1 = rng.range(4.0, 6.0);
        let cw = rng.range(1.8, 2.4);
        let d2 = rng.range(4.0, 6.0);
        if y + d1 + cw + 2.0 > top {
            // No room for another unit: one corridor in what is left (if anything).
            if bands.is_empty() && top - y > 2.0 {
                let cw = cw.min(top - y);
                let y0 = y + (top - y - cw) / 2.0;
                bands.push((Band::Corridor, y0, y0 + cw));
            }
            break;
        }
        bands.push((Band::Rooms { door_up: true }, y, y + d1));
        bands.push((Band::Corridor, y + d1, y + d1 + cw));
        let y2 = y + d1 + cw;
        // The last row of rooms stretches to the top wall.
        let end = if y2 + d2 + 6.0 + 2.4 + 2.0 > top {
            top
        } else {
            y2 + d2
        };
        bands.push((Band::Rooms { door_up: false }, y2, end));
        y = end;
        if end >= top {
            break;
        }
    }

    // Vertical corridors.
    let inner_w = w_m - 2.0 * outer;
    let n_vert = ((inner_w / 32.0).round() as usize).max(1);
    let mut verticals: Vec<(f64, f64)> = Vec::new();
    for i in 0..n_vert {
        let cw = rng.range(1.8, 2.4);
        let centre = outer + inner_w * (i as f64 + 0.5) / n_vert as f64 + rng.range(-3.0, 3.0);
        let x0 = (centre - cw / 2.0).clamp(outer, (w_m - outer - cw).max(outer));
        verticals.push((x0, x0 + cw));
    }

    // Rooms: every rooms band, between consecutive vertical corridors.
    let mut xs = vec![outer];
    for &(a, b) in &verticals {
        xs.push(a);
        xs.push(b);
    }
    xs.push(w_m - outer);
    for &(band, y0, y1) in &bands {
        let Band::Rooms { door_up } = band else {
            continue;
        };
        // Walls along the vertical corridors.
        for &(a, b) in &verticals {
            let t = wall(&mut rng);
            c.wall(a - t, y0, a, y1);
            c.wall(b, y0, b + t, y1);
        }
        // The corridor-side wall (with doors) and the back wall.
        let t_front = wall(&mut rng);
        let (front0, front1) = if door_up {
            (y1 - t_front, y1)
        } else {
            (y0, y0 + t_front)
        };
        let t_back = wall(&mut rng);
        let back_is_outer = if door_up {
            y0 <= outer + 1e-9
        } else {
            y1 >= top - 1e-9
        };
        if !back_is_outer {
            let (b0, b1) = if door_up {
                (y0, y0 + t_back)
            } else {
                (y1 - t_back, y1)
            };
            c.wall(0.0, b0, w_m, b1);
        }
        for seg in xs.chunks_exact(2) {
            let (sx0, sx1) = (seg[0], seg[1]);
            if sx1 - sx0 < 1.5 {
                c.wall(sx0, front0, sx1, front1);
                continue;
            }
            c.wall(sx0, front0, sx1, front1);
            let mut x = sx0;
            while x < sx1 - 0.5 {
                let mut rw = rng.range(3.0, 6.0);
                if sx1 - (x + rw) < 3.0 {
                    rw = sx1 - x;
                }
                let rx1 = x + rw;
                if rx1 < sx1 - 1e-9 {
                    let t = wall(&mut rng);
                    c.wall(rx1 - t / 2.0, y0, rx1 + t / 2.0, y1);
                }
                // Door of 0.9 m somewhere on the front wall.
                let door = 0.9;
                let lo = x + 0.3;
                let hi = (rx1 - 0.3 - door).max(lo);
                let dx = rng.range(lo, hi + 1e-9);
                c.rect(dx, front0, (dx + door).min(rx1 - 0.1), front1, FREE);
                // Furniture in the half away from the door.
                let (fy0, fy1) = if door_up {
                    (y0 + 0.3, y0 + (y1 - y0) / 2.0)
                } else {
                    (y0 + (y1 - y0) / 2.0, y1 - 0.3)
                };
                let n_furn = rng.below(4);
                for _ in 0..n_furn {
                    let kind = rng.below(3);
                    let fx = rng.range(x + 0.5, (rx1 - 0.5).max(x + 0.6));
                    let fy = rng.range(fy0, fy1.max(fy0 + 0.1));
                    match kind {
                        0 => {
                            let (a, b) = (rng.range(0.6, 1.6), rng.range(0.5, 0.8));
                            c.rect(
                                fx - a / 2.0,
                                fy - b / 2.0,
                                fx + a / 2.0,
                                fy + b / 2.0,
                                OCCUPIED,
                            );
                        }
                        1 => {
                            let (a, b) = (rng.range(0.4, 0.6), rng.range(0.8, 1.6));
                            c.rect(
                                fx - a / 2.0,
                                fy - b / 2.0,
                                fx + a / 2.0,
                                fy + b / 2.0,
                                OCCUPIED,
                            );
                        }
                        _ => {
                            let r = rng.range(0.3, 0.6);
                            c.disc(fx, fy, r, OCCUPIED);
                        }
                    }
                }
                x = rx1;
            }
        }
    }
    // Corridors stay clear: repaint them free (they cross room rows), then the outer wall.
    for &(band, y0, y1) in &bands {
        if band == Band::Corridor {
            c.rect(outer, y0, w_m - outer, y1, FREE);
        }
    }
    for &(a, b) in &verticals {
        c.rect(a, outer, b, h_m - outer, FREE);
    }
    c.wall(0.0, 0.0, w_m, outer);
    c.wall(0.0, h_m - outer, w_m, h_m);
    c.wall(0.0, 0.0, outer, h_m);
    c.wall(w_m - outer, 0.0, w_m, h_m);
    c.grid
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Size of the largest 4-connected free component.
    fn largest_free_component(g: &OccupancyGrid) -> usize {
        let mut seen = vec![false; g.len()];
        let mut best = 0;
        for start in 0..g.len() {
            if seen[start] || !g.is_free(g.cell_of_index(start)) {
                continue;
            }
            let mut stack = vec![start];
            seen[start] = true;
            let mut n = 0;
            while let Some(i) = stack.pop() {
                n += 1;
                let (x, y) = g.cell_of_index(i);
                let nbrs = [
                    (x.wrapping_sub(1), y),
                    (x + 1, y),
                    (x, y.wrapping_sub(1)),
                    (x, y + 1),
                ];
                for c in nbrs {
                    if g.is_free(c) && !seen[g.index(c)] {
                        seen[g.index(c)] = true;
                        stack.push(g.index(c));
                    }
                }
            }
            best = best.max(n);
        }
        best
    }

    #[test]
    fn deterministic_and_connected() {
        let a = office_grid(600, 500, 7);
        assert_eq!(a, office_grid(600, 500, 7));
        assert_ne!(a, office_grid(600, 500, 8));
        let (free, occ, unknown) = a.census();
        assert_eq!(unknown, 0);
        assert!(occ > 0 && free > a.len() / 2, "free {free} occ {occ}");
        // Doors connect (almost) every room to the corridors.
        let big = largest_free_component(&a);
        assert!(big as f64 > 0.95 * free as f64, "{big} of {free}");
    }

    #[test]
    fn building_has_the_requested_area() {
        let g = building_m2(2000.0, 0.1, 3);
        let area = g.len() as f64 * g.cell_area_m2();
        assert!((area - 2000.0).abs() < 20.0, "{area}");
        assert_eq!(g.resolution, 0.1);
    }

    #[test]
    fn tiny_grids_do_not_panic() {
        for (w, h) in [(0, 0), (1, 1), (3, 50), (50, 3), (40, 40)] {
            let g = office_grid(w, h, 1);
            assert_eq!(g.len(), w * h);
        }
    }
}
