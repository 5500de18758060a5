//! The search sweep: a 360° pan pattern at one or more tilt rows that covers the
//! camera's field of view without gaps.
//!
//! Pan: `n = ⌈360° / (hfov − overlap)⌉` steps of `360° / n` (so every step is at most
//! the field of view minus the overlap, and neighbouring views overlap by at least
//! `overlap`). Tilt: the rows must see every face centre hanging between
//! `min_height_m` and `max_height_m` at a floor distance between `min_range_m` and
//! `max_range_m` from the turret, that is elevations from
//! `atan2(min_height − turret_height, max_range)` to
//! `atan2(max_height − turret_height, min_range)`; `⌈span / (vfov − overlap)⌉` rows
//! (at least one) are spread evenly over it. Rows are swept one after the other in
//! alternating pan directions (a serpentine, so the turret never jumps a full turn),
//! starting at the pan of the last known marker direction.

use serde::{Deserialize, Serialize};
use waymark_maps::angle;

/// Settings of the search sweep (degrees, as in the config file).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepConfig {
    /// The camera's horizontal field of view, degrees (default 60).
    pub horizontal_fov_deg: f64,
    /// The camera's vertical field of view, degrees (default 40).
    pub vertical_fov_deg: f64,
    /// Overlap kept between neighbouring views, degrees (default 10).
    pub overlap_deg: f64,
    /// How long the turret rests at each step (slew, settle, detect), seconds
    /// (default 0.4).
    pub dwell_s: f64,
    /// Lowest hanging height of a face centre, metres (default 1.9).
    pub min_height_m: f64,
    /// Highest hanging height of a face centre, metres (default 2.8).
    pub max_height_m: f64,
    /// Nearest floor distance from the turret at which a marker must be found, metres
    /// (default 0.8).
    pub min_range_m: f64,
    /// Farthest floor distance at which a marker must be found, metres (default 4.25,
    /// the tracking range of a 20 cm marker).
    pub max_range_m: f64,
}

impl Default for SweepConfig {
    fn default() -> Self {
        Self {
            horizontal_fov_deg: 60.0,
            vertical_fov_deg: 40.0,
            overlap_deg: 10.0,
            dwell_s: 0.4,
            min_height_m: 1.9,
            max_height_m: 2.8,
            min_range_m: 0.8,
            max_range_m: 4.25,
        }
    }
}

/// One step of the sweep.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepStep {
    /// Index of the step in the pattern, from 0.
    pub index: usize,
    /// Number of steps in the pattern.
    pub steps: usize,
    /// The tilt row, from 0.
    pub row: usize,
    /// Pan, radians in `(−π, π]`, base frame.
    pub pan_rad: f64,
    /// Tilt, radians.
    pub tilt_rad: f64,
}

/// A sweep pattern (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct SweepPattern {
    /// The pan offsets from the start direction, radians (`0, s, 2s, …`).
    pan_offsets_rad: Vec<f64>,
    /// The tilt of each row, radians.
    rows_rad: Vec<f64>,
    start_pan_rad: f64,
    dwell_s: f64,
}

impl SweepPattern {
    /// The pattern for a turret `turret_height_m` above the floor, starting at pan
    /// `start_pan_rad`. Degenerate settings (FOV not above the overlap) are widened to
    /// a 1° step rather than failing.
    pub fn new(cfg: &SweepConfig, turret_height_m: f64, start_pan_rad: f64) -> Self {
        let h_step = (cfg.horizontal_fov_deg - cfg.overlap_deg).max(1.0);
        let n_pan = (360.0 / h_step).ceil().max(1.0) as usize;
        let pan_step = std::f64::consts::TAU / n_pan as f64;
        let pan_offsets_rad = (0..n_pan).map(|k| k as f64 * pan_step).collect();
        let (lo, hi) = elevation_span_rad(cfg, turret_height_m);
        let v_step = (cfg.vertical_fov_deg - cfg.overlap_deg)
            .max(1.0)
            .to_radians();
        let n_rows = ((hi - lo) / v_step).ceil().max(1.0) as usize;
        let mid = (lo + hi) / 2.0;
        let rows_rad = (0..n_rows)
            .map(|k| mid + (k as f64 - (n_rows as f64 - 1.0) / 2.0) * v_step)
            .collect();
        Self {
            pan_offsets_rad,
            rows_rad,
            start_pan_rad,
            dwell_s: cfg.dwell_s.max(1e-3),
        }
    }

    /// Number of steps in one full pattern.
    pub fn steps(&self) -> usize {
        self.pan_offsets_rad.len() * self.rows_rad.len()
    }

    /// The tilt rows, radians.
    pub fn rows_rad(&self) -> &[f64] {
        &self.rows_rad
    }

    /// Step `index` (modulo the pattern length).
    pub fn step(&self, index: usize) -> SweepStep {
        let steps = self.steps();
        let index = index % steps.max(1);
        let n_pan = self.pan_offsets_rad.len().max(1);
        let row = index / n_pan;
        let col = index % n_pan;
        // Serpentine: odd rows run back the other way.
        let col = if row.is_multiple_of(2) {
            col
        } else {
            n_pan - 1 - col
        };
        let offset = self.pan_offsets_rad.get(col).copied().unwrap_or(0.0);
        SweepStep {
            index,
            steps,
            row,
            pan_rad: angle::normalize(self.start_pan_rad + offset),
            tilt_rad: self.rows_rad.get(row).copied().unwrap_or(0.0),
        }
    }

    /// The step at `elapsed_s` since the search began (each step lasts the dwell).
    pub fn step_at(&self, elapsed_s: f64) -> SweepStep {
        let k = (elapsed_s.max(0.0) / self.dwell_s).floor() as usize;
        self.step(k)
    }
}

/// The elevations (radians) at which faces may be, seen from the turret.
pub fn elevation_span_rad(cfg: &SweepConfig, turret_height_m: f64) -> (f64, f64) {
    let near = cfg.min_range_m.max(0.1);
    let far = cfg.max_range_m.max(near);
    let candidates = [
        (cfg.min_height_m - turret_height_m).atan2(near),
        (cfg.min_height_m - turret_height_m).atan2(far),
        (cfg.max_height_m - turret_height_m).atan2(near),
        (cfg.max_height_m - turret_height_m).atan2(far),
    ];
    let lo = candidates.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = candidates.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Largest uncovered arc of the circle by views of width `fov` centred at `pans`.
    fn largest_gap_rad(pans: &[f64], fov: f64) -> f64 {
        let mut centres: Vec<f64> = pans
            .iter()
            .map(|p| p.rem_euclid(std::f64::consts::TAU))
            .collect();
        centres.sort_by(f64::total_cmp);
        let mut worst = f64::NEG_INFINITY;
        for (i, c) in centres.iter().enumerate() {
            let next = if i + 1 < centres.len() {
                centres[i + 1]
            } else {
                centres[0] + std::f64::consts::TAU
            };
            // The gap between this view's right edge and the next view's left edge
            // (negative: they overlap by that much).
            worst = worst.max((next - fov / 2.0) - (c + fov / 2.0));
        }
        worst
    }

    #[test]
    fn sweep_covers_360_at_each_row_and_the_height_range_without_gaps() {
        for cfg in [
            SweepConfig::default(),
            SweepConfig {
                horizontal_fov_deg: 42.0,
                vertical_fov_deg: 24.0,
                overlap_deg: 5.0,
                ..SweepConfig::default()
            },
        ] {
            let turret_h = 1.75;
            let start = 2.5;
            let p = SweepPattern::new(&cfg, turret_h, start);
            let n_rows = p.rows_rad().len();
            assert_eq!(p.steps() % n_rows, 0);
            let n_pan = p.steps() / n_rows;
            let hfov = cfg.horizontal_fov_deg.to_radians();
            let overlap = cfg.overlap_deg.to_radians();
            for row in 0..n_rows {
                let steps: Vec<SweepStep> = (0..p.steps())
                    .map(|i| p.step(i))
                    .filter(|s| s.row == row)
                    .collect();
                assert_eq!(steps.len(), n_pan);
                let pans: Vec<f64> = steps.iter().map(|s| s.pan_rad).collect();
                let gap = largest_gap_rad(&pans, hfov);
                assert!(gap <= -overlap + 1e-9, "row {row}: gap {gap} rad");
                // Neighbouring steps are at most FOV − overlap apart.
                for w in steps.windows(2) {
                    let d = angle::difference(w[1].pan_rad, w[0].pan_rad).abs();
                    assert!(d <= hfov - overlap + 1e-9);
                }
            }
            // The rows' vertical views cover every elevation where a face can be.
            let (lo, hi) = elevation_span_rad(&cfg, turret_h);
            let vfov = cfg.vertical_fov_deg.to_radians();
            let mut rows = p.rows_rad().to_vec();
            rows.sort_by(f64::total_cmp);
            assert!(rows[0] - vfov / 2.0 <= lo + 1e-9);
            assert!(rows[rows.len() - 1] + vfov / 2.0 >= hi - 1e-9);
            for w in rows.windows(2) {
                assert!(w[1] - w[0] <= vfov - cfg.overlap_deg.to_radians() + 1e-9);
            }
            // It starts toward the last known marker.
            assert!(angle::difference(p.step(0).pan_rad, start).abs() < 1e-12);
            // Dwell: one step per dwell, wrapping round.
            assert_eq!(p.step_at(cfg.dwell_s * 1.5).index, 1);
            assert_eq!(p.step_at(cfg.dwell_s * (p.steps() as f64 + 0.5)).index, 0);
        }
    }
}
