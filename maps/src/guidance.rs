//! Guidance: from a route and the current pose, the next instruction as numbers.
//!
//! Per waypoint the paper rotates by δθ1, goes straight δtrans, and rotates by δθ2 (its
//! equations, with `atan2` and angle normalisation instead of `atan`). [`leg`] computes the
//! three numbers; [`Guide`] follows a route and says what to do now: rotate, go straight
//! or arrive. A heading band with hysteresis keeps the instruction steady: a walker who
//! is turning is told to keep turning until within [`GuidanceConfig::turn_done_rad`] of
//! the target, and one who is walking is told to turn again only when off by more than
//! [`GuidanceConfig::heading_tolerance_rad`]. No words here: `waymark-voice` phrases them.
//!
//! **Calm guidance while walking.** A wearer who walks (the dialog says so with
//! [`Guide::set_walking`]) is not stopped for every drift: the guide predicts the
//! cross-track error [`GuidanceConfig::bear_horizon_m`] ahead (about three steps) from
//! the position and heading relative to the route's segment, and only when that would
//! leave the corridor the route keeps to ([`GuidanceConfig::bear_cross_track_m`]) asks
//! for a [`Instruction::Bear`], a correction taken walking, at most once per
//! [`GuidanceConfig::bear_min_interval_s`]. A change of direction of more than
//! [`GuidanceConfig::real_turn_rad`] — a corner of the route, or a heading that went far
//! off — is an [`Instruction::Turn`]: turn by about that angle and walk on; the guide then
//! holds (no new correction) until the turn has settled. [`Guide::upcoming_turn`] tells
//! the next corner ahead, so that it can be announced before it is reached. A standing
//! wearer is turned in place with [`Instruction::Rotate`], as before.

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
    /// While walking: veer by this angle and keep walking (a drift correction).
    Bear {
        /// Signed angle, radians, left positive (below [`GuidanceConfig::real_turn_rad`]).
        angle_rad: f64,
    },
    /// While walking: turn by about this angle (a corner of the route, or a heading too
    /// far off to bear) and walk on.
    Turn {
        /// Signed angle, radians, left positive.
        angle_rad: f64,
    },
}

/// The next corner of the route ahead of a walking wearer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpcomingTurn {
    /// Index of the waypoint where the route turns.
    pub waypoint: usize,
    /// Walking distance to it, metres.
    pub distance_m: f64,
    /// The change of direction there, radians, left positive.
    pub angle_rad: f64,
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
    /// A change of direction above this is a real turn: at a waypoint it is announced
    /// ahead and said at the corner ([`Instruction::Turn`]); a walking wearer's heading
    /// correction above it is a turn too. Below it, corrections are bears.
    pub real_turn_rad: f64,
    /// While walking, the cross-track error is predicted this far ahead (about three
    /// steps), metres.
    pub bear_horizon_m: f64,
    /// A predicted cross-track error above this asks for a bear, metres; less where the
    /// wall on that side of the route ([`Route::sides`], over the next few steps) leaves
    /// less than [`BODY_MARGIN_M`] (half a person's width and a margin) beyond it.
    pub bear_cross_track_m: f64,
    /// Bears come at most once per this many seconds (the wearer needs time to take one).
    pub bear_min_interval_s: f64,
    /// A bear aims to bring the wearer back to the route over about this distance,
    /// metres: longer is gentler (fewer crossings of the line, fewer bears).
    pub bear_return_m: f64,
    /// Calm guidance while walking (bears, corner turns taken walking, turns announced
    /// ahead; see the module docs). Off, a walking wearer is stopped and turned in place
    /// for every heading error above the tolerance, as before.
    pub calm: bool,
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
            real_turn_rad: 40f64.to_radians(),
            bear_horizon_m: 2.0,
            bear_cross_track_m: 0.75,
            bear_min_interval_s: 3.0,
            bear_return_m: 6.0,
            calm: false,
        }
    }
}

/// What a walking wearer keeps between the centre of their body and a wall: half a
/// person's width (0.25 m) and a margin, metres.
pub const BODY_MARGIN_M: f64 = 0.35;

/// Half a person's width, metres: nearer than this to a wall, the body touches it.
pub const BODY_HALF_WIDTH_M: f64 = 0.25;

/// The least cross-track allowance, metres: in an aisle narrower than a person and two
/// margins, bears keep the wearer this near the route line.
const MIN_ALLOWANCE_M: f64 = 0.15;

/// A walking wearer is left alone until this far from where they set off, metres.
const SET_OFF_M: f64 = 0.3;

/// How far a walking wearer goes on after hearing that they have arrived, metres
/// (a reaction time at walking speed).
const ARRIVAL_LEAD_M: f64 = 0.4;

/// Within this walking distance of the goal a turn is made in place, metres.
const FINAL_APPROACH_M: f64 = 2.0;

/// Bears smaller than this are not worth saying (radians, 5°).
const MIN_BEAR_RAD: f64 = 0.087;

/// A passage with a wall nearer than this to the route line (metres; narrower than
/// about 1 m) is narrow: a person who under-turns a walking turn by a tenth touches
/// its wall within a few steps, so a corner into it is turned in place.
const NARROW_SIDE_M: f64 = 0.5;

/// How far beyond the wearer a passage is checked for being narrow, metres.
const NARROW_LOOK_M: f64 = 3.0;

/// Bends of the route closer together than this (metres) make one corner.
const CORNER_MERGE_M: f64 = 1.0;

/// A correction larger than this (radians, 30°) is more than "Bear left." (about 20°)
/// can take: it is said as a turn taken walking.
const MAX_BEAR_RAD: f64 = 0.52;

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
    /// The wearer walks (as the dialog told them), so corrections are taken walking.
    walking: bool,
    /// A turn taken walking that is still in progress.
    hold: Option<TurnHold>,
    /// When the last bear was asked for (or the wearer set off), seconds.
    last_correction_s: Option<f64>,
    /// The segment walked at the last correction: the first one after a bend of the
    /// route is not held back by the spacing (the bend is the route's, not a drift).
    correction_segment: usize,
    /// True until the first walking update after standing: setting off counts as a
    /// correction, so the first bear comes a spacing later.
    starting: bool,
    /// Where the wearer set off: no correction until they have walked [`SET_OFF_M`].
    set_off: Option<Point2<f64>>,
    /// The running mean of the cross-track error and relative heading while walking.
    smooth: Option<Smoothed>,
}

/// A running mean of where a walking wearer is relative to the segment walked.
#[derive(Clone, Copy, Debug)]
struct Smoothed {
    t_s: f64,
    segment: usize,
    cross_m: f64,
    rel_rad: f64,
}

/// Time constant of the running mean of a walking wearer's cross-track error and
/// heading, seconds.
const SMOOTH_TAU_S: f64 = 0.4;

/// A turn taken walking, until it has settled: the heading has been steady for a moment
/// after turning at least half the way, or it never started, or it took too long.
#[derive(Clone, Copy, Debug)]
struct TurnHold {
    /// The segment being walked when the turn was asked for: reaching a corner beyond it
    /// ends the hold (that corner's turn is not to be missed).
    segment: usize,
    smooth_t_s: f64,
    smooth_heading_rad: f64,
    start_s: f64,
    angle_rad: f64,
    turned_rad: f64,
    last_heading_rad: f64,
    steady_since_s: f64,
    steady_heading_rad: f64,
}

impl TurnHold {
    fn new(t: f64, heading_rad: f64, angle_rad: f64, segment: usize) -> Self {
        Self {
            segment,
            smooth_t_s: t,
            smooth_heading_rad: heading_rad,
            start_s: t,
            angle_rad,
            turned_rad: 0.0,
            last_heading_rad: heading_rad,
            steady_since_s: t,
            steady_heading_rad: heading_rad,
        }
    }

    /// Feeds a pose's heading; true once the turn has settled. Steadiness is judged on
    /// a running mean of the heading (time constant [`SMOOTH_TAU_S`]): one pose's heading
    /// is off by a few degrees, which would keep a steady walker "turning".
    fn settled(&mut self, t: f64, heading_rad: f64) -> bool {
        self.turned_rad += crate::angle::difference(heading_rad, self.last_heading_rad);
        self.last_heading_rad = heading_rad;
        let k = 1.0 - (-(t - self.smooth_t_s).max(0.0) / SMOOTH_TAU_S).exp();
        self.smooth_t_s = t;
        self.smooth_heading_rad +=
            k * crate::angle::difference(heading_rad, self.smooth_heading_rad);
        if crate::angle::difference(self.smooth_heading_rad, self.steady_heading_rad).abs()
            > HOLD_STEADY_RAD
        {
            self.steady_since_s = t;
            self.steady_heading_rad = self.smooth_heading_rad;
        }
        let elapsed = t - self.start_s;
        let steady = t - self.steady_since_s >= HOLD_STEADY_S;
        let half_way = self.turned_rad.abs() >= 0.5 * self.angle_rad.abs();
        (steady && (half_way || elapsed >= HOLD_NEVER_STARTED_S))
            || elapsed >= self.angle_rad.abs() / HOLD_MIN_RATE_RAD_S + HOLD_NEVER_STARTED_S
    }
}

/// A heading that moves less than this (5°) in [`HOLD_STEADY_S`] is steady.
const HOLD_STEADY_RAD: f64 = 0.087;
/// Seconds of steady heading that end a turn taken walking.
const HOLD_STEADY_S: f64 = 0.5;
/// A turn that has not started after this long (seconds) is not waited for.
const HOLD_NEVER_STARTED_S: f64 = 2.5;
/// Nobody turns slower than this (20°/s) when asked to turn.
const HOLD_MIN_RATE_RAD_S: f64 = 0.35;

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
            walking: false,
            hold: None,
            last_correction_s: None,
            correction_segment: next,
            smooth: None,
            starting: true,
            set_off: None,
        }
    }

    /// Tells the guide whether the wearer walks (told to go straight, to bear or to turn
    /// at a corner) or stands. A walking wearer's corrections are bears and turns taken
    /// walking; a standing one is turned in place ([`Instruction::Rotate`]).
    pub fn set_walking(&mut self, walking: bool) {
        if !walking {
            self.hold = None;
            self.smooth = None;
            self.last_correction_s = None;
            self.starting = true;
            self.set_off = None;
        }
        self.walking = walking;
    }

    /// True while a turn taken walking ([`Instruction::Turn`]) has not settled.
    pub fn turning_walking(&self) -> bool {
        self.hold.is_some()
    }

    /// True while the guide takes the wearer as walking.
    pub fn walking(&self) -> bool {
        self.walking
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
        // A walking wearer takes a step or so after hearing "You have arrived": said when
        // that step brings them within reach, so that they stop there and not beyond.
        let lead = if self.walking && self.config.calm {
            nalgebra::Vector2::new(heading(pose).cos(), heading(pose).sin()) * ARRIVAL_LEAD_M
        } else {
            nalgebra::Vector2::zeros()
        };
        if (wps[last] - p).norm() <= self.config.arrival_radius_m
            || (wps[last] - (p + lead)).norm() <= self.config.arrival_radius_m
        {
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
        let leg = leg(pose, target, None);
        if self.walking {
            self.rotating = false;
            self.turn = None;
            return self.walking_instruction(pose, stamp_s, leg.dtrans_m);
        }
        let aim = self.aim_point(p, wps[self.next - 1], target);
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

    /// The instruction for a walking wearer: hold while a turn settles; a turn for a
    /// large change of direction; a bear when the predicted cross-track error leaves the
    /// corridor; else straight on.
    fn walking_instruction(
        &mut self,
        pose: &Pose2,
        stamp_s: Option<f64>,
        distance_m: f64,
    ) -> Instruction {
        let straight = Instruction::Straight { distance_m };
        let h = heading(pose);
        if std::mem::take(&mut self.starting) {
            self.last_correction_s = stamp_s;
            self.correction_segment = self.next;
            self.set_off = Some(position(pose));
        }
        // Until the wearer is under way, "Go straight" may still be playing: only a wall
        // ahead is worth cutting it off for.
        let setting_off = self
            .set_off
            .is_some_and(|at| (position(pose) - at).norm() < SET_OFF_M);
        if !setting_off {
            self.set_off = None;
        }
        // Reaching the next corner ends a hold (its turn must not be missed); the bends
        // inside the corner being turned do not.
        let at_new_corner = self.hold.is_some_and(|hold| {
            hold.segment != self.next
                && (hold.segment..self.next).any(|i| i > 0 && self.corner_starts_at(i))
        });
        if let (Some(hold), Some(t)) = (self.hold.as_mut(), stamp_s) {
            if !hold.settled(t, h) && !at_new_corner {
                return straight;
            }
            self.hold = None;
            self.smooth = None;
        }
        let wps = &self.route.waypoints;
        let (prev, target) = (wps[self.next - 1], wps[self.next]);
        let Some((raw_cross_m, raw_rel)) = cross_track(position(pose), h, prev, target) else {
            return straight;
        };
        // One pose is noisy (a few degrees, a few centimetres): decide on a running mean
        // over about `SMOOTH_TAU_S`, restarted on each segment.
        let (cross_m, rel_heading) = match (self.smooth, stamp_s) {
            (Some(sm), Some(t)) if sm.segment == self.next && t >= sm.t_s => {
                let k = 1.0 - (-(t - sm.t_s) / SMOOTH_TAU_S).exp();
                (
                    sm.cross_m + k * (raw_cross_m - sm.cross_m),
                    sm.rel_rad + k * crate::angle::difference(raw_rel, sm.rel_rad),
                )
            }
            _ => (raw_cross_m, raw_rel),
        };
        self.smooth = stamp_s.map(|t| Smoothed {
            t_s: t,
            segment: self.next,
            cross_m,
            rel_rad: rel_heading,
        });
        let c = &self.config;
        // The smoothed pose, in the map frame.
        let seg = target - prev;
        let u = seg / seg.norm();
        let normal = nalgebra::Vector2::new(-u.y, u.x);
        let along_m = (position(pose) - prev).dot(&u);
        let p_s = prev + u * along_m + normal * cross_m;
        let h_s = u.y.atan2(u.x) + rel_heading;
        // Back onto the route by aiming at the route `bear_return_m` ahead (pure pursuit
        // along the polyline: across the small bends of the route, up to its next corner),
        // so that a bend a step ahead is taken in the same correction. Near the goal, at
        // the goal.
        let remaining_m = self.remaining_m(position(pose));
        // In the last steps, the point a standing wearer is turned to (so that the turn
        // in place asked for here is the one the standing guide then finishes, instead of
        // the two disagreeing and "Stop." following "Turn" for ever).
        let aim = if remaining_m <= FINAL_APPROACH_M {
            self.aim_point(p_s, prev, target)
        } else {
            self.pursuit_point(along_m, c.bear_return_m.min(remaining_m).max(1.0))
        };
        let wanted = if (aim - p_s).norm() > 0.3 {
            (aim - p_s).y.atan2((aim - p_s).x)
        } else {
            u.y.atan2(u.x)
        };
        let correction = crate::angle::difference(wanted, h_s);
        // Walking straight on brings the wearer within reach of the goal: no correction.
        let to_goal = wps[wps.len() - 1] - position(pose);
        let (ahead_m, abeam_m) = (
            to_goal.x * h.cos() + to_goal.y * h.sin(),
            (to_goal.y * h.cos() - to_goal.x * h.sin()).abs(),
        );
        if ahead_m > 0.0 && abeam_m < c.arrival_radius_m - 0.05 && ahead_m <= FINAL_APPROACH_M {
            return straight;
        }
        if setting_off && correction.abs() > c.real_turn_rad {
            // The standing guide has just turned the wearer onto its own aim: the first
            // steps follow it (on a short route planned afresh the two aims can differ,
            // and a turn in place here would follow its "Stop." for ever).
            return straight;
        }
        // Where the wearer will be a few steps ahead, against the part of the route
        // nearest to it (this segment, or one beyond a small bend), and the free space on
        // that side there.
        let ahead = p_s + nalgebra::Vector2::new(h_s.cos(), h_s.sin()) * c.bear_horizon_m;
        let (predicted_m, allowance_m, free_m) = self.predicted_offset(ahead, along_m, remaining_m);
        if setting_off && (predicted_m.abs() <= free_m || correction.abs() < MIN_BEAR_RAD) {
            return straight;
        }
        let narrow = self
            .route
            .sides_between(self.next - 1, along_m - 0.5, along_m + NARROW_LOOK_M)
            .is_some_and(|(left_m, right_m)| left_m.min(right_m) < NARROW_SIDE_M);
        if correction.abs() > c.real_turn_rad && (remaining_m <= FINAL_APPROACH_M || narrow) {
            // The last steps, and a turn into a passage too narrow for the error of a turn
            // taken walking, need a precise heading: turned in place, stopped on it.
            self.walking = false;
            self.rotating = true;
            return Instruction::Rotate {
                angle_rad: correction,
            };
        }
        if correction.abs() > c.real_turn_rad {
            self.hold = stamp_s.map(|t| TurnHold::new(t, h, correction, self.next));
            return Instruction::Turn {
                angle_rad: correction,
            };
        }
        let (now_off_m, now_allowance_m, _) = self.predicted_offset(p_s, along_m, remaining_m);
        // Already out of the band, or heading for the wall within a few steps:
        // corrections may come twice as often (not more: a bear takes the wearer a moment
        // to hear and take).
        let interval_s = if predicted_m.abs() > free_m || now_off_m.abs() > now_allowance_m {
            0.5 * c.bear_min_interval_s
        } else {
            c.bear_min_interval_s
        };
        let spaced = self.correction_segment != self.next
            || match (stamp_s, self.last_correction_s) {
                (Some(t), Some(last)) => t - last >= interval_s,
                _ => true,
            };
        tracing::trace!(
            t_s = stamp_s,
            next = self.next,
            x = p_s.x,
            y = p_s.y,
            heading_deg = h_s.to_degrees(),
            correction_deg = correction.to_degrees(),
            predicted_m,
            allowance_m,
            free_m,
            spaced,
            "walking"
        );
        // Near a corner the turn there re-aims the wearer.
        let corner_near = self
            .upcoming_turn(position(pose))
            .is_some_and(|t| t.distance_m <= c.bear_horizon_m);
        if predicted_m.abs() > allowance_m
            && correction.abs() >= MIN_BEAR_RAD
            && spaced
            && !corner_near
        {
            self.last_correction_s = stamp_s;
            self.correction_segment = self.next;
            if correction.abs() > MAX_BEAR_RAD {
                // More than a bear can take: one turn, taken walking.
                self.hold = stamp_s.map(|t| TurnHold::new(t, h, correction, self.next));
                return Instruction::Turn {
                    angle_rad: correction,
                };
            }
            return Instruction::Bear {
                angle_rad: correction,
            };
        }
        straight
    }

    /// The point `ahead_m` along the route beyond the wearer's projection (`along_m`
    /// along the segment walked), following the route across its small bends within
    /// [`GuidanceConfig::bear_horizon_m`] but not past its next corner (a change of direction above
    /// [`GuidanceConfig::real_turn_rad`]) nor the goal.
    fn pursuit_point(&self, along_m: f64, ahead_m: f64) -> Point2<f64> {
        let wps = &self.route.waypoints;
        let mut left_m = ahead_m;
        let mut i = self.next;
        let mut from = {
            let (a, b) = (wps[i - 1], wps[i]);
            let len = (b - a).norm();
            a + (b - a) * (along_m.clamp(0.0, len) / len.max(1e-9))
        };
        loop {
            let to = wps[i];
            let d = (to - from).norm();
            if d >= left_m {
                return from + (to - from) * (left_m / d.max(1e-9));
            }
            let bend_far = ahead_m - left_m + d > self.config.bear_horizon_m;
            if i + 1 >= wps.len() || self.corner_starts_at(i) || bend_far {
                // At the corner (or the goal) the line of the last segment goes on: the
                // corner itself is told as a turn, and aiming at its point would swing
                // the heading as the wearer nears it. A small bend is followed only once
                // it is a few steps ahead: aiming across one farther off cuts it, into
                // the wall on its inside.
                let dir = (to - wps[i - 1]) / (to - wps[i - 1]).norm().max(1e-9);
                return to + dir * (left_m - d);
            }
            left_m -= d;
            from = to;
            i += 1;
        }
    }

    /// The change of direction of the route at waypoint `i` (radians, left positive; 0
    /// at the ends and at degenerate segments).
    fn bend_rad(&self, i: usize) -> f64 {
        let wps = &self.route.waypoints;
        if i == 0 || i + 1 >= wps.len() {
            return 0.0;
        }
        let (a, b) = (wps[i] - wps[i - 1], wps[i + 1] - wps[i]);
        if a.norm() <= 1e-9 || b.norm() <= 1e-9 {
            return 0.0;
        }
        crate::angle::difference(b.y.atan2(b.x), a.y.atan2(a.x))
    }

    /// The signed offset of `q` from the route (left positive), measured from the part of
    /// the route nearest to it — the segment walked (the wearer is `along_m` along it), or
    /// one after it beyond small bends — how far it may be off on that side before the
    /// wall there comes within [`BODY_MARGIN_M`], and how far before the body touches
    /// it ([`BODY_HALF_WIDTH_M`]), metres.
    fn predicted_offset(&self, q: Point2<f64>, along_m: f64, remaining_m: f64) -> (f64, f64, f64) {
        let c = &self.config;
        let wps = &self.route.waypoints;
        let mut best: Option<(f64, usize, f64, f64)> = None; // (distance, segment, offset, along)
        let mut i = self.next - 1;
        loop {
            let (a, b) = (wps[i], wps[i + 1]);
            if let Some((off_m, _)) = cross_track(q, 0.0, a, b) {
                let d = distance_to_segment(q, a, b);
                let along_q = (q - a).dot(&(b - a)) / (b - a).norm();
                if best.is_none_or(|(bd, ..)| d < bd - 1e-9) {
                    best = Some((d, i, off_m, along_q));
                }
            }
            if i + 2 >= wps.len() || self.corner_starts_at(i + 1) {
                break;
            }
            // Only the segments within a few steps.
            if (wps[i + 1] - q).norm() > 2.0 * c.bear_horizon_m {
                break;
            }
            i += 1;
        }
        let Some((_, segment, off_m, along_q)) = best else {
            return (0.0, c.bear_cross_track_m, f64::INFINITY);
        };
        let from_m = if segment == self.next - 1 {
            along_m - 0.5
        } else {
            along_q - c.bear_horizon_m
        };
        let side_m = self
            .route
            .sides_between(segment, from_m, along_q + 0.5)
            .map(|(left_m, right_m)| if off_m >= 0.0 { left_m } else { right_m });
        let allowance_m = side_m
            .map_or(c.bear_cross_track_m, |side_m| {
                (side_m - BODY_MARGIN_M)
                    .clamp(MIN_ALLOWANCE_M, c.bear_cross_track_m.max(MIN_ALLOWANCE_M))
            })
            // Nearing the goal, closer to the line, so as to pass within reach of it.
            .min((0.1 * remaining_m).max(0.5 * c.arrival_radius_m));
        let free_m = side_m.map_or(f64::INFINITY, |side_m| {
            (side_m - BODY_HALF_WIDTH_M).max(allowance_m)
        });
        (off_m, allowance_m, free_m)
    }

    /// The next real turn of the route (a change of direction above
    /// [`GuidanceConfig::real_turn_rad`] at a waypoint, with the bends just after it:
    /// bends less than a metre apart make one corner) ahead of `p`, if any.
    pub fn upcoming_turn(&self, p: Point2<f64>) -> Option<UpcomingTurn> {
        let wps = &self.route.waypoints;
        if self.arrived || self.next == 0 || self.next + 1 >= wps.len() {
            return None;
        }
        let mut distance_m = (wps[self.next] - p).norm();
        for i in self.next..wps.len() - 1 {
            if i > self.next {
                distance_m += (wps[i] - wps[i - 1]).norm();
            }
            let angle_rad = self.corner_rad(i);
            if angle_rad.abs() > self.config.real_turn_rad {
                return Some(UpcomingTurn {
                    waypoint: i,
                    distance_m,
                    angle_rad,
                });
            }
        }
        None
    }

    /// True when a corner (see [`Guide::corner_rad`]) starts at waypoint `i`: not inside
    /// one, after a short segment that belongs to it.
    fn corner_starts_at(&self, i: usize) -> bool {
        let wps = &self.route.waypoints;
        self.corner_rad(i).abs() > self.config.real_turn_rad
            && (i == 0 || (wps[i] - wps[i - 1]).norm() >= CORNER_MERGE_M)
    }

    /// The change of direction at waypoint `i` together with the bends that follow it
    /// within [`CORNER_MERGE_M`] (a corner the skeleton drew as two or three short
    /// bends is one turn), radians, left positive.
    fn corner_rad(&self, i: usize) -> f64 {
        let wps = &self.route.waypoints;
        let mut angle_rad = self.bend_rad(i);
        let mut k = i;
        while k + 2 < wps.len() && (wps[k + 1] - wps[k]).norm() < CORNER_MERGE_M {
            k += 1;
            angle_rad += self.bend_rad(k);
        }
        angle_rad
    }

    /// How far the wearer walks straight on from `p`: to the next real turn, else to
    /// the goal, metres.
    pub fn straight_on_m(&self, p: Point2<f64>) -> f64 {
        self.upcoming_turn(p)
            .map_or_else(|| self.remaining_m(p), |t| t.distance_m)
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

/// The signed distance of `p` from the line through `a–b` (left of the direction of
/// travel positive) and the heading relative to the segment's direction (radians, left
/// positive); `None` for a degenerate segment.
pub fn cross_track(
    p: Point2<f64>,
    heading_rad: f64,
    a: Point2<f64>,
    b: Point2<f64>,
) -> Option<(f64, f64)> {
    let ab = b - a;
    let len = ab.norm();
    if len <= 1e-9 {
        return None;
    }
    let ap = p - a;
    let cross_m = (ab.x * ap.y - ab.y * ap.x) / len;
    let rel = crate::angle::difference(heading_rad, ab.y.atan2(ab.x));
    Some((cross_m, rel))
}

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

    fn calm() -> GuidanceConfig {
        GuidanceConfig {
            calm: true,
            ..GuidanceConfig::default()
        }
    }

    #[test]
    fn a_drift_while_walking_is_a_bear_not_a_stop() {
        let route = Route::through(vec![Point2::new(0.0, 0.0), Point2::new(20.0, 0.0)]);
        let mut g = Guide::new(route, calm());
        g.set_walking(true);
        // Set off along the line: straight on.
        assert!(matches!(
            g.update_at(&pose2(0.0, 0.0, 0.0), 0.0),
            Instruction::Straight { .. }
        ));
        // A small drift that stays inside the corridor: nothing said.
        assert!(matches!(
            g.update_at(&pose2(4.0, 0.1, 0.05), 4.0),
            Instruction::Straight { .. }
        ));
        // Heading 20° left, 0.4 m left of the line: in three steps off the corridor.
        let mut said = Vec::new();
        for i in 0..10 {
            let t = 5.0 + 0.1 * f64::from(i);
            said.push(g.update_at(&pose2(5.0 + 0.1 * f64::from(i), 0.4, 0.35), t));
        }
        assert!(
            said.iter()
                .all(|i| !matches!(i, Instruction::Rotate { .. })),
            "{said:?}"
        );
        let bears: Vec<f64> = said
            .iter()
            .filter_map(|i| match i {
                Instruction::Bear { angle_rad } => Some(*angle_rad),
                _ => None,
            })
            .collect();
        // One bear (spaced), to the right, less than a real turn.
        assert_eq!(bears.len(), 1, "{said:?}");
        assert!(bears[0] < 0.0 && bears[0].abs() < 40f64.to_radians());
        // Standing, the same heading error is a turn in place.
        let mut g = Guide::new(
            Route::through(vec![Point2::new(0.0, 0.0), Point2::new(20.0, 0.0)]),
            calm(),
        );
        assert!(matches!(
            g.update_at(&pose2(5.0, 0.4, 0.6), 0.0),
            Instruction::Rotate { .. }
        ));
    }

    #[test]
    fn a_corner_is_announced_ahead_and_turned_walking_once() {
        let route = Route::through(vec![
            Point2::new(0.0, 0.0),
            Point2::new(10.0, 0.0),
            Point2::new(10.0, 8.0),
        ]);
        let mut g = Guide::new(route, calm());
        g.set_walking(true);
        g.update_at(&pose2(0.0, 0.0, 0.0), 0.0);
        let ahead = g.upcoming_turn(Point2::new(7.0, 0.0)).unwrap();
        assert_eq!(ahead.waypoint, 1);
        assert!((ahead.distance_m - 3.0).abs() < 1e-9);
        assert!((ahead.angle_rad - FRAC_PI_2).abs() < 1e-9);
        assert!((g.straight_on_m(Point2::new(7.0, 0.0)) - 3.0).abs() < 1e-9);
        // Walk up to the corner: straight, then one turn left of about 90°.
        let mut out = Vec::new();
        let mut t = 0.0;
        for i in 0..=20 {
            t = f64::from(i) * 0.5;
            out.push(g.update_at(&pose2(f64::from(i) * 0.5, 0.0, 0.0), t));
        }
        let turns: Vec<f64> = out
            .iter()
            .filter_map(|i| match i {
                Instruction::Turn { angle_rad } => Some(*angle_rad),
                _ => None,
            })
            .collect();
        assert_eq!(turns.len(), 1, "{out:?}");
        assert!(
            (turns[0] - FRAC_PI_2).abs() < 10f64.to_radians(),
            "{turns:?}"
        );
        assert!(!out.iter().any(|i| matches!(i, Instruction::Rotate { .. })));
        // While the wearer turns on the spot, no new correction; then straight on north.
        for k in 1..=10 {
            let h = (f64::from(k) * 0.2).min(1.0) * FRAC_PI_2;
            let i = g.update_at(&pose2(10.0, 0.0, h), t + 0.2 * f64::from(k));
            assert!(matches!(i, Instruction::Straight { .. }), "{k}: {i:?}");
        }
        assert!(matches!(
            g.update_at(&pose2(10.0, 1.0, FRAC_PI_2), t + 4.0),
            Instruction::Straight { .. }
        ));
        assert!(g.upcoming_turn(Point2::new(10.0, 1.0)).is_none());
    }
}
