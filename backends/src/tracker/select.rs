//! Which cuboid to keep in view: the nearest, with the paper's hand-over hysteresis.
//!
//! As in the paper, the choice is made from the pose and the marker database (the
//! turret must be pointed at a cuboid before the camera can see it), by floor distance.
//! The tracked cuboid is kept until another comes `handover_margin_m` closer.

use nalgebra::Point2;
use waymark_maps::markers::MarkerDb;

/// The cuboid to track from `position`: the nearest admissible cuboid within
/// `range_m`, unless `tracked` is still admissible and in range and the nearest is not
/// `margin_m` closer than it. `admissible` excludes cuboids that cannot localize (all
/// their faces suspect, say). Returns the cuboid and its floor distance.
pub fn choose_cuboid(
    db: &MarkerDb,
    position: Point2<f64>,
    tracked: Option<u32>,
    range_m: f64,
    margin_m: f64,
    admissible: impl Fn(u32) -> bool,
) -> Option<(u32, f64)> {
    let candidates = db
        .cuboids
        .iter()
        .filter(|c| admissible(c.id))
        .map(|c| (c.id, (c.floor_position() - position).norm()))
        .filter(|(_, d)| *d <= range_m);
    let nearest = candidates
        .clone()
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))?;
    let kept = tracked.and_then(|id| candidates.clone().find(|(c, _)| *c == id));
    Some(match kept {
        Some(k) if nearest.1 > k.1 - margin_m => k,
        _ => nearest,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use waymark_maps::markers::Cuboid;

    #[test]
    fn hysteresis_keeps_the_tracked_cuboid_until_another_is_20_cm_closer() {
        let db = MarkerDb {
            dictionary: String::new(),
            marker_length_m: 0.2,
            cuboids: [(1, 0.0), (2, 4.0)]
                .into_iter()
                .map(|(id, x)| Cuboid {
                    id,
                    position: Point3::new(x, 0.0, 2.3),
                    half_depth_m: 0.1,
                    faces: Vec::new(),
                })
                .collect(),
            id_reuse_separation_m: None,
        };
        let at = |x: f64, tracked| {
            choose_cuboid(&db, Point2::new(x, 0.0), tracked, 10.0, 0.2, |_| true).map(|c| c.0)
        };
        assert_eq!(at(1.0, None), Some(1));
        assert_eq!(at(2.05, Some(1)), Some(1));
        assert_eq!(at(2.09, Some(1)), Some(1));
        assert_eq!(at(2.11, Some(1)), Some(2));
        assert_eq!(at(1.95, Some(2)), Some(2));
        assert_eq!(at(1.89, Some(2)), Some(1));
        assert_eq!(at(1.0, Some(1)).filter(|_| true), Some(1));
        let only_2 = choose_cuboid(&db, Point2::new(0.0, 0.0), Some(1), 10.0, 0.2, |c| c == 2);
        assert_eq!(only_2.map(|c| c.0), Some(2));
        assert!(choose_cuboid(&db, Point2::new(20.0, 0.0), None, 5.0, 0.2, |_| true).is_none());
    }
}
