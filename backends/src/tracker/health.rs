//! The self-healing map: faces seen where the database says they are not.
//!
//! Each observed face is checked against a *reference* base pose that does not come
//! from the face itself — the filter's prediction when it is confident, or the
//! agreement of at least two other cuboids in the same frame. From the reference, the
//! face's world pose is estimated
//! (`lift(world_from_base) · base_from_camera(pan, tilt) · camera_from_face`) and
//! compared with the database's `world_from_face`. A face whose residual exceeds
//! `residual_m` or `residual_deg` in `suspect_after_frames` consecutive checks becomes a
//! [`Suspect`], with the evidence, and is excluded from localization until the
//! operator calls [`MarkerTracker::confirm`](super::MarkerTracker::confirm) (re-admit
//! as is) or [`MarkerTracker::accept_moved`](super::MarkerTracker::accept_moved)
//! (move the cuboid in the database to where it was seen). A consistent check resets
//! the streak of a face that is not yet suspect.
//!
//! A face can also be **missing**: the turret was aimed at it from a confident pose
//! within range, and the frame did not show it. Such misses are counted at distinct
//! positions (`missing_spacing_m` apart); after `missing_after_positions` of them
//! without a sighting in between, the face is reported as [`Missing`] ("not seen from N
//! positions where it should be visible") and its cuboid is no longer chosen for the
//! turret, until it is seen again or confirmed.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point2, Translation3, Vector3};
use serde::{Deserialize, Serialize};
use waymark_maps::pose::Pose3;

/// Settings of the map health checks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HealthConfig {
    /// A face seen farther than this from its database position disagrees, metres
    /// (default 0.3).
    pub residual_m: f64,
    /// A face seen turned more than this from its database orientation disagrees,
    /// degrees (default 10).
    pub residual_deg: f64,
    /// Consecutive disagreeing checks that make a face suspect (default 4).
    pub suspect_after_frames: u32,
    /// The filter is a reference only while its position standard deviation is below
    /// this, metres (default 0.1).
    pub reference_sigma_m: f64,
    /// Distinct positions from which an aimed-at face was not seen before it is
    /// reported missing (default 3).
    pub missing_after_positions: u32,
    /// Two misses count as distinct positions when this far apart, metres (default 0.5).
    pub missing_spacing_m: f64,
}

impl Default for HealthConfig {
    fn default() -> Self {
        Self {
            residual_m: 0.3,
            residual_deg: 10.0,
            suspect_after_frames: 4,
            reference_sigma_m: 0.1,
            missing_after_positions: 3,
            missing_spacing_m: 0.5,
        }
    }
}

/// A face excluded from localization because it was seen where the database says it is
/// not, with the evidence.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Suspect {
    /// The face's ArUco id.
    pub aruco_id: u32,
    /// The cuboid the database puts it on.
    pub cuboid: u32,
    /// Where the face was seen (mean position of the disagreeing sightings, the latest
    /// orientation), world frame.
    pub observed_world_from_face: Pose3,
    /// Where the database puts it.
    pub expected: Pose3,
    /// Distance between the observed (mean) and expected face centres, metres.
    pub residual_m: f64,
    /// Angle between the observed (latest) and expected orientations, degrees.
    pub residual_deg: f64,
    /// Disagreeing sightings so far.
    pub count: u32,
    /// First disagreeing sighting of the streak that made it suspect, seconds.
    pub first_s: f64,
    /// Latest disagreeing sighting, seconds.
    pub last_s: f64,
}

/// A face not seen from several positions where it should have been visible.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Missing {
    /// The face's ArUco id.
    pub aruco_id: u32,
    /// Its cuboid.
    pub cuboid: u32,
    /// Distinct positions it was aimed at and not seen from.
    pub positions: u32,
    /// First miss, seconds.
    pub first_s: f64,
    /// Latest miss, seconds.
    pub last_s: f64,
}

#[derive(Clone, Copy, Debug)]
struct MissRecord {
    positions: u32,
    last_position: Point2<f64>,
    first_s: f64,
    last_s: f64,
}

/// The outcome of one check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Within the residual bounds.
    Consistent,
    /// Outside them, not (yet) suspect.
    Disagrees,
    /// Outside them, and this check made the face suspect.
    BecameSuspect,
    /// The face was already suspect.
    StillSuspect,
}

#[derive(Clone, Debug, Default)]
struct Record {
    streak: u32,
    count: u32,
    first_s: f64,
    last_s: f64,
    sum_translation: Vector3<f64>,
    latest: Option<Pose3>,
    expected: Option<Pose3>,
    suspect: bool,
}

/// Per-face health records, keyed by `(cuboid, aruco_id)`.
#[derive(Clone, Debug, Default)]
pub struct MapHealth {
    cfg: HealthConfig,
    records: BTreeMap<(u32, u32), Record>,
    misses: BTreeMap<(u32, u32), MissRecord>,
}

/// Distance (metres) and angle (degrees) between two face poses.
pub fn residual(observed: &Pose3, expected: &Pose3) -> (f64, f64) {
    (
        (observed.translation.vector - expected.translation.vector).norm(),
        observed.rotation.angle_to(&expected.rotation).to_degrees(),
    )
}

impl MapHealth {
    /// Empty records.
    pub fn new(cfg: HealthConfig) -> Self {
        Self {
            cfg,
            records: BTreeMap::new(),
            misses: BTreeMap::new(),
        }
    }

    /// The face was aimed at from `position` (a confident pose, within range) at
    /// `stamp_s` and not seen. Returns whether this made it missing.
    pub fn aimed_but_unseen(
        &mut self,
        cuboid: u32,
        aruco_id: u32,
        position: Point2<f64>,
        stamp_s: f64,
    ) -> bool {
        let needed = self.cfg.missing_after_positions.max(1);
        let spacing = self.cfg.missing_spacing_m;
        let r = self.misses.entry((cuboid, aruco_id)).or_insert(MissRecord {
            positions: 0,
            last_position: position,
            first_s: stamp_s,
            last_s: stamp_s,
        });
        let before = r.positions;
        if r.positions == 0 || (position - r.last_position).norm() >= spacing {
            r.positions += 1;
            r.last_position = position;
        }
        r.last_s = stamp_s;
        before < needed && r.positions >= needed
    }

    /// The face was seen: its misses are forgotten.
    pub fn seen(&mut self, cuboid: u32, aruco_id: u32) {
        self.misses.remove(&(cuboid, aruco_id));
    }

    /// Whether a face of `cuboid` is missing.
    pub fn has_missing_face(&self, cuboid: u32) -> bool {
        let needed = self.cfg.missing_after_positions.max(1);
        self.misses
            .iter()
            .any(|(k, r)| k.0 == cuboid && r.positions >= needed)
    }

    /// The missing faces, sorted by cuboid and id.
    pub fn missing(&self) -> Vec<Missing> {
        let needed = self.cfg.missing_after_positions.max(1);
        self.misses
            .iter()
            .filter(|(_, r)| r.positions >= needed)
            .map(|(&(cuboid, aruco_id), r)| Missing {
                aruco_id,
                cuboid,
                positions: r.positions,
                first_s: r.first_s,
                last_s: r.last_s,
            })
            .collect()
    }

    /// The settings.
    pub fn config(&self) -> &HealthConfig {
        &self.cfg
    }

    /// Whether a face is excluded from localization.
    pub fn is_excluded(&self, cuboid: u32, aruco_id: u32) -> bool {
        self.records
            .get(&(cuboid, aruco_id))
            .is_some_and(|r| r.suspect)
    }

    /// Checks one sighting of a face against its database pose.
    pub fn check(
        &mut self,
        cuboid: u32,
        aruco_id: u32,
        observed: &Pose3,
        expected: &Pose3,
        stamp_s: f64,
    ) -> Verdict {
        let (dist_m, ang_deg) = residual(observed, expected);
        let disagrees = dist_m > self.cfg.residual_m || ang_deg > self.cfg.residual_deg;
        let r = self.records.entry((cuboid, aruco_id)).or_default();
        if !disagrees {
            if r.suspect {
                return Verdict::StillSuspect;
            }
            *r = Record::default();
            return Verdict::Consistent;
        }
        if r.streak == 0 && !r.suspect {
            r.first_s = stamp_s;
            r.sum_translation = Vector3::zeros();
            r.count = 0;
        }
        r.streak += 1;
        r.count += 1;
        r.last_s = stamp_s;
        r.sum_translation += observed.translation.vector;
        r.latest = Some(*observed);
        r.expected = Some(*expected);
        if r.suspect {
            Verdict::StillSuspect
        } else if r.streak >= self.cfg.suspect_after_frames {
            r.suspect = true;
            Verdict::BecameSuspect
        } else {
            Verdict::Disagrees
        }
    }

    /// Re-admits every face with `aruco_id`; returns how many were suspect.
    pub fn confirm(&mut self, aruco_id: u32) -> usize {
        let keys: Vec<(u32, u32)> = self
            .records
            .iter()
            .filter(|(k, r)| k.1 == aruco_id && r.suspect)
            .map(|(k, _)| *k)
            .collect();
        for k in &keys {
            self.records.remove(k);
        }
        let needed = self.cfg.missing_after_positions.max(1);
        let before = self.misses.len();
        self.misses
            .retain(|k, r| !(k.1 == aruco_id && r.positions >= needed));
        keys.len() + (before - self.misses.len())
    }

    /// Forgets every record of the faces of `cuboid` (after it was moved).
    pub fn forget_cuboid(&mut self, cuboid: u32) {
        self.records.retain(|k, _| k.0 != cuboid);
        self.misses.retain(|k, _| k.0 != cuboid);
    }

    /// The suspect faces, sorted by cuboid and id.
    pub fn suspects(&self) -> Vec<Suspect> {
        self.records
            .iter()
            .filter(|(_, r)| r.suspect)
            .filter_map(|(&(cuboid, aruco_id), r)| {
                let latest = r.latest?;
                let expected = r.expected?;
                let mean = r.sum_translation / f64::from(r.count.max(1));
                let observed = Isometry3::from_parts(Translation3::from(mean), latest.rotation);
                let (residual_m, residual_deg) = residual(&observed, &expected);
                Some(Suspect {
                    aruco_id,
                    cuboid,
                    observed_world_from_face: observed,
                    expected,
                    residual_m,
                    residual_deg,
                    count: r.count,
                    first_s: r.first_s,
                    last_s: r.last_s,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_streak_makes_a_suspect_and_confirm_readmits() {
        let mut h = MapHealth::new(HealthConfig::default());
        let expected = Pose3::translation(1.0, 0.0, 2.3);
        let moved = Pose3::translation(1.5, 0.0, 2.3);
        assert_eq!(h.check(1, 7, &moved, &expected, 0.0), Verdict::Disagrees);
        // One good sighting resets the streak.
        assert_eq!(
            h.check(1, 7, &expected, &expected, 0.1),
            Verdict::Consistent
        );
        for k in 0..3 {
            assert_eq!(
                h.check(1, 7, &moved, &expected, 1.0 + f64::from(k)),
                Verdict::Disagrees
            );
        }
        assert_eq!(
            h.check(1, 7, &moved, &expected, 4.0),
            Verdict::BecameSuspect
        );
        assert!(h.is_excluded(1, 7));
        let s = h.suspects();
        assert_eq!(s.len(), 1);
        assert_eq!((s[0].aruco_id, s[0].cuboid, s[0].count), (7, 1, 4));
        assert!((s[0].residual_m - 0.5).abs() < 1e-9);
        assert_eq!((s[0].first_s, s[0].last_s), (1.0, 4.0));
        assert_eq!(h.confirm(7), 1);
        assert!(!h.is_excluded(1, 7));
    }
}
