//! Occupancy mapping with known poses (the paper's "Environment Mapping").
//!
//! Each preprocessed beam is ray traced (Amanatides–Woo) into a log-odds grid (Moravec &
//! Elfes): the cells the beam crosses get the *miss* update, the cell it ends in the
//! *hit* update (a beam clipped to "no hit" is free up to the clip, end cell included).
//! Within one scan a cell is updated at most once, a hit winning over a miss, so the
//! many beams that cross the cells next to the laser do not count many times. Log-odds
//! are clamped.
//!
//! The global map **grows as needed**: when a scan reaches outside, the grid is
//! re-allocated with a margin (cells keep their world position; the grid's origin stays
//! on the lattice of multiples of the resolution).
//!
//! The laser pose is `world_from_base · base_from_laser`, where `base_from_laser` is the
//! mount from the configuration (the paper's transform tree laser → turret → base:
//! `base_from_laser = base_from_turret · turret_from_laser`).
//!
//! A pose jump between consecutive scans (by default more than 1 m or 45° within 0.1 s;
//! the limits grow in proportion for longer gaps) is rejected with a warning and counted.
//! When no time elapses between two scans (logs without timing, such as the CARMEN
//! `csail` and `orebro` logs whose timestamps are all equal), a speed means nothing: only
//! a translation beyond `untimed_max_jump_m` (twice the clip by default, so consecutive
//! scans can no longer overlap) is a jump.
//!
//! [`Mapper::to_occupancy_grid`] exports with the paper's convention: occupied cells 100,
//! their 8-neighbours 50 (unless occupied themselves), free cells 0, never observed −1.

use serde::{Deserialize, Serialize};

use crate::grid::{FREE, OCCUPIED, OccupancyGrid, UNKNOWN};
use crate::pose::{Pose2, heading};
use crate::scan::{PreprocessConfig, Scan2, ScanError, preprocess};

/// The paper's "possible obstacle" value of the 8-neighbours of occupied cells.
pub const NEAR_OCCUPIED: i8 = 50;

/// Log-odds of a probability.
pub fn logit(p: f32) -> f32 {
    (p / (1.0 - p)).ln()
}

/// Mapping parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MappingConfig {
    /// Side of a cell, metres (the paper: 20 cells/m, 0.05 m).
    pub resolution_m: f64,
    /// Scan preprocessing (clip to 3.5 m, NaN interpolation).
    pub preprocess: PreprocessConfig,
    /// Probability of the hit update (0.85).
    pub p_hit: f32,
    /// Probability of the miss update (0.4).
    pub p_miss: f32,
    /// Log-odds are clamped to `[-clamp, clamp]` (4).
    pub clamp_logodds: f32,
    /// Cells above this log-odds are occupied (0: p > 0.5).
    pub occupied_above_logodds: f32,
    /// Observed cells below this log-odds are free (0: p < 0.5).
    pub free_below_logodds: f32,
    /// The laser's mount on the base.
    pub base_from_laser: Pose2,
    /// A translation between consecutive scans beyond this (within `jump_window_s`) is a
    /// pose jump, metres.
    pub max_jump_m: f64,
    /// A heading change between consecutive scans beyond this (within `jump_window_s`)
    /// is a pose jump, radians.
    pub max_turn_rad: f64,
    /// The jump limit when no time elapses between two scans (timestamps equal or going
    /// backwards), metres; turns are then not checked.
    pub untimed_max_jump_m: f64,
    /// The time window of the jump limits, seconds; for longer gaps the limits scale.
    pub jump_window_s: f64,
    /// Margin added when the grid grows, metres (at least; growth also at least doubles
    /// the overflowing side).
    pub grow_margin_m: f64,
}

impl Default for MappingConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            preprocess: PreprocessConfig::default(),
            p_hit: 0.85,
            p_miss: 0.4,
            clamp_logodds: 4.0,
            occupied_above_logodds: 0.0,
            free_below_logodds: 0.0,
            base_from_laser: Pose2::identity(),
            max_jump_m: 1.0,
            max_turn_rad: std::f64::consts::FRAC_PI_4,
            jump_window_s: 0.1,
            untimed_max_jump_m: 7.0,
            grow_margin_m: 5.0,
        }
    }
}

/// Counters of a mapping run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MappingStats {
    /// Scans integrated into the map.
    pub scans_integrated: usize,
    /// Scans rejected because of a pose jump.
    pub scans_rejected_jump: usize,
    /// Scans rejected because no beam was valid (e.g. all NaN).
    pub scans_empty: usize,
    /// Beams ending on an obstacle.
    pub beams_hit: usize,
    /// Beams clipped to "no hit" (free up to the clip).
    pub beams_clipped: usize,
    /// Beams dropped by preprocessing.
    pub beams_dropped: usize,
    /// NaN beams interpolated by preprocessing.
    pub beams_interpolated: usize,
    /// Times the grid was re-allocated to grow.
    pub grows: usize,
}

/// What happened to one scan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Integration {
    /// The scan was integrated, with this many beams.
    Integrated {
        /// Beams traced.
        beams: usize,
    },
    /// The pose jumped from the previous scan's by this much; the scan was rejected.
    RejectedJump {
        /// Translation, metres.
        distance_m: f64,
        /// Absolute heading change, radians.
        turn_rad: f64,
        /// Time since the previous scan, seconds.
        dt_s: f64,
    },
    /// The scan had no valid beam; nothing was integrated.
    Empty,
}

/// Why the mapper refused to work.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MappingError {
    /// The configuration is unusable.
    #[error("invalid mapping configuration: {0}")]
    Config(String),
    /// The scan's geometry is unusable.
    #[error(transparent)]
    Scan(ScanError),
    /// The pose is not finite.
    #[error("the pose of the scan is not finite")]
    Pose,
    /// The map would exceed the cell limit.
    #[error("the map would need {cells} cells, more than the limit of {limit}")]
    TooLarge {
        /// Cells needed.
        cells: usize,
        /// The limit.
        limit: usize,
    },
}

/// At most this many cells (400 M: 1 km × 1 km at 5 cm), a guard against absurd poses.
pub const MAX_CELLS: usize = 400_000_000;

/// An incremental log-odds map with known poses.
#[derive(Clone, Debug)]
pub struct Mapper {
    cfg: MappingConfig,
    l_hit: f32,
    l_miss: f32,
    /// Column and row of cell (0, 0) on the world lattice (cell `k` spans
    /// `[k·res, (k+1)·res)`).
    origin_cell: (i64, i64),
    width: usize,
    height: usize,
    logodds: Vec<f32>,
    /// Epoch of the last update of each cell: 0 never observed; `epoch` missed in the
    /// current scan, `epoch + 1` hit in the current scan.
    mark: Vec<u32>,
    epoch: u32,
    last_pose: Option<(Pose2, f64)>,
    stats: MappingStats,
    hits: Vec<usize>,
}

impl Mapper {
    /// A new, empty map.
    pub fn new(cfg: MappingConfig) -> Result<Self, MappingError> {
        let bad = |m: &str| Err(MappingError::Config(m.to_string()));
        if !(cfg.resolution_m.is_finite() && cfg.resolution_m > 0.0) {
            return bad("the resolution must be positive");
        }
        if !(cfg.p_hit > 0.5 && cfg.p_hit < 1.0 && cfg.p_miss > 0.0 && cfg.p_miss < 0.5) {
            return bad("need 0.5 < p_hit < 1 and 0 < p_miss < 0.5");
        }
        if !(cfg.clamp_logodds.is_finite() && cfg.clamp_logodds > 0.0) {
            return bad("the clamp must be positive");
        }
        if !(cfg.max_jump_m > 0.0
            && cfg.max_turn_rad > 0.0
            && cfg.jump_window_s > 0.0
            && cfg.untimed_max_jump_m > 0.0)
        {
            return bad("the jump limits must be positive");
        }
        if !(cfg.grow_margin_m.is_finite() && cfg.grow_margin_m >= 0.0) {
            return bad("the growth margin must be non-negative");
        }
        Ok(Self {
            l_hit: logit(cfg.p_hit),
            l_miss: logit(cfg.p_miss),
            cfg,
            origin_cell: (0, 0),
            width: 0,
            height: 0,
            logodds: Vec::new(),
            mark: Vec::new(),
            epoch: 0,
            last_pose: None,
            stats: MappingStats::default(),
            hits: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MappingConfig {
        &self.cfg
    }

    /// The counters so far.
    pub fn stats(&self) -> MappingStats {
        self.stats
    }

    /// Current size of the working grid, cells (`width`, `height`).
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The log-odds of the cell containing a world point (`None` outside the grid).
    pub fn logodds_at(&self, x: f64, y: f64) -> Option<f32> {
        let res = self.cfg.resolution_m;
        let cx = (x / res).floor() as i64 - self.origin_cell.0;
        let cy = (y / res).floor() as i64 - self.origin_cell.1;
        if cx < 0 || cy < 0 || cx as usize >= self.width || cy as usize >= self.height {
            return None;
        }
        Some(self.logodds[cy as usize * self.width + cx as usize])
    }

    /// Integrates one scan taken at `world_from_base` at time `stamp_s`.
    ///
    /// A pose jump from the previous scan's pose rejects the scan (with a warning); the
    /// next scan is compared with the rejected one's pose, so a single outlier costs two
    /// scans and a genuine relocalisation one.
    pub fn integrate(
        &mut self,
        scan: &Scan2,
        world_from_base: &Pose2,
        stamp_s: f64,
    ) -> Result<Integration, MappingError> {
        let t = world_from_base.translation.vector;
        if !(t.x.is_finite() && t.y.is_finite() && world_from_base.rotation.angle().is_finite()) {
            return Err(MappingError::Pose);
        }
        let previous = self.last_pose.replace((*world_from_base, stamp_s));
        if let Some((prev, prev_t)) = previous {
            let dt = if stamp_s.is_finite() && prev_t.is_finite() {
                (stamp_s - prev_t).max(0.0)
            } else {
                0.0
            };
            let distance_m = (t - prev.translation.vector).norm();
            let turn_rad = crate::angle::difference(heading(world_from_base), heading(&prev)).abs();
            let jump = if dt > 0.0 {
                let scale = (dt / self.cfg.jump_window_s).max(1.0);
                distance_m > self.cfg.max_jump_m * scale || turn_rad > self.cfg.max_turn_rad * scale
            } else {
                distance_m > self.cfg.untimed_max_jump_m
            };
            if jump {
                self.stats.scans_rejected_jump += 1;
                tracing::warn!(
                    distance_m,
                    turn_deg = turn_rad.to_degrees(),
                    dt_s = dt,
                    "pose jump between consecutive scans: scan rejected"
                );
                return Ok(Integration::RejectedJump {
                    distance_m,
                    turn_rad,
                    dt_s: dt,
                });
            }
        }
        let pre = match preprocess(scan, &self.cfg.preprocess) {
            Ok(p) => p,
            Err(ScanError::NoValidBeams { beams }) => {
                self.stats.scans_empty += 1;
                self.stats.beams_dropped += beams;
                return Ok(Integration::Empty);
            }
            Err(e) => return Err(MappingError::Scan(e)),
        };
        self.stats.beams_dropped += pre.dropped;
        self.stats.beams_interpolated += pre.interpolated;

        let world_from_laser = world_from_base * self.cfg.base_from_laser;
        let res = self.cfg.resolution_m;
        let ox = world_from_laser.translation.x;
        let oy = world_from_laser.translation.y;
        let yaw = heading(&world_from_laser);
        // Ray ends in world coordinates, and the bounding box of the scan.
        let mut ends: Vec<(f64, f64, bool)> = Vec::with_capacity(pre.beams.len());
        let (mut x0, mut y0, mut x1, mut y1) = (ox, oy, ox, oy);
        for b in &pre.beams {
            let (s, c) = (yaw + b.angle_rad).sin_cos();
            let r = f64::from(b.range_m);
            let (ex, ey) = (ox + r * c, oy + r * s);
            x0 = x0.min(ex);
            y0 = y0.min(ey);
            x1 = x1.max(ex);
            y1 = y1.max(ey);
            ends.push((ex, ey, b.hit));
        }
        self.ensure(
            ((x0 / res).floor() as i64, (y0 / res).floor() as i64),
            ((x1 / res).floor() as i64, (y1 / res).floor() as i64),
        )?;

        // Grid coordinates (in cells) relative to cell (0, 0).
        let gx0 = self.origin_cell.0 as f64;
        let gy0 = self.origin_cell.1 as f64;
        let (sx, sy) = (ox / res - gx0, oy / res - gy0);
        if self.epoch >= u32::MAX - 2 {
            // Never in practice (2 billion scans); keep "observed" but restart epochs.
            for m in &mut self.mark {
                *m = (*m).min(1);
            }
            self.epoch = 0;
        }
        self.epoch += 2;
        let epoch = self.epoch;
        // Hits first: they win over misses in this scan.
        self.hits.clear();
        for &(ex, ey, hit) in &ends {
            if hit {
                let cx = ((ex / res - gx0).floor() as usize).min(self.width - 1);
                let cy = ((ey / res - gy0).floor() as usize).min(self.height - 1);
                let i = cy * self.width + cx;
                if self.mark[i] != epoch + 1 {
                    self.mark[i] = epoch + 1;
                    self.hits.push(i);
                }
            }
        }
        for &(ex, ey, hit) in &ends {
            self.trace(sx, sy, ex / res - gx0, ey / res - gy0, !hit, epoch);
            if hit {
                self.stats.beams_hit += 1;
            } else {
                self.stats.beams_clipped += 1;
            }
        }
        let clamp = self.cfg.clamp_logodds;
        for &i in &self.hits {
            self.logodds[i] = (self.logodds[i] + self.l_hit).min(clamp);
        }
        self.stats.scans_integrated += 1;
        Ok(Integration::Integrated {
            beams: pre.beams.len(),
        })
    }

    /// Applies the miss update along a ray in grid coordinates (cells), Amanatides–Woo.
    /// The end cell gets the miss too when `include_end` (a "no hit" beam).
    fn trace(&mut self, ax: f64, ay: f64, bx: f64, by: f64, include_end: bool, epoch: u32) {
        let (w, h) = (self.width as i64, self.height as i64);
        let mut cx = ax.floor() as i64;
        let mut cy = ay.floor() as i64;
        let ex = bx.floor() as i64;
        let ey = by.floor() as i64;
        let (dx, dy) = (bx - ax, by - ay);
        let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
        let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
        let t_delta_x = if dx != 0.0 {
            (1.0 / dx).abs()
        } else {
            f64::INFINITY
        };
        let t_delta_y = if dy != 0.0 {
            (1.0 / dy).abs()
        } else {
            f64::INFINITY
        };
        let mut t_max_x = if dx > 0.0 {
            (cx as f64 + 1.0 - ax) * t_delta_x
        } else if dx < 0.0 {
            (ax - cx as f64) * t_delta_x
        } else {
            f64::INFINITY
        };
        let mut t_max_y = if dy > 0.0 {
            (cy as f64 + 1.0 - ay) * t_delta_y
        } else if dy < 0.0 {
            (ay - cy as f64) * t_delta_y
        } else {
            f64::INFINITY
        };
        let l_miss = self.l_miss;
        let floor = -self.cfg.clamp_logodds;
        let max_steps = (ex - cx).abs() + (ey - cy).abs() + 1;
        for _ in 0..=max_steps {
            let at_end = cx == ex && cy == ey;
            if at_end && !include_end {
                return;
            }
            if cx >= 0 && cy >= 0 && cx < w && cy < h {
                let i = cy as usize * self.width + cx as usize;
                if self.mark[i] < epoch {
                    self.mark[i] = epoch;
                    self.logodds[i] = (self.logodds[i] + l_miss).max(floor);
                }
            }
            if at_end {
                return;
            }
            if t_max_x < t_max_y {
                cx += step_x;
                t_max_x += t_delta_x;
            } else {
                cy += step_y;
                t_max_y += t_delta_y;
            }
        }
    }

    /// Makes the lattice cells `lo..=hi` part of the grid, growing with a margin.
    fn ensure(&mut self, lo: (i64, i64), hi: (i64, i64)) -> Result<(), MappingError> {
        let (ox, oy) = self.origin_cell;
        let (w, h) = (self.width as i64, self.height as i64);
        if w > 0 && lo.0 >= ox && lo.1 >= oy && hi.0 < ox + w && hi.1 < oy + h {
            return Ok(());
        }
        let margin = (self.cfg.grow_margin_m / self.cfg.resolution_m).ceil() as i64;
        let (nx0, ny0, nx1, ny1) = if w == 0 {
            (lo.0 - margin, lo.1 - margin, hi.0 + margin, hi.1 + margin)
        } else {
            // Grow each overflowing side by the margin, and at least by half the size.
            let mx = margin.max(w / 2);
            let my = margin.max(h / 2);
            (
                if lo.0 < ox { lo.0 - mx } else { ox },
                if lo.1 < oy { lo.1 - my } else { oy },
                if hi.0 >= ox + w {
                    hi.0 + mx
                } else {
                    ox + w - 1
                },
                if hi.1 >= oy + h {
                    hi.1 + my
                } else {
                    oy + h - 1
                },
            )
        };
        let nw = (nx1 - nx0 + 1) as usize;
        let nh = (ny1 - ny0 + 1) as usize;
        let cells = nw.saturating_mul(nh);
        if cells > MAX_CELLS {
            return Err(MappingError::TooLarge {
                cells,
                limit: MAX_CELLS,
            });
        }
        let mut logodds = vec![0.0f32; cells];
        let mut mark = vec![0u32; cells];
        let (dx, dy) = ((ox - nx0) as usize, (oy - ny0) as usize);
        for row in 0..self.height {
            let src = row * self.width;
            let dst = (row + dy) * nw + dx;
            logodds[dst..dst + self.width].copy_from_slice(&self.logodds[src..src + self.width]);
            mark[dst..dst + self.width].copy_from_slice(&self.mark[src..src + self.width]);
        }
        if w > 0 {
            self.stats.grows += 1;
        }
        self.logodds = logodds;
        self.mark = mark;
        self.origin_cell = (nx0, ny0);
        self.width = nw;
        self.height = nh;
        Ok(())
    }

    /// Exports the map with the paper's convention (100 occupied, 50 their
    /// 8-neighbours, 0 free, −1 never observed), cropped to the observed cells plus one
    /// cell. An empty map gives an empty grid.
    pub fn to_occupancy_grid(&self) -> OccupancyGrid {
        let res = self.cfg.resolution_m;
        // Bounding box of observed cells.
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for y in 0..self.height {
            let row = &self.mark[y * self.width..(y + 1) * self.width];
            if let Some(first) = row.iter().position(|&m| m > 0) {
                let last = row.iter().rposition(|&m| m > 0).unwrap_or(first);
                x0 = x0.min(first);
                x1 = x1.max(last);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
        if x0 == usize::MAX {
            return OccupancyGrid::new(0, 0, res, [0.0, 0.0], UNKNOWN);
        }
        // One cell of border for the 50-ring, when available.
        let x0 = x0.saturating_sub(1);
        let y0 = y0.saturating_sub(1);
        let x1 = (x1 + 1).min(self.width - 1);
        let y1 = (y1 + 1).min(self.height - 1);
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let origin = [
            (self.origin_cell.0 + x0 as i64) as f64 * res,
            (self.origin_cell.1 + y0 as i64) as f64 * res,
        ];
        let mut grid = OccupancyGrid::new(w, h, res, origin, UNKNOWN);
        let occ = self.cfg.occupied_above_logodds;
        let free = self.cfg.free_below_logodds;
        for y in 0..h {
            for x in 0..w {
                let i = (y + y0) * self.width + (x + x0);
                if self.mark[i] == 0 {
                    continue;
                }
                let l = self.logodds[i];
                grid.data[y * w + x] = if l > occ {
                    OCCUPIED
                } else if l < free {
                    FREE
                } else {
                    UNKNOWN
                };
            }
        }
        let occupied: Vec<usize> = (0..grid.data.len())
            .filter(|&i| grid.data[i] == OCCUPIED)
            .collect();
        for i in occupied {
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for ny in y - 1..=y + 1 {
                for nx in x - 1..=x + 1 {
                    if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                        let j = ny as usize * w + nx as usize;
                        if grid.data[j] != OCCUPIED {
                            grid.data[j] = NEAR_OCCUPIED;
                        }
                    }
                }
            }
        }
        grid
    }
}

/// The laser mount from the paper's transform tree: `base_from_turret · turret_from_laser`.
pub fn mount_chain(base_from_turret: &Pose2, turret_from_laser: &Pose2) -> Pose2 {
    base_from_turret * turret_from_laser
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose2;
    use std::f64::consts::PI;

    /// A scan of `n` beams over 360° with every range `r`.
    fn ring(n: usize, r: f32) -> Scan2 {
        Scan2 {
            angle_min_rad: -PI,
            angle_increment_rad: 2.0 * PI / n as f64,
            ranges_m: vec![r; n],
        }
    }

    #[test]
    fn wall_is_occupied_inside_free_outside_unknown() {
        let mut m = Mapper::new(MappingConfig::default()).unwrap();
        for k in 0..5 {
            let out = m.integrate(&ring(720, 2.0), &pose2(0.0, 0.0, 0.0), k as f64 * 0.1);
            assert!(matches!(out, Ok(Integration::Integrated { beams: 720 })));
        }
        let g = m.to_occupancy_grid();
        let at = |x: f64, y: f64| g.get(g.cell_at(nalgebra::Point2::new(x, y)).unwrap());
        assert_eq!(at(2.0, 0.02), Some(OCCUPIED));
        assert_eq!(at(0.0, -2.0 + 0.01), Some(OCCUPIED));
        assert_eq!(at(1.0, 0.5), Some(FREE));
        assert_eq!(at(0.01, 0.01), Some(FREE));
        // The ring's outer neighbours are "possible obstacles"; beyond: never observed.
        assert_eq!(at(2.07, 0.02), Some(NEAR_OCCUPIED));
        let corner = g.cell_at(nalgebra::Point2::new(1.9, 1.9));
        assert_eq!(corner.and_then(|c| g.get(c)), Some(UNKNOWN));
        // Grid covers the ring and no more than a cell around the observed area.
        assert!(g.width >= 80 && g.width <= 84, "{}", g.width);
        let s = m.stats();
        assert_eq!(s.scans_integrated, 5);
        assert_eq!(s.beams_hit, 5 * 720);
    }

    #[test]
    fn beyond_clip_is_free_without_hit() {
        let mut m = Mapper::new(MappingConfig::default()).unwrap();
        m.integrate(&ring(720, 10.0), &pose2(0.0, 0.0, 0.0), 0.0)
            .unwrap();
        let g = m.to_occupancy_grid();
        assert_eq!(g.census().1, 0, "no occupied cell");
        assert!(m.logodds_at(3.4, 0.0).is_some_and(|l| l < 0.0));
        assert_eq!(m.stats().beams_clipped, 720);
    }

    #[test]
    fn map_grows_and_keeps_old_cells() {
        let mut m = Mapper::new(MappingConfig::default()).unwrap();
        m.integrate(&ring(360, 1.0), &pose2(0.0, 0.0, 0.0), 0.0)
            .unwrap();
        let before = m.logodds_at(-1.0, 0.01);
        assert!(before.is_some_and(|l| l > 0.0));
        let size0 = m.size();
        // Walk 60 m east in 0.5 m steps at 0.1 s.
        for k in 1..=120 {
            let x = k as f64 * 0.5;
            m.integrate(&ring(360, 1.0), &pose2(x, 0.0, 0.0), k as f64 * 0.1)
                .unwrap();
        }
        assert!(m.stats().grows > 0);
        assert!(m.size().0 > size0.0);
        assert_eq!(m.logodds_at(-1.0, 0.01), before);
        assert!(m.logodds_at(60.0, 1.0).is_some_and(|l| l > 0.0));
        let g = m.to_occupancy_grid();
        assert!(g.width as f64 * 0.05 > 61.0);
        // The ROS origin is on the lattice.
        assert!((g.origin[0] / 0.05 - (g.origin[0] / 0.05).round()).abs() < 1e-9);
    }

    #[test]
    fn pose_jump_is_rejected_and_counted() {
        let mut m = Mapper::new(MappingConfig::default()).unwrap();
        let s = ring(90, 2.0);
        m.integrate(&s, &pose2(0.0, 0.0, 0.0), 0.0).unwrap();
        let out = m.integrate(&s, &pose2(5.0, 0.0, 0.0), 0.1).unwrap();
        assert!(
            matches!(out, Integration::RejectedJump { distance_m, .. } if (distance_m - 5.0).abs() < 1e-9)
        );
        // Turning 90° in 0.1 s is a jump too.
        let out = m.integrate(&s, &pose2(5.0, 0.0, PI / 2.0), 0.2).unwrap();
        assert!(matches!(out, Integration::RejectedJump { .. }));
        // 2 m after 10 s is not.
        let out = m.integrate(&s, &pose2(7.0, 0.0, PI / 2.0), 10.2).unwrap();
        assert!(matches!(out, Integration::Integrated { .. }));
        // Without elapsed time only a translation beyond 7 m is a jump.
        let out = m.integrate(&s, &pose2(9.0, 0.0, -PI / 2.0), 10.2).unwrap();
        assert!(matches!(out, Integration::Integrated { .. }));
        let out = m.integrate(&s, &pose2(20.0, 0.0, -PI / 2.0), 10.2).unwrap();
        assert!(matches!(out, Integration::RejectedJump { .. }));
        assert_eq!(m.stats().scans_rejected_jump, 3);
        assert_eq!(m.stats().scans_integrated, 3);
        // The rejected scans left nothing: (5, 2) was never observed.
        assert!(m.logodds_at(5.0, 2.0).is_none_or(|l| l == 0.0));
        assert!(m.logodds_at(2.0, 0.01).is_some_and(|l| l > 0.0));
    }

    #[test]
    fn all_nan_scan_is_counted_not_fatal() {
        let mut m = Mapper::new(MappingConfig::default()).unwrap();
        let mut s = ring(100, 1.0);
        s.ranges_m.fill(f32::NAN);
        assert_eq!(
            m.integrate(&s, &pose2(0.0, 0.0, 0.0), 0.0),
            Ok(Integration::Empty)
        );
        assert_eq!(m.stats().scans_empty, 1);
        assert_eq!(m.to_occupancy_grid().len(), 0);
        assert_eq!(
            m.integrate(&s, &pose2(f64::NAN, 0.0, 0.0), 0.0),
            Err(MappingError::Pose)
        );
    }

    #[test]
    fn mount_offsets_the_laser() {
        let cfg = MappingConfig {
            base_from_laser: mount_chain(&pose2(0.5, 0.0, 0.0), &pose2(0.0, 0.0, PI / 2.0)),
            ..MappingConfig::default()
        };
        let mut m = Mapper::new(cfg).unwrap();
        // One beam straight ahead of the laser, which looks left of the base.
        let s = Scan2 {
            angle_min_rad: 0.0,
            angle_increment_rad: 0.01,
            ranges_m: vec![1.0],
        };
        m.integrate(&s, &pose2(0.0, 0.0, 0.0), 0.0).unwrap();
        assert!(m.logodds_at(0.5, 1.0).is_some_and(|l| l > 1.0));
        assert!(m.logodds_at(0.5, 0.5).is_some_and(|l| l < 0.0));
    }

    #[test]
    fn log_odds_are_clamped() {
        let mut m = Mapper::new(MappingConfig::default()).unwrap();
        for k in 0..50 {
            m.integrate(&ring(360, 1.0), &pose2(0.0, 0.0, 0.0), k as f64)
                .unwrap();
        }
        assert_eq!(m.logodds_at(1.0, 0.01), Some(4.0));
        assert_eq!(m.logodds_at(0.5, 0.01), Some(-4.0));
        assert!(
            Mapper::new(MappingConfig {
                p_hit: 0.3,
                ..MappingConfig::default()
            })
            .is_err()
        );
    }
}
