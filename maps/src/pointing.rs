//! Turret pointing: the pan and tilt that put a world point on the camera's optical axis.
//!
//! The inverse of [`crate::pose::turret_from_camera`], derived from the frames rather
//! than transcribed from the paper (whose `θp = Pa + atan(..)` has the heading's sign
//! wrong and loses the quadrant). With `R = Rz(pan) · Ry(−tilt)` and the camera offset
//! `o` (tilt frame, body axes), a target `t` (turret frame) lies on the optical axis
//! (body `+x` of the tilted frame) exactly when `Rᵀ t = o + λ x̂` with `λ > 0`, that is
//! when the target, seen in the panned and tilted frame, has `y = o.y` and `z = o.z`:
//!
//! * pan: `Rz(−pan) t` must have `y = o.y`, so `pan = atan2(t.y, t.x) − asin(o.y / r)`
//!   with `r = hypot(t.x, t.y)`; its forward component is then `a = √(r² − o.y²)`;
//! * tilt: `Ry(tilt)` of `(a, t.z)` must have `z = o.z`, so
//!   `tilt = atan2(t.z, a) − asin(o.z / ρ)` with `ρ = hypot(a, t.z)`.
//!
//! Both are closed form and exact for any offset; the target must be farther from the
//! pan axis than the offset (otherwise the camera cannot see it and the nearest
//! feasible direction is returned). The pan is in `(−π, π]`; the firmware's wrap at its
//! 10°..350° limits and its tilt clamp belong to the turret backend.

use nalgebra::{Point2, Point3};

use crate::angle;
use crate::markers::{Cuboid, Face, MarkerDb, world_from_face};
use crate::pose::{Pose2, lift};
use crate::survey::RigGeometry;

/// Pan and tilt (radians) that put `target_world` on the camera's optical axis, for the
/// base at `world_from_base` (on the floor) and the rig's geometry. See the module docs
/// for the derivation.
pub fn aim(world_from_base: &Pose2, target_world: &Point3<f64>, rig: &RigGeometry) -> (f64, f64) {
    let world_from_turret = lift(world_from_base, 0.0) * rig.base_from_turret;
    let target = world_from_turret.inverse() * target_world;
    aim_in_turret(&target, rig)
}

/// [`aim`] for a target already in the turret frame.
pub fn aim_in_turret(target: &Point3<f64>, rig: &RigGeometry) -> (f64, f64) {
    let o = rig.camera_offset_m;
    let r = target.x.hypot(target.y);
    let pan = if r > o.y.abs() {
        target.y.atan2(target.x) - (o.y / r).asin()
    } else {
        target.y.atan2(target.x)
    };
    let a = (r * r - o.y * o.y).max(0.0).sqrt();
    let rho = a.hypot(target.z);
    let tilt = if rho > o.z.abs() {
        target.z.atan2(a) - (o.z / rho).asin()
    } else {
        target.z.atan2(a)
    };
    (angle::normalize(pan), tilt)
}

/// The face of `cuboid` most facing a viewer at `viewer` (floor point): the one whose
/// normal is closest in direction to the bearing from the cuboid to the viewer.
pub fn best_face(cuboid: &Cuboid, viewer: Point2<f64>) -> Option<&Face> {
    let to_viewer = viewer - cuboid.floor_position();
    let bearing = to_viewer.y.atan2(to_viewer.x);
    cuboid.faces.iter().min_by(|a, b| {
        let da = angle::difference(a.normal_yaw_rad, bearing).abs();
        let db = angle::difference(b.normal_yaw_rad, bearing).abs();
        da.total_cmp(&db)
    })
}

/// The face of cuboid `cuboid_id` that a wearer at `world_from_base` should track (the
/// one most facing them), with its cuboid; `None` if the database has no such cuboid or
/// it has no faces.
pub fn face_to_track<'a>(
    db: &'a MarkerDb,
    world_from_base: &Pose2,
    cuboid_id: u32,
) -> Option<(&'a Cuboid, &'a Face)> {
    let cuboid = db.cuboid(cuboid_id)?;
    let viewer = Point2::from(world_from_base.translation.vector);
    best_face(cuboid, viewer).map(|f| (cuboid, f))
}

/// Pan and tilt that put the centre of `face` on the optical axis (see [`aim`]).
pub fn aim_at_face(
    world_from_base: &Pose2,
    cuboid: &Cuboid,
    face: &Face,
    rig: &RigGeometry,
) -> (f64, f64) {
    let centre = Point3::from(world_from_face(cuboid, face).translation.vector);
    aim(world_from_base, &centre, rig)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::markers::Face;
    use crate::pose::{pose2, turret_from_camera};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    use proptest::prelude::*;

    fn rigs() -> Vec<RigGeometry> {
        vec![
            RigGeometry::default(),
            // A helmet: turret 1.75 m up, camera offset in all three axes, turret base
            // slightly rolled and yawed on the helmet.
            RigGeometry {
                base_from_turret: Isometry3::from_parts(
                    Translation3::new(0.02, -0.01, 1.75),
                    UnitQuaternion::from_euler_angles(0.02, -0.03, 0.1),
                ),
                camera_offset_m: Vector3::new(0.04, 0.03, 0.06),
            },
        ]
    }

    /// The angle between the optical axis and the ray from the camera to the target.
    fn off_axis_rad(base: &Pose2, target: &Point3<f64>, rig: &RigGeometry) -> f64 {
        let (pan, tilt) = aim(base, target, rig);
        let world_from_camera = lift(base, 0.0)
            * rig.base_from_turret
            * turret_from_camera(pan, tilt, rig.camera_offset_m);
        let in_camera = world_from_camera.inverse() * target;
        assert!(in_camera.z > 0.0, "target behind the camera: {in_camera}");
        in_camera.x.hypot(in_camera.y).atan2(in_camera.z)
    }

    proptest! {
        #[test]
        fn aim_round_trips_through_turret_from_camera(
            x in -10.0f64..10.0, y in -10.0f64..10.0, th in -3.2f64..3.2,
            dx in -6.0f64..6.0, dy in -6.0f64..6.0, z in 0.3f64..3.0,
        ) {
            prop_assume!(dx.hypot(dy) > 0.5);
            let base = pose2(x, y, th);
            let target = Point3::new(x + dx, y + dy, z);
            for rig in rigs() {
                let err = off_axis_rad(&base, &target, &rig);
                prop_assert!(err < 1e-6, "off axis by {err} rad");
            }
        }
    }

    #[test]
    fn aim_handles_targets_behind_above_and_below() {
        let base = pose2(1.0, 2.0, 0.7);
        for rig in rigs() {
            for (dx, dy, z) in [
                (-3.0, 0.1, 2.2),
                (0.2, -2.5, 0.4),
                (0.8, 0.3, 3.0),
                (4.0, 4.0, 1.75),
            ] {
                let err = off_axis_rad(&base, &Point3::new(1.0 + dx, 2.0 + dy, z), &rig);
                assert!(err < 1e-6, "{err}");
            }
        }
        // Straight ahead at turret height with no offset: pan 0, tilt 0.
        let rig = RigGeometry {
            base_from_turret: Isometry3::translation(0.0, 0.0, 1.5),
            camera_offset_m: Vector3::zeros(),
        };
        let (pan, tilt) = aim(&pose2(0.0, 0.0, 0.0), &Point3::new(3.0, 0.0, 1.5), &rig);
        assert!(pan.abs() < 1e-12 && tilt.abs() < 1e-12);
        // The wearer faces +y: a target on +x is to the right (negative pan).
        let (pan, _) = aim(
            &pose2(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            &Point3::new(3.0, 0.0, 1.5),
            &rig,
        );
        assert!((pan + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn the_face_most_facing_the_wearer_is_tracked() {
        let cuboid = Cuboid {
            id: 4,
            position: Point3::new(5.0, 5.0, 2.3),
            half_depth_m: 0.1,
            faces: (0..4)
                .map(|k| Face {
                    aruco_id: 10 + k,
                    normal_yaw_rad: f64::from(k) * std::f64::consts::FRAC_PI_2,
                })
                .collect(),
        };
        let db = MarkerDb {
            dictionary: "DICT_4X4_50".into(),
            marker_length_m: 0.2,
            cuboids: vec![cuboid],
            id_reuse_separation_m: None,
        };
        for (x, y, id) in [
            (8.0, 5.5, 10),
            (5.2, 9.0, 11),
            (1.0, 4.0, 12),
            (4.0, 1.0, 13),
        ] {
            let (_, f) = face_to_track(&db, &pose2(x, y, 1.0), 4).unwrap();
            assert_eq!(f.aruco_id, id, "from ({x}, {y})");
        }
        assert!(face_to_track(&db, &pose2(0.0, 0.0, 0.0), 99).is_none());
    }
}
