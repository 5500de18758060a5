//! Which cuboid to keep in view: the nearest, with the paper's hand-over hysteresis.
//!
//! As in the paper, the choice is made from the pose and the marker database (the
//! turret must be pointed at a cuboid before the camera can see it), by distance from
//! the camera — the same distance the tracker's range limit applies to the faces it
//! measures, so that a cuboid is never chosen whose faces would all be dropped as out of
//! range (a cuboid 4.2 m away along the floor and 0.7 m higher than the camera is 4.26 m
//! from it: chosen by floor distance, never measured, it sent the turret back and forth
//! between it and a nearer one behind). The tracked cuboid is kept until another comes
//! `handover_margin_m` closer.

use nalgebra::{Point2, Point3};
use waymark_maps::markers::MarkerDb;

/// The cuboid to track from a camera at `camera` (world frame): the nearest admissible
/// cuboid within `range_m` of it, unless `tracked` is still admissible and in range and
/// the nearest is not `margin_m` closer than it. `admissible` excludes cuboids that
/// cannot localize (all their faces suspect, say). Returns the cuboid and its distance
/// from the camera.
pub fn choose_cuboid(
    db: &MarkerDb,
    camera: Point3<f64>,
    tracked: Option<u32>,
    range_m: f64,
    margin_m: f64,
    admissible: impl Fn(u32) -> bool,
) -> Option<(u32, f64)> {
    choose_cuboid_ahead(db, camera, None, tracked, range_m, margin_m, admissible)
}

/// A cuboid counts as ahead only when it is at least this far ahead along the heading,
/// metres: one nearly overhead is about to turn both faces away, and the turret hands
/// over while it still sees it, with a small tilt to the next (a hand-over right under
/// a cuboid swings the tilt by 60° and loses three frames).
pub const AHEAD_MIN_M: f64 = 1.0;

/// [`choose_cuboid`] that prefers the cuboids ahead: with `ahead = Some((heading,
/// penalty_m))`, a cuboid less than [`AHEAD_MIN_M`] ahead along `heading` (behind, or
/// nearly overhead) counts `penalty_m` farther in the comparison (not in the range
/// test). The returned distance is the true one.
///
/// Why: a wearer walks under corridor cuboids; right under one, both of its faces turn
/// away and the tracker must hand over. With nearest-first, it hands over to the cuboid
/// behind as soon as its face turns back, then to the one ahead at the midpoint — a
/// half-turn of the turret each time, a third of a second without a frame. Preferring
/// what lies ahead hands over once per cuboid, to where the wearer is going.
pub fn choose_cuboid_ahead(
    db: &MarkerDb,
    camera: Point3<f64>,
    ahead: Option<(f64, f64)>,
    tracked: Option<u32>,
    range_m: f64,
    margin_m: f64,
    admissible: impl Fn(u32) -> bool,
) -> Option<(u32, f64)> {
    let position = camera.xy();
    let penalty = |at: Point2<f64>| match ahead {
        Some((heading, penalty_m)) => {
            let v = at - position;
            let behind = v.x * heading.cos() + v.y * heading.sin() < AHEAD_MIN_M;
            if behind { penalty_m } else { 0.0 }
        }
        None => 0.0,
    };
    let candidates = db
        .cuboids
        .iter()
        .filter(|c| admissible(c.id))
        .map(|c| {
            let d = (c.position - camera).norm();
            (c.id, d, d + penalty(c.floor_position()))
        })
        .filter(|(_, d, _)| *d <= range_m);
    let nearest = candidates
        .clone()
        .min_by(|a, b| a.2.total_cmp(&b.2).then(a.0.cmp(&b.0)))?;
    let kept = tracked.and_then(|id| candidates.clone().find(|(c, _, _)| *c == id));
    let (id, d, _) = match kept {
        Some(k) if nearest.2 > k.2 - margin_m => k,
        _ => nearest,
    };
    Some((id, d))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use waymark_maps::markers::Cuboid;

    /// A camera at `x` on the x axis, `z` metres high.
    fn at_x(x: f64, z: f64) -> Point3<f64> {
        Point3::new(x, 0.0, z)
    }

    /// Cuboids without faces at `(id, x)` on the x axis, `z` metres high.
    fn on_a_line(cuboids: &[(u32, f64)], z: f64) -> MarkerDb {
        MarkerDb {
            dictionary: String::new(),
            marker_length_m: 0.2,
            cuboids: cuboids
                .iter()
                .map(|&(id, x)| Cuboid {
                    id,
                    position: Point3::new(x, 0.0, z),
                    half_depth_m: 0.1,
                    faces: Vec::new(),
                })
                .collect(),
            id_reuse_separation_m: None,
        }
    }

    #[test]
    fn hysteresis_keeps_the_tracked_cuboid_until_another_is_20_cm_closer() {
        let db = on_a_line(&[(1, 0.0), (2, 4.0)], 2.3);
        let at = |x: f64, tracked| {
            choose_cuboid(&db, at_x(x, 1.7), tracked, 10.0, 0.2, |_| true).map(|c| c.0)
        };
        assert_eq!(at(1.0, None), Some(1));
        assert_eq!(at(2.05, Some(1)), Some(1));
        assert_eq!(at(2.09, Some(1)), Some(1));
        assert_eq!(at(2.11, Some(1)), Some(2));
        assert_eq!(at(1.95, Some(2)), Some(2));
        assert_eq!(at(1.89, Some(2)), Some(1));
        assert_eq!(at(1.0, Some(1)).filter(|_| true), Some(1));
        let only_2 = choose_cuboid(&db, at_x(0.0, 1.7), Some(1), 10.0, 0.2, |c| c == 2);
        assert_eq!(only_2.map(|c| c.0), Some(2));
        assert!(choose_cuboid(&db, at_x(20.0, 1.7), None, 5.0, 0.2, |_| true).is_none());
    }

    #[test]
    fn ahead_wins_over_a_nearer_cuboid_behind() {
        let db = on_a_line(&[(1, 0.0), (2, 3.5)], 2.5);
        let east = Some((0.0, 4.25));
        let west = Some((std::f64::consts::PI, 4.25));
        let at = |x: f64, ahead, tracked| {
            choose_cuboid_ahead(&db, at_x(x, 2.5), ahead, tracked, 4.25, 0.2, |_| true).map(|c| c.0)
        };
        // Just past cuboid 1 walking east: 2 (ahead, 3 m) over 1 (behind, 0.5 m).
        assert_eq!(at(0.5, east, Some(2)), Some(2));
        // Nearly under 1 walking east: already 2.
        assert_eq!(at(-0.5, east, Some(1)), Some(2));
        assert_eq!(at(-1.5, east, Some(1)), Some(1));
        assert_eq!(at(0.5, east, None), Some(2));
        assert_eq!(at(0.5, None, Some(2)), Some(1));
        // Walking west there, 1 is ahead.
        assert_eq!(at(0.5, west, Some(2)), Some(1));
        // Nothing ahead in range: the one behind.
        assert_eq!(at(3.8, east, None), Some(2));
        // The distance returned is the true one.
        let d = choose_cuboid_ahead(&db, at_x(0.5, 1.7), west, None, 4.25, 0.2, |_| true);
        assert!((d.unwrap().1 - 0.5f64.hypot(0.8)).abs() < 1e-12);
    }

    #[test]
    fn the_range_limit_is_the_distance_from_the_camera_not_along_the_floor() {
        // 4.2 m along the floor and 0.7 m above the camera: 4.258 m away, beyond the
        // 4.25 m tracking range, and the tracker would drop every face of it.
        let db = on_a_line(&[(1, 4.2)], 2.4);
        let chosen = |z: f64| choose_cuboid(&db, at_x(0.0, z), None, 4.25, 0.2, |_| true);
        assert!(chosen(1.7).is_none());
        assert_eq!(chosen(2.4).map(|c| c.0), Some(1));
    }
}
