//! The `aruco` localizer: the turret camera, the OpenCV ArUco detector, the marker
//! tracker and the turret, in one loop (the paper's "PT Camera Module" and "Marker
//! Tracker").
//!
//! Each [`Localizer::poll`](crate::localizer::Localizer::poll):
//! 1. reads the turret's state (pan and tilt at the frame) — a rendered simulation
//!    camera is told the same pan and tilt through its shared handle;
//! 2. grabs a frame (a camera that delivers nothing within its stall timeout is
//!    reported as searching, never as a pose);
//! 3. detects the faces (`vision::detect`: adaptive corner refinement, region of
//!    interest with the full frame searched every `full_frame_every_frames` frames,
//!    both IPPE solutions) and resolves the planar ambiguity of each against what the
//!    marker database and the tracker's last pose predict; the tracker is told whether
//!    the whole frame was searched, as only then does a face not seen count towards it
//!    being missing;
//! 4. hands the observations to the [`MarkerTracker`](crate::tracker::MarkerTracker) (nearest marker with the 20 cm
//!    hysteresis, constant-velocity Kalman filter with outlier gating, sweep when lost,
//!    suspect faces excluded);
//! 5. sends the tracker's turret command — except when the tracked cuboid's face was
//!    not detected in this frame but the MOSSE bridge (`vision::mosse`, the paper's
//!    MOSSE tracker) still follows it: then the turret is aimed at the bridged box, so
//!    the marker stays in view while the detector misses it (motion blur, a half-seen
//!    face); a bridged frame never publishes a pose;
//! 6. returns the tracker's pose, stamped with the frame's time — only from a fresh,
//!    accepted detection, never while coasting or searching.
//!
//! [`ArucoConfig`] is the plain configuration (it exists in every build); opening it
//! needs the `opencv` feature. Its camera is a [`CameraConfig`]: a real one through
//! OpenCV (its intrinsics read from the file the camera config names) or the rendered
//! camera of the simulated world (its pinhole intrinsics), so that a config can say
//! "the aruco localizer on the rendered sim camera":
//!
//! ```toml
//! [localizer]
//! backend = "aruco"
//! [localizer.camera]
//! backend = "sim"           # or "opencv" with source = { device = 0 }, intrinsics = "camera.yml"
//! [localizer.turret]
//! backend = "sim"           # or "serial" with port = "/dev/ttyUSB0"
//! ```
//!
//! Opening takes the marker database from the [`OpenContext`](crate::OpenContext) (the
//! map bundle's markers), never from the simulated world.

use std::num::NonZeroU32;

use serde::{Deserialize, Serialize};

use crate::camera::CameraConfig;
use crate::tracker::TrackerConfig;
use crate::turret::TurretConfig;

/// The default of [`ArucoConfig::full_frame_every_frames`]: the detector's
/// (`vision::DEFAULT_FULL_FRAME_EVERY_FRAMES`), repeated because this configuration
/// exists in builds without OpenCV; a test checks that the two agree.
const FULL_FRAME_EVERY_FRAMES: NonZeroU32 = match NonZeroU32::new(4) {
    Some(n) => n,
    None => NonZeroU32::MIN,
};

/// Settings of the `aruco` localizer: `[localizer] backend = "aruco"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArucoConfig {
    /// The camera (`[localizer.camera]`; default: OpenCV device 0).
    pub camera: CameraConfig,
    /// The turret (`[localizer.turret]`; default: the sim turret).
    pub turret: TurretConfig,
    /// Search the region around the previous detections first (much faster).
    pub roi: bool,
    /// In ROI mode, every this-many-th frame is searched whole even while the crop
    /// finds markers, so that a marker coming into view outside the crop (the nearer
    /// cuboid of a hand-over) is found within this many frames minus one (default 4:
    /// 0.2 s at 15 Hz; see `vision::RoiConfig` for why). 1: every frame whole.
    pub full_frame_every_frames: NonZeroU32,
    /// The marker tracker (`[localizer.tracker]`).
    pub tracker: TrackerConfig,
    /// Frames are processed at most at this rate, Hz (default 15, the paper's): a poll
    /// sooner than one period after the previous frame grabs nothing. A camera that runs
    /// faster has its newest frame taken (see the `opencv` camera).
    pub frame_rate_hz: f64,
}

impl Default for ArucoConfig {
    fn default() -> Self {
        Self {
            camera: CameraConfig::default(),
            turret: TurretConfig::default(),
            roi: true,
            full_frame_every_frames: FULL_FRAME_EVERY_FRAMES,
            tracker: TrackerConfig::default(),
            frame_rate_hz: 15.0,
        }
    }
}

/// A camera that has delivered no frame for this long, seconds, has stopped: the wearer is
/// told. Shorter than the dialog's staleness limit (0.5 s by default), so that the wearer
/// hears what happened ("The camera has stopped.") rather than a marker search; about
/// four frames at 15 Hz. (An `opencv` camera reports a stall only after its own
/// `stall_timeout_s`, 0.5 s by default, and is a fault at once then.)
pub const CAMERA_FAULT_AFTER_S: f64 = 0.3;

/// How often a failed device is reopened, seconds.
pub const REOPEN_EVERY_S: f64 = 1.0;

#[cfg(feature = "opencv")]
pub use real::*;

#[cfg(feature = "opencv")]
mod real {
    use std::sync::{Arc, Mutex};

    use waymark_maps::markers::world_from_face;
    use waymark_maps::pose::{Pose3, PoseEstimate, lift};
    use waymark_maps::survey::{FaceObservation, RigGeometry, base_from_camera};

    use super::{ArucoConfig, CAMERA_FAULT_AFTER_S, REOPEN_EVERY_S};
    use crate::camera::{Camera, CameraConfig, CameraError, OpenCvCamera, OpenCvCameraConfig};
    use crate::localizer::{
        FaultyDevice, Localizer, LocalizerCounts, LocalizerError, LocalizerStatus,
    };
    use crate::open::OpenContext;
    use crate::sim::camera::{SharedPanTilt, SimCamera};
    use crate::tracker::{FrameSearch, FrameState, MarkerTracker, TrackerOutput, TrackerStatus};
    use crate::turret::Turret;

    /// A frame whose grey levels vary less than this (standard deviation, of 255) shows
    /// nothing: a covered or failed lens. Its missing faces prove nothing.
    const BLIND_STD_DEV: f64 = 2.0;
    use crate::vision::detect::{Detector, DetectorConfig, RoiConfig, choose_solution};
    use crate::vision::intrinsics::Intrinsics;
    use crate::vision::mosse::{MosseBridge, MosseConfig};
    use nalgebra::Vector3;
    use waymark_maps::pose::turret_from_camera;

    /// Counters of a run.
    #[derive(Clone, Copy, Debug, Default, PartialEq)]
    pub struct ArucoStats {
        /// Frames processed.
        pub frames: u64,
        /// Frames with at least one detected face.
        pub frames_with_detection: u64,
        /// Faces detected.
        pub detections: u64,
        /// Detections whose pose was taken from the second IPPE solution (the planar
        /// ambiguity resolved against the prediction).
        pub ambiguity_flips: u64,
        /// Poses published.
        pub published: u64,
        /// Hand-overs between cuboids.
        pub handovers: u64,
        /// Frames spent searching.
        pub searching_frames: u64,
        /// Grabs that stalled.
        pub stalls: u64,
        /// Frames in which the turret was aimed by the MOSSE bridge.
        pub bridged: u64,
        /// Poses published after a search or a fault.
        pub reacquisitions: u64,
        /// Device faults noticed.
        pub faults: u64,
        /// Devices that worked again after a fault.
        pub recoveries: u64,
    }

    /// The `aruco` localizer (see the module docs).
    pub struct ArucoLocalizer {
        camera: Box<dyn Camera>,
        turret: Box<dyn Turret>,
        detector: Detector,
        tracker: MarkerTracker,
        rig: RigGeometry,
        pan_tilt: Option<SharedPanTilt>,
        status: LocalizerStatus,
        last_published_s: f64,
        last_output: Option<TrackerOutput>,
        stats: ArucoStats,
        mosse: Option<MosseBridge>,
        /// `fx, fy, cx, cy` of the camera, for aiming at a bridged box.
        pinhole: [f64; 4],
        /// Frames at most at the configured rate, on a clock that never goes back.
        pacer: FramePacer,
        /// When the camera's current stall began.
        stall_since_s: Option<f64>,
        /// The device that has failed, and since when.
        fault: Option<(FaultyDevice, f64)>,
        /// When a failed device was last reopened.
        last_reopen_s: f64,
        /// What an `opencv` camera is reopened from after it failed.
        camera_config: Option<OpenCvCameraConfig>,
        /// A reopening of the camera under way on its own thread (opening a device can
        /// take a second or more: the loop keeps polling the turret and the wearer's
        /// voice meanwhile).
        reopening: Option<std::sync::mpsc::Receiver<Result<OpenCvCamera, CameraError>>>,
        /// True until a pose is published after a search or a fault.
        lost: bool,
    }

    impl ArucoLocalizer {
        /// Assembles a localizer from its parts. `pan_tilt`, when given, is set to the
        /// turret's state before each grab (the rendered simulation camera reads it).
        pub fn new(
            camera: Box<dyn Camera>,
            turret: Box<dyn Turret>,
            detector: Detector,
            intrinsics: &Intrinsics,
            tracker: MarkerTracker,
            rig: RigGeometry,
            pan_tilt: Option<SharedPanTilt>,
        ) -> Self {
            let k = intrinsics.camera_matrix;
            Self {
                mosse: Some(MosseBridge::new(MosseConfig::default())),
                pinhole: [k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]],
                camera,
                turret,
                detector,
                tracker,
                rig,
                pan_tilt,
                status: LocalizerStatus::Starting,
                last_published_s: f64::NEG_INFINITY,
                last_output: None,
                stats: ArucoStats::default(),
                pacer: FramePacer::new(0.0),
                stall_since_s: None,
                fault: None,
                last_reopen_s: f64::NEG_INFINITY,
                camera_config: None,
                reopening: None,
                lost: false,
            }
        }

        /// Opens the configured camera, turret and detector. The marker database is
        /// the map bundle's (`ctx.markers`), the geometry `ctx.rig`; a `sim` camera or
        /// turret reads the simulated world (`ctx.sim`). The rendered sim camera is
        /// turned by the turret's state before each grab.
        pub fn open(config: &ArucoConfig, ctx: &OpenContext<'_>) -> Result<Self, LocalizerError> {
            let markers = ctx
                .require_markers("localizer", "aruco")
                .map_err(|reason| LocalizerError::InvalidConfig { reason })?;
            let d = open_devices(
                config,
                markers.dictionary.parse()?,
                markers.marker_length_m,
                ctx,
            )?;
            let tracker = MarkerTracker::new(markers.clone(), ctx.rig, config.tracker.clone());
            let mut localizer = Self::new(
                d.camera,
                d.turret,
                d.detector,
                &d.intrinsics,
                tracker,
                ctx.rig,
                d.pan_tilt,
            );
            localizer.pacer = FramePacer::new(1.0 / config.frame_rate_hz);
            if let CameraConfig::Opencv(c) = &config.camera {
                localizer.camera_config = Some(c.clone());
            }
            Ok(localizer)
        }
    }

    /// The pan and tilt that put pixel `centre_px` on the optical axis of a camera with
    /// `pinhole` (`[fx, fy, cx, cy]`), from the turret's state at the frame (the
    /// camera's small offset from the axes is neglected: a fraction of a degree at marker
    /// distances).
    pub fn aim_at_pixel(
        pinhole: [f64; 4],
        centre_px: [f64; 2],
        pan_rad: f64,
        tilt_rad: f64,
    ) -> (f64, f64) {
        let [fx, fy, cx, cy] = pinhole;
        let ray = Vector3::new((centre_px[0] - cx) / fx, (centre_px[1] - cy) / fy, 1.0);
        let d = turret_from_camera(pan_rad, tilt_rad, Vector3::zeros()).rotation * ray;
        (d.y.atan2(d.x), d.z.atan2(d.x.hypot(d.y)))
    }

    /// Paces a camera loop on the run's clock: the clock never goes back, and a frame is
    /// taken at most once per period (a call sooner than that takes none).
    #[derive(Clone, Copy, Debug)]
    pub struct FramePacer {
        /// Seconds between frames.
        pub period_s: f64,
        last_call_s: Option<f64>,
        last_frame_s: Option<f64>,
    }

    impl FramePacer {
        /// A pacer taking a frame at most every `period_s`.
        pub fn new(period_s: f64) -> Self {
            Self {
                period_s,
                last_call_s: None,
                last_frame_s: None,
            }
        }

        /// True when a frame is due at `now_s` (it then counts as taken); an error when
        /// the clock went back or is not finite.
        pub fn due(&mut self, now_s: f64) -> Result<bool, LocalizerError> {
            if let Some(last_s) = self.last_call_s
                && !(now_s.is_finite() && now_s >= last_s)
            {
                return Err(LocalizerError::TimeWentBackwards { now_s, last_s });
            }
            self.last_call_s = Some(now_s);
            if self
                .last_frame_s
                .is_some_and(|t| now_s - t < self.period_s - 1e-9)
            {
                return Ok(false);
            }
            self.last_frame_s = Some(now_s);
            Ok(true)
        }
    }

    /// Moves a live camera's host-clock stamp onto the run's clock at `now_s`: the frame
    /// is as old now as it is on the camera's clock. Simulated and file cameras stamp on
    /// the run's clock already and are left alone.
    pub fn onto_run_clock(camera: &dyn Camera, frame: &mut crate::camera::Frame, now_s: f64) {
        if let Some(camera_now) = camera.clock_s() {
            frame.stamp_s = now_s - (camera_now - frame.stamp_s).max(0.0);
        }
    }

    /// The camera, turret and detector of an `[localizer] backend = "aruco"` section,
    /// opened: what the localizer and the mapping survey (`crate::survey_rig`) are
    /// made of.
    pub struct ArucoDevices {
        /// The camera.
        pub camera: Box<dyn Camera>,
        /// Its intrinsics.
        pub intrinsics: Intrinsics,
        /// The turret.
        pub turret: Box<dyn Turret>,
        /// The detector for the dictionary and marker size asked for.
        pub detector: Detector,
        /// The rendered sim camera's pan and tilt, set from the turret before each grab.
        pub pan_tilt: Option<SharedPanTilt>,
    }

    /// Opens the devices of `config` for markers of `dictionary` with sides of
    /// `marker_length_m`.
    pub fn open_devices(
        config: &ArucoConfig,
        dictionary: crate::vision::Dictionary,
        marker_length_m: f64,
        ctx: &OpenContext<'_>,
    ) -> Result<ArucoDevices, LocalizerError> {
        {
            if !(config.frame_rate_hz.is_finite() && config.frame_rate_hz > 0.0) {
                return Err(LocalizerError::InvalidConfig {
                    reason: format!(
                        "frame_rate_hz must be a positive number, got {}",
                        config.frame_rate_hz
                    ),
                });
            }
            let (camera, intrinsics, pan_tilt): (Box<dyn Camera>, Intrinsics, _) =
                match &config.camera {
                    CameraConfig::Opencv(c) => {
                        let camera = OpenCvCamera::open(c)?;
                        (Box::new(camera), Intrinsics::read(&c.intrinsics)?, None)
                    }
                    CameraConfig::Sim(c) => {
                        let sim = ctx
                            .require_sim("camera", "sim")
                            .map_err(|reason| CameraError::InvalidConfig { reason })?;
                        let pan_tilt: SharedPanTilt = Arc::new(Mutex::new((0.0, 0.0)));
                        let camera =
                            SimCamera::from_config(sim.clone(), ctx.rig, Arc::clone(&pan_tilt), c)?;
                        let intrinsics = camera.intrinsics().clone();
                        (Box::new(camera), intrinsics, Some(pan_tilt))
                    }
                };
            let mut detector_cfg = DetectorConfig::new(dictionary, marker_length_m);
            if config.roi {
                detector_cfg.roi = Some(RoiConfig {
                    full_frame_every_frames: config.full_frame_every_frames,
                    ..RoiConfig::default()
                });
            }
            let detector = Detector::new(detector_cfg, &intrinsics)?;
            let turret = config.turret.open(ctx)?;
            Ok(ArucoDevices {
                camera,
                intrinsics,
                turret,
                detector,
                pan_tilt,
            })
        }
    }

    impl ArucoLocalizer {
        /// Notes that `device` failed (once per fault).
        fn failed(&mut self, device: FaultyDevice, now_s: f64, why: &dyn std::fmt::Display) {
            if self.fault.is_none() {
                tracing::warn!(?device, "device fault: {why}");
                self.stats.faults += 1;
                self.fault = Some((device, now_s));
                self.lost = true;
            }
        }

        /// Notes that `device` works.
        fn working(&mut self, device: FaultyDevice) {
            if self.fault.is_some_and(|(d, _)| d == device) {
                tracing::info!(?device, "device working again");
                self.stats.recoveries += 1;
                self.fault = None;
            }
        }

        /// True when a failed device may be reopened now (at most every
        /// [`REOPEN_EVERY_S`]).
        fn may_reopen(&mut self, now_s: f64) -> bool {
            if now_s - self.last_reopen_s >= REOPEN_EVERY_S {
                self.last_reopen_s = now_s;
                true
            } else {
                false
            }
        }

        /// The turret's state, or `None` after noting a fault (and trying to reconnect a
        /// vanished port).
        fn turret_state(
            &mut self,
            now_s: f64,
        ) -> Result<Option<crate::turret::TurretState>, LocalizerError> {
            match self.turret.state() {
                Ok(state) => {
                    self.working(FaultyDevice::Turret);
                    Ok(Some(state))
                }
                Err(e @ crate::turret::TurretError::InvalidConfig { .. }) => Err(e.into()),
                Err(e) => {
                    self.failed(FaultyDevice::Turret, now_s, &e);
                    if matches!(
                        e,
                        crate::turret::TurretError::Disconnected { .. }
                            | crate::turret::TurretError::Open { .. }
                    ) && self.may_reopen(now_s)
                        && let Err(e) = self.turret.reconnect()
                    {
                        tracing::debug!("turret not back yet: {e}");
                    }
                    Ok(None)
                }
            }
        }

        /// Grabs a frame, or `None` after noting a stall or a fault (and trying to
        /// reopen a failed camera).
        fn grab(&mut self, now_s: f64) -> Result<Option<crate::camera::Frame>, LocalizerError> {
            if let Some(rx) = &self.reopening {
                match rx.try_recv() {
                    Ok(Ok(camera)) => {
                        self.camera = Box::new(camera);
                        self.reopening = None;
                    }
                    Ok(Err(e)) => {
                        tracing::debug!("camera not back yet: {e}");
                        self.reopening = None;
                    }
                    Err(std::sync::mpsc::TryRecvError::Empty) => {}
                    Err(std::sync::mpsc::TryRecvError::Disconnected) => self.reopening = None,
                }
            }
            match self.camera.grab() {
                Ok(frame) => {
                    self.stall_since_s = None;
                    self.working(FaultyDevice::Camera);
                    Ok(Some(frame))
                }
                Err(CameraError::Stalled { waited_s, .. }) => {
                    self.stats.stalls += 1;
                    let since = *self.stall_since_s.get_or_insert(now_s - waited_s);
                    // A missed frame or two says nothing about the markers: the status
                    // stays until the stall is long enough to be a fault.
                    if now_s - since >= CAMERA_FAULT_AFTER_S - 1e-9 {
                        self.failed(
                            FaultyDevice::Camera,
                            now_s,
                            &format_args!("no frame for {:.1} s", now_s - since),
                        );
                    }
                    Ok(None)
                }
                Err(e @ (CameraError::Failed { .. } | CameraError::Open { .. })) => {
                    self.failed(FaultyDevice::Camera, now_s, &e);
                    if self.reopening.is_none()
                        && let Some(c) = self.camera_config.clone()
                        && self.may_reopen(now_s)
                    {
                        let (tx, rx) = std::sync::mpsc::channel();
                        let spawned = std::thread::Builder::new()
                            .name("camera-reopen".into())
                            .spawn(move || {
                                let _ = tx.send(OpenCvCamera::open(&c));
                            });
                        match spawned {
                            Ok(_) => self.reopening = Some(rx),
                            Err(e) => tracing::warn!("cannot start reopening the camera: {e}"),
                        }
                    }
                    Ok(None)
                }
                Err(e) => Err(e.into()),
            }
        }

        /// Turns the MOSSE bridge off (or on again with `config`).
        pub fn with_mosse(mut self, config: Option<MosseConfig>) -> Self {
            self.mosse = config.map(MosseBridge::new);
            self
        }

        fn aim_at_pixel(&self, centre_px: [f64; 2], pan_rad: f64, tilt_rad: f64) -> (f64, f64) {
            aim_at_pixel(self.pinhole, centre_px, pan_rad, tilt_rad)
        }

        /// The counters so far.
        pub fn stats(&self) -> ArucoStats {
            self.stats
        }

        /// The tracker (suspect faces, the filter).
        pub fn tracker(&self) -> &MarkerTracker {
            &self.tracker
        }

        /// The tracker's output for the newest frame.
        pub fn last_output(&self) -> Option<&TrackerOutput> {
            self.last_output.as_ref()
        }

        /// What the database and the tracker's newest pose predict for a face in the
        /// camera frame: the reference for the planar ambiguity.
        fn expected_camera_from_face(
            &self,
            aruco_id: u32,
            stamp_s: f64,
            pan_rad: f64,
            tilt_rad: f64,
        ) -> Option<Pose3> {
            // The newest published pose, or else the filter's last state (after a loss
            // the heading changes slowly, and the rotation is what disambiguates).
            let base = match self.tracker.latest(stamp_s) {
                Some(p) => p.world_from_base,
                None => self.tracker.filter()?.pose(),
            };
            let db = self.tracker.db();
            let (cuboid, face) = db.face_near(aruco_id, base.translation.vector.into())?;
            let world_from_camera =
                lift(&base, 0.0) * base_from_camera(&self.rig, pan_rad, tilt_rad);
            Some(world_from_camera.inverse() * world_from_face(cuboid, face))
        }
    }

    impl Localizer for ArucoLocalizer {
        fn name(&self) -> &str {
            "aruco"
        }

        fn poll(&mut self, now_s: f64) -> Result<Option<PoseEstimate>, LocalizerError> {
            if !self.pacer.due(now_s)? {
                return Ok(None);
            }
            let Some(state) = self.turret_state(now_s)? else {
                return Ok(None);
            };
            if let Some(h) = &self.pan_tilt {
                let mut g = h.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                *g = (state.pan_rad, state.tilt_rad);
            }
            let Some(mut frame) = self.grab(now_s)? else {
                return Ok(None);
            };
            onto_run_clock(self.camera.as_ref(), &mut frame, now_s);
            let image = frame.image.to_mat()?;
            let detections = self.detector.detect(&image)?;
            self.stats.frames += 1;
            if !detections.is_empty() {
                self.stats.frames_with_detection += 1;
            }
            self.stats.detections += detections.len() as u64;
            let mut observations = Vec::with_capacity(detections.len());
            for d in &detections {
                let expected = self.expected_camera_from_face(
                    d.aruco_id,
                    frame.stamp_s,
                    state.pan_rad,
                    state.tilt_rad,
                );
                let Some(chosen) = choose_solution(&d.solutions, expected.as_ref()) else {
                    continue;
                };
                if chosen.camera_from_face != d.camera_from_face {
                    self.stats.ambiguity_flips += 1;
                }
                observations.push(FaceObservation {
                    stamp_s: frame.stamp_s,
                    aruco_id: d.aruco_id,
                    camera_from_face: chosen.camera_from_face,
                    pan_rad: state.pan_rad,
                    tilt_rad: state.tilt_rad,
                });
            }
            let blind = {
                let mut mean = opencv::core::Scalar::default();
                let mut sd = opencv::core::Scalar::default();
                opencv::core::mean_std_dev(&*image, &mut mean, &mut sd, &opencv::core::no_array())
                    .is_ok_and(|()| sd[0] < BLIND_STD_DEV)
            };
            // A crop is no evidence that a face outside it is not in view.
            let searched = if self.detector.searched_full_frame() {
                FrameSearch::Whole
            } else {
                FrameSearch::Crop
            };
            let out = self.tracker.observe_frame(
                frame.stamp_s,
                &observations,
                FrameState {
                    turret: Some((state.pan_rad, state.tilt_rad)),
                    blind,
                    searched,
                },
            );
            let mut command = (out.turret.pan_rad, out.turret.tilt_rad);
            if let Some(mosse) = self.mosse.as_mut() {
                let db = self.tracker.db();
                let tracked = self.tracker.tracked();
                let of_tracked = detections.iter().find(|d| {
                    tracked.is_some() && db.face(d.aruco_id).map(|(c, _)| c.id) == tracked
                });
                let bridged = match (of_tracked, out.status) {
                    (Some(d), _) => {
                        if let Err(e) = mosse.start(&image, &d.corners, d.aruco_id) {
                            tracing::debug!("MOSSE start failed: {e}");
                        }
                        None
                    }
                    // After a hand-over the bridge still follows the previous cuboid's
                    // face: aiming at it would pull the turret away from the new one.
                    (None, TrackerStatus::Coasting { cuboid, .. })
                        if mosse
                            .tracked_id()
                            .and_then(|id| db.face(id))
                            .is_some_and(|(c, _)| c.id == cuboid) =>
                    {
                        mosse.bridge(&image).unwrap_or_else(|e| {
                            tracing::debug!("MOSSE bridge failed: {e}");
                            None
                        })
                    }
                    (None, _) => {
                        mosse.reset();
                        None
                    }
                };
                if let Some(b) = bridged {
                    command = self.aim_at_pixel(b.centre_px, state.pan_rad, state.tilt_rad);
                    self.stats.bridged += 1;
                }
            }
            match self.turret.command(command.0, command.1) {
                Ok(()) => {}
                Err(e @ crate::turret::TurretError::InvalidCommand { .. }) => return Err(e.into()),
                Err(e) => {
                    self.failed(FaultyDevice::Turret, now_s, &e);
                    return Ok(None);
                }
            }
            if out.flags.handed_over {
                self.stats.handovers += 1;
            }
            self.status = match out.status {
                TrackerStatus::Starting => LocalizerStatus::Starting,
                TrackerStatus::Tracking { cuboid } | TrackerStatus::Coasting { cuboid, .. } => {
                    LocalizerStatus::Tracking { marker_id: cuboid }
                }
                TrackerStatus::Searching { since_s } => {
                    self.stats.searching_frames += 1;
                    LocalizerStatus::Searching { since_s }
                }
            };
            let pose = out
                .pose
                .filter(|p| p.stamp_s > self.last_published_s && p.stamp_s <= now_s);
            if let Some(p) = &pose {
                self.last_published_s = p.stamp_s;
                self.stats.published += 1;
                if self.lost {
                    self.stats.reacquisitions += 1;
                }
                self.lost = false;
            } else if matches!(self.status, LocalizerStatus::Searching { .. }) {
                self.lost = true;
            }
            self.last_output = Some(out);
            Ok(pose)
        }

        fn status(&self) -> LocalizerStatus {
            match self.fault {
                Some((device, since_s)) => LocalizerStatus::DeviceFault { device, since_s },
                None => self.status,
            }
        }

        fn counts(&self) -> LocalizerCounts {
            LocalizerCounts {
                frames: self.stats.frames,
                poses: self.stats.published,
                handovers: self.stats.handovers,
                reacquisitions: self.stats.reacquisitions,
                stalls: self.stats.stalls,
                faults: self.stats.faults,
                recoveries: self.stats.recoveries,
            }
        }

        fn park(&mut self) -> Result<(), LocalizerError> {
            self.turret.reset()?;
            Ok(())
        }
    }
}

/// The simulated walk down the demo corridor with the rendered camera, the real
/// detector, the tracker and the sim turret.
#[cfg(all(test, feature = "opencv"))]
mod tests {
    use std::sync::{Arc, Mutex};

    use nalgebra::Vector3;
    use waymark_maps::pose::{Pose3, heading, pose2};
    use waymark_maps::survey::RigGeometry;

    use super::*;
    use crate::camera::{Camera, CameraError, Frame};
    use crate::localizer::{Localizer, LocalizerStatus};
    use crate::sim::camera::{RenderConfig, SharedPanTilt, SimCamera};
    use crate::sim::{Body, SimContext};
    use crate::tracker::{MarkerTracker, TrackerConfig};
    use crate::turret::sim::{SimTurret, SimTurretConfig};
    use crate::vision::detect::{Detector, DetectorConfig, RoiConfig};
    use crate::vision::intrinsics::Intrinsics;

    /// A camera whose lens is covered from `from_s` to `to_s`: the forced loss.
    struct Covered {
        inner: SimCamera,
        from_s: f64,
        to_s: f64,
    }

    impl Camera for Covered {
        fn name(&self) -> &str {
            "covered sim camera"
        }
        fn grab(&mut self) -> Result<Frame, CameraError> {
            let mut frame = self.inner.grab()?;
            if (self.from_s..self.to_s).contains(&frame.stamp_s) {
                frame.image.bytes_mut().fill(0);
            }
            Ok(frame)
        }
    }

    /// A live camera: stamps on a host clock of its own, 100 s ahead of the run's.
    struct HostClock {
        inner: SimCamera,
        body: crate::sim::SharedBody,
    }

    const HOST_AHEAD_S: f64 = 100.0;

    impl Camera for HostClock {
        fn name(&self) -> &str {
            "host-clock sim camera"
        }
        fn grab(&mut self) -> Result<Frame, CameraError> {
            let mut frame = self.inner.grab()?;
            frame.stamp_s += HOST_AHEAD_S;
            Ok(frame)
        }
        fn clock_s(&self) -> Option<f64> {
            Some(self.body.get().stamp_s + HOST_AHEAD_S)
        }
    }

    /// The aruco localizer on the rendered camera of `ctx` (wrapped by `camera`), the
    /// helmet rig, the sim turret and the demo's markers.
    #[allow(clippy::unwrap_used)] // test set-up: any failure is the test's
    fn on_the_helmet(
        ctx: &SimContext,
        roi: Option<RoiConfig>,
        camera: impl FnOnce(SimCamera) -> Box<dyn Camera>,
    ) -> ArucoLocalizer {
        let rig = helmet();
        let intrinsics = Intrinsics::pinhole(1400.0, 1400.0, 959.5, 539.5);
        let pan_tilt: SharedPanTilt = Arc::new(Mutex::new((0.0, 0.0)));
        let sim_camera = SimCamera::new(
            ctx.clone(),
            rig,
            Arc::clone(&pan_tilt),
            intrinsics.clone(),
            RenderConfig::default(),
        );
        let markers = ctx.world.markers.clone();
        let mut detector_cfg =
            DetectorConfig::new(markers.dictionary.parse().unwrap(), markers.marker_length_m);
        detector_cfg.roi = roi;
        let detector = Detector::new(detector_cfg, &intrinsics).unwrap();
        let turret = SimTurret::new(ctx.clone(), SimTurretConfig::default()).unwrap();
        let tracker = MarkerTracker::new(markers, rig, TrackerConfig::default());
        ArucoLocalizer::new(
            camera(sim_camera),
            Box::new(turret),
            detector,
            &intrinsics,
            tracker,
            rig,
            Some(pan_tilt),
        )
    }

    #[test]
    fn a_live_cameras_stamps_are_moved_onto_the_runs_clock() {
        let ctx = SimContext::demo();
        ctx.body.set(Body {
            pose: pose2(3.0, 1.075, 0.0),
            stamp_s: 0.0,
        });
        let body = ctx.body.clone();
        let mut loc = on_the_helmet(&ctx, None, |inner| Box::new(HostClock { inner, body }));
        let mut poses = 0;
        for i in 1..=15 {
            let t = f64::from(i) / 15.0;
            ctx.body.set(Body {
                pose: pose2(3.0 + t, 1.075, 0.0),
                stamp_s: t,
            });
            if let Some(p) = loc.poll(t).unwrap() {
                // Without the move every pose would be 100 s in the future and dropped.
                assert!((p.stamp_s - t).abs() < 1e-6, "stamp {} at {t}", p.stamp_s);
                poses += 1;
            }
        }
        assert!(poses >= 10, "{poses} poses");
    }

    fn helmet() -> RigGeometry {
        RigGeometry {
            base_from_turret: Pose3::translation(0.0, 0.0, 1.75),
            camera_offset_m: Vector3::new(0.03, 0.0, 0.05),
        }
    }

    #[test]
    fn the_configured_schedule_defaults_to_the_detectors() {
        assert_eq!(
            ArucoConfig::default().full_frame_every_frames,
            crate::vision::DEFAULT_FULL_FRAME_EVERY_FRAMES
        );
        assert_eq!(
            ArucoConfig::default().full_frame_every_frames,
            RoiConfig::default().full_frame_every_frames
        );
    }

    #[test]
    fn corridor_walk_tracks_hands_over_and_reacquires_after_a_forced_loss() {
        let ctx = SimContext::demo();
        let (y, x0, x1, speed) = (1.075, 3.0, 19.0, 1.0);
        let (cover_from, cover_to) = (8.0, 9.0);
        ctx.body.set(Body {
            pose: pose2(x0, y, 0.0),
            stamp_s: 0.0,
        });
        let mut loc = on_the_helmet(&ctx, Some(RoiConfig::default()), |inner| {
            Box::new(Covered {
                inner,
                from_s: cover_from,
                to_s: cover_to,
            })
        });
        let dt = 1.0 / 15.0;
        let mut errors = Vec::new();
        let mut heading_errors = Vec::new();
        let mut reacquired_s = None;
        let started = std::time::Instant::now();
        let mut k = 0u32;
        // Frames away from the deliberate blackout (the covered second and the 2 s after
        // it, for the search to find a marker again) and from the first second (the
        // filter's start), and how many of them gave a pose.
        let away = |t: f64| t >= 1.0 && !(cover_from..cover_to + 2.0).contains(&t);
        let (mut away_frames, mut away_poses) = (0u32, 0u32);
        loop {
            let t = f64::from(k) * dt;
            let x = x0 + speed * t;
            if x > x1 {
                break;
            }
            let truth = pose2(x, y, 0.0);
            ctx.body.set(Body {
                pose: truth,
                stamp_s: t,
            });
            let before = loc.stats().detections;
            let polled = loc.poll(t).unwrap();
            if std::env::var_os("WAYMARK_DEBUG_FRAMES").is_some() {
                eprintln!(
                    "t {t:.2} x {x:.2} pose {} det {} tracked {:?} missing {:?} suspects {:?} status {:?} turret {:?}",
                    polled.is_some(),
                    loc.stats().detections - before,
                    loc.tracker().tracked(),
                    loc.tracker()
                        .missing()
                        .iter()
                        .map(|m| m.aruco_id)
                        .collect::<Vec<_>>(),
                    loc.tracker()
                        .suspects()
                        .iter()
                        .map(|s| s.aruco_id)
                        .collect::<Vec<_>>(),
                    loc.status(),
                    loc.last_output().map(|o| (
                        o.turret.pan_rad.to_degrees().round(),
                        o.turret.tilt_rad.to_degrees().round()
                    ))
                );
            }
            if away(t) {
                away_frames += 1;
                away_poses += u32::from(polled.is_some());
            }
            if let Some(p) = polled {
                // Never a pose from a covered camera.
                assert!(
                    !(cover_from..cover_to).contains(&p.stamp_s),
                    "published at {} while covered",
                    p.stamp_s
                );
                assert!(!matches!(loc.status(), LocalizerStatus::Searching { .. }));
                let e = (p.world_from_base.translation.vector - truth.translation.vector).norm();
                if std::env::var_os("WAYMARK_DEBUG_WALK").is_some() {
                    eprintln!(
                        "t {t:.2} truth x {x:.2} est {:.2},{:.2} err {e:.2} status {:?} out {:?}",
                        p.world_from_base.translation.x,
                        p.world_from_base.translation.y,
                        loc.status(),
                        loc.last_output()
                            .map(|o| (o.turret.pan_rad, o.turret.tilt_rad))
                    );
                }
                errors.push(e);
                heading_errors.push(
                    waymark_maps::angle::difference(heading(&p.world_from_base), heading(&truth))
                        .abs(),
                );
                if p.stamp_s >= cover_to && reacquired_s.is_none() {
                    reacquired_s = Some(p.stamp_s - cover_to);
                }
            }
            k += 1;
        }
        let n = errors.len() as f64;
        let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
        let max = errors.iter().copied().fold(0.0, f64::max);
        let heading_rmse = (heading_errors.iter().map(|e| e * e).sum::<f64>() / n)
            .sqrt()
            .to_degrees();
        let stats = loc.stats();
        let fresh = f64::from(away_poses) / f64::from(away_frames.max(1));
        println!(
            "corridor walk {x0}→{x1} m at {speed} m/s, {} frames in {:.1} s wall: {} poses, \
             a fresh pose on {away_poses}/{away_frames} frames away from the blackout \
             ({:.1} %), RMSE {:.1} cm (max {:.1} cm), heading RMSE {:.2}°, {} hand-overs, \
             {} ambiguity flips, reacquired {:?} s after the lens was uncovered, {:?}",
            stats.frames,
            started.elapsed().as_secs_f64(),
            stats.published,
            100.0 * fresh,
            100.0 * rmse,
            100.0 * max,
            heading_rmse,
            stats.handovers,
            stats.ambiguity_flips,
            reacquired_s,
            stats,
        );
        // The plan says the corridor is covered: the camera must agree.
        assert!(
            fresh >= 0.95,
            "fresh pose on {:.1} % of the frames",
            100.0 * fresh
        );
        assert!(rmse <= 0.05, "RMSE {rmse} m");
        assert!(stats.handovers >= 2, "{stats:?}");
        let reacquired = reacquired_s.expect("never reacquired");
        assert!(reacquired < 3.0, "reacquired after {reacquired} s");
    }
}
