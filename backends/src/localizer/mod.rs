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
pub mod sim;

use serde::{Deserialize, Serialize};
use waymark_maps::pose::PoseEstimate;

pub use aruco::ArucoConfig;
pub use sim::{Blackout, SimLocalizer, SimLocalizerConfig};

use crate::sim::SimContext;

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
}

/// Why a localizer failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LocalizerError {
    /// The chosen backend is not compiled into this build (or not written yet).
    /// Retrying does not help: choose another backend or use a build that has it.
    #[error("the {backend} localizer is not in this build; {hint}")]
    NotInBuild {
        /// The backend's name in the config.
        backend: &'static str,
        /// What to do instead.
        hint: &'static str,
    },
    /// A device of the localizer failed (the camera stopped, the turret's port
    /// vanished, the intrinsics cannot be read …). The message says which and why.
    #[error("the localizer's {device} failed: {reason}")]
    Device {
        /// `"camera"` or `"turret"`.
        device: &'static str,
        /// What went wrong.
        reason: String,
    },
    /// The configuration cannot work (a negative rate, a sim backend without a
    /// simulated world …). Retrying does not help: fix the configuration.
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

/// Picks and configures a localizer backend: `[localizer] backend = "sim"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case")]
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
    /// Opens the configured backend. Sim backends need the simulated world and body
    /// (`sim`); real backends ignore it.
    pub fn open(&self, sim: Option<&SimContext>) -> Result<Box<dyn Localizer>, LocalizerError> {
        match self {
            Self::Sim(config) => {
                let sim = sim.ok_or_else(|| LocalizerError::InvalidConfig {
                    reason: "the sim localizer needs the simulated world".to_owned(),
                })?;
                Ok(Box::new(SimLocalizer::new(sim.clone(), config.clone())?))
            }
            Self::Aruco(_) => {
                let markers = sim.map(|s| s.world.markers.clone());
                self.open_with(sim, markers, waymark_maps::survey::RigGeometry::default())
            }
        }
    }

    /// Opens the configured backend with the marker database (from the map bundle) and
    /// the rig; the `aruco` backend needs both, the sim backend ignores them.
    pub fn open_with(
        &self,
        sim: Option<&SimContext>,
        markers: Option<waymark_maps::markers::MarkerDb>,
        rig: waymark_maps::survey::RigGeometry,
    ) -> Result<Box<dyn Localizer>, LocalizerError> {
        match self {
            Self::Sim(_) => self.open(sim),
            #[cfg(feature = "opencv")]
            Self::Aruco(config) => {
                let markers = markers.ok_or_else(|| LocalizerError::InvalidConfig {
                    reason: "the aruco localizer needs the marker database".to_owned(),
                })?;
                Ok(Box::new(aruco::ArucoLocalizer::open(
                    config, markers, rig, sim,
                )?))
            }
            #[cfg(not(feature = "opencv"))]
            Self::Aruco(_) => {
                let _ = (markers, rig);
                Err(LocalizerError::NotInBuild {
                    backend: "aruco",
                    hint: "rebuild waymark with `--features opencv` (or `full`), or choose backend = \"sim\"",
                })
            }
        }
    }
}

/// The conformance suite every localizer backend must pass (STYLE: one per trait).
#[cfg(test)]
pub(crate) mod conformance {
    use super::*;
    use waymark_maps::pose::heading;

    /// What the suite saw, for backend-specific checks.
    pub(crate) struct Seen {
        pub(crate) estimates: Vec<(f64, PoseEstimate)>,
        pub(crate) statuses: Vec<LocalizerStatus>,
    }

    /// Polls `l` from `start_s` for `duration_s` every `dt_s`, calling `between(t)`
    /// before each poll (to move a simulated body, say), and checks the contract of
    /// [`Localizer`]: stamps never in the future and strictly increasing, finite poses,
    /// quality in `[0, 1]`, the status agreeing with what `poll` returned, and time going
    /// backwards rejected without effect.
    pub(crate) fn localizer_conformance(
        l: &mut dyn Localizer,
        start_s: f64,
        duration_s: f64,
        dt_s: f64,
        mut between: impl FnMut(f64),
    ) -> Seen {
        assert!(!l.name().is_empty());
        let mut seen = Seen {
            estimates: Vec::new(),
            statuses: Vec::new(),
        };
        let mut last_stamp = f64::NEG_INFINITY;
        let n = (duration_s / dt_s).round() as usize;
        for i in 0..=n {
            let now = start_s + i as f64 * dt_s;
            between(now);
            let got = l.poll(now).expect("poll failed");
            let status = l.status();
            if let Some(e) = got {
                assert!(
                    e.stamp_s <= now + 1e-9,
                    "stamp {} after now {now}",
                    e.stamp_s
                );
                assert!(e.stamp_s > last_stamp, "stamps not increasing");
                last_stamp = e.stamp_s;
                assert!((0.0..=1.0).contains(&e.quality), "quality {}", e.quality);
                assert!(
                    e.world_from_base
                        .translation
                        .vector
                        .iter()
                        .all(|v| v.is_finite())
                );
                assert!(heading(&e.world_from_base).is_finite());
                assert!(
                    matches!(status, LocalizerStatus::Tracking { marker_id } if Some(marker_id) == e.marker_id),
                    "estimate {e:?} but status {status:?}"
                );
                seen.estimates.push((now, e));
            }
            seen.statuses.push(status);
        }
        let end = start_s + n as f64 * dt_s;
        let before = l.status();
        assert!(matches!(
            l.poll(end - 1.0),
            Err(LocalizerError::TimeWentBackwards { .. })
        ));
        assert!(matches!(
            l.poll(f64::NAN),
            Err(LocalizerError::TimeWentBackwards { .. })
        ));
        assert_eq!(l.status(), before);
        seen
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(not(feature = "opencv"))]
    #[test]
    fn aruco_says_which_feature_it_needs() {
        let err = LocalizerConfig::Aruco(Box::default())
            .open(None)
            .err()
            .expect("aruco opened");
        let msg = err.to_string();
        assert!(
            msg.starts_with(
                "the aruco localizer is not in this build; rebuild waymark with `--features opencv`"
            ),
            "{msg}"
        );
    }

    #[cfg(feature = "opencv")]
    #[test]
    fn aruco_without_a_camera_or_markers_is_a_clear_error() {
        let err = LocalizerConfig::Aruco(Box::default())
            .open_with(None, None, waymark_maps::survey::RigGeometry::default())
            .err()
            .expect("aruco opened");
        assert!(err.to_string().contains("marker database"), "{err}");
        let cfg = ArucoConfig {
            camera: "/nonexistent/frame_%04d.png".to_owned(),
            ..ArucoConfig::default()
        };
        let err = LocalizerConfig::Aruco(Box::new(cfg))
            .open(Some(&SimContext::demo()))
            .err()
            .expect("aruco opened");
        assert!(
            err.to_string().starts_with("the localizer's camera failed"),
            "{err}"
        );
    }

    #[test]
    fn sim_needs_the_world() {
        let err = LocalizerConfig::default().open(None).err().expect("opened");
        assert!(matches!(err, LocalizerError::InvalidConfig { .. }));
        assert!(
            LocalizerConfig::default()
                .open(Some(&SimContext::demo()))
                .is_ok()
        );
    }

    #[test]
    fn config_reads_from_toml_like_json() {
        let c: LocalizerConfig = serde_json::from_str(r#"{"backend":"aruco"}"#).unwrap();
        assert_eq!(c, LocalizerConfig::Aruco(Box::default()));
        let c: LocalizerConfig =
            serde_json::from_str(r#"{"backend":"aruco","camera":"1","roi":false}"#).unwrap();
        let LocalizerConfig::Aruco(a) = c else {
            panic!("not aruco")
        };
        assert_eq!((a.camera.as_str(), a.roi), ("1", false));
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
