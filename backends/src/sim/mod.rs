//! The simulated world, once: the ground-truth building, the marker cuboids, and a
//! walker that moves as commanded. Every sim backend (localizer, and later laser,
//! turret and rendered camera) reads the same [`SimWorld`] and [`SharedBody`], so they
//! agree with each other.
//!
//! Two sites: the demo corridor ([`building`]) and the lab with cubicles ([`lab`]).
//! [`survey`] records a scripted mapping run through either.
//!
//! | module | what |
//! |---|---|
//! | [`building`], [`lab`] | the two sites |
//! | [`world`] | [`SimWorld`], [`SharedBody`], [`SimContext`] |
//! | [`walker`] | the walker that moves the body as commanded |
//! | [`survey`] | scripted mapping runs |
//! | `camera` (feature `opencv`) | rendered camera frames of the cuboid faces from the true pose, `SimCamera`, and the detector's accuracy table |

pub mod building;
#[cfg(feature = "opencv")]
pub mod camera;
pub mod lab;
pub mod survey;
pub mod walker;
pub mod world;

pub use building::{SimBuilding, demo_building, start_pose};
pub use lab::{lab_building, lab_start_pose};
pub use survey::{
    SurveyConfig, SurveyError, SurveyRecording, SurveyRoute, demo_route, lab_route, record,
};
pub use walker::{Walker, WalkerCommand, WalkerConfig};
pub use world::{Body, SharedBody, SimContext, SimWorld};
