//! Pure pursuit: the path follower of the paper's robot check (a robot driven along a
//! planned route on the marker poses, its cross-track error measured).
//!
//! Each step the follower finds how far along the route the robot is (its projection on
//! the polyline, searched only a little behind and ahead of the previous one, so that a
//! route that passes near itself is not skipped), takes the point one look-ahead further
//! along, and steers on the arc through it: curvature `κ = 2 sin α / d`, with `α` the
//! bearing of that point from the robot's heading and `d` its distance. A point more than
//! `turn_in_place_deg` (20°) off the heading is turned to on the spot.
//!
//! Corners: the look-ahead point never passes a bend sharper than `corner_deg` (30°) that
//! the robot has not reached, so the robot drives into the corner instead of cutting it
//! on an arc (a 1 m look-ahead cuts a right angle by about half a metre, which in a
//! corridor is the wall), turns there on the spot, and goes on. Speed falls linearly over
//! the last `slow_down_m` before a corner and the end, and the follower is done within
//! `goal_tolerance_m` of the end.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::angle;
use crate::pose::{Pose2, heading, position};
use crate::route::Route;

/// Settings of the follower.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PursuitConfig {
    /// Look-ahead along the route, metres (the paper's 1 m).
    pub lookahead_m: f64,
    /// Cruising speed, m/s.
    pub speed_m_s: f64,
    /// The largest turn rate asked for, rad/s.
    pub max_turn_rate_rad_s: f64,
    /// The speed falls linearly over this last stretch, metres.
    pub slow_down_m: f64,
    /// Done within this distance of the route's end (and a corner counts as reached),
    /// metres.
    pub goal_tolerance_m: f64,
    /// A bend of the route sharper than this is driven into and turned on the spot,
    /// degrees.
    pub corner_deg: f64,
    /// A look-ahead point farther off the heading than this is turned to on the spot,
    /// degrees (an arc from a larger heading error swings wide).
    pub turn_in_place_deg: f64,
}

impl Default for PursuitConfig {
    fn default() -> Self {
        Self {
            lookahead_m: 1.0,
            speed_m_s: 0.4,
            max_turn_rate_rad_s: 1.2,
            slow_down_m: 0.8,
            goal_tolerance_m: 0.1,
            corner_deg: 30.0,
            turn_in_place_deg: 20.0,
        }
    }
}

/// What to drive: forward speed and turn rate (counter-clockwise positive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Steer {
    /// Forward speed, m/s (never negative).
    pub v_m_s: f64,
    /// Turn rate, rad/s.
    pub omega_rad_s: f64,
    /// True once the end of the route is reached (then both are zero).
    pub done: bool,
}

/// A pure pursuit follower of one route.
#[derive(Clone, Debug)]
pub struct PurePursuit {
    points: Vec<Point2<f64>>,
    /// Distance along the route at each point.
    along_m: Vec<f64>,
    progress_m: f64,
    /// Distance along the route of every bend sharper than `corner_deg`.
    corners_m: Vec<f64>,
    config: PursuitConfig,
}

impl PurePursuit {
    /// A follower of `route` (at least one waypoint; a single point is reached by turning
    /// to it and driving there).
    pub fn new(route: &Route, config: PursuitConfig) -> Self {
        let mut points: Vec<Point2<f64>> = Vec::with_capacity(route.waypoints.len());
        for &p in &route.waypoints {
            if points
                .last()
                .is_none_or(|q: &Point2<f64>| (p - q).norm() > 1e-9)
            {
                points.push(p);
            }
        }
        let mut along_m = Vec::with_capacity(points.len());
        let mut s = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                s += (p - points[i - 1]).norm();
            }
            along_m.push(s);
        }
        let corners_m = (1..points.len().saturating_sub(1))
            .filter(|&i| {
                let (a, b, c) = (points[i - 1], points[i], points[i + 1]);
                let bend =
                    angle::difference((c - b).y.atan2((c - b).x), (b - a).y.atan2((b - a).x));
                bend.abs() > config.corner_deg.to_radians()
            })
            .map(|i| along_m[i])
            .collect();
        Self {
            points,
            along_m,
            progress_m: 0.0,
            corners_m,
            config,
        }
    }

    /// The route's length, metres.
    pub fn length_m(&self) -> f64 {
        self.along_m.last().copied().unwrap_or(0.0)
    }

    /// How far along the route the robot was last found, metres.
    pub fn progress_m(&self) -> f64 {
        self.progress_m
    }

    /// The point `s` metres along the route (clamped to its ends).
    pub fn point_at(&self, s: f64) -> Point2<f64> {
        let Some(&first) = self.points.first() else {
            return Point2::origin();
        };
        if s <= 0.0 || self.points.len() == 1 {
            return first;
        }
        for i in 1..self.points.len() {
            if s <= self.along_m[i] {
                let (a, b) = (self.points[i - 1], self.points[i]);
                let len = self.along_m[i] - self.along_m[i - 1];
                return a + (b - a) * ((s - self.along_m[i - 1]) / len);
            }
        }
        self.points[self.points.len() - 1]
    }

    /// The distance along the route of the point nearest `p` within `[from, to]` metres.
    fn project(&self, p: Point2<f64>, from: f64, to: f64) -> f64 {
        let mut best = (f64::INFINITY, from);
        for i in 1..self.points.len() {
            let (s0, s1) = (self.along_m[i - 1], self.along_m[i]);
            if s1 < from || s0 > to {
                continue;
            }
            let (a, b) = (self.points[i - 1], self.points[i]);
            let ab = b - a;
            let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
            let s = (s0 + t * (s1 - s0)).clamp(from, to);
            let d = (self.point_at(s) - p).norm();
            if d < best.0 {
                best = (d, s);
            }
        }
        best.1
    }

    /// The command for the robot at `pose`.
    pub fn step(&mut self, pose: &Pose2) -> Steer {
        let c = self.config;
        let p = position(pose);
        let length = self.length_m();
        let window = c.lookahead_m.max(0.5);
        let s = self.project(
            p,
            (self.progress_m - 0.5 * window).max(0.0),
            (self.progress_m + 2.0 * window).min(length),
        );
        self.progress_m = self.progress_m.max(s);
        let end = self.point_at(length);
        let to_end = (end - p).norm();
        let remaining = (length - self.progress_m).max(0.0);
        // At the end, or past it along the route and still close (a robot that overshot
        // by a little is not turned round for it).
        if to_end <= c.goal_tolerance_m
            || (remaining <= c.goal_tolerance_m && to_end <= 2.0 * c.goal_tolerance_m)
        {
            return Steer {
                v_m_s: 0.0,
                omega_rad_s: 0.0,
                done: true,
            };
        }
        // The next corner not yet reached bounds the look-ahead.
        let corner = self
            .corners_m
            .iter()
            .copied()
            .find(|&k| k > self.progress_m + c.goal_tolerance_m);
        let ahead = match corner {
            Some(k) => (self.progress_m + c.lookahead_m).min(k),
            None => self.progress_m + c.lookahead_m,
        };
        let target = self.point_at(ahead);
        let d = target - p;
        let dist = d.norm().max(1e-6);
        let alpha = angle::difference(d.y.atan2(d.x), heading(pose));
        if alpha.abs() > c.turn_in_place_deg.to_radians() && dist > c.goal_tolerance_m {
            return Steer {
                v_m_s: 0.0,
                omega_rad_s: c.max_turn_rate_rad_s.copysign(alpha),
                done: false,
            };
        }
        let to_stop = match corner {
            Some(k) => (k - self.progress_m).min(remaining),
            None => remaining,
        };
        let slow = (to_stop.min(to_end) / c.slow_down_m).clamp(0.25, 1.0);
        let mut v = c.speed_m_s * slow;
        let kappa = 2.0 * alpha.sin() / dist;
        let mut omega = v * kappa;
        if omega.abs() > c.max_turn_rate_rad_s {
            // Keep the arc: slow down rather than turn wider.
            v *= c.max_turn_rate_rad_s / omega.abs();
            omega = c.max_turn_rate_rad_s.copysign(omega);
        }
        Steer {
            v_m_s: v,
            omega_rad_s: omega,
            done: false,
        }
    }
}

/// The distance from `p` to the polyline `points` (the cross-track error of a follower).
pub fn distance_to_polyline(p: Point2<f64>, points: &[Point2<f64>]) -> f64 {
    match points {
        [] => f64::INFINITY,
        [a] => (p - a).norm(),
        _ => points
            .windows(2)
            .map(|w| crate::guidance::distance_to_segment(p, w[0], w[1]))
            .fold(f64::INFINITY, f64::min),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::pose2;

    /// Drives an ideal unicycle with the follower at 50 Hz; returns (done, max and RMS
    /// cross-track error).
    fn drive(route: &Route, start: Pose2) -> (bool, f64, f64) {
        let mut f = PurePursuit::new(route, PursuitConfig::default());
        let mut pose = start;
        let (mut max, mut sq, mut n) = (0.0f64, 0.0, 0);
        for _ in 0..20_000 {
            let s = f.step(&pose);
            if s.done {
                return (true, max, (sq / f64::from(n.max(1))).sqrt());
            }
            let dt = 0.02;
            let th = heading(&pose) + s.omega_rad_s * dt;
            let p = position(&pose);
            pose = pose2(
                p.x + s.v_m_s * dt * th.cos(),
                p.y + s.v_m_s * dt * th.sin(),
                th,
            );
            let e = distance_to_polyline(position(&pose), &route.waypoints);
            max = max.max(e);
            sq += e * e;
            n += 1;
        }
        (false, max, (sq / f64::from(n.max(1))).sqrt())
    }

    #[test]
    fn a_straight_route_is_followed_on_the_line_and_ends_at_its_end() {
        let route = Route::through(vec![Point2::new(0.0, 0.0), Point2::new(10.0, 0.0)]);
        let (done, max, rms) = drive(&route, pose2(0.0, 0.3, 0.0));
        assert!(done);
        // Starting 30 cm off, the arc joins the line within a metre or two.
        assert!(max <= 0.31, "{max}");
        assert!(rms < 0.1, "{rms}");
    }

    #[test]
    fn a_corner_is_driven_into_not_cut_and_a_robot_facing_away_turns_first() {
        let route = Route::through(vec![
            Point2::new(0.0, 0.0),
            Point2::new(6.0, 0.0),
            Point2::new(6.0, 6.0),
        ]);
        let (done, max, rms) = drive(&route, pose2(0.0, 0.0, std::f64::consts::PI));
        println!("corner: max {max:.3} m, RMS {rms:.3} m");
        assert!(done);
        // Driven into and turned on the spot within the goal tolerance (0.1 m) of it: the
        // corner is not cut.
        assert!(max < 0.15, "corner cut by {max}");
        assert!(rms < 0.05, "{rms}");
    }

    #[test]
    fn progress_never_jumps_to_a_later_part_of_the_route_that_passes_close() {
        // A U: the way back passes 1 m from the way out.
        let route = Route::through(vec![
            Point2::new(0.0, 0.0),
            Point2::new(8.0, 0.0),
            Point2::new(8.0, 1.0),
            Point2::new(0.0, 1.0),
        ]);
        let mut f = PurePursuit::new(&route, PursuitConfig::default());
        f.step(&pose2(2.0, 0.6, 0.0));
        assert!(f.progress_m() < 3.0, "{}", f.progress_m());
        let (done, _, _) = drive(&route, pose2(0.0, 0.0, 0.0));
        assert!(done);
    }
}
