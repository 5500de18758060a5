//! The marker tracker: pose from ArUco face observations, the turret kept on the
//! nearest cuboid, a search sweep when markers are lost, and a self-healing map.
//!
//! Pure and clocked by stamps: no threads, no devices. Each camera frame, the caller
//! passes the frame's time and the faces detected in it ([`FaceObservation`]: a
//! detection plus the turret's pan and tilt at that frame) to
//! [`MarkerTracker::observe`], which answers with a [`TrackerOutput`]: the pose to
//! publish (if any), the turret command and the status. The OpenCV glue (camera,
//! detector, serial turret) feeds it from outside.
//!
//! * **Pose** from each observation whose face is in the database, by composing frames
//!   ([`world_from_base_observed`]) and projecting to the floor; several faces in one
//!   frame are all fused.
//! * **Smoothing** by a constant-velocity Kalman filter ([`filter`]) with range-dependent
//!   measurement noise and a χ² gate; re-initialised after a gap of `reinit_gap_s`, or
//!   when `reinit_after_frames` consecutive frames are all outside the gate (a hand-over
//!   jump that persists).
//! * **Keeping the nearest marker in view** ([`select`]): of the cuboids with a face
//!   the camera can detect from the pose ([`Detection`], the model placement uses), the
//!   tracked one is kept until another comes `handover_margin_m` closer; the turret points at its face most
//!   facing the wearer ([`pointing::aim`]) from the filtered pose.
//! * **Search** ([`sweep`]): after `lost_after_s` without an accepted measurement the
//!   status is [`TrackerStatus::Searching`], no pose is published and the turret sweeps
//!   360° at one or more tilt rows, starting toward the last known marker.
//! * **Self-healing map** ([`health`]): faces seen where the database says they are not
//!   become [`Suspect`]s and are excluded from localization until
//!   [`MarkerTracker::confirm`] or [`MarkerTracker::accept_moved`]; a cuboid with a
//!   suspect face is no longer chosen for the turret. A face aimed at and not seen counts
//!   towards [`Missing`] only in frames searched whole ([`FrameSearch`]): a
//!   region-of-interest crop is no evidence of absence.
//!
//! A published pose carries the stamp of the measurement it was updated with (the
//! camera frame's time), so its age is known; none older than `max_age_s` is ever
//! published, and [`MarkerTracker::latest`] applies the same limit later.

pub mod filter;
pub mod health;
pub mod select;
pub mod sweep;

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};
use waymark_maps::angle;
use waymark_maps::markers::{Cuboid, MarkerDb, world_from_face};
use waymark_maps::placement::detection::Detection;
use waymark_maps::pointing;
use waymark_maps::pose::{Pose2, Pose3, PoseEstimate, heading, lift, pose2, project_to_floor};
use waymark_maps::survey::{
    FaceObservation, RigGeometry, base_from_camera, world_from_base_observed,
};

pub use filter::{FilterConfig, NoiseModel, PoseFilter, Update};
pub use health::{HealthConfig, MapHealth, Missing, Suspect, Verdict};
pub use sweep::{SweepConfig, SweepPattern, SweepStep};

use crate::localizer::sim::tracking_range_m;

/// Settings of the [`MarkerTracker`] (all have defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// The tracked cuboid is kept until another comes this much closer, metres
    /// (default 0.2, the paper's hysteresis).
    pub handover_margin_m: f64,
    /// Cuboids farther than this are not tracked, metres; `None` takes the tracking
    /// range of the database's marker size (4.25 m for 20 cm markers).
    pub tracking_range_m: Option<f64>,
    /// Without an accepted measurement for this long, the tracker searches, seconds
    /// (default 0.3). The time the turret spends slewing to the tracked cuboid does not
    /// count (see `slew_budget_s`).
    pub lost_after_s: f64,
    /// While the turret slews to the cuboid it is told to keep in view (a hand-over, a
    /// re-acquisition, a quick turn of the head) the camera cannot see it yet: the loss
    /// timer (`lost_after_s`) starts again when the turret has arrived, and the tracker
    /// coasts — publishing no pose — meanwhile, for at most this long, seconds (default
    /// 1.0: the longest swing, half a turn, takes about 0.7 s at 300°/s). Without it a
    /// slow frame rate turns every hand-over into a search: the turret is sent sweeping
    /// before it reached the new cuboid, finds the old one, hands over again.
    pub slew_budget_s: f64,
    /// No pose older than this is published, seconds (default 0.5).
    pub max_age_s: f64,
    /// After a gap this long the filter restarts at the next measurement, seconds
    /// (default 1.0).
    pub reinit_gap_s: f64,
    /// Consecutive frames whose measurements are all outside the gate before the filter
    /// restarts at the newest of them (default 6).
    pub reinit_after_frames: u32,
    /// Re-acquisition gate: after a gap, a pose farther from the last accepted one than
    /// the wearer could have walked (`max_speed_m_s` × the gap + `jump_margin_m`) is
    /// not believed at once (a misread id, a wrong face): it needs
    /// `confirm_jump_frames` consecutive frames that agree (within 0.5 m) — a real
    /// relocation. Metres per second (default 2.0).
    pub max_speed_m_s: f64,
    /// See `max_speed_m_s`, metres (default 1.0).
    pub jump_margin_m: f64,
    /// See `max_speed_m_s` (default 3).
    pub confirm_jump_frames: u32,
    /// After the filter (re)starts, no pose is published until this many frames in a row
    /// have had an accepted measurement (default 2): one frame is never enough to trust
    /// a fresh start (a misread id, the wrong side of the planar ambiguity); a second
    /// that passes the gate is.
    pub confirm_after_init_frames: u32,
    /// The Kalman filter.
    pub filter: FilterConfig,
    /// The search sweep.
    pub sweep: SweepConfig,
    /// The map health checks.
    pub health: HealthConfig,
    /// When the camera detects a face (the model placement counts coverage with): a
    /// cuboid none of whose faces is detectable from the wearer's position is not kept
    /// in view — under a corridor cuboid both faces are edge-on, and the turret turns to
    /// the next one.
    pub detection: Detection,
    /// A cuboid behind the wearer (more than 90° from the heading) counts this much
    /// farther when choosing which to keep in view, metres (default 4.25: one behind is
    /// taken only when none ahead is in range; 0: nearest first, the paper's rule).
    /// Walking under corridor cuboids, nearest first turns the turret round twice per
    /// cuboid ([`select::choose_cuboid_ahead`]).
    pub behind_penalty_m: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            handover_margin_m: 0.2,
            tracking_range_m: None,
            lost_after_s: 0.3,
            slew_budget_s: 1.0,
            max_age_s: 0.5,
            reinit_gap_s: 1.0,
            reinit_after_frames: 6,
            max_speed_m_s: 2.0,
            jump_margin_m: 1.0,
            confirm_jump_frames: 3,
            confirm_after_init_frames: 2,
            filter: FilterConfig::default(),
            sweep: SweepConfig::default(),
            health: HealthConfig::default(),
            detection: Detection::default(),
            behind_penalty_m: 4.25,
        }
    }
}

/// After a hand-over, the new cuboid is kept this long while it stays admissible and in
/// range, seconds: at a junction the turning wearer's heading sweeps cuboids from ahead
/// to behind one after another (three hand-overs in half a second were seen in the
/// rig-sim), and every hand-over swings the turret away from what it sees. Walking at
/// 1 m/s under cuboids 3.5 m apart, hand-overs come every 3.5 s.
const HANDOVER_DWELL_S: f64 = 1.0;

/// A turret this far from the command aimed at the tracked cuboid is slewing to it
/// (radians, 5°: within it a 20 cm face at 1 m is still in a 60° view).
const SLEWING_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// The turret counts as on its aim within this angle, radians (2°).
const AIM_SETTLED_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// True when the turret at `(pan, tilt)` is within `tol_rad` of `command` on both axes.
fn on_aim((pan_rad, tilt_rad): (f64, f64), command: &TurretCommand, tol_rad: f64) -> bool {
    angle::difference(pan_rad, command.pan_rad).abs() <= tol_rad
        && (tilt_rad - command.tilt_rad).abs() <= tol_rad
}

/// What the caller knows about a frame besides its detections.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameState {
    /// The turret's pan and tilt at the frame, radians; `None`: unknown (taken as on the
    /// last command).
    pub turret: Option<(f64, f64)>,
    /// The frame shows nothing at all (a covered or failed lens: no contrast).
    pub blind: bool,
    /// How much of the frame the detector searched.
    pub searched: FrameSearch,
}

/// What the tracker is doing.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum TrackerStatus {
    /// No marker seen yet and not searching yet (before the first frame).
    Starting,
    /// This frame gave an accepted measurement; the turret holds `cuboid`.
    Tracking {
        /// The cuboid kept in view.
        cuboid: u32,
    },
    /// No accepted measurement this frame, but one within `lost_after_s`: the turret
    /// keeps pointing at `cuboid` from the predicted pose; no pose is published.
    Coasting {
        /// The cuboid kept in view.
        cuboid: u32,
        /// The time of the last accepted measurement, seconds.
        since_s: f64,
    },
    /// No marker for `lost_after_s`: the turret sweeps; no pose is published.
    Searching {
        /// When the search began, seconds.
        since_s: f64,
    },
}

/// Where to point the turret.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TurretCommand {
    /// Pan, radians in `(−π, π]`, counter-clockwise from the base's forward x (the
    /// turret backend maps it to the firmware's 10°..350°).
    pub pan_rad: f64,
    /// Tilt, radians, positive up (the turret backend clamps it).
    pub tilt_rad: f64,
    /// The sweep step, while searching.
    pub sweep: Option<SweepStep>,
}

/// What happened in one frame, as plain counters and flags.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackerFlags {
    /// Measurements fused into the filter.
    pub fused: usize,
    /// Measurements outside the χ² gate.
    pub outliers_rejected: usize,
    /// Observations older than `max_age_s` or older than the filter, dropped.
    pub stale_dropped: usize,
    /// Observations of ids not in the database.
    pub unknown_ids: usize,
    /// Observations of suspect faces, not used for localization.
    pub excluded: usize,
    /// Observations of faces beyond the tracking range, not used for localization.
    pub beyond_range: usize,
    /// Re-acquisitions farther than the wearer could have walked, held back until
    /// confirmed by consecutive frames.
    pub implausible_jumps: usize,
    /// The filter (re)started this frame.
    pub reinitialised: bool,
    /// The tracked cuboid changed this frame (not counting the first acquisition).
    pub handed_over: bool,
    /// Faces that became suspect this frame, as ArUco ids.
    pub new_suspects: Vec<u32>,
    /// Faces reported missing this frame, as ArUco ids.
    pub new_missing: Vec<u32>,
    /// Two cuboids in this frame disagree with the database and nothing tells which is
    /// right (no confident filter, no third cuboid); neither is excluded.
    pub map_inconsistent: bool,
}

/// The tracker's answer to one frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackerOutput {
    /// The frame's time, seconds.
    pub frame_stamp_s: f64,
    /// The pose to publish, if this frame updated it (never while searching or stale).
    pub pose: Option<PoseEstimate>,
    /// Age of `pose` at the frame's time, seconds.
    pub pose_age_s: Option<f64>,
    /// The turret command.
    pub turret: TurretCommand,
    /// The status after this frame.
    pub status: TrackerStatus,
    /// What happened.
    pub flags: TrackerFlags,
}

/// How much of a camera frame the detector searched: what the absence of a face from
/// the frame's observations means.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameSearch {
    /// The whole frame: a face that is not among the observations was not in view (or
    /// not detectable). The only kind of frame that counts towards a face being
    /// missing.
    #[default]
    Whole,
    /// Only a crop (the detector's region of interest around the previous detections):
    /// a face outside it may well be in view, so its absence says nothing.
    Crop,
}

/// One usable observation, resolved against the database.
#[derive(Clone, Copy, Debug)]
struct Measurement {
    cuboid: u32,
    aruco_id: u32,
    stamp_s: f64,
    floor: Pose2,
    range_m: f64,
    observation: FaceObservation,
    expected: Pose3,
}

/// The marker tracker (see the module docs).
#[derive(Clone, Debug)]
pub struct MarkerTracker {
    db: MarkerDb,
    rig: RigGeometry,
    cfg: TrackerConfig,
    range_m: f64,
    filter: Option<PoseFilter>,
    last_accepted_s: Option<f64>,
    tracked: Option<u32>,
    search: Option<(f64, SweepPattern)>,
    rejected_streak: u32,
    /// A re-acquisition held back by the plausibility gate: the pose, and how many
    /// consecutive frames agreed with it.
    pending_jump: Option<(Pose2, u32)>,
    /// Consecutive frames with an accepted measurement since the filter (re)started.
    accepted_frames_since_init: u32,
    last_published: Option<PoseEstimate>,
    health: MapHealth,
    command: TurretCommand,
    /// The face the last command aimed at from a confident pose, and that pose.
    /// The face the last command aimed at: cuboid, face, from where, and the command.
    aimed: Option<(u32, u32, Point2<f64>, TurretCommand)>,
    /// When the tracker last handed over.
    handed_over_s: Option<f64>,
    /// A slew away from the turret's aim will be waited for (see `slew_budget_s`).
    slew_armed: bool,
    /// The turret is slewing to the tracked cuboid, since this frame's stamp.
    slewing_since_s: Option<f64>,
    /// When the turret last arrived at the tracked cuboid after a slew: the loss timer
    /// counts from here when this is later than the last accepted measurement.
    arrived_s: Option<f64>,
    status: TrackerStatus,
}

impl MarkerTracker {
    /// A tracker for the cuboids of `db` seen by a camera on `rig`.
    pub fn new(db: MarkerDb, rig: RigGeometry, cfg: TrackerConfig) -> Self {
        let range_m = cfg
            .tracking_range_m
            .unwrap_or_else(|| tracking_range_m(db.marker_length_m));
        Self {
            health: MapHealth::new(cfg.health),
            range_m,
            db,
            rig,
            cfg,
            filter: None,
            last_accepted_s: None,
            tracked: None,
            search: None,
            rejected_streak: 0,
            pending_jump: None,
            accepted_frames_since_init: 0,
            last_published: None,
            command: TurretCommand {
                pan_rad: 0.0,
                tilt_rad: 0.0,
                sweep: None,
            },
            aimed: None,
            handed_over_s: None,
            slew_armed: true,
            slewing_since_s: None,
            arrived_s: None,
            status: TrackerStatus::Starting,
        }
    }

    /// The marker database in use (changed by [`MarkerTracker::accept_moved`]).
    pub fn db(&self) -> &MarkerDb {
        &self.db
    }

    /// The status after the last frame.
    pub fn status(&self) -> TrackerStatus {
        self.status
    }

    /// The cuboid kept in view, if any.
    pub fn tracked(&self) -> Option<u32> {
        self.tracked
    }

    /// The filter, if running.
    pub fn filter(&self) -> Option<&PoseFilter> {
        self.filter.as_ref()
    }

    /// The last published pose if it is no older than `max_age_s` at `now_s` and the
    /// tracker is not searching.
    pub fn latest(&self, now_s: f64) -> Option<PoseEstimate> {
        if matches!(self.status, TrackerStatus::Searching { .. }) {
            return None;
        }
        self.last_published
            .filter(|p| p.age_s(now_s) <= self.cfg.max_age_s)
    }

    /// The faces excluded from localization, with their evidence, sorted.
    pub fn suspects(&self) -> Vec<Suspect> {
        self.health.suspects()
    }

    /// Faces not seen from several positions where they should have been visible.
    pub fn missing(&self) -> Vec<Missing> {
        self.health.missing()
    }

    /// The operator confirms that the faces with `aruco_id` are where the database says:
    /// they are re-admitted (suspect or missing). Returns whether any was.
    pub fn confirm(&mut self, aruco_id: u32) -> bool {
        self.health.confirm(aruco_id) > 0
    }

    /// The operator accepts that the cuboid carrying suspect face `aruco_id` was moved:
    /// the whole cuboid is moved in the database by the floor motion (translation and
    /// yaw) that takes the face's database pose to where it was seen, and its faces are
    /// re-admitted. Returns the updated cuboid, or `None` if no such face is suspect.
    ///
    /// This is for a moved cuboid; for swapped labels (two ids exchanged) the operator
    /// should re-survey or fix the database, as moving either cuboid would be wrong.
    pub fn accept_moved(&mut self, aruco_id: u32) -> Option<Cuboid> {
        let s = self
            .health
            .suspects()
            .into_iter()
            .find(|s| s.aruco_id == aruco_id)?;
        let motion = project_to_floor(&(s.observed_world_from_face * s.expected.inverse()));
        let dyaw = heading(&motion);
        let e = s.expected.translation.vector;
        let o = s.observed_world_from_face.translation.vector;
        let cuboid = self.db.cuboids.iter_mut().find(|c| c.id == s.cuboid)?;
        let rel = Point2::new(cuboid.position.x - e.x, cuboid.position.y - e.y);
        let rotated = nalgebra::Rotation2::new(dyaw) * rel;
        cuboid.position = Point3::new(
            o.x + rotated.x,
            o.y + rotated.y,
            cuboid.position.z + (o.z - e.z),
        );
        for f in &mut cuboid.faces {
            f.normal_yaw_rad = angle::normalize(f.normal_yaw_rad + dyaw);
        }
        let updated = cuboid.clone();
        self.health.forget_cuboid(s.cuboid);
        Some(updated)
    }

    fn resolve(&self, o: &FaceObservation) -> Option<Measurement> {
        let (cuboid, face) = if self.db.id_reuse_separation_m.is_some() {
            let near = self.filter.as_ref()?.pose();
            self.db
                .face_near(o.aruco_id, Point2::from(near.translation.vector))?
        } else {
            self.db.face(o.aruco_id)?
        };
        let expected = world_from_face(cuboid, face);
        let floor = project_to_floor(&world_from_base_observed(o, &expected, &self.rig));
        Some(Measurement {
            cuboid: cuboid.id,
            aruco_id: o.aruco_id,
            stamp_s: o.stamp_s,
            floor,
            range_m: o.camera_from_face.translation.vector.norm(),
            observation: *o,
            expected,
        })
    }

    /// The face's world pose seen from a reference base pose.
    fn seen_face(&self, reference: &Pose2, m: &Measurement) -> Pose3 {
        lift(reference, 0.0)
            * base_from_camera(&self.rig, m.observation.pan_rad, m.observation.tilt_rad)
            * m.observation.camera_from_face
    }

    fn poses_agree(&self, a: &Pose2, b: &Pose2) -> bool {
        let h = &self.cfg.health;
        (a.translation.vector - b.translation.vector).norm() <= h.residual_m
            && angle::difference(heading(a), heading(b)).abs().to_degrees() <= h.residual_deg
    }

    /// The reference base pose for checking `m`: the confident filter's prediction, or
    /// the agreement of at least two other cuboids in the frame.
    fn reference_for(&self, m: &Measurement, frame: &[Measurement]) -> Option<Pose2> {
        if let Some(f) = &self.filter {
            let fresh = self
                .last_accepted_s
                .is_some_and(|t| m.stamp_s - t <= self.cfg.reinit_gap_s);
            if fresh && f.predicted_position_sigma_m(m.stamp_s) < self.cfg.health.reference_sigma_m
            {
                return Some(f.predicted_pose(m.stamp_s));
            }
        }
        // One pose per other cuboid (its nearest face).
        let mut others: Vec<&Measurement> = Vec::new();
        for o in frame.iter().filter(|o| o.cuboid != m.cuboid) {
            if !others.iter().any(|p| p.cuboid == o.cuboid) {
                others.push(o);
            }
        }
        if others.len() < 2 {
            return None;
        }
        let all_agree = others
            .iter()
            .all(|a| others.iter().all(|b| self.poses_agree(&a.floor, &b.floor)));
        if !all_agree {
            return None;
        }
        let n = others.len() as f64;
        let x = others.iter().map(|o| o.floor.translation.x).sum::<f64>() / n;
        let y = others.iter().map(|o| o.floor.translation.y).sum::<f64>() / n;
        let (s, c) = others.iter().fold((0.0, 0.0), |(s, c), o| {
            let (si, ci) = heading(&o.floor).sin_cos();
            (s + si, c + ci)
        });
        Some(pose2(x, y, s.atan2(c)))
    }

    /// The re-acquisition gate (see [`TrackerConfig::max_speed_m_s`]): true when `m`
    /// may restart the filter now.
    fn reacquisition_is_plausible(&mut self, m: &Measurement) -> bool {
        let (Some(f), Some(t)) = (&self.filter, self.last_accepted_s) else {
            self.pending_jump = None;
            return true;
        };
        let last = f.predicted_pose(t);
        let allowed = self.cfg.max_speed_m_s * (m.stamp_s - t).max(0.0) + self.cfg.jump_margin_m;
        if (m.floor.translation.vector - last.translation.vector).norm() <= allowed {
            self.pending_jump = None;
            return true;
        }
        let agreeing = match self.pending_jump {
            Some((p, n)) if (p.translation.vector - m.floor.translation.vector).norm() < 0.5 => {
                n + 1
            }
            _ => 1,
        };
        if agreeing >= self.cfg.confirm_jump_frames {
            self.pending_jump = None;
            true
        } else {
            self.pending_jump = Some((m.floor, agreeing));
            false
        }
    }

    /// Processes one camera frame at `frame_stamp_s` with the faces detected in it (the
    /// whole frame searched, the turret taken as settled on the last command, the camera
    /// as seeing).
    pub fn observe(
        &mut self,
        frame_stamp_s: f64,
        observations: &[FaceObservation],
    ) -> TrackerOutput {
        self.observe_frame(frame_stamp_s, observations, FrameState::default())
    }

    /// [`observe`](Self::observe) for a frame of which the detector searched
    /// `searched`: a face aimed at and not observed counts towards it being missing only
    /// when the whole frame was searched (a region-of-interest crop shows only the
    /// markers around the previous detections, not the cuboid a hand-over just turned
    /// the turret to).
    pub fn observe_searched(
        &mut self,
        frame_stamp_s: f64,
        observations: &[FaceObservation],
        searched: FrameSearch,
    ) -> TrackerOutput {
        self.observe_frame(
            frame_stamp_s,
            observations,
            FrameState {
                searched,
                ..FrameState::default()
            },
        )
    }

    /// [`MarkerTracker::observe`] with what the caller knows about the frame: a face the
    /// last command aimed at and the frame does not show counts as a miss (towards
    /// [`Missing`]) only when the whole frame was searched ([`FrameSearch`]), the turret
    /// had reached the aim, the camera could see (a covered lens shows nothing, which
    /// proves nothing), and the face is detectable from the pose ([`Detection`]).
    pub fn observe_frame(
        &mut self,
        frame_stamp_s: f64,
        observations: &[FaceObservation],
        state: FrameState,
    ) -> TrackerOutput {
        let mut flags = TrackerFlags::default();
        let filter_stamp = self.filter.as_ref().map(PoseFilter::stamp_s);
        let mut frame: Vec<Measurement> = Vec::new();
        for o in observations {
            let too_old = frame_stamp_s - o.stamp_s > self.cfg.max_age_s
                || filter_stamp.is_some_and(|t| o.stamp_s < t)
                || !o.stamp_s.is_finite();
            if too_old {
                flags.stale_dropped += 1;
                continue;
            }
            match self.resolve(o) {
                Some(m) => frame.push(m),
                None => flags.unknown_ids += 1,
            }
        }
        frame.sort_by(|a, b| {
            a.stamp_s
                .total_cmp(&b.stamp_s)
                .then(a.range_m.total_cmp(&b.range_m))
        });

        // Missing faces: the last command aimed at a face that this frame, searched
        // whole, does not show.
        if let Some((cuboid, aruco_id, from, command)) = self.aimed.take() {
            let shown = observations.iter().any(|o| o.aruco_id == aruco_id);
            let settled = state
                .turret
                .is_none_or(|turret| on_aim(turret, &command, AIM_SETTLED_RAD));
            if !shown
                && state.searched == FrameSearch::Whole
                && settled
                && !state.blind
                && self
                    .health
                    .aimed_but_unseen(cuboid, aruco_id, from, frame_stamp_s)
            {
                flags.new_missing.push(aruco_id);
                tracing::warn!(
                    aruco_id,
                    cuboid,
                    "marker face not seen where it should be visible"
                );
            }
        }
        for m in &frame {
            self.health.seen(m.cuboid, m.aruco_id);
        }

        // Faces beyond the tracking range are neither used nor checked: the detector
        // finds 20 cm faces at 13 m, with pose errors of a metre (a re-acquisition from
        // one put the wearer 1 m off) and beyond the health check's residual limits (a
        // sound cuboid ahead was made suspect from across the building).
        let range_m = self.range_m;
        let beyond = frame.iter().filter(|m| m.range_m > range_m).count();
        flags.beyond_range += beyond;
        frame.retain(|m| m.range_m <= range_m);

        // Map health: check each face against a reference that is not itself.
        let mut admitted: Vec<Measurement> = Vec::new();
        for m in &frame {
            if let Some(reference) = self.reference_for(m, &frame) {
                let seen = self.seen_face(&reference, m);
                if self
                    .health
                    .check(m.cuboid, m.aruco_id, &seen, &m.expected, m.stamp_s)
                    == Verdict::BecameSuspect
                {
                    flags.new_suspects.push(m.aruco_id);
                    tracing::warn!(
                        aruco_id = m.aruco_id,
                        cuboid = m.cuboid,
                        "marker face seen away from its database pose; excluded until confirmed"
                    );
                }
            }
            if self.health.is_excluded(m.cuboid, m.aruco_id) {
                flags.excluded += 1;
            } else {
                admitted.push(*m);
            }
        }
        if admitted.len() >= 2 {
            let first = admitted[0];
            let no_filter_reference = self.reference_for(&first, &[]).is_none();
            if no_filter_reference
                && admitted
                    .iter()
                    .any(|m| m.cuboid != first.cuboid && !self.poses_agree(&m.floor, &first.floor))
            {
                flags.map_inconsistent = true;
            }
        }

        // The filter.
        let mut accepted: Option<Measurement> = None;
        let mut rejected: Option<Measurement> = None;
        for m in &admitted {
            let gap = self
                .last_accepted_s
                .is_none_or(|t| m.stamp_s - t > self.cfg.reinit_gap_s);
            match self.filter.as_mut() {
                Some(f) if !gap => match f.update(&m.floor, m.range_m, m.stamp_s) {
                    Update::Accepted { .. } => {
                        flags.fused += 1;
                        accepted = accepted.or(Some(*m));
                    }
                    Update::Rejected { .. } => {
                        flags.outliers_rejected += 1;
                        rejected = rejected.or(Some(*m));
                    }
                },
                _ => {
                    if !self.reacquisition_is_plausible(m) {
                        flags.implausible_jumps += 1;
                        continue;
                    }
                    self.filter = Some(PoseFilter::new(
                        self.cfg.filter,
                        &m.floor,
                        m.range_m,
                        m.stamp_s,
                    ));
                    flags.reinitialised = true;
                    flags.fused += 1;
                    accepted = Some(*m);
                    self.last_accepted_s = Some(m.stamp_s);
                }
            }
            if accepted.is_some() {
                self.last_accepted_s =
                    Some(m.stamp_s.max(self.last_accepted_s.unwrap_or(m.stamp_s)));
            }
        }
        if accepted.is_some() {
            self.rejected_streak = 0;
        } else if let Some(m) = rejected {
            self.rejected_streak += 1;
            if self.rejected_streak >= self.cfg.reinit_after_frames {
                self.filter = Some(PoseFilter::new(
                    self.cfg.filter,
                    &m.floor,
                    m.range_m,
                    m.stamp_s,
                ));
                self.last_accepted_s = Some(m.stamp_s);
                self.rejected_streak = 0;
                flags.reinitialised = true;
                flags.fused += 1;
                accepted = Some(m);
            }
        }

        // Which cuboid to keep in view. The loss timer waits while the turret slews to
        // the tracked cuboid (it cannot see it yet), for at most the slew budget.
        let slewing = self.slewing(frame_stamp_s, state.turret);
        let timer_from = match (self.last_accepted_s, self.arrived_s) {
            (Some(accepted), Some(arrived)) => Some(accepted.max(arrived)),
            (accepted, _) => accepted,
        };
        let fresh =
            slewing || timer_from.is_some_and(|t| frame_stamp_s - t <= self.cfg.lost_after_s);
        if fresh && let Some(f) = &self.filter {
            let position = Point2::from(f.predicted_pose(frame_stamp_s).translation.vector);
            let health = &self.health;
            let db = &self.db;
            let detection = &self.cfg.detection;
            // A cuboid with a suspect face is in doubt as a whole: never pointed at; nor
            // is one whose faces the camera cannot detect from here.
            let admissible = |id: u32| {
                !health.has_missing_face(id)
                    && db.cuboid(id).is_some_and(|c| {
                        c.faces
                            .iter()
                            .all(|fc| !health.is_excluded(id, fc.aruco_id))
                            && detection.sees_cuboid(position, c, db.marker_length_m)
                    })
            };
            let heading = heading(&f.predicted_pose(frame_stamp_s));
            let camera = Point3::new(
                position.x,
                position.y,
                self.rig.base_from_turret.translation.z,
            );
            let chosen = select::choose_cuboid_ahead(
                &self.db,
                camera,
                (self.cfg.behind_penalty_m > 0.0).then_some((heading, self.cfg.behind_penalty_m)),
                self.tracked,
                self.range_m,
                // Right after a hand-over the new cuboid is kept while it is usable:
                // turning at a junction, the heading sweeps cuboids from ahead to
                // behind one after another, and each hand-over swings the turret.
                if self
                    .handed_over_s
                    .is_some_and(|t| frame_stamp_s - t < HANDOVER_DWELL_S)
                {
                    f64::INFINITY
                } else {
                    self.cfg.handover_margin_m
                },
                admissible,
            )
            .map(|c| c.0)
            .or_else(|| accepted.map(|m| m.cuboid).filter(|&c| admissible(c)));
            if self.tracked.is_some() && chosen.is_some() && chosen != self.tracked {
                flags.handed_over = true;
                self.handed_over_s = Some(frame_stamp_s);
                self.slew_armed = true;
            }
            // A tracked cuboid that became inadmissible is dropped even without a
            // replacement in range.
            self.tracked = chosen.or(self.tracked.filter(|&c| admissible(c)));
        }

        // Status and turret.
        self.status = match (accepted, fresh, self.tracked) {
            (Some(m), _, tracked) => TrackerStatus::Tracking {
                cuboid: tracked.unwrap_or(m.cuboid),
            },
            (None, true, Some(cuboid)) => TrackerStatus::Coasting {
                cuboid,
                since_s: self.last_accepted_s.unwrap_or(frame_stamp_s),
            },
            _ => {
                let since_s = match &self.search {
                    Some((since, _)) => *since,
                    None => frame_stamp_s,
                };
                TrackerStatus::Searching { since_s }
            }
        };
        self.command = match self.status {
            TrackerStatus::Tracking { cuboid } | TrackerStatus::Coasting { cuboid, .. } => {
                self.search = None;
                let command = self.aim_at(cuboid, frame_stamp_s).unwrap_or(self.command);
                self.aimed = self.confident_aim(cuboid, frame_stamp_s, command);
                // A slew is waited for once per hand-over or re-acquisition (or after
                // the turret was on its aim): a turret that never gets there (a stuck
                // axis) is not waited for again and again.
                match state.turret.map(|t| on_aim(t, &command, SLEWING_RAD)) {
                    Some(true) => self.slew_armed = true,
                    Some(false) if self.slew_armed && self.slewing_since_s.is_none() => {
                        self.slewing_since_s = Some(frame_stamp_s);
                        self.slew_armed = false;
                    }
                    _ => {}
                }
                command
            }
            TrackerStatus::Searching { since_s } => {
                self.slewing_since_s = None;
                self.slew_armed = true;
                if self.search.is_none() {
                    let start = self
                        .tracked
                        .and_then(|c| self.aim_at(c, frame_stamp_s))
                        .map_or(self.command.pan_rad, |c| c.pan_rad);
                    let turret_height_m = self.rig.base_from_turret.translation.z;
                    self.search = Some((
                        since_s,
                        SweepPattern::new(&self.cfg.sweep, turret_height_m, start),
                    ));
                }
                match &self.search {
                    Some((since, pattern)) => {
                        let step = pattern.step_at(frame_stamp_s - since);
                        TurretCommand {
                            pan_rad: step.pan_rad,
                            tilt_rad: step.tilt_rad,
                            sweep: Some(step),
                        }
                    }
                    None => self.command,
                }
            }
            TrackerStatus::Starting => self.command,
        };

        // Publish, once a (re)start is confirmed.
        if flags.reinitialised {
            self.accepted_frames_since_init = 0;
        }
        if accepted.is_some() {
            self.accepted_frames_since_init += 1;
        } else {
            self.accepted_frames_since_init = 0;
        }
        let confirmed = self.accepted_frames_since_init >= self.cfg.confirm_after_init_frames;
        let mut pose = None;
        if let (Some(m), Some(f), true) = (accepted, &self.filter, confirmed) {
            let stamp_s = f.stamp_s();
            let age_s = frame_stamp_s - stamp_s;
            let newer = self.last_published.is_none_or(|p| stamp_s > p.stamp_s);
            if age_s <= self.cfg.max_age_s && newer {
                let estimate = PoseEstimate {
                    world_from_base: f.pose(),
                    stamp_s,
                    quality: self.quality(m.range_m, f.position_sigma_m()),
                    marker_id: Some(self.tracked.unwrap_or(m.cuboid)),
                };
                self.last_published = Some(estimate);
                pose = Some(estimate);
            }
        }
        TrackerOutput {
            frame_stamp_s,
            pose_age_s: pose.map(|p| p.age_s(frame_stamp_s)),
            pose,
            turret: self.command,
            status: self.status,
            flags,
        }
    }

    /// True while the turret is still slewing to the command last sent for the tracked
    /// cuboid (`turret`: its pan and tilt at the frame) and the slew budget lasts. The
    /// frame on which it arrives (or the budget runs out) restarts the loss timer.
    fn slewing(&mut self, frame_stamp_s: f64, turret: Option<(f64, f64)>) -> bool {
        let Some(since_s) = self.slewing_since_s else {
            return false;
        };
        let arrived = turret.is_none_or(|t| on_aim(t, &self.command, SLEWING_RAD));
        if arrived || frame_stamp_s - since_s > self.cfg.slew_budget_s {
            self.slewing_since_s = None;
            self.arrived_s = Some(frame_stamp_s.min(since_s + self.cfg.slew_budget_s));
            return false;
        }
        true
    }

    /// Quality in `[0, 1]`: falls linearly from 1 next to the marker to 0.2 at the
    /// tracking range, times `1 / (1 + (σ / 0.1 m)²)` of the filter's position σ.
    fn quality(&self, range_m: f64, sigma_m: f64) -> f32 {
        let distance = if self.range_m > 0.0 {
            (1.0 - 0.8 * range_m / self.range_m).clamp(0.2, 1.0)
        } else {
            1.0
        };
        let covariance = 1.0 / (1.0 + (sigma_m / 0.1).powi(2));
        (distance * covariance).clamp(0.0, 1.0) as f32
    }

    /// The face `aim_at` points at and the position it is aimed from, if the pose is
    /// confident enough to expect to see it.
    fn confident_aim(
        &self,
        cuboid: u32,
        stamp_s: f64,
        command: TurretCommand,
    ) -> Option<(u32, u32, Point2<f64>, TurretCommand)> {
        let f = self.filter.as_ref()?;
        if f.predicted_position_sigma_m(stamp_s) >= self.cfg.health.reference_sigma_m {
            return None;
        }
        let pose = f.predicted_pose(stamp_s);
        let (c, face) = pointing::face_to_track(&self.db, &pose, cuboid)?;
        let from = Point2::from(pose.translation.vector);
        let centre = Point3::from(world_from_face(c, face).translation.vector);
        let detectable = self.cfg.detection.sees_face(
            from,
            centre,
            face.normal_yaw_rad,
            self.db.marker_length_m,
        );
        ((c.floor_position() - from).norm() <= self.range_m && detectable).then_some((
            c.id,
            face.aruco_id,
            from,
            command,
        ))
    }

    /// The command that points at `cuboid`'s face most facing the predicted pose.
    fn aim_at(&self, cuboid: u32, stamp_s: f64) -> Option<TurretCommand> {
        let pose = self.filter.as_ref()?.predicted_pose(stamp_s);
        let (c, face) = pointing::face_to_track(&self.db, &pose, cuboid)?;
        let (pan_rad, tilt_rad) = pointing::aim_at_face(&pose, c, face, &self.rig);
        Some(TurretCommand {
            pan_rad,
            tilt_rad,
            sweep: None,
        })
    }
}

#[cfg(test)]
mod tests;
