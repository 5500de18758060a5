//! Destinations against a map: every place gets an approach point the planner can route
//! to, or an error saying why none exists.
//!
//! **Reachable** means exactly what the navigation does: [`Planner::plan`] from the path
//! graph to the point succeeds. There is no second rule here (no flood fill, no clearance
//! guess): a candidate point is accepted only when the same planner the wearer's routes
//! come from returns a route to it, with the same attachment to the graph (a free cell; a
//! straight free line to an edge of the graph within
//! [`crate::planner::PlannerConfig::snap_radius_m`]; the graph part connected to the
//! start). Routes are planned from one node of the *main part* of the graph (the connected
//! component with the most edge length, from its node with the most clearance): a goal
//! the planner reaches from there it reaches from every point of that part, since where a
//! goal joins the graph does not depend on the start. A place in a part of the map the
//! main part does not connect to (a sealed room, a wing behind a door narrower than the
//! skeleton's clearance) is therefore not reachable, and says so.
//!
//! **The approach point** of an entry ([`Destination::approach`], where a route ends) is
//! - the given `approach`, when its cell is free and it is reachable (a warning when it is
//!   closer to walls than [`SnapConfig::min_clearance_m`]);
//! - else (a given approach that is in a wall, outside the map or unreachable, with a
//!   warning) the nearest reachable point within [`SnapConfig::max_snap_m`] of the given
//!   approach, else of the position;
//! - with no `approach`, the nearest reachable point within [`SnapConfig::max_snap_m`] of
//!   `position` (the position itself when it is free and reachable). That is the demo's
//!   convention: `position` is the door or fixture, possibly in the wall, and the approach
//!   a free point in front of it.
//!
//! Candidates are the position itself and the centres of the free cells within the
//! radius, nearest first; those with at least [`SnapConfig::min_clearance_m`] of
//! clearance (room for a wearer to stand, and the cells marker placement covers) are tried
//! before the others. No candidate is an error ([`Problem::Unreachable`]) naming what the
//! planner said about the nearest free one.

use std::borrow::Cow;

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use super::Destination;
use super::file::{
    DestinationsError, DestinationsFile, Entry, Issue, Problem, Warning, WarningKind,
    check_entries, parse_lenient,
};
use crate::edt::ClearanceMap;
use crate::graph::PathGraph;
use crate::grid::OccupancyGrid;
use crate::planner::Planner;
use crate::route::{PlanError, Route};

/// Clearances within this of the wanted one count as enough (f32 storage, cell centres).
const CLEARANCE_EPS_M: f64 = 1e-6;

/// How destinations are snapped. Distances in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SnapConfig {
    /// Farthest an approach point may be from the point it is searched around (the
    /// position, or a given approach that cannot be used).
    pub max_snap_m: f64,
    /// Approach points with at least this clearance are preferred: a wearer needs the room,
    /// and marker placement covers only such cells (its `target_clearance_m`).
    pub min_clearance_m: f64,
    /// With no `approach` given, a warning when the approach point is farther than this
    /// from the position.
    pub far_snap_m: f64,
}

impl Default for SnapConfig {
    fn default() -> Self {
        Self {
            max_snap_m: 2.0,
            min_clearance_m: 0.25,
            far_snap_m: 1.0,
        }
    }
}

/// The map the destinations are checked against: its grid and clearance, and the planner
/// the navigation will use (built from the same grid and path graph, with the same
/// [`crate::planner::PlannerConfig`]).
#[derive(Clone, Debug)]
pub struct Site<'a> {
    grid: &'a OccupancyGrid,
    clearance: Cow<'a, ClearanceMap>,
    planner: &'a Planner,
    /// Where reachability is planned from: a node of the main part of the graph.
    from: Option<Point2<f64>>,
}

impl<'a> Site<'a> {
    /// The site of a grid with its clearance map (as [`crate::skeleton::path_graph`]
    /// returns it; one of another size is recomputed), its path graph and the planner
    /// built from them.
    pub fn new(
        grid: &'a OccupancyGrid,
        clearance: &'a ClearanceMap,
        graph: &PathGraph,
        planner: &'a Planner,
    ) -> Site<'a> {
        let clearance = if clearance.width == grid.width && clearance.height == grid.height {
            Cow::Borrowed(clearance)
        } else {
            tracing::warn!("clearance map size differs from the grid; computing clearance");
            Cow::Owned(crate::edt::clearance_map(grid))
        };
        Site {
            grid,
            clearance,
            planner,
            from: main_node(graph),
        }
    }

    /// The point reachability is planned from (see the module docs); `None` when the
    /// graph has no edge.
    pub fn reference(&self) -> Option<Point2<f64>> {
        self.from
    }

    /// The route the planner gives from [`Site::reference`] to `goal`.
    pub fn route_to(&self, goal: Point2<f64>) -> Result<Route, PlanError> {
        match self.from {
            Some(from) => self.planner.plan(from, goal),
            None => Err(PlanError::EmptyGraph),
        }
    }

    /// Clearance of the cell holding `p`, metres (0 outside).
    fn clearance_at(&self, p: Point2<f64>) -> f64 {
        self.clearance.at_point(p)
    }

    /// Why `p` cannot be an approach point as it is, or its clearance when it can.
    fn usable(&self, p: Point2<f64>) -> Result<f64, String> {
        match self.grid.cell_at(p) {
            None => return Err("is outside the map".into()),
            Some(c) if !self.grid.is_free(c) => return Err("is not in free space".into()),
            Some(_) => {}
        }
        match self.route_to(p) {
            Ok(_) => Ok(self.clearance_at(p)),
            Err(e) => Err(format!("cannot be routed to: it {}", plan_reason(&e))),
        }
    }

    /// The nearest reachable point within `radius_m` of `centre` (see the module docs),
    /// with its clearance; else why there is none.
    fn nearest_reachable(
        &self,
        centre: Point2<f64>,
        cfg: &SnapConfig,
    ) -> Result<(Point2<f64>, f64), String> {
        let radius_m = cfg.max_snap_m.max(0.0);
        let mut candidates: Vec<(f64, Point2<f64>, f64)> = Vec::new();
        if let Some(c) = self.grid.cell_at(centre)
            && self.grid.is_free(c)
        {
            candidates.push((0.0, centre, self.clearance_at(centre)));
        }
        let g = self.grid.to_grid_coords(centre);
        let r = (radius_m / self.grid.resolution).ceil() + 1.0;
        let clamp = |v: f64, n: usize| v.clamp(0.0, n as f64) as usize;
        let (x0, x1) = (
            clamp((g.x - r).floor(), self.grid.width),
            clamp((g.x + r).ceil(), self.grid.width),
        );
        let (y0, y1) = (
            clamp((g.y - r).floor(), self.grid.height),
            clamp((g.y + r).ceil(), self.grid.height),
        );
        for y in y0..y1 {
            for x in x0..x1 {
                if !self.grid.is_free((x, y)) {
                    continue;
                }
                let q = self.grid.cell_center((x, y));
                let d = (q - centre).norm();
                if d <= radius_m {
                    candidates.push((d, q, self.clearance.at((x, y))));
                }
            }
        }
        // Stable: equal distances keep row order, so the choice is deterministic.
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        let Some(&(d0, q0, _)) = candidates.first() else {
            let outside = self.grid.cell_at(centre).is_none();
            return Err(format!(
                "{}there is no free cell within {radius_m} m",
                if outside {
                    "it is outside the map and "
                } else {
                    ""
                }
            ));
        };
        let roomy = |c: &&(f64, Point2<f64>, f64)| c.2 + CLEARANCE_EPS_M >= cfg.min_clearance_m;
        let mut first_error = None;
        for (_, q, clear) in candidates
            .iter()
            .filter(roomy)
            .chain(candidates.iter().filter(|c| !roomy(c)))
        {
            match self.route_to(*q) {
                Ok(_) => return Ok((*q, *clear)),
                Err(e) if (*q - q0).norm() == 0.0 => first_error = Some(e),
                Err(_) => {}
            }
        }
        let why = first_error.map_or_else(|| "cannot be routed to".to_owned(), |e| plan_reason(&e));
        Err(format!(
            "the nearest free point, {d0:.2} m away at {}, {why}; no other free point within \
             {radius_m} m can be routed to either",
            super::file::Xy(q0)
        ))
    }

    /// The approach point of one entry and its warnings, or its problem.
    fn snap(
        &self,
        e: &Entry,
        cfg: &SnapConfig,
        warn: &mut Vec<WarningKind>,
    ) -> Result<Point2<f64>, Problem> {
        if self.grid.cell_at(e.position).is_none() {
            warn.push(WarningKind::PositionOutsideMap {
                position: e.position,
            });
        }
        let tight = |p: Point2<f64>, clearance_m: f64, warn: &mut Vec<WarningKind>| {
            if clearance_m + CLEARANCE_EPS_M < cfg.min_clearance_m {
                warn.push(WarningKind::TightApproach {
                    approach: p,
                    clearance_m,
                    wanted_m: cfg.min_clearance_m,
                });
            }
        };
        let radius_m = cfg.max_snap_m.max(0.0);
        let approach = match e.approach {
            Some(given) => match self.usable(given) {
                Ok(clearance_m) => {
                    tight(given, clearance_m, warn);
                    given
                }
                Err(reason) => {
                    let found = self
                        .nearest_reachable(given, cfg)
                        .or_else(|near_given| {
                            self.nearest_reachable(e.position, cfg)
                                .map_err(|_| near_given)
                        })
                        .map_err(|why| Problem::Unreachable {
                            what: "approach",
                            at: given,
                            radius_m,
                            reason: format!(
                                "{why} (nor is any point within {radius_m} m of its position {})",
                                super::file::Xy(e.position)
                            ),
                        })?;
                    warn.push(WarningKind::ApproachMoved {
                        given,
                        approach: found.0,
                        distance_m: (found.0 - given).norm(),
                        reason,
                    });
                    tight(found.0, found.1, warn);
                    found.0
                }
            },
            None => {
                let (p, clearance_m) =
                    self.nearest_reachable(e.position, cfg).map_err(|reason| {
                        Problem::Unreachable {
                            what: "position",
                            at: e.position,
                            radius_m,
                            reason,
                        }
                    })?;
                let distance_m = (p - e.position).norm();
                if distance_m > cfg.far_snap_m {
                    warn.push(WarningKind::FarSnap {
                        position: e.position,
                        approach: p,
                        distance_m,
                    });
                }
                tight(p, clearance_m, warn);
                p
            }
        };
        let distance_m = (approach - e.position).norm();
        if e.approach.is_some() && distance_m > radius_m {
            warn.push(WarningKind::ApproachFar {
                position: e.position,
                approach,
                distance_m,
            });
        }
        Ok(approach)
    }

    /// Snaps every entry; problems and warnings are appended.
    fn snap_all<'e>(
        &self,
        entries: impl Iterator<Item = (usize, &'e Entry)>,
        cfg: &SnapConfig,
        issues: &mut Vec<Issue>,
        warnings: &mut Vec<Warning>,
    ) -> Vec<Destination> {
        let mut out = Vec::new();
        let mut entries = entries.peekable();
        if self.from.is_none() {
            if entries.peek().is_some() {
                issues.push(Issue {
                    entry: None,
                    problem: Problem::NoPathGraph,
                });
            }
            return out;
        }
        for (index, e) in entries {
            if !(e.position.x.is_finite() && e.position.y.is_finite()) {
                continue; // reported by the checks
            }
            let mut warn = Vec::new();
            let result = self.snap(e, cfg, &mut warn);
            let entry = e.entry_ref(index);
            warnings.extend(warn.into_iter().map(|kind| Warning {
                entry: Some(entry.clone()),
                kind,
            }));
            match result {
                Ok(approach) => out.push(e.destination_at(approach)),
                Err(problem) => issues.push(Issue {
                    entry: Some(entry),
                    problem,
                }),
            }
        }
        out
    }
}

/// What a planning error says about a goal, for messages ("it …").
fn plan_reason(e: &PlanError) -> String {
    match e {
        PlanError::OutsideMap(_) => "is outside the map".into(),
        PlanError::NotFree(_) => "is not in free space".into(),
        PlanError::NoGraphNearby(_) => {
            "has no straight free line to the path graph within the planner's snap radius".into()
        }
        PlanError::Unreachable => "is not connected to the main part of the path graph".into(),
        PlanError::EmptyGraph => "finds no path graph".into(),
    }
}

/// A node of the main part of the graph: the component with the most edge length, its
/// node (with an edge) with the most clearance.
fn main_node(graph: &PathGraph) -> Option<Point2<f64>> {
    let n = graph.nodes.len();
    let mut length = vec![0.0f64; n];
    let mut degree = vec![0usize; n];
    for e in &graph.edges {
        if e.from >= n || e.to >= n {
            continue;
        }
        length[graph.nodes[e.from].component.min(n - 1)] += e.length_m;
        degree[e.from] += 1;
        degree[e.to] += 1;
    }
    let (main, _) = length
        .iter()
        .enumerate()
        .filter(|(_, l)| **l > 0.0)
        .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)))?;
    graph
        .nodes
        .iter()
        .enumerate()
        .filter(|(i, node)| degree[*i] > 0 && node.component.min(n - 1) == main)
        .max_by(|a, b| {
            a.1.clearance_m
                .total_cmp(&b.1.clearance_m)
                .then(b.0.cmp(&a.0))
        })
        .map(|(_, node)| node.position)
}

/// Destinations checked against a map: each with its approach point, and the warnings.
#[derive(Clone, Debug, PartialEq)]
pub struct Resolved {
    /// The destinations, in the order of the file, each with `approach` set to a point
    /// the planner routes to (and no `nearest_marker` yet: marker association fills it).
    pub destinations: Vec<Destination>,
    /// Everything worth the operator's attention, in the order of the file.
    pub warnings: Vec<Warning>,
}

impl DestinationsFile {
    /// Checks the entries ([`DestinationsFile::validate`]) and snaps each to an approach
    /// point on `site` (see the module docs). The error lists every problem, of the
    /// entries and of the map alike.
    pub fn resolve(
        &self,
        site: &Site<'_>,
        cfg: &SnapConfig,
    ) -> Result<Resolved, DestinationsError> {
        let (mut issues, mut warnings) = check_entries(self.entries.iter().enumerate());
        let destinations = site.snap_all(
            self.entries.iter().enumerate(),
            cfg,
            &mut issues,
            &mut warnings,
        );
        finish(&self.label, destinations, issues, warnings)
    }
}

/// Reads a destinations file and checks it against a map in one pass: the entries that
/// can be read are snapped even when others cannot, so the error lists every problem of
/// the file at once (syntax, keys, names and the map). `label` names the file in messages.
pub fn resolve_text(
    text: &str,
    label: &str,
    site: &Site<'_>,
    cfg: &SnapConfig,
) -> Result<Resolved, DestinationsError> {
    let lenient = parse_lenient(text);
    let (mut issues, mut warnings) = (lenient.issues, lenient.warnings);
    let destinations = site.snap_all(
        lenient.entries.iter().map(|(i, e)| (*i, e)),
        cfg,
        &mut issues,
        &mut warnings,
    );
    finish(label, destinations, issues, warnings)
}

fn finish(
    label: &str,
    destinations: Vec<Destination>,
    issues: Vec<Issue>,
    mut warnings: Vec<Warning>,
) -> Result<Resolved, DestinationsError> {
    if !issues.is_empty() {
        return Err(DestinationsError::new(label, issues));
    }
    warnings.sort_by_key(|w| w.entry.as_ref().map_or(0, |e| e.index + 1));
    Ok(Resolved {
        destinations,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::destination::Category;
    use crate::destination::file::Field;
    use crate::grid::{FREE, OCCUPIED};
    use crate::planner::{PlannerConfig, grid_shortest_path_length};
    use crate::skeleton::{SkeletonConfig, path_graph};

    const RES: f64 = 0.1;

    /// A 20 m × 10 m map at 0.1 m, all wall but for
    /// - the corridor `x ∈ [0.5, 19.5]`, `y ∈ [0.5, 2.5]` (2 m wide);
    /// - the room `x ∈ [8, 11]`, `y ∈ [5, 8]`, joined to the corridor only by a slit one
    ///   cell wide that bends twice (up at x = 5, along y = 4, up at x = 9.5): a flood
    ///   fill walks in, a person (and the skeleton) cannot.
    fn map() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(200, 100, RES, [0.0, 0.0], OCCUPIED);
        let mut open = |x0: f64, y0: f64, x1: f64, y1: f64| {
            for y in 0..100 {
                for x in 0..200 {
                    let c = g.cell_center((x, y));
                    if c.x > x0 && c.x < x1 && c.y > y0 && c.y < y1 {
                        g.set((x, y), FREE);
                    }
                }
            }
        };
        open(0.5, 0.5, 19.5, 2.5);
        open(8.0, 5.0, 11.0, 8.0);
        open(5.0, 2.4, 5.1, 4.1);
        open(5.0, 4.0, 9.6, 4.1);
        open(9.5, 4.0, 9.6, 5.1);
        g
    }

    struct Fixture {
        grid: OccupancyGrid,
        clearance: ClearanceMap,
        graph: PathGraph,
        planner: Planner,
    }

    impl Fixture {
        fn new(grid: OccupancyGrid) -> Fixture {
            let (clearance, graph) = path_graph(&grid, &SkeletonConfig::default());
            let planner =
                Planner::with_config(&grid, &graph, Some(&clearance), PlannerConfig::default());
            Fixture {
                grid,
                clearance,
                graph,
                planner,
            }
        }

        fn site(&self) -> Site<'_> {
            Site::new(&self.grid, &self.clearance, &self.graph, &self.planner)
        }
    }

    fn file(entries: Vec<Entry>) -> DestinationsFile {
        DestinationsFile {
            label: "test.yaml".into(),
            entries,
        }
    }

    fn at(name: &str, x: f64, y: f64) -> Entry {
        Entry::new(name, Category::Room, Point2::new(x, y))
    }

    fn p(x: f64, y: f64) -> Point2<f64> {
        Point2::new(x, y)
    }

    #[test]
    fn the_fixture_has_a_room_a_flood_fill_reaches_and_the_planner_does_not() {
        let f = Fixture::new(map());
        let (a, b) = (
            f.grid.cell_at(p(2.0, 1.5)).unwrap(),
            f.grid.cell_at(p(9.5, 6.5)).unwrap(),
        );
        assert!(grid_shortest_path_length(&f.grid, a, b).is_some());
        assert!(f.planner.plan(p(2.0, 1.5), p(9.5, 6.5)).is_err());
        assert!(f.graph.component_count >= 2, "the room has its own graph");
        // The reference lies in the corridor, not in the room.
        let r = f.site().reference().unwrap();
        assert!(r.y < 2.5, "{r:?}");
    }

    #[test]
    fn a_door_in_the_wall_snaps_to_a_roomy_point_in_front_of_it() {
        let f = Fixture::new(map());
        let site = f.site();
        // 0.2 m into the wall above the corridor.
        let r = file(vec![at("Room 1", 14.0, 2.7)])
            .resolve(&site, &SnapConfig::default())
            .unwrap();
        assert_eq!(r.warnings, vec![], "0.45 m is not far");
        let d = &r.destinations[0];
        assert_eq!(d.id, "room-1");
        assert_eq!(d.position, p(14.0, 2.7));
        let a = d.approach.unwrap();
        // The nearest cell centre with 0.25 m clearance: 0.3 m below the wall (of the
        // two at the same distance, the first in row order).
        assert!((a - p(13.95, 2.25)).norm() < 1e-9, "{a:?}");
        assert!(f.clearance.at_point(a) >= 0.25);
        let route = f.planner.plan(p(1.0, 1.5), d.goal()).unwrap();
        assert_eq!(route.goal(), Some(a));
    }

    #[test]
    fn a_free_reachable_position_is_its_own_approach() {
        let f = Fixture::new(map());
        let r = file(vec![at("Desk", 6.0, 1.3)])
            .resolve(&f.site(), &SnapConfig::default())
            .unwrap();
        assert_eq!(r.destinations[0].approach, Some(p(6.0, 1.3)));
        assert!(r.warnings.is_empty());
    }

    #[test]
    fn a_place_the_planner_cannot_route_to_is_an_error_even_when_a_flood_fill_can() {
        let f = Fixture::new(map());
        let e = file(vec![at("Store", 9.5, 6.5), at("Ok", 3.0, 1.5)])
            .resolve(&f.site(), &SnapConfig::default())
            .unwrap_err();
        assert_eq!(e.issues.len(), 1, "{e}");
        let issue = &e.issues[0];
        assert_eq!(issue.entry.as_ref().unwrap().index, 0);
        let Problem::Unreachable {
            what,
            at,
            radius_m,
            reason,
        } = &issue.problem
        else {
            panic!("{e}");
        };
        assert_eq!((*what, *at, *radius_m), ("position", p(9.5, 6.5), 2.0));
        assert!(
            reason.contains("is not connected to the main part of the path graph"),
            "{reason}"
        );
        assert_eq!(
            e.to_string(),
            "1 problem in the destinations file test.yaml:\n  - entry 1 (\"Store\", id \
             `store`): no point within 2 m of its position (9.50, 6.50) can be reached by the \
             planner: the nearest free point, 0.00 m away at (9.50, 6.50), is not connected \
             to the main part of the path graph; no other free point within 2 m can be routed \
             to either"
        );
    }

    #[test]
    fn a_position_deep_in_a_wall_is_an_error_naming_the_entry() {
        let f = Fixture::new(map());
        let mut bad = at("Vault", 15.0, 5.5);
        bad.id = Some("vault".into());
        let e = file(vec![at("Ok", 3.0, 1.5), bad])
            .resolve(&f.site(), &SnapConfig::default())
            .unwrap_err();
        assert_eq!(e.issues.len(), 1, "{e}");
        assert_eq!(e.issues[0].entry.as_ref().unwrap().index, 1);
        assert!(
            e.to_string().contains(
                "entry 2 (\"Vault\", id `vault`): no point within 2 m of its position (15.00, \
                 5.50) can be reached by the planner: there is no free cell within 2 m"
            ),
            "{e}"
        );
        // Outside the map and far from it.
        let e = file(vec![at("Moon", 30.0, 1.5)])
            .resolve(&f.site(), &SnapConfig::default())
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("it is outside the map and there is no free cell within 2 m"),
            "{e}"
        );
    }

    #[test]
    fn a_position_just_outside_the_map_snaps_with_a_warning() {
        let mut grid = map();
        // Open the corridor's west end to the edge of the map.
        for y in 6..25 {
            for x in 0..6 {
                grid.set((x, y), FREE);
            }
        }
        let f = Fixture::new(grid);
        let r = file(vec![at("Exit", -0.3, 1.5)])
            .resolve(&f.site(), &SnapConfig::default())
            .unwrap();
        let kinds: Vec<&WarningKind> = r.warnings.iter().map(|w| &w.kind).collect();
        assert!(
            matches!(kinds[..], [WarningKind::PositionOutsideMap { .. }]),
            "{kinds:?}"
        );
        let a = r.destinations[0].approach.unwrap();
        assert!(f.grid.cell_at(a).is_some() && a.x < 0.5, "{a:?}");
    }

    #[test]
    fn a_given_approach_is_kept_when_reachable_and_moved_when_not() {
        let f = Fixture::new(map());
        let site = f.site();
        let mut kept = at("Kept", 14.0, 2.7);
        kept.approach = Some(p(14.0, 1.9));
        let mut moved = at("Moved", 16.0, 2.7);
        moved.approach = Some(p(16.0, 2.6)); // in the wall
        let mut tight = at("Tight", 18.0, 2.7);
        tight.approach = Some(p(18.0, 2.42)); // free, 0.1 m from the wall
        let r = file(vec![kept, moved, tight])
            .resolve(&site, &SnapConfig::default())
            .unwrap();
        assert_eq!(r.destinations[0].approach, Some(p(14.0, 1.9)));
        let a = r.destinations[1].approach.unwrap();
        assert!((a - p(15.95, 2.25)).norm() < 1e-9, "{a:?}");
        assert_eq!(r.destinations[2].approach, Some(p(18.0, 2.42)));
        let w: Vec<(usize, &WarningKind)> = r
            .warnings
            .iter()
            .map(|w| (w.entry.as_ref().unwrap().index, &w.kind))
            .collect();
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(
            matches!(w[0], (1, WarningKind::ApproachMoved { given, reason, .. })
                if *given == p(16.0, 2.6) && reason == "is not in free space"),
            "{w:?}"
        );
        assert!(
            matches!(w[1], (2, WarningKind::TightApproach { clearance_m, wanted_m, .. })
                if *clearance_m < 0.25 && *wanted_m == 0.25),
            "{w:?}"
        );
        // A given approach the planner cannot reach (in the room) moves near the position.
        let mut room = at("Near the room", 9.5, 4.7);
        room.approach = Some(p(9.5, 6.5));
        let r = file(vec![room]).resolve(&site, &SnapConfig::default());
        let e = r.unwrap_err();
        assert!(
            e.to_string()
                .contains("nor is any point within 2 m of its position (9.50, 4.70)"),
            "{e}"
        );
        let mut room = at("Near the corridor", 12.0, 3.0);
        room.approach = Some(p(10.0, 6.5));
        let r = file(vec![room])
            .resolve(&site, &SnapConfig::default())
            .unwrap();
        let a = r.destinations[0].approach.unwrap();
        assert!(a.y < 2.5, "{a:?}");
        assert!(
            matches!(&r.warnings[0].kind, WarningKind::ApproachMoved { reason, .. }
                if reason.contains("cannot be routed to: it is not connected")),
            "{:?}",
            r.warnings
        );
        assert_eq!(r.warnings.len(), 1, "{:?}", r.warnings);
        // A reachable approach far from its position is kept, with a warning.
        let mut far = at("Far", 14.0, 2.7);
        far.approach = Some(p(10.0, 1.5));
        let r = file(vec![far])
            .resolve(&site, &SnapConfig::default())
            .unwrap();
        assert_eq!(r.destinations[0].approach, Some(p(10.0, 1.5)));
        assert!(
            matches!(&r.warnings[..], [Warning { kind: WarningKind::ApproachFar { distance_m, .. }, .. }]
                if (*distance_m - 4.176).abs() < 1e-3),
            "{:?}",
            r.warnings
        );
    }

    #[test]
    fn a_far_snap_is_a_warning() {
        let f = Fixture::new(map());
        // 1.3 m into the wall above the corridor: the nearest roomy point is 1.55 m away.
        let r = file(vec![at("Deep door", 12.0, 3.8)])
            .resolve(&f.site(), &SnapConfig::default())
            .unwrap();
        assert!(
            matches!(&r.warnings[..], [Warning { kind: WarningKind::FarSnap { distance_m, .. }, .. }]
                if (*distance_m - 1.55).abs() < 0.06),
            "{:?}",
            r.warnings
        );
    }

    #[test]
    fn without_a_path_graph_nothing_is_reachable() {
        let grid = map();
        let clearance = crate::edt::clearance_map(&grid);
        let graph = PathGraph::default();
        let planner = Planner::new(&grid, &graph);
        let site = Site::new(&grid, &clearance, &graph, &planner);
        assert_eq!(site.reference(), None);
        let e = file(vec![at("A", 3.0, 1.5)])
            .resolve(&site, &SnapConfig::default())
            .unwrap_err();
        assert_eq!(e.issues[0].problem, Problem::NoPathGraph);
        assert_eq!(e.issues[0].entry, None);
        // An empty file needs no graph.
        let r = file(vec![]).resolve(&site, &SnapConfig::default()).unwrap();
        assert!(r.destinations.is_empty());
        assert!(matches!(r.warnings[0].kind, WarningKind::NoDestinations));
    }

    #[test]
    fn resolve_text_reports_file_and_map_problems_together() {
        let f = Fixture::new(map());
        let text = "\
destinations:
  - {name: Store, category: other, position: [9.5, 6.5]}
  - {name: Lab, category: lab, position: [3, 1.5]}
  - {name: Office, category: office, position: [4, 1.5], aliases: [office, store]}
  - {name: Desk, category: office, position: [6, 1.3]}
";
        let e = resolve_text(text, "site.yaml", &f.site(), &SnapConfig::default()).unwrap_err();
        let found: Vec<(usize, &Problem)> = e
            .issues
            .iter()
            .map(|i| (i.entry.as_ref().unwrap().index + 1, &i.problem))
            .collect();
        assert!(
            matches!(
                found[..],
                [
                    (1, Problem::Unreachable { .. }),
                    (2, Problem::UnknownCategory { .. }),
                    (
                        3,
                        Problem::AliasCollides {
                            other_field: Field::Name,
                            ..
                        }
                    ),
                ]
            ),
            "{e}"
        );
        // Without the problems, the same text resolves, warnings included.
        let text = "\
destinations:
  - {name: Office, category: office, position: [4, 1.5], aliases: [office]}
  - {name: Desk, category: office, position: [6, 1.3]}
";
        let r = resolve_text(text, "site.yaml", &f.site(), &SnapConfig::default()).unwrap();
        assert_eq!(r.destinations.len(), 2);
        assert!(
            matches!(
                &r.warnings[..],
                [Warning {
                    kind: WarningKind::AliasIsOwnName { .. },
                    ..
                }]
            ),
            "{:?}",
            r.warnings
        );
        for d in &r.destinations {
            assert!(f.planner.plan(p(18.0, 1.5), d.goal()).is_ok(), "{}", d.id);
        }
    }

    #[test]
    fn snap_config_reads_from_toml_like_data_and_rejects_unknown_keys() {
        let c: SnapConfig = serde_json::from_str(r#"{"max_snap_m": 3.0}"#).unwrap();
        assert_eq!(c.max_snap_m, 3.0);
        assert_eq!(c.min_clearance_m, SnapConfig::default().min_clearance_m);
        assert!(serde_json::from_str::<SnapConfig>(r#"{"max_snap": 3.0}"#).is_err());
    }
}
