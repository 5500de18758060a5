//! `waymark-maps`: the pure geometry and algorithms of waymark.
//!
//! Poses (SE(2)/SE(3) with nalgebra), occupancy grids with ROS `map_server`
//! import/export, the exact Euclidean distance transform, the Voronoi skeleton and the
//! path graph built from it, the planner, guidance *instructions* (numbers, never
//! words), destinations, the marker database and the versioned [`bundle::MapBundle`].
//!
//! This crate depends on nothing of ours. It does no I/O besides (de)serialising the
//! types it owns, and it never knows a word of language or a device. Units are SI
//! inside: metres, radians, seconds. Angles are normalised by [`angle::normalize`] only.
#![deny(missing_docs)]

pub mod angle;
pub mod aruco_dict;
pub mod bundle;
pub mod carmen;
pub mod destination;
pub mod edt;
pub mod eval;
pub mod graph;
pub mod grid;
pub mod guidance;
pub mod mapping;
pub mod markers;
pub mod placement;
pub mod planner;
pub mod pointing;
pub mod pose;
pub mod pursuit;
pub mod ros;
pub mod route;
pub mod scan;
pub mod skeleton;
pub mod survey;
pub mod synth;
