//! `waymark-backends`: the world outside waymark.
//!
//! One trait per kind of device or service, with its error type and the config enum
//! that picks a backend, in `src/<kind>/mod.rs`; one file per backend beside it:
//!
//! | module | trait | backends |
//! |---|---|---|
//! | [`laser`] | [`laser::Laser`]: 2D range scans | `hokuyo` (URG-04LX, SCIP 2.0), `carmen` (log replay), `sim` |
//! | [`localizer`] | [`localizer::Localizer`]: timestamped poses from markers | `sim` (aruco: not in this build yet) |
//! | [`store`] | [`store::MapStore`]: save, load and list map bundles | `dir` (embedded default) |
//! | [`tracker`] | — (pure logic): the marker tracker, camera detections + turret state → filtered pose, turret command, sweep, suspect faces | — |
//! | [`turret`] | [`turret::Turret`]: pan-tilt camera turret, P-controlled firmware | `serial` (the paper's `<pan>,<tilt>;`), `sim` |
//! | `vision` (feature `opencv`) | `vision::Camera`: timestamped frames; `vision::Detector`: ArUco markers with pose | OpenCV `VideoCapture` (device, video file, PNG sequence) |
//!
//! The simulated world — ground-truth building, marker cuboids and a walker that moves
//! as commanded — lives once in [`sim`]; every sim backend reads that same world, so they
//! agree with each other. Sim backends always compile and really work: they are how
//! everything else is tested.
//!
//! This crate may depend on `waymark-maps` only (of our crates). It logs with
//! `tracing` and never installs a subscriber.
#![deny(missing_docs)]

pub mod laser;
pub mod localizer;
pub mod sim;
pub mod store;
pub mod tracker;
pub mod turret;
#[cfg(feature = "opencv")]
pub mod vision;
