//! A building to navigate: its bundle, and in simulation the world made from it.
//!
//! Any prepared bundle is a site: the embedded demo building ([`demo_bundle`]), a bundle
//! file written by `waymark plan`, or one loaded from a map store. For simulation the
//! ground truth is the bundle itself — its grid is the walls the walker bumps into, its
//! marker database the cuboids the simulated localizer and the rendered camera see
//! ([`sim_context`]) — so a simulated walk runs on any building, not only the demo.

use std::sync::Arc;

use nalgebra::Point2;
use waymark_backends::sim::building::demo_building;
use waymark_backends::sim::world::{SharedBody, SimContext, SimWorld};
use waymark_maps::bundle::{MapBundle, Provenance};
use waymark_maps::destination::Destination;
use waymark_maps::pose::{Pose2, pose2};
use waymark_maps::skeleton::{self, SkeletonConfig};

/// The demo building as a bundle: its ground-truth grid, the path graph, its
/// destinations and its markers. Computed (about a tenth of a second), not stored.
pub fn demo_bundle(skeleton_cfg: &SkeletonConfig) -> MapBundle {
    let b = demo_building();
    let (_, graph) = skeleton::path_graph(&b.grid, skeleton_cfg);
    MapBundle::new(
        Provenance {
            created_at: "embedded".to_owned(),
            tool_version: format!("waymark-pipeline {}", env!("CARGO_PKG_VERSION")),
            source: "waymark demo building (embedded)".to_owned(),
            notes: vec!["the simulated demo corridor, built into waymark".to_owned()],
        },
        b.grid,
        graph,
        b.destinations,
        b.markers,
    )
}

/// What keeps a bundle from being published for wearables, each in words an operator
/// can act on (empty: publishable). Beyond what decoding checks (format version,
/// consistency): the bundle has destinations and a path graph, and every destination can
/// be reached from the first (one connected building, as the planner sees it).
pub fn publish_problems(bundle: &MapBundle) -> Vec<String> {
    let mut problems = Vec::new();
    if bundle.destinations.is_empty() {
        problems.push("it has no destinations: give `waymark plan` a destinations file".into());
    }
    if bundle.graph.nodes.is_empty() {
        problems.push("it has no path graph: prepare the map with `waymark plan`".into());
    }
    if !problems.is_empty() {
        return problems;
    }
    let planner = waymark_maps::planner::Planner::new(&bundle.grid, &bundle.graph);
    let first = &bundle.destinations[0];
    for d in &bundle.destinations[1..] {
        if let Err(e) = planner.plan(first.goal(), d.goal()) {
            problems.push(format!(
                "{:?} cannot be reached from {:?} ({e}): join the two parts of the map, or \
                 move the destination",
                d.name, first.name
            ));
        }
    }
    problems
}

/// The simulated world of a bundle (its grid and markers as ground truth) with the
/// wearer's body standing at `start` at time 0.
pub fn sim_context(bundle: &MapBundle, start: Pose2) -> SimContext {
    SimContext {
        world: Arc::new(SimWorld::new(bundle.grid.clone(), bundle.markers.clone())),
        body: SharedBody::new(start, 0.0),
    }
}

/// Where a simulated wearer starts: a destination, or a point.
#[derive(Clone, Debug, PartialEq)]
pub enum StartAt {
    /// The first destination of the bundle (the demo building's own start for the demo).
    Default,
    /// A destination, by id or name (case- and space-insensitive): its approach point,
    /// facing away from the place (out of the door).
    Place(String),
    /// A point, metres in the map's frame, with a heading in degrees (0 = east, 90 =
    /// north); without one, facing along the nearest path.
    Point {
        /// East, metres.
        x: f64,
        /// North, metres.
        y: f64,
        /// Degrees, if given.
        heading_deg: Option<f64>,
    },
}

/// Why a start cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum StartError {
    /// `X,Y[,HEADING]` with something that is not a finite number.
    #[error("`{0}` is not a place or X,Y[,HEADING] in metres and degrees")]
    Syntax(String),
    /// No destination has that id or name.
    #[error("no destination is called \"{name}\"; the destinations are: {known}")]
    UnknownPlace {
        /// What was asked.
        name: String,
        /// The names there are.
        known: String,
    },
    /// The bundle has no destinations to start from (give a point).
    #[error("the map has no destinations; give the start as X,Y[,HEADING]")]
    NoDestinations,
    /// The start is not in a walkable (free) cell of the map.
    #[error(
        "the start ({x:.2}, {y:.2}) is not in a walkable part of the map (its free cells span \
         x {x0:.1}..{x1:.1} m, y {y0:.1}..{y1:.1} m)"
    )]
    NotFree {
        /// East, metres.
        x: f64,
        /// North, metres.
        y: f64,
        /// Bounds of the free cells.
        x0: f64,
        /// Bounds of the free cells.
        x1: f64,
        /// Bounds of the free cells.
        y0: f64,
        /// Bounds of the free cells.
        y1: f64,
    },
}

impl std::str::FromStr for StartAt {
    type Err = StartError;

    /// `NAME`, `X,Y` or `X,Y,HEADING`; empty or `default` for [`StartAt::Default`].
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        if t.is_empty() || t.eq_ignore_ascii_case("default") {
            return Ok(StartAt::Default);
        }
        let parts: Vec<&str> = t.split(',').map(str::trim).collect();
        let looks_numeric = parts.len() >= 2
            && parts[0]
                .trim_start_matches(['-', '+'])
                .starts_with(|c: char| c.is_ascii_digit() || c == '.');
        if !looks_numeric {
            return Ok(StartAt::Place(t.to_owned()));
        }
        let num = |v: &str| -> Result<f64, StartError> {
            v.parse::<f64>()
                .ok()
                .filter(|n| n.is_finite())
                .ok_or_else(|| StartError::Syntax(s.to_owned()))
        };
        match parts.as_slice() {
            [x, y] => Ok(StartAt::Point {
                x: num(x)?,
                y: num(y)?,
                heading_deg: None,
            }),
            [x, y, h] => Ok(StartAt::Point {
                x: num(x)?,
                y: num(y)?,
                heading_deg: Some(num(h)?),
            }),
            _ => Err(StartError::Syntax(s.to_owned())),
        }
    }
}

fn normalised(name: &str) -> String {
    name.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .to_lowercase()
}

/// The place `name` among `destinations`, by id or name.
pub fn find_destination<'d>(
    destinations: &'d [Destination],
    name: &str,
) -> Option<&'d Destination> {
    let n = normalised(name);
    destinations
        .iter()
        .find(|d| d.id.eq_ignore_ascii_case(name.trim()) || normalised(&d.name) == n)
}

/// The heading of the path graph's edge nearest to `at`, radians (0 when there is none).
fn heading_along_nearest_path(bundle: &MapBundle, at: Point2<f64>) -> f64 {
    let mut best: Option<(f64, f64)> = None;
    for e in &bundle.graph.edges {
        for w in e.polyline.windows(2) {
            let (a, b) = (w[0], w[1]);
            let ab = b - a;
            let len2 = ab.norm_squared();
            if len2 <= 0.0 {
                continue;
            }
            let t = ((at - a).dot(&ab) / len2).clamp(0.0, 1.0);
            let d = (a + ab * t - at).norm();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, ab.y.atan2(ab.x)));
            }
        }
    }
    best.map_or(0.0, |(_, h)| h)
}

/// The pose a simulated wearer starts at. `demo` says the bundle is the embedded demo
/// building, whose default start is the south end of its cross corridor.
pub fn start_pose(bundle: &MapBundle, start: &StartAt, demo: bool) -> Result<Pose2, StartError> {
    let pose = match start {
        StartAt::Default if demo => demo_start(),
        StartAt::Default => {
            let d = bundle
                .destinations
                .first()
                .ok_or(StartError::NoDestinations)?;
            place_pose(bundle, d)
        }
        StartAt::Place(name) => {
            let d = find_destination(&bundle.destinations, name).ok_or_else(|| {
                if bundle.destinations.is_empty() {
                    StartError::NoDestinations
                } else {
                    StartError::UnknownPlace {
                        name: name.clone(),
                        known: bundle
                            .destinations
                            .iter()
                            .map(|d| d.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                    }
                }
            })?;
            place_pose(bundle, d)
        }
        StartAt::Point { x, y, heading_deg } => {
            let at = Point2::new(*x, *y);
            let h = heading_deg
                .map(f64::to_radians)
                .unwrap_or_else(|| heading_along_nearest_path(bundle, at));
            pose2(*x, *y, h)
        }
    };
    let at = Point2::new(pose.translation.x, pose.translation.y);
    let free = bundle
        .grid
        .cell_at(at)
        .is_some_and(|c| bundle.grid.is_free(c));
    if !free {
        let (x0, x1, y0, y1) = free_bounds(bundle);
        return Err(StartError::NotFree {
            x: at.x,
            y: at.y,
            x0,
            x1,
            y0,
            y1,
        });
    }
    Ok(pose)
}

/// A destination's approach point, facing away from the place itself (out of the door);
/// along the nearest path when the two coincide.
fn place_pose(bundle: &MapBundle, d: &Destination) -> Pose2 {
    let at = d.goal();
    let away = at - d.position;
    let h = if away.norm() > 1e-6 {
        away.y.atan2(away.x)
    } else {
        heading_along_nearest_path(bundle, at)
    };
    pose2(at.x, at.y, h)
}

/// The world bounds of the free cells (for error messages).
fn free_bounds(bundle: &MapBundle) -> (f64, f64, f64, f64) {
    let g = &bundle.grid;
    let (mut x0, mut x1, mut y0, mut y1) = (usize::MAX, 0, usize::MAX, 0);
    for y in 0..g.height {
        for x in 0..g.width {
            if g.is_free((x, y)) {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if x0 == usize::MAX {
        return (0.0, 0.0, 0.0, 0.0);
    }
    let a = g.cell_center((x0, y0));
    let b = g.cell_center((x1, y1));
    (a.x, b.x, a.y, b.y)
}

/// Where a walk through the demo building starts by default: at the south end of the
/// cross corridor, facing north, so that the walk to room 104 turns at the intersection.
pub fn demo_start() -> Pose2 {
    pose2(21.075, -10.5, std::f64::consts::FRAC_PI_2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_parse() {
        assert_eq!("".parse::<StartAt>().unwrap(), StartAt::Default);
        assert_eq!(
            "Room 104".parse::<StartAt>().unwrap(),
            StartAt::Place("Room 104".into())
        );
        assert_eq!(
            "3,1.075".parse::<StartAt>().unwrap(),
            StartAt::Point {
                x: 3.0,
                y: 1.075,
                heading_deg: None
            }
        );
        assert_eq!(
            "-2.5, 4, 90".parse::<StartAt>().unwrap(),
            StartAt::Point {
                x: -2.5,
                y: 4.0,
                heading_deg: Some(90.0)
            }
        );
        assert!(matches!(
            "1,2,x".parse::<StartAt>(),
            Err(StartError::Syntax(_))
        ));
        assert!(matches!(
            "1,2,3,4".parse::<StartAt>(),
            Err(StartError::Syntax(_))
        ));
    }

    #[test]
    fn starts_resolve_on_the_demo_bundle() {
        let b = demo_bundle(&SkeletonConfig::default());
        let p = start_pose(&b, &StartAt::Place("room 104".into()), true).unwrap();
        let d = find_destination(&b.destinations, "room-104").unwrap();
        assert!((Point2::new(p.translation.x, p.translation.y) - d.goal()).norm() < 1e-9);
        // Room 104 is on the north wall: facing out of the door is facing south.
        let h = waymark_maps::pose::heading(&p);
        assert!((h + std::f64::consts::FRAC_PI_2).abs() < 1e-6, "{h}");
        let err = start_pose(&b, &StartAt::Place("the moon".into()), true).unwrap_err();
        assert!(err.to_string().contains("Room 104"), "{err}");
        let err = start_pose(
            &b,
            &StartAt::Point {
                x: 30.0,
                y: 30.0,
                heading_deg: None,
            },
            true,
        )
        .unwrap_err();
        assert!(matches!(err, StartError::NotFree { .. }), "{err}");
        // Without a heading, facing along the corridor (east or west).
        let p = start_pose(
            &b,
            &StartAt::Point {
                x: 5.0,
                y: 1.075,
                heading_deg: None,
            },
            true,
        )
        .unwrap();
        let h = waymark_maps::pose::heading(&p);
        assert!(h.sin().abs() < 0.2, "{h}");
    }
}
