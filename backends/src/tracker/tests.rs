//! Tests of the tracker against a small simulated world: the camera sees the faces of
//! the *physical* cuboids inside its field of view and range; the tracker believes the
//! database. Pose noise is injected at the floor pose (the observation is rendered
//! from a perturbed base pose), so the recovered raw pose is exactly truth + noise.

use super::*;
use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use waymark_maps::markers::Face;
use waymark_maps::pose::{position, turret_from_camera};
use waymark_maps::survey::floor_pose_observed;

/// The paper's rules, which these synthetic walks were written for: nearest cuboid
/// first, every face in range seen. The rendered corridor walk
/// (`localizer::aruco::tests`) runs the defaults: faces turned towards the camera,
/// cuboids ahead preferred.
fn paper_rules() -> TrackerConfig {
    TrackerConfig {
        behind_penalty_m: 0.0,
        detection: waymark_maps::placement::detection::Detection::paper(),
        ..TrackerConfig::default()
    }
}

const FPS: f64 = 15.0;

fn cuboid(id: u32, x: f64, y: f64) -> Cuboid {
    Cuboid {
        id,
        position: Point3::new(x, y, 2.3),
        half_depth_m: 0.1,
        faces: (0..4)
            .map(|k| Face {
                aruco_id: id * 10 + k,
                normal_yaw_rad: f64::from(k) * std::f64::consts::FRAC_PI_2,
            })
            .collect(),
    }
}

fn db_of(cuboids: Vec<Cuboid>) -> MarkerDb {
    MarkerDb {
        dictionary: "DICT_4X4_50".into(),
        marker_length_m: 0.2,
        cuboids,
        id_reuse_separation_m: None,
    }
}

fn helmet() -> RigGeometry {
    RigGeometry {
        base_from_turret: Pose3::translation(0.0, 0.0, 1.75),
        camera_offset_m: nalgebra::Vector3::new(0.03, 0.0, 0.05),
    }
}

/// The paper-like noise: Gaussian σ per axis truncated at a radius, heading σ truncated
/// at 3σ, and a fraction of gross outliers (1 m in a random direction).
struct Noise {
    rng: StdRng,
    sigma_m: f64,
    max_m: f64,
    heading_sigma_rad: f64,
    outlier_rate: f64,
}

impl Noise {
    fn new(seed: u64, outlier_rate: f64) -> Self {
        Self {
            rng: StdRng::seed_from_u64(seed),
            sigma_m: 0.06,
            max_m: 0.15,
            heading_sigma_rad: 2f64.to_radians(),
            outlier_rate,
        }
    }
    fn none() -> Self {
        Self {
            sigma_m: 0.0,
            heading_sigma_rad: 0.0,
            ..Self::new(0, 0.0)
        }
    }
    fn gauss(&mut self) -> f64 {
        self.rng.sample::<f64, _>(StandardNormal)
    }
    fn perturb(&mut self, truth: &Pose2) -> Pose2 {
        let mut d = Vector2::new(self.sigma_m * self.gauss(), self.sigma_m * self.gauss());
        while d.norm() > self.max_m {
            d = Vector2::new(self.sigma_m * self.gauss(), self.sigma_m * self.gauss());
        }
        let mut dh = self.heading_sigma_rad * self.gauss();
        while dh.abs() > 3.0 * self.heading_sigma_rad + 1e-12 {
            dh = self.heading_sigma_rad * self.gauss();
        }
        if self.outlier_rate > 0.0 && self.rng.random::<f64>() < self.outlier_rate {
            let a = self.rng.random::<f64>() * std::f64::consts::TAU;
            d += Vector2::new(a.cos(), a.sin());
        }
        pose2(
            truth.translation.x + d.x,
            truth.translation.y + d.y,
            heading(truth) + dh,
        )
    }
}

/// The simulated camera.
struct Camera {
    physical: MarkerDb,
    rig: RigGeometry,
    half_hfov_rad: f64,
    half_vfov_rad: f64,
    range_m: f64,
}

impl Camera {
    fn new(physical: MarkerDb, rig: RigGeometry) -> Self {
        Self {
            physical,
            rig,
            half_hfov_rad: 30f64.to_radians(),
            half_vfov_rad: 20f64.to_radians(),
            range_m: 4.25,
        }
    }

    /// The faces seen from `truth` with the turret at `pan`, `tilt`, each rendered from
    /// its own noisy base pose.
    fn see(
        &self,
        truth: &Pose2,
        pan: f64,
        tilt: f64,
        stamp_s: f64,
        noise: &mut Noise,
    ) -> Vec<FaceObservation> {
        let t_c = turret_from_camera(pan, tilt, self.rig.camera_offset_m);
        let world_from_camera = lift(truth, 0.0) * self.rig.base_from_turret * t_c;
        let mut out = Vec::new();
        for c in &self.physical.cuboids {
            for f in &c.faces {
                let wff = world_from_face(c, f);
                let p = world_from_camera.inverse() * Point3::from(wff.translation.vector);
                let to_cam = world_from_camera.translation.vector - wff.translation.vector;
                let facing = (wff.rotation * nalgebra::Vector3::z()).dot(&to_cam.normalize());
                let visible = p.z > 0.3
                    && p.x.atan2(p.z).abs() <= self.half_hfov_rad
                    && p.y.atan2(p.z).abs() <= self.half_vfov_rad
                    && p.coords.norm() <= self.range_m
                    && facing > 60f64.to_radians().cos();
                if !visible {
                    continue;
                }
                let noisy = noise.perturb(truth);
                let noisy_camera = lift(&noisy, 0.0) * self.rig.base_from_turret * t_c;
                out.push(FaceObservation {
                    stamp_s,
                    aruco_id: f.aruco_id,
                    camera_from_face: noisy_camera.inverse() * wff,
                    pan_rad: pan,
                    tilt_rad: tilt,
                });
            }
        }
        out
    }
}

struct Frame {
    truth: Pose2,
    raw: Option<Pose2>,
    out: TrackerOutput,
}

/// Runs the closed loop: each frame is taken with the turret where the previous output
/// commanded it (the first one aimed at the nearest physical cuboid).
fn run(
    tracker: &mut MarkerTracker,
    camera: &Camera,
    truth_at: impl Fn(f64) -> Pose2,
    duration_s: f64,
    noise: &mut Noise,
    blind: impl Fn(f64) -> bool,
) -> Vec<Frame> {
    run_searched(tracker, camera, truth_at, duration_s, noise, blind, |obs| {
        (obs, FrameSearch::Whole)
    })
}

/// [`run`] with a detector between the camera and the tracker: `detect` takes what the
/// whole frame shows and returns what it found and how much of the frame it searched.
fn run_searched(
    tracker: &mut MarkerTracker,
    camera: &Camera,
    truth_at: impl Fn(f64) -> Pose2,
    duration_s: f64,
    noise: &mut Noise,
    blind: impl Fn(f64) -> bool,
    mut detect: impl FnMut(Vec<FaceObservation>) -> (Vec<FaceObservation>, FrameSearch),
) -> Vec<Frame> {
    let t0 = truth_at(0.0);
    let nearest = camera
        .physical
        .cuboids
        .iter()
        .min_by(|a, b| {
            let d = |c: &Cuboid| (c.floor_position() - position(&t0)).norm();
            d(a).total_cmp(&d(b))
        })
        .and_then(|c| pointing::face_to_track(&camera.physical, &t0, c.id));
    let (mut pan, mut tilt) = nearest.map_or((0.0, 0.0), |(c, f)| {
        pointing::aim_at_face(&t0, c, f, &camera.rig)
    });
    let n = (duration_s * FPS).round() as usize;
    let mut frames = Vec::with_capacity(n);
    for k in 0..=n {
        let t = k as f64 / FPS;
        let truth = truth_at(t);
        let (obs, searched) = detect(if blind(t) {
            Vec::new()
        } else {
            camera.see(&truth, pan, tilt, t, noise)
        });
        let raw = obs
            .iter()
            .filter_map(|o| {
                let (c, f) = tracker.db().face(o.aruco_id)?;
                Some((
                    o.camera_from_face.translation.vector.norm(),
                    floor_pose_observed(o, &world_from_face(c, f), &camera.rig),
                ))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|r| r.1);
        let out = tracker.observe_searched(t, &obs, searched);
        pan = out.turret.pan_rad;
        tilt = out.turret.tilt_rad;
        frames.push(Frame { truth, raw, out });
    }
    frames
}

/// A straight walk along y = 0 at 0.8 m/s, heading +x.
fn straight_walk(t: f64) -> Pose2 {
    pose2(0.5 + 0.8 * t, 0.0, 0.0)
}

fn corridor() -> MarkerDb {
    db_of(
        (0..8)
            .map(|k| cuboid(k + 1, 2.0 + 4.0 * f64::from(k), 1.5))
            .collect(),
    )
}

fn err_m(a: &Pose2, b: &Pose2) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

fn rmse(errors: &[f64]) -> f64 {
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt()
}

fn mean_pose(poses: &[Pose2]) -> Pose2 {
    let n = poses.len() as f64;
    let x = poses.iter().map(|p| p.translation.x).sum::<f64>() / n;
    let y = poses.iter().map(|p| p.translation.y).sum::<f64>() / n;
    let (s, c) = poses.iter().fold((0.0, 0.0), |(s, c), p| {
        (s + heading(p).sin(), c + heading(p).cos())
    });
    pose2(x, y, s.atan2(c))
}

struct Table {
    raw: (f64, f64),
    causal: (f64, f64),
    centred: (f64, f64),
    kalman: (f64, f64),
}

/// RMSE (position m, heading deg) of raw, causal and centred moving averages of 5 and
/// the tracker, over frames after the first second where all exist.
fn compare(seed: u64, outlier_rate: f64) -> Table {
    let db = corridor();
    let camera = Camera::new(db.clone(), helmet());
    let mut tracker = MarkerTracker::new(db, helmet(), paper_rules());
    let mut noise = Noise::new(seed, outlier_rate);
    let frames = run(
        &mut tracker,
        &camera,
        straight_walk,
        30.0,
        &mut noise,
        |_| false,
    );
    let raws: Vec<Option<Pose2>> = frames.iter().map(|f| f.raw).collect();
    let mut e = [(); 4].map(|_| (Vec::new(), Vec::new()));
    for (i, f) in frames.iter().enumerate() {
        if f.out.frame_stamp_s < 1.0 || i + 2 >= frames.len() {
            continue;
        }
        let (Some(raw), Some(kf)) = (f.raw, f.out.pose) else {
            continue;
        };
        let causal: Option<Vec<Pose2>> = raws[i - 4..=i].iter().copied().collect();
        let centred: Option<Vec<Pose2>> = raws[i - 2..=i + 2].iter().copied().collect();
        let (Some(causal), Some(centred)) = (causal, centred) else {
            continue;
        };
        let truth = straight_walk(kf.stamp_s);
        for (k, p) in [
            raw,
            mean_pose(&causal),
            mean_pose(&centred),
            kf.world_from_base,
        ]
        .iter()
        .enumerate()
        {
            e[k].0.push(err_m(p, &f.truth));
            e[k].1
                .push(angle::difference(heading(p), heading(&truth)).to_degrees());
        }
    }
    let r = |k: usize| (rmse(&e[k].0), rmse(&e[k].1));
    Table {
        raw: r(0),
        causal: r(1),
        centred: r(2),
        kalman: r(3),
    }
}

#[test]
fn kalman_beats_the_papers_moving_average() {
    println!("RMSE on a 24 m straight walk at 0.8 m/s, 15 fps (position cm / heading deg)");
    println!("| seed | outliers | raw | causal MA5 | centred MA5 | Kalman |");
    println!("|---|---|---|---|---|---|");
    for seed in [1, 2, 3] {
        for outliers in [0.0, 0.03] {
            let t = compare(seed, outliers);
            let f = |(p, h): (f64, f64)| format!("{:.1} / {:.2}", p * 100.0, h);
            println!(
                "| {seed} | {:.0} % | {} | {} | {} | {} |",
                outliers * 100.0,
                f(t.raw),
                f(t.causal),
                f(t.centred),
                f(t.kalman)
            );
            assert!(t.kalman.0 <= 0.05, "Kalman RMSE {} m", t.kalman.0);
            assert!(t.kalman.0 < t.causal.0 && t.kalman.0 < t.raw.0);
            if outliers > 0.0 {
                assert!(t.kalman.0 < t.centred.0);
            }
        }
    }
}

#[test]
fn a_gross_outlier_is_rejected() {
    let db = db_of(vec![cuboid(1, 3.0, 1.0)]);
    let rig = helmet();
    let camera = Camera::new(db.clone(), rig);
    let mut tracker = MarkerTracker::new(db, rig, paper_rules());
    let still = |_| pose2(0.5, 0.0, 0.0);
    run(
        &mut tracker,
        &camera,
        still,
        2.0,
        &mut Noise::none(),
        |_| false,
    );
    let before = tracker.filter().map(|f| f.pose()).unwrap();
    // Render one frame from a base 1 m off.
    let (pan, tilt) = (
        tracker.observe(2.1, &[]).turret.pan_rad,
        tracker.command.tilt_rad,
    );
    let obs = camera.see(&pose2(0.5, 1.0, 0.0), pan, tilt, 2.2, &mut Noise::none());
    assert!(!obs.is_empty());
    let out = tracker.observe(2.2, &obs);
    assert_eq!(out.flags.outliers_rejected, obs.len());
    assert!(out.pose.is_none());
    let after = tracker.filter().map(|f| f.pose()).unwrap();
    assert!(err_m(&before, &after) < 0.01);
    assert!(matches!(
        out.status,
        TrackerStatus::Coasting { cuboid: 1, .. }
    ));
}

#[test]
fn hand_over_with_hysteresis_walking_past_three_cuboids() {
    let db = db_of(vec![
        cuboid(1, 2.0, 1.2),
        cuboid(2, 6.0, 1.2),
        cuboid(3, 10.0, 1.2),
    ]);
    let camera = Camera::new(db.clone(), helmet());
    let mut tracker = MarkerTracker::new(db, helmet(), paper_rules());
    let walk = |t: f64| pose2(0.5 + 0.8 * t, 0.0, 0.0);
    let frames = run(
        &mut tracker,
        &camera,
        walk,
        13.0,
        &mut Noise::new(7, 0.0),
        |_| false,
    );
    let mut sequence: Vec<u32> = Vec::new();
    for f in &frames {
        if let TrackerStatus::Tracking { cuboid } | TrackerStatus::Coasting { cuboid, .. } =
            f.out.status
            && sequence.last() != Some(&cuboid)
        {
            sequence.push(cuboid);
        }
    }
    let switches = frames.iter().filter(|f| f.out.flags.handed_over).count();
    assert_eq!(sequence, vec![1, 2, 3]);
    assert_eq!(switches, 2);
    // The switch happens past the midpoint, by about half the margin.
    let first = frames
        .iter()
        .find(|f| f.out.flags.handed_over)
        .map(|f| f.truth.translation.x)
        .unwrap();
    assert!(first > 4.0 && first < 4.35, "switched at x = {first}");
    // Tracked all the way (the turret keeps a marker in view).
    let searching = frames
        .iter()
        .filter(|f| matches!(f.out.status, TrackerStatus::Searching { .. }))
        .count();
    assert_eq!(searching, 0);
}

#[test]
fn search_after_loss_publishes_nothing_and_reacquires() {
    let db = corridor();
    let camera = Camera::new(db.clone(), helmet());
    let mut tracker = MarkerTracker::new(db, helmet(), paper_rules());
    let blind = |t: f64| (3.0..6.0).contains(&t);
    let frames = run(
        &mut tracker,
        &camera,
        straight_walk,
        9.0,
        &mut Noise::new(3, 0.0),
        blind,
    );
    let at = |t: f64| {
        frames
            .iter()
            .find(|f| f.out.frame_stamp_s >= t - 1e-9)
            .unwrap()
    };
    // Coasting first, searching once lost_after_s has passed.
    assert!(matches!(at(3.1).out.status, TrackerStatus::Coasting { .. }));
    let search = at(3.4);
    let TrackerStatus::Searching { since_s } = search.out.status else {
        panic!("{:?}", search.out.status)
    };
    assert!(since_s > 3.25 && since_s < 3.4, "{since_s}");
    // The sweep starts toward the last known marker.
    let last_cmd = at(2.95).out.turret;
    let step0 = search.out.turret.sweep.unwrap();
    assert_eq!(step0.index, 0);
    assert!(angle::difference(step0.pan_rad, last_cmd.pan_rad).abs() < 0.15);
    // Nothing published while blind, and `latest` goes stale.
    for f in frames
        .iter()
        .filter(|f| (3.0..6.0).contains(&f.out.frame_stamp_s))
    {
        assert!(f.out.pose.is_none() && f.out.pose_age_s.is_none());
    }
    assert!(
        frames
            .iter()
            .filter(|f| (3.4..6.0).contains(&f.out.frame_stamp_s))
            .all(|f| f.out.turret.sweep.is_some())
    );
    // Reacquired after the blackout; the pose is right again.
    let back = frames
        .iter()
        .find(|f| f.out.frame_stamp_s >= 6.0 && f.out.pose.is_some())
        .unwrap();
    assert!(
        back.out.frame_stamp_s < 6.0 + 2.0 * 0.4 * 16.0,
        "reacquired at {}",
        back.out.frame_stamp_s
    );
    let end = frames.last().unwrap();
    assert!(matches!(end.out.status, TrackerStatus::Tracking { .. }));
    assert!(err_m(&end.out.pose.unwrap().world_from_base, &end.truth) < 0.1);
}

#[test]
fn no_pose_from_stale_observations_and_latest_expires() {
    let db = db_of(vec![cuboid(1, 3.0, 1.0)]);
    let rig = helmet();
    let camera = Camera::new(db.clone(), rig);
    let mut tracker = MarkerTracker::new(db, rig, paper_rules());
    run(
        &mut tracker,
        &camera,
        |_| pose2(0.5, 0.0, 0.0),
        1.0,
        &mut Noise::none(),
        |_| false,
    );
    let p = tracker.latest(1.0).unwrap();
    assert!((p.stamp_s - 1.0).abs() < 1e-9 && p.quality > 0.0 && p.quality <= 1.0);
    assert!(tracker.latest(1.0 + tracker.cfg.max_age_s + 0.01).is_none());
    // A detection delivered 0.6 s after its frame is too old to use.
    let cmd = tracker.command;
    let obs = camera.see(
        &pose2(0.5, 0.0, 0.0),
        cmd.pan_rad,
        cmd.tilt_rad,
        1.1,
        &mut Noise::none(),
    );
    let out = tracker.observe(1.7, &obs);
    assert_eq!(out.flags.stale_dropped, obs.len());
    assert!(out.pose.is_none());
    assert!(matches!(out.status, TrackerStatus::Searching { .. }));
    assert!(tracker.latest(1.7).is_none());
}

/// A corridor whose physical cuboid 2 was moved 0.5 m (the database still has it at the
/// old place); cuboids 1 and 3 are also in view near it, so the filter stays confident.
#[test]
fn a_moved_cuboid_is_flagged_excluded_and_can_be_accepted() {
    let db = db_of(vec![
        cuboid(1, 2.0, 1.2),
        cuboid(2, 5.0, 1.2),
        cuboid(3, 8.0, 1.2),
    ]);
    let mut physical = db.clone();
    physical.cuboids[1].position.x += 0.5;
    let camera = Camera::new(physical, helmet());
    let mut tracker = MarkerTracker::new(db, helmet(), paper_rules());
    let walk = |t: f64| pose2(0.5 + 0.8 * t, 0.0, 0.0);
    let frames = run(
        &mut tracker,
        &camera,
        walk,
        9.0,
        &mut Noise::new(11, 0.0),
        |_| false,
    );
    let suspects = tracker.suspects();
    assert!(!suspects.is_empty());
    for s in &suspects {
        assert_eq!(s.cuboid, 2, "{s:?}");
        assert!((s.residual_m - 0.5).abs() < 0.15, "{s:?}");
        assert!(s.count >= tracker.cfg.health.suspect_after_frames && s.first_s <= s.last_s);
    }
    // Localization stayed right, from the other cuboids.
    let worst = frames
        .iter()
        .filter_map(|f| {
            f.out
                .pose
                .map(|p| err_m(&p.world_from_base, &walk(p.stamp_s)))
        })
        .fold(0.0, f64::max);
    assert!(worst < 0.2, "worst error {worst} m");
    let flagged_at = frames
        .iter()
        .position(|f| !f.out.flags.new_suspects.is_empty())
        .unwrap();
    assert!(
        frames[flagged_at..]
            .iter()
            .all(|f| f.out.status != TrackerStatus::Tracking { cuboid: 2 })
    );
    // The operator accepts the move: the database follows.
    let id = suspects[0].aruco_id;
    let moved = tracker.accept_moved(id).unwrap();
    assert!(
        (moved.position.x - 5.5).abs() < 0.15 && (moved.position.y - 1.2).abs() < 0.15,
        "{moved:?}"
    );
    println!(
        "moved: accepted at ({:.3}, {:.3}), truth (5.5, 1.2)",
        moved.position.x, moved.position.y
    );
    assert!(tracker.suspects().is_empty());
    assert!(!tracker.confirm(id));
}

/// Two ids exchanged between cuboids 1 and 2: both faces are flagged.
#[test]
fn a_swapped_pair_of_ids_is_flagged_and_localization_stays_right() {
    let db = db_of(vec![
        cuboid(1, 2.0, 1.2),
        cuboid(2, 5.0, 1.2),
        cuboid(3, 8.0, 1.2),
    ]);
    let mut physical = db.clone();
    // The faces looking at a wearer coming from +x (normal yaw 0°) swapped.
    physical.cuboids[0].faces[0].aruco_id = 20;
    physical.cuboids[1].faces[0].aruco_id = 10;
    let camera = Camera::new(physical, helmet());
    let mut tracker = MarkerTracker::new(db, helmet(), paper_rules());
    // Start near cuboid 3 facing back, so the filter is confident before it sees them.
    let walk = |t: f64| pose2(9.5 - 0.8 * t, 0.0, std::f64::consts::PI);
    let frames = run(
        &mut tracker,
        &camera,
        walk,
        10.0,
        &mut Noise::new(5, 0.0),
        |_| false,
    );
    let mut ids: Vec<u32> = tracker.suspects().iter().map(|s| s.aruco_id).collect();
    ids.sort_unstable();
    println!("swap: suspects {ids:?}");
    assert!(
        !ids.is_empty() && ids.iter().all(|i| [10, 20].contains(i)),
        "{ids:?}"
    );
    let worst = frames
        .iter()
        .filter_map(|f| {
            f.out
                .pose
                .map(|p| err_m(&p.world_from_base, &walk(p.stamp_s)))
        })
        .fold(0.0, f64::max);
    assert!(worst < 0.25, "worst error {worst} m");
    // Confirm re-admits.
    assert!(tracker.confirm(ids[0]));
}

/// Cuboid 2 is in the database but not hanging: after being aimed at and not seen from
/// several positions it is reported missing and the tracker moves on to the others.
#[test]
fn a_missing_cuboid_is_reported_and_skipped() {
    let db = db_of(vec![
        cuboid(1, 2.0, 1.2),
        cuboid(2, 5.0, 1.2),
        cuboid(3, 8.0, 1.2),
    ]);
    let mut physical = db.clone();
    physical.cuboids.remove(1);
    let camera = Camera::new(physical, helmet());
    let mut tracker = MarkerTracker::new(db, helmet(), paper_rules());
    let walk = |t: f64| pose2(0.5 + 0.4 * t, 0.0, 0.0);
    let frames = run(
        &mut tracker,
        &camera,
        walk,
        20.0,
        &mut Noise::new(9, 0.0),
        |_| false,
    );
    let missing = tracker.missing();
    println!("missing: {missing:?}");
    assert!(
        !missing.is_empty() && missing.iter().all(|m| m.cuboid == 2),
        "{missing:?}"
    );
    assert!(
        missing
            .iter()
            .all(|m| m.positions >= tracker.cfg.health.missing_after_positions)
    );
    let reported_at = frames
        .iter()
        .position(|f| !f.out.flags.new_missing.is_empty())
        .unwrap();
    println!(
        "reported at t = {:.2} s",
        frames[reported_at].out.frame_stamp_s
    );
    assert!(frames[reported_at..].iter().all(|f| !matches!(
        f.out.status,
        TrackerStatus::Tracking { cuboid: 2 } | TrackerStatus::Coasting { cuboid: 2, .. }
    )));
    // Every published pose is right, and none while searching.
    for f in &frames {
        if let Some(p) = f.out.pose {
            assert!(!matches!(f.out.status, TrackerStatus::Searching { .. }));
            assert!(err_m(&p.world_from_base, &walk(p.stamp_s)) < 0.2);
        }
    }
    let end = frames.last().unwrap();
    assert!(
        matches!(end.out.status, TrackerStatus::Tracking { cuboid: 3 }),
        "{:?}",
        end.out.status
    );
    assert!(tracker.confirm(missing[0].aruco_id));
}

/// A region-of-interest detector as `vision::detect` runs it, in cuboids rather than
/// pixels: it searches only the cuboids it found in the previous frame, unless that
/// shows nothing or the frame is the `full_frame_every`-th since the last full search
/// (`u32::MAX`: never on schedule).
struct RoiDetector {
    in_crop: Vec<u32>,
    crop_only_frames: u32,
    full_frame_every: u32,
}

impl RoiDetector {
    fn new(full_frame_every: u32) -> Self {
        Self {
            in_crop: Vec::new(),
            crop_only_frames: 0,
            full_frame_every,
        }
    }

    fn detect(&mut self, visible: Vec<FaceObservation>) -> (Vec<FaceObservation>, FrameSearch) {
        let cuboid_of = |o: &FaceObservation| o.aruco_id / 10;
        let in_crop: Vec<FaceObservation> = visible
            .iter()
            .filter(|o| self.in_crop.contains(&cuboid_of(o)))
            .copied()
            .collect();
        let (found, searched) = if !in_crop.is_empty()
            && self.crop_only_frames.saturating_add(1) < self.full_frame_every
        {
            self.crop_only_frames += 1;
            (in_crop, FrameSearch::Crop)
        } else {
            self.crop_only_frames = 0;
            (visible, FrameSearch::Whole)
        };
        self.in_crop = found.iter().map(cuboid_of).collect();
        (found, searched)
    }
}

/// Two cuboids side by side 3 m ahead; the wearer sidesteps past them. Cuboid 2 comes
/// into view (within range) while the turret holds cuboid 1, and later the tracker hands
/// over to it while cuboid 1 stays in view (22° apart). A region-of-interest detector
/// without the full-frame schedule keeps finding cuboid 1 in its crop and never shows
/// cuboid 2, which the turret aims at after the hand-over. That is no evidence that
/// cuboid 2 is missing (the review's defect: frames searched only in a crop counted as
/// if searched whole); and with the schedule cuboid 2 is found within 3 frames of
/// coming into view.
#[test]
fn a_face_outside_the_detectors_crop_is_not_missing() {
    let db = db_of(vec![cuboid(1, 3.0, 0.6), cuboid(2, 3.0, -0.6)]);
    let camera = Camera::new(db.clone(), helmet());
    let walk = |t: f64| pose2(0.0, 3.0 - 0.4 * t, 0.0);
    let duration_s = 13.0;
    // The tracker, its frames, and per frame whether cuboid 2 was in view and found.
    let go = |every: u32, searched_as_whole: bool| {
        let mut tracker = MarkerTracker::new(db.clone(), helmet(), TrackerConfig::default());
        let mut roi = RoiDetector::new(every);
        let mut in_view_2 = Vec::new();
        let mut found_2 = Vec::new();
        let of_2 = |obs: &[FaceObservation]| obs.iter().any(|o| o.aruco_id / 10 == 2);
        let frames = run_searched(
            &mut tracker,
            &camera,
            walk,
            duration_s,
            &mut Noise::new(4, 0.0),
            |_| false,
            |visible| {
                in_view_2.push(of_2(&visible));
                let (found, searched) = roi.detect(visible);
                found_2.push(of_2(&found));
                let searched = if searched_as_whole {
                    FrameSearch::Whole
                } else {
                    searched
                };
                (found, searched)
            },
        );
        (tracker, frames, in_view_2, found_2)
    };
    let handed_over_to_2 = |frames: &[Frame]| {
        frames
            .iter()
            .position(|f| {
                f.out.flags.handed_over
                    && matches!(f.out.status, TrackerStatus::Tracking { cuboid: 2 })
            })
            .expect("no hand-over to cuboid 2")
    };

    // The control: the same crops taken for whole frames report cuboid 2 missing.
    let (tracker, frames, in_view_2, _) = go(u32::MAX, true);
    let entered = in_view_2.iter().position(|&v| v).expect("never in view");
    let h = handed_over_to_2(&frames);
    println!(
        "cuboid 2 in view from y = {:.2} m, hand-over at y = {:.2} m; crops taken as whole \
         frames: missing {:?}",
        frames[entered].truth.translation.y,
        frames[h].truth.translation.y,
        tracker.missing()
    );
    assert!(entered > 0 && entered < h, "{entered} {h}");
    assert!(
        tracker.missing().iter().any(|m| m.cuboid == 2),
        "the scenario does not exercise the missing check: {:?}",
        tracker.missing()
    );

    // Crops said to be crops: never missing, though the crop never shows cuboid 2.
    let (tracker, frames, _, found_2) = go(u32::MAX, false);
    handed_over_to_2(&frames);
    assert!(
        !found_2.iter().any(|&f| f),
        "the crop-only detector found cuboid 2"
    );
    assert!(tracker.missing().is_empty(), "{:?}", tracker.missing());
    assert!(frames.iter().all(|f| f.out.flags.new_missing.is_empty()));

    // With the schedule (every 4th frame whole): cuboid 2 is found within 3 frames of
    // coming into view and kept in the crop; nothing is missing; the tracker ends on it.
    let (tracker, frames, in_view_2, found_2) = go(4, false);
    let entered = in_view_2.iter().position(|&v| v).expect("never in view");
    let found = found_2
        .iter()
        .position(|&f| f)
        .expect("cuboid 2 never found");
    println!(
        "with the schedule: cuboid 2 found {} frames after it came into view",
        found - entered
    );
    assert!(found - entered <= 3, "{} frames", found - entered);
    assert!(tracker.missing().is_empty(), "{:?}", tracker.missing());
    let h = handed_over_to_2(&frames);
    assert!(found < h);
    assert!(
        matches!(
            frames.last().map(|f| f.out.status),
            Some(TrackerStatus::Tracking { cuboid: 2 })
        ),
        "{:?}",
        frames.last().map(|f| f.out.status)
    );
    for f in &frames {
        if let Some(p) = f.out.pose {
            assert!(err_m(&p.world_from_base, &walk(p.stamp_s)) < 0.2);
        }
    }
}

#[test]
fn quality_falls_with_distance_and_covariance() {
    let t = MarkerTracker::new(corridor(), helmet(), paper_rules());
    let q = |range_m, sigma_m| t.quality(range_m, sigma_m);
    assert!(q(0.5, 0.03) > q(2.0, 0.03) && q(2.0, 0.03) > q(4.0, 0.03));
    assert!(q(2.0, 0.02) > q(2.0, 0.1) && q(2.0, 0.1) > q(2.0, 0.3));
    assert!((0.0..=1.0).contains(&q(0.0, 0.0)) && q(10.0, 1.0) >= 0.0);
}

/// After a loss, one misread id that puts the wearer 20 m away is not believed (the
/// re-acquisition gate); the true faces that follow restart the filter where the wearer
/// is; three agreeing far frames in a row are believed (a real relocation).
#[test]
fn an_implausible_reacquisition_is_held_back_until_confirmed() {
    let db = corridor();
    let camera = Camera::new(db.clone(), helmet());
    let mut tracker = MarkerTracker::new(db.clone(), helmet(), paper_rules());
    let frames = run(
        &mut tracker,
        &camera,
        straight_walk,
        3.0,
        &mut Noise::none(),
        |_| false,
    );
    let last = frames.last().unwrap().out.turret;
    // 1.5 s later (a gap), a face of the nearest cuboid read as a face of cuboid 8.
    let t = 4.5;
    let truth = straight_walk(t);
    let far_id = db.cuboid(8).unwrap().faces[0].aruco_id;
    let misread = |stamp_s: f64| {
        let mut obs = camera.see(
            &truth,
            last.pan_rad,
            last.tilt_rad,
            stamp_s,
            &mut Noise::none(),
        );
        assert!(!obs.is_empty());
        obs.truncate(1);
        let (c, _) = db.face(obs[0].aruco_id).unwrap();
        assert!(c.id < 8);
        obs[0].aruco_id = far_id;
        obs
    };
    let out = tracker.observe(t, &misread(t));
    assert!(out.pose.is_none(), "{:?}", out.pose);
    assert_eq!(out.flags.implausible_jumps, 1);
    // The true faces restart the filter where the wearer is; the restart is published
    // once a second frame confirms it.
    let t2 = t + 1.0 / FPS;
    let obs = camera.see(&truth, last.pan_rad, last.tilt_rad, t2, &mut Noise::none());
    let out = tracker.observe(t2, &obs);
    assert!(
        out.flags.reinitialised && out.pose.is_none(),
        "{:?}",
        out.pose
    );
    let t3 = t2 + 1.0 / FPS;
    let obs = camera.see(&truth, last.pan_rad, last.tilt_rad, t3, &mut Noise::none());
    let p = tracker
        .observe(t3, &obs)
        .pose
        .expect("no pose from the true faces");
    assert!(err_m(&p.world_from_base, &truth) < 0.05);
    // A relocation: three agreeing far frames in a row.
    let mut tracker = MarkerTracker::new(db.clone(), helmet(), paper_rules());
    run(
        &mut tracker,
        &camera,
        straight_walk,
        3.0,
        &mut Noise::none(),
        |_| false,
    );
    let mut published = Vec::new();
    for k in 0..4 {
        let s = t + f64::from(k) / FPS;
        published.push(tracker.observe(s, &misread(s)).pose.is_some());
    }
    // Held back twice, restarted on the third, published on the fourth.
    assert_eq!(published, [false, false, false, true]);
}

/// [`run`] with a turret that slews at `speed_rad_s` on each axis and tells the tracker
/// where it is (a real servo takes time to turn: the camera sees from where the turret
/// is, not from where it was told to be).
fn run_slow_turret(
    tracker: &mut MarkerTracker,
    camera: &Camera,
    truth_at: impl Fn(f64) -> Pose2,
    duration_s: f64,
    speed_rad_s: f64,
) -> Vec<Frame> {
    let t0 = truth_at(0.0);
    let (mut pan, mut tilt) = pointing::face_to_track(&camera.physical, &t0, 1)
        .map_or((0.0, 0.0), |(c, f)| {
            pointing::aim_at_face(&t0, c, f, &camera.rig)
        });
    let step = speed_rad_s / FPS;
    let mut frames = Vec::new();
    let mut noise = Noise::none();
    for k in 0..=(duration_s * FPS).round() as usize {
        let t = k as f64 / FPS;
        let truth = truth_at(t);
        let obs = camera.see(&truth, pan, tilt, t, &mut noise);
        let out = tracker.observe_frame(
            t,
            &obs,
            FrameState {
                turret: Some((pan, tilt)),
                blind: false,
                searched: FrameSearch::Whole,
            },
        );
        pan += angle::difference(out.turret.pan_rad, pan).clamp(-step, step);
        tilt += (out.turret.tilt_rad - tilt).clamp(-step, step);
        frames.push(Frame {
            truth,
            raw: None,
            out,
        });
    }
    frames
}

/// Two cuboids either side of a wearer at the origin, 63° left and right of +x: more
/// than the camera's 60° view apart.
fn either_side() -> MarkerDb {
    db_of(vec![cuboid(1, 1.0, 2.0), cuboid(2, 1.0, -2.0)])
}

#[test]
fn a_hand_over_waits_for_the_turret_to_arrive_before_it_counts_as_a_loss() {
    let db = either_side();
    let camera = Camera::new(db.clone(), helmet());
    let mut tracker = MarkerTracker::new(db, helmet(), paper_rules());
    let step_across = |t: f64| pose2(0.0, 0.4 - 0.8 * t.min(1.0), 0.0);
    // 120°/s: the swing of about 125° from one cuboid to the other takes a second, and
    // for about half of it neither is in the 60° view — longer than lost_after_s (0.3 s).
    let frames = run_slow_turret(&mut tracker, &camera, step_across, 4.0, 120f64.to_radians());
    let handovers: Vec<f64> = frames
        .iter()
        .filter(|f| f.out.flags.handed_over)
        .map(|f| f.out.frame_stamp_s)
        .collect();
    assert_eq!(handovers.len(), 1, "{handovers:?}");
    let searching: Vec<f64> = frames
        .iter()
        .filter(|f| matches!(f.out.status, TrackerStatus::Searching { .. }))
        .map(|f| f.out.frame_stamp_s)
        .collect();
    assert!(searching.is_empty(), "searched at {searching:?}");
    // The first cuboid leaves the view before the second enters it: frames without a
    // measurement, more of them than lost_after_s, coasting with nothing published.
    let blank: Vec<&Frame> = frames
        .iter()
        .filter(|f| f.out.frame_stamp_s > handovers[0] && f.out.flags.fused == 0)
        .collect();
    let lost_after_s = TrackerConfig::default().lost_after_s;
    assert!(
        blank.len() as f64 / FPS > lost_after_s + 1.0 / FPS,
        "{} frames without a measurement: no slew to wait for",
        blank.len()
    );
    for f in &blank {
        assert!(f.out.pose.is_none(), "published while slewing: {:?}", f.out);
        assert!(matches!(
            f.out.status,
            TrackerStatus::Coasting { cuboid: 2, .. }
        ));
    }
    let end = frames.last().unwrap();
    assert!(matches!(
        end.out.status,
        TrackerStatus::Tracking { cuboid: 2 }
    ));
    assert!(err_m(&end.out.pose.unwrap().world_from_base, &end.truth) < 0.05);
}

#[test]
fn a_turret_that_never_arrives_is_a_loss_once_the_slew_budget_is_spent() {
    let db = either_side();
    let camera = Camera::new(db.clone(), helmet());
    let mut tracker = MarkerTracker::new(db, helmet(), paper_rules());
    let step_across = |t: f64| pose2(0.0, 0.4 - 0.8 * t.min(1.0), 0.0);
    // 10°/s: six seconds for the swing.
    let frames = run_slow_turret(&mut tracker, &camera, step_across, 8.0, 10f64.to_radians());
    let handover = frames
        .iter()
        .find(|f| f.out.flags.handed_over)
        .map(|f| f.out.frame_stamp_s)
        .expect("no hand-over");
    let searching = frames
        .iter()
        .find(|f| matches!(f.out.status, TrackerStatus::Searching { .. }))
        .map(|f| f.out.frame_stamp_s)
        .expect("never searched");
    // The first cuboid stays in view for a while as the turret creeps away from it;
    // the loss timer runs from its last measurement or the end of the slew budget.
    let last_fused = frames
        .iter()
        .filter(|f| f.out.flags.fused > 0 && f.out.frame_stamp_s < searching)
        .map(|f| f.out.frame_stamp_s)
        .fold(f64::NEG_INFINITY, f64::max);
    let cfg = TrackerConfig::default();
    let due = (last_fused + cfg.lost_after_s).max(handover + cfg.slew_budget_s + cfg.lost_after_s);
    assert!(
        searching <= due + 2.0 / FPS,
        "hand-over at {handover:.2} s, last measured {last_fused:.2} s, searching from \
         {searching:.2} s"
    );
}

#[test]
fn a_new_cuboid_is_kept_for_a_second_after_a_hand_over() {
    let db = either_side();
    let camera = Camera::new(db.clone(), helmet());
    // The default rules: a cuboid behind counts 4.25 m farther.
    let mut tracker = MarkerTracker::new(db, helmet(), TrackerConfig::default());
    // Turning on the spot at a junction, from +20° right to -20° and back, smoothly
    // (1.4 s, at most 90°/s): the first cuboid goes behind at 0° (0.35 s: hand-over to
    // the second), the second goes behind at 0° again 0.7 s later; then standing.
    let period = 1.4;
    let turn = move |t: f64| {
        let h = 10f64.to_radians() * (std::f64::consts::TAU * t.min(period) / period).cos();
        pose2(0.0, 0.0, h)
    };
    let frames = run(&mut tracker, &camera, turn, 3.0, &mut Noise::none(), |_| {
        false
    });
    let handovers: Vec<f64> = frames
        .iter()
        .filter(|f| f.out.flags.handed_over)
        .map(|f| f.out.frame_stamp_s)
        .collect();
    assert_eq!(handovers.len(), 2, "{handovers:?}");
    assert!(handovers[1] - handovers[0] >= 1.0 - 1e-9, "{handovers:?}");
    let end = frames.last().unwrap();
    assert!(matches!(
        end.out.status,
        TrackerStatus::Tracking { cuboid: 1 }
    ));
}
