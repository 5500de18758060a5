//! `waymark-pipeline`: the two pipelines that carry the whole product, as library code.
//!
//! - [`prepare`]: an occupancy grid and its destinations → the prepared building (map
//!   bundle, placement sheet, printable pages, pictures as data).
//! - [`session`]: one map bundle → the navigation session (the dialog, the planner, the
//!   prompt queue and the phrasing), driven by events (heard, pose, tick) and returning
//!   what to say and do; [`drive`] is the one loop that feeds it from a localizer, the
//!   wearer's voice and a speech output, and runs the simulated world when there is one;
//!   [`metrics`] measures how calm the guidance of a run was.
//!
//! Typed errors, progress callbacks, no command-line parsing, no terminal progress bars,
//! no `anyhow` and no file writes: the CLI (`waymark plan`, `demo`, `guide`), the operator
//! console, the map server and the helmet rig are thin front-ends over these.
//!
//! May depend on `waymark-maps`, `waymark-voice` and `waymark-backends`.
#![deny(missing_docs)]

pub mod drive;
pub mod follow;
pub mod font;
pub mod listen;
pub mod metrics;
pub mod prepare;
pub mod render;
pub mod session;
pub mod site;
