//! The marker database: cuboids hung in the building, each with ArUco faces.
//!
//! A cuboid carries four faces (two in corridors) whose normals are 90° apart. A face's
//! frame follows OpenCV's ArUco convention: x right, y up, z out of the face towards the
//! viewer; its origin is the face centre.

use nalgebra::{
    Isometry3, Matrix3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use serde::{Deserialize, Serialize};

use crate::pose::Pose3;

/// One ArUco face of a cuboid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Face {
    /// The ArUco id printed on the face (in the database's dictionary).
    pub aruco_id: u32,
    /// World heading of the face normal (the direction a viewer looks *from*), radians.
    pub normal_yaw_rad: f64,
}

/// A marker cuboid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cuboid {
    /// Cuboid id, unique in the database.
    pub id: u32,
    /// Centre of the cuboid, world metres (`z` is the hanging height of the face centres).
    pub position: Point3<f64>,
    /// Half the cuboid's depth: the distance from its centre to each face, metres.
    pub half_depth_m: f64,
    /// The faces.
    pub faces: Vec<Face>,
}

impl Cuboid {
    /// The cuboid centre on the floor plane.
    pub fn floor_position(&self) -> Point2<f64> {
        Point2::new(self.position.x, self.position.y)
    }
}

/// The marker database a localizer needs.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerDb {
    /// ArUco dictionary name, e.g. `DICT_4X4_50`.
    pub dictionary: String,
    /// Side of the black square of every face, metres.
    pub marker_length_m: f64,
    /// The cuboids.
    pub cuboids: Vec<Cuboid>,
    /// `None`: every ArUco id appears on one face only. `Some(d)`: a large building
    /// reuses ids, but two faces with the same id are always at least `d` metres apart
    /// (more than twice the distance at which a marker can be detected), so the id and
    /// the wearer's approximate position identify the face ([`MarkerDb::face_near`]).
    #[serde(default)]
    pub id_reuse_separation_m: Option<f64>,
}

impl MarkerDb {
    /// The cuboid and face carrying an ArUco id.
    pub fn face(&self, aruco_id: u32) -> Option<(&Cuboid, &Face)> {
        self.cuboids.iter().find_map(|c| {
            c.faces
                .iter()
                .find(|f| f.aruco_id == aruco_id)
                .map(|f| (c, f))
        })
    }

    /// The face carrying an ArUco id nearest to a floor point (where the wearer is
    /// believed to be): with reused ids ([`MarkerDb::id_reuse_separation_m`]) the only
    /// one that can be in view.
    pub fn face_near(&self, aruco_id: u32, near: Point2<f64>) -> Option<(&Cuboid, &Face)> {
        self.cuboids
            .iter()
            .flat_map(|c| {
                c.faces
                    .iter()
                    .filter(move |f| f.aruco_id == aruco_id)
                    .map(move |f| (c, f))
            })
            .min_by(|a, b| {
                let da = (a.0.floor_position() - near).norm();
                let db = (b.0.floor_position() - near).norm();
                da.total_cmp(&db)
            })
    }

    /// The cuboid with an id.
    pub fn cuboid(&self, id: u32) -> Option<&Cuboid> {
        self.cuboids.iter().find(|c| c.id == id)
    }
}

/// The world pose of a face (`world_from_face`).
pub fn world_from_face(cuboid: &Cuboid, face: &Face) -> Pose3 {
    let (s, c) = face.normal_yaw_rad.sin_cos();
    let z = Vector3::new(c, s, 0.0); // normal, out of the face
    let y = Vector3::z(); // up
    let x = y.cross(&z); // right, seen from the front
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    let centre = cuboid.position.coords + z * cuboid.half_depth_m;
    Isometry3::from_parts(
        Translation3::from(centre),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn face_frame_is_right_handed_and_faces_out() {
        let cub = Cuboid {
            id: 3,
            position: Point3::new(1.0, 2.0, 2.5),
            half_depth_m: 0.1,
            faces: vec![Face {
                aruco_id: 7,
                normal_yaw_rad: std::f64::consts::FRAC_PI_2,
            }],
        };
        let p = world_from_face(&cub, &cub.faces[0]);
        let z = p.rotation * Vector3::z();
        assert!((z - Vector3::y()).norm() < 1e-12);
        assert!((p.translation.vector - Vector3::new(1.0, 2.1, 2.5)).norm() < 1e-12);
        let x = p.rotation * Vector3::x();
        let y = p.rotation * Vector3::y();
        assert!((x.cross(&y) - z).norm() < 1e-12);
        assert!((y - Vector3::z()).norm() < 1e-12);
    }
}
