//! The detectability model: when does the wearer's camera actually detect a face?
//!
//! Range and line of sight are not enough. A face is a flat square: the detector needs it
//! turned towards the camera, and the helmet camera looks *up* at it (faces hang at
//! [`FaceConfig::hanging_height_m`](super::faces::FaceConfig), 2.5 m; the camera is at
//! [`Detection::eye_height_m`], 1.75 m). Under a corridor cuboid whose two faces look
//! along the corridor the wearer stands behind both faces: a pocket about half a metre
//! long (longer off the centre line) where neither is seen, and which only a neighbour
//! within range can cover.
//!
//! # Definition
//! A face with centre `c` (3-D, the cuboid's centre plus its half depth along the normal)
//! and horizontal unit normal `n` is **detectable** from an eye at floor point `e` (at
//! height [`Detection::eye_height_m`]) when, with `v = (e.x − c.x, e.y − c.y, eye − c.z)`,
//! `d = |v|` and the incidence `cos θ = n·v / d`:
//! 1. `θ ≤ max_incidence_deg` (the face is turned towards the camera; the elevation
//!    from the helmet to the face is part of `θ`), and
//! 2. the marker's foreshortened side in pixels, `focal_length_px · L · cos θ / d`, is at
//!    least `min_side_px` (`L` the marker's side).
//!
//! A **cuboid** is detectable when one of its faces is, it is within the tracking range
//! (floor distance, the paper's 4.25 m for 20 cm markers), and in line of sight through
//! the grid. This one predicate is what coverage and placement
//! ([`super::coverage::CoverageProblem`]), the association and the hand-over audit, and
//! the simulated localizer count as "seen".
//!
//! # Calibration
//! The two thresholds are fitted ([`fit`]) to the real ArUco detector (OpenCV 4.6) on the
//! rendered camera (1920×1080, f = 1400 px, blur σ 0.5 px, noise σ 2) — faces rendered at
//! distances and yaws with the camera 0.75 m below the face, "detected" meaning in at
//! least [`CALIBRATION_MIN_RATE`] of the draws — and checked on poses the fit never saw.
//! The fit (5 draws per pose, 126 tuning poses: 1–16 m, yaws 0–80° in 10° steps, camera
//! 0.75 m below) gave 81.5° and 9.5 px; on the 162 held-out poses (1.25–15 m, yaws 5–85°,
//! camera 0.5 and 1.0 m below, other noise) it agrees with the detector on 155 (95.7 %),
//! with 4 over-claims and 3 under-claims, all at the limits. The detector on the
//! rendered camera is generous (an ideal print, no motion blur): a real camera will
//! do worse, and the calibration should be repeated on its frames.
//! `cargo run --release -p waymark-backends --features opencv --example
//! calibrate_detection` repeats both; the test `detection_model_agrees_with_the_detector`
//! (backends, `opencv`) checks the held-out agreement. The numbers are in the README.

use nalgebra::{Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::markers::{Cuboid, world_from_face};

/// The calibrated largest incidence angle, degrees (see the module docs).
pub const CALIBRATED_MAX_INCIDENCE_DEG: f64 = 81.5;
/// The calibrated smallest foreshortened marker side, pixels (see the module docs).
pub const CALIBRATED_MIN_SIDE_PX: f64 = 9.5;
/// A calibration pose counts as detected when at least this share of its draws are.
pub const CALIBRATION_MIN_RATE: f64 = 0.8;

/// Settings of the detectability model (see the module docs). All have defaults: the
/// calibrated thresholds and the helmet's camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Detection {
    /// `false`: a face counts as seen whenever its cuboid is in range and in sight, the
    /// paper's model (kept for reproducing the paper's figures; it over-claims).
    pub enabled: bool,
    /// Largest angle between the face's normal and the line to the camera, degrees.
    pub max_incidence_deg: f64,
    /// Smallest foreshortened side of the marker in the image, pixels.
    pub min_side_px: f64,
    /// The wearer's camera's focal length, pixels.
    pub focal_length_px: f64,
    /// Height of the wearer's camera above the floor, metres.
    pub eye_height_m: f64,
}

impl Default for Detection {
    fn default() -> Self {
        Self {
            enabled: true,
            max_incidence_deg: CALIBRATED_MAX_INCIDENCE_DEG,
            min_side_px: CALIBRATED_MIN_SIDE_PX,
            focal_length_px: 1400.0,
            eye_height_m: 1.75,
        }
    }
}

impl Detection {
    /// The paper's model: every face in range and in sight is seen.
    pub fn paper() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }

    /// Checks the settings; the message says which one is wrong and why.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.max_incidence_deg.is_finite()
            && self.max_incidence_deg > 0.0
            && self.max_incidence_deg < 90.0)
        {
            return Err(format!(
                "max_incidence_deg = {} must be between 0 and 90 degrees",
                self.max_incidence_deg
            ));
        }
        for (name, v) in [
            ("min_side_px", self.min_side_px),
            ("focal_length_px", self.focal_length_px),
            ("eye_height_m", self.eye_height_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} = {v} must be zero or more"));
            }
        }
        Ok(())
    }

    /// The geometry of one face seen from an eye on the floor at `eye`: the cosine of
    /// the incidence angle and the foreshortened side in pixels. `None` when the eye is
    /// at the face centre.
    pub fn view(
        &self,
        eye: Point2<f64>,
        centre: Point3<f64>,
        normal_yaw_rad: f64,
        marker_length_m: f64,
    ) -> Option<(f64, f64)> {
        let v = Vector3::new(
            eye.x - centre.x,
            eye.y - centre.y,
            self.eye_height_m - centre.z,
        );
        let d = v.norm();
        if d < 1e-9 {
            return None;
        }
        let (s, c) = normal_yaw_rad.sin_cos();
        let cos = (c * v.x + s * v.y) / d;
        Some((cos, self.focal_length_px * marker_length_m * cos / d))
    }

    /// Whether the thresholds accept a face seen at incidence cosine `cos` and
    /// foreshortened side `side_px` (always, when the model is off).
    pub fn accepts(&self, cos: f64, side_px: f64) -> bool {
        !self.enabled
            || (cos >= self.max_incidence_deg.to_radians().cos() && side_px >= self.min_side_px)
    }

    /// Whether one face (centre, normal yaw) is detectable from `eye` (see the module
    /// docs). Range and line of sight are the caller's.
    pub fn sees_face(
        &self,
        eye: Point2<f64>,
        centre: Point3<f64>,
        normal_yaw_rad: f64,
        marker_length_m: f64,
    ) -> bool {
        if !self.enabled {
            return true;
        }
        self.view(eye, centre, normal_yaw_rad, marker_length_m)
            .is_some_and(|(cos, px)| self.accepts(cos, px))
    }

    /// Whether some face of a cuboid standing at floor point `at` with faces of the given
    /// normal yaws, hung at `face_height_m` with `half_depth_m`, is detectable from `eye`.
    pub fn sees_layout(
        &self,
        eye: Point2<f64>,
        at: Point2<f64>,
        normal_yaws: &[f64],
        face_height_m: f64,
        half_depth_m: f64,
        marker_length_m: f64,
    ) -> bool {
        if !self.enabled {
            return true;
        }
        normal_yaws.iter().any(|&yaw| {
            let (s, c) = yaw.sin_cos();
            let centre = Point3::new(
                at.x + c * half_depth_m,
                at.y + s * half_depth_m,
                face_height_m,
            );
            self.sees_face(eye, centre, yaw, marker_length_m)
        })
    }

    /// Whether some face of `cuboid` is detectable from `eye` (range and line of sight
    /// are the caller's).
    pub fn sees_cuboid(&self, eye: Point2<f64>, cuboid: &Cuboid, marker_length_m: f64) -> bool {
        if !self.enabled {
            return true;
        }
        cuboid.faces.iter().any(|f| {
            let centre = Point3::from(world_from_face(cuboid, f).translation.vector);
            self.sees_face(eye, centre, f.normal_yaw_rad, marker_length_m)
        })
    }
}

/// One calibration pose: the model's geometry and what the detector did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Cosine of the incidence angle ([`Detection::view`]).
    pub cos_incidence: f64,
    /// Foreshortened side, pixels ([`Detection::view`]).
    pub side_px: f64,
    /// Share of the draws in which the detector found the face.
    pub detection_rate: f64,
}

impl Sample {
    /// Whether the detector counts as having seen it ([`CALIBRATION_MIN_RATE`]).
    pub fn detected(&self) -> bool {
        self.detection_rate >= CALIBRATION_MIN_RATE
    }
}

/// How a model agrees with the detector on a set of samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Agreement {
    /// Samples.
    pub samples: usize,
    /// The model and the detector agree.
    pub agree: usize,
    /// The model says seen, the detector did not find it: the costly error (a cell
    /// counted as covered that is not).
    pub over_claims: usize,
    /// The model says not seen, the detector found it (costs a marker, not safety).
    pub under_claims: usize,
}

impl Agreement {
    /// Share of samples in agreement (1 for none).
    pub fn rate(&self) -> f64 {
        if self.samples == 0 {
            1.0
        } else {
            self.agree as f64 / self.samples as f64
        }
    }
}

/// How `model` agrees with the detector on `samples`.
pub fn agreement(model: &Detection, samples: &[Sample]) -> Agreement {
    let mut a = Agreement {
        samples: samples.len(),
        ..Agreement::default()
    };
    for s in samples {
        match (model.accepts(s.cos_incidence, s.side_px), s.detected()) {
            (true, false) => a.over_claims += 1,
            (false, true) => a.under_claims += 1,
            _ => a.agree += 1,
        }
    }
    a
}

/// Fits the two thresholds to `samples`: the pair (incidence on a 0.5° grid from 20° to
/// 85°, side on a 0.5 px grid from 2 to 60 px) with the fewest errors, an over-claim
/// counting twice (it tells the wearer a marker is in view when it is not); ties go to
/// the stricter model. The other settings come from `base`.
pub fn fit(base: &Detection, samples: &[Sample]) -> Detection {
    let mut best = (usize::MAX, *base);
    // From strict to loose on both axes, keeping the first of the lowest cost.
    for i in 0..=130 {
        let max_incidence_deg = 20.0 + 0.5 * f64::from(i);
        for j in 0..=116 {
            let min_side_px = 60.0 - 0.5 * f64::from(j);
            let model = Detection {
                enabled: true,
                max_incidence_deg,
                min_side_px,
                ..*base
            };
            let a = agreement(&model, samples);
            let cost = 2 * a.over_claims + a.under_claims;
            if cost < best.0 {
                best = (cost, model);
            }
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::markers::Face;
    use std::f64::consts::PI;

    fn corridor_cuboid() -> Cuboid {
        Cuboid {
            id: 1,
            position: Point3::new(10.0, 1.0, 2.5),
            half_depth_m: 0.125,
            faces: vec![
                Face {
                    aruco_id: 0,
                    normal_yaw_rad: 0.0,
                },
                Face {
                    aruco_id: 1,
                    normal_yaw_rad: PI,
                },
            ],
        }
    }

    #[test]
    fn the_corridor_cuboid_is_blind_underneath_and_seen_along() {
        let m = Detection::default();
        let c = corridor_cuboid();
        // Right under it, and half a metre beside it: both faces edge-on.
        assert!(!m.sees_cuboid(Point2::new(10.0, 1.0), &c, 0.2));
        assert!(!m.sees_cuboid(Point2::new(10.2, 0.5), &c, 0.2));
        // Two metres along the corridor either way, and 4 m away: in front of a face.
        assert!(m.sees_cuboid(Point2::new(12.0, 1.0), &c, 0.2));
        assert!(m.sees_cuboid(Point2::new(8.0, 1.2), &c, 0.2));
        assert!(m.sees_cuboid(Point2::new(14.0, 1.0), &c, 0.2));
        // The paper's model sees it everywhere.
        assert!(Detection::paper().sees_cuboid(Point2::new(10.0, 1.0), &c, 0.2));
        // The blind stretch along the centre line is about half a metre, longer aside.
        let blind = |y: f64| {
            (0..=400)
                .map(|i| 8.0 + 0.01 * f64::from(i))
                .filter(|&x| !m.sees_cuboid(Point2::new(x, y), &c, 0.2))
                .count()
        };
        assert!((35..=60).contains(&blind(1.0)), "{} cm blind", blind(1.0));
        assert!(blind(0.0) > blind(1.0) + 5, "{} cm blind aside", blind(0.0));
    }

    #[test]
    fn small_markers_are_lost_sooner_and_layouts_match_cuboids() {
        let m = Detection::default();
        let c = corridor_cuboid();
        let far = Point2::new(17.0, 1.0);
        assert!(m.sees_cuboid(far, &c, 0.2));
        assert!(!m.sees_cuboid(far, &c, 0.02));
        for x in [9.0, 10.3, 11.0, 13.0, 16.0] {
            for y in [0.2, 1.0, 1.9] {
                let eye = Point2::new(x, y);
                assert_eq!(
                    m.sees_cuboid(eye, &c, 0.2),
                    m.sees_layout(eye, Point2::new(10.0, 1.0), &[0.0, PI], 2.5, 0.125, 0.2),
                    "{eye}"
                );
            }
        }
    }

    #[test]
    fn fit_recovers_thresholds_and_agreement_counts() {
        let truth = Detection {
            max_incidence_deg: 55.0,
            min_side_px: 20.0,
            ..Detection::default()
        };
        let mut samples = Vec::new();
        for i in 0..60 {
            for j in 0..50 {
                let cos = (f64::from(i) * 1.5_f64).to_radians().cos();
                let side_px = 2.0 + f64::from(j);
                let seen = truth.accepts(cos, side_px);
                samples.push(Sample {
                    cos_incidence: cos,
                    side_px,
                    detection_rate: if seen { 1.0 } else { 0.0 },
                });
            }
        }
        let fitted = fit(&Detection::default(), &samples);
        let a = agreement(&fitted, &samples);
        assert_eq!(a.agree, a.samples, "{fitted:?} {a:?}");
        assert!((fitted.max_incidence_deg - 55.0).abs() <= 1.5, "{fitted:?}");
        assert!((fitted.min_side_px - 20.0).abs() <= 1.0, "{fitted:?}");
        let loose = Detection {
            max_incidence_deg: 80.0,
            min_side_px: 2.0,
            ..truth
        };
        let a = agreement(&loose, &samples);
        assert!(a.over_claims > 0 && a.under_claims == 0, "{a:?}");
        assert!(Detection::default().validate().is_ok());
        assert!(
            Detection {
                max_incidence_deg: 90.0,
                ..truth
            }
            .validate()
            .unwrap_err()
            .contains("max_incidence_deg")
        );
    }
}
