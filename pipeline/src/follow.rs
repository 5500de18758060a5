//! The paper's path-following check as library code: a pure pursuit follower
//! ([`waymark_maps::pursuit`], 1 m look-ahead) drives the robot's [`Base`] along a
//! planned route on the marker poses of a [`Localizer`], and the cross-track error is
//! measured against the route.
//!
//! Between marker poses (15 Hz, arriving with the localizer's latency) the pose is
//! carried forward by odometry: the newest marker pose composed with what the wheels
//! moved since that pose was measured. The odometry is never trusted alone: when no
//! marker pose is fresher than `stale_after_s` the robot stops and waits, as the wearer
//! would be told to.
//!
//! Front-end: `waymark follow` (the sim base and the sim localizer by default; a serial
//! base and the `aruco` localizer from the configuration).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use waymark_backends::base::{Base, BaseError};
use waymark_backends::localizer::{Localizer, LocalizerError};
use waymark_backends::sim::SharedBody;
use waymark_maps::pose::{Pose2, position};
use waymark_maps::pursuit::{PurePursuit, PursuitConfig, distance_to_polyline};
use waymark_maps::route::Route;

/// Why a follow run stopped with an error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FollowError {
    /// The base failed.
    #[error("the base failed")]
    Base(#[source] BaseError),
    /// The localizer failed.
    #[error("the localizer failed")]
    Localizer(#[source] LocalizerError),
}

/// How a follow run goes.
#[derive(Clone, Debug)]
pub struct FollowOptions {
    /// The control step, seconds (0.02: 50 Hz).
    pub step_s: f64,
    /// Give up after this long, seconds.
    pub max_time_s: f64,
    /// No marker pose for this long stops the robot, seconds.
    pub stale_after_s: f64,
    /// Pace the loop to the wall clock (a real base).
    pub realtime: bool,
    /// The follower.
    pub pursuit: PursuitConfig,
}

impl Default for FollowOptions {
    fn default() -> Self {
        Self {
            step_s: 0.02,
            max_time_s: 600.0,
            stale_after_s: 0.5,
            realtime: false,
            pursuit: PursuitConfig::default(),
        }
    }
}

/// What a follow run did.
#[derive(Clone, Debug, Default)]
pub struct FollowRun {
    /// True when the follower reached the route's end.
    pub arrived: bool,
    /// Time at the end, seconds.
    pub duration_s: f64,
    /// The route's length, metres.
    pub route_m: f64,
    /// The robot's track: the true pose when the world is simulated, else the estimate.
    pub track: Vec<(f64, Pose2)>,
    /// Root mean square of the cross-track error over the track, metres.
    pub cross_track_rms_m: f64,
    /// The largest cross-track error, metres.
    pub cross_track_max_m: f64,
    /// Marker poses used.
    pub poses: u64,
    /// Control steps spent stopped for want of a fresh marker pose.
    pub stale_steps: u64,
    /// Distance from the robot to the route's end at the end, metres.
    pub final_distance_m: f64,
}

/// Drives `base` along `route` (see the module docs). `truth`, when the world is
/// simulated, is the body whose true track the cross-track error is measured on.
pub fn follow(
    route: &Route,
    localizer: &mut dyn Localizer,
    base: &mut dyn Base,
    truth: Option<&SharedBody>,
    options: &FollowOptions,
) -> Result<FollowRun, FollowError> {
    let mut pursuit = PurePursuit::new(route, options.pursuit);
    let mut run = FollowRun {
        route_m: pursuit.length_m(),
        ..FollowRun::default()
    };
    // Odometry since the newest marker pose could have been measured.
    let mut history: VecDeque<(f64, Pose2)> = VecDeque::new();
    // The newest marker pose and the odometry at its stamp.
    let mut anchor: Option<(f64, Pose2, Pose2)> = None;
    let (mut sq, mut n) = (0.0, 0u64);
    let wall = Instant::now();
    let mut t = 0.0;
    let mut estimate: Option<Pose2> = None;
    while t < options.max_time_s {
        t += options.step_s;
        let odo = base.odometry(t).map_err(FollowError::Base)?;
        history.push_back((t, odo.pose));
        while history.len() > 2 && history[1].0 < t - 2.0 {
            history.pop_front();
        }
        if let Some(est) = localizer.poll(t).map_err(FollowError::Localizer)? {
            // The odometry nearest the measurement.
            let at = history
                .iter()
                .min_by(|a, b| {
                    (a.0 - est.stamp_s)
                        .abs()
                        .total_cmp(&(b.0 - est.stamp_s).abs())
                })
                .map_or(odo.pose, |h| h.1);
            anchor = Some((est.stamp_s, est.world_from_base, at));
            run.poses += 1;
        }
        let fresh = anchor.filter(|(stamp, _, _)| t - stamp <= options.stale_after_s);
        match fresh {
            Some((_, world_from_base, odo_at)) => {
                let now = world_from_base * (odo_at.inverse() * odo.pose);
                estimate = Some(now);
                let steer = pursuit.step(&now);
                if steer.done {
                    base.stop().map_err(FollowError::Base)?;
                    run.arrived = true;
                } else {
                    base.command(steer.v_m_s, steer.omega_rad_s)
                        .map_err(FollowError::Base)?;
                }
            }
            None => {
                base.stop().map_err(FollowError::Base)?;
                run.stale_steps += 1;
            }
        }
        let pose = truth.map(SharedBody::true_pose).or(estimate);
        if let Some(p) = pose {
            let e = distance_to_polyline(position(&p), &route.waypoints);
            sq += e * e;
            n += 1;
            run.cross_track_max_m = run.cross_track_max_m.max(e);
            run.track.push((t, p));
        }
        if run.arrived {
            break;
        }
        if options.realtime
            && let Some(wait) = Duration::from_secs_f64(t).checked_sub(wall.elapsed())
        {
            std::thread::sleep(wait);
        }
    }
    run.duration_s = t;
    run.cross_track_rms_m = if n > 0 { (sq / n as f64).sqrt() } else { 0.0 };
    if let (Some((_, p)), Some(end)) = (run.track.last(), route.waypoints.last()) {
        run.final_distance_m = (position(p) - end).norm();
    }
    Ok(run)
}
