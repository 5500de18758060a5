//! A simulated survey loop, to measure how much the pose graph shrinks the chain's drift.
//!
//! Cuboids hang 1 m outside a rectangular corridor ring; the robot drives round the
//! ring's centre line, tracking one cuboid at a time, stops half-way between consecutive
//! cuboids for a "switch marker" transition, and closes the loop by switching from the
//! last cuboid back to the anchor. While driving, it glances now and then at the nearer
//! neighbouring cuboid (a sighting edge). The camera sees the face whose normal points
//! most towards it, with Gaussian noise on `camera_from_face` growing linearly with
//! distance (the defaults give raw robot poses within about ±15 cm, as in the paper).
//!
//! Pure math and a small built-in random generator (SplitMix64 with Box–Muller), so
//! that the app can print the drift table without a random-number dependency.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Point2, Point3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::{
    CuboidTemplate, FaceObservation, RigGeometry, SurveyConfig, SurveyError, SurveyResult,
    Transition, base_from_camera, cuboid_floor_pose, solve,
};
use crate::angle;
use crate::markers::{self, Cuboid, Face, MarkerDb};
use crate::pose::{Pose2, Pose3, heading, lift, pose2};

/// The simulated loop.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LoopScenario {
    /// Ring length along x, metres (centre line).
    pub width_m: f64,
    /// Ring length along y, metres.
    pub depth_m: f64,
    /// Cuboids, evenly spaced along the ring.
    pub cuboids: usize,
    /// How far outside the centre line the cuboids hang, metres.
    pub wall_offset_m: f64,
    /// Height of the face centres, metres.
    pub height_m: f64,
    /// Cuboid half depth, metres.
    pub half_depth_m: f64,
    /// Robot speed, metres per second.
    pub speed_mps: f64,
    /// Camera frames per second.
    pub frame_rate_hz: f64,
    /// Length of each transition stop, seconds.
    pub stop_s: f64,
    /// Per-axis standard deviation of the `camera_from_face` translation at 3 m, metres.
    pub sigma_translation_m: f64,
    /// Per-axis standard deviation of the `camera_from_face` rotation at 3 m, radians.
    pub sigma_rotation_rad: f64,
    /// Glance at the nearer neighbouring cuboid every this many seconds while driving
    /// (`None`: never, the paper's tracker).
    pub glance_period_s: Option<f64>,
    /// Farthest cuboid a glance may look at, metres.
    pub glance_range_m: f64,
}

impl Default for LoopScenario {
    /// A 20 m × 10 m ring with 12 cuboids 5 m apart.
    fn default() -> Self {
        Self {
            width_m: 20.0,
            depth_m: 10.0,
            cuboids: 12,
            wall_offset_m: 1.0,
            height_m: 2.0,
            half_depth_m: 0.1,
            speed_mps: 0.5,
            frame_rate_hz: 10.0,
            stop_s: 3.0,
            sigma_translation_m: 0.04,
            sigma_rotation_rad: 1.5_f64.to_radians(),
            glance_period_s: Some(1.0),
            glance_range_m: 4.5,
        }
    }
}

/// A simulated run: the truth and what the tracker recorded.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopSurvey {
    /// The true marker database (cuboid 0 is the anchor).
    pub truth: MarkerDb,
    /// The templates of the cuboids.
    pub templates: Vec<CuboidTemplate>,
    /// The face observations, in time order.
    pub observations: Vec<FaceObservation>,
    /// The transitions, the last one back to cuboid 0.
    pub transitions: Vec<Transition>,
    /// The rig.
    pub rig: RigGeometry,
    /// The robot's true floor pose at each camera frame.
    pub truth_trajectory: Vec<(f64, Pose2)>,
}

/// Errors of estimated cuboids against the truth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DriftStats {
    /// Mean centre position error, metres.
    pub mean_position_m: f64,
    /// Largest centre position error, metres.
    pub max_position_m: f64,
    /// Mean absolute heading error, radians.
    pub mean_heading_rad: f64,
    /// Largest absolute heading error, radians.
    pub max_heading_rad: f64,
}

/// The drift of one simulated loop.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopDrift {
    /// The seed.
    pub seed: u64,
    /// The chain of transitions (the paper).
    pub chain: DriftStats,
    /// After the pose graph.
    pub refined: DriftStats,
    /// Root mean square position error of the smoothed robot trajectory localized from
    /// the chain's cuboids (anchor-aligned, against the truth), metres.
    pub trajectory_chain_rms_m: f64,
    /// The same from the refined cuboids.
    pub trajectory_refined_rms_m: f64,
    /// 95th percentile of the raw robot position error, measured against the truth
    /// through the *true* cuboid poses, metres: the per-frame noise the paper's ±15 cm
    /// describes.
    pub raw_robot_p95_m: f64,
}

/// SplitMix64 with Box–Muller normals: small, seeded, deterministic.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `(0, 1]`.
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
    }
}

/// The ring's centre line: the point and heading at arc length `s` (counter-clockwise
/// from the corner at the origin), and the outward normal.
fn ring(s: &LoopScenario, arc_m: f64) -> (Point2<f64>, f64, Vector2<f64>) {
    let (w, d) = (s.width_m, s.depth_m);
    let a = arc_m.rem_euclid(2.0 * (w + d));
    if a < w {
        (Point2::new(a, 0.0), 0.0, Vector2::new(0.0, -1.0))
    } else if a < w + d {
        (Point2::new(w, a - w), FRAC_PI_2, Vector2::new(1.0, 0.0))
    } else if a < 2.0 * w + d {
        (Point2::new(w - (a - w - d), d), PI, Vector2::new(0.0, 1.0))
    } else {
        (
            Point2::new(0.0, d - (a - 2.0 * w - d)),
            -FRAC_PI_2,
            Vector2::new(-1.0, 0.0),
        )
    }
}

/// The face of a cuboid that points most towards a floor point.
fn facing(cuboid: &Cuboid, from: Point2<f64>) -> Option<&Face> {
    let dir = from - cuboid.floor_position();
    cuboid.faces.iter().max_by(|a, b| {
        let da = Vector2::new(a.normal_yaw_rad.cos(), a.normal_yaw_rad.sin()).dot(&dir);
        let db = Vector2::new(b.normal_yaw_rad.cos(), b.normal_yaw_rad.sin()).dot(&dir);
        da.total_cmp(&db)
    })
}

/// Simulates one loop.
pub fn simulate_loop(scenario: &LoopScenario, seed: u64) -> LoopSurvey {
    let s = scenario;
    let mut rng = Rng(seed ^ 0x5EED_5EED);
    let rig = RigGeometry::default();
    let n = s.cuboids.max(2);
    let perimeter = 2.0 * (s.width_m + s.depth_m);
    let spacing = perimeter / n as f64;
    let arc_of = |k: usize| (k as f64 + 0.5) * spacing;
    let cuboids: Vec<Cuboid> = (0..n)
        .map(|k| {
            let (p, tangent, out) = ring(s, arc_of(k));
            let c = p + out * s.wall_offset_m;
            let yaw = tangent + (rng.uniform() - 0.5) * 20.0_f64.to_radians();
            Cuboid {
                id: k as u32,
                position: Point3::new(c.x, c.y, s.height_m),
                half_depth_m: s.half_depth_m,
                faces: (0..4)
                    .map(|f| Face {
                        aruco_id: 4 * k as u32 + f,
                        normal_yaw_rad: angle::normalize(yaw + f as f64 * FRAC_PI_2),
                    })
                    .collect(),
            }
        })
        .collect();
    let truth = MarkerDb {
        dictionary: "DICT_4X4_250".to_owned(),
        marker_length_m: 0.15,
        cuboids,
        id_reuse_separation_m: None,
    };
    let templates: Vec<CuboidTemplate> = truth
        .cuboids
        .iter()
        .map(CuboidTemplate::from_cuboid)
        .collect();

    // The schedule: drive from just before cuboid 0 round the ring, stopping half-way
    // between consecutive cuboids; the last stop switches back to cuboid 0.
    let dt = 1.0 / s.frame_rate_hz;
    let start_arc = arc_of(0) - 0.4 * spacing;
    let end_arc = perimeter + arc_of(0) + 0.2 * spacing;
    let stop_arcs: Vec<f64> = (0..n).map(|k| arc_of(k) + 0.5 * spacing).collect();
    let mut observations = Vec::new();
    let mut transitions = Vec::new();
    let mut truth_trajectory = Vec::new();
    let mut t = 0.0;
    let mut arc = start_arc;
    let mut tracked = 0usize;
    let mut next_stop = 0usize;
    let mut since_glance = 0.0;
    let observe = |t: f64,
                   base: &Pose2,
                   cuboid: &Cuboid,
                   rng: &mut Rng,
                   observations: &mut Vec<FaceObservation>| {
        let here = Point2::from(base.translation.vector);
        let Some(face) = facing(cuboid, here) else {
            return;
        };
        let world_from_face = markers::world_from_face(cuboid, face);
        let world_from_base = lift(base, 0.0);
        let turret = world_from_base * rig.base_from_turret;
        let v = turret.inverse() * Point3::from(world_from_face.translation.vector);
        let pan_rad = v.y.atan2(v.x);
        let tilt_rad = v.z.atan2(v.x.hypot(v.y));
        let world_from_camera = world_from_base * base_from_camera(&rig, pan_rad, tilt_rad);
        let truth_cf = world_from_camera.inverse() * world_from_face;
        let scale = truth_cf.translation.vector.norm() / 3.0;
        let dt = Vector3::new(rng.normal(), rng.normal(), rng.normal())
            * (s.sigma_translation_m * scale);
        let dr =
            Vector3::new(rng.normal(), rng.normal(), rng.normal()) * (s.sigma_rotation_rad * scale);
        let camera_from_face = Pose3::from_parts(
            (truth_cf.translation.vector + dt).into(),
            UnitQuaternion::from_scaled_axis(dr) * truth_cf.rotation,
        );
        observations.push(FaceObservation {
            stamp_s: t,
            aruco_id: face.aruco_id,
            camera_from_face,
            pan_rad,
            tilt_rad,
        });
    };
    while arc < end_arc {
        let (p, yaw, _) = ring(s, arc);
        let base = pose2(p.x, p.y, yaw);
        if next_stop < n && arc >= stop_arcs[next_stop] {
            // The stop: alternate between the tracked cuboid and the next one.
            let to = (tracked + 1) % n;
            let start_s = t;
            let frames = (s.stop_s * s.frame_rate_hz).round() as usize;
            for f in 0..frames {
                truth_trajectory.push((t, base));
                let target = if f % 2 == 0 { tracked } else { to };
                observe(
                    t,
                    &base,
                    &truth.cuboids[target],
                    &mut rng,
                    &mut observations,
                );
                t += dt;
            }
            transitions.push(Transition {
                start_s,
                end_s: t - dt,
                from_cuboid: tracked as u32,
                to_cuboid: to as u32,
            });
            tracked = to;
            next_stop += 1;
            continue;
        }
        truth_trajectory.push((t, base));
        let glance = s.glance_period_s.is_some_and(|g| since_glance >= g);
        let target = if glance {
            since_glance = 0.0;
            let prev = (tracked + n - 1) % n;
            let next = (tracked + 1) % n;
            let dist = |k: usize| (truth.cuboids[k].floor_position() - p).norm();
            let near = if dist(prev) < dist(next) { prev } else { next };
            if dist(near) <= s.glance_range_m {
                near
            } else {
                tracked
            }
        } else {
            tracked
        };
        observe(
            t,
            &base,
            &truth.cuboids[target],
            &mut rng,
            &mut observations,
        );
        since_glance += dt;
        t += dt;
        arc += s.speed_mps * dt;
    }
    LoopSurvey {
        truth,
        templates,
        observations,
        transitions,
        rig,
        truth_trajectory,
    }
}

/// Cuboid errors of `estimate` against `truth`, after aligning the estimate's frame to
/// the truth's by the anchor cuboid (`truth_anchor · estimate_anchor⁻¹`): the anchor
/// has no error and every other error is drift accumulated from it. Cuboids missing
/// from either database are skipped.
pub fn marker_errors(truth: &MarkerDb, estimate: &MarkerDb, anchor: u32) -> DriftStats {
    let (Some(ta), Some(ea)) = (truth.cuboid(anchor), estimate.cuboid(anchor)) else {
        return DriftStats::default();
    };
    let align = cuboid_floor_pose(ta) * cuboid_floor_pose(ea).inverse();
    let mut stats = DriftStats::default();
    let mut count = 0usize;
    for e in &estimate.cuboids {
        let Some(t) = truth.cuboid(e.id) else {
            continue;
        };
        let (tp, ep) = (cuboid_floor_pose(t), align * cuboid_floor_pose(e));
        let dp = (tp.translation.vector - ep.translation.vector).norm();
        let dh = angle::difference(heading(&ep), heading(&tp)).abs();
        stats.mean_position_m += dp;
        stats.mean_heading_rad += dh;
        stats.max_position_m = stats.max_position_m.max(dp);
        stats.max_heading_rad = stats.max_heading_rad.max(dh);
        count += 1;
    }
    if count > 0 {
        stats.mean_position_m /= count as f64;
        stats.mean_heading_rad /= count as f64;
    }
    stats
}

/// Simulates a loop and solves it: the survey result and the drift of the chain and of
/// the refined markers.
pub fn loop_drift(
    scenario: &LoopScenario,
    seed: u64,
    cfg: &SurveyConfig,
) -> Result<(LoopSurvey, SurveyResult, LoopDrift), SurveyError> {
    let survey = simulate_loop(scenario, seed);
    let result = solve(
        &survey.templates,
        &survey.observations,
        &survey.transitions,
        &survey.rig,
        &survey.truth.dictionary,
        survey.truth.marker_length_m,
        cfg,
    )?;
    // Raw robot error through the true cuboid poses (the per-frame noise).
    let mut errors: Vec<f64> = Vec::new();
    for obs in &survey.observations {
        let Some((cuboid, face)) = survey.truth.face(obs.aruco_id) else {
            continue;
        };
        let Ok(k) = survey
            .truth_trajectory
            .binary_search_by(|(t, _)| t.total_cmp(&obs.stamp_s))
        else {
            continue;
        };
        let est =
            super::floor_pose_observed(obs, &markers::world_from_face(cuboid, face), &survey.rig);
        errors.push(
            (est.translation.vector - survey.truth_trajectory[k].1.translation.vector).norm(),
        );
    }
    errors.sort_by(f64::total_cmp);
    let raw_robot_p95_m = errors
        .get((errors.len() as f64 * 0.95) as usize)
        .copied()
        .unwrap_or(0.0);
    let trajectory_rms = |db: &MarkerDb, trajectory: &[(f64, Pose2)]| {
        let (Some(ta), Some(ea)) = (
            survey.truth.cuboid(result.anchor_cuboid),
            db.cuboid(result.anchor_cuboid),
        ) else {
            return f64::NAN;
        };
        let align = cuboid_floor_pose(ta) * cuboid_floor_pose(ea).inverse();
        let mut sum = 0.0;
        let mut count = 0usize;
        for (t, p) in trajectory {
            if let Ok(k) = survey
                .truth_trajectory
                .binary_search_by(|(s, _)| s.total_cmp(t))
            {
                let d = (align * p).translation.vector
                    - survey.truth_trajectory[k].1.translation.vector;
                sum += d.norm_squared();
                count += 1;
            }
        }
        (sum / count.max(1) as f64).sqrt()
    };
    let drift = LoopDrift {
        trajectory_chain_rms_m: trajectory_rms(&result.markers_chain, &result.trajectory_smoothed),
        trajectory_refined_rms_m: trajectory_rms(
            &result.markers_refined,
            &result.trajectory_refined,
        ),
        seed,
        chain: marker_errors(&survey.truth, &result.markers_chain, result.anchor_cuboid),
        refined: marker_errors(&survey.truth, &result.markers_refined, result.anchor_cuboid),
        raw_robot_p95_m,
    };
    Ok((survey, result, drift))
}

/// The mean over several loops of each statistic.
pub fn mean_drift(drifts: &[LoopDrift]) -> (DriftStats, DriftStats) {
    let n = drifts.len().max(1) as f64;
    let sum = |pick: fn(&LoopDrift) -> DriftStats| {
        let mut s = DriftStats::default();
        for d in drifts {
            let x = pick(d);
            s.mean_position_m += x.mean_position_m / n;
            s.max_position_m += x.max_position_m / n;
            s.mean_heading_rad += x.mean_heading_rad / n;
            s.max_heading_rad += x.max_heading_rad / n;
        }
        s
    };
    (sum(|d| d.chain), sum(|d| d.refined))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ring_is_closed_and_cuboids_are_outside_it() {
        let s = LoopScenario::default();
        let (a, _, _) = ring(&s, 0.0);
        let (b, _, _) = ring(&s, 60.0);
        assert!((a - b).norm() < 1e-12);
        let survey = simulate_loop(&s, 1);
        assert_eq!(survey.truth.cuboids.len(), 12);
        assert_eq!(survey.transitions.len(), 12);
        assert_eq!(survey.transitions.last().map(|t| t.to_cuboid), Some(0));
        assert!(survey.observations.len() > 1000);
    }

    #[test]
    fn gaussian_is_standard() {
        let mut rng = Rng(7);
        let xs: Vec<f64> = (0..20_000).map(|_| rng.normal()).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }
}
