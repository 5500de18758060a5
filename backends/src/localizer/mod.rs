//! The localizer: where the wearer (or the mapping robot) is, from the markers in view.
//!
//! A [`Localizer`] is polled by the main loop with the run's clock; it answers with at
//! most one new timestamped [`PoseEstimate`] per poll, and reports through
//! [`Localizer::status`] whether it is tracking a marker or searching for one. The dialog
//! never guides on an estimate older than its staleness limit, so the stamp is the time
//! the pose was *measured* (the camera frame's time), not the time it was delivered.
//!
//! Backends, picked by [`LocalizerConfig`]:
//!
//! | `backend` | what | where |
//! |---|---|---|
//! | `sim` | true pose of the simulated body plus the paper's noise, only with a marker in sight | [`sim`] |
//! | `aruco` | the turret camera, OpenCV ArUco detection, the marker tracker and the turret (feature `opencv`) | [`aruco`] |

pub mod aruco;
pub mod conformance;
pub mod sim;

use serde::{Deserialize, Serialize};
use waymark_maps::pose::PoseEstimate;

pub use aruco::ArucoConfig;
pub use sim::{Blackout, SimLocalizer, SimLocalizerConfig};

use crate::camera::CameraError;
use crate::open::{NotInBuild, OpenContext};
use crate::turret::TurretError;

/// A source of timestamped pose estimates.
///
/// Object-safe and `Send`, so the main loop can hold a `Box<dyn Localizer>` and move it
/// to a worker thread.
pub trait Localizer: Send {
    /// The backend's name, for logs (`"sim"`, `"aruco"`).
    fn name(&self) -> &str;

    /// Advances to time `now_s` (seconds on the run's clock, never decreasing) and
    /// returns the newest estimate measured since the last poll, if any.
    ///
    /// `Ok(None)` means nothing new: either no frame was due, or the newest frame showed
    /// no marker (then [`status`](Localizer::status) is `Searching`). Every returned
    /// estimate has `stamp_s <= now_s`, and stamps strictly increase from one estimate to
    /// the next.
    fn poll(&mut self, now_s: f64) -> Result<Option<PoseEstimate>, LocalizerError>;

    /// What the localizer is doing, as of the newest frame it has delivered.
    fn status(&self) -> LocalizerStatus;

    /// What it counted so far (zero where a backend does not count).
    fn counts(&self) -> LocalizerCounts {
        LocalizerCounts::default()
    }

    /// Parks the devices before the program exits (the turret goes home). Backends
    /// without a device do nothing.
    fn park(&mut self) -> Result<(), LocalizerError> {
        Ok(())
    }
}

/// What a localizer is doing.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "state", rename_all = "snake_case")]
#[non_exhaustive]
pub enum LocalizerStatus {
    /// No frame delivered yet.
    Starting,
    /// The newest frame showed a marker and gave a pose.
    Tracking {
        /// The cuboid the pose was measured from.
        marker_id: u32,
    },
    /// The newest frame showed no usable marker; the turret should sweep.
    Searching {
        /// The measurement time of the first frame without a marker, seconds.
        since_s: f64,
    },
    /// A device the localizer depends on has stopped (the camera delivers no frame, the
    /// turret's port vanished or it went silent). No pose comes until it works again;
    /// the localizer keeps trying to reopen it on every poll.
    DeviceFault {
        /// Which device.
        device: FaultyDevice,
        /// When the fault was noticed, seconds on the run's clock.
        since_s: f64,
    },
}

/// A device of a localizer that can fail while it runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum FaultyDevice {
    /// The camera.
    Camera,
    /// The camera turret.
    Turret,
}

/// Counters of a localizer's run, for the transcript of a rig run. Backends that do not
/// count leave them at zero.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LocalizerCounts {
    /// Camera frames processed.
    pub frames: u64,
    /// Poses published, each from a fresh detection.
    pub poses: u64,
    /// Hand-overs from one cuboid to another.
    pub handovers: u64,
    /// Re-acquisitions: a pose after searching.
    pub reacquisitions: u64,
    /// Grabs that delivered no frame.
    pub stalls: u64,
    /// Device faults noticed (camera or turret).
    pub faults: u64,
    /// Devices reopened after a fault.
    pub recoveries: u64,
}

/// Why a localizer failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LocalizerError {
    /// The chosen backend is not compiled into this build. Retrying does not help:
    /// rebuild with the feature it names, or choose another backend.
    #[error(transparent)]
    NotInBuild(#[from] NotInBuild),
    /// The localizer's camera failed (it cannot be opened, it stopped, a file ended).
    /// The source says which camera and why; retrying helps only for a device that is
    /// being plugged back in.
    #[error("the localizer's camera failed (check `[localizer.camera]` and the device)")]
    Camera {
        /// The camera's error.
        #[source]
        source: CameraError,
    },
    /// The localizer's turret failed (its port cannot be opened or vanished, it went
    /// silent). The source says which and why; see [`TurretError::is_transient`].
    #[error("the localizer's turret failed (check `[localizer.turret]` and the device)")]
    Turret {
        /// The turret's error.
        #[source]
        source: TurretError,
    },
    /// Marker detection cannot be set up or failed on a frame (the intrinsics cannot be
    /// read, the marker database names an unknown dictionary, OpenCV failed). Retrying
    /// does not help: fix the file the source names.
    #[cfg(feature = "opencv")]
    #[error("the localizer cannot detect markers")]
    Vision {
        /// The detector's error.
        #[source]
        source: crate::vision::VisionError,
    },
    /// The configuration cannot work (a negative rate, a sim backend without a
    /// simulated world, the aruco backend without a marker database …). Retrying does
    /// not help: fix the configuration.
    #[error("invalid localizer configuration: {reason}")]
    InvalidConfig {
        /// What is wrong.
        reason: String,
    },
    /// `poll` was called with a time that is not finite or earlier than the previous
    /// poll. Nothing changed; retrying with a monotone clock helps.
    #[error("poll time {now_s} s is not finite or is before the previous poll at {last_s} s")]
    TimeWentBackwards {
        /// The time passed to this poll.
        now_s: f64,
        /// The time of the previous poll.
        last_s: f64,
    },
}

impl From<CameraError> for LocalizerError {
    fn from(source: CameraError) -> Self {
        Self::Camera { source }
    }
}

impl From<TurretError> for LocalizerError {
    fn from(source: TurretError) -> Self {
        Self::Turret { source }
    }
}

#[cfg(feature = "opencv")]
impl From<crate::vision::VisionError> for LocalizerError {
    fn from(source: crate::vision::VisionError) -> Self {
        Self::Vision { source }
    }
}

/// Picks and configures a localizer backend: `[localizer] backend = "sim"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum LocalizerConfig {
    /// The simulated localizer (always available).
    Sim(SimLocalizerConfig),
    /// The turret camera with OpenCV ArUco detection and the marker tracker (needs the
    /// `opencv` feature).
    Aruco(Box<ArucoConfig>),
}

impl Default for LocalizerConfig {
    fn default() -> Self {
        Self::Sim(SimLocalizerConfig::default())
    }
}

impl LocalizerConfig {
    /// The backend's name in the config.
    pub fn backend(&self) -> &'static str {
        match self {
            Self::Sim(_) => "sim",
            Self::Aruco(_) => "aruco",
        }
    }

    /// True when the localizer looks at the simulated world: the sim localizer, or the
    /// `aruco` one on the rendered camera. Then a run needs the simulated world and a
    /// simulated walker; with a real camera the wearer is real.
    pub fn simulated_world(&self) -> bool {
        match self {
            Self::Sim(_) => true,
            Self::Aruco(a) => matches!(a.camera, crate::camera::CameraConfig::Sim(_)),
        }
    }

    /// True when a device of the localizer runs on the wall clock — a serial turret (or
    /// its emulator) or a real camera — so a run must be paced to real time.
    pub fn on_wall_clock(&self) -> bool {
        match self {
            Self::Sim(_) => false,
            Self::Aruco(a) => {
                matches!(a.turret, crate::turret::TurretConfig::Serial(_))
                    || matches!(a.camera, crate::camera::CameraConfig::Opencv(_))
            }
        }
    }

    /// The backends in words, for a transcript: `aruco (camera sim 1920×1080, turret
    /// serial /dev/ttyUSB0)`.
    pub fn describe(&self) -> String {
        match self {
            Self::Sim(_) => "sim".to_owned(),
            Self::Aruco(a) => {
                let camera = match &a.camera {
                    crate::camera::CameraConfig::Opencv(c) => format!("opencv {}", c.source),
                    crate::camera::CameraConfig::Sim(c) => {
                        format!("sim {}×{}", c.width_px, c.height_px)
                    }
                };
                let turret = match &a.turret {
                    crate::turret::TurretConfig::Serial(c) if c.emulator => {
                        "serial, emulated firmware on a pseudo-terminal".to_owned()
                    }
                    crate::turret::TurretConfig::Serial(c) => format!("serial {}", c.port),
                    crate::turret::TurretConfig::Sim(_) => "sim".to_owned(),
                };
                format!(
                    "aruco (camera {camera}, turret {turret}, {} Hz)",
                    a.frame_rate_hz
                )
            }
        }
    }

    /// Opens the configured backend with what it needs from `ctx`:
    /// - `sim` reads the simulated world and body (`ctx.sim`);
    /// - `aruco` takes the marker database of the map bundle (`ctx.markers`) and the rig
    ///   (`ctx.rig`), and opens its camera and turret with the same context (a `sim`
    ///   camera or turret needs `ctx.sim`).
    ///
    /// A part that is missing is [`LocalizerError::InvalidConfig`] naming it.
    pub fn open(&self, ctx: &OpenContext<'_>) -> Result<Box<dyn Localizer>, LocalizerError> {
        let invalid = |reason| LocalizerError::InvalidConfig { reason };
        match self {
            Self::Sim(config) => {
                let sim = ctx.require_sim("localizer", "sim").map_err(invalid)?;
                Ok(Box::new(SimLocalizer::new(sim.clone(), config.clone())?))
            }
            #[cfg(feature = "opencv")]
            Self::Aruco(config) => Ok(Box::new(aruco::ArucoLocalizer::open(config, ctx)?)),
            #[cfg(not(feature = "opencv"))]
            Self::Aruco(_) => Err(NotInBuild {
                kind: "localizer",
                backend: "aruco",
                feature: Some("opencv"),
            }
            .into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SimContext;

    #[cfg(not(feature = "opencv"))]
    #[test]
    fn aruco_says_which_feature_it_needs() {
        let err = LocalizerConfig::Aruco(Box::default())
            .open(&OpenContext::default())
            .err()
            .expect("aruco opened");
        assert!(matches!(err, LocalizerError::NotInBuild(_)));
        assert_eq!(
            err.to_string(),
            "the aruco localizer is not in this build; rebuild waymark with `--features opencv`"
        );
    }

    #[cfg(feature = "opencv")]
    #[test]
    fn aruco_without_markers_or_a_camera_is_a_clear_error_with_its_source() {
        let err = LocalizerConfig::Aruco(Box::default())
            .open(&OpenContext::default())
            .err()
            .expect("aruco opened");
        assert!(err.to_string().contains("marker database"), "{err}");
        let cfg = ArucoConfig {
            camera: crate::camera::CameraConfig::Opencv(crate::camera::OpenCvCameraConfig {
                source: crate::camera::CameraSource::Images("/nonexistent/frame_%04d.png".into()),
                ..Default::default()
            }),
            ..ArucoConfig::default()
        };
        let sim = SimContext::demo();
        let err = LocalizerConfig::Aruco(Box::new(cfg))
            .open(&OpenContext::sim(&sim))
            .err()
            .expect("aruco opened");
        assert!(matches!(err, LocalizerError::Camera { .. }), "{err:?}");
        assert!(
            err.to_string().starts_with("the localizer's camera failed"),
            "{err}"
        );
        // The camera's own error is kept, not flattened into a string.
        let source = std::error::Error::source(&err).expect("no source");
        assert!(source.to_string().contains("/nonexistent"), "{source}");
        // The rendered sim camera needs the simulated world.
        let cfg = ArucoConfig {
            camera: crate::camera::CameraConfig::Sim(Default::default()),
            ..ArucoConfig::default()
        };
        let markers = sim.world.markers.clone();
        let ctx = OpenContext {
            markers: Some(&markers),
            ..OpenContext::default()
        };
        let err = LocalizerConfig::Aruco(Box::new(cfg))
            .open(&ctx)
            .err()
            .expect("aruco opened");
        assert!(matches!(err, LocalizerError::Camera { .. }), "{err:?}");
        let source = std::error::Error::source(&err).expect("no source");
        assert!(source.to_string().contains("simulated world"), "{source}");
    }

    /// The `aruco` localizer on the rendered sim camera, all through the config, passes
    /// the localizer suite while the wearer walks the demo corridor; its marker database
    /// is the bundle's (a copy, not the simulated world's).
    #[cfg(feature = "opencv")]
    #[test]
    fn aruco_conformance_on_the_rendered_camera() {
        use crate::sim::Body;
        use waymark_maps::pose::{Pose3, pose2};
        use waymark_maps::survey::RigGeometry;
        let sim = SimContext::demo();
        let bundle_markers = sim.world.markers.clone();
        let ctx = OpenContext {
            sim: Some(&sim),
            markers: Some(&bundle_markers),
            rig: RigGeometry {
                base_from_turret: Pose3::translation(0.0, 0.0, 1.75),
                camera_offset_m: nalgebra::Vector3::new(0.03, 0.0, 0.05),
            },
        };
        let config: LocalizerConfig = serde_json::from_str(
            r#"{"backend":"aruco","camera":{"backend":"sim"},"turret":{"backend":"sim"}}"#,
        )
        .unwrap();
        let mut l = config.open(&ctx).unwrap();
        assert_eq!(l.name(), "aruco");
        let (x0, y) = (3.0, 1.075);
        let body = sim.body.clone();
        let seen = conformance::localizer_conformance(l.as_mut(), 0.0, 3.0, 1.0 / 15.0, |t| {
            body.set(Body {
                pose: pose2(x0 + t, y, 0.0),
                stamp_s: t,
            });
        });
        let n = seen.statuses.len();
        println!(
            "aruco on the rendered camera: {} poses in {n} polls",
            seen.estimates.len()
        );
        assert!(
            seen.estimates.len() * 4 >= n,
            "{} poses in {n} frames",
            seen.estimates.len()
        );
        for (_, e) in &seen.estimates {
            let x = x0 + e.stamp_s;
            let p = e.world_from_base.translation.vector;
            assert!(
                (p.x - x).hypot(p.y - y) < 0.3,
                "pose {p:?} at {} s, truth ({x}, {y})",
                e.stamp_s
            );
        }
    }

    #[test]
    fn sim_needs_the_world() {
        let err = LocalizerConfig::default()
            .open(&OpenContext::default())
            .err()
            .expect("opened");
        assert!(matches!(err, LocalizerError::InvalidConfig { .. }));
        assert!(err.to_string().contains("simulated world"), "{err}");
        let sim = SimContext::demo();
        let mut l = LocalizerConfig::default()
            .open(&OpenContext::sim(&sim))
            .unwrap();
        assert_eq!(l.name(), "sim");
        conformance::localizer_conformance(l.as_mut(), 0.0, 1.0, 0.05, |_| {});
    }

    #[test]
    fn config_reads_from_toml_like_json() {
        let c: LocalizerConfig = serde_json::from_str(r#"{"backend":"aruco"}"#).unwrap();
        assert_eq!(c, LocalizerConfig::Aruco(Box::default()));
        let c: LocalizerConfig =
            serde_json::from_str(r#"{"backend":"aruco","camera":{"backend":"sim"},"roi":false}"#)
                .unwrap();
        let LocalizerConfig::Aruco(a) = c else {
            panic!("not aruco")
        };
        assert_eq!(
            (&a.camera, a.roi),
            (&crate::camera::CameraConfig::Sim(Default::default()), false)
        );
        assert_eq!(a.full_frame_every_frames.get(), 4);
        let c: LocalizerConfig =
            serde_json::from_str(r#"{"backend":"aruco","full_frame_every_frames":1}"#).unwrap();
        let LocalizerConfig::Aruco(a) = c else {
            panic!("not aruco")
        };
        assert_eq!(a.full_frame_every_frames.get(), 1);
        let err = serde_json::from_str::<LocalizerConfig>(
            r#"{"backend":"aruco","full_frame_every_frames":0}"#,
        )
        .unwrap_err();
        assert!(err.to_string().contains("nonzero"), "{err}");
        let c: LocalizerConfig =
            serde_json::from_str(r#"{"backend":"sim","latency_s":0.2}"#).unwrap();
        let LocalizerConfig::Sim(s) = c else {
            panic!("not sim")
        };
        assert_eq!(s.latency_s, 0.2);
        assert_eq!(
            s.position_sigma_m,
            SimLocalizerConfig::default().position_sigma_m
        );
    }
}
