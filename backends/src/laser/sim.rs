//! The simulated laser: rays cast through the ground-truth grid of the [`SimWorld`]
//! from the pose of the [`SharedBody`](crate::sim::SharedBody), with the URG-04LX's
//! geometry ([`LaserInfo::urg_04lx`]: 240°, 682 beams of 0.352°, 20 mm – 5.6 m, 10 Hz).
//!
//! Each beam walks the grid cell by cell (Amanatides–Woo DDA) from the laser's position
//! and stops at the first cell that is not free (walls, uncertain and unknown cells all
//! reflect), so the true range is the distance to that cell's boundary. Then:
//! - a true range beyond 5.6 m (or a beam that leaves the grid) reads `INFINITY`;
//! - Gaussian noise of `range_sigma_m` (1 cm) is added; a noisy range below 20 mm, or a
//!   drop-out (a `dropout_fraction` of beams, at random), reads `NaN`;
//! - a noisy range above 5.6 m reads `INFINITY`.
//!
//! The laser sits at `mount_*` in the body's frame (`base_from_laser`). A scan takes
//! the body's current state: its stamp is the body's `stamp_s`. The noise is seeded,
//! so a run is reproducible.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::pose::{Pose2, heading, pose2, position};

use super::{Laser, LaserError, LaserInfo, LaserScan};
use crate::sim::{SimContext, SimWorld};

/// Settings of the simulated laser (all have defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimLaserConfig {
    /// Standard deviation of the range noise, metres (default 0.01).
    pub range_sigma_m: f64,
    /// Fraction of beams that return no echo (`NaN`), 0 … 1 (default 0.01).
    pub dropout_fraction: f64,
    /// Forward offset of the laser from the body's origin, metres (default 0).
    pub mount_x_m: f64,
    /// Leftward offset of the laser from the body's origin, metres (default 0).
    pub mount_y_m: f64,
    /// Yaw of the laser relative to the body's heading, degrees (default 0).
    pub mount_yaw_deg: f64,
    /// Seed of the noise (default 1).
    pub seed: u64,
}

impl Default for SimLaserConfig {
    fn default() -> Self {
        Self {
            range_sigma_m: 0.01,
            dropout_fraction: 0.01,
            mount_x_m: 0.0,
            mount_y_m: 0.0,
            mount_yaw_deg: 0.0,
            seed: 1,
        }
    }
}

impl SimLaserConfig {
    /// Where the laser sits on the body: `base_from_laser`.
    pub fn base_from_laser(&self) -> Pose2 {
        pose2(
            self.mount_x_m,
            self.mount_y_m,
            self.mount_yaw_deg.to_radians(),
        )
    }
}

/// The simulated URG-04LX.
#[derive(Debug)]
pub struct SimLaser {
    sim: SimContext,
    config: SimLaserConfig,
    base_from_laser: Pose2,
    info: LaserInfo,
    rng: StdRng,
}

impl SimLaser {
    /// A simulated laser carried on `sim.body`, seeing `sim.world`.
    ///
    /// Fails with [`LaserError::InvalidConfig`] for a negative or non-finite noise, a
    /// drop-out fraction outside 0 … 1 or a non-finite mount.
    pub fn new(sim: SimContext, config: SimLaserConfig) -> Result<Self, LaserError> {
        let invalid = |reason: String| Err(LaserError::InvalidConfig { reason });
        if !(config.range_sigma_m.is_finite() && config.range_sigma_m >= 0.0) {
            return invalid(format!(
                "range_sigma_m must be finite and ≥ 0, not {}",
                config.range_sigma_m
            ));
        }
        if !(0.0..=1.0).contains(&config.dropout_fraction) {
            return invalid(format!(
                "dropout_fraction must be in 0 … 1, not {}",
                config.dropout_fraction
            ));
        }
        if ![config.mount_x_m, config.mount_y_m, config.mount_yaw_deg]
            .iter()
            .all(|v| v.is_finite())
        {
            return invalid("the laser mount must be finite".to_owned());
        }
        Ok(Self {
            base_from_laser: config.base_from_laser(),
            rng: StdRng::seed_from_u64(config.seed),
            info: LaserInfo {
                vendor: "waymark".to_owned(),
                model: "simulated URG-04LX".to_owned(),
                ..LaserInfo::urg_04lx()
            },
            sim,
            config,
        })
    }

    /// The settings this laser was made with.
    pub fn config(&self) -> &SimLaserConfig {
        &self.config
    }

    /// The noise-free scan from `world_from_laser`: true ranges, `INFINITY` beyond
    /// the maximum range (no noise, no drop-outs).
    pub fn true_ranges(&self, world_from_laser: &Pose2) -> Vec<f32> {
        true_ranges(&self.sim.world, world_from_laser, &self.info)
    }
}

/// True ranges of every beam of a scanner with `info`'s geometry placed at
/// `world_from_laser` in `world`: the distance to the first non-free cell, or
/// `INFINITY` when that is beyond `info.range_max_m` or the beam leaves the grid.
pub fn true_ranges(world: &SimWorld, world_from_laser: &Pose2, info: &LaserInfo) -> Vec<f32> {
    let from = position(world_from_laser);
    let yaw = heading(world_from_laser);
    let max_m = f64::from(info.range_max_m);
    (0..info.beam_count)
        .map(|i| {
            let a = yaw + info.angle_min_rad + i as f64 * info.angle_increment_rad;
            match cast_ray(&world.grid, from, a, max_m) {
                Some(r) => r as f32,
                None => f32::INFINITY,
            }
        })
        .collect()
}

/// The distance from `from` along direction `angle_rad` (world frame) to the first
/// non-free cell of `grid`, if it is within `max_m` (DDA through the cells).
fn cast_ray(
    grid: &OccupancyGrid,
    from: nalgebra::Point2<f64>,
    angle_rad: f64,
    max_m: f64,
) -> Option<f64> {
    let g = grid.to_grid_coords(from);
    let a = angle_rad - grid.origin[2];
    let (dx, dy) = (a.cos(), a.sin());
    let res = grid.resolution;
    let (mut cx, mut cy) = (g.x.floor() as i64, g.y.floor() as i64);
    let axis = |p: f64, c: i64, d: f64| -> (i64, f64, f64) {
        if d > 0.0 {
            (1, ((c + 1) as f64 - p) / d * res, res / d)
        } else if d < 0.0 {
            (-1, (p - c as f64) / -d * res, res / -d)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        }
    };
    let (step_x, mut next_x, delta_x) = axis(g.x, cx, dx);
    let (step_y, mut next_y, delta_y) = axis(g.y, cy, dy);
    let mut t = 0.0;
    loop {
        if cx < 0 || cy < 0 {
            return None;
        }
        let cell = (cx as usize, cy as usize);
        if !grid.contains(cell) {
            return None;
        }
        if !grid.is_free(cell) {
            return Some(t);
        }
        if next_x < next_y {
            t = next_x;
            next_x += delta_x;
            cx += step_x;
        } else {
            t = next_y;
            next_y += delta_y;
            cy += step_y;
        }
        if t > max_m {
            return None;
        }
    }
}

impl Laser for SimLaser {
    fn name(&self) -> &str {
        "sim"
    }

    fn scan(&mut self) -> Result<LaserScan, LaserError> {
        let body = self.sim.body.get();
        let world_from_laser = body.pose * self.base_from_laser;
        let mut ranges_m = self.true_ranges(&world_from_laser);
        let (min, max) = (self.info.range_min_m, self.info.range_max_m);
        for r in &mut ranges_m {
            let noise: f64 = self.config.range_sigma_m * self.rng.sample::<f64, _>(StandardNormal);
            let dropped = self.rng.random_bool(self.config.dropout_fraction);
            if r.is_infinite() {
                continue;
            }
            let noisy = (f64::from(*r) + noise) as f32;
            *r = if dropped || noisy < min {
                f32::NAN
            } else if noisy > max {
                f32::INFINITY
            } else {
                noisy
            };
        }
        Ok(LaserScan {
            stamp_s: body.stamp_s,
            angle_min_rad: self.info.angle_min_rad,
            angle_increment_rad: self.info.angle_increment_rad,
            ranges_m,
            range_min_m: min,
            range_max_m: max,
        })
    }

    fn info(&self) -> &LaserInfo {
        &self.info
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::FRAC_PI_2;

    use super::*;
    use crate::laser::conformance::laser_conformance;
    use crate::sim::Body;
    use crate::sim::building::CORRIDOR_WIDTH_M;

    /// The demo building with the body on the main corridor's centre line at x = 10 m
    /// (away from recesses and the intersection), facing east.
    fn corridor_centre() -> SimContext {
        let sim = SimContext::demo();
        sim.body.set(Body {
            pose: pose2(10.0, CORRIDOR_WIDTH_M / 2.0, 0.0),
            stamp_s: 2.5,
        });
        sim
    }

    /// The index of the beam nearest `angle_rad` (laser frame).
    fn beam(info: &LaserInfo, angle_rad: f64) -> usize {
        ((angle_rad - info.angle_min_rad) / info.angle_increment_rad).round() as usize
    }

    #[test]
    fn side_walls_are_half_a_corridor_away() {
        let mut l = SimLaser::new(corridor_centre(), SimLaserConfig::default()).unwrap();
        let s = l.scan().unwrap();
        assert_eq!(s.stamp_s, 2.5);
        let info = l.info().clone();
        let half = CORRIDOR_WIDTH_M / 2.0; // 1.075 m
        // A few beams either side of straight left and straight right.
        for centre in [FRAC_PI_2, -FRAC_PI_2] {
            let mid = beam(&info, centre);
            let mut near = 0;
            for i in mid - 3..=mid + 3 {
                let r = s.ranges_m[i];
                if r.is_nan() {
                    continue; // a drop-out
                }
                // Off the perpendicular the wall is a little farther: half / |sin a|.
                let expected = half / s.angle_rad(i).sin().abs();
                assert!(
                    (f64::from(r) - expected).abs() < 0.05,
                    "beam {i}: {r} m, expected {expected} m"
                );
                near += 1;
            }
            assert!(near >= 5);
        }
        // Noise is about 1 cm: the perpendicular beams of 100 scans scatter by ~σ.
        let mid = beam(&info, FRAC_PI_2);
        let rs: Vec<f64> = (0..100)
            .filter_map(|_| {
                let r = l.scan().unwrap().ranges_m[mid];
                r.is_finite().then_some(f64::from(r))
            })
            .collect();
        let mean = rs.iter().sum::<f64>() / rs.len() as f64;
        let sd = (rs.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / rs.len() as f64).sqrt();
        let true_r = f64::from(l.true_ranges(&l.sim.body.true_pose())[mid]);
        assert!((true_r - half).abs() < 1e-3, "true {true_r}");
        assert!((mean - true_r).abs() < 0.005, "mean {mean}");
        assert!((0.006..0.015).contains(&sd), "sd {sd}");
    }

    #[test]
    fn beams_along_the_corridor_are_infinite() {
        let mut l = SimLaser::new(corridor_centre(), SimLaserConfig::default()).unwrap();
        let s = l.scan().unwrap();
        let info = l.info().clone();
        // Straight ahead the corridor runs on for tens of metres: beyond 5.6 m.
        let ahead = beam(&info, 0.0);
        assert_eq!(s.ranges_m[ahead], f32::INFINITY);
        // Every finite range is within the limits; the count of infinite beams is a
        // narrow fan around forward (the 240° field does not look back).
        let inf = s.ranges_m.iter().filter(|r| r.is_infinite()).count();
        assert!((3..100).contains(&inf), "{inf} infinite beams");
    }

    #[test]
    fn drop_outs_are_nan_and_seeded() {
        let config = SimLaserConfig {
            dropout_fraction: 0.2,
            ..SimLaserConfig::default()
        };
        let mut a = SimLaser::new(corridor_centre(), config.clone()).unwrap();
        let mut b = SimLaser::new(corridor_centre(), config).unwrap();
        let (sa, sb) = (a.scan().unwrap(), b.scan().unwrap());
        let nan = sa.ranges_m.iter().filter(|r| r.is_nan()).count();
        assert!((80..200).contains(&nan), "{nan} NaN beams");
        let bits = |s: &LaserScan| s.ranges_m.iter().map(|r| r.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&sa), bits(&sb));
    }

    #[test]
    fn the_mount_offset_moves_the_laser() {
        // Mounted 0.5 m to the left, turned to face left: straight ahead of the laser
        // is the north wall, 1.075 − 0.5 m away.
        let config = SimLaserConfig {
            mount_y_m: 0.5,
            mount_yaw_deg: 90.0,
            range_sigma_m: 0.0,
            dropout_fraction: 0.0,
            ..SimLaserConfig::default()
        };
        let mut l = SimLaser::new(corridor_centre(), config).unwrap();
        let s = l.scan().unwrap();
        let r = s.ranges_m[beam(l.info(), 0.0)];
        assert!(
            (f64::from(r) - (CORRIDOR_WIDTH_M / 2.0 - 0.5)).abs() < 1e-3,
            "{r}"
        );
    }

    #[test]
    fn conformance_and_bad_config() {
        let mut l = SimLaser::new(corridor_centre(), SimLaserConfig::default()).unwrap();
        laser_conformance(&mut l, 5);
        for bad in [
            SimLaserConfig {
                range_sigma_m: -1.0,
                ..SimLaserConfig::default()
            },
            SimLaserConfig {
                dropout_fraction: 1.5,
                ..SimLaserConfig::default()
            },
            SimLaserConfig {
                mount_x_m: f64::NAN,
                ..SimLaserConfig::default()
            },
        ] {
            assert!(matches!(
                SimLaser::new(corridor_centre(), bad),
                Err(LaserError::InvalidConfig { .. })
            ));
        }
    }
}
