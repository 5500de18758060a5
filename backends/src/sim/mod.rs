//! The simulated world, once: the ground-truth building, the marker cuboids, and a
//! walker that moves as commanded. Every sim backend (localizer, and later laser,
//! turret and rendered camera) reads the same [`SimWorld`] and [`SharedBody`], so they
//! agree with each other.
//!
//! Two sites: the demo corridor ([`building`]) and the lab with cubicles ([`lab`]).
//! [`survey`] records a scripted mapping run through either.

pub mod building;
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
