//! SE(2) and SE(3) poses and the named frames of waymark.
//!
//! Transforms read right to left: `world_from_base * point_in_base` is a point in the
//! world frame. The frames are:
//!
//! | frame | axes | what it is |
//! |---|---|---|
//! | `world` | x, y on the floor, z up | the map frame of the [`crate::grid::OccupancyGrid`] |
//! | `base` | x forward, y left, z up, on the floor | the robot base or the wearer's feet |
//! | `turret` | x forward, y left, z up | the pan-tilt turret's fixed base, on the robot or helmet |
//! | `camera` | OpenCV optical: x right, y down, z forward | the turret camera |
//! | `face` | OpenCV ArUco marker: x right, y up, z out of the face | one face of a marker cuboid |
//!
//! The pose of the base from one marker observation is derived by composing frames
//! (never by transcribing the paper's formulas, which contain typos):
//!
//! `world_from_base = world_from_face · camera_from_face⁻¹ · turret_from_camera(pan, tilt)⁻¹ · base_from_turret⁻¹`
//!
//! See [`world_from_base`].

use nalgebra::{
    Isometry2, Isometry3, Matrix3, Point2, Rotation3, Translation3, UnitQuaternion, Vector3,
};

use crate::angle;

/// A pose on the floor: translation in metres, heading in radians (x axis = heading 0,
/// counter-clockwise positive).
pub type Pose2 = Isometry2<f64>;

/// A pose in space, metres.
pub type Pose3 = Isometry3<f64>;

/// Builds a [`Pose2`] from `x`, `y` (metres) and heading `theta` (radians).
pub fn pose2(x: f64, y: f64, theta_rad: f64) -> Pose2 {
    Isometry2::new(nalgebra::Vector2::new(x, y), angle::normalize(theta_rad))
}

/// The heading of a floor pose in `(-π, π]`.
pub fn heading(pose: &Pose2) -> f64 {
    angle::normalize(pose.rotation.angle())
}

/// The position of a floor pose as a point.
pub fn position(pose: &Pose2) -> Point2<f64> {
    Point2::from(pose.translation.vector)
}

/// Lifts a floor pose into space at height `z_m`, rotating only about z.
pub fn lift(pose: &Pose2, z_m: f64) -> Pose3 {
    Isometry3::from_parts(
        Translation3::new(pose.translation.x, pose.translation.y, z_m),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), pose.rotation.angle()),
    )
}

/// Projects a pose in space onto the floor: keeps x and y, and takes as heading the
/// direction of the pose's x axis projected onto the floor plane.
///
/// Used for `base` poses (x forward). If the x axis points straight up or down, the
/// heading is taken from the y axis instead (rotated by −90°), so the result is always
/// defined.
pub fn project_to_floor(pose: &Pose3) -> Pose2 {
    let x_axis = pose.rotation * Vector3::x();
    let theta = if x_axis.x.hypot(x_axis.y) > 1e-9 {
        x_axis.y.atan2(x_axis.x)
    } else {
        let y_axis = pose.rotation * Vector3::y();
        y_axis.y.atan2(y_axis.x) - std::f64::consts::FRAC_PI_2
    };
    pose2(pose.translation.x, pose.translation.y, theta)
}

/// Rotation taking OpenCV optical axes (x right, y down, z forward) to body axes
/// (x forward, y left, z up): `body_from_optical`.
pub fn body_from_optical() -> Rotation3<f64> {
    // Columns: the optical axes expressed in the body frame.
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ))
}

/// The camera in the turret frame for a pan and tilt (radians): pan about the turret's
/// z axis (counter-clockwise seen from above), then tilt about the panned y axis
/// (positive tilt looks up), then `tilt_from_camera_offset` (the camera's mounting
/// offset from the tilt axis, body axes), then the optical axes.
pub fn turret_from_camera(pan_rad: f64, tilt_rad: f64, camera_offset_m: Vector3<f64>) -> Pose3 {
    let pan = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), pan_rad);
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -tilt_rad);
    let optical = UnitQuaternion::from_rotation_matrix(&body_from_optical());
    let turret_from_tilt = Isometry3::from_parts(Translation3::identity(), pan * tilt);
    let tilt_from_camera = Isometry3::from_parts(Translation3::from(camera_offset_m), optical);
    turret_from_tilt * tilt_from_camera
}

/// The base pose in the world from one face observation, composing frames:
///
/// `world_from_face · camera_from_face⁻¹ · turret_from_camera⁻¹ · base_from_turret⁻¹`.
pub fn world_from_base(
    world_from_face: &Pose3,
    camera_from_face: &Pose3,
    turret_from_camera: &Pose3,
    base_from_turret: &Pose3,
) -> Pose3 {
    world_from_face
        * camera_from_face.inverse()
        * turret_from_camera.inverse()
        * base_from_turret.inverse()
}

/// A timestamped pose of the base (the wearer or the robot) in the world, as a localizer
/// publishes it. The dialog never guides on an estimate older than its staleness limit.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PoseEstimate {
    /// `world_from_base` on the floor.
    pub world_from_base: Pose2,
    /// When the pose was measured (the camera frame's time), seconds on the run's clock.
    pub stamp_s: f64,
    /// Quality in `[0, 1]`: 1 is a fresh detection of a near marker.
    pub quality: f32,
    /// The cuboid the pose was measured from, if any.
    pub marker_id: Option<u32>,
}

impl PoseEstimate {
    /// Age of the estimate at time `now_s`, seconds.
    pub fn age_s(&self, now_s: f64) -> f64 {
        now_s - self.stamp_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn arb_pose2() -> impl Strategy<Value = Pose2> {
        (-50.0f64..50.0, -50.0f64..50.0, -10.0f64..10.0).prop_map(|(x, y, t)| pose2(x, y, t))
    }

    fn arb_pose3() -> impl Strategy<Value = Pose3> {
        (
            prop::array::uniform3(-20.0f64..20.0),
            prop::array::uniform3(-PI..PI),
        )
            .prop_map(|(t, r)| {
                Isometry3::from_parts(
                    Translation3::new(t[0], t[1], t[2]),
                    UnitQuaternion::from_euler_angles(r[0], r[1], r[2]),
                )
            })
    }

    proptest! {
        #[test]
        fn se2_compose_inverse_round_trip(a in arb_pose2(), b in arb_pose2()) {
            let ab = a * b;
            let back = a.inverse() * ab;
            prop_assert!((back.translation.vector - b.translation.vector).norm() < 1e-9);
            prop_assert!(angle::difference(heading(&back), heading(&b)).abs() < 1e-9);
            let id = ab * ab.inverse();
            prop_assert!(id.translation.vector.norm() < 1e-9);
        }

        #[test]
        fn se3_compose_inverse_round_trip(a in arb_pose3(), b in arb_pose3()) {
            let back = a.inverse() * (a * b);
            prop_assert!((back.translation.vector - b.translation.vector).norm() < 1e-9);
            prop_assert!(back.rotation.angle_to(&b.rotation) < 1e-9);
        }

        #[test]
        fn lift_then_project_is_identity(p in arb_pose2(), z in -3.0f64..3.0) {
            let q = project_to_floor(&lift(&p, z));
            prop_assert!((q.translation.vector - p.translation.vector).norm() < 1e-9);
            prop_assert!(angle::difference(heading(&q), heading(&p)).abs() < 1e-9);
        }

        /// Place a base, a turret and a face; compute what the camera sees; recover the base.
        #[test]
        fn world_from_base_round_trip(
            base in arb_pose2(),
            pan in -PI..PI,
            tilt in -1.2f64..1.5,
            face in arb_pose3(),
        ) {
            let world_from_base_true = lift(&base, 0.0);
            let base_from_turret = Isometry3::translation(0.05, 0.0, 1.70);
            let turret_from_cam = turret_from_camera(pan, tilt, Vector3::new(0.03, 0.0, 0.05));
            let world_from_camera = world_from_base_true * base_from_turret * turret_from_cam;
            let camera_from_face = world_from_camera.inverse() * face;
            let recovered = world_from_base(&face, &camera_from_face, &turret_from_cam, &base_from_turret);
            prop_assert!((recovered.translation.vector - world_from_base_true.translation.vector).norm() < 1e-9);
            prop_assert!(recovered.rotation.angle_to(&world_from_base_true.rotation) < 1e-9);
        }
    }

    #[test]
    fn camera_looks_along_pan_direction() {
        // At pan 90°, tilt 0 the optical z axis points along the turret's +y.
        let t = turret_from_camera(PI / 2.0, 0.0, Vector3::zeros());
        let z = t.rotation * Vector3::z();
        assert!((z - Vector3::y()).norm() < 1e-12);
        // Positive tilt looks up.
        let t = turret_from_camera(0.0, 0.3, Vector3::zeros());
        let z = t.rotation * Vector3::z();
        assert!(z.z > 0.29 && z.x > 0.9);
        // Image y (down) points down when level.
        let y = turret_from_camera(0.0, 0.0, Vector3::zeros()).rotation * Vector3::y();
        assert!((y + Vector3::z()).norm() < 1e-12);
    }
}
