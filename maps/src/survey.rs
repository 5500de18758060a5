//! Marker geometry for mapping (the paper's "Environment Mapping" with marker poses):
//! from face observations and pan/tilt to the robot's pose, from "switch marker"
//! transitions to the world poses of new cuboids, and (beyond the paper) a least-squares
//! pose graph over all cuboids.
//!
//! The types below are the interface between the mapping robot's tracker (real or
//! simulated, see `waymark_backends::sim::survey`) and the survey solver in this module.
//!
//! Frames are those of [`crate::pose`]; the base pose from one observation is
//! [`crate::pose::world_from_base`] composed with the turret's pan and tilt.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::pose::Pose3;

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
