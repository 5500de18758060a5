//! Guidance: from a route and the current pose, the next instruction as numbers.
//!
//! Per waypoint the paper rotates by δθ1, goes straight δtrans, and rotates by δθ2 (its
//! equations, with `atan2` and angle normalisation instead of `atan`). [`leg`] computes the
//! three numbers; [`Guide`] follows a route and says what to do now: rotate, go straight
//! or arrive. A heading band with hysteresis keeps the instruction steady: a walker who
//! is turning is told to keep turning until within [`GuidanceConfig::turn_done_rad`] of
//! the target, and one who is walking is told to turn again only when off by more than
//! [`GuidanceConfig::heading_tolerance_rad`]. No words here: `waymark-voice` phrases them.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::angle;
use crate::pose::{Pose2, heading, position};
use crate::route::Route;

/// One instruction for the wearer (numbers only).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Instruction {
    /// Rotate in place by this angle: positive is counter-clockwise (left).
    Rotate {
        /// Signed angle, radians, in `(-π, π]`.
        angle_rad: f64,
    },
    /// Walk straight ahead this far to the next waypoint.
    Straight {
        /// Distance, metres.
        distance_m: f64,
    },
    /// The goal is reached.
    Arrive,
}

/// The paper's three numbers for reaching one waypoint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leg {
    /// First rotation, onto the line to the waypoint (radians, left positive).
    pub dtheta1_rad: f64,
    /// Distance to the waypoint, metres.
    pub dtrans_m: f64,
    /// Rotation at the waypoint to the desired heading there (0 when none is given).
    pub dtheta2_rad: f64,
}

/// The leg from a pose to a waypoint, optionally with the heading wanted there.
pub fn leg(from: &Pose2, to: Point2<f64>, heading_at_to_rad: Option<f64>) -> Leg {
    let p = position(from);
    let d = to - p;
    let dtrans_m = d.norm();
    let bearing = if dtrans_m > 1e-9 {
        d.y.atan2(d.x)
    } else {
        heading(from)
    };
    let dtheta1_rad = angle::difference(bearing, heading(from));
    let dtheta2_rad = heading_at_to_rad.map_or(0.0, |h| angle::difference(h, bearing));
    Leg {
        dtheta1_rad,
        dtrans_m,
        dtheta2_rad,
    }
}

/// Tolerances of guidance. Angles in radians, distances in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuidanceConfig {
    /// While walking, a heading error above this asks for a new rotation.
    pub heading_tolerance_rad: f64,
    /// While rotating, the rotation is done once the error is below this.
    pub turn_done_rad: f64,
    /// A waypoint counts as reached within this distance.
    pub waypoint_radius_m: f64,
    /// The goal counts as reached within this distance.
    pub arrival_radius_m: f64,
    /// Farther than this from the route counts as off route.
    pub off_route_m: f64,
    /// The heading to hold while walking points at the route this far ahead of the
    /// wearer's projection onto it (never past the next waypoint), as a pure-pursuit
    /// controller does (the paper's robot uses 1 m). A wearer who drifts sideways is thus
    /// turned back onto the route line long before a wall, instead of aiming only at the
    /// far waypoint. Zero aims at the waypoint itself.
    pub lookahead_m: f64,
    /// A person keeps turning for a moment after hearing "Stop." (the time to say it
    /// plus their reaction). While a turn is in progress the guide measures the turning
    /// rate and says stop early by `rate × stop_anticipation_s`, so the wearer ends up
    /// on the target heading instead of overshooting it. Zero disables anticipation.
    pub stop_anticipation_s: f64,
}

impl Default for GuidanceConfig {
    fn default() -> Self {
        Self {
            heading_tolerance_rad: 25f64.to_radians(),
            turn_done_rad: 10f64.to_radians(),
            waypoint_radius_m: 0.5,
            arrival_radius_m: 0.6,
            off_route_m: 1.0,
            lookahead_m: 1.5,
            stop_anticipation_s: 0.5,
        }
    }
}

/// Follows a route: which waypoint is next, and what to do now.
#[derive(Clone, Debug)]
pub struct Guide {
    route: Route,
    config: GuidanceConfig,
    /// Index of the waypoint being walked to (the start is index 0 and already reached).
    next: usize,
    rotating: bool,
    arrived: bool,
    turn: Option<TurnTrack>,
}

/// How a turn in progress has gone so far, to measure the wearer's turning rate.
#[derive(Clone, Copy, Debug)]
struct TurnTrack {
    start_s: f64,
    last_s: f64,
    last_heading_rad: f64,
    turned_rad: f64,
}

impl TurnTrack {
    /// The average turning rate, once the turn has lasted long enough to measure it
    /// through the pose noise (rad/s, left positive).
    fn rate_rad_s(&self) -> Option<f64> {
        let span = self.last_s - self.start_s;
        (span >= 0.5).then(|| self.turned_rad / span)
    }
}

impl Guide {
    /// Starts guidance along a route.
    pub fn new(route: Route, config: GuidanceConfig) -> Self {
        let next = usize::from(route.waypoints.len() > 1);
        Self {
            route,
            config,
            next,
            rotating: false,
            arrived: false,
            turn: None,
        }
    }

    /// The route being followed.
    pub fn route(&self) -> &Route {
        &self.route
    }

    /// The configuration.
    pub fn config(&self) -> &GuidanceConfig {
        &self.config
    }

    /// Index of the waypoint being walked to.
    pub fn next_index(&self) -> usize {
        self.next
    }

    /// True once [`Instruction::Arrive`] was returned.
    pub fn arrived(&self) -> bool {
        self.arrived
    }

    /// True when the last instruction was a rotation still in progress.
    pub fn rotating(&self) -> bool {
        self.rotating
    }

    /// The instruction for the current pose. Advances past reached waypoints. Without
    /// timestamps the turning rate is unknown and stops are not anticipated; prefer
    /// [`Guide::update_at`].
    pub fn update(&mut self, pose: &Pose2) -> Instruction {
        self.update_inner(pose, None)
    }

    /// The instruction for a pose measured at `stamp_s` (seconds). Consecutive stamps
    /// let the guide measure how fast the wearer turns and anticipate "Stop."
    pub fn update_at(&mut self, pose: &Pose2, stamp_s: f64) -> Instruction {
        self.update_inner(pose, Some(stamp_s))
    }

    fn update_inner(&mut self, pose: &Pose2, stamp_s: Option<f64>) -> Instruction {
        let wps = &self.route.waypoints;
        if self.arrived || wps.is_empty() {
            self.arrived = true;
            return Instruction::Arrive;
        }
        let p = position(pose);
        let last = wps.len() - 1;
        if (wps[last] - p).norm() <= self.config.arrival_radius_m {
            self.arrived = true;
            self.rotating = false;
            return Instruction::Arrive;
        }
        // Advance past waypoints that are reached or already passed (projection beyond them).
        while self.next < last {
            let target = wps[self.next];
            let reached = (target - p).norm() <= self.config.waypoint_radius_m;
            let prev = wps[self.next - 1];
            let seg = target - prev;
            let passed = seg.norm() > 1e-9 && (p - prev).dot(&seg) / seg.norm_squared() > 1.0 && {
                // Only count "passed" when close to the following segment, so that a
                // wearer who strays is not skipped ahead.
                distance_to_segment(p, target, wps[self.next + 1]) <= self.config.off_route_m
            };
            if reached || passed {
                self.next += 1;
                self.rotating = true; // a new leg starts with its first rotation
            } else {
                break;
            }
        }
        let target = wps[self.next];
        let aim = self.aim_point(p, wps[self.next - 1], target);
        let leg = leg(pose, target, None);
        let aim_err = crate::angle::difference((aim - p).y.atan2((aim - p).x), heading(pose));
        let err = aim_err.abs();
        let h = heading(pose);
        if self.rotating
            && let (Some(t), Some(track)) = (stamp_s, self.turn.as_mut())
            && t > track.last_s
        {
            track.turned_rad += crate::angle::difference(h, track.last_heading_rad);
            track.last_s = t;
            track.last_heading_rad = h;
        }
        let must_turn = if self.rotating {
            // Anticipate the stop when the wearer is turning towards the target.
            let early = self
                .turn
                .and_then(|t| t.rate_rad_s())
                .filter(|rate| rate.signum() == aim_err.signum())
                .map_or(0.0, |rate| {
                    (rate.abs() * self.config.stop_anticipation_s).min(MAX_ANTICIPATION_RAD)
                });
            err > self.config.turn_done_rad + early
        } else {
            err > self.config.heading_tolerance_rad
        };
        if must_turn && (!self.rotating || self.turn.is_none()) {
            self.turn = stamp_s.map(|t| TurnTrack {
                start_s: t,
                last_s: t,
                last_heading_rad: h,
                turned_rad: 0.0,
            });
        }
        if !must_turn {
            self.turn = None;
        }
        self.rotating = must_turn;
        if must_turn {
            Instruction::Rotate { angle_rad: aim_err }
        } else {
            Instruction::Straight {
                distance_m: leg.dtrans_m,
            }
        }
    }

    /// The point to aim at while walking from `prev` to `target`: `lookahead_m` along the
    /// segment beyond the projection of `p`, clamped to the target.
    fn aim_point(&self, p: Point2<f64>, prev: Point2<f64>, target: Point2<f64>) -> Point2<f64> {
        let seg = target - prev;
        let len = seg.norm();
        if self.config.lookahead_m <= 0.0 || len <= 1e-9 {
            return target;
        }
        let along = ((p - prev).dot(&seg) / len).clamp(0.0, len);
        let at = (along + self.config.lookahead_m).min(len);
        if at >= len - 1e-9 {
            return target;
        }
        let aim = prev + seg * (at / len);
        // Close to the target, or when the projection lies behind, aim at the target.
        if (target - p).norm() <= self.config.lookahead_m {
            target
        } else {
            aim
        }
    }

    /// Distance from a point to the rest of the route (from the previous waypoint on), metres.
    pub fn distance_to_route(&self, p: Point2<f64>) -> f64 {
        let wps = &self.route.waypoints;
        match wps.len() {
            0 => f64::INFINITY,
            1 => (wps[0] - p).norm(),
            _ => {
                let from = self.next.saturating_sub(1);
                wps[from..]
                    .windows(2)
                    .map(|w| distance_to_segment(p, w[0], w[1]))
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }

    /// Remaining walking distance from a point along the route, metres.
    pub fn remaining_m(&self, p: Point2<f64>) -> f64 {
        let wps = &self.route.waypoints;
        if wps.is_empty() {
            return 0.0;
        }
        let i = self.next.min(wps.len() - 1);
        (wps[i] - p).norm() + crate::graph::polyline_length(&wps[i..])
    }
}

/// Stops are never anticipated by more than this (radians, 30°).
const MAX_ANTICIPATION_RAD: f64 = std::f64::consts::FRAC_PI_6;

/// Distance from `p` to the segment `a–b`.
pub fn distance_to_segment(p: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> f64 {
    let ab = b - a;
    let l2 = ab.norm_squared();
    if l2 <= 1e-18 {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&ab) / l2).clamp(0.0, 1.0);
    (a + ab * t - p).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose2;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn leg_matches_paper_equations() {
        // From (0,0) facing +x to (0,2): turn left 90°, go 2 m; want heading π there: δθ2 = +90°.
        let l = leg(
            &pose2(0.0, 0.0, 0.0),
            Point2::new(0.0, 2.0),
            Some(std::f64::consts::PI),
        );
        assert!((l.dtheta1_rad - FRAC_PI_2).abs() < 1e-12);
        assert!((l.dtrans_m - 2.0).abs() < 1e-12);
        assert!((l.dtheta2_rad - FRAC_PI_2).abs() < 1e-12);
        // Behind and to the right: the short way round (right, negative).
        let l = leg(&pose2(0.0, 0.0, 0.0), Point2::new(-1.0, -1.0), None);
        assert!((l.dtheta1_rad + 0.75 * std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn guide_turns_walks_and_arrives() {
        let route = Route::through(vec![
            Point2::new(0.0, 0.0),
            Point2::new(5.0, 0.0),
            Point2::new(5.0, 4.0),
        ]);
        let mut g = Guide::new(route, GuidanceConfig::default());
        // Facing +y at the start: rotate right onto +x.
        match g.update(&pose2(0.0, 0.0, FRAC_PI_2)) {
            Instruction::Rotate { angle_rad } => assert!((angle_rad + FRAC_PI_2).abs() < 1e-9),
            other => panic!("expected rotate, got {other:?}"),
        }
        // Within the stop band after turning: go straight 5 m.
        match g.update(&pose2(0.0, 0.0, 0.05)) {
            Instruction::Straight { distance_m } => assert!((distance_m - 5.0).abs() < 1e-3),
            other => panic!("expected straight, got {other:?}"),
        }
        // Small drift while walking stays "straight" (inside the tolerance band).
        assert!(matches!(
            g.update(&pose2(2.0, 0.1, -0.3)),
            Instruction::Straight { .. }
        ));
        // At the corner: waypoint reached, rotate left onto +y.
        assert!(
            matches!(g.update(&pose2(4.8, 0.0, 0.0)), Instruction::Rotate { angle_rad } if angle_rad > 1.0)
        );
        assert_eq!(g.next_index(), 2);
        assert!(matches!(
            g.update(&pose2(5.0, 3.6, FRAC_PI_2)),
            Instruction::Arrive
        ));
        assert!(g.arrived());
    }

    #[test]
    fn stop_is_anticipated_from_the_measured_turn_rate() {
        let route = Route::through(vec![Point2::new(0.0, 0.0), Point2::new(0.0, 10.0)]);
        let cfg = GuidanceConfig {
            lookahead_m: 0.0,
            ..GuidanceConfig::default()
        };
        // Facing east, the target is north: turn left at 45°/s, one pose every 0.1 s.
        let mut g = Guide::new(route.clone(), cfg);
        let rate = 45f64.to_radians();
        let mut stop_at = None;
        for i in 0..40 {
            let t = i as f64 * 0.1;
            let h = rate * t;
            if !matches!(
                g.update_at(&pose2(0.0, 0.0, h), t),
                Instruction::Rotate { .. }
            ) {
                stop_at = Some(h);
                break;
            }
        }
        // Without anticipation "Stop." comes within 10° of the target; with a measured
        // 45°/s and 0.5 s anticipation it comes about 22° earlier.
        let remaining = FRAC_PI_2 - stop_at.unwrap();
        assert!(
            remaining > 25f64.to_radians() && remaining < 36f64.to_radians(),
            "{}",
            remaining.to_degrees()
        );
        // Untimed updates do not anticipate.
        let mut g = Guide::new(route, cfg);
        let mut stop_at = None;
        for i in 0..40 {
            let h = rate * i as f64 * 0.1;
            if !matches!(g.update(&pose2(0.0, 0.0, h)), Instruction::Rotate { .. }) {
                stop_at = Some(h);
                break;
            }
        }
        assert!(FRAC_PI_2 - stop_at.unwrap() < 10f64.to_radians());
    }

    #[test]
    fn distance_to_route_and_remaining() {
        let route = Route::through(vec![Point2::new(0.0, 0.0), Point2::new(10.0, 0.0)]);
        let g = Guide::new(route, GuidanceConfig::default());
        assert!((g.distance_to_route(Point2::new(3.0, 2.0)) - 2.0).abs() < 1e-12);
        assert!((g.remaining_m(Point2::new(3.0, 0.0)) - 7.0).abs() < 1e-12);
    }
}
