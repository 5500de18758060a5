//! Path points and destinations → their marker (the paper's "Path Points to Marker
//! Association").
//!
//! Every point of the path graph (every polyline point of every edge, and every node) is
//! assigned the cuboid that **covers** it — within the tracking range and in free line of
//! sight through the grid, the coverage model of [`super`] — and where several cover it,
//! the one at the least Euclidean distance (ties: the smaller cuboid id). Points no
//! marker covers get `None` and are listed in [`Association::uncovered_points`].
//!
//! Every destination gets its nearest marker ([`associate_destinations`]): the nearest
//! one covering its goal point, else the nearest in line of sight at any distance, else
//! the nearest on the floor plan; [`DestinationMarker::how`] says which.

use std::collections::HashMap;

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use super::coverage::{covers_reference, line_of_sight};
use super::detection::Detection;
use crate::destination::Destination;
use crate::graph::PathGraph;
use crate::grid::{Cell, OccupancyGrid};
use crate::markers::{Cuboid, MarkerDb};

/// Whether a marker standing in cell `marker` covers cell `target`: the coverage model's
/// definition ([`covers_reference`]); an infinite range checks the line of sight only.
pub(crate) fn covers(grid: &OccupancyGrid, marker: Cell, target: Cell, range_m: f64) -> bool {
    if range_m == f64::INFINITY {
        line_of_sight(grid, marker, target)
    } else {
        covers_reference(grid, range_m, marker, target)
    }
}

/// The cuboids as floor sites, bucketed by position for range queries.
pub(crate) struct MarkerSites {
    /// `(cuboid id, floor position, grid cell)`; the cell is `None` off the grid.
    sites: Vec<(u32, Point2<f64>, Option<Cell>)>,
    /// The cuboids, in the order of `sites` (empty: no detectability check).
    cuboids: Vec<Cuboid>,
    detection: Detection,
    marker_length_m: f64,
    buckets: HashMap<(i64, i64), Vec<usize>>,
    bucket_m: f64,
    range_m: f64,
}

impl MarkerSites {
    /// The sites of the cuboids of a marker database, for coverage within `range_m`
    /// where `detection` says a face is detectable.
    pub(crate) fn new(
        grid: &OccupancyGrid,
        markers: &MarkerDb,
        range_m: f64,
        detection: &Detection,
    ) -> Self {
        let sites: Vec<_> = markers
            .cuboids
            .iter()
            .map(|c| {
                let p = c.floor_position();
                (c.id, p, grid.cell_at(p))
            })
            .collect();
        let mut s = Self::from_sites(sites, range_m);
        s.cuboids = markers.cuboids.clone();
        s.detection = *detection;
        s.marker_length_m = markers.marker_length_m;
        s
    }

    /// Whether site `i` covers the target cell: in range and in sight
    /// ([`covers`]), and a face detectable from the target's centre.
    fn site_covers(&self, grid: &OccupancyGrid, i: usize, target: Cell) -> bool {
        self.sites[i]
            .2
            .is_some_and(|cell| covers(grid, cell, target, self.range_m))
            && self.cuboids.get(i).is_none_or(|c| {
                self.detection
                    .sees_cuboid(grid.cell_center(target), c, self.marker_length_m)
            })
    }

    pub(crate) fn from_sites(sites: Vec<(u32, Point2<f64>, Option<Cell>)>, range_m: f64) -> Self {
        let bucket_m = if range_m.is_finite() && range_m > 0.0 {
            range_m.max(0.5)
        } else {
            1.0
        };
        let mut buckets: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (i, (_, p, _)) in sites.iter().enumerate() {
            if p.x.is_finite() && p.y.is_finite() {
                buckets.entry(Self::key(*p, bucket_m)).or_default().push(i);
            }
        }
        Self {
            sites,
            cuboids: Vec::new(),
            detection: Detection::paper(),
            marker_length_m: 0.0,
            buckets,
            bucket_m,
            range_m,
        }
    }

    fn key(p: Point2<f64>, bucket_m: f64) -> (i64, i64) {
        (
            (p.x / bucket_m).floor() as i64,
            (p.y / bucket_m).floor() as i64,
        )
    }

    /// Every site that covers the cell of `p`, as `(cuboid id, distance)`, nearest first
    /// (ties by id). Empty when `p` is off the grid.
    pub(crate) fn covering(&self, grid: &OccupancyGrid, p: Point2<f64>) -> Vec<(u32, f64)> {
        let Some(target) = grid.cell_at(p) else {
            return Vec::new();
        };
        let mut near = self.within_range(p);
        near.retain(|&(i, _)| self.site_covers(grid, i, target));
        near.into_iter()
            .map(|(i, d)| (self.sites[i].0, d))
            .collect()
    }

    /// The nearest site covering the cell of `p`, as `(cuboid id, distance)`.
    pub(crate) fn nearest_covering(
        &self,
        grid: &OccupancyGrid,
        p: Point2<f64>,
    ) -> Option<(u32, f64)> {
        let target = grid.cell_at(p)?;
        self.within_range(p)
            .into_iter()
            .find(|&(i, _)| self.site_covers(grid, i, target))
            .map(|(i, d)| (self.sites[i].0, d))
    }

    /// Site indices within range of `p` (cell-centre distance, so compared with a cell of
    /// slack), nearest first, ties by cuboid id.
    fn within_range(&self, p: Point2<f64>) -> Vec<(usize, f64)> {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Vec::new();
        }
        let (kx, ky) = Self::key(p, self.bucket_m);
        let reach = (self.range_m / self.bucket_m).ceil().max(1.0) as i64;
        let mut out = Vec::new();
        for dx in -reach..=reach {
            for dy in -reach..=reach {
                if let Some(list) = self.buckets.get(&(kx + dx, ky + dy)) {
                    for &i in list {
                        let d = (self.sites[i].1 - p).norm();
                        if d <= self.range_m + self.bucket_m {
                            out.push((i, d));
                        }
                    }
                }
            }
        }
        self.sort(&mut out);
        out
    }

    fn sort(&self, v: &mut [(usize, f64)]) {
        v.sort_by(|a, b| {
            a.1.total_cmp(&b.1)
                .then(self.sites[a.0].0.cmp(&self.sites[b.0].0))
        });
    }

    /// All sites, nearest first (ties by id), as `(index, distance)`.
    fn all_by_distance(&self, p: Point2<f64>) -> Vec<(usize, f64)> {
        let mut out: Vec<_> = self
            .sites
            .iter()
            .enumerate()
            .map(|(i, s)| (i, (s.1 - p).norm()))
            .filter(|(_, d)| d.is_finite())
            .collect();
        self.sort(&mut out);
        out
    }
}

/// The marker of every path point.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Association {
    /// Per graph edge, per polyline point: the cuboid id of the nearest covering marker,
    /// `None` where no marker covers the point.
    pub edge_points: Vec<Vec<Option<u32>>>,
    /// Per graph node: the cuboid id of the nearest covering marker.
    pub nodes: Vec<Option<u32>>,
    /// World positions of the path points (nodes and polyline points) no marker covers,
    /// each once, in graph order (nodes first).
    pub uncovered_points: Vec<Point2<f64>>,
}

impl Association {
    /// Number of path points that have a marker.
    pub fn covered_count(&self) -> usize {
        self.nodes
            .iter()
            .chain(self.edge_points.iter().flatten())
            .filter(|m| m.is_some())
            .count()
    }

    /// Every cuboid id the association names, each once, ascending.
    pub fn marker_ids(&self) -> Vec<u32> {
        let mut ids: Vec<u32> = self
            .nodes
            .iter()
            .chain(self.edge_points.iter().flatten())
            .flatten()
            .copied()
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }
}

/// Associates every path point (edge polyline points and nodes) with the nearest marker
/// that covers it within `range_m`, where `detection` says one of its faces is detectable
/// (see the module docs).
pub fn associate(
    grid: &OccupancyGrid,
    graph: &PathGraph,
    markers: &MarkerDb,
    range_m: f64,
    detection: &Detection,
) -> Association {
    let sites = MarkerSites::new(grid, markers, range_m, detection);
    let mut uncovered = Vec::new();
    let mut seen_uncovered = std::collections::HashSet::new();
    let mut assign = |p: Point2<f64>, uncovered: &mut Vec<Point2<f64>>| {
        let m = sites.nearest_covering(grid, p).map(|(id, _)| id);
        if m.is_none() && seen_uncovered.insert((p.x.to_bits(), p.y.to_bits())) {
            uncovered.push(p);
        }
        m
    };
    let nodes = graph
        .nodes
        .iter()
        .map(|n| assign(n.position, &mut uncovered))
        .collect();
    let edge_points = graph
        .edges
        .iter()
        .map(|e| {
            e.polyline
                .iter()
                .map(|&p| assign(p, &mut uncovered))
                .collect()
        })
        .collect();
    Association {
        edge_points,
        nodes,
        uncovered_points: uncovered,
    }
}

/// How a destination's marker was chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MarkerMatch {
    /// The nearest marker covering the goal point (in range and in sight).
    Covering,
    /// No marker covers the goal point: the nearest one in line of sight, out of range.
    InSight,
    /// No marker is in sight of the goal point: the nearest on the floor plan.
    Nearest,
    /// There are no markers.
    None,
}

/// The marker chosen for one destination.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DestinationMarker {
    /// The destination's id.
    pub destination: String,
    /// The cuboid id, `None` only when there are no markers.
    pub marker: Option<u32>,
    /// Distance from the goal point to the marker, metres.
    pub distance_m: Option<f64>,
    /// How it was chosen.
    pub how: MarkerMatch,
}

/// Fills [`Destination::nearest_marker`] of every destination (from its
/// [`Destination::goal`]) and says how each was chosen; anything but
/// [`MarkerMatch::Covering`] deserves the operator's attention.
pub fn associate_destinations(
    grid: &OccupancyGrid,
    markers: &MarkerDb,
    range_m: f64,
    detection: &Detection,
    destinations: &mut [Destination],
) -> Vec<DestinationMarker> {
    let sites = MarkerSites::new(grid, markers, range_m, detection);
    destinations
        .iter_mut()
        .map(|d| {
            let goal = d.goal();
            let (marker, distance_m, how) = match sites.nearest_covering(grid, goal) {
                Some((id, dist)) => (Some(id), Some(dist), MarkerMatch::Covering),
                None => {
                    let all = sites.all_by_distance(goal);
                    let goal_cell = grid.cell_at(goal);
                    let in_sight = all.iter().find(|&&(i, _)| {
                        let cell = sites.sites[i].2;
                        matches!((cell, goal_cell), (Some(c), Some(g))
                            if covers(grid, c, g, f64::INFINITY))
                    });
                    match (in_sight, all.first()) {
                        (Some(&(i, dist)), _) => {
                            (Some(sites.sites[i].0), Some(dist), MarkerMatch::InSight)
                        }
                        (None, Some(&(i, dist))) => {
                            (Some(sites.sites[i].0), Some(dist), MarkerMatch::Nearest)
                        }
                        (None, None) => (None, None, MarkerMatch::None),
                    }
                }
            };
            d.nearest_marker = marker;
            DestinationMarker {
                destination: d.id.clone(),
                marker,
                distance_m,
                how,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::destination::Category;
    use crate::graph::{GraphEdge, GraphNode, NodeKind};
    use crate::grid::{FREE, OCCUPIED};
    use crate::markers::{Cuboid, Face};
    use nalgebra::Point3;

    /// A 12 m × 2 m corridor at 0.1 m with walls around.
    fn corridor() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(120, 20, 0.1, [0.0, 0.0], FREE);
        for x in 0..120 {
            g.set((x, 0), OCCUPIED);
            g.set((x, 19), OCCUPIED);
        }
        for y in 0..20 {
            g.set((0, y), OCCUPIED);
            g.set((119, y), OCCUPIED);
        }
        g
    }

    fn db(points: &[(u32, f64, f64)]) -> MarkerDb {
        MarkerDb {
            id_reuse_separation_m: None,
            dictionary: "DICT_4X4_50".into(),
            marker_length_m: 0.2,
            cuboids: points
                .iter()
                .map(|&(id, x, y)| Cuboid {
                    id,
                    position: Point3::new(x, y, 2.5),
                    half_depth_m: 0.135,
                    faces: vec![Face {
                        aruco_id: id,
                        normal_yaw_rad: 0.0,
                    }],
                })
                .collect(),
        }
    }

    fn line_graph(y: f64, x0: f64, x1: f64, step: f64) -> PathGraph {
        let n = ((x1 - x0) / step).round() as usize;
        let polyline: Vec<_> = (0..=n)
            .map(|i| Point2::new(x0 + i as f64 * step, y))
            .collect();
        let node = |p: Point2<f64>| GraphNode {
            position: p,
            clearance_m: 0.9,
            kind: NodeKind::End,
            component: 0,
        };
        PathGraph {
            nodes: vec![node(polyline[0]), node(polyline[n])],
            edges: vec![GraphEdge {
                from: 0,
                to: 1,
                length_m: x1 - x0,
                min_clearance_m: 0.9,
                polyline,
            }],
            component_count: 1,
        }
    }

    #[test]
    fn nearest_covering_marker_wins() {
        let g = corridor();
        let graph = line_graph(1.05, 0.55, 11.55, 0.5);
        // Markers 7 at x = 2.05 m and 3 at x = 6.25 m, 4.25 m range: points between are
        // seen by both and take the nearer one.
        let m = db(&[(7, 2.05, 1.05), (3, 6.25, 1.05)]);
        let a = associate(&g, &graph, &m, 4.25, &Detection::paper());
        let pts = &graph.edges[0].polyline;
        for (p, id) in pts.iter().zip(&a.edge_points[0]) {
            let d7 = (p.x - 2.05).abs();
            let d3 = (p.x - 6.25).abs();
            let expect = if d7 > 4.25 && d3 > 4.25 {
                None
            } else if d3 > 4.25 || (d7 <= 4.25 && d7 < d3) {
                Some(7)
            } else {
                Some(3)
            };
            assert_eq!(*id, expect, "at x = {}", p.x);
        }
        assert_eq!(a.nodes, vec![Some(7), None]);
        // Beyond x = 10.5 m nothing covers: those points are reported once each.
        assert!(!a.uncovered_points.is_empty());
        assert!(a.uncovered_points.iter().all(|p| p.x > 10.3));
        let n_none = a.edge_points[0].iter().filter(|m| m.is_none()).count();
        // The end node is also the last polyline point: reported once.
        assert_eq!(a.uncovered_points.len(), n_none);
        assert_eq!(a.marker_ids(), vec![3, 7]);
        assert_eq!(a.covered_count(), 1 + pts.len() - n_none);
    }

    #[test]
    fn walls_block_coverage_and_nearer_is_not_enough() {
        let mut g = corridor();
        // A full wall at x = 4 m: marker 1 at 3.55 m is nearer to 4.45 m but cannot see it.
        for y in 0..20 {
            g.set((40, y), OCCUPIED);
        }
        let m = db(&[(1, 3.55, 1.05), (2, 7.55, 1.05)]);
        let graph = line_graph(1.05, 4.45, 5.05, 0.6);
        let a = associate(&g, &graph, &m, 4.25, &Detection::paper());
        assert_eq!(a.edge_points[0], vec![Some(2), Some(2)]);
    }

    #[test]
    fn destinations_prefer_a_covering_marker() {
        let mut g = corridor();
        for y in 0..20 {
            g.set((40, y), OCCUPIED);
        }
        let m = db(&[(1, 3.55, 1.05), (2, 9.55, 1.05)]);
        let dest = |id: &str, x: f64| Destination {
            id: id.into(),
            name: id.into(),
            aliases: vec![],
            category: Category::Room,
            position: Point2::new(x, 1.95),
            approach: Some(Point2::new(x, 1.05)),
            pronunciation: None,
            description: None,
            nearest_marker: None,
        };
        // a: marker 1 is 0.9 m away behind the wall, marker 2 in sight but 5.1 m away
        // (out of range); b: covered by 2; c: covered by 1.
        let mut ds = vec![dest("a", 4.45), dest("b", 8.05), dest("c", 2.05)];
        let r = associate_destinations(&g, &m, 4.25, &Detection::paper(), &mut ds);
        assert_eq!(ds[0].nearest_marker, Some(2));
        assert_eq!(r[0].how, MarkerMatch::InSight);
        assert_eq!(ds[1].nearest_marker, Some(2));
        assert_eq!(r[1].how, MarkerMatch::Covering);
        assert_eq!(ds[2].nearest_marker, Some(1));
        assert_eq!(r[2].how, MarkerMatch::Covering);
        // With only marker 2, "c" (behind the wall) falls back to the nearest on the plan.
        let m2 = db(&[(2, 9.55, 1.05)]);
        let r = associate_destinations(&g, &m2, 4.25, &Detection::paper(), &mut ds);
        assert_eq!(r[2].how, MarkerMatch::Nearest);
        assert_eq!(ds[2].nearest_marker, Some(2));
        let r =
            associate_destinations(&g, &MarkerDb::default(), 4.25, &Detection::paper(), &mut ds);
        assert_eq!(r[0].how, MarkerMatch::None);
        assert_eq!(ds[0].nearest_marker, None);
    }

    #[test]
    fn association_round_trips_as_json() {
        let g = corridor();
        let graph = line_graph(1.05, 0.55, 11.55, 0.5);
        let a = associate(
            &g,
            &graph,
            &db(&[(0, 2.05, 1.05)]),
            4.25,
            &Detection::paper(),
        );
        let text = serde_json::to_string(&a).unwrap_or_default();
        let back: Association = serde_json::from_str(&text).unwrap_or_default();
        assert_eq!(back, a);
    }
}
