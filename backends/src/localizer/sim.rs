//! The simulated localizer: the true pose of the [`SharedBody`](crate::sim::SharedBody)
//! plus noise that follows the paper, only while a marker is in sight.
//!
//! Like a camera, it takes a frame at most every `1 / frame_rate_hz` seconds (at the
//! first poll that falls due) and delivers it `latency_s` later; the estimate's stamp is
//! the frame's time. A frame sees a marker when a cuboid is within the tracking range
//! (4.25 m for the paper's 20 cm markers, scaled linearly with the marker size), in
//! line of sight through the ground-truth grid, and one of its faces is detectable from
//! the wearer's camera ([`Detection`]: turned towards it, large enough in the image — the
//! model placement counts coverage with). The tracked cuboid is kept until another
//! comes `handover_margin_m` (20 cm) closer, as in the paper.
//!
//! Noise: the position error is Gaussian with `position_sigma_m` per axis, truncated at
//! `max_position_error_m` (the paper's raw ±15 cm); the heading error is Gaussian with
//! `heading_sigma_deg`, truncated at `max_heading_error_deg`. Quality falls linearly from
//! 1 next to the marker to 0.2 at the tracking range. `blackouts` make every frame in
//! their intervals see nothing, for tests of a pose that vanishes mid-route.

use std::collections::VecDeque;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use waymark_maps::placement::detection::Detection;
use waymark_maps::pose::{PoseEstimate, heading, pose2, position};

use super::{Localizer, LocalizerError, LocalizerStatus};
use crate::sim::SimContext;

/// Tracking range per metre of marker side (paper: 4.25 m for a 20 cm marker).
pub const TRACKING_RANGE_PER_MARKER_M: f64 = 4.25 / 0.20;

/// The tracking range of a marker of side `marker_length_m`, metres (the paper's ranges
/// scale linearly with marker size).
pub fn tracking_range_m(marker_length_m: f64) -> f64 {
    TRACKING_RANGE_PER_MARKER_M * marker_length_m
}

/// A time interval in which the simulated camera sees no marker.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Blackout {
    /// Start, seconds (inclusive).
    pub start_s: f64,
    /// End, seconds (exclusive).
    pub end_s: f64,
}

impl Blackout {
    fn contains(&self, t_s: f64) -> bool {
        self.start_s <= t_s && t_s < self.end_s
    }
}

/// Settings of the simulated localizer (all have defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimLocalizerConfig {
    /// Standard deviation of the position error per axis, metres (default 0.05).
    pub position_sigma_m: f64,
    /// Largest position error (distance), metres (default 0.15, the paper's raw ±15 cm).
    pub max_position_error_m: f64,
    /// Standard deviation of the heading error, degrees (default 2°).
    pub heading_sigma_deg: f64,
    /// Largest heading error, degrees (default 6°).
    pub max_heading_error_deg: f64,
    /// Tracking range, metres; `None` takes it from the marker database's marker size
    /// (4.25 m for 20 cm markers).
    pub tracking_range_m: Option<f64>,
    /// Camera frames per second (default 15).
    pub frame_rate_hz: f64,
    /// Delay from a frame to its estimate being delivered, seconds (default 0.1).
    pub latency_s: f64,
    /// A tracked cuboid is kept until another comes this much closer, metres (default
    /// 0.2).
    pub handover_margin_m: f64,
    /// Intervals in which the camera sees nothing.
    pub blackouts: Vec<Blackout>,
    /// Seed of the noise.
    pub seed: u64,
    /// When the camera detects a face: the one detectability model placement and
    /// coverage use ([`Detection`], calibrated against the detector); under a corridor
    /// cuboid whose faces look along the corridor no pose comes.
    pub detection: Detection,
}

impl Default for SimLocalizerConfig {
    fn default() -> Self {
        Self {
            position_sigma_m: 0.05,
            max_position_error_m: 0.15,
            heading_sigma_deg: 2.0,
            max_heading_error_deg: 6.0,
            tracking_range_m: None,
            frame_rate_hz: 15.0,
            latency_s: 0.1,
            handover_margin_m: 0.2,
            blackouts: Vec::new(),
            seed: 1,
            detection: Detection::default(),
        }
    }
}

/// A frame taken but not yet delivered.
#[derive(Clone, Copy, Debug)]
struct Frame {
    ready_s: f64,
    stamp_s: f64,
    estimate: Option<PoseEstimate>,
}

/// The simulated localizer (see the module docs).
#[derive(Debug)]
pub struct SimLocalizer {
    sim: SimContext,
    config: SimLocalizerConfig,
    range_m: f64,
    heading_sigma_rad: f64,
    max_heading_error_rad: f64,
    rng: StdRng,
    last_poll_s: Option<f64>,
    last_frame_s: Option<f64>,
    in_flight: VecDeque<Frame>,
    tracked: Option<u32>,
    status: LocalizerStatus,
}

impl SimLocalizer {
    /// A simulated localizer observing `sim.body` in `sim.world`.
    pub fn new(sim: SimContext, config: SimLocalizerConfig) -> Result<Self, LocalizerError> {
        let range_m = config
            .tracking_range_m
            .unwrap_or_else(|| tracking_range_m(sim.world.markers.marker_length_m));
        let bad = |reason: &str| {
            Err(LocalizerError::InvalidConfig {
                reason: reason.to_owned(),
            })
        };
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if !(config.frame_rate_hz.is_finite() && config.frame_rate_hz > 0.0) {
            return bad("frame_rate_hz must be a positive number");
        }
        if !non_negative(range_m) {
            return bad("the tracking range must be zero or more metres");
        }
        if ![
            config.position_sigma_m,
            config.max_position_error_m,
            config.heading_sigma_deg,
            config.max_heading_error_deg,
            config.latency_s,
            config.handover_margin_m,
        ]
        .into_iter()
        .all(non_negative)
        {
            return bad("noise, latency and hand-over margin must be zero or more");
        }
        if let Err(reason) = config.detection.validate() {
            return bad(&format!("[detection] {reason}"));
        }
        Ok(Self {
            rng: StdRng::seed_from_u64(config.seed),
            range_m,
            heading_sigma_rad: config.heading_sigma_deg.to_radians(),
            max_heading_error_rad: config.max_heading_error_deg.to_radians(),
            sim,
            config,
            last_poll_s: None,
            last_frame_s: None,
            in_flight: VecDeque::new(),
            tracked: None,
            status: LocalizerStatus::Starting,
        })
    }

    /// The tracking range in use, metres.
    pub fn range_m(&self) -> f64 {
        self.range_m
    }

    /// The settings.
    pub fn config(&self) -> &SimLocalizerConfig {
        &self.config
    }

    /// A Gaussian sample with standard deviation `sigma`, redrawn until its magnitude is
    /// at most `max` (after 64 draws the last one is clamped).
    fn truncated(&mut self, sigma: f64, max: f64) -> f64 {
        let mut v = 0.0;
        for _ in 0..64 {
            v = sigma * self.rng.sample::<f64, _>(StandardNormal);
            if v.abs() <= max {
                return v;
            }
        }
        v.clamp(-max, max)
    }

    /// A 2D Gaussian error vector with standard deviation `sigma` per axis, redrawn
    /// until its length is at most `max` (after 64 draws the last one is shortened).
    fn truncated_2d(&mut self, sigma: f64, max: f64) -> (f64, f64) {
        let mut v = (0.0, 0.0);
        for _ in 0..64 {
            v = (
                sigma * self.rng.sample::<f64, _>(StandardNormal),
                sigma * self.rng.sample::<f64, _>(StandardNormal),
            );
            if v.0.hypot(v.1) <= max {
                return v;
            }
        }
        let len = v.0.hypot(v.1);
        (v.0 * max / len, v.1 * max / len)
    }

    /// Picks the cuboid to measure from, with hand-over hysteresis.
    fn pick_marker(&mut self, from: nalgebra::Point2<f64>) -> Option<(u32, f64)> {
        let det = &self.config.detection;
        let world = &self.sim.world;
        let nearest = world.nearest_detectable(from, self.range_m, det)?;
        let kept = self
            .tracked
            .and_then(|id| Some((id, world.detectable_distance(from, id, self.range_m, det)?)));
        let chosen = match kept {
            Some(k) if nearest.1 > k.1 - self.config.handover_margin_m => k,
            _ => nearest,
        };
        self.tracked = Some(chosen.0);
        Some(chosen)
    }

    /// Takes a frame at `t_s`.
    fn capture(&mut self, t_s: f64) -> Frame {
        let truth = self.sim.body.true_pose();
        let p = position(&truth);
        let blacked_out = self.config.blackouts.iter().any(|b| b.contains(t_s));
        let marker = if blacked_out {
            None
        } else {
            self.pick_marker(p)
        };
        if marker.is_none() {
            self.tracked = None;
        }
        let estimate = marker.map(|(id, dist_m)| {
            let (dx, dy) = self.truncated_2d(
                self.config.position_sigma_m,
                self.config.max_position_error_m,
            );
            let dtheta = self.truncated(self.heading_sigma_rad, self.max_heading_error_rad);
            let quality = if self.range_m > 0.0 {
                (1.0 - 0.8 * dist_m / self.range_m).clamp(0.2, 1.0)
            } else {
                1.0
            };
            PoseEstimate {
                world_from_base: pose2(p.x + dx, p.y + dy, heading(&truth) + dtheta),
                stamp_s: t_s,
                quality: quality as f32,
                marker_id: Some(id),
            }
        });
        Frame {
            ready_s: t_s + self.config.latency_s,
            stamp_s: t_s,
            estimate,
        }
    }
}

impl Localizer for SimLocalizer {
    fn name(&self) -> &str {
        "sim"
    }

    fn poll(&mut self, now_s: f64) -> Result<Option<PoseEstimate>, LocalizerError> {
        let last_s = self.last_poll_s.unwrap_or(f64::NEG_INFINITY);
        if !now_s.is_finite() || now_s < last_s {
            return Err(LocalizerError::TimeWentBackwards { now_s, last_s });
        }
        self.last_poll_s = Some(now_s);
        let period_s = 1.0 / self.config.frame_rate_hz;
        let due = self
            .last_frame_s
            .is_none_or(|t| now_s - t >= period_s - 1e-9);
        if due {
            self.last_frame_s = Some(now_s);
            let frame = self.capture(now_s);
            self.in_flight.push_back(frame);
        }
        let mut newest = None;
        while let Some(f) = self.in_flight.front() {
            if f.ready_s > now_s + 1e-9 {
                break;
            }
            newest = self.in_flight.pop_front();
        }
        let Some(frame) = newest else {
            return Ok(None);
        };
        self.status = match (frame.estimate, self.status) {
            (Some(e), _) => LocalizerStatus::Tracking {
                marker_id: e.marker_id.unwrap_or_default(),
            },
            (None, s @ LocalizerStatus::Searching { .. }) => s,
            (None, _) => LocalizerStatus::Searching {
                since_s: frame.stamp_s,
            },
        };
        Ok(frame.estimate)
    }

    fn status(&self) -> LocalizerStatus {
        self.status
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::localizer::conformance::localizer_conformance;
    use crate::sim::SimWorld;
    use crate::sim::{Body, SharedBody, SimContext, Walker, WalkerCommand, WalkerConfig};
    use nalgebra::Point3;
    use std::sync::Arc;
    use waymark_maps::angle;
    use waymark_maps::grid::{FREE, OCCUPIED, OccupancyGrid};
    use waymark_maps::markers::{Cuboid, Face, MarkerDb};
    use waymark_maps::pose::Pose2;

    fn at(pose: Pose2, config: SimLocalizerConfig) -> (SimLocalizer, SharedBody) {
        let ctx = SimContext::demo();
        ctx.body.set(Body { pose, stamp_s: 0.0 });
        let body = ctx.body.clone();
        (SimLocalizer::new(ctx, config).unwrap(), body)
    }

    #[test]
    fn sim_localizer_conformance_standing() {
        let (mut l, _) = at(crate::sim::start_pose(), SimLocalizerConfig::default());
        let seen = localizer_conformance(&mut l, 0.0, 10.0, 0.01, |_| {});
        // At most 15 frames per second (polled every 10 ms, a frame every 70 ms) for
        // 10 s, the last 0.1 s still in flight.
        assert!(
            (138..=151).contains(&seen.estimates.len()),
            "{}",
            seen.estimates.len()
        );
        let gaps: Vec<f64> = seen
            .estimates
            .windows(2)
            .map(|w| w[1].1.stamp_s - w[0].1.stamp_s)
            .collect();
        assert!(gaps.iter().all(|&g| g >= 1.0 / 15.0 - 1e-9), "too fast");
        for (now, e) in &seen.estimates {
            assert!(
                (now - e.stamp_s - 0.1).abs() < 0.011,
                "latency {}",
                now - e.stamp_s
            );
        }
    }

    #[test]
    fn sim_localizer_conformance_walking() {
        let ctx = SimContext::demo();
        let mut walker = Walker::new(ctx.world.clone(), ctx.body.clone(), WalkerConfig::default());
        walker.command(WalkerCommand::Walk, 0.0);
        let mut l = SimLocalizer::new(ctx.clone(), SimLocalizerConfig::default()).unwrap();
        let mut prev = 0.0;
        let seen = localizer_conformance(&mut l, 0.0, 20.0, 0.02, |t| {
            walker.step(t - prev, t);
            prev = t;
        });
        // Along the corridor the marker hands over from cuboid to cuboid.
        let mut ids: Vec<u32> = seen
            .estimates
            .iter()
            .filter_map(|e| e.1.marker_id)
            .collect();
        ids.dedup();
        assert!(ids.len() >= 3, "{ids:?}");
        // Walking east, the wearer passes under each cuboid, whose faces turn edge-on: the
        // pose comes from the one behind or the one ahead, whichever is nearer with a
        // face turned towards the camera, so the ids advance with steps back.
        assert!(ids.windows(2).all(|w| w[0].abs_diff(w[1]) <= 2), "{ids:?}");
        assert!(ids.last() > ids.first().map(|f| f + 2).as_ref(), "{ids:?}");
    }

    #[test]
    fn noise_follows_the_paper() {
        let truth = crate::sim::start_pose();
        let (mut l, _) = at(truth, SimLocalizerConfig::default());
        let (mut sx, mut sy, mut ax, mut ay, mut max, mut max_h) =
            (0.0, 0.0, 0.0, 0.0, 0.0f64, 0.0f64);
        let mut n = 0.0;
        for i in 0..30_000 {
            let Some(e) = l.poll(i as f64 / 15.0).unwrap() else {
                continue;
            };
            let d = position(&e.world_from_base) - position(&truth);
            sx += d.x;
            sy += d.y;
            ax += d.x.abs();
            ay += d.y.abs();
            max = max.max(d.norm());
            max_h =
                max_h.max(angle::difference(heading(&e.world_from_base), heading(&truth)).abs());
            n += 1.0;
        }
        assert!(n > 29_000.0);
        assert!((sx / n).abs() < 0.005 && (sy / n).abs() < 0.005, "biased");
        assert!(
            ax / n < 0.05 && ay / n < 0.05,
            "mean error {} {}",
            ax / n,
            ay / n
        );
        assert!(ax / n > 0.03, "noise too small: {}", ax / n);
        assert!(max <= 0.15 + 1e-12 && max > 0.12, "max error {max}");
        assert!(max_h <= 6f64.to_radians() + 1e-12 && max_h > 4f64.to_radians());
    }

    #[test]
    fn none_out_of_range_or_behind_a_wall() {
        let config = SimLocalizerConfig {
            latency_s: 0.0,
            ..SimLocalizerConfig::default()
        };
        // A cuboid 3 m away, in range but behind a wall; then in front of it.
        let mut grid = OccupancyGrid::new(100, 40, 0.1, [0.0, 0.0], FREE);
        for y in 0..40 {
            grid.set((50, y), OCCUPIED);
        }
        let markers = MarkerDb {
            id_reuse_separation_m: None,
            dictionary: "DICT_4X4_50".into(),
            marker_length_m: 0.2,
            cuboids: vec![Cuboid {
                id: 9,
                position: Point3::new(7.0, 2.0, 2.5),
                half_depth_m: 0.1,
                faces: vec![Face {
                    aruco_id: 0,
                    normal_yaw_rad: std::f64::consts::PI,
                }],
            }],
        };
        let turned_away = {
            let mut m = markers.clone();
            m.cuboids[0].faces[0].normal_yaw_rad = 0.0;
            m
        };
        let ctx = SimContext {
            world: Arc::new(SimWorld::new(grid.clone(), markers)),
            body: SharedBody::new(pose2(4.0, 2.0, 0.0), 0.0),
        };
        let mut l = SimLocalizer::new(ctx.clone(), config.clone()).unwrap();
        assert_eq!(l.poll(0.0).unwrap(), None);
        assert!(matches!(l.status(), LocalizerStatus::Searching { since_s } if since_s == 0.0));
        ctx.body.set(Body {
            pose: pose2(6.0, 2.0, 0.0),
            stamp_s: 1.0,
        });
        let e = l.poll(1.0).unwrap().unwrap();
        assert_eq!(e.marker_id, Some(9));
        assert_eq!(l.status(), LocalizerStatus::Tracking { marker_id: 9 });
        // The same cuboid with its face turned away: in range, in sight, not detected.
        let ctx = SimContext {
            world: Arc::new(SimWorld::new(grid, turned_away)),
            body: SharedBody::new(pose2(6.0, 2.0, 0.0), 0.0),
        };
        let mut l = SimLocalizer::new(ctx, config.clone()).unwrap();
        assert_eq!(l.poll(0.0).unwrap(), None);
        // In the corridor with a range too short for any cuboid.
        let demo = SimContext::demo();
        let x = |id| demo.world.markers.cuboid(id).unwrap().position.x;
        let (mid, half) = ((x(1) + x(2)) / 2.0, (x(2) - x(1)) / 2.0);
        let (mut l, _) = at(
            pose2(mid, 1.075, 0.0),
            SimLocalizerConfig {
                tracking_range_m: Some(half - 0.1),
                ..config.clone()
            },
        );
        assert_eq!(l.poll(0.0).unwrap(), None);
        // The same place with the default 4.25 m sees a cuboid half the spacing away.
        let (mut l, _) = at(pose2(mid, 1.075, 0.0), config.clone());
        let e = l.poll(0.0).unwrap().unwrap();
        assert!(matches!(e.marker_id, Some(1 | 2)));
        assert!((e.quality - (1.0 - 0.8 * half / 4.25) as f32).abs() < 1e-6);
    }

    #[test]
    fn blackout_makes_the_pose_vanish_and_return() {
        let config = SimLocalizerConfig {
            blackouts: vec![Blackout {
                start_s: 2.0,
                end_s: 3.0,
            }],
            ..SimLocalizerConfig::default()
        };
        let (mut l, _) = at(crate::sim::start_pose(), config);
        let mut got = Vec::new();
        for i in 0..=600 {
            let t = i as f64 * 0.01;
            got.push((t, l.poll(t).unwrap(), l.status()));
        }
        let stamps: Vec<f64> = got.iter().filter_map(|g| g.1.map(|e| e.stamp_s)).collect();
        assert!(stamps.iter().all(|&s| !(2.0..3.0).contains(&s)));
        assert!(stamps.iter().any(|&s| s < 2.0) && stamps.iter().any(|&s| s >= 3.0));
        let lost_at = got
            .iter()
            .find(|g| matches!(g.2, LocalizerStatus::Searching { .. }))
            .unwrap();
        assert!((2.1..2.2).contains(&lost_at.0), "lost at {}", lost_at.0);
        assert!(
            matches!(got[250].2, LocalizerStatus::Searching { since_s } if (2.0..2.07).contains(&since_s))
        );
        assert!(matches!(got[600].2, LocalizerStatus::Tracking { .. }));
    }

    #[test]
    fn hands_over_only_when_another_is_20_cm_closer() {
        let ctx = SimContext::demo();
        // The hysteresis alone, with every face in range seen (the paper's model).
        let config = SimLocalizerConfig {
            latency_s: 0.0,
            detection: Detection::paper(),
            ..SimLocalizerConfig::default()
        };
        let body = ctx.body.clone();
        let x = |id| ctx.world.markers.cuboid(id).unwrap().position.x;
        let mid = (x(1) + x(2)) / 2.0;
        let mut l = SimLocalizer::new(ctx, config).unwrap();
        // Between cuboid 1 and 2, around their midpoint.
        let mut t = 0.0;
        let mut id_at = |dx: f64| {
            let x = mid + dx;
            body.set(Body {
                pose: pose2(x, 1.075, 0.0),
                stamp_s: t,
            });
            let e = l.poll(t).unwrap().unwrap();
            t += 0.1;
            e.marker_id.unwrap()
        };
        assert_eq!(id_at(-0.575), 1);
        assert_eq!(id_at(0.025), 1);
        assert_eq!(id_at(0.075), 1);
        assert_eq!(id_at(0.125), 2);
        assert_eq!(id_at(-0.075), 2);
        assert_eq!(id_at(-0.085), 2);
        assert_eq!(id_at(-0.175), 1);
    }

    #[test]
    fn deterministic_for_a_seed() {
        let run = |seed| {
            let (mut l, _) = at(
                crate::sim::start_pose(),
                SimLocalizerConfig {
                    seed,
                    ..SimLocalizerConfig::default()
                },
            );
            (0..100)
                .filter_map(|i| l.poll(f64::from(i) * 0.1).unwrap())
                .collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }

    #[test]
    fn is_object_safe_and_send() {
        let ctx = SimContext::demo();
        let boxed: Box<dyn Localizer> =
            Box::new(SimLocalizer::new(ctx, SimLocalizerConfig::default()).unwrap());
        let handle = std::thread::Builder::new()
            .name("localizer-send-test".into())
            .spawn(move || {
                let mut l = boxed;
                l.poll(0.0).map(|_| ())
            })
            .unwrap();
        handle.join().unwrap().unwrap();
    }

    #[test]
    fn rejects_bad_config() {
        for config in [
            SimLocalizerConfig {
                frame_rate_hz: 0.0,
                ..SimLocalizerConfig::default()
            },
            SimLocalizerConfig {
                latency_s: -1.0,
                ..SimLocalizerConfig::default()
            },
        ] {
            assert!(matches!(
                SimLocalizer::new(SimContext::demo(), config),
                Err(LocalizerError::InvalidConfig { .. })
            ));
        }
    }
}
