//! A scripted teleop mapping run (the paper's "Environment Mapping"): the operator
//! drives the mapping robot through a [`SurveyRoute`] of a [`SimBuilding`] while the
//! turret camera tracks marker cuboids and the laser scans; [`record`] returns what the
//! robot's sensors saw ([`SurveyRecording`]) together with the ground truth, for the
//! survey solver of `waymark_maps::survey`.
//!
//! The simulated robot (differential drive) turns in place towards the next waypoint
//! at `turn_rate_deg_s`, then drives straight to it at `speed_m_s`, on a clock of
//! `step_hz` steps per second. Sensors, on the same clock:
//!
//! - **laser** at `scan_hz` (10 Hz): the sim laser ([`SimLaser`], the URG-04LX with its
//!   noise and drop-outs, seeded) scanning from the true pose;
//! - **turret camera** at `frame_hz` (15 Hz): the turret slews (at most
//!   `turret_rate_deg_s`, with a Gaussian pointing error) towards the centre of the face
//!   of the *target* cuboid that most faces the camera. Each frame, every face of every
//!   cuboid within the tracking range and in line of sight of the robot ([`SimWorld`]),
//!   seen at most `max_view_angle_deg` off its normal and whose centre projects into
//!   the image, yields a [`FaceObservation`]: the true `camera_from_face` with noise
//!   ([`FaceNoise`]).
//!
//! **Switch marker** (the paper's hysteresis): the target is the operator's *reference*
//! cuboid, at first the nearest one in sight of the start. When, at a frame, another
//! cuboid in sight is `handover_margin_m` (20 cm) nearer than the reference (or the
//! reference is out of sight), the operator stops the robot for `transition_s`
//! (1.5 s): the turret looks at the old cuboid for the first half of the stop and at
//! the new one for the second (both are seen in both halves when they fit in the
//! image), and a [`Transition`] is recorded; then the
//! new cuboid is the reference. Passing an earlier cuboid again on the way back makes a
//! transition to it too: a loop closure for the solver.
//!
//! The run is deterministic for a [`SurveyConfig::seed`].

use std::sync::Arc;

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use waymark_maps::angle;
use waymark_maps::markers::{Cuboid, MarkerDb, world_from_face};
use waymark_maps::pose::{
    self, Pose2, Pose3, heading, lift, pose2, position, project_to_floor, turret_from_camera,
};
use waymark_maps::survey::{CuboidTemplate, FaceObservation, RigGeometry, Transition};

use super::building::{CORRIDOR_WIDTH_M, SimBuilding, start_pose};
use super::lab::{DOOR_Y_M, lab_start_pose};
use super::world::{Body, SharedBody, SimContext, SimWorld};
use crate::laser::{Laser, LaserError, LaserInfo, LaserScan, SimLaser, SimLaserConfig};
use crate::localizer::sim::tracking_range_m;

/// The operator's route: the robot starts on the first waypoint with heading
/// `start_heading_rad` and drives straight from each waypoint to the next.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurveyRoute {
    /// The site's name, copied into the recording (`"demo"`, `"lab"`).
    pub site: String,
    /// The robot's heading at the first waypoint, radians.
    pub start_heading_rad: f64,
    /// The waypoints, world metres; at least one.
    pub waypoints: Vec<Point2<f64>>,
}

impl SurveyRoute {
    /// The start pose (the first waypoint, the start heading), if there is a waypoint.
    pub fn start_pose(&self) -> Option<Pose2> {
        let p = self.waypoints.first()?;
        Some(pose2(p.x, p.y, self.start_heading_rad))
    }

    /// The length of the driven polyline, metres.
    pub fn length_m(&self) -> f64 {
        self.waypoints
            .windows(2)
            .map(|w| (w[1] - w[0]).norm())
            .sum()
    }
}

/// The demo building's route: from the start by the exit east to the intersection, up
/// the north arm and back, down the south arm and back, out along the east arm and all
/// the way back west to the start. Every corridor is driven out and back, and the
/// intersection is passed four times, so earlier cuboids are seen again (loop
/// closures).
pub fn demo_route() -> SurveyRoute {
    let s = start_pose();
    let cy = CORRIDOR_WIDTH_M / 2.0;
    let cx = 20.0 + CORRIDOR_WIDTH_M / 2.0;
    let p = Point2::new;
    SurveyRoute {
        site: "demo".to_owned(),
        start_heading_rad: heading(&s),
        waypoints: vec![
            position(&s),
            p(cx, cy),
            p(cx, 13.2),
            p(cx, -11.2),
            p(cx, cy),
            p(47.2, cy),
            position(&s),
        ],
    }
}

/// The lab's route: from the door round the middle bank of cubicles (north aisle east,
/// east aisle south, south aisle west, west aisle north) and back to the start.
pub fn lab_route() -> SurveyRoute {
    let s = lab_start_pose();
    let p = Point2::new;
    SurveyRoute {
        site: "lab".to_owned(),
        start_heading_rad: heading(&s),
        waypoints: vec![
            position(&s),
            p(1.5, 8.4),
            p(12.05, 8.4),
            p(12.05, 3.0),
            p(1.5, 3.0),
            p(1.5, DOOR_Y_M),
            position(&s),
        ],
    }
}

/// Noise of one face observation, calibrated so that the base pose recovered from one
/// observation errs like the paper's raw marker localization (±15 cm).
///
/// `camera_from_face = N_camera · truth · R_face`: `R_face` rotates the face about its
/// centre (the estimated camera swings round the marker, an error growing with
/// distance), `N_camera` rotates about the camera's vertical axis (a heading error) and
/// shifts the face in the camera frame. A sample whose recovered base pose errs by more
/// than the maxima is drawn again.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FaceNoise {
    /// σ of the face's rotation about its x (horizontal) and y (up) axes, degrees.
    pub face_rotation_sigma_deg: f64,
    /// σ of the face's rotation about its normal, degrees.
    pub face_roll_sigma_deg: f64,
    /// σ of the rotation about the camera's y axis, degrees.
    pub camera_yaw_sigma_deg: f64,
    /// σ of the shift across the view, per metre of distance.
    pub lateral_sigma_per_m: f64,
    /// σ of the shift along the view, per metre of distance.
    pub depth_sigma_per_m: f64,
    /// Largest position error of the recovered base pose, metres (the paper's 15 cm).
    pub max_position_error_m: f64,
    /// Largest heading error of the recovered base pose, degrees.
    pub max_heading_error_deg: f64,
}

impl Default for FaceNoise {
    fn default() -> Self {
        Self {
            face_rotation_sigma_deg: 0.8,
            face_roll_sigma_deg: 0.5,
            camera_yaw_sigma_deg: 1.5,
            lateral_sigma_per_m: 0.003,
            depth_sigma_per_m: 0.01,
            max_position_error_m: 0.15,
            max_heading_error_deg: 6.0,
        }
    }
}

/// Settings of a recorded run (all have defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SurveyConfig {
    /// Seed of every random draw (the laser's noise uses `seed + 1`).
    pub seed: u64,
    /// Simulation steps per second (default 30); the rates below must divide it.
    pub step_hz: f64,
    /// Laser scans per second (default 10).
    pub scan_hz: f64,
    /// Camera frames per second (default 15).
    pub frame_hz: f64,
    /// Driving speed, metres per second (default 0.4).
    pub speed_m_s: f64,
    /// Turning rate in place, degrees per second (default 30).
    pub turn_rate_deg_s: f64,
    /// Length of a "switch marker" stop, seconds (default 1.5).
    pub transition_s: f64,
    /// A cuboid must be this much nearer than the reference to switch, metres (0.2).
    pub handover_margin_m: f64,
    /// Tracking range, metres; `None` takes it from the marker size (4.25 m for 20 cm).
    pub tracking_range_m: Option<f64>,
    /// Largest angle between a face's normal and the view of it, degrees (default 65: a
    /// 20 cm face 1.5 m away still spans about 80 px at 65°, and the lab's aisles keep
    /// the robot only 0.9 m beside the cuboids).
    pub max_view_angle_deg: f64,
    /// Image width, pixels (default 1920).
    pub image_width_px: u32,
    /// Image height, pixels (default 1080).
    pub image_height_px: u32,
    /// Horizontal field of view, degrees (default 70).
    pub horizontal_fov_deg: f64,
    /// Fastest turret slew per axis, degrees per second (default 400, a hobby servo's).
    pub turret_rate_deg_s: f64,
    /// σ of the turret's pointing error per axis, degrees (default 0.5).
    pub pointing_sigma_deg: f64,
    /// Noise of the face observations.
    pub noise: FaceNoise,
    /// Where the turret and camera sit on the robot.
    pub rig: RigGeometry,
    /// The sim laser (its `seed` is replaced by `seed + 1`).
    pub laser: SimLaserConfig,
}

impl Default for SurveyConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            step_hz: 30.0,
            scan_hz: 10.0,
            frame_hz: 15.0,
            speed_m_s: 0.4,
            turn_rate_deg_s: 30.0,
            transition_s: 1.5,
            handover_margin_m: 0.2,
            tracking_range_m: None,
            max_view_angle_deg: 65.0,
            image_width_px: 1920,
            image_height_px: 1080,
            horizontal_fov_deg: 70.0,
            turret_rate_deg_s: 400.0,
            pointing_sigma_deg: 0.5,
            noise: FaceNoise::default(),
            rig: RigGeometry::default(),
            laser: SimLaserConfig::default(),
        }
    }
}

/// What the robot recorded on a run, with the ground truth.
#[derive(Clone, Debug)]
pub struct SurveyRecording {
    /// The site's name (from the route).
    pub site: String,
    /// Every face observation, sorted by time (then ArUco id).
    pub observations: Vec<FaceObservation>,
    /// The time of every camera frame, seconds (frames may have no observation).
    pub frame_stamps_s: Vec<f64>,
    /// The "switch marker" stops, in time order.
    pub transitions: Vec<Transition>,
    /// The laser scans, one every `1 / scan_hz` seconds.
    pub scans: Vec<LaserScan>,
    /// The true `world_from_base` at every simulation step (so at every scan and frame
    /// stamp).
    pub truth_trajectory: Vec<(f64, Pose2)>,
    /// The cuboids as printed (faces relative to each cuboid's first face).
    pub templates: Vec<CuboidTemplate>,
    /// The true marker database (the solver's answer key).
    pub true_markers: MarkerDb,
    /// The turret and camera geometry.
    pub rig: RigGeometry,
    /// Where the laser sits on the robot.
    pub base_from_laser: Pose2,
    /// The laser's geometry.
    pub laser_info: LaserInfo,
    /// The run's length, seconds.
    pub duration_s: f64,
}

impl SurveyRecording {
    /// The fraction of camera frames with at least one observation, 0 … 1.
    pub fn observed_frame_fraction(&self) -> f64 {
        if self.frame_stamps_s.is_empty() {
            return 0.0;
        }
        let mut seen = 0usize;
        let mut obs = self.observations.iter().peekable();
        for &t in &self.frame_stamps_s {
            let mut any = false;
            while let Some(o) = obs.next_if(|o| o.stamp_s <= t) {
                any |= o.stamp_s == t;
            }
            seen += usize::from(any);
        }
        seen as f64 / self.frame_stamps_s.len() as f64
    }

    /// The transitions to a cuboid that was the reference before (loop closures).
    pub fn loop_closures(&self) -> Vec<Transition> {
        let mut earlier: Vec<u32> = self
            .transitions
            .first()
            .map(|t| t.from_cuboid)
            .into_iter()
            .collect();
        let mut out = Vec::new();
        for t in &self.transitions {
            if earlier.contains(&t.to_cuboid) {
                out.push(*t);
            }
            earlier.push(t.to_cuboid);
        }
        out
    }

    /// The true pose at time `t_s` (the last step at or before it).
    pub fn true_pose_at(&self, t_s: f64) -> Option<Pose2> {
        let i = self
            .truth_trajectory
            .partition_point(|(s, _)| *s <= t_s + 1e-9);
        i.checked_sub(1).map(|i| self.truth_trajectory[i].1)
    }
}

/// Why a run could not be recorded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SurveyError {
    /// A setting cannot work (a rate that does not divide `step_hz`, a non-positive
    /// speed …). Retrying does not help: fix the configuration.
    #[error("invalid survey configuration: {reason}")]
    InvalidConfig {
        /// What is wrong.
        reason: String,
    },
    /// The route has no waypoint.
    #[error("the survey route has no waypoint")]
    EmptyRoute,
    /// No cuboid is in sight of the start, so the turret has nothing to track. Start
    /// elsewhere or hang a cuboid nearer.
    #[error("no marker cuboid in sight of the start ({x:.2}, {y:.2})")]
    NoMarkerAtStart {
        /// Start x, metres.
        x: f64,
        /// Start y, metres.
        y: f64,
    },
    /// The sim laser refused its configuration.
    #[error("the sim laser failed")]
    Laser(#[source] LaserError),
}

/// The template of a cuboid as printed: each face's yaw relative to the first face.
fn cuboid_template(c: &Cuboid) -> CuboidTemplate {
    let first = c.faces.first().map_or(0.0, |f| f.normal_yaw_rad);
    CuboidTemplate {
        id: c.id,
        faces: c
            .faces
            .iter()
            .map(|f| (f.aruco_id, angle::normalize(f.normal_yaw_rad - first)))
            .collect(),
        half_depth_m: c.half_depth_m,
    }
}

/// Pan and tilt that put `target` (turret frame) on the optical axis of a camera
/// mounted at `offset` from the tilt axis (the inverse of [`turret_from_camera`]; the
/// offset's sideways part is ignored, it is 0 on the rig).
fn aim(target: &Point3<f64>, offset: &Vector3<f64>) -> (f64, f64) {
    let pan = target.y.atan2(target.x);
    let r = target.x.hypot(target.y);
    let rho = r.hypot(target.z);
    let tilt = if rho > offset.z.abs() {
        target.z.atan2(r) - (offset.z / rho).asin()
    } else {
        0.0
    };
    (pan, tilt)
}

/// Moves `from` towards `to` by at most `step` (angles, shortest way).
fn slew(from: f64, to: f64, step: f64) -> f64 {
    let d = angle::difference(to, from);
    angle::normalize(from + d.clamp(-step, step))
}

fn gauss(rng: &mut StdRng) -> f64 {
    rng.sample::<f64, _>(StandardNormal)
}

fn rotation_vector(rng: &mut StdRng, sigma_rad: Vector3<f64>) -> UnitQuaternion<f64> {
    let v = Vector3::new(
        gauss(rng) * sigma_rad.x,
        gauss(rng) * sigma_rad.y,
        gauss(rng) * sigma_rad.z,
    );
    UnitQuaternion::from_scaled_axis(v)
}

/// The floor error (position, heading) of the base recovered from one observation.
pub fn recovered_error(
    world_from_face: &Pose3,
    camera_from_face: &Pose3,
    pan_rad: f64,
    tilt_rad: f64,
    rig: &RigGeometry,
    true_pose: &Pose2,
) -> (f64, f64) {
    let t_from_c = turret_from_camera(pan_rad, tilt_rad, rig.camera_offset_m);
    let base = project_to_floor(&pose::world_from_base(
        world_from_face,
        camera_from_face,
        &t_from_c,
        &rig.base_from_turret,
    ));
    let dp = (position(&base) - position(true_pose)).norm();
    let dh = angle::difference(heading(&base), heading(true_pose)).abs();
    (dp, dh)
}

/// A noisy `camera_from_face` (see [`FaceNoise`]), redrawn until the recovered base
/// pose is within the maxima (after 20 draws, the truth).
fn noisy_observation(
    rng: &mut StdRng,
    noise: &FaceNoise,
    truth: &Pose3,
    world_from_face: &Pose3,
    (pan, tilt): (f64, f64),
    rig: &RigGeometry,
    true_pose: &Pose2,
) -> Pose3 {
    let d = truth.translation.vector.norm();
    let fr = noise.face_rotation_sigma_deg.to_radians();
    let face_sigma = Vector3::new(fr, fr, noise.face_roll_sigma_deg.to_radians());
    let cam_sigma = Vector3::new(0.0, noise.camera_yaw_sigma_deg.to_radians(), 0.0);
    let max_heading = noise.max_heading_error_deg.to_radians();
    for _ in 0..20 {
        let shift = Vector3::new(
            gauss(rng) * noise.lateral_sigma_per_m * d,
            gauss(rng) * noise.lateral_sigma_per_m * d,
            gauss(rng) * noise.depth_sigma_per_m * d,
        );
        let camera_noise =
            Isometry3::from_parts(Translation3::from(shift), rotation_vector(rng, cam_sigma));
        let face_noise =
            Isometry3::from_parts(Translation3::identity(), rotation_vector(rng, face_sigma));
        let candidate = camera_noise * truth * face_noise;
        let (dp, dh) = recovered_error(world_from_face, &candidate, pan, tilt, rig, true_pose);
        if dp <= noise.max_position_error_m && dh <= max_heading {
            return candidate;
        }
    }
    *truth
}

/// What the robot is doing in a segment.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Turn,
    Drive,
}

/// A "switch marker" stop in progress.
#[derive(Clone, Copy, Debug)]
struct Stop {
    start_tick: u64,
    end_tick: u64,
    from: u32,
    to: u32,
}

fn steps_per(step_hz: f64, rate_hz: f64, what: &str) -> Result<u64, SurveyError> {
    let n = step_hz / rate_hz;
    if !(rate_hz > 0.0 && n.is_finite() && n >= 1.0 && (n - n.round()).abs() < 1e-9) {
        return Err(SurveyError::InvalidConfig {
            reason: format!("{what} {rate_hz} Hz must divide step_hz {step_hz} Hz"),
        });
    }
    Ok(n.round() as u64)
}

fn validate(cfg: &SurveyConfig) -> Result<(), SurveyError> {
    let positive = [
        ("step_hz", cfg.step_hz),
        ("speed_m_s", cfg.speed_m_s),
        ("turn_rate_deg_s", cfg.turn_rate_deg_s),
        ("turret_rate_deg_s", cfg.turret_rate_deg_s),
        ("horizontal_fov_deg", cfg.horizontal_fov_deg),
        ("max_view_angle_deg", cfg.max_view_angle_deg),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(SurveyError::InvalidConfig {
                reason: format!("{name} must be positive, not {v}"),
            });
        }
    }
    let non_negative = [
        ("transition_s", cfg.transition_s),
        ("handover_margin_m", cfg.handover_margin_m),
        ("pointing_sigma_deg", cfg.pointing_sigma_deg),
    ];
    for (name, v) in non_negative {
        if !(v.is_finite() && v >= 0.0) {
            return Err(SurveyError::InvalidConfig {
                reason: format!("{name} must be ≥ 0, not {v}"),
            });
        }
    }
    if cfg.horizontal_fov_deg >= 180.0 || cfg.image_width_px == 0 || cfg.image_height_px == 0 {
        return Err(SurveyError::InvalidConfig {
            reason: "the camera needs a field of view below 180° and a non-empty image".to_owned(),
        });
    }
    Ok(())
}

/// The pinhole camera of the turret.
struct Camera {
    focal_px: f64,
    width_px: f64,
    height_px: f64,
}

impl Camera {
    /// True when a point in the optical frame projects inside the image.
    fn sees(&self, p: &Vector3<f64>) -> bool {
        if p.z <= 0.0 {
            return false;
        }
        let u = self.focal_px * p.x / p.z + self.width_px / 2.0;
        let v = self.focal_px * p.y / p.z + self.height_px / 2.0;
        (0.0..self.width_px).contains(&u) && (0.0..self.height_px).contains(&v)
    }
}

/// Records a scripted mapping run of `route` through `building` (see the module docs).
///
/// Fails for an invalid configuration, an empty route, or a start with no cuboid in
/// sight.
pub fn record(
    building: &SimBuilding,
    route: &SurveyRoute,
    cfg: &SurveyConfig,
) -> Result<SurveyRecording, SurveyError> {
    validate(cfg)?;
    let scan_every = steps_per(cfg.step_hz, cfg.scan_hz, "scan_hz")?;
    let frame_every = steps_per(cfg.step_hz, cfg.frame_hz, "frame_hz")?;
    let mut pose = route.start_pose().ok_or(SurveyError::EmptyRoute)?;
    let world = Arc::new(building.world());
    let range_m = cfg
        .tracking_range_m
        .unwrap_or_else(|| tracking_range_m(world.markers.marker_length_m));
    let start = position(&pose);
    let mut reference = world
        .nearest_visible(start, range_m)
        .map(|(id, _)| id)
        .ok_or(SurveyError::NoMarkerAtStart {
            x: start.x,
            y: start.y,
        })?;

    let body = SharedBody::new(pose, 0.0);
    let laser_cfg = SimLaserConfig {
        seed: cfg.seed.wrapping_add(1),
        ..cfg.laser.clone()
    };
    let base_from_laser = laser_cfg.base_from_laser();
    let mut laser = SimLaser::new(
        SimContext {
            world: Arc::clone(&world),
            body: body.clone(),
        },
        laser_cfg,
    )
    .map_err(SurveyError::Laser)?;
    let laser_info = laser.info().clone();

    let camera = Camera {
        focal_px: f64::from(cfg.image_width_px)
            / 2.0
            / (cfg.horizontal_fov_deg.to_radians() / 2.0).tan(),
        width_px: f64::from(cfg.image_width_px),
        height_px: f64::from(cfg.image_height_px),
    };
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let dt = 1.0 / cfg.step_hz;
    let turn_step = cfg.turn_rate_deg_s.to_radians() * dt;
    let drive_step = cfg.speed_m_s * dt;
    let slew_step = cfg.turret_rate_deg_s.to_radians() * dt;
    let pointing_sigma = cfg.pointing_sigma_deg.to_radians();
    let stop_ticks = (cfg.transition_s * cfg.step_hz).round() as u64;
    let max_view_cos = cfg.max_view_angle_deg.to_radians().cos();
    let rig = cfg.rig;

    let mut out = SurveyRecording {
        site: route.site.clone(),
        observations: Vec::new(),
        frame_stamps_s: Vec::new(),
        transitions: Vec::new(),
        scans: Vec::new(),
        truth_trajectory: Vec::new(),
        templates: world.markers.cuboids.iter().map(cuboid_template).collect(),
        true_markers: world.markers.clone(),
        rig,
        base_from_laser,
        laser_info,
        duration_s: 0.0,
    };

    // The turret starts pointing at the reference.
    let (mut pan, mut tilt) = target_angles(&world, reference, &pose, &rig).unwrap_or((0.0, 0.0));
    let mut pointing_error = (0.0, 0.0);
    let mut segment = 1usize;
    let mut phase = Phase::Turn;
    let mut stop: Option<Stop> = None;
    let mut tick = 0u64;
    loop {
        let t = tick as f64 * dt;
        out.truth_trajectory.push((t, pose));

        // The turret slews towards its target.
        let target = match stop {
            Some(s) => {
                if (tick - s.start_tick) * 2 < stop_ticks {
                    s.from
                } else {
                    s.to
                }
            }
            None => reference,
        };
        if tick.is_multiple_of(frame_every) {
            pointing_error = (
                gauss(&mut rng) * pointing_sigma,
                gauss(&mut rng) * pointing_sigma,
            );
        }
        if let Some((p, q)) = target_angles(&world, target, &pose, &rig) {
            pan = slew(pan, p + pointing_error.0, slew_step);
            tilt = slew(tilt, q + pointing_error.1, slew_step);
        }

        if tick.is_multiple_of(scan_every) {
            body.set(Body { pose, stamp_s: t });
            out.scans.push(laser.scan().map_err(SurveyError::Laser)?);
        }

        let at = position(&pose);
        let visible = world.visible_cuboids(at, range_m);
        if tick.is_multiple_of(frame_every) {
            out.frame_stamps_s.push(t);
            observe(
                &mut out.observations,
                &mut rng,
                &world,
                &visible,
                &pose,
                (pan, tilt),
                t,
                cfg,
                &camera,
                max_view_cos,
            );
            // The operator's hysteresis, judged at each frame while moving.
            if stop.is_none() {
                let d_ref = visible.iter().find(|v| v.0 == reference).map(|v| v.1);
                let other = visible.iter().find(|v| v.0 != reference);
                if let Some(&(id, d)) = other
                    && d_ref.is_none_or(|r| d + cfg.handover_margin_m <= r)
                {
                    stop = Some(Stop {
                        start_tick: tick,
                        end_tick: tick + stop_ticks,
                        from: reference,
                        to: id,
                    });
                }
            }
        }

        // Motion.
        if let Some(s) = stop {
            if tick + 1 >= s.end_tick {
                out.transitions.push(Transition {
                    start_s: s.start_tick as f64 * dt,
                    end_s: s.end_tick as f64 * dt,
                    from_cuboid: s.from,
                    to_cuboid: s.to,
                });
                reference = s.to;
                stop = None;
            }
        } else {
            let Some(&goal) = route.waypoints.get(segment) else {
                break;
            };
            let to_goal = goal - position(&pose);
            match phase {
                Phase::Turn => {
                    let want = if to_goal.norm() > 1e-9 {
                        to_goal.y.atan2(to_goal.x)
                    } else {
                        heading(&pose)
                    };
                    let h = slew(heading(&pose), want, turn_step);
                    pose = pose2(pose.translation.x, pose.translation.y, h);
                    if angle::difference(want, h).abs() < 1e-9 {
                        phase = Phase::Drive;
                    }
                }
                Phase::Drive => {
                    let left = to_goal.norm();
                    if left <= drive_step {
                        pose = pose2(goal.x, goal.y, heading(&pose));
                        segment += 1;
                        phase = Phase::Turn;
                    } else {
                        let p = position(&pose) + to_goal / left * drive_step;
                        pose = pose2(p.x, p.y, heading(&pose));
                    }
                }
            }
        }
        tick += 1;
    }
    out.duration_s = tick as f64 * dt;
    Ok(out)
}

/// Pan and tilt pointing the camera at the face of `cuboid_id` most facing the camera,
/// from `pose`.
fn target_angles(
    world: &SimWorld,
    cuboid_id: u32,
    pose: &Pose2,
    rig: &RigGeometry,
) -> Option<(f64, f64)> {
    let c = world.markers.cuboid(cuboid_id)?;
    let world_from_turret = lift(pose, 0.0) * rig.base_from_turret;
    let turret_at = world_from_turret.translation.vector;
    let face = c.faces.iter().max_by(|a, b| {
        let facing = |f| {
            let wff = world_from_face(c, f);
            let n = wff.rotation * Vector3::z();
            let v = (turret_at - wff.translation.vector).normalize();
            n.dot(&v)
        };
        facing(a).total_cmp(&facing(b))
    })?;
    let centre = world_from_face(c, face).translation.vector;
    let in_turret = world_from_turret.inverse() * Point3::from(centre);
    Some(aim(&in_turret, &rig.camera_offset_m))
}

/// The observations of one frame, appended in ArUco id order.
#[allow(clippy::too_many_arguments)]
fn observe(
    out: &mut Vec<FaceObservation>,
    rng: &mut StdRng,
    world: &SimWorld,
    visible: &[(u32, f64)],
    pose: &Pose2,
    (pan, tilt): (f64, f64),
    stamp_s: f64,
    cfg: &SurveyConfig,
    camera: &Camera,
    max_view_cos: f64,
) {
    let rig = &cfg.rig;
    let world_from_camera =
        lift(pose, 0.0) * rig.base_from_turret * turret_from_camera(pan, tilt, rig.camera_offset_m);
    let camera_from_world = world_from_camera.inverse();
    let camera_at = world_from_camera.translation.vector;
    let first = out.len();
    for &(id, _) in visible {
        let Some(c) = world.markers.cuboid(id) else {
            continue;
        };
        for f in &c.faces {
            let wff = world_from_face(c, f);
            let n = wff.rotation * Vector3::z();
            let v = camera_at - wff.translation.vector;
            if n.dot(&v) < max_view_cos * v.norm() {
                continue;
            }
            let truth = camera_from_world * wff;
            if !camera.sees(&truth.translation.vector) {
                continue;
            }
            let camera_from_face =
                noisy_observation(rng, &cfg.noise, &truth, &wff, (pan, tilt), rig, pose);
            out.push(FaceObservation {
                stamp_s,
                aruco_id: f.aruco_id,
                camera_from_face,
                pan_rad: pan,
                tilt_rad: tilt,
            });
        }
    }
    out[first..].sort_by_key(|o| o.aruco_id);
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;
    use std::sync::OnceLock;
    use waymark_maps::grid::OccupancyGrid;

    use crate::sim::{demo_building, lab_building};

    /// Robot footprint radius for the collision checks, metres.
    const ROBOT_RADIUS_M: f64 = 0.25;

    fn demo() -> &'static (SimBuilding, SurveyRecording) {
        static CELL: OnceLock<(SimBuilding, SurveyRecording)> = OnceLock::new();
        CELL.get_or_init(|| {
            let b = demo_building();
            let r = record(&b, &demo_route(), &SurveyConfig::default()).unwrap();
            (b, r)
        })
    }

    fn lab() -> &'static (SimBuilding, SurveyRecording) {
        static CELL: OnceLock<(SimBuilding, SurveyRecording)> = OnceLock::new();
        CELL.get_or_init(|| {
            let b = lab_building();
            let r = record(&b, &lab_route(), &SurveyConfig::default()).unwrap();
            (b, r)
        })
    }

    /// True when every cell within `radius` of `p` is free.
    fn clear(grid: &OccupancyGrid, p: Point2<f64>, radius: f64) -> bool {
        let n = (radius / grid.resolution).ceil() as i64;
        (-n..=n).all(|dy| {
            (-n..=n).all(|dx| {
                let q = p + nalgebra::Vector2::new(dx as f64, dy as f64) * grid.resolution;
                (q - p).norm() > radius || grid.cell_at(q).is_some_and(|c| grid.is_free(c))
            })
        })
    }

    #[test]
    fn routes_are_collision_free() {
        for (b, route) in [
            (demo_building(), demo_route()),
            (lab_building(), lab_route()),
        ] {
            for w in route.waypoints.windows(2) {
                let steps = ((w[1] - w[0]).norm() / 0.02).ceil().max(1.0) as usize;
                for i in 0..=steps {
                    let p = w[0] + (w[1] - w[0]) * (i as f64 / steps as f64);
                    assert!(
                        clear(&b.grid, p, ROBOT_RADIUS_M),
                        "{}: ({:.2}, {:.2}) too near a wall",
                        route.site,
                        p.x,
                        p.y
                    );
                }
            }
        }
    }

    fn report(name: &str, r: &SurveyRecording) {
        println!(
            "{name}: {:.1} s, {} scans, {} frames ({:.1}% with observations), {} observations, \
             {} transitions, {} loop closures",
            r.duration_s,
            r.scans.len(),
            r.frame_stamps_s.len(),
            100.0 * r.observed_frame_fraction(),
            r.observations.len(),
            r.transitions.len(),
            r.loop_closures().len()
        );
    }

    fn check_recording(b: &SimBuilding, route: &SurveyRoute, r: &SurveyRecording, min_seen: f64) {
        report(&r.site, r);
        assert_eq!(r.site, route.site);
        // Time-sorted observations, ids known.
        assert!(
            r.observations
                .windows(2)
                .all(|w| w[0].stamp_s <= w[1].stamp_s)
        );
        assert!(
            r.observations
                .iter()
                .all(|o| b.markers.face(o.aruco_id).is_some())
        );
        assert!(
            r.observed_frame_fraction() >= min_seen,
            "{}: {:.3} of frames seen",
            r.site,
            r.observed_frame_fraction()
        );
        // Scans every 0.1 s, on the truth's clock.
        assert!(r.scans.len() > 100);
        for w in r.scans.windows(2) {
            assert!((w[1].stamp_s - w[0].stamp_s - 0.1).abs() < 1e-9);
        }
        assert_eq!(r.scans[0].ranges_m.len(), r.laser_info.beam_count);
        for s in &r.scans {
            assert!(r.true_pose_at(s.stamp_s).is_some());
        }
        // The robot is never in a wall, and ends where the route ends.
        for (t, p) in &r.truth_trajectory {
            assert!(
                clear(&b.grid, position(p), ROBOT_RADIUS_M - 0.01),
                "{t}: in a wall"
            );
        }
        let end = position(&r.truth_trajectory.last().unwrap().1);
        assert!((end - route.waypoints.last().unwrap()).norm() < 1e-9);
        // Every cuboid passed (within 1.2 m) takes part in a transition.
        let in_transitions: HashSet<u32> = r
            .transitions
            .iter()
            .flat_map(|t| [t.from_cuboid, t.to_cuboid])
            .collect();
        for c in &b.markers.cuboids {
            let passed = r
                .truth_trajectory
                .iter()
                .any(|(_, p)| (position(p) - c.floor_position()).norm() < 1.2);
            if passed {
                assert!(
                    in_transitions.contains(&c.id),
                    "{}: cuboid {} passed",
                    r.site,
                    c.id
                );
            }
        }
        // Transitions: ordered, stopped, and both cuboids seen in the stop.
        for t in &r.transitions {
            assert!((t.end_s - t.start_s - 1.5).abs() < 1e-9);
            let seen = |id: u32| {
                r.observations.iter().any(|o| {
                    (t.start_s..=t.end_s).contains(&o.stamp_s)
                        && b.markers.face(o.aruco_id).map(|f| f.0.id) == Some(id)
                })
            };
            assert!(
                seen(t.to_cuboid),
                "{}: {t:?} never sees the new cuboid",
                r.site
            );
            let (a, z) = (
                r.true_pose_at(t.start_s).unwrap(),
                r.true_pose_at(t.end_s).unwrap(),
            );
            assert!(
                (position(&a) - position(&z)).norm() < 1e-9,
                "moved in a stop"
            );
        }
        assert!(!r.loop_closures().is_empty(), "{}: no loop closure", r.site);
        assert_eq!(r.templates.len(), b.markers.cuboids.len());
    }

    #[test]
    fn demo_recording_covers_the_building() {
        let (b, r) = demo();
        // The demo building's two-face cuboids hang over the corridors' centre lines,
        // 3.2–3.5 m apart (placed for the wearer's camera): passing under one, the robot
        // sees neither face (both beyond 65°). The survey keeps the paper's protocol —
        // the turret stays on the reference until another cuboid is 20 cm nearer, even
        // while the reference is overhead — so it passes under a cuboid every 3.4 m:
        // about 61 % of frames see a face (73 % at the paper's 5 m spacing, with fewer
        // cuboids to pass under); the lab, built for it, sees more than 95 %.
        check_recording(b, &demo_route(), r, 0.58);
    }

    #[test]
    fn lab_recording_covers_the_lab() {
        let (b, r) = lab();
        check_recording(b, &lab_route(), r, 0.95);
    }

    /// The base pose recovered from one observation errs like the paper's raw ±15 cm.
    #[test]
    fn recovered_pose_errors_follow_the_paper() {
        for (b, r) in [demo(), lab()] {
            let mut pos = Vec::new();
            let mut head = Vec::new();
            let mut exact = 0;
            for o in &r.observations {
                let (c, f) = b.markers.face(o.aruco_id).unwrap();
                let truth = r.true_pose_at(o.stamp_s).unwrap();
                let (dp, dh) = recovered_error(
                    &world_from_face(c, f),
                    &o.camera_from_face,
                    o.pan_rad,
                    o.tilt_rad,
                    &r.rig,
                    &truth,
                );
                exact += usize::from(dp < 1e-9);
                pos.push(dp);
                head.push(dh.to_degrees());
            }
            let stats = |v: &mut Vec<f64>| {
                v.sort_by(f64::total_cmp);
                let mean = v.iter().sum::<f64>() / v.len() as f64;
                let rms = (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
                (mean, rms, v[v.len() * 95 / 100], v[v.len() - 1])
            };
            let (pm, pr, p95, pmax) = stats(&mut pos);
            let (hm, hr, h95, hmax) = stats(&mut head);
            println!(
                "{}: {} observations; position error mean {:.3} m, rms {pr:.3}, p95 {p95:.3}, \
                 max {pmax:.3}; heading error mean {hm:.2}°, rms {hr:.2}, p95 {h95:.2}, max \
                 {hmax:.2}; {exact} noise-free fallbacks",
                r.site,
                pos.len(),
                pm
            );
            assert!((0.02..0.09).contains(&pm), "mean {pm}");
            assert!(pmax <= 0.15 + 1e-9 && p95 < 0.15);
            assert!((0.5..3.0).contains(&hr), "heading rms {hr}");
            assert!(hmax <= 6.0 + 1e-9);
            assert!(exact * 100 < pos.len());
        }
    }

    #[test]
    fn aim_puts_the_target_on_the_optical_axis() {
        let rig = RigGeometry::default();
        for target in [
            Point3::new(3.0, 1.0, 1.3),
            Point3::new(-1.0, -2.0, 0.5),
            Point3::new(0.5, 0.2, 2.0),
        ] {
            let (pan, tilt) = aim(&target, &rig.camera_offset_m);
            let in_camera = turret_from_camera(pan, tilt, rig.camera_offset_m).inverse() * target;
            assert!(in_camera.z > 0.0);
            assert!(
                in_camera.x.hypot(in_camera.y) < 1e-9 * in_camera.z.max(1.0),
                "{in_camera}"
            );
        }
    }

    #[test]
    fn templates_are_relative_to_the_first_face() {
        let b = demo_building();
        let c = b.markers.cuboid(7).unwrap();
        let t = cuboid_template(c);
        assert_eq!(t.id, 7);
        assert_eq!(t.faces.len(), 4);
        assert_eq!(t.faces[0].1, 0.0);
        for ((id, yaw), f) in t.faces.iter().zip(&c.faces) {
            assert_eq!(*id, f.aruco_id);
            let back = angle::normalize(yaw + c.faces[0].normal_yaw_rad);
            assert!(angle::difference(back, f.normal_yaw_rad).abs() < 1e-12);
        }
    }

    #[test]
    fn recording_is_reproducible_for_a_seed() {
        let b = lab_building();
        let mut route = lab_route();
        route.waypoints.truncate(3);
        let cfg = SurveyConfig::default();
        let (x, y) = (
            record(&b, &route, &cfg).unwrap(),
            record(&b, &route, &cfg).unwrap(),
        );
        assert_eq!(x.observations, y.observations);
        assert_eq!(x.transitions, y.transitions);
        assert_eq!(x.truth_trajectory, y.truth_trajectory);
        let bits = |r: &SurveyRecording| {
            r.scans
                .iter()
                .flat_map(|s| s.ranges_m.iter().map(|v| v.to_bits()))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&x), bits(&y));
        let other = record(&b, &route, &SurveyConfig { seed: 7, ..cfg }).unwrap();
        assert_ne!(x.observations, other.observations);
    }

    #[test]
    fn bad_configs_and_routes_are_refused() {
        let b = lab_building();
        for cfg in [
            SurveyConfig {
                scan_hz: 7.0,
                ..SurveyConfig::default()
            },
            SurveyConfig {
                speed_m_s: 0.0,
                ..SurveyConfig::default()
            },
            SurveyConfig {
                horizontal_fov_deg: 200.0,
                ..SurveyConfig::default()
            },
        ] {
            assert!(matches!(
                record(&b, &lab_route(), &cfg),
                Err(SurveyError::InvalidConfig { .. })
            ));
        }
        let empty = SurveyRoute {
            waypoints: Vec::new(),
            ..lab_route()
        };
        assert!(matches!(
            record(&b, &empty, &SurveyConfig::default()),
            Err(SurveyError::EmptyRoute)
        ));
    }
}
