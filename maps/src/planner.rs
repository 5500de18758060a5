//! The planner: walking routes on the path graph.
//!
//! A [`Planner`] is built once per map from the occupancy grid and the path graph (the
//! Voronoi skeleton of [`crate::skeleton`]). It validates every edge polyline against the
//! grid, indexes the polylines in a uniform bucket grid and keeps the adjacency. A query
//! ([`Planner::plan`]) then
//!
//! 1. checks both ends: outside the grid is [`PlanError::OutsideMap`]; a point in an
//!    obstacle or unknown space moves to the nearest free cell centre within
//!    [`PlannerConfig::free_search_radius_m`] (a wearer standing against a wall), else
//!    [`PlanError::NotFree`];
//! 2. returns the straight line when it is free and clear (see *clearance* below);
//! 3. snaps each end to the nearest point of an edge polyline (not just a node: the edge
//!    is split virtually there) that can be reached in a straight free line, searching
//!    candidates by increasing distance (bucket index) up to
//!    [`PlannerConfig::snap_radius_m`], else [`PlanError::NoGraphNearby`]. Up to three
//!    more snap points on other edges, at most 2 m farther and with a clear leg, are kept
//!    too, so that a route does not walk past its goal to a graph point behind it;
//! 4. runs A* (Euclidean heuristic) from the start over one of its snap points, the graph
//!    and one of the goal's snap points to the goal (the snap legs count); start and goal
//!    on the same edge may also go directly along it. Ends in different connected parts
//!    give [`PlanError::Unreachable`]. The cost of an edge is its length, times
//!    `1 + narrow_penalty` when its minimum clearance is below
//!    [`PlannerConfig::narrow_clearance_m`] (a mild preference for wide corridors);
//! 5. simplifies the dense path (start, snap point, edge polylines, snap point, goal):
//!    string pulling, from the start forwards and from the goal backwards (the shorter
//!    result wins), replaces runs of waypoints by straight clear segments; waypoints with
//!    a turn below [`PlannerConfig::min_turn_rad`] (or a leg shorter than
//!    [`PlannerConfig::min_leg_m`]) are merged; corner tightening pulls each turn towards
//!    the inner side of its corner;
//! 6. repeats 4–5 for [`PlannerConfig::alternatives`] more graph paths, found by
//!    multiplying the cost of the edges already used by
//!    [`PlannerConfig::alternative_penalty`], and keeps the shortest simplified route:
//!    the shortest graph path is not always the shortest walk once straightened (in a wide
//!    room the skeleton runs far from the corner a walker cuts);
//! 7. refines the winner with further rounds of step 5 on its legs, subdivided, so that
//!    turn points can leave the skeleton ([`PlannerConfig::simplify_rounds`]).
//!
//! **Clearance.** A shortcut segment must cross only free cells (as
//! [`OccupancyGrid::line_is_free`]) and keep, at every cell, a clearance of at least
//! `min(shortcut_clearance_m, max(c_path, c_ends))`, where `c_path` is the smallest
//! clearance of the waypoints it replaces (a shortcut is never tighter than the path it
//! replaces) and `c_ends` = `min(c_a + s·d_a, c_b + s·d_b)` lets a segment start or end near
//! a wall (where the wearer stands) as long as it leaves it with slope `s` =
//! [`PlannerConfig::leave_wall_slope`]; half a cell of tolerance absorbs discretisation.
//! A shortcut never has to be clearer than the path it replaces *near each of its cells*:
//! the requirement is capped by the clearance of the nearest cell that path walks through
//! (less one cell), so a shortcut along the same corridor centre is always accepted, even
//! where the corridor is narrower than `2 · shortcut_clearance_m` and the slope term would
//! ask for more than the corridor has. Later rounds (step 7) still compare with the cells of
//! the graph path, so the tolerances do not add up.
//!
//! **Guarantee.** Every segment of a returned route crosses only free cells, walked in the
//! direction of the route (the cell walk of a segment through an exact cell corner depends
//! on its direction): edges are checked both ways when the planner is built and walked only
//! in directions that passed (an edge passing neither way is dropped, see
//! [`Planner::rejected_edges`]), snap legs are checked in their walking direction when
//! snapping, and every shortcut is checked before it replaces anything.
//!
//! The walking distance between two points (for "nearest restroom") is
//! [`Planner::route_length`], the length of the planned route.
//!
//! [`grid_shortest_path_length`] is an independent 8-connected grid A*, the reference the
//! path-quality tests compare routes with.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};

use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};

use crate::edt::ClearanceMap;
use crate::graph::PathGraph;
use crate::grid::{Cell, OccupancyGrid};
use crate::route::{Endpoint, PlanError, Route, SideClearance};

/// An alternative graph path longer than this times the best straightened route so far
/// is skipped without straightening.
const ALTERNATIVE_SKIP_RATIO: f64 = 1.2;

/// Side of a bucket of the spatial index, metres.
const BUCKET_M: f64 = 1.0;
/// Longest piece of polyline indexed as one snap candidate, metres.
const PIECE_M: f64 = 0.25;
/// Most snap points per end of a route (on distinct edges).
const MAX_SNAPS: usize = 4;
/// Snap points other than the nearest are at most this much farther, metres.
const SNAP_SLACK_M: f64 = 2.0;

/// A route's side clearance is sampled this often along it, metres.
const SIDE_STEP_M: f64 = 0.5;
/// A route's side clearance looks this far across, metres.
const SIDE_LOOKOUT_M: f64 = 3.0;

/// Tuning of the [`Planner`]. Distances in metres, angles in radians.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Farthest distance from an end to its snap point on the path graph.
    pub snap_radius_m: f64,
    /// An end in an obstacle moves to the nearest free cell within this distance.
    pub free_search_radius_m: f64,
    /// Waypoints where the route turns by less than this are merged away.
    #[serde(rename = "min_turn_deg", with = "crate::angle::degrees")]
    pub min_turn_rad: f64,
    /// Waypoints with a leg shorter than this on either side are merged away.
    pub min_leg_m: f64,
    /// Clearance a shortcut keeps from obstacles (unless the path it replaces is tighter).
    pub shortcut_clearance_m: f64,
    /// Near its ends a shortcut may be closer to obstacles, as long as its clearance grows
    /// at least this fast (metres per metre) away from the end.
    pub leave_wall_slope: f64,
    /// Edges whose minimum clearance is below this cost more.
    pub narrow_clearance_m: f64,
    /// Extra cost of a narrow edge, as a fraction of its length.
    pub narrow_penalty: f64,
    /// Alternative graph paths tried besides the shortest (see [`Planner::plan`]).
    pub alternatives: usize,
    /// Cost factor applied to the edges of each path found, to find the next alternative.
    pub alternative_penalty: f64,
    /// Most rounds of simplification; each round after the first runs on the previous
    /// result with its legs subdivided, so turn points can move off the skeleton.
    pub simplify_rounds: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            snap_radius_m: 10.0,
            free_search_radius_m: 0.5,
            min_turn_rad: 10f64.to_radians(),
            min_leg_m: 0.1,
            shortcut_clearance_m: 0.6,
            leave_wall_slope: 0.5,
            narrow_clearance_m: 0.3,
            narrow_penalty: 0.25,
            alternatives: 1,
            alternative_penalty: 1.5,
            simplify_rounds: 2,
        }
    }
}

/// One usable edge of the graph, as the planner keeps it.
#[derive(Clone, Debug)]
struct Edge {
    from: usize,
    to: usize,
    /// Polyline from `from` to `to`; starts and ends exactly at the node positions.
    polyline: Vec<Point2<f64>>,
    /// Length of the polyline, metres.
    length_m: f64,
    /// Cost per metre (1, or more for narrow edges).
    cost_factor: f64,
    /// Every segment is free walked from `from` to `to`.
    forward_ok: bool,
    /// Every segment is free walked from `to` to `from`.
    backward_ok: bool,
}

impl Edge {
    /// True when the edge may be walked in this direction.
    fn walkable(&self, forward: bool) -> bool {
        if forward {
            self.forward_ok
        } else {
            self.backward_ok
        }
    }
}

/// A short piece of an edge polyline: one snap candidate.
#[derive(Clone, Copy, Debug)]
struct Piece {
    a: Point2<f64>,
    b: Point2<f64>,
    edge: u32,
    /// Segment of the polyline the piece lies on (`polyline[seg] → polyline[seg + 1]`).
    seg: u32,
    /// Arc length along the edge at `a`.
    s0_m: f64,
}

impl Piece {
    /// The point of the piece nearest to `q`.
    fn project(&self, q: Point2<f64>) -> Point2<f64> {
        let d = self.b - self.a;
        let l2 = d.norm_squared();
        if l2 <= 0.0 {
            return self.a;
        }
        let t = ((q - self.a).dot(&d) / l2).clamp(0.0, 1.0);
        self.a + d * t
    }
}

/// A uniform bucket grid over the pieces (compressed rows: `start[b]..start[b + 1]`).
#[derive(Clone, Debug)]
struct BucketIndex {
    min: Point2<f64>,
    nx: usize,
    ny: usize,
    start: Vec<u32>,
    items: Vec<u32>,
}

impl BucketIndex {
    fn build(pieces: &[Piece]) -> Self {
        let mut min = Point2::new(f64::INFINITY, f64::INFINITY);
        let mut max = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in pieces {
            for q in [p.a, p.b] {
                min = Point2::new(min.x.min(q.x), min.y.min(q.y));
                max = Point2::new(max.x.max(q.x), max.y.max(q.y));
            }
        }
        if pieces.is_empty() {
            return Self {
                min: Point2::origin(),
                nx: 0,
                ny: 0,
                start: vec![0],
                items: Vec::new(),
            };
        }
        let nx = ((max.x - min.x) / BUCKET_M).floor() as usize + 1;
        let ny = ((max.y - min.y) / BUCKET_M).floor() as usize + 1;
        let mut index = Self {
            min,
            nx,
            ny,
            start: vec![0; nx * ny + 1],
            items: Vec::new(),
        };
        // Two passes: count, then fill.
        let mut counts = vec![0u32; nx * ny];
        for p in pieces {
            index.for_buckets_of(p, |b| counts[b] += 1);
        }
        let mut acc = 0u32;
        for (b, &c) in counts.iter().enumerate() {
            index.start[b] = acc;
            acc += c;
        }
        index.start[nx * ny] = acc;
        index.items = vec![0; acc as usize];
        let mut fill: Vec<u32> = index.start[..nx * ny].to_vec();
        for (i, p) in pieces.iter().enumerate() {
            let mut slots = Vec::with_capacity(4);
            index.for_buckets_of(p, |b| slots.push(b));
            for b in slots {
                index.items[fill[b] as usize] = i as u32;
                fill[b] += 1;
            }
        }
        index
    }

    /// Bucket coordinates of a point (may lie outside the index).
    fn bucket_of(&self, p: Point2<f64>) -> (i64, i64) {
        (
            ((p.x - self.min.x) / BUCKET_M).floor() as i64,
            ((p.y - self.min.y) / BUCKET_M).floor() as i64,
        )
    }

    /// Calls `f` with every bucket the bounding box of the piece overlaps.
    fn for_buckets_of(&self, p: &Piece, mut f: impl FnMut(usize)) {
        let (ax, ay) = self.bucket_of(p.a);
        let (bx, by) = self.bucket_of(p.b);
        let clamp_x = |v: i64| v.clamp(0, self.nx as i64 - 1) as usize;
        let clamp_y = |v: i64| v.clamp(0, self.ny as i64 - 1) as usize;
        for y in clamp_y(ay.min(by))..=clamp_y(ay.max(by)) {
            for x in clamp_x(ax.min(bx))..=clamp_x(ax.max(bx)) {
                f(y * self.nx + x);
            }
        }
    }

    /// The pieces in a bucket (none outside the index).
    fn bucket(&self, x: i64, y: i64) -> &[u32] {
        if x < 0 || y < 0 || x >= self.nx as i64 || y >= self.ny as i64 {
            return &[];
        }
        let b = y as usize * self.nx + x as usize;
        &self.items[self.start[b] as usize..self.start[b + 1] as usize]
    }
}

/// A waypoint during simplification.
#[derive(Clone, Copy, Debug)]
struct Waypoint {
    p: Point2<f64>,
    /// Clearance at `p`, metres.
    clear: f64,
    /// Clearance of the dense point it started as, metres.
    base_clear: f64,
    /// Index of the dense point it started as.
    idx: usize,
    /// True once moved away from its dense point by corner tightening.
    moved: bool,
}

/// The cells a path being simplified passes through, in walking order, with their
/// clearance: what a shortcut is compared with (see *clearance* in the module docs).
#[derive(Clone, Debug, Default)]
struct Profile {
    /// Cell and its clearance (metres), consecutive duplicates removed.
    cells: Vec<(Cell, f64)>,
    /// For every point of the path, the index in `cells` of the cell holding it.
    anchor: Vec<usize>,
}

impl Profile {
    /// This profile with anchors for another path that runs along it (the same ends): the
    /// nearest cell of every point, searched forwards.
    fn anchored(&self, grid: &OccupancyGrid, path: &[Point2<f64>]) -> Profile {
        let mut anchor = Vec::with_capacity(path.len());
        let mut cursor = 0;
        for (k, &p) in path.iter().enumerate() {
            if k + 1 == path.len() {
                cursor = self.cells.len().saturating_sub(1);
            } else if k > 0
                && !self.cells.is_empty()
                && let Some(c) = grid.cell_at(p)
            {
                cursor = nearest_cell(&self.cells, cursor, c);
            }
            anchor.push(cursor);
        }
        Profile {
            cells: self.cells.clone(),
            anchor,
        }
    }

    /// The cells of the part of the path from point `i` to point `j` (`i ≤ j`).
    fn between(&self, i: usize, j: usize) -> &[(Cell, f64)] {
        let (lo, hi) = (self.anchor[i], self.anchor[j]);
        self.cells.get(lo..=hi).unwrap_or(&[])
    }
}

/// Where an end of the route joins the graph: a point on an edge polyline.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Snap {
    edge: usize,
    /// The point lies on `polyline[seg] → polyline[seg + 1]`.
    seg: usize,
    point: Point2<f64>,
    /// Arc length along the edge from its `from` node.
    s_m: f64,
}

/// How the search reached a node.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Via {
    /// Not reached (or the start).
    None,
    /// Along graph edge `.0`, from its `from` node when `.1`.
    Edge(usize, bool),
    /// From the start over start snap `.0` and along its edge, to the `to` node when `.1`,
    /// else to `from`.
    StartArc(usize, bool),
    /// Along the edge of goal snap `.0` from its `to` node when `.1` (else from `from`),
    /// then to the goal.
    GoalArc(usize, bool),
    /// From the start over start snap `.0` along the shared edge to goal snap `.1`, then
    /// to the goal.
    Direct(usize, usize),
}

/// A heap entry ordered so that `BinaryHeap` pops the smallest `key` first, and among
/// equal keys the largest `tie` (deeper nodes first, which speeds up grid A*).
#[derive(Clone, Copy, Debug, PartialEq)]
struct MinKey {
    key: f64,
    tie: f64,
    item: usize,
}

impl Eq for MinKey {}

impl Ord for MinKey {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .key
            .total_cmp(&self.key)
            .then_with(|| self.tie.total_cmp(&other.tie))
            .then_with(|| other.item.cmp(&self.item))
    }
}

impl PartialOrd for MinKey {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Plans walking routes on one map. Build it once per map; [`Planner::plan`] takes
/// `&self`, so one planner can serve several threads.
#[derive(Clone, Debug)]
pub struct Planner {
    grid: OccupancyGrid,
    /// Clearance of every cell, metres (0 for cells that are not free).
    clearance_m: Vec<f32>,
    config: PlannerConfig,
    nodes: Vec<Point2<f64>>,
    edges: Vec<Edge>,
    /// For every node, `(edge, other node)`.
    adjacency: Vec<Vec<(usize, usize)>>,
    /// Connected component of every node, over the usable edges.
    component: Vec<usize>,
    pieces: Vec<Piece>,
    index: BucketIndex,
    rejected_edges: usize,
}

impl Planner {
    /// A planner with the default [`PlannerConfig`]; the clearance map is computed here
    /// ([`crate::edt::clearance_map`]). Use [`Planner::with_config`] to pass the one you
    /// already have.
    pub fn new(grid: &OccupancyGrid, graph: &PathGraph) -> Planner {
        Self::with_config(grid, graph, None, PlannerConfig::default())
    }

    /// A planner with an explicit configuration and, optionally, the clearance map of the
    /// grid (as returned by [`crate::skeleton::path_graph`]). A clearance map of another
    /// size than the grid is ignored (and the clearance computed instead).
    pub fn with_config(
        grid: &OccupancyGrid,
        graph: &PathGraph,
        clearance: Option<&ClearanceMap>,
        config: PlannerConfig,
    ) -> Planner {
        let computed;
        let dist_m: &[f32] = match clearance {
            Some(c) if c.width == grid.width && c.height == grid.height => &c.dist_m,
            other => {
                if other.is_some() {
                    tracing::warn!("clearance map size differs from the grid; computing clearance");
                }
                computed = crate::edt::clearance_map(grid).dist_m;
                &computed
            }
        };
        // Positive exactly on free cells: segment checks read only this array.
        let clearance_m: Vec<f32> = grid
            .data
            .iter()
            .zip(dist_m)
            .map(|(&v, &d)| {
                if crate::grid::is_free_value(v) && d > 0.0 {
                    d
                } else {
                    0.0
                }
            })
            .collect();
        let nodes: Vec<Point2<f64>> = graph.nodes.iter().map(|n| n.position).collect();
        let mut edges = Vec::with_capacity(graph.edges.len());
        let mut rejected_edges = 0;
        for e in &graph.edges {
            if e.from >= nodes.len() || e.to >= nodes.len() {
                rejected_edges += 1;
                continue;
            }
            let mut polyline = Vec::with_capacity(e.polyline.len() + 2);
            polyline.push(nodes[e.from]);
            for &p in &e.polyline {
                if polyline
                    .last()
                    .is_none_or(|&q: &Point2<f64>| (p - q).norm() > 1e-9)
                {
                    polyline.push(p);
                }
            }
            if polyline
                .last()
                .is_some_and(|&q| (nodes[e.to] - q).norm() > 1e-9)
            {
                polyline.push(nodes[e.to]);
            } else if let Some(last) = polyline.last_mut() {
                *last = nodes[e.to];
            }
            if polyline.len() < 2 && e.from == e.to {
                // A degenerate self-loop: nothing to walk.
                continue;
            }
            if polyline.len() < 2 {
                polyline.push(nodes[e.to]);
            }
            // The cell walk of a segment depends on its direction where it passes exactly
            // through a cell corner (diagonal steps of a skeleton), so check both.
            let forward_ok = polyline.windows(2).all(|w| grid.line_is_free(w[0], w[1]));
            let backward_ok = polyline.windows(2).all(|w| grid.line_is_free(w[1], w[0]));
            if !forward_ok && !backward_ok {
                rejected_edges += 1;
                continue;
            }
            let length_m = crate::graph::polyline_length(&polyline);
            let cost_factor = if e.min_clearance_m < config.narrow_clearance_m {
                1.0 + config.narrow_penalty.max(0.0)
            } else {
                1.0
            };
            edges.push(Edge {
                from: e.from,
                to: e.to,
                polyline,
                length_m,
                cost_factor,
                forward_ok,
                backward_ok,
            });
        }
        if rejected_edges > 0 {
            tracing::warn!(
                rejected_edges,
                "path graph edges cross non-free cells and are not used for planning"
            );
        }
        let mut adjacency = vec![Vec::new(); nodes.len()];
        let mut uf = UnionFind::new(nodes.len());
        for (i, e) in edges.iter().enumerate() {
            adjacency[e.from].push((i, e.to));
            if e.to != e.from {
                adjacency[e.to].push((i, e.from));
            }
            uf.union(e.from, e.to);
        }
        let component = (0..nodes.len()).map(|i| uf.find(i)).collect();
        let mut pieces = Vec::new();
        for (ei, e) in edges.iter().enumerate() {
            let mut s_m = 0.0;
            for (k, w) in e.polyline.windows(2).enumerate() {
                let d = w[1] - w[0];
                let l = d.norm();
                let m = ((l / PIECE_M).ceil() as usize).max(1);
                for j in 0..m {
                    let t0 = j as f64 / m as f64;
                    let t1 = (j + 1) as f64 / m as f64;
                    pieces.push(Piece {
                        a: w[0] + d * t0,
                        b: if j + 1 == m { w[1] } else { w[0] + d * t1 },
                        edge: ei as u32,
                        seg: k as u32,
                        s0_m: s_m + l * t0,
                    });
                }
                s_m += l;
            }
        }
        let index = BucketIndex::build(&pieces);
        Planner {
            grid: grid.clone(),
            clearance_m,
            config,
            nodes,
            edges,
            adjacency,
            component,
            pieces,
            index,
            rejected_edges,
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Number of graph edges not used because their polyline crosses a cell that is not
    /// free (or names a node that does not exist). Zero for a sound skeleton.
    pub fn rejected_edges(&self) -> usize {
        self.rejected_edges
    }

    /// Plans a walking route from `start` to `goal` (world coordinates, metres).
    ///
    /// The first waypoint is `start`, or the nearest free cell centre when `start` lies in
    /// an obstacle; likewise the last is `goal`. Consecutive waypoints are joined by
    /// straight segments over free cells. See the module docs for the steps and errors.
    pub fn plan(&self, start: Point2<f64>, goal: Point2<f64>) -> Result<Route, PlanError> {
        let start = self.free_point(start, Endpoint::Start)?;
        let goal = self.free_point(goal, Endpoint::Goal)?;
        let (cs, cg) = (self.clearance_at(start), self.clearance_at(goal));
        if self.segment_clear(start, goal, cs, cg, f64::INFINITY, None) {
            return Ok(self.with_clearance(Route::through(vec![start, goal])));
        }
        if self.edges.is_empty() {
            return Err(PlanError::EmptyGraph);
        }
        let snap_s = self.snaps(start, Endpoint::Start)?;
        let snap_g = self.snaps(goal, Endpoint::Goal)?;
        // The shortest graph path is not always the shortest once straightened (a wide
        // room has its skeleton far from the corner a walker cuts), so a few alternatives
        // are found by the penalty method (edges of earlier paths cost more) and the
        // shortest straightened route wins.
        let mut penalty = vec![1.0; self.edges.len()];
        let mut used = Vec::new();
        let mut best: Option<(f64, Vec<Point2<f64>>, Profile)> = None;
        let straight_m = (goal - start).norm();
        for k in 0..=self.config.alternatives {
            used.clear();
            let dense = match self.search(start, goal, &snap_s, &snap_g, &penalty, &mut used) {
                Ok(d) => d,
                Err(e) if k == 0 => return Err(e),
                Err(_) => break,
            };
            // An alternative whose graph path is already much longer than the best
            // straightened route cannot win (straightening shortens a graph path by a
            // few percent, rarely a fifth), so it is not straightened at all.
            let raw_m = crate::graph::polyline_length(&dense);
            if best
                .as_ref()
                .is_some_and(|(b, ..)| raw_m > *b * ALTERNATIVE_SKIP_RATIO)
            {
                for &e in &used {
                    penalty[e] *= self.config.alternative_penalty.max(1.0);
                }
                continue;
            }
            // One round of simplification per alternative; more only for the winner.
            let profile = self.profile(&dense);
            let waypoints = self.simplify_round(&dense, &profile);
            let length_m = crate::graph::polyline_length(&waypoints);
            if best.as_ref().is_none_or(|(b, ..)| length_m < *b) {
                best = Some((length_m, waypoints, profile));
            }
            if used.is_empty() || best.as_ref().is_some_and(|(b, ..)| *b <= straight_m * 1.01) {
                break;
            }
            for &e in &used {
                penalty[e] *= self.config.alternative_penalty.max(1.0);
            }
        }
        let Some((_, waypoints, profile)) = best else {
            return Err(PlanError::Unreachable);
        };
        let waypoints = self.refine(waypoints, &profile);
        debug_assert!(
            waypoints
                .windows(2)
                .all(|w| self.grid.line_is_free(w[0], w[1]))
        );
        Ok(self.with_clearance(Route::through(waypoints)))
    }

    /// The route with the free space to each side sampled every [`SIDE_STEP_M`] along its
    /// segments (the shortest of five rays across the segment within half a step of the
    /// sample, each to the first cell that is not free, up to [`SIDE_LOOKOUT_M`]).
    fn with_clearance(&self, mut route: Route) -> Route {
        let ray = |from: Point2<f64>, dir: nalgebra::Vector2<f64>| {
            let step = 0.5 * self.grid.resolution;
            let mut d = 0.0;
            while d < SIDE_LOOKOUT_M {
                let q = from + dir * (d + step);
                if !self.grid.cell_at(q).is_some_and(|c| self.grid.is_free(c)) {
                    break;
                }
                d += step;
            }
            d
        };
        let mut sides = Vec::new();
        for (i, w) in route.waypoints.windows(2).enumerate() {
            let d = w[1] - w[0];
            let len = d.norm();
            if len <= 1e-9 {
                continue;
            }
            let u = d / len;
            let left = nalgebra::Vector2::new(-u.y, u.x);
            let n = (len / SIDE_STEP_M).ceil().max(1.0) as usize;
            for k in 0..=n {
                let along_m = len * k as f64 / n as f64;
                // The band of the route around the sample, not one ray: a pillar or a
                // speckle between two samples is still seen.
                let (mut left_m, mut right_m) = (f64::INFINITY, f64::INFINITY);
                for j in -2i32..=2 {
                    let at = (along_m + f64::from(j) * SIDE_STEP_M / 5.0).clamp(0.0, len);
                    let p = w[0] + u * at;
                    left_m = left_m.min(ray(p, left));
                    right_m = right_m.min(ray(p, -left));
                }
                sides.push(SideClearance {
                    segment: i,
                    along_m,
                    left_m,
                    right_m,
                });
            }
        }
        route.sides = sides;
        route
    }

    /// The walking distance from `start` to `goal`, metres: the length of the route
    /// [`Planner::plan`] returns. Use it to pick "the nearest restroom".
    pub fn route_length(&self, start: Point2<f64>, goal: Point2<f64>) -> Result<f64, PlanError> {
        self.plan(start, goal).map(|r| r.length_m)
    }

    /// The point itself when free; else the centre of the nearest free cell within
    /// `free_search_radius_m`.
    fn free_point(&self, p: Point2<f64>, which: Endpoint) -> Result<Point2<f64>, PlanError> {
        let Some(c) = self.grid.cell_at(p) else {
            return Err(PlanError::OutsideMap(which));
        };
        if self.grid.is_free(c) {
            return Ok(p);
        }
        let radius = self.config.free_search_radius_m.max(0.0);
        let r = (radius / self.grid.resolution).ceil() as i64 + 1;
        let mut best: Option<(f64, Point2<f64>)> = None;
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (c.0 as i64 + dx, c.1 as i64 + dy);
                if x < 0 || y < 0 {
                    continue;
                }
                let cell = (x as usize, y as usize);
                if !self.grid.is_free(cell) {
                    continue;
                }
                let q = self.grid.cell_center(cell);
                let d = (q - p).norm();
                if d <= radius && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, q));
                }
            }
        }
        best.map(|(_, q)| q).ok_or(PlanError::NotFree(which))
    }

    /// Clearance of the cell holding `p`, metres (0 outside or when not free).
    fn clearance_at(&self, p: Point2<f64>) -> f64 {
        self.grid
            .cell_at(p)
            .map_or(0.0, |c| f64::from(self.clearance_m[self.grid.index(c)]))
    }

    /// The nearest point of the graph reachable from `q` in a straight free line.
    #[cfg(test)]
    fn snap(&self, q: Point2<f64>, which: Endpoint) -> Result<Snap, PlanError> {
        self.snaps(q, which).map(|v| v[0])
    }

    /// Snap candidates of `q`, nearest first: the nearest graph point reachable in a
    /// straight free line, then the nearest such points of up to [`MAX_SNAPS`]` - 1` other
    /// edges, no more than [`SNAP_SLACK_M`] farther than the first. Never empty.
    fn snaps(&self, q: Point2<f64>, which: Endpoint) -> Result<Vec<Snap>, PlanError> {
        let mut found: Vec<Snap> = Vec::new();
        let mut radius = self.config.snap_radius_m.max(0.0);
        let rings = (radius / BUCKET_M).ceil() as i64;
        let (qx, qy) = self.index.bucket_of(q);
        let mut heap = BinaryHeap::new();
        let mut seen = HashSet::new();
        for r in 0..=rings {
            let mut visit = |x: i64, y: i64| {
                for &pid in self.index.bucket(x, y) {
                    if seen.insert(pid) {
                        let d = (self.pieces[pid as usize].project(q) - q).norm();
                        if d <= radius {
                            heap.push(MinKey {
                                key: d,
                                tie: 0.0,
                                item: pid as usize,
                            });
                        }
                    }
                }
            };
            if r == 0 {
                visit(qx, qy);
            } else {
                for x in qx - r..=qx + r {
                    visit(x, qy - r);
                    visit(x, qy + r);
                }
                for y in qy - r + 1..qy + r {
                    visit(qx - r, y);
                    visit(qx + r, y);
                }
            }
            // Every piece within `covered` of q is in rings 0..=r, so the candidates up
            // to there come out of the heap in their true order.
            let covered = if r == rings {
                radius
            } else {
                (r as f64 * BUCKET_M).min(radius)
            };
            while let Some(&MinKey { key, item, .. }) = heap.peek() {
                if key > covered {
                    break;
                }
                heap.pop();
                let edge = self.pieces[item].edge as usize;
                if found.iter().any(|f| f.edge == edge) {
                    continue;
                }
                if let Some(s) = self.try_snap(q, item, which, !found.is_empty()) {
                    if found.is_empty() {
                        radius = radius.min(key + SNAP_SLACK_M);
                    }
                    found.push(s);
                    if found.len() >= MAX_SNAPS {
                        return Ok(found);
                    }
                }
            }
            if !found.is_empty() && covered >= radius {
                break;
            }
        }
        if found.is_empty() {
            Err(PlanError::NoGraphNearby(which))
        } else {
            Ok(found)
        }
    }

    /// Snaps `q` to its projection `p` on a piece, if the legs are free in the direction
    /// they will be walked: `q → p` and `p →` both segment ends for the start, the
    /// reverse for the goal.
    ///
    /// With `clear`, the leg `q – p` must also pass [`Planner::segment_clear`] (used for the
    /// extra snap candidates, which must not add legs that graze walls).
    fn try_snap(&self, q: Point2<f64>, piece: usize, which: Endpoint, clear: bool) -> Option<Snap> {
        let pc = &self.pieces[piece];
        let p = pc.project(q);
        let e = &self.edges[pc.edge as usize];
        let k = pc.seg as usize;
        let free = |a: Point2<f64>, b: Point2<f64>| match which {
            Endpoint::Start => self.grid.line_is_free(a, b),
            Endpoint::Goal => self.grid.line_is_free(b, a),
        };
        let ok = free(q, p) && free(p, e.polyline[k]) && free(p, e.polyline[k + 1]);
        let ok = ok
            && (!clear || {
                let (cq, cp) = (self.clearance_at(q), self.clearance_at(p));
                match which {
                    Endpoint::Start => self.segment_clear(q, p, cq, cp, f64::INFINITY, None),
                    Endpoint::Goal => self.segment_clear(p, q, cp, cq, f64::INFINITY, None),
                }
            });
        ok.then(|| Snap {
            edge: pc.edge as usize,
            seg: k,
            point: p,
            s_m: pc.s0_m + (p - pc.a).norm(),
        })
    }

    /// A* from `start` to `goal` through the graph, entering it at one of the start snaps
    /// and leaving it at one of the goal snaps (the straight snap legs count in the cost);
    /// returns the dense waypoint list and pushes the graph edges walked whole to `used`.
    #[allow(clippy::too_many_arguments)]
    fn search(
        &self,
        start: Point2<f64>,
        goal: Point2<f64>,
        snaps_s: &[Snap],
        snaps_g: &[Snap],
        penalty: &[f64],
        used: &mut Vec<usize>,
    ) -> Result<Vec<Point2<f64>>, PlanError> {
        let comp = |s: &Snap| self.component[self.edges[s.edge].from];
        if !snaps_s
            .iter()
            .any(|a| snaps_g.iter().any(|b| comp(a) == comp(b)))
        {
            return Err(PlanError::Unreachable);
        }
        let n = self.nodes.len();
        let (s_node, g_node) = (n, n + 1);
        let pos = |u: usize| -> Point2<f64> {
            if u == s_node {
                start
            } else if u == g_node {
                goal
            } else {
                self.nodes[u]
            }
        };
        let h = |u: usize| (pos(u) - goal).norm();
        let leg = |s: &Snap, q: Point2<f64>| (s.point - q).norm();
        let mut dist = vec![f64::INFINITY; n + 2];
        let mut parent = vec![(usize::MAX, Via::None); n + 2];
        let mut closed = vec![false; n + 2];
        let mut heap = BinaryHeap::new();
        dist[s_node] = 0.0;
        heap.push(MinKey {
            key: h(s_node),
            tie: 0.0,
            item: s_node,
        });
        let mut arcs: Vec<(usize, f64, Via)> = Vec::new();
        while let Some(MinKey { item: u, .. }) = heap.pop() {
            if closed[u] {
                continue;
            }
            closed[u] = true;
            if u == g_node {
                break;
            }
            arcs.clear();
            if u == s_node {
                for (i, ss) in snaps_s.iter().enumerate() {
                    let es = &self.edges[ss.edge];
                    let (f, l0) = (es.cost_factor, leg(ss, start));
                    if es.walkable(false) {
                        arcs.push((es.from, l0 + ss.s_m * f, Via::StartArc(i, false)));
                    }
                    if es.walkable(true) {
                        let c = l0 + (es.length_m - ss.s_m).max(0.0) * f;
                        arcs.push((es.to, c, Via::StartArc(i, true)));
                    }
                    for (j, sg) in snaps_g.iter().enumerate() {
                        let direct_ok = ss.edge == sg.edge
                            && if ss.seg == sg.seg {
                                self.grid.line_is_free(ss.point, sg.point)
                            } else {
                                es.walkable(ss.s_m <= sg.s_m)
                            };
                        if direct_ok {
                            let c = l0 + (sg.s_m - ss.s_m).abs() * f + leg(sg, goal);
                            arcs.push((g_node, c, Via::Direct(i, j)));
                        }
                    }
                }
            } else {
                for &(ei, v) in &self.adjacency[u] {
                    let e = &self.edges[ei];
                    let forward = e.from == u;
                    if e.walkable(forward) {
                        let c = e.length_m * e.cost_factor * penalty[ei];
                        arcs.push((v, c, Via::Edge(ei, forward)));
                    }
                }
                for (j, sg) in snaps_g.iter().enumerate() {
                    let eg = &self.edges[sg.edge];
                    let (f, l1) = (eg.cost_factor, leg(sg, goal));
                    if u == eg.from && eg.walkable(true) {
                        arcs.push((g_node, sg.s_m * f + l1, Via::GoalArc(j, false)));
                    }
                    if u == eg.to && eg.walkable(false) {
                        let c = (eg.length_m - sg.s_m).max(0.0) * f + l1;
                        arcs.push((g_node, c, Via::GoalArc(j, true)));
                    }
                }
            }
            for &(v, c, via) in &arcs {
                if closed[v] {
                    continue;
                }
                let nd = dist[u] + c;
                if nd < dist[v] {
                    dist[v] = nd;
                    parent[v] = (u, via);
                    heap.push(MinKey {
                        key: nd + h(v),
                        tie: nd,
                        item: v,
                    });
                }
            }
        }
        if !closed[g_node] {
            return Err(PlanError::Unreachable);
        }
        let mut steps = Vec::new();
        let mut v = g_node;
        while v != s_node {
            let (u, via) = parent[v];
            if u == usize::MAX || steps.len() > n + 2 {
                return Err(PlanError::Unreachable);
            }
            steps.push(via);
            v = u;
        }
        steps.reverse();
        let mut dense = vec![start];
        for via in steps {
            match via {
                Via::None => {}
                Via::Edge(ei, forward) => {
                    used.push(ei);
                    let pl = &self.edges[ei].polyline;
                    if forward {
                        dense.extend_from_slice(&pl[1..]);
                    } else {
                        dense.extend(pl.iter().rev().skip(1));
                    }
                }
                Via::StartArc(i, to_end) => {
                    let ss = &snaps_s[i];
                    let pl = &self.edges[ss.edge].polyline;
                    dense.push(ss.point);
                    if to_end {
                        dense.extend_from_slice(&pl[ss.seg + 1..]);
                    } else {
                        dense.extend(pl[..=ss.seg].iter().rev());
                    }
                }
                Via::GoalArc(j, from_end) => {
                    let sg = &snaps_g[j];
                    let pl = &self.edges[sg.edge].polyline;
                    if from_end {
                        dense.extend(pl[sg.seg + 1..pl.len() - 1].iter().rev());
                    } else {
                        dense.extend_from_slice(&pl[1..=sg.seg]);
                    }
                    dense.push(sg.point);
                }
                Via::Direct(i, j) => {
                    let (ss, sg) = (&snaps_s[i], &snaps_g[j]);
                    let pl = &self.edges[ss.edge].polyline;
                    dense.push(ss.point);
                    if ss.s_m <= sg.s_m {
                        if ss.seg < sg.seg {
                            dense.extend_from_slice(&pl[ss.seg + 1..=sg.seg]);
                        }
                    } else if ss.seg > sg.seg {
                        dense.extend(pl[sg.seg + 1..=ss.seg].iter().rev());
                    }
                    dense.push(sg.point);
                }
            }
        }
        dense.push(goal);
        dense.dedup_by(|b, a| (*b - *a).norm() <= 1e-9);
        Ok(dense)
    }

    /// The rounds of simplification after the first (see the module docs), up to
    /// [`PlannerConfig::simplify_rounds`] in all: each runs again on the last result with
    /// every leg subdivided, so that turn points can also be chosen off the skeleton (on
    /// the legs of the last round); it stops when a round gains less than 0.5 %. Shortcuts
    /// are still compared with `graph_path`, the profile of the dense graph path (so that
    /// tolerances do not add up over rounds).
    fn refine(&self, first: Vec<Point2<f64>>, graph_path: &Profile) -> Vec<Point2<f64>> {
        let mut best = first;
        let mut best_m = crate::graph::polyline_length(&best);
        for _ in 1..self.config.simplify_rounds.max(1) {
            if best.len() <= 2 {
                break;
            }
            // Subdivide every leg of the last round. Sub-legs lie on checked legs; they are
            // walked again so that they count as original legs of the next round.
            let spacing = (4.0 * self.grid.resolution).max(0.2);
            let mut fine = vec![best[0]];
            for w in best.windows(2) {
                let d = w[1] - w[0];
                let m = ((d.norm() / spacing).ceil() as usize).clamp(1, 400);
                let mut prev = w[0];
                for k in 1..=m {
                    let q = if k == m {
                        w[1]
                    } else {
                        w[0] + d * (k as f64 / m as f64)
                    };
                    if !self.grid.line_is_free(prev, q) {
                        return best;
                    }
                    fine.push(q);
                    prev = q;
                }
            }
            let next = self.simplify_round(&fine, &graph_path.anchored(&self.grid, &fine));
            let next_m = crate::graph::polyline_length(&next);
            if next_m >= best_m - 1e-3 {
                break;
            }
            let converged = next_m > best_m * 0.995;
            best = next;
            best_m = next_m;
            if converged {
                break;
            }
        }
        best
    }

    /// One round of simplification: string pulling, merging, corner tightening, merging.
    /// Consecutive points of `dense` must be joined by free segments.
    fn simplify_round(&self, dense: &[Point2<f64>], profile: &Profile) -> Vec<Point2<f64>> {
        let n = dense.len();
        if n <= 2 || profile.anchor.len() != n {
            return dense.to_vec();
        }
        let clear: Vec<f64> = dense.iter().map(|&p| self.clearance_at(p)).collect();
        let ok = |i: usize, j: usize| {
            if j == i + 1 {
                return true; // an original leg, checked when it was made
            }
            let interior = clear[i + 1..j]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            let replaced = Some(profile.between(i, j));
            self.segment_clear(dense[i], dense[j], clear[i], clear[j], interior, replaced)
        };
        // String pulling, from the start forwards and from the goal backwards (visibility
        // along the path is not symmetric in the two directions); the shorter wins.
        let mut best: Option<(f64, Vec<Point2<f64>>)> = None;
        for forward in [true, false] {
            // Position `k` of the pull is dense index `at(k)`; segments are always
            // checked in walking order.
            let at = |k: usize| if forward { k } else { n - 1 - k };
            let visible = |a: usize, b: usize| {
                let (i, j) = (at(a), at(b));
                if i < j { ok(i, j) } else { ok(j, i) }
            };
            let mut keep = vec![0usize];
            let mut i = 0;
            while i < n - 1 {
                // Try the far end itself first (a path whose snap point lies beyond the
                // goal would otherwise overshoot it).
                if i + 1 < n - 1 && visible(i, n - 1) {
                    keep.push(n - 1);
                    break;
                }
                // The farthest point reachable by a clear segment, found by galloping
                // then bisection (each accepted segment is checked).
                let mut good = i + 1;
                let mut bad = None;
                let mut step = 2;
                while good < n - 1 {
                    let j = (i + step).min(n - 1);
                    if visible(i, j) {
                        good = j;
                        step *= 2;
                    } else {
                        bad = Some(j);
                        break;
                    }
                }
                if let Some(mut hi) = bad {
                    let mut lo = good;
                    while hi - lo > 1 {
                        let mid = lo + (hi - lo) / 2;
                        if visible(i, mid) {
                            lo = mid;
                        } else {
                            hi = mid;
                        }
                    }
                    good = lo;
                }
                keep.push(good);
                i = good;
            }
            let mut keep: Vec<usize> = keep.into_iter().map(at).collect();
            keep.sort_unstable();
            let mut wps: Vec<Waypoint> = keep
                .iter()
                .map(|&k| Waypoint {
                    p: dense[k],
                    clear: clear[k],
                    base_clear: clear[k],
                    idx: k,
                    moved: false,
                })
                .collect();
            wps = self.merge(&clear, profile, wps);
            self.tighten(&clear, profile, &mut wps);
            wps = self.merge(&clear, profile, wps);
            let pts: Vec<Point2<f64>> = wps.into_iter().map(|w| w.p).collect();
            let length_m = crate::graph::polyline_length(&pts);
            if best.as_ref().is_none_or(|(b, _)| length_m < *b) {
                best = Some((length_m, pts));
            }
        }
        best.map_or_else(|| dense.to_vec(), |(_, pts)| pts)
    }

    /// True when the leg between two waypoints is acceptable: an original leg of the dense
    /// path, or a segment that passes [`Planner::segment_clear`].
    fn leg_ok(&self, clear: &[f64], profile: &Profile, a: &Waypoint, b: &Waypoint) -> bool {
        if !a.moved && !b.moved && b.idx == a.idx + 1 {
            return true;
        }
        let interior = if b.idx > a.idx + 1 {
            clear[a.idx + 1..b.idx]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min)
        } else {
            f64::INFINITY
        };
        let replaced = Some(profile.between(a.idx, b.idx));
        self.segment_clear(a.p, b.p, a.clear, b.clear, interior, replaced)
    }

    /// Drops waypoints where the route turns by less than `min_turn_rad` or that end a leg
    /// shorter than `min_leg_m`, when the merged leg is acceptable.
    fn merge(&self, clear: &[f64], profile: &Profile, wps: Vec<Waypoint>) -> Vec<Waypoint> {
        if wps.len() <= 2 {
            return wps;
        }
        let mut out: Vec<Waypoint> = vec![wps[0]];
        for w in 1..wps.len() - 1 {
            let prev = out[out.len() - 1];
            let (cur, next) = (wps[w], wps[w + 1]);
            let (a, b, c) = (prev.p, cur.p, next.p);
            let turn = turn_angle(b - a, c - b);
            let short =
                (b - a).norm() < self.config.min_leg_m || (c - b).norm() < self.config.min_leg_m;
            if (turn < self.config.min_turn_rad || short)
                && self.leg_ok(clear, profile, &prev, &next)
            {
                continue;
            }
            out.push(cur);
        }
        out.push(wps[wps.len() - 1]);
        out
    }

    /// Corner tightening: moves every turn point towards the straight line joining its
    /// neighbours (which shortens the route) as far as both legs stay acceptable and the
    /// point keeps `min(shortcut_clearance_m, its clearance on the path)`. The turn points
    /// of string pulling lie on the skeleton, in the middle of corridors; this pulls them
    /// to the inner side of the corner. A few passes, alternating in direction.
    fn tighten(&self, clear: &[f64], profile: &Profile, wps: &mut [Waypoint]) {
        let want = self.config.shortcut_clearance_m;
        let res = self.grid.resolution;
        let n = wps.len();
        if n <= 2 {
            return;
        }
        for pass in 0..4 {
            let mut gained = 0.0;
            for step in 1..n - 1 {
                let k = if pass % 2 == 0 { step } else { n - 1 - step };
                let (a, b, c) = (wps[k - 1], wps[k], wps[k + 1]);
                let ac = c.p - a.p;
                let l2 = ac.norm_squared();
                if l2 <= 0.0 {
                    continue;
                }
                let t = ((b.p - a.p).dot(&ac) / l2).clamp(0.0, 1.0);
                let dir = a.p + ac * t - b.p;
                if dir.norm() < 0.5 * res {
                    continue;
                }
                let need = want.min(b.base_clear) - 0.5 * res;
                let try_at = |s: f64| -> Option<Waypoint> {
                    let q = b.p + dir * s;
                    let cq = self.clearance_at(q);
                    if cq < need {
                        return None;
                    }
                    let nb = Waypoint {
                        p: q,
                        clear: cq,
                        moved: true,
                        ..b
                    };
                    (self.leg_ok(clear, profile, &a, &nb) && self.leg_ok(clear, profile, &nb, &c))
                        .then_some(nb)
                };
                // Bisection from the current point (s = 0, feasible) towards the line
                // (s = 1, shortest).
                let mut best = try_at(1.0);
                if best.is_none() {
                    let (mut lo, mut hi) = (0.0, 1.0);
                    for _ in 0..7 {
                        let mid = 0.5 * (lo + hi);
                        match try_at(mid) {
                            Some(nb) => {
                                lo = mid;
                                best = Some(nb);
                            }
                            None => hi = mid,
                        }
                    }
                }
                if let Some(nb) = best {
                    let before = (b.p - a.p).norm() + (c.p - b.p).norm();
                    let after = (nb.p - a.p).norm() + (c.p - nb.p).norm();
                    gained += before - after;
                    wps[k] = nb;
                }
            }
            if gained < 0.01 {
                break;
            }
        }
    }

    /// The clearance profile of a path whose consecutive points are joined by free
    /// segments: every cell it walks through, in order.
    fn profile(&self, path: &[Point2<f64>]) -> Profile {
        let mut profile = Profile::default();
        let push = |profile: &mut Profile, c: Cell| {
            if profile.cells.last().is_none_or(|&(l, _)| l != c) {
                let cl = f64::from(self.clearance_m[self.grid.index(c)]);
                profile.cells.push((c, cl));
            }
        };
        for (k, &p) in path.iter().enumerate() {
            if k == 0 {
                if let Some(c) = self.grid.cell_at(p) {
                    push(&mut profile, c);
                }
            } else {
                self.grid.cells_on_segment(path[k - 1], p, |c| {
                    push(&mut profile, c);
                    true
                });
            }
            profile.anchor.push(profile.cells.len().saturating_sub(1));
        }
        profile
    }

    /// True when the segment `a → b` crosses only free cells with enough clearance (see
    /// the module docs). `ca`, `cb`: clearance at the ends; `c_path`: smallest clearance of
    /// the waypoints the segment replaces; `replaced`: the cells of the path it replaces,
    /// from `a` to `b` (none for a segment that replaces nothing).
    fn segment_clear(
        &self,
        a: Point2<f64>,
        b: Point2<f64>,
        ca: f64,
        cb: f64,
        c_path: f64,
        replaced: Option<&[(Cell, f64)]>,
    ) -> bool {
        let want = self.config.shortcut_clearance_m;
        let slope = self.config.leave_wall_slope;
        let res = self.grid.resolution;
        let tol = 0.5 * res;
        let ga = self.grid.to_grid_coords(a);
        let gb = self.grid.to_grid_coords(b);
        let replaced = replaced.filter(|r| !r.is_empty());
        // Index in `replaced` of the cell nearest to the last cell checked; it only moves
        // forwards, as both the segment and the replaced path run from `a` to `b`.
        let mut cursor = 0usize;
        self.grid.cells_on_segment(a, b, |c| {
            // Clearance is positive exactly on free cells (see `with_config`).
            let cl = f64::from(self.clearance_m[self.grid.index(c)]);
            if cl >= want {
                return true;
            }
            if cl <= 0.0 {
                return false;
            }
            let centre = Vector2::new(c.0 as f64 + 0.5, c.1 as f64 + 0.5);
            let da = (centre - ga).norm() * res;
            let db = (centre - gb).norm() * res;
            let ends = (ca + slope * da).min(cb + slope * db);
            let mut need = want.min(ends.max(c_path)) - tol;
            if let Some(r) = replaced {
                // Never more than the replaced path has near this cell, within a cell.
                cursor = nearest_cell(r, cursor, c);
                need = need.min(r[cursor].1 - res);
            }
            // Clearances are `f32`: allow for their rounding.
            cl >= need - 1e-5
        })
    }
}

/// The index of the cell of `cells` nearest to `c`, searching forwards from `cursor` over
/// about twice the distance to the cursor's cell: the nearest cell of a path that runs
/// roughly along the segment being checked. `cells` must not be empty.
fn nearest_cell(cells: &[(Cell, f64)], cursor: usize, c: Cell) -> usize {
    let d2 = |q: Cell| {
        let dx = q.0 as f64 - c.0 as f64;
        let dy = q.1 as f64 - c.1 as f64;
        dx * dx + dy * dy
    };
    let start = cursor.min(cells.len().saturating_sub(1));
    let mut best = start;
    let mut best_d2 = d2(cells[start].0);
    // Consecutive cells are neighbours, so a cell `k` steps ahead is at most `k` cells
    // farther along the path.
    let reach = (2.0 * best_d2.sqrt() + 2.0).ceil() as usize;
    for (k, &(q, _)) in cells.iter().enumerate().skip(start + 1).take(reach) {
        let d = d2(q);
        if d < best_d2 {
            best = k;
            best_d2 = d;
        }
    }
    best
}

/// Absolute turn from direction `u` to direction `v`, radians in `[0, π]` (0 when either
/// is zero).
fn turn_angle(u: Vector2<f64>, v: Vector2<f64>) -> f64 {
    if u.norm_squared() == 0.0 || v.norm_squared() == 0.0 {
        return 0.0;
    }
    u.perp(&v).atan2(u.dot(&v)).abs()
}

/// Union–find with path halving.
struct UnionFind {
    parent: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n).collect(),
        }
    }

    fn find(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.parent[ra.max(rb)] = ra.min(rb);
        }
    }
}

/// **Reference planner for tests and benchmarks**, not for guidance: the length (metres)
/// of the shortest 8-connected path over free cells between two cells, by A* with the
/// octile heuristic. Orthogonal steps cost one resolution, diagonal steps √2 resolutions;
/// a diagonal step needs both cells beside it free (no cutting corners of obstacles).
/// `None` when either cell is not free or no path exists. The true Euclidean shortest
/// path is up to about 8 % shorter.
pub fn grid_shortest_path_length(grid: &OccupancyGrid, start: Cell, goal: Cell) -> Option<f64> {
    if !grid.is_free(start) || !grid.is_free(goal) {
        return None;
    }
    let (w, h) = (grid.width, grid.height);
    let free = grid.free_mask();
    let sqrt2 = std::f64::consts::SQRT_2;
    let goal_i = grid.index(goal);
    let heuristic = |i: usize| {
        let dx = (i % w).abs_diff(goal.0) as f64;
        let dy = (i / w).abs_diff(goal.1) as f64;
        dx.max(dy) + (sqrt2 - 1.0) * dx.min(dy)
    };
    let mut g = vec![f64::INFINITY; w * h];
    let mut closed = vec![false; w * h];
    let mut heap = BinaryHeap::new();
    let s = grid.index(start);
    g[s] = 0.0;
    heap.push(MinKey {
        key: heuristic(s),
        tie: 0.0,
        item: s,
    });
    const STEPS: [(i64, i64); 8] = [
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (1, -1),
        (-1, 1),
        (-1, -1),
    ];
    while let Some(MinKey { item: u, .. }) = heap.pop() {
        if closed[u] {
            continue;
        }
        if u == goal_i {
            return Some(g[u] * grid.resolution);
        }
        closed[u] = true;
        let (x, y) = ((u % w) as i64, (u / w) as i64);
        for (dx, dy) in STEPS {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                continue;
            }
            let v = ny as usize * w + nx as usize;
            if !free[v] || closed[v] {
                continue;
            }
            let cost = if dx != 0 && dy != 0 {
                let side_a = y as usize * w + nx as usize;
                let side_b = ny as usize * w + x as usize;
                if !free[side_a] || !free[side_b] {
                    continue;
                }
                sqrt2
            } else {
                1.0
            };
            let ng = g[u] + cost;
            if ng < g[v] {
                g[v] = ng;
                heap.push(MinKey {
                    key: ng + heuristic(v),
                    tie: ng,
                    item: v,
                });
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{GraphEdge, GraphNode, NodeKind, polyline_length};
    use crate::grid::{FREE, OCCUPIED};

    const RES: f64 = 0.1;

    /// A grid of `w × h` cells of 0.1 m, all occupied, with the given world rectangles
    /// `[x0, y0, x1, y1]` made free.
    fn grid_with(w: usize, h: usize, free: &[[f64; 4]]) -> OccupancyGrid {
        let mut g = OccupancyGrid::new(w, h, RES, [0.0, 0.0], OCCUPIED);
        for y in 0..h {
            for x in 0..w {
                let p = g.cell_center((x, y));
                if free
                    .iter()
                    .any(|r| p.x > r[0] && p.x < r[2] && p.y > r[1] && p.y < r[3])
                {
                    g.set((x, y), FREE);
                }
            }
        }
        g
    }

    /// A dense polyline along straight pieces through the given corners, every 0.1 m.
    fn dense(corners: &[[f64; 2]]) -> Vec<Point2<f64>> {
        let mut out = vec![Point2::new(corners[0][0], corners[0][1])];
        for w in corners.windows(2) {
            let (a, b) = (Point2::new(w[0][0], w[0][1]), Point2::new(w[1][0], w[1][1]));
            let n = ((b - a).norm() / RES).round().max(1.0) as usize;
            for k in 1..=n {
                out.push(a + (b - a) * (k as f64 / n as f64));
            }
        }
        out
    }

    /// A graph from node positions and edges given as `(from, to, polyline)`.
    fn graph(nodes: &[[f64; 2]], edges: Vec<(usize, usize, Vec<Point2<f64>>)>) -> PathGraph {
        let mut g = PathGraph {
            nodes: nodes
                .iter()
                .map(|p| GraphNode {
                    position: Point2::new(p[0], p[1]),
                    clearance_m: 0.5,
                    kind: NodeKind::End,
                    component: 0,
                })
                .collect(),
            edges: edges
                .into_iter()
                .map(|(from, to, polyline)| GraphEdge {
                    from,
                    to,
                    length_m: polyline_length(&polyline),
                    polyline,
                    min_clearance_m: 0.5,
                })
                .collect(),
            component_count: 1,
        };
        let mut uf = UnionFind::new(g.nodes.len());
        for e in &g.edges {
            uf.union(e.from, e.to);
        }
        for (i, n) in g.nodes.iter_mut().enumerate() {
            n.component = uf.find(i);
        }
        g
    }

    fn p(x: f64, y: f64) -> Point2<f64> {
        Point2::new(x, y)
    }

    fn assert_free(grid: &OccupancyGrid, r: &Route) {
        assert!(r.waypoints.len() >= 2, "{r:?}");
        for w in r.waypoints.windows(2) {
            assert!(grid.line_is_free(w[0], w[1]), "segment {:?} not free", w);
        }
        let l = polyline_length(&r.waypoints);
        assert!((l - r.length_m).abs() < 1e-9);
    }

    /// An L corridor 1 m wide: along y = 1 from x = 0.5 to 5.5, and up x = 5 to y = 5.5;
    /// plus a separate corridor along y = 7 (another component) and a sealed room with
    /// no graph. Map 8 m × 9 m.
    fn l_map() -> (OccupancyGrid, PathGraph) {
        let grid = grid_with(
            80,
            90,
            &[
                [0.5, 0.5, 5.5, 1.5],
                [4.5, 0.5, 5.5, 5.5],
                [0.5, 6.5, 5.5, 7.5],
                [6.5, 0.5, 7.5, 3.0],
            ],
        );
        let g = graph(
            &[[1.0, 1.0], [5.0, 1.0], [5.0, 5.0], [1.0, 7.0], [5.0, 7.0]],
            vec![
                (0, 1, dense(&[[1.0, 1.0], [5.0, 1.0]])),
                (1, 2, dense(&[[5.0, 1.0], [5.0, 5.0]])),
                (3, 4, dense(&[[1.0, 7.0], [5.0, 7.0]])),
            ],
        );
        (grid, g)
    }

    #[test]
    fn l_corridor_route_goes_around_the_corner() {
        let (grid, g) = l_map();
        let planner = Planner::new(&grid, &g);
        assert_eq!(planner.rejected_edges(), 0);
        let (s, t) = (p(1.0, 1.2), p(5.2, 5.0));
        assert!(!grid.line_is_free(s, t));
        let r = planner.plan(s, t).unwrap();
        assert_free(&grid, &r);
        assert_eq!(r.waypoints[0], s);
        assert_eq!(r.goal(), Some(t));
        // One corner: start, a turn near the inner corner, goal.
        assert_eq!(r.waypoints.len(), 3, "{:?}", r.waypoints);
        let corner = r.waypoints[1];
        assert!(corner.x > 4.5 && corner.y < 1.5, "{corner:?}");
        // Shorter than along the skeleton, longer than the straight line.
        assert!(r.length_m < 4.0 + 4.0 + 0.4, "{}", r.length_m);
        assert!(r.length_m > (t - s).norm());
        let reference =
            grid_shortest_path_length(&grid, grid.cell_at(s).unwrap(), grid.cell_at(t).unwrap())
                .unwrap();
        assert!(
            r.length_m < reference * 1.05,
            "{} vs {reference}",
            r.length_m
        );
        assert_eq!(planner.route_length(s, t), Ok(r.length_m));
    }

    #[test]
    fn goal_in_another_component_is_unreachable() {
        let (grid, g) = l_map();
        let planner = Planner::new(&grid, &g);
        assert_eq!(
            planner.plan(p(1.0, 1.0), p(3.0, 7.0)),
            Err(PlanError::Unreachable)
        );
    }

    #[test]
    fn outside_and_blocked_ends_are_reported() {
        let (grid, g) = l_map();
        let planner = Planner::new(&grid, &g);
        assert_eq!(
            planner.plan(p(-1.0, 1.0), p(3.0, 1.0)),
            Err(PlanError::OutsideMap(Endpoint::Start))
        );
        assert_eq!(
            planner.plan(p(3.0, 1.0), p(3.0, 100.0)),
            Err(PlanError::OutsideMap(Endpoint::Goal))
        );
        // Deep inside the wall between the corridors: no free cell within 0.5 m.
        assert_eq!(
            planner.plan(p(2.5, 3.5), p(3.0, 1.0)),
            Err(PlanError::NotFree(Endpoint::Start))
        );
        // A sealed room without graph.
        assert_eq!(
            planner.plan(p(1.0, 1.0), p(7.0, 1.0)),
            Err(PlanError::NoGraphNearby(Endpoint::Goal))
        );
        let empty = Planner::new(&grid, &PathGraph::default());
        assert_eq!(
            empty.plan(p(1.0, 1.0), p(5.0, 5.0)),
            Err(PlanError::EmptyGraph)
        );
    }

    #[test]
    fn start_inside_the_wall_next_to_a_corridor_moves_out_and_plans() {
        let (grid, g) = l_map();
        let planner = Planner::new(&grid, &g);
        let s = p(2.02, 0.42); // in the wall, 8 cm below the corridor
        assert!(!grid.is_free(grid.cell_at(s).unwrap()));
        let r = planner.plan(s, p(5.0, 5.0)).unwrap();
        assert_free(&grid, &r);
        let first = r.waypoints[0];
        assert!((first - s).norm() < 0.2, "{first:?}");
        assert!(grid.is_free(grid.cell_at(first).unwrap()));
    }

    #[test]
    fn snaps_onto_the_middle_of_an_edge_not_a_node() {
        let (grid, _) = l_map();
        // Sparse polylines: only the end points.
        let g = graph(
            &[[1.0, 1.0], [5.0, 1.0], [5.0, 5.0]],
            vec![
                (0, 1, vec![p(1.0, 1.0), p(5.0, 1.0)]),
                (1, 2, vec![p(5.0, 1.0), p(5.0, 5.0)]),
            ],
        );
        let planner = Planner::new(&grid, &g);
        let s = planner.snap(p(3.03, 1.3), Endpoint::Start).unwrap();
        assert_eq!(s.edge, 0);
        assert!((s.point - p(3.03, 1.0)).norm() < 1e-9, "{s:?}");
        assert!((s.s_m - 2.03).abs() < 1e-9);
        let r = planner.plan(p(3.0, 1.3), p(4.8, 4.0)).unwrap();
        assert_free(&grid, &r);
    }

    #[test]
    fn snap_needs_a_free_straight_line() {
        // Two parallel corridors separated by a thin wall; the graph runs only in the
        // upper one, the lower one opens into it at its right end. The nearest graph
        // point behind the wall must not be used.
        let grid = grid_with(
            60,
            40,
            &[
                [0.5, 0.5, 5.5, 1.4],
                [0.5, 1.6, 5.5, 3.0],
                [4.5, 0.5, 5.5, 3.0],
            ],
        );
        let g = graph(
            &[[0.8, 2.2], [5.0, 2.2], [5.0, 1.0]],
            vec![
                (0, 1, dense(&[[0.8, 2.2], [5.0, 2.2]])),
                (1, 2, dense(&[[5.0, 2.2], [5.0, 1.0]])),
            ],
        );
        let planner = Planner::new(&grid, &g);
        let q = p(1.0, 1.0);
        let s = planner.snap(q, Endpoint::Start).unwrap();
        assert!(grid.line_is_free(q, s.point));
        assert!(s.point.x > 3.5, "{s:?}");
        let r = planner.plan(q, p(1.0, 2.2)).unwrap();
        assert_free(&grid, &r);
        assert!(r.length_m > 7.0, "{}", r.length_m);
    }

    #[test]
    fn start_and_goal_on_the_same_edge() {
        // A U corridor with one edge along it; start and goal on its two arms.
        let grid = grid_with(
            60,
            60,
            &[
                [0.5, 0.5, 1.5, 5.5],
                [0.5, 0.5, 5.5, 1.5],
                [4.5, 0.5, 5.5, 5.5],
            ],
        );
        let u = dense(&[[1.0, 5.0], [1.0, 1.0], [5.0, 1.0], [5.0, 5.0]]);
        let g = graph(&[[1.0, 5.0], [5.0, 5.0]], vec![(0, 1, u)]);
        let planner = Planner::new(&grid, &g);
        for (s, t) in [(p(1.1, 4.0), p(4.9, 4.5)), (p(4.9, 4.5), p(1.1, 4.0))] {
            let r = planner.plan(s, t).unwrap();
            assert_free(&grid, &r);
            assert!(
                r.length_m > 3.0 + 3.5 && r.length_m < 3.0 + 3.5 + 4.0,
                "{r:?}"
            );
            let sn = planner.snap(s, Endpoint::Start).unwrap();
            let gn = planner.snap(t, Endpoint::Goal).unwrap();
            assert_eq!(sn.edge, gn.edge);
        }
        // On the same straight stretch: the direct line.
        let r = planner.plan(p(1.0, 4.5), p(1.0, 2.0)).unwrap();
        assert_eq!(r.waypoints, vec![p(1.0, 4.5), p(1.0, 2.0)]);
        assert!((r.length_m - 2.5).abs() < 1e-12);
    }

    #[test]
    fn same_edge_search_goes_directly_along_the_edge() {
        let grid = grid_with(
            60,
            60,
            &[
                [0.5, 0.5, 1.5, 5.5],
                [0.5, 0.5, 5.5, 1.5],
                [4.5, 0.5, 5.5, 5.5],
            ],
        );
        let u = dense(&[[1.0, 5.0], [1.0, 1.0], [5.0, 1.0], [5.0, 5.0]]);
        let g = graph(&[[1.0, 5.0], [5.0, 5.0]], vec![(0, 1, u)]);
        let planner = Planner::new(&grid, &g);
        let (s, t) = (p(1.0, 3.0), p(5.0, 3.0));
        let ss = planner.snap(s, Endpoint::Start).unwrap();
        let sg = planner.snap(t, Endpoint::Goal).unwrap();
        let d = planner
            .search(s, t, &[ss], &[sg], &[1.0], &mut Vec::new())
            .unwrap();
        // Along the bottom of the U, never up to the end nodes at y = 5.
        assert!(d.iter().all(|q| q.y <= 3.0 + 1e-9), "{d:?}");
        assert!((polyline_length(&d) - 8.0).abs() < 1e-6);
    }

    #[test]
    fn collinear_points_merge() {
        // A straight corridor with a slightly zig-zagging dense skeleton, and a wall in
        // the middle so that the straight line from start to goal is not taken at once.
        let mut grid = grid_with(120, 30, &[[0.2, 0.2, 11.8, 2.8]]);
        for y in 0..12 {
            grid.set((60, y), OCCUPIED);
        }
        let mut pl = dense(&[[0.5, 1.9], [11.5, 1.9]]);
        for (k, q) in pl.iter_mut().enumerate() {
            q.y += if k % 2 == 0 { 0.01 } else { -0.01 };
        }
        let (a, b) = (pl[0], pl[pl.len() - 1]);
        let g = graph(&[[a.x, a.y], [b.x, b.y]], vec![(0, 1, pl)]);
        let planner = Planner::new(&grid, &g);
        let (s, t) = (p(1.0, 0.5), p(11.0, 0.5));
        let r = planner.plan(s, t).unwrap();
        assert_free(&grid, &r);
        assert!(r.waypoints.len() <= 4, "{:?}", r.waypoints);
        for w in r.waypoints.windows(3) {
            let turn = turn_angle(w[1] - w[0], w[2] - w[1]);
            assert!(turn >= planner.config().min_turn_rad, "{:?}", r.waypoints);
        }
    }

    #[test]
    fn edges_through_walls_are_not_used() {
        let (grid, _) = l_map();
        let g = graph(
            &[[1.0, 1.0], [1.0, 7.0]],
            vec![(0, 1, dense(&[[1.0, 1.0], [1.0, 7.0]]))],
        );
        let planner = Planner::new(&grid, &g);
        assert_eq!(planner.rejected_edges(), 1);
        assert_eq!(
            planner.plan(p(1.0, 1.0), p(2.0, 7.0)),
            Err(PlanError::EmptyGraph)
        );
    }

    #[test]
    fn edges_through_a_cell_corner_are_walked_only_where_free() {
        // A diagonal step between cell centres passes exactly through a cell corner; the
        // cell walk then depends on the direction (here: forward touches the occupied
        // cell (0, 1), backward the free cell (1, 0)).
        let mut grid = OccupancyGrid::new(3, 3, 1.0, [0.0, 0.0], OCCUPIED);
        for c in [(0, 0), (1, 0), (1, 1)] {
            grid.set(c, FREE);
        }
        let (a, b) = (p(0.5, 0.5), p(1.5, 1.5));
        assert!(!grid.line_is_free(a, b));
        assert!(grid.line_is_free(b, a));
        let g = graph(&[[0.5, 0.5], [1.5, 1.5]], vec![(0, 1, vec![a, b])]);
        let planner = Planner::new(&grid, &g);
        assert_eq!(planner.rejected_edges(), 0);
        assert!(!planner.edges[0].forward_ok);
        assert!(planner.edges[0].backward_ok);
        let r = planner.plan(b, a).unwrap();
        assert_free(&grid, &r);
        if let Ok(r) = planner.plan(a, b) {
            assert_free(&grid, &r);
        }
    }

    #[test]
    fn grid_reference_planner() {
        let grid = grid_with(30, 30, &[[0.0, 0.0, 3.0, 3.0]]);
        let l = grid_shortest_path_length(&grid, (0, 0), (10, 5)).unwrap();
        assert!((l - (5.0 * std::f64::consts::SQRT_2 + 5.0) * RES).abs() < 1e-9);
        // No corner cutting: a diagonal between two obstacles is closed.
        let mut g2 = OccupancyGrid::new(3, 3, 1.0, [0.0, 0.0], OCCUPIED);
        g2.set((0, 0), FREE);
        g2.set((1, 1), FREE);
        assert_eq!(grid_shortest_path_length(&g2, (0, 0), (1, 1)), None);
        g2.set((1, 0), FREE);
        assert_eq!(grid_shortest_path_length(&g2, (0, 0), (1, 1)), Some(2.0));
        g2.set((0, 1), FREE);
        assert_eq!(
            grid_shortest_path_length(&g2, (0, 0), (1, 1)),
            Some(2f64.sqrt())
        );
        assert_eq!(grid_shortest_path_length(&g2, (0, 0), (2, 2)), None);
    }
}
