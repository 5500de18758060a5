//! `waymark-backends`: the world outside waymark.
//!
//! One trait per kind of device or service, with its error type and the config enum
//! that picks a backend, in `src/<kind>/mod.rs`; one file per backend beside it:
//!
//! | module | trait | backends |
//! |---|---|---|
//! | [`camera`] | [`camera::Camera`]: timestamped frames (every build) | `opencv` (`VideoCapture`: device, video file, PNG sequence), `sim` (the rendered camera); both need the `opencv` feature |
//! | [`laser`] | [`laser::Laser`]: 2D range scans | `hokuyo` (URG-04LX, SCIP 2.0), `carmen` (log replay), `sim` |
//! | [`localizer`] | [`localizer::Localizer`]: timestamped poses from markers | `sim`, `aruco` (feature `opencv`) |
//! | [`store`] | [`store::MapStore`]: publish, version, load and list map bundles | `dir` (embedded default); `http` named, not written yet |
//! | `survey_rig` (feature `opencv`) | — : the mapping robot's turret camera for `waymark map --survey`: faces recorded, the reference cuboid kept in view, the operator's "switch marker" | — |
//! | [`tracker`] | — (pure logic): the marker tracker, camera detections + turret state → filtered pose, turret command, sweep, suspect faces | — |
//! | [`turret`] | [`turret::Turret`]: pan-tilt camera turret, P-controlled firmware | `serial` (the paper's `<pan>,<tilt>;`), `sim` |
//! | `vision` (feature `opencv`) | `vision::Detector`: ArUco markers with pose; intrinsics, dictionaries, the MOSSE bridge | — |
//!
//! Every kind has the same shape ([`open`] says it whole):
//! - a config enum tagged by `backend` (`#[serde(tag = "backend")]`), one variant per
//!   backend holding that backend's settings, unknown keys refused by name; its `open`
//!   returns the backend boxed behind the trait, taking what it needs from one
//!   [`OpenContext`] (the simulated world, the bundle's markers, the rig);
//! - a backend whose feature is off still exists as a name and opens to
//!   [`NotInBuild`], which names the feature to rebuild with;
//! - errors keep their cause as `source()` (the camera's error inside the localizer's,
//!   OpenCV's inside the camera's), and say what to do;
//! - a conformance suite, `<kind>::conformance` (public with the `testing` feature), that
//!   every backend here passes — the sim ones always, the real ones against their
//!   emulators where they can (serial turret and Hokuyo on a pseudo-terminal, CARMEN
//!   logs, a PNG sequence, a directory), and on real hardware as `#[ignore]` tests — and
//!   that a backend in another crate runs too.
//!
//! The simulated world — ground-truth building, marker cuboids and a walker that moves
//! as commanded — lives once in [`sim`]; every sim backend reads that same world, so they
//! agree with each other. Sim backends always compile and really work: they are how
//! everything else is tested.
//!
//! This crate may depend on `waymark-maps` only (of our crates). It logs with
//! `tracing` and never installs a subscriber.
#![deny(missing_docs)]

pub mod base;
pub mod camera;
pub mod laser;
pub mod localizer;
pub mod open;
mod serial_port;
pub mod sim;
pub mod store;
#[cfg(feature = "opencv")]
pub mod survey_rig;
pub mod tracker;
pub mod turret;
#[cfg(feature = "opencv")]
pub mod vision;

pub use open::{NotInBuild, OpenContext};
