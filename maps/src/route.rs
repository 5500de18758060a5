//! What the planner returns: a route, or the reason there is none.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A planned route: waypoints in world coordinates, start first, goal last.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Route {
    /// The waypoints; consecutive waypoints are joined by straight free segments.
    pub waypoints: Vec<Point2<f64>>,
    /// Length of the route, metres.
    pub length_m: f64,
    /// How far the walls are to each side of the route, sampled along it (in route
    /// order); empty when unknown (a route not from the planner). Guidance keeps a walking
    /// wearer within it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sides: Vec<SideClearance>,
}

/// The free space beside a point of a route: the distance to the first wall to the left
/// and to the right of the direction of travel, perpendicular to the segment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SideClearance {
    /// The segment (from waypoint `segment` to `segment + 1`).
    pub segment: usize,
    /// Distance along the segment from its first waypoint, metres.
    pub along_m: f64,
    /// Free space to the left, metres (capped at the planner's look-out).
    pub left_m: f64,
    /// Free space to the right, metres.
    pub right_m: f64,
}

impl Route {
    /// A route through the given points.
    pub fn through(waypoints: Vec<Point2<f64>>) -> Self {
        let length_m = crate::graph::polyline_length(&waypoints);
        Self {
            waypoints,
            length_m,
            sides: Vec::new(),
        }
    }

    /// The least free space to the left and to the right on segment `segment` between
    /// `from_m` and `to_m` along it, if known.
    pub fn sides_between(&self, segment: usize, from_m: f64, to_m: f64) -> Option<(f64, f64)> {
        self.sides
            .iter()
            .filter(|s| s.segment == segment && s.along_m >= from_m && s.along_m <= to_m)
            .fold(None, |acc, s| {
                let (l, r) = acc.unwrap_or((f64::INFINITY, f64::INFINITY));
                Some((l.min(s.left_m), r.min(s.right_m)))
            })
    }

    /// The last waypoint, if any.
    pub fn goal(&self) -> Option<Point2<f64>> {
        self.waypoints.last().copied()
    }
}

/// Which end of a route a planning error is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Endpoint {
    /// The start (the wearer's position).
    Start,
    /// The goal (the destination).
    Goal,
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Endpoint::Start => "start",
            Endpoint::Goal => "goal",
        })
    }
}

/// Why no route could be planned. Every variant can be turned into a calm spoken
/// sentence by the dialog.
#[derive(Clone, Debug, PartialEq, Error, Serialize, Deserialize)]
#[non_exhaustive]
pub enum PlanError {
    /// The point lies outside the map. Retrying will not help.
    #[error("the {0} is outside the map")]
    OutsideMap(Endpoint),
    /// The point lies in an obstacle or unknown space and no free cell is near it.
    #[error("the {0} is not in free space")]
    NotFree(Endpoint),
    /// No point of the path graph can be reached from the point in a straight free line.
    #[error("no path graph point can be reached in a straight line from the {0}")]
    NoGraphNearby(Endpoint),
    /// Start and goal lie in different connected parts of the building.
    #[error("the goal cannot be reached from the start: they are not connected")]
    Unreachable,
    /// The map has no path graph at all.
    #[error("the map has no path graph")]
    EmptyGraph,
}
