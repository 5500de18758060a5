//! The simulated world: the ground-truth floor plan, the marker cuboids hung in it, and
//! the wearer's true body pose that the walker moves and every sim backend reads.

use std::sync::{Arc, Mutex, PoisonError};

use nalgebra::Point2;
use waymark_maps::grid::{Cell, OccupancyGrid};
use waymark_maps::markers::MarkerDb;
use waymark_maps::placement::detection::Detection;
use waymark_maps::pose::{Pose2, position};

/// The ground truth every sim backend reads: the true floor plan and the true markers.
///
/// Distances to markers are measured on the floor plane, from a floor point to the
/// cuboid's floor position (the cuboids hang above the corridor, so they never block the
/// floor grid themselves).
#[derive(Clone, Debug, PartialEq)]
pub struct SimWorld {
    /// The ground-truth occupancy grid (ROS conventions).
    pub grid: OccupancyGrid,
    /// The cuboids hung in the building.
    pub markers: MarkerDb,
}

impl SimWorld {
    /// A world from a grid and a marker database.
    pub fn new(grid: OccupancyGrid, markers: MarkerDb) -> Self {
        Self { grid, markers }
    }

    /// True when a world point lies in a free (walkable) cell of the ground truth.
    pub fn is_free(&self, p: Point2<f64>) -> bool {
        self.grid.cell_at(p).is_some_and(|c| self.grid.is_free(c))
    }

    /// True when the straight line from `from` to `to` crosses only free cells.
    ///
    /// Occupied, uncertain and unknown cells block the view, and so does leaving the
    /// grid. The cell that contains `to` itself is not tested, so a target mounted on a
    /// wall (in an occupied cell) can still be seen from the corridor.
    pub fn line_of_sight(&self, from: Point2<f64>, to: Point2<f64>) -> bool {
        let target: Option<Cell> = self.grid.cell_at(to);
        self.grid
            .cells_on_segment(from, to, |c| Some(c) == target || self.grid.is_free(c))
    }

    /// Every cuboid within `range_m` (floor distance) of `from` and in line of sight,
    /// as `(cuboid id, distance in metres)`, nearest first (ties by id). The paper's
    /// model: whether a face is turned towards the camera is not asked
    /// ([`SimWorld::detectable_cuboids`] asks).
    pub fn visible_cuboids(&self, from: Point2<f64>, range_m: f64) -> Vec<(u32, f64)> {
        self.detectable_cuboids(from, range_m, &Detection::paper())
    }

    /// Every cuboid within `range_m` of `from`, in line of sight, with a face that
    /// `detection` says the camera at `from` detects, nearest first (ties by id).
    pub fn detectable_cuboids(
        &self,
        from: Point2<f64>,
        range_m: f64,
        detection: &Detection,
    ) -> Vec<(u32, f64)> {
        let mut seen: Vec<(u32, f64)> = self
            .markers
            .cuboids
            .iter()
            .filter_map(|c| {
                let at = c.floor_position();
                let d = (at - from).norm();
                (d <= range_m
                    && detection.sees_cuboid(from, c, self.markers.marker_length_m)
                    && self.line_of_sight(from, at))
                .then_some((c.id, d))
            })
            .collect();
        seen.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        seen
    }

    /// The nearest cuboid within `range_m` and in line of sight of `from`, if any (the
    /// paper's model, as [`SimWorld::visible_cuboids`]).
    pub fn nearest_visible(&self, from: Point2<f64>, range_m: f64) -> Option<(u32, f64)> {
        self.visible_cuboids(from, range_m).into_iter().next()
    }

    /// The nearest cuboid detectable from `from` ([`SimWorld::detectable_cuboids`]).
    pub fn nearest_detectable(
        &self,
        from: Point2<f64>,
        range_m: f64,
        detection: &Detection,
    ) -> Option<(u32, f64)> {
        self.detectable_cuboids(from, range_m, detection)
            .into_iter()
            .next()
    }

    /// The floor distance from `from` to a cuboid, if it is within `range_m`, in line of
    /// sight and detectable under `detection`; `None` otherwise (or if there is no such
    /// cuboid).
    pub fn detectable_distance(
        &self,
        from: Point2<f64>,
        cuboid_id: u32,
        range_m: f64,
        detection: &Detection,
    ) -> Option<f64> {
        let c = self.markers.cuboid(cuboid_id)?;
        let at = c.floor_position();
        let d = (at - from).norm();
        (d <= range_m
            && detection.sees_cuboid(from, c, self.markers.marker_length_m)
            && self.line_of_sight(from, at))
        .then_some(d)
    }
}

/// The wearer's (or robot's) true state at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// The true `world_from_base` pose on the floor.
    pub pose: Pose2,
    /// The time this state holds for, seconds on the run's clock.
    pub stamp_s: f64,
}

/// The true body state shared between the walker (which writes it) and the sim
/// backends (which read it). Cloning gives another handle to the same body; it is
/// `Send + Sync` and cheap to lock, and a panicked writer never poisons it for readers
/// (the state is a plain `Copy` value, always whole).
#[derive(Clone, Debug)]
pub struct SharedBody(Arc<Mutex<Body>>);

impl SharedBody {
    /// A body standing at `pose` at time `stamp_s`.
    pub fn new(pose: Pose2, stamp_s: f64) -> Self {
        Self(Arc::new(Mutex::new(Body { pose, stamp_s })))
    }

    /// The current true state.
    pub fn get(&self) -> Body {
        *self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Replaces the true state.
    pub fn set(&self, body: Body) {
        *self.0.lock().unwrap_or_else(PoisonError::into_inner) = body;
    }

    /// The current true pose.
    pub fn true_pose(&self) -> Pose2 {
        self.get().pose
    }

    /// The current true position on the floor.
    pub fn true_position(&self) -> Point2<f64> {
        position(&self.get().pose)
    }
}

/// What a sim backend needs: the world and the body it observes.
#[derive(Clone, Debug)]
pub struct SimContext {
    /// The ground truth.
    pub world: Arc<SimWorld>,
    /// The body the sim sensors are carried on.
    pub body: SharedBody,
}

impl SimContext {
    /// A context for the demo building with the body at [`super::building::start_pose`]
    /// at time 0.
    pub fn demo() -> Self {
        Self {
            world: Arc::new(super::building::demo_building().world()),
            body: SharedBody::new(super::building::start_pose(), 0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use waymark_maps::grid::{FREE, OCCUPIED};
    use waymark_maps::markers::{Cuboid, Face};
    use waymark_maps::pose::pose2;

    #[test]
    fn detectable_needs_a_face_turned_towards_the_camera() {
        let w = tiny();
        // Cuboid 2 at x = 4 faces +x (yaw 0): seen from x = 4.5..4.95 (before the wall),
        // not from behind it at x = 3.
        let m = Detection::default();
        assert!(
            w.detectable_distance(Point2::new(3.0, 2.0), 2, 10.0, &m)
                .is_none()
        );
        assert!(
            w.detectable_distance(Point2::new(3.0, 2.0), 2, 10.0, &Detection::paper())
                .is_some()
        );
        assert!(
            w.detectable_distance(Point2::new(4.9, 2.0), 2, 10.0, &m)
                .is_some()
        );
        // From x = 3, cuboid 1 (x = 2, facing +x) is the nearest detectable one.
        assert_eq!(
            w.nearest_detectable(Point2::new(3.0, 2.0), 10.0, &m)
                .map(|s| s.0),
            Some(1)
        );
    }

    fn tiny() -> SimWorld {
        // 10 m × 4 m, a wall at x = 5 m with no gap.
        let mut g = OccupancyGrid::new(100, 40, 0.1, [0.0, 0.0], FREE);
        for y in 0..40 {
            g.set((50, y), OCCUPIED);
        }
        let cub = |id, x: f64| Cuboid {
            id,
            position: Point3::new(x, 2.0, 2.5),
            half_depth_m: 0.1,
            faces: vec![Face {
                aruco_id: id,
                normal_yaw_rad: 0.0,
            }],
        };
        SimWorld::new(
            g,
            MarkerDb {
                id_reuse_separation_m: None,
                dictionary: "DICT_4X4_50".into(),
                marker_length_m: 0.2,
                cuboids: vec![cub(1, 2.0), cub(2, 4.0), cub(3, 7.0)],
            },
        )
    }

    #[test]
    fn visibility_is_sorted_and_blocked_by_walls() {
        let w = tiny();
        let seen = w.visible_cuboids(Point2::new(1.0, 2.0), 10.0);
        assert_eq!(seen.iter().map(|s| s.0).collect::<Vec<_>>(), vec![1, 2]);
        assert!((seen[0].1 - 1.0).abs() < 1e-12);
        assert_eq!(w.nearest_visible(Point2::new(1.0, 2.0), 0.5), None);
        assert_eq!(
            w.nearest_visible(Point2::new(8.0, 2.0), 10.0).map(|s| s.0),
            Some(3)
        );
        assert_eq!(
            w.detectable_distance(Point2::new(8.0, 2.0), 2, 10.0, &Detection::paper()),
            None
        );
    }

    #[test]
    fn shared_body_is_shared() {
        let a = SharedBody::new(pose2(1.0, 2.0, 0.5), 0.0);
        let b = a.clone();
        b.set(Body {
            pose: pose2(3.0, 4.0, 0.0),
            stamp_s: 1.0,
        });
        assert_eq!(a.true_position(), Point2::new(3.0, 4.0));
        fn is_send_sync<T: Send + Sync>() {}
        is_send_sync::<SharedBody>();
    }
}
