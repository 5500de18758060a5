//! Marker geometry for mapping (the paper's "Environment Mapping" with marker poses):
//! from face observations and pan/tilt to the robot's pose, from "switch marker"
//! transitions to the world poses of new cuboids, and (beyond the paper) a least-squares
//! pose graph over all cuboids.
//!
//! The types below are the interface between the mapping robot's tracker (real or
//! simulated, see `waymark_backends::sim::survey`) and the survey solver in this module.
//!
//! Frames are those of [`crate::pose`]; the base pose from one observation is
//! [`crate::pose::world_from_base`] composed with the turret's pan and tilt. Besides
//! them this module uses the **cuboid frame**: origin at the cuboid's centre (at the
//! height of the face centres), z up, x along the normal of the template's yaw 0 (for
//! [`CuboidTemplate::from_cuboid`], the first face's normal). A cuboid's floor pose
//! `world_from_cuboid: Pose2` is that frame projected onto the floor; a face is
//! `world_from_cuboid · cuboid_from_face` ([`CuboidTemplate::cuboid_from_face`]).
//!
//! # The anchor: the paper's `M0 = (0, 0, 180°)`
//!
//! The paper puts "the first marker detected at the origin, facing in the negative y
//! direction". Its 180° is an angle in its own marker convention, which its formulas do
//! not pin down; we keep the words, not the number: the **first-seen face** of the anchor
//! cuboid has its centre at world `(0, 0)` on the floor and its normal (the face frame's
//! z axis, pointing at the viewer) along world −y, i.e. a [`crate::markers::Face`]
//! `normal_yaw_rad` of −90° ([`ANCHOR_FACE_NORMAL_YAW_RAD`]). Its height is measured
//! (the mean height of the anchor's face centres above the base's floor plane), not set.
//! A robot standing in front of M0 and looking at it thus stands at negative y, facing
//! +y. See [`anchor_pose`].
//!
//! # The survey
//!
//! [`solve`] replays the run as the paper's tracker did: the robot is localized from the
//! tracked cuboid only; at each [`Transition`] the robot's pose under the old cuboid,
//! averaged over the stop, places the new one (the "chain", [`SurveyResult::markers_chain`]).
//! Then every relative measurement between cuboids (transitions, co-observations,
//! sightings of other cuboids) becomes an edge of a pose graph ([`posegraph`]) whose
//! solution is [`SurveyResult::markers_refined`]. [`synthetic`] simulates a loop and
//! measures how much the graph shrinks the chain's drift.

pub mod posegraph;
pub mod synthetic;
pub mod trajectory;

use std::collections::{BTreeMap, HashMap};
use std::f64::consts::FRAC_PI_2;

use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::angle;
use crate::markers::{self, Cuboid, Face, MarkerDb};
use crate::pose::{self, Pose2, Pose3, heading, lift, project_to_floor};

pub use posegraph::{Edge, EdgeKind, PoseGraphError, PoseGraphOptions, PoseGraphStats};
pub use trajectory::{mean_pose, moving_average, pose_at};

/// Where the turret and camera sit on the mapping robot (or the helmet).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigGeometry {
    /// The turret's fixed base in the base frame (`base_from_turret`).
    pub base_from_turret: Pose3,
    /// The camera's offset from the tilt axis, body axes (see
    /// [`crate::pose::turret_from_camera`]), metres.
    pub camera_offset_m: Vector3<f64>,
}

impl Default for RigGeometry {
    /// The simulated mapping robot: turret 1.2 m above the floor, 5 cm ahead of the base
    /// origin; camera 3 cm ahead of and 5 cm above the tilt axis.
    fn default() -> Self {
        Self {
            base_from_turret: Pose3::translation(0.05, 0.0, 1.2),
            camera_offset_m: Vector3::new(0.03, 0.0, 0.05),
        }
    }
}

/// One face seen in one camera frame, with the turret's state at that frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaceObservation {
    /// The frame's time, seconds on the run's clock.
    pub stamp_s: f64,
    /// The ArUco id of the face.
    pub aruco_id: u32,
    /// The face's pose in the camera's optical frame (OpenCV's `rvec`/`tvec`).
    pub camera_from_face: Pose3,
    /// Turret pan at the frame, radians (counter-clockwise from the base's x axis).
    pub pan_rad: f64,
    /// Turret tilt at the frame, radians (positive looks up).
    pub tilt_rad: f64,
}

/// The operator's "switch marker": the robot stands still from `start_s` to `end_s`
/// while the turret looks at the cuboid it is tracking (`from_cuboid`, whose world pose
/// is known) and at the next one (`to_cuboid`); the new cuboid's world pose is computed
/// from the robot's pose under the old one, averaged over the observations in the
/// window. From `end_s` on, the robot is localized from `to_cuboid`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    /// Start of the stop, seconds.
    pub start_s: f64,
    /// End of the stop, seconds.
    pub end_s: f64,
    /// The cuboid tracked until now.
    pub from_cuboid: u32,
    /// The cuboid tracked from now on.
    pub to_cuboid: u32,
}

/// The faces of one cuboid as printed and assembled (known before mapping, from the
/// placement plan): each face's ArUco id and the yaw of its normal relative to the
/// cuboid's own frame, and the distance from the centre to each face.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CuboidTemplate {
    /// Cuboid id.
    pub id: u32,
    /// `(aruco_id, normal yaw relative to the cuboid frame, radians)` per face.
    pub faces: Vec<(u32, f64)>,
    /// Centre-to-face distance, metres.
    pub half_depth_m: f64,
}

/// The normal yaw of the anchor's first-seen face: world −y (see the module docs).
pub const ANCHOR_FACE_NORMAL_YAW_RAD: f64 = -FRAC_PI_2;

impl CuboidTemplate {
    /// The template of a database cuboid: face yaws relative to its first face's normal
    /// (so the first face has yaw 0 and the cuboid frame's x axis is its normal).
    pub fn from_cuboid(cuboid: &Cuboid) -> Self {
        let first = cuboid.faces.first().map_or(0.0, |f| f.normal_yaw_rad);
        Self {
            id: cuboid.id,
            faces: cuboid
                .faces
                .iter()
                .map(|f| (f.aruco_id, angle::difference(f.normal_yaw_rad, first)))
                .collect(),
            half_depth_m: cuboid.half_depth_m,
        }
    }

    /// The yaw of a face relative to the cuboid frame, if the face is on this cuboid.
    pub fn face_yaw(&self, aruco_id: u32) -> Option<f64> {
        self.faces
            .iter()
            .find(|(id, _)| *id == aruco_id)
            .map(|(_, yaw)| *yaw)
    }

    /// The face's pose in the cuboid frame, if the face is on this cuboid: the database's
    /// [`markers::world_from_face`] for this cuboid placed at the origin with heading 0.
    pub fn cuboid_from_face(&self, aruco_id: u32) -> Option<Pose3> {
        let yaw = self.face_yaw(aruco_id)?;
        Some(markers::world_from_face(
            &self.to_cuboid(&Pose2::identity(), 0.0),
            &Face {
                aruco_id,
                normal_yaw_rad: yaw,
            },
        ))
    }

    /// The database cuboid with this template's faces at a floor pose and a height
    /// (of the face centres), metres.
    pub fn to_cuboid(&self, world_from_cuboid: &Pose2, height_m: f64) -> Cuboid {
        let yaw = heading(world_from_cuboid);
        Cuboid {
            id: self.id,
            position: Point3::new(
                world_from_cuboid.translation.x,
                world_from_cuboid.translation.y,
                height_m,
            ),
            half_depth_m: self.half_depth_m,
            faces: self
                .faces
                .iter()
                .map(|(aruco_id, rel)| Face {
                    aruco_id: *aruco_id,
                    normal_yaw_rad: angle::normalize(yaw + rel),
                })
                .collect(),
        }
    }
}

/// The floor pose of a database cuboid in the frame of [`CuboidTemplate::from_cuboid`]:
/// its centre, heading of its first face's normal (0 for a cuboid without faces).
pub fn cuboid_floor_pose(cuboid: &Cuboid) -> Pose2 {
    let yaw = cuboid.faces.first().map_or(0.0, |f| f.normal_yaw_rad);
    pose::pose2(cuboid.position.x, cuboid.position.y, yaw)
}

/// The camera in the base frame at a pan and tilt: `base_from_turret · turret_from_camera`.
pub fn base_from_camera(rig: &RigGeometry, pan_rad: f64, tilt_rad: f64) -> Pose3 {
    rig.base_from_turret * pose::turret_from_camera(pan_rad, tilt_rad, rig.camera_offset_m)
}

/// The base's pose from one face observation, given the face's pose in the reference
/// frame (the world, or a cuboid frame): [`pose::world_from_base`] with the turret at the
/// observation's pan and tilt.
pub fn world_from_base_observed(
    observation: &FaceObservation,
    world_from_face: &Pose3,
    rig: &RigGeometry,
) -> Pose3 {
    pose::world_from_base(
        world_from_face,
        &observation.camera_from_face,
        &pose::turret_from_camera(
            observation.pan_rad,
            observation.tilt_rad,
            rig.camera_offset_m,
        ),
        &rig.base_from_turret,
    )
}

/// [`world_from_base_observed`] projected onto the floor: the robot's floor pose.
pub fn floor_pose_observed(
    observation: &FaceObservation,
    world_from_face: &Pose3,
    rig: &RigGeometry,
) -> Pose2 {
    project_to_floor(&world_from_base_observed(observation, world_from_face, rig))
}

/// The inverse direction: a cuboid's floor pose and height from the robot's floor pose
/// and an observation of one of its faces,
/// `lift(world_from_base) · base_from_camera · camera_from_face · cuboid_from_face⁻¹`
/// (the base is on a flat floor, so heights are above the floor).
pub fn world_from_cuboid_observed(
    world_from_base: &Pose2,
    observation: &FaceObservation,
    cuboid_from_face: &Pose3,
    rig: &RigGeometry,
) -> (Pose2, f64) {
    let w = lift(world_from_base, 0.0)
        * base_from_camera(rig, observation.pan_rad, observation.tilt_rad)
        * observation.camera_from_face
        * cuboid_from_face.inverse();
    (project_to_floor(&w), w.translation.z)
}

/// The anchor's floor pose: the cuboid whose face `aruco_id` has its centre at world
/// `(0, 0)` and its normal along −y (see the module docs). `None` if the face is not on
/// the template.
pub fn anchor_pose(template: &CuboidTemplate, aruco_id: u32) -> Option<Pose2> {
    let face_at_origin = Cuboid {
        id: template.id,
        position: Point3::origin(),
        half_depth_m: 0.0,
        faces: Vec::new(),
    };
    let world_from_face = markers::world_from_face(
        &face_at_origin,
        &Face {
            aruco_id,
            normal_yaw_rad: ANCHOR_FACE_NORMAL_YAW_RAD,
        },
    );
    let cuboid_from_face = template.cuboid_from_face(aruco_id)?;
    Some(project_to_floor(
        &(world_from_face * cuboid_from_face.inverse()),
    ))
}

/// Settings of [`solve`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SurveyConfig {
    /// Samples in the centred moving average of the trajectory (the paper's filter).
    pub smoothing_window: usize,
    /// Longest interval between two trajectory samples that may be interpolated or
    /// averaged across, seconds.
    pub max_gap_s: f64,
    /// The cuboid to start tracking from and to anchor at, when there is no transition
    /// (otherwise it must be the first transition's `from_cuboid`). `None`: the first
    /// transition's `from_cuboid`, or the cuboid of the first observation.
    pub anchor_cuboid: Option<u32>,
    /// Per-observation standard deviation assumed before looking at the samples, metres:
    /// an edge's covariance is the sample covariance shrunk towards this one (a few
    /// samples say little about a 3×3 covariance).
    pub nominal_sigma_m: f64,
    /// The same for headings, radians.
    pub nominal_sigma_rad: f64,
    /// How many samples the nominal covariance is worth against the sample covariance.
    pub prior_samples: f64,
    /// Per-observation standard deviation added to every sample covariance, so that
    /// identical samples do not claim infinite information, metres.
    pub min_sigma_m: f64,
    /// The same for headings, radians.
    pub min_sigma_rad: f64,
    /// Make pose-graph edges from co-observations (two cuboids in one camera frame).
    pub co_observations: bool,
    /// Make pose-graph edges from sightings of other cuboids while tracking one.
    pub sightings: bool,
    /// The pose-graph solver.
    pub pose_graph: PoseGraphOptions,
}

impl Default for SurveyConfig {
    fn default() -> Self {
        Self {
            smoothing_window: 5,
            max_gap_s: 0.5,
            anchor_cuboid: None,
            nominal_sigma_m: 0.10,
            nominal_sigma_rad: 2.0_f64.to_radians(),
            prior_samples: 5.0,
            min_sigma_m: 0.01,
            min_sigma_rad: 0.25_f64.to_radians(),
            co_observations: true,
            sightings: true,
            pose_graph: PoseGraphOptions::default(),
        }
    }
}

/// Why a survey could not be solved. None of these goes away on retry: they name a
/// problem in the recorded run or the templates.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SurveyError {
    /// The observation list is empty.
    #[error("no face observation at all: nothing to survey")]
    NoObservations,
    /// Every observation names an ArUco id that is on no template.
    #[error("none of the {unknown} face observations is of a face on a cuboid template")]
    NoKnownObservations {
        /// Observations with unknown ids.
        unknown: usize,
    },
    /// Two templates have the same cuboid id.
    #[error("two cuboid templates have the id {cuboid}")]
    DuplicateCuboid {
        /// The id.
        cuboid: u32,
    },
    /// An ArUco id is on two faces (ids reused in one survey are not supported).
    #[error("ArUco id {aruco_id} is on cuboid {first_cuboid} and on cuboid {second_cuboid}")]
    DuplicateArucoId {
        /// The id.
        aruco_id: u32,
        /// One cuboid carrying it.
        first_cuboid: u32,
        /// The other.
        second_cuboid: u32,
    },
    /// A transition names a cuboid that has no template.
    #[error("transition {transition} names cuboid {cuboid}, which has no template")]
    UnknownCuboid {
        /// Index of the transition in the list given to [`solve`].
        transition: usize,
        /// The cuboid.
        cuboid: u32,
    },
    /// [`SurveyConfig::anchor_cuboid`] names a cuboid without a template.
    #[error("the anchor cuboid {cuboid} has no template")]
    UnknownAnchor {
        /// The cuboid.
        cuboid: u32,
    },
    /// A transition's window is malformed.
    #[error("transition {transition} ({start_s} s to {end_s} s) {reason}")]
    InvalidTransition {
        /// Index of the transition in the list given to [`solve`].
        transition: usize,
        /// Its start, seconds.
        start_s: f64,
        /// Its end, seconds.
        end_s: f64,
        /// What is wrong.
        reason: &'static str,
    },
    /// The operator switched away from a cuboid that was not the one being tracked.
    #[error(
        "transition {transition} at {start_s} s switches from cuboid {from_cuboid}, \
         but the robot was tracking cuboid {tracked}"
    )]
    NotTracked {
        /// Index of the transition in the list given to [`solve`].
        transition: usize,
        /// Its start, seconds.
        start_s: f64,
        /// The transition's `from_cuboid`.
        from_cuboid: u32,
        /// The cuboid tracked at that time.
        tracked: u32,
    },
    /// No face of one of a transition's cuboids was seen during its stop, so the new
    /// cuboid cannot be placed (and everything mapped after it would float).
    #[error(
        "transition {transition} ({start_s} s to {end_s} s) has no observation of cuboid \
         {cuboid} during the stop"
    )]
    EmptyTransition {
        /// Index of the transition in the list given to [`solve`].
        transition: usize,
        /// Its start, seconds.
        start_s: f64,
        /// Its end, seconds.
        end_s: f64,
        /// The cuboid not seen.
        cuboid: u32,
    },
    /// The anchor cuboid was never observed.
    #[error("the anchor cuboid {cuboid} is never observed")]
    AnchorNotObserved {
        /// The cuboid.
        cuboid: u32,
    },
    /// The pose graph could not be solved.
    #[error("pose graph: {0}")]
    PoseGraph(#[from] PoseGraphError),
}

/// One mapped cuboid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CuboidEstimate {
    /// Cuboid id.
    pub id: u32,
    /// Floor pose from the chain of transitions (the paper's method).
    pub chain: Pose2,
    /// Floor pose after the pose graph.
    pub refined: Pose2,
    /// Height of the face centres above the floor, metres (mean of the observations that
    /// placed the cuboid).
    pub height_m: f64,
}

/// One pose-graph edge, by cuboid id.
#[derive(Clone, Debug, PartialEq)]
pub struct SurveyEdge {
    /// Where it comes from.
    pub kind: EdgeKind,
    /// Cuboid `i`.
    pub from_cuboid: u32,
    /// Cuboid `j`.
    pub to_cuboid: u32,
    /// Measured `world_from_i⁻¹ · world_from_j`.
    pub measured: Pose2,
    /// Information matrix of the error (see [`posegraph`]).
    pub information: Matrix3<f64>,
    /// Observations (or frame pairs) averaged into it.
    pub samples: usize,
}

/// How the observations were used.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SurveyCounts {
    /// Observations given.
    pub observations: usize,
    /// Observations of ArUco ids on no template (skipped).
    pub unknown_aruco: usize,
    /// Observations that went into the trajectory, a transition or an edge.
    pub used: usize,
    /// Known observations that went nowhere (a cuboid never mapped, no fresh robot pose
    /// for a sighting, edges switched off).
    pub ignored: usize,
    /// Raw trajectory samples (one per camera frame of the tracked cuboid).
    pub trajectory_samples: usize,
    /// Transitions.
    pub transitions: usize,
    /// Transitions to an already-mapped cuboid (loop closures).
    pub loop_closures: usize,
    /// Cuboids mapped (graph nodes).
    pub cuboids: usize,
    /// Transition edges.
    pub transition_edges: usize,
    /// Co-observation edges.
    pub co_observation_edges: usize,
    /// Sighting edges.
    pub sighting_edges: usize,
}

/// The outcome of [`solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct SurveyResult {
    /// The anchor cuboid.
    pub anchor_cuboid: u32,
    /// Its first-seen face (the one at the origin).
    pub anchor_face: u32,
    /// The marker database from the transitions only (the paper), sorted by id.
    pub markers_chain: MarkerDb,
    /// The marker database after the pose graph, sorted by id.
    pub markers_refined: MarkerDb,
    /// Every mapped cuboid, sorted by id.
    pub cuboids: Vec<CuboidEstimate>,
    /// The robot's floor pose at each camera frame with a face of the tracked cuboid.
    pub trajectory_raw: Vec<(f64, Pose2)>,
    /// The cuboid each raw sample was localized from.
    pub trajectory_cuboid: Vec<u32>,
    /// [`Self::trajectory_raw`] through [`moving_average`].
    pub trajectory_smoothed: Vec<(f64, Pose2)>,
    /// The raw samples recomputed from the refined cuboid poses, then smoothed.
    pub trajectory_refined: Vec<(f64, Pose2)>,
    /// The pose-graph edges.
    pub edges: Vec<SurveyEdge>,
    /// What the pose graph did.
    pub pose_graph: PoseGraphStats,
    /// How the observations were used.
    pub counts: SurveyCounts,
}

/// A known observation, sorted by time.
struct Seen<'a> {
    obs: &'a FaceObservation,
    cuboid: u32,
    cuboid_from_face: Pose3,
}

impl Seen<'_> {
    /// The robot's floor pose in the cuboid frame.
    fn cuboid_from_base(&self, rig: &RigGeometry) -> Pose2 {
        floor_pose_observed(self.obs, &self.cuboid_from_face, rig)
    }

    /// The cuboid's floor pose and height in the base frame.
    fn base_from_cuboid(&self, rig: &RigGeometry) -> (Pose2, f64) {
        world_from_cuboid_observed(&Pose2::identity(), self.obs, &self.cuboid_from_face, rig)
    }
}

/// Rotates a covariance of `(x, y, θ)` by a heading: `R · Σ · Rᵀ`.
fn rotate_cov(cov: &Matrix3<f64>, yaw: f64) -> Matrix3<f64> {
    let (s, c) = yaw.sin_cos();
    let r = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    r * cov * r.transpose()
}

impl SurveyConfig {
    /// The covariance of the mean of `samples` about `mean`: the sample covariance
    /// shrunk towards the nominal one, plus the floor, over `n`.
    fn mean_cov(&self, samples: &[Pose2], mean: &Pose2, per_sample_scale: f64) -> Matrix3<f64> {
        let n = samples.len().max(1) as f64;
        let nominal = Matrix3::from_diagonal(&Vector3::new(
            self.nominal_sigma_m.powi(2),
            self.nominal_sigma_m.powi(2),
            self.nominal_sigma_rad.powi(2),
        )) * per_sample_scale;
        // The sample covariance of a handful of 3-vectors is nearly singular: shrink it
        // towards the nominal one, worth `prior_samples` samples.
        let k = self.prior_samples.max(0.0);
        let spread = (nominal * k + trajectory::pose_covariance(samples, mean) * (n - 1.0))
            / (k + n - 1.0).max(1e-9);
        let floor = Matrix3::from_diagonal(&Vector3::new(
            self.min_sigma_m.powi(2),
            self.min_sigma_m.powi(2),
            self.min_sigma_rad.powi(2),
        ));
        (spread + floor) / n
    }
}

/// The information matrix of an edge error from the covariance of the measurement
/// `from_to` (in the `from` frame): the error is rotated into the measurement's frame.
fn information(from_to: &Pose2, cov: &Matrix3<f64>) -> Matrix3<f64> {
    let cov_e = rotate_cov(cov, -heading(from_to));
    cov_e
        .try_inverse()
        .unwrap_or_else(|| Matrix3::identity() * 1e-6)
}

/// The covariance of `a · b` from those of `a` (in its parent frame) and `b` (in `a`'s
/// frame), to first order.
fn compound_cov(a: &Pose2, b: &Pose2, cov_a: &Matrix3<f64>, cov_b: &Matrix3<f64>) -> Matrix3<f64> {
    let rb = a.rotation * b.translation.vector;
    let ja = Matrix3::new(1.0, 0.0, -rb.y, 0.0, 1.0, rb.x, 0.0, 0.0, 1.0);
    ja * cov_a * ja.transpose() + rotate_cov(cov_b, heading(a))
}

/// Everything a transition needs, by cuboid.
struct Node {
    id: u32,
    chain: Pose2,
    height_m: f64,
}

/// Solves a survey: replays the tracker through the transitions (the chain), then refines
/// all cuboid poses jointly (the pose graph). See the module docs for the anchor.
///
/// Observations of ArUco ids on no template are counted and skipped. Transitions are
/// taken in order of `start_s`; each must start from the tracked cuboid and see both
/// cuboids during its stop (`start_s ..= end_s`). A transition to an already-mapped
/// cuboid (a loop closure) keeps that cuboid's first pose for tracking and adds an edge.
///
/// Pose-graph edges (nodes are the mapped cuboids, the anchor fixed):
/// - one per transition: `from⁻¹ · to` = (mean robot pose under `from`) · (mean pose of
///   `to` seen from the robot), its covariance from the two sample spreads
///   ([`SurveyConfig::nominal_sigma_m`] and the shrinkage around it) compounded;
/// - one per pair of cuboids co-observed (faces in frames with the same `stamp_s`), from
///   `camera_from_face_a⁻¹ · camera_from_face_b` alone; frames of a transition's two
///   cuboids during its stop are left to the transition (no double counting);
/// - one per (tracking run, tracked cuboid, other cuboid) for sightings of any other
///   mapped cuboid (mapped before or after) while tracking one, through the robot's raw
///   pose interpolated at the frame ([`pose_at`] within the run, never across a gap
///   longer than [`SurveyConfig::max_gap_s`]; without a fresh pose the sighting is
///   ignored). Observations already used by a transition or a co-observation are not
///   reused.
///
/// Sightings of cuboids that never got a pose (no transition to them) are counted as
/// ignored. Heights are not refined: both databases carry the chain's heights.
pub fn solve(
    templates: &[CuboidTemplate],
    observations: &[FaceObservation],
    transitions: &[Transition],
    rig: &RigGeometry,
    dictionary: &str,
    marker_length_m: f64,
    cfg: &SurveyConfig,
) -> Result<SurveyResult, SurveyError> {
    if observations.is_empty() {
        return Err(SurveyError::NoObservations);
    }
    // Faces by ArUco id.
    let mut template_of: HashMap<u32, &CuboidTemplate> = HashMap::new();
    let mut face_of: HashMap<u32, (u32, Pose3)> = HashMap::new();
    for t in templates {
        if template_of.insert(t.id, t).is_some() {
            return Err(SurveyError::DuplicateCuboid { cuboid: t.id });
        }
        for (aruco_id, _) in &t.faces {
            let Some(cuboid_from_face) = t.cuboid_from_face(*aruco_id) else {
                continue;
            };
            if let Some((other, _)) = face_of.insert(*aruco_id, (t.id, cuboid_from_face)) {
                return Err(SurveyError::DuplicateArucoId {
                    aruco_id: *aruco_id,
                    first_cuboid: other,
                    second_cuboid: t.id,
                });
            }
        }
    }
    let mut counts = SurveyCounts {
        observations: observations.len(),
        ..SurveyCounts::default()
    };
    let mut seen: Vec<Seen> = Vec::with_capacity(observations.len());
    for obs in observations {
        match face_of.get(&obs.aruco_id) {
            Some((cuboid, cuboid_from_face)) => seen.push(Seen {
                obs,
                cuboid: *cuboid,
                cuboid_from_face: *cuboid_from_face,
            }),
            None => counts.unknown_aruco += 1,
        }
    }
    if counts.unknown_aruco > 0 {
        tracing::debug!(
            skipped = counts.unknown_aruco,
            "survey: observations of ArUco ids on no template"
        );
    }
    if seen.is_empty() {
        return Err(SurveyError::NoKnownObservations {
            unknown: counts.unknown_aruco,
        });
    }
    seen.sort_by(|a, b| a.obs.stamp_s.total_cmp(&b.obs.stamp_s));
    let stamps: Vec<f64> = seen.iter().map(|s| s.obs.stamp_s).collect();
    let window = |start_s: f64, end_s: f64| {
        stamps.partition_point(|t| *t < start_s)..stamps.partition_point(|t| *t <= end_s)
    };

    // Transitions in time order, checked.
    let mut order: Vec<usize> = (0..transitions.len()).collect();
    order.sort_by(|a, b| transitions[*a].start_s.total_cmp(&transitions[*b].start_s));
    let mut previous_end = f64::NEG_INFINITY;
    for &k in &order {
        let tr = &transitions[k];
        for cuboid in [tr.from_cuboid, tr.to_cuboid] {
            if !template_of.contains_key(&cuboid) {
                return Err(SurveyError::UnknownCuboid {
                    transition: k,
                    cuboid,
                });
            }
        }
        let invalid = |reason| SurveyError::InvalidTransition {
            transition: k,
            start_s: tr.start_s,
            end_s: tr.end_s,
            reason,
        };
        if tr.start_s.partial_cmp(&tr.end_s).is_none_or(|o| o.is_gt()) {
            return Err(invalid("ends before it starts (or is not a number)"));
        }
        if tr.from_cuboid == tr.to_cuboid {
            return Err(invalid("switches from a cuboid to itself"));
        }
        if tr.start_s < previous_end {
            return Err(invalid("overlaps the previous transition"));
        }
        previous_end = tr.end_s;
    }

    // The anchor.
    let anchor = match (order.first(), cfg.anchor_cuboid) {
        (Some(&k), Some(a)) if transitions[k].from_cuboid != a => {
            return Err(SurveyError::NotTracked {
                transition: k,
                start_s: transitions[k].start_s,
                from_cuboid: transitions[k].from_cuboid,
                tracked: a,
            });
        }
        (Some(&k), _) => transitions[k].from_cuboid,
        (None, Some(a)) => a,
        (None, None) => seen[0].cuboid,
    };
    let anchor_template = template_of
        .get(&anchor)
        .ok_or(SurveyError::UnknownAnchor { cuboid: anchor })?;
    let first_end = order
        .first()
        .map_or(f64::INFINITY, |&k| transitions[k].end_s);
    let anchor_seen: Vec<&Seen> = seen.iter().filter(|s| s.cuboid == anchor).collect();
    let first = anchor_seen
        .first()
        .ok_or(SurveyError::AnchorNotObserved { cuboid: anchor })?;
    let anchor_face = first.obs.aruco_id;
    let early: Vec<f64> = anchor_seen
        .iter()
        .filter(|s| s.obs.stamp_s <= first_end)
        .map(|s| s.base_from_cuboid(rig).1)
        .collect();
    let heights = if early.is_empty() {
        anchor_seen
            .iter()
            .map(|s| s.base_from_cuboid(rig).1)
            .collect()
    } else {
        early
    };
    let anchor_height = heights.iter().sum::<f64>() / heights.len() as f64;
    let anchor_pose = anchor_pose(anchor_template, anchor_face)
        .ok_or(SurveyError::AnchorNotObserved { cuboid: anchor })?;

    let mut nodes = vec![Node {
        id: anchor,
        chain: anchor_pose,
        height_m: anchor_height,
    }];
    let mut node_of: HashMap<u32, usize> = HashMap::from([(anchor, 0)]);
    let mut edges: Vec<Edge> = Vec::new();
    let mut edge_samples: Vec<usize> = Vec::new();
    let mut used = vec![false; seen.len()];
    let mut in_transition = vec![false; seen.len()];
    // Transition windows (stamps) with their cuboid pairs, for the co-observations.
    let mut windows: Vec<(f64, f64, u32, u32)> = Vec::new();

    // Replay the tracker.
    let mut tracked = anchor;
    let mut segment = 0usize;
    let mut raw: Vec<(f64, Pose2, u32, usize)> = Vec::new();
    let mut others: Vec<(usize, u32, usize)> = Vec::new();
    let mut next = 0usize;
    let mut finalize = |k: usize,
                        tracked: &mut u32,
                        segment: &mut usize,
                        nodes: &mut Vec<Node>,
                        node_of: &mut HashMap<u32, usize>,
                        used: &mut [bool],
                        in_transition: &mut [bool]|
     -> Result<(), SurveyError> {
        let tr = &transitions[k];
        if tr.from_cuboid != *tracked {
            return Err(SurveyError::NotTracked {
                transition: k,
                start_s: tr.start_s,
                from_cuboid: tr.from_cuboid,
                tracked: *tracked,
            });
        }
        let range = window(tr.start_s, tr.end_s);
        let mut from_base = Vec::new();
        let mut to_seen = Vec::new();
        for i in range {
            let s = &seen[i];
            if s.cuboid == tr.from_cuboid {
                from_base.push(s.cuboid_from_base(rig));
                used[i] = true;
                in_transition[i] = true;
            } else if s.cuboid == tr.to_cuboid {
                to_seen.push(s.base_from_cuboid(rig));
                used[i] = true;
                in_transition[i] = true;
            }
        }
        let empty = |cuboid| SurveyError::EmptyTransition {
            transition: k,
            start_s: tr.start_s,
            end_s: tr.end_s,
            cuboid,
        };
        let a = mean_pose(&from_base).ok_or(empty(tr.from_cuboid))?;
        let to_poses: Vec<Pose2> = to_seen.iter().map(|(p, _)| *p).collect();
        let b = mean_pose(&to_poses).ok_or(empty(tr.to_cuboid))?;
        let from_to = a * b;
        let cov = compound_cov(
            &a,
            &b,
            &cfg.mean_cov(&from_base, &a, 1.0),
            &cfg.mean_cov(&to_poses, &b, 1.0),
        );
        let from_node =
            node_of
                .get(&tr.from_cuboid)
                .copied()
                .ok_or(SurveyError::AnchorNotObserved {
                    cuboid: tr.from_cuboid,
                })?;
        let to_node = match node_of.get(&tr.to_cuboid) {
            Some(&n) => {
                counts.loop_closures += 1;
                n
            }
            None => {
                let height_m = to_seen.iter().map(|(_, z)| *z).sum::<f64>() / to_seen.len() as f64;
                nodes.push(Node {
                    id: tr.to_cuboid,
                    chain: nodes[from_node].chain * from_to,
                    height_m,
                });
                node_of.insert(tr.to_cuboid, nodes.len() - 1);
                nodes.len() - 1
            }
        };
        edges.push(Edge {
            from: from_node,
            to: to_node,
            from_to,
            information: information(&from_to, &cov),
            kind: EdgeKind::Transition,
        });
        edge_samples.push(from_base.len() + to_poses.len());
        windows.push((tr.start_s, tr.end_s, tr.from_cuboid, tr.to_cuboid));
        *tracked = tr.to_cuboid;
        *segment += 1;
        Ok(())
    };
    for (i, s) in seen.iter().enumerate() {
        while next < order.len() && s.obs.stamp_s >= transitions[order[next]].end_s {
            finalize(
                order[next],
                &mut tracked,
                &mut segment,
                &mut nodes,
                &mut node_of,
                &mut used,
                &mut in_transition,
            )?;
            next += 1;
        }
        if s.cuboid == tracked {
            let chain = nodes[node_of[&tracked]].chain;
            raw.push((
                s.obs.stamp_s,
                chain * s.cuboid_from_base(rig),
                tracked,
                segment,
            ));
            used[i] = true;
        } else {
            others.push((i, tracked, segment));
        }
    }
    while next < order.len() {
        finalize(
            order[next],
            &mut tracked,
            &mut segment,
            &mut nodes,
            &mut node_of,
            &mut used,
            &mut in_transition,
        )?;
        next += 1;
    }
    counts.transitions = transitions.len();

    // One raw sample per frame: faces of the tracked cuboid in the same frame averaged.
    let mut merged: Vec<(f64, Pose2, u32, usize)> = Vec::with_capacity(raw.len());
    let mut k = 0;
    while k < raw.len() {
        let mut j = k + 1;
        while j < raw.len() && raw[j].0 == raw[k].0 && raw[j].3 == raw[k].3 {
            j += 1;
        }
        let poses: Vec<Pose2> = raw[k..j].iter().map(|r| r.1).collect();
        let p = mean_pose(&poses).unwrap_or(raw[k].1);
        merged.push((raw[k].0, p, raw[k].2, raw[k].3));
        k = j;
    }
    let trajectory_raw: Vec<(f64, Pose2)> = merged.iter().map(|r| (r.0, r.1)).collect();
    let trajectory_cuboid: Vec<u32> = merged.iter().map(|r| r.2).collect();
    let trajectory_segment: Vec<usize> = merged.iter().map(|r| r.3).collect();

    // Co-observations: faces of two mapped cuboids in one frame.
    let mut co_observed = vec![false; seen.len()];
    let mut co_samples: BTreeMap<(u32, u32), Vec<Pose2>> = BTreeMap::new();
    if cfg.co_observations {
        let mut k = 0;
        while k < seen.len() {
            let mut j = k + 1;
            while j < seen.len() && stamps[j] == stamps[k] {
                j += 1;
            }
            for p in k..j {
                for q in k..j {
                    let (sp, sq) = (&seen[p], &seen[q]);
                    if sp.cuboid >= sq.cuboid
                        || !node_of.contains_key(&sp.cuboid)
                        || !node_of.contains_key(&sq.cuboid)
                    {
                        continue;
                    }
                    let during_its_transition = windows.iter().any(|(s, e, a, b)| {
                        (*s..=*e).contains(&stamps[k])
                            && ((*a, *b) == (sp.cuboid, sq.cuboid)
                                || (*b, *a) == (sp.cuboid, sq.cuboid))
                    });
                    if during_its_transition {
                        continue;
                    }
                    let rel = sp.cuboid_from_face
                        * sp.obs.camera_from_face.inverse()
                        * sq.obs.camera_from_face
                        * sq.cuboid_from_face.inverse();
                    co_samples
                        .entry((sp.cuboid, sq.cuboid))
                        .or_default()
                        .push(project_to_floor(&rel));
                    for i in [p, q] {
                        used[i] = true;
                        co_observed[i] = true;
                    }
                }
            }
            k = j;
        }
    }
    for ((a, b), samples) in &co_samples {
        let Some(mean) = mean_pose(samples) else {
            continue;
        };
        let cov = cfg.mean_cov(samples, &mean, 2.0);
        edges.push(Edge {
            from: node_of[a],
            to: node_of[b],
            from_to: mean,
            information: information(&mean, &cov),
            kind: EdgeKind::CoObservation,
        });
        edge_samples.push(samples.len());
        counts.co_observation_edges += 1;
    }

    // Sightings of other mapped cuboids through the robot's pose under the tracked one.
    let mut sight_samples: BTreeMap<(usize, u32, u32), Vec<Pose2>> = BTreeMap::new();
    if cfg.sightings {
        for &(i, tracked, segment) in &others {
            let s = &seen[i];
            if in_transition[i] || co_observed[i] || !node_of.contains_key(&s.cuboid) {
                continue;
            }
            let lo = trajectory_segment.partition_point(|g| *g < segment);
            let hi = trajectory_segment.partition_point(|g| *g <= segment);
            let Some(world_from_base) =
                pose_at(&trajectory_raw[lo..hi], s.obs.stamp_s, cfg.max_gap_s)
            else {
                continue;
            };
            let chain = nodes[node_of[&tracked]].chain;
            let sample = chain.inverse() * world_from_base * s.base_from_cuboid(rig).0;
            sight_samples
                .entry((segment, tracked, s.cuboid))
                .or_default()
                .push(sample);
            used[i] = true;
        }
    }
    for ((_, t, c), samples) in &sight_samples {
        let Some(mean) = mean_pose(samples) else {
            continue;
        };
        let cov = cfg.mean_cov(samples, &mean, 2.0);
        edges.push(Edge {
            from: node_of[t],
            to: node_of[c],
            from_to: mean,
            information: information(&mean, &cov),
            kind: EdgeKind::Sighting,
        });
        edge_samples.push(samples.len());
        counts.sighting_edges += 1;
    }
    counts.transition_edges = transitions.len();

    // The pose graph.
    let mut refined: Vec<Pose2> = nodes.iter().map(|n| n.chain).collect();
    let pose_graph = posegraph::optimize(&mut refined, 0, &edges, &cfg.pose_graph)?;

    // Results.
    let trajectory_smoothed = moving_average(
        &trajectory_raw,
        &trajectory_cuboid,
        cfg.smoothing_window,
        cfg.max_gap_s,
    );
    let refined_raw: Vec<(f64, Pose2)> = trajectory_raw
        .iter()
        .zip(&trajectory_cuboid)
        .map(|((t, p), c)| {
            let n = node_of[c];
            (*t, refined[n] * nodes[n].chain.inverse() * p)
        })
        .collect();
    let trajectory_refined = moving_average(
        &refined_raw,
        &trajectory_cuboid,
        cfg.smoothing_window,
        cfg.max_gap_s,
    );
    let mut cuboids: Vec<CuboidEstimate> = nodes
        .iter()
        .zip(&refined)
        .map(|(n, r)| CuboidEstimate {
            id: n.id,
            chain: n.chain,
            refined: *r,
            height_m: n.height_m,
        })
        .collect();
    cuboids.sort_by_key(|c| c.id);
    let db = |pick: fn(&CuboidEstimate) -> Pose2| MarkerDb {
        dictionary: dictionary.to_owned(),
        marker_length_m,
        cuboids: cuboids
            .iter()
            .filter_map(|c| {
                template_of
                    .get(&c.id)
                    .map(|t| t.to_cuboid(&pick(c), c.height_m))
            })
            .collect(),
        id_reuse_separation_m: None,
    };
    let survey_edges = edges
        .iter()
        .zip(&edge_samples)
        .map(|(e, n)| SurveyEdge {
            kind: e.kind,
            from_cuboid: nodes[e.from].id,
            to_cuboid: nodes[e.to].id,
            measured: e.from_to,
            information: e.information,
            samples: *n,
        })
        .collect();
    counts.used = used.iter().filter(|u| **u).count();
    counts.ignored = seen.len() - counts.used;
    counts.trajectory_samples = trajectory_raw.len();
    counts.cuboids = nodes.len();
    Ok(SurveyResult {
        anchor_cuboid: anchor,
        anchor_face,
        markers_chain: db(|c| c.chain),
        markers_refined: db(|c| c.refined),
        cuboids,
        trajectory_raw,
        trajectory_cuboid,
        trajectory_smoothed,
        trajectory_refined,
        edges: survey_edges,
        pose_graph,
        counts,
    })
}

#[cfg(test)]
mod tests {
    use super::synthetic::{LoopScenario, loop_drift, mean_drift};
    use super::*;
    use crate::pose::pose2;
    use rand::{Rng, SeedableRng, rngs::StdRng};
    use std::f64::consts::PI;

    fn rig() -> RigGeometry {
        RigGeometry {
            base_from_turret: Pose3::from_parts(
                nalgebra::Translation3::new(0.07, -0.02, 1.15),
                nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 0.05),
            ),
            camera_offset_m: Vector3::new(0.03, 0.01, 0.05),
        }
    }

    /// A cuboid with four faces (ids `10 * id ..`), the first one's normal at `yaw`.
    fn cuboid(id: u32, x: f64, y: f64, yaw: f64, z: f64) -> Cuboid {
        Cuboid {
            id,
            position: Point3::new(x, y, z),
            half_depth_m: 0.12,
            faces: (0..4)
                .map(|f| Face {
                    aruco_id: 10 * id + f,
                    normal_yaw_rad: angle::normalize(yaw + f as f64 * FRAC_PI_2),
                })
                .collect(),
        }
    }

    /// What the camera sees of a face from a base pose with the turret at pan and tilt.
    fn see(
        t: f64,
        base: &Pose2,
        cuboid: &Cuboid,
        face: usize,
        pan: f64,
        tilt: f64,
    ) -> FaceObservation {
        let world_from_camera = lift(base, 0.0) * base_from_camera(&rig(), pan, tilt);
        let world_from_face = markers::world_from_face(cuboid, &cuboid.faces[face]);
        FaceObservation {
            stamp_s: t,
            aruco_id: cuboid.faces[face].aruco_id,
            camera_from_face: world_from_camera.inverse() * world_from_face,
            pan_rad: pan,
            tilt_rad: tilt,
        }
    }

    fn close(a: &Pose2, b: &Pose2, tol_m: f64, tol_rad: f64) -> bool {
        (a.translation.vector - b.translation.vector).norm() < tol_m
            && angle::difference(heading(a), heading(b)).abs() < tol_rad
    }

    fn normal(rng: &mut StdRng) -> f64 {
        let (u1, u2): (f64, f64) = (1.0 - rng.random::<f64>(), rng.random::<f64>());
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }

    fn noisy(
        obs: FaceObservation,
        rng: &mut StdRng,
        sigma_m: f64,
        sigma_rad: f64,
    ) -> FaceObservation {
        let dt = Vector3::new(normal(rng), normal(rng), normal(rng)) * sigma_m;
        let dr = Vector3::new(normal(rng), normal(rng), normal(rng)) * sigma_rad;
        FaceObservation {
            camera_from_face: Pose3::from_parts(
                (obs.camera_from_face.translation.vector + dt).into(),
                nalgebra::UnitQuaternion::from_scaled_axis(dr) * obs.camera_from_face.rotation,
            ),
            ..obs
        }
    }

    fn run(
        templates: &[CuboidTemplate],
        obs: &[FaceObservation],
        trs: &[Transition],
    ) -> Result<SurveyResult, SurveyError> {
        solve(
            templates,
            obs,
            trs,
            &rig(),
            "DICT_4X4_50",
            0.15,
            &SurveyConfig::default(),
        )
    }

    #[test]
    fn template_round_trip_and_face_poses_agree_with_the_database() {
        let c = cuboid(3, 4.0, -2.0, 2.9, 2.2);
        let t = CuboidTemplate::from_cuboid(&c);
        assert!(t.faces[0].1.abs() < 1e-12);
        let back = t.to_cuboid(&cuboid_floor_pose(&c), c.position.z);
        assert_eq!(back.id, c.id);
        for (f, g) in back.faces.iter().zip(&c.faces) {
            assert_eq!(f.aruco_id, g.aruco_id);
            assert!(angle::difference(f.normal_yaw_rad, g.normal_yaw_rad).abs() < 1e-12);
        }
        for f in &c.faces {
            let via_template = lift(&cuboid_floor_pose(&c), c.position.z)
                * t.cuboid_from_face(f.aruco_id).unwrap();
            let db = markers::world_from_face(&c, f);
            assert!((via_template.translation.vector - db.translation.vector).norm() < 1e-12);
            assert!(via_template.rotation.angle_to(&db.rotation) < 1e-12);
        }
        assert_eq!(t.cuboid_from_face(999), None);
    }

    #[test]
    fn robot_pose_from_an_observation_and_back() {
        let c = cuboid(1, 3.0, 1.0, -2.0, 2.0);
        let base = pose2(0.5, -0.7, 0.4);
        for (face, pan, tilt) in [(2, 0.3, 0.2), (1, -2.5, 0.4), (3, 3.0, -0.1)] {
            let obs = see(0.0, &base, &c, face, pan, tilt);
            let wff = markers::world_from_face(&c, &c.faces[face]);
            assert!(close(
                &floor_pose_observed(&obs, &wff, &rig()),
                &base,
                1e-9,
                1e-9
            ));
            let t = CuboidTemplate::from_cuboid(&c);
            let cff = t.cuboid_from_face(c.faces[face].aruco_id).unwrap();
            let (p, z) = world_from_cuboid_observed(&base, &obs, &cff, &rig());
            assert!(close(&p, &cuboid_floor_pose(&c), 1e-9, 1e-9));
            assert!((z - 2.0).abs() < 1e-9);
        }
    }

    #[test]
    fn anchor_face_is_at_the_origin_facing_minus_y() {
        let c = cuboid(5, 0.0, 0.0, 0.0, 0.0);
        let t = CuboidTemplate::from_cuboid(&c);
        for f in &c.faces {
            let p = anchor_pose(&t, f.aruco_id).unwrap();
            let db = t.to_cuboid(&p, 1.8);
            let face = db.faces.iter().find(|g| g.aruco_id == f.aruco_id).unwrap();
            assert!(angle::difference(face.normal_yaw_rad, -FRAC_PI_2).abs() < 1e-12);
            let w = markers::world_from_face(&db, face);
            assert!(w.translation.vector.xy().norm() < 1e-12);
            assert!((w.translation.z - 1.8).abs() < 1e-12);
            // The face's z axis (its normal) is world −y.
            assert!((w.rotation * Vector3::z() + Vector3::y()).norm() < 1e-12);
        }
    }

    /// Three cuboids, a robot going A → B → C with transitions, noise-free: everything is
    /// recovered exactly, up to the anchor's change of frame.
    #[test]
    fn round_trip_recovers_robot_and_cuboids() {
        let truth = [
            cuboid(7, 10.0, 5.0, 1.0, 2.1),
            cuboid(8, 13.5, 6.0, 2.5, 1.9),
            cuboid(9, 15.0, 9.0, -0.5, 2.3),
        ];
        let templates: Vec<CuboidTemplate> =
            truth.iter().map(CuboidTemplate::from_cuboid).collect();
        let path = [
            (0.0, pose2(8.5, 3.0, 0.2), vec![(0, 1)]),
            (0.1, pose2(8.6, 3.1, 0.25), vec![(0, 1), (0, 2)]),
            (0.2, pose2(8.7, 3.2, 0.3), vec![(0, 2)]),
            // Transition A → B from 1.0 to 1.3.
            (1.0, pose2(11.0, 4.0, 0.5), vec![(0, 0)]),
            (1.1, pose2(11.0, 4.0, 0.5), vec![(1, 3)]),
            (1.2, pose2(11.0, 4.0, 0.5), vec![(0, 1)]),
            (1.3, pose2(11.0, 4.0, 0.5), vec![(1, 0)]),
            (1.4, pose2(11.3, 4.4, 0.6), vec![(1, 0)]),
            // Transition B → C from 2.0 to 2.2, with a co-observation of B and C.
            (2.0, pose2(13.0, 8.0, 1.0), vec![(1, 1), (2, 1)]),
            (2.2, pose2(13.0, 8.0, 1.0), vec![(2, 2), (1, 1)]),
            (2.3, pose2(13.2, 8.1, 1.1), vec![(2, 2)]),
            // A sighting of A while tracking C.
            (2.35, pose2(13.3, 8.15, 1.15), vec![(0, 1)]),
            (2.4, pose2(13.4, 8.2, 1.2), vec![(2, 2)]),
        ];
        let mut obs = Vec::new();
        for (t, base, seen) in &path {
            for (k, (c, f)) in seen.iter().enumerate() {
                let pan = 0.3 * k as f64 - 1.0 + *t;
                obs.push(see(*t, base, &truth[*c], *f, pan, 0.2 + 0.05 * k as f64));
            }
        }
        let trs = [
            Transition {
                start_s: 1.0,
                end_s: 1.3,
                from_cuboid: 7,
                to_cuboid: 8,
            },
            Transition {
                start_s: 2.0,
                end_s: 2.2,
                from_cuboid: 8,
                to_cuboid: 9,
            },
        ];
        let r = run(&templates, &obs, &trs).unwrap();
        assert_eq!(r.anchor_cuboid, 7);
        assert_eq!(r.anchor_face, 71, "first seen face");
        // The anchor convention.
        let a = r.markers_chain.cuboid(7).unwrap();
        let face = a.faces.iter().find(|f| f.aruco_id == 71).unwrap();
        let w = markers::world_from_face(a, face);
        assert!(w.translation.vector.xy().norm() < 1e-9);
        assert!((w.translation.z - 2.1).abs() < 1e-9);
        assert!(angle::difference(face.normal_yaw_rad, -FRAC_PI_2).abs() < 1e-9);
        // Align truth to the estimate by the anchor.
        let align = cuboid_floor_pose(a) * cuboid_floor_pose(&truth[0]).inverse();
        for db in [&r.markers_chain, &r.markers_refined] {
            for c in &truth {
                let e = db.cuboid(c.id).unwrap();
                assert!(close(
                    &cuboid_floor_pose(e),
                    &(align * cuboid_floor_pose(c)),
                    1e-9,
                    1e-9
                ));
                assert!((e.position.z - c.position.z).abs() < 1e-9);
            }
        }
        for (t, p) in &r.trajectory_raw {
            let (_, base, _) = path.iter().find(|(s, _, _)| s == t).unwrap();
            assert!(close(p, &(align * base), 1e-9, 1e-9), "at {t}");
        }
        assert_eq!(r.trajectory_cuboid.first(), Some(&7));
        assert_eq!(r.trajectory_cuboid.last(), Some(&9));
        assert_eq!(r.counts.transition_edges, 2);
        assert_eq!(
            r.counts.co_observation_edges, 0,
            "the B–C frame is in its transition"
        );
        assert_eq!(r.counts.sighting_edges, 1);
        assert_eq!(r.counts.ignored, 0);
        assert!(r.pose_graph.final_cost < 1e-12);
        assert_eq!(r.trajectory_smoothed.len(), r.trajectory_raw.len());
        for (a, b) in r.trajectory_smoothed.iter().zip(&r.trajectory_refined) {
            assert_eq!(a.0, b.0);
            assert!(close(&a.1, &b.1, 1e-9, 1e-9), "noise-free: refined = chain");
        }
        // The robot at 0.1 s saw two faces of A: one raw sample.
        assert_eq!(
            r.trajectory_raw.iter().filter(|(t, _)| *t == 0.1).count(),
            1
        );
    }

    #[test]
    fn co_observations_make_edges_outside_transitions() {
        let truth = [
            cuboid(1, 0.0, 3.0, 0.3, 2.0),
            cuboid(2, 2.0, 3.5, -1.0, 2.0),
        ];
        let templates: Vec<CuboidTemplate> =
            truth.iter().map(CuboidTemplate::from_cuboid).collect();
        let base = pose2(1.0, 0.0, 1.2);
        let mut obs = vec![see(0.0, &base, &truth[0], 2, 0.4, 0.3)];
        obs.push(see(1.0, &base, &truth[0], 2, 0.4, 0.3));
        obs.push(see(1.1, &base, &truth[1], 1, -0.2, 0.3));
        obs.push(see(2.0, &base, &truth[0], 2, 0.1, 0.2));
        obs.push(see(2.0, &base, &truth[1], 1, 0.1, 0.2));
        let trs = [Transition {
            start_s: 1.0,
            end_s: 1.1,
            from_cuboid: 1,
            to_cuboid: 2,
        }];
        let r = run(&templates, &obs, &trs).unwrap();
        assert_eq!(r.counts.co_observation_edges, 1);
        let e = r
            .edges
            .iter()
            .find(|e| e.kind == EdgeKind::CoObservation)
            .unwrap();
        let want = cuboid_floor_pose(&truth[0]).inverse() * cuboid_floor_pose(&truth[1]);
        assert!(close(&e.measured, &want, 1e-9, 1e-9));
    }

    /// The new cuboid's pose from a transition gets better with more observations in the
    /// stop (σ 4 cm, 1.5° on `camera_from_face`).
    #[test]
    fn transition_average_shrinks_with_observations() {
        let truth = [cuboid(1, 0.0, 0.0, 0.5, 2.0), cuboid(2, 4.0, 1.0, 2.0, 2.0)];
        let templates: Vec<CuboidTemplate> =
            truth.iter().map(CuboidTemplate::from_cuboid).collect();
        let base = pose2(2.0, -1.5, 1.0);
        let want = cuboid_floor_pose(&truth[0]).inverse() * cuboid_floor_pose(&truth[1]);
        let mut rng = StdRng::seed_from_u64(42);
        let mut rms = Vec::new();
        for n in [1usize, 4, 16, 64] {
            let (mut sum_m, mut sum_rad) = (0.0, 0.0);
            let trials = 100;
            for _ in 0..trials {
                let mut obs = Vec::new();
                for k in 0..n {
                    let t = k as f64 * 0.2;
                    obs.push(noisy(
                        see(t, &base, &truth[0], 2, 1.6, 0.2),
                        &mut rng,
                        0.04,
                        0.026,
                    ));
                    obs.push(noisy(
                        see(t + 0.1, &base, &truth[1], 1, 0.3, 0.2),
                        &mut rng,
                        0.04,
                        0.026,
                    ));
                }
                let end = n as f64 * 0.2;
                let trs = [Transition {
                    start_s: 0.0,
                    end_s: end,
                    from_cuboid: 1,
                    to_cuboid: 2,
                }];
                let r = run(&templates, &obs, &trs).unwrap();
                let a = cuboid_floor_pose(r.markers_chain.cuboid(1).unwrap());
                let b = cuboid_floor_pose(r.markers_chain.cuboid(2).unwrap());
                let got = a.inverse() * b;
                sum_m += (got.translation.vector - want.translation.vector).norm_squared();
                sum_rad += angle::difference(heading(&got), heading(&want)).powi(2);
            }
            rms.push((
                (sum_m / trials as f64).sqrt(),
                (sum_rad / trials as f64).sqrt(),
            ));
        }
        println!("transition error by observations (1, 4, 16, 64): {rms:?}");
        for w in rms.windows(2) {
            assert!(w[1].0 < w[0].0 && w[1].1 < w[0].1, "{rms:?}");
        }
        // Roughly 1/√n: 64 observations are at least 4 times better than one.
        assert!(
            rms[3].0 < rms[0].0 / 4.0 && rms[3].1 < rms[0].1 / 4.0,
            "{rms:?}"
        );
    }

    /// Runs the loop over seeds, prints a drift table and returns the means.
    fn drift_table(
        name: &str,
        scenario: &LoopScenario,
        seeds: std::ops::RangeInclusive<u64>,
    ) -> (synthetic::DriftStats, synthetic::DriftStats) {
        let cfg = SurveyConfig::default();
        let mut drifts = Vec::new();
        println!("{name}");
        println!(
            "seed | chain pos mean/max (m), heading mean/max (°) | refined pos mean/max (m), \
             heading mean/max (°) | trajectory RMS chain/refined (m) | raw robot p95 (m) | \
             edges (trans, co-obs, sighting) | LM iters"
        );
        for seed in seeds {
            let (_, r, d) = loop_drift(scenario, seed, &cfg).unwrap();
            assert_eq!(r.counts.loop_closures, 1);
            assert_eq!(r.counts.cuboids, scenario.cuboids);
            println!(
                "{seed:4} | {:.3} {:.3} {:.2} {:.2} | {:.3} {:.3} {:.2} {:.2} | {:.3} {:.3} | {:.3} | {} {} {} | {}",
                d.chain.mean_position_m,
                d.chain.max_position_m,
                d.chain.mean_heading_rad.to_degrees(),
                d.chain.max_heading_rad.to_degrees(),
                d.refined.mean_position_m,
                d.refined.max_position_m,
                d.refined.mean_heading_rad.to_degrees(),
                d.refined.max_heading_rad.to_degrees(),
                d.trajectory_chain_rms_m,
                d.trajectory_refined_rms_m,
                d.raw_robot_p95_m,
                r.counts.transition_edges,
                r.counts.co_observation_edges,
                r.counts.sighting_edges,
                r.pose_graph.iterations,
            );
            drifts.push(d);
        }
        let (chain, refined) = mean_drift(&drifts);
        let wins = drifts
            .iter()
            .filter(|d| d.refined.max_position_m < d.chain.max_position_m)
            .count();
        let traj = |pick: fn(&synthetic::LoopDrift) -> f64| {
            drifts.iter().map(pick).sum::<f64>() / drifts.len() as f64
        };
        println!(
            "refined max position error below the chain's in {wins} of {} seeds; mean \
             trajectory RMS chain {:.3} m, refined {:.3} m",
            drifts.len(),
            traj(|d| d.trajectory_chain_rms_m),
            traj(|d| d.trajectory_refined_rms_m),
        );
        println!(
            "mean of {} seeds | {:.3} {:.3} {:.2} {:.2} | {:.3} {:.3} {:.2} {:.2}",
            drifts.len(),
            chain.mean_position_m,
            chain.max_position_m,
            chain.mean_heading_rad.to_degrees(),
            chain.max_heading_rad.to_degrees(),
            refined.mean_position_m,
            refined.max_position_m,
            refined.mean_heading_rad.to_degrees(),
            refined.max_heading_rad.to_degrees(),
        );
        (chain, refined)
    }

    /// The drift report: a 20 m × 10 m ring of 12 cuboids 5 m apart, closed by a
    /// transition back to the anchor. Errors after aligning by the anchor. Run with
    /// `--nocapture` to see the table.
    #[test]
    fn loop_drift_pose_graph_beats_chain() {
        let with_glances = LoopScenario::default();
        let (chain, refined) = drift_table("transitions + sightings", &with_glances, 1..=30);
        assert!(refined.max_position_m < chain.max_position_m);
        assert!(refined.mean_position_m < chain.mean_position_m);
        assert!(refined.max_heading_rad < chain.max_heading_rad);
        let paper = LoopScenario {
            glance_period_s: None,
            ..LoopScenario::default()
        };
        let (chain, refined) = drift_table("transitions only (one loop closure)", &paper, 1..=30);
        assert!(refined.max_position_m < chain.max_position_m);
        assert!(refined.mean_position_m < chain.mean_position_m);
    }

    /// The edges' information matrices agree with their actual errors (evaluated at the
    /// true poses): the mean `eᵀΩe` is near its expectation of 3, neither overconfident
    /// nor far too timid.
    #[test]
    fn edge_information_is_consistent_with_the_truth() {
        for seed in 1..=3 {
            let (s, r, _) =
                loop_drift(&LoopScenario::default(), seed, &SurveyConfig::default()).unwrap();
            let truth = |id: u32| cuboid_floor_pose(s.truth.cuboid(id).unwrap());
            for kind in [EdgeKind::Transition, EdgeKind::Sighting] {
                let chis: Vec<f64> = r
                    .edges
                    .iter()
                    .filter(|e| e.kind == kind)
                    .map(|e| {
                        let d = e.measured.inverse()
                            * truth(e.from_cuboid).inverse()
                            * truth(e.to_cuboid);
                        let v = Vector3::new(d.translation.x, d.translation.y, heading(&d));
                        (v.transpose() * e.information * v)[(0, 0)]
                    })
                    .collect();
                let mean = chis.iter().sum::<f64>() / chis.len() as f64;
                println!(
                    "seed {seed} {kind:?}: {} edges, mean chi² {mean:.2}",
                    chis.len()
                );
                assert!((0.5..6.0).contains(&mean), "seed {seed} {kind:?}: {mean}");
            }
        }
    }

    #[test]
    fn errors_name_the_problem() {
        let truth = [
            cuboid(1, 0.0, 3.0, 0.3, 2.0),
            cuboid(2, 2.0, 3.5, -1.0, 2.0),
        ];
        let templates: Vec<CuboidTemplate> =
            truth.iter().map(CuboidTemplate::from_cuboid).collect();
        let base = pose2(1.0, 0.0, 1.2);
        let obs = vec![
            see(0.0, &base, &truth[0], 2, 0.4, 0.3),
            see(1.0, &base, &truth[1], 1, 0.4, 0.3),
        ];
        assert_eq!(run(&templates, &[], &[]), Err(SurveyError::NoObservations));
        let tr = |from, to, start_s, end_s| Transition {
            start_s,
            end_s,
            from_cuboid: from,
            to_cuboid: to,
        };
        assert_eq!(
            run(&templates, &obs, &[tr(1, 5, 0.0, 1.0)]),
            Err(SurveyError::UnknownCuboid {
                transition: 0,
                cuboid: 5
            })
        );
        let e = run(&templates, &obs, &[tr(1, 2, 0.0, 1.0), tr(1, 2, 2.0, 3.0)]).unwrap_err();
        assert_eq!(
            e,
            SurveyError::NotTracked {
                transition: 1,
                start_s: 2.0,
                from_cuboid: 1,
                tracked: 2
            }
        );
        assert!(e.to_string().contains("tracking cuboid 2"), "{e}");
        let e = run(&templates, &obs, &[tr(1, 2, 0.5, 0.9)]).unwrap_err();
        assert!(
            matches!(
                e,
                SurveyError::EmptyTransition {
                    transition: 0,
                    cuboid: 1,
                    ..
                }
            ),
            "{e}"
        );
        let e = run(&templates, &obs, &[tr(1, 2, 1.0, 0.0)]).unwrap_err();
        assert!(matches!(e, SurveyError::InvalidTransition { .. }), "{e}");
        let e = run(&templates, &obs, &[tr(1, 2, 0.0, 1.0), tr(2, 1, 0.5, 2.0)]).unwrap_err();
        assert!(e.to_string().contains("overlaps"), "{e}");
        // Unknown ArUco ids are counted and skipped.
        let mut with_unknown = obs.clone();
        with_unknown.push(FaceObservation {
            aruco_id: 999,
            ..obs[0]
        });
        let r = run(&templates, &with_unknown, &[tr(1, 2, 0.0, 1.0)]).unwrap();
        assert_eq!(r.counts.unknown_aruco, 1);
        assert_eq!(r.counts.observations, 3);
        let only_unknown = [FaceObservation {
            aruco_id: 999,
            ..obs[0]
        }];
        assert_eq!(
            run(&templates, &only_unknown, &[]),
            Err(SurveyError::NoKnownObservations { unknown: 1 })
        );
    }
}
