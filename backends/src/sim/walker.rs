//! A simulated person who follows spoken prompts.
//!
//! The walker obeys its commands — turn left, turn right, walk, halt, veer, turn by an
//! angle — each after a reaction delay, like a person hearing "turn slowly left" and
//! starting to turn. Turning happens in place at a steady rate until the next command;
//! walking goes straight ahead at a steady speed, with the heading drifting in a random
//! walk and the speed varying a little. A veer ("Bear left.") changes the heading at the
//! turning rate while the walker goes on walking (or standing); a turn by an angle ("Turn
//! left, about 90 degrees.") is taken on the spot, by [`WalkerConfig::turn_by_scale`] of
//! the angle (people under-turn), after which the walker goes on as before: walking if
//! it walked. Veers and turns by an angle draw no noise of their own: the drift model of
//! the walking is the same whatever it is told. The walker never walks through walls: a step that would enter a cell that is
//! not free is not taken; the walker stops there, halts and counts a bump. The walker is
//! a point on the floor (no shoulder width), so it may brush along a wall.
//!
//! Everything is deterministic for a seed and a sequence of calls. The walker writes the
//! true pose into the [`SharedBody`] after every step, and keeps its track for plots.

use std::collections::VecDeque;
use std::sync::Arc;

use nalgebra::Point2;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use waymark_maps::pose::{Pose2, heading, pose2, position};

use super::world::{Body, SharedBody, SimWorld};

/// What the walker is asked to do.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WalkerCommand {
    /// Turn in place counter-clockwise until told otherwise.
    TurnLeft,
    /// Turn in place clockwise until told otherwise.
    TurnRight,
    /// Walk straight ahead until told otherwise (or until bumping into a wall).
    Walk,
    /// Stand still.
    Halt,
    /// Change the heading by this angle (radians, left positive) at the turning rate,
    /// walking on if walking.
    Veer {
        /// Signed angle, radians.
        angle_rad: f64,
    },
    /// Turn on the spot by about this angle (radians, left positive), then go on walking
    /// if walking, else stand.
    TurnBy {
        /// Signed angle, radians.
        angle_rad: f64,
    },
}

/// How the simulated person moves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WalkerConfig {
    /// Turning rate when asked to turn "slowly", rad/s (default 45°/s).
    #[serde(rename = "turn_rate_deg_s", with = "waymark_maps::angle::degrees")]
    pub turn_rate_rad_s: f64,
    /// Walking speed, m/s (default 1.0).
    pub walk_speed_m_s: f64,
    /// Delay between a command and the walker obeying it, seconds (default 0.4).
    pub reaction_s: f64,
    /// Heading drift while walking: standard deviation of the heading's random walk
    /// after one metre walked, radians; it grows with the square root of the distance
    /// (default 0.05 rad ≈ 3° per √m). Zero walks dead straight.
    #[serde(rename = "heading_noise_deg", with = "waymark_maps::angle::degrees")]
    pub heading_noise_rad: f64,
    /// Relative variation of the walking speed: standard deviation of the speed factor
    /// (default 0.05, i.e. ±5 %). Zero walks at exactly `walk_speed_m_s`.
    pub step_noise: f64,
    /// Seed of the walker's noise.
    pub seed: u64,
    /// The share of the angle a person asked to "turn left, about 90 degrees" turns
    /// (default 0.9: 81°; people under-turn).
    pub turn_by_scale: f64,
}

impl Default for WalkerConfig {
    fn default() -> Self {
        Self {
            turn_rate_rad_s: 45f64.to_radians(),
            walk_speed_m_s: 1.0,
            reaction_s: 0.4,
            heading_noise_rad: 0.05,
            step_noise: 0.05,
            seed: 1,
            turn_by_scale: 0.9,
        }
    }
}

impl WalkerConfig {
    /// A walker without noise (it still reacts late and stops at walls).
    pub fn noiseless() -> Self {
        Self {
            heading_noise_rad: 0.0,
            step_noise: 0.0,
            ..Self::default()
        }
    }
}

/// One point of the walker's track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackPoint {
    /// Time, seconds on the run's clock.
    pub t_s: f64,
    /// The true pose at that time.
    pub pose: Pose2,
}

/// The longest sub-step of the integration, seconds: 2.5 cm at 1 m/s, half a cell.
const MAX_SUBSTEP_S: f64 = 0.025;

/// A simulated person moving through a [`SimWorld`] (see the module docs).
#[derive(Debug)]
pub struct Walker {
    world: Arc<SimWorld>,
    body: SharedBody,
    config: WalkerConfig,
    rng: StdRng,
    mode: WalkerCommand,
    /// Commands not yet obeyed: (time they take effect, command), in time order.
    pending: VecDeque<(f64, WalkerCommand)>,
    bumps: u32,
    /// True while sliding along a wall after a glancing contact.
    in_contact: bool,
    /// Heading change of a veer still to make, radians.
    veer_rad: f64,
    /// A turn by an angle in progress: what is left to turn (radians) and what to do after.
    turn_by: Option<(f64, WalkerCommand)>,
    track: Vec<TrackPoint>,
}

impl Walker {
    /// A walker standing still at the body's current pose.
    pub fn new(world: Arc<SimWorld>, body: SharedBody, config: WalkerConfig) -> Self {
        let start = body.get();
        Self {
            world,
            body,
            rng: StdRng::seed_from_u64(config.seed),
            config,
            mode: WalkerCommand::Halt,
            pending: VecDeque::new(),
            bumps: 0,
            in_contact: false,
            veer_rad: 0.0,
            turn_by: None,
            track: vec![TrackPoint {
                t_s: start.stamp_s,
                pose: start.pose,
            }],
        }
    }

    /// Gives a command at time `now_s`; the walker obeys it `reaction_s` later.
    pub fn command(&mut self, cmd: WalkerCommand, now_s: f64) {
        let due = now_s + self.config.reaction_s;
        let at = self.pending.partition_point(|&(t, _)| t <= due);
        self.pending.insert(at, (due, cmd));
    }

    /// Moves the walker over the interval `[now_s - dt_s, now_s]`, obeying the commands
    /// that fall due in it exactly when they fall due, and writes the true pose at
    /// `now_s` into the shared body. A non-positive `dt_s` only applies due commands.
    pub fn step(&mut self, dt_s: f64, now_s: f64) {
        let mut t = now_s - dt_s.max(0.0);
        let mut pose = self.body.true_pose();
        loop {
            while let Some(&(due, cmd)) = self.pending.front() {
                if due > t {
                    break;
                }
                self.obey(cmd);
                self.pending.pop_front();
            }
            if t >= now_s {
                break;
            }
            let next_due = self.pending.front().map_or(f64::INFINITY, |p| p.0);
            let h = (now_s - t).min(MAX_SUBSTEP_S).min(next_due - t);
            pose = self.advance(pose, h, t + h);
            t += h;
        }
        self.body.set(Body {
            pose,
            stamp_s: now_s,
        });
        self.track.push(TrackPoint { t_s: now_s, pose });
    }

    /// Takes a command that fell due.
    fn obey(&mut self, cmd: WalkerCommand) {
        match cmd {
            WalkerCommand::Veer { angle_rad } => {
                if matches!(self.mode, WalkerCommand::Walk | WalkerCommand::Halt) {
                    self.veer_rad = angle_rad;
                }
            }
            WalkerCommand::TurnBy { angle_rad } => {
                let after = match self.mode {
                    WalkerCommand::Walk => WalkerCommand::Walk,
                    WalkerCommand::TurnBy { .. } => {
                        self.turn_by.map_or(WalkerCommand::Halt, |t| t.1)
                    }
                    _ => WalkerCommand::Halt,
                };
                self.veer_rad = 0.0;
                self.turn_by = Some((angle_rad * self.config.turn_by_scale, after));
                self.mode = cmd;
            }
            other => {
                self.veer_rad = 0.0;
                self.turn_by = None;
                self.mode = other;
            }
        }
    }

    /// The heading after `h_s` seconds of a veer in progress.
    fn veered(&mut self, theta: f64, h_s: f64) -> f64 {
        let d = self.veer_rad.clamp(
            -self.config.turn_rate_rad_s * h_s,
            self.config.turn_rate_rad_s * h_s,
        );
        self.veer_rad -= d;
        theta + d
    }

    /// Integrates one sub-step of `h_s` seconds in the current mode.
    fn advance(&mut self, pose: Pose2, h_s: f64, t_end_s: f64) -> Pose2 {
        let p = position(&pose);
        let theta = heading(&pose);
        match self.mode {
            WalkerCommand::Halt | WalkerCommand::Veer { .. } => {
                pose2(p.x, p.y, self.veered(theta, h_s))
            }
            WalkerCommand::TurnBy { .. } => {
                let Some((left, after)) = self.turn_by else {
                    self.mode = WalkerCommand::Halt;
                    return pose;
                };
                let max = self.config.turn_rate_rad_s * h_s;
                let d = left.clamp(-max, max);
                if (left - d).abs() <= 1e-12 {
                    self.turn_by = None;
                    self.mode = after;
                } else {
                    self.turn_by = Some((left - d, after));
                }
                pose2(p.x, p.y, theta + d)
            }
            WalkerCommand::TurnLeft => pose2(p.x, p.y, theta + self.config.turn_rate_rad_s * h_s),
            WalkerCommand::TurnRight => pose2(p.x, p.y, theta - self.config.turn_rate_rad_s * h_s),
            WalkerCommand::Walk => {
                let factor = 1.0 + self.config.step_noise * self.normal();
                let dist = (self.config.walk_speed_m_s * factor).max(0.0) * h_s;
                let drift = self.config.heading_noise_rad * dist.sqrt() * self.normal();
                let theta = self.veered(theta, h_s) + drift;
                let to = p + nalgebra::Vector2::new(theta.cos(), theta.sin()) * dist;
                if self.can_move(p, to) {
                    self.in_contact = false;
                    pose2(to.x, to.y, theta)
                } else if let Some(slid) = self.slide(p, to) {
                    // A glancing contact: like a person trailing the wall with a cane,
                    // the walker keeps going along it. One contact counts as one bump.
                    if !self.in_contact {
                        self.bumps += 1;
                        self.in_contact = true;
                        tracing::debug!(t_s = t_end_s, x = p.x, y = p.y, "walker brushed a wall");
                    }
                    pose2(slid.x, slid.y, theta)
                } else {
                    self.in_contact = false;
                    self.bumps += 1;
                    self.mode = WalkerCommand::Halt;
                    tracing::debug!(t_s = t_end_s, x = p.x, y = p.y, "walker bumped into a wall");
                    pose2(p.x, p.y, theta)
                }
            }
        }
    }

    /// Where a blocked step ends when the walker slides along the wall instead: the
    /// step's component along one grid axis, if that is free and the contact is glancing
    /// (the slide keeps at least half of the step, i.e. less than 60° into the wall).
    fn slide(&self, from: Point2<f64>, to: Point2<f64>) -> Option<Point2<f64>> {
        let d = to - from;
        let along_x = Point2::new(to.x, from.y);
        let along_y = Point2::new(from.x, to.y);
        let mut options = [(d.x.abs(), along_x), (d.y.abs(), along_y)];
        options.sort_by(|a, b| b.0.total_cmp(&a.0));
        options
            .into_iter()
            .find(|&(len, at)| len >= 0.5 * d.norm() && self.can_move(from, at))
            .map(|(_, at)| at)
    }

    fn can_move(&self, from: Point2<f64>, to: Point2<f64>) -> bool {
        self.world.grid.line_is_free(from, to)
    }

    fn normal(&mut self) -> f64 {
        self.rng.sample(StandardNormal)
    }

    /// What the walker is doing now (the last command obeyed, or `Halt` after a bump).
    pub fn mode(&self) -> WalkerCommand {
        self.mode
    }

    /// How many times the walker bumped into a wall.
    pub fn bumps(&self) -> u32 {
        self.bumps
    }

    /// The true pose now.
    pub fn pose(&self) -> Pose2 {
        self.body.true_pose()
    }

    /// The track: the starting pose, then the pose after every step.
    pub fn track(&self) -> &[TrackPoint] {
        &self.track
    }

    /// The walker's configuration.
    pub fn config(&self) -> &WalkerConfig {
        &self.config
    }

    /// The body this walker moves.
    pub fn body(&self) -> &SharedBody {
        &self.body
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::building::{demo_building, start_pose};
    use std::f64::consts::FRAC_PI_2;
    use waymark_maps::angle;

    fn walker(config: WalkerConfig, start: Pose2) -> Walker {
        let world = Arc::new(demo_building().world());
        Walker::new(world, SharedBody::new(start, 0.0), config)
    }

    fn run(w: &mut Walker, from_s: f64, to_s: f64, dt_s: f64) {
        let n = ((to_s - from_s) / dt_s).round() as usize;
        for i in 1..=n {
            w.step(dt_s, from_s + i as f64 * dt_s);
        }
    }

    #[test]
    fn turns_at_the_configured_rate_after_the_reaction_delay() {
        let mut w = walker(WalkerConfig::noiseless(), start_pose());
        w.command(WalkerCommand::TurnLeft, 0.0);
        run(&mut w, 0.0, 0.4, 0.1);
        assert!(heading(&w.pose()).abs() < 1e-9, "turned before reacting");
        run(&mut w, 0.4, 2.4, 0.1);
        assert!(angle::difference(heading(&w.pose()), FRAC_PI_2).abs() < 1e-9);
        w.command(WalkerCommand::TurnRight, 2.4);
        run(&mut w, 2.4, 4.8, 0.1);
        // 0.4 s more left, then 2.0 s right: 18° left of start.
        let expect = 45f64.to_radians() * (2.0 + 0.4 - 2.0);
        assert!(angle::difference(heading(&w.pose()), expect).abs() < 1e-9);
        // A command falling due mid-step is obeyed mid-step.
        w.command(WalkerCommand::Halt, 4.85);
        w.step(1.0, 5.8);
        let expect = expect - 45f64.to_radians() * 0.45;
        assert!(angle::difference(heading(&w.pose()), expect).abs() < 1e-9);
        assert_eq!(w.mode(), WalkerCommand::Halt);
        assert_eq!(
            waymark_maps::pose::position(&w.pose()),
            waymark_maps::pose::position(&start_pose())
        );
    }

    #[test]
    fn walks_at_the_configured_speed() {
        let mut w = walker(WalkerConfig::noiseless(), start_pose());
        w.command(WalkerCommand::Walk, 0.0);
        run(&mut w, 0.0, 3.4, 0.05);
        let moved = position(&w.pose()) - position(&start_pose());
        assert!(
            (moved.x - 3.0).abs() < 1e-9 && moved.y.abs() < 1e-9,
            "{moved:?}"
        );
        assert_eq!(w.bumps(), 0);
    }

    #[test]
    fn stops_at_walls_and_never_enters_them() {
        // Face the exit wall from 0.8 m and keep walking.
        let start = start_pose();
        let facing_wall = pose2(
            start.translation.x,
            start.translation.y,
            std::f64::consts::PI,
        );
        let mut w = walker(WalkerConfig::default(), facing_wall);
        let world = demo_building().world();
        w.command(WalkerCommand::Walk, 0.0);
        run(&mut w, 0.0, 5.0, 0.1);
        assert_eq!(w.bumps(), 1);
        assert_eq!(w.mode(), WalkerCommand::Halt);
        let p = position(&w.pose());
        assert!(p.x > 0.0 && p.x < 0.05, "stopped at {p:?}");
        // Walking on bumps again and stays put.
        w.command(WalkerCommand::Walk, 5.0);
        run(&mut w, 5.0, 6.0, 0.1);
        assert_eq!(w.bumps(), 2);
        assert!((position(&w.pose()) - p).norm() < 1e-12);
        for tp in w.track() {
            assert!(world.is_free(position(&tp.pose)));
        }
    }

    #[test]
    fn glancing_contact_slides_along_the_wall() {
        // In the main corridor, heading 20° into the north wall: the walker brushes it
        // once and keeps going east along it, never entering it.
        let mut w = walker(
            WalkerConfig::noiseless(),
            pose2(3.0, 1.6, 20f64.to_radians()),
        );
        let world = demo_building().world();
        w.command(WalkerCommand::Walk, 0.0);
        run(&mut w, 0.0, 4.0, 0.05);
        assert_eq!(w.bumps(), 1);
        assert_eq!(w.mode(), WalkerCommand::Walk);
        let p = position(&w.pose());
        assert!(p.x > 5.5, "slid only to {p:?}");
        for tp in w.track() {
            assert!(world.is_free(position(&tp.pose)));
        }
    }

    #[test]
    fn deterministic_for_a_seed() {
        let script = |seed| {
            let mut w = walker(
                WalkerConfig {
                    seed,
                    ..WalkerConfig::default()
                },
                start_pose(),
            );
            w.command(WalkerCommand::Walk, 0.0);
            run(&mut w, 0.0, 6.0, 0.05);
            w.command(WalkerCommand::TurnLeft, 6.0);
            run(&mut w, 6.0, 8.0, 0.05);
            w.command(WalkerCommand::Walk, 8.0);
            run(&mut w, 8.0, 9.0, 0.05);
            w.track().to_vec()
        };
        let a = script(7);
        assert_eq!(a, script(7));
        assert_ne!(a, script(8));
        // The noise is real but small: after 5.6 m the walker is within 0.5 m of the line.
        let p = position(&a[120].pose);
        assert!(
            (p.x - 6.4).abs() < 0.6 && (p.y - 1.075).abs() < 0.5,
            "{p:?}"
        );
    }

    #[test]
    fn a_veer_is_taken_walking_and_a_turn_by_an_angle_walks_on() {
        let start = start_pose();
        let mut w = walker(WalkerConfig::noiseless(), start);
        w.command(WalkerCommand::Walk, 0.0);
        run(&mut w, 0.0, 1.0, 0.05);
        w.command(WalkerCommand::Veer { angle_rad: 0.2 }, 1.0);
        run(&mut w, 1.0, 3.0, 0.05);
        // Still walking, heading changed by the veer, never stopped.
        assert_eq!(w.mode(), WalkerCommand::Walk);
        assert!((heading(&w.pose()) - 0.2).abs() < 1e-9);
        let moved: Vec<f64> = w
            .track()
            .windows(2)
            .skip(10)
            .map(|p| (position(&p[1].pose) - position(&p[0].pose)).norm())
            .collect();
        assert!(moved.iter().all(|d| *d > 0.04), "stopped while veering");
        // A turn by 90° turns 0.9 × 90° on the spot, then walks on.
        w.command(
            WalkerCommand::TurnBy {
                angle_rad: FRAC_PI_2,
            },
            3.0,
        );
        run(&mut w, 3.0, 3.4, 0.05);
        let at = position(&w.pose());
        run(&mut w, 3.4, 5.2, 0.05);
        assert!(
            (position(&w.pose()) - at).norm() < 1e-9,
            "walked while turning"
        );
        assert!((heading(&w.pose()) - (0.2 + 0.9 * FRAC_PI_2)).abs() < 1e-9);
        run(&mut w, 5.2, 6.2, 0.05);
        assert_eq!(w.mode(), WalkerCommand::Walk);
        assert!((position(&w.pose()) - at).norm() > 0.5);
    }
}
