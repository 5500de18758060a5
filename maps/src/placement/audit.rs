//! Hand-over audit: can the turret keep a marker in view all along every graph edge?
//!
//! Each edge's polyline is resampled at about the grid's cell spacing
//! ([`AuditConfig::sample_spacing_m`]). A marker's **run** on an edge is a stretch of
//! consecutive samples it covers (in range, in line of sight, and with a face the camera
//! detects there: the coverage model of [`super`]). A walker following the edge is tracked without interruption when the runs
//! can be chained from the first sample to the last, each next run overlapping the one
//! before by at least [`AuditConfig::handover_margin_m`] along the edge: the turret needs
//! that stretch, seeing both markers, to hand over. Where the chain breaks the audit
//! reports a [`HandoverGap`]: samples no marker covers ([`GapKind::Uncovered`]) or two
//! runs that meet with too short an overlap ([`GapKind::ShortOverlap`]).
//!
//! For every gap the audit **suggests a marker**: the free lattice point near the gap
//! (within [`AuditConfig::search_radius_m`]) with enough clearance that, added to the
//! markers, closes the gap — preferring points near the gap's midpoint, then wide ones.
//!
//! Edges are audited one by one; hand-overs across a node (from one edge onto another)
//! are not checked.

use std::collections::BTreeMap;

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use super::association::{MarkerSites, covers};
use super::detection::Detection;
use super::faces::{FaceConfig, face_layout};
use crate::edt::ClearanceMap;
use crate::graph::PathGraph;
use crate::grid::{Cell, OccupancyGrid};
use crate::markers::MarkerDb;

/// Settings of the audit. Distances in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AuditConfig {
    /// Tracking range of a marker.
    pub range_m: f64,
    /// Two runs must overlap along the edge by at least this much for a hand-over.
    pub handover_margin_m: f64,
    /// Spacing of the samples along an edge; `None` (or a non-positive value): the grid's
    /// cell size.
    pub sample_spacing_m: Option<f64>,
    /// A suggested marker stands in free space with at least this clearance.
    pub candidate_clearance_m: f64,
    /// Suggestions are searched within this distance of the gap's midpoint.
    pub search_radius_m: f64,
    /// Spacing of the lattice of suggestion candidates.
    pub search_spacing_m: f64,
    /// At most this many candidates are tried per gap.
    pub max_tries: usize,
    /// When a face is detectable ([`super::detection`]); a suggested marker's faces are
    /// laid out as [`super::faces::face_layout`] would.
    pub detection: Detection,
}

impl Default for AuditConfig {
    fn default() -> Self {
        Self {
            range_m: super::tracking_range_m(0.20),
            handover_margin_m: 0.5,
            sample_spacing_m: None,
            candidate_clearance_m: 0.3,
            search_radius_m: 3.0,
            search_spacing_m: 0.1,
            max_tries: 256,
            detection: Detection::default(),
        }
    }
}

/// What breaks the chain of markers at a gap.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GapKind {
    /// No marker covers this stretch of the edge.
    Uncovered,
    /// Two markers meet here but see the edge together over only `overlap_m` metres,
    /// less than the hand-over margin.
    ShortOverlap {
        /// Length along the edge both markers cover, metres.
        overlap_m: f64,
    },
}

/// A place on an edge where the hand-over fails.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandoverGap {
    /// Index of the graph edge.
    pub edge: usize,
    /// World position of the gap's midpoint.
    pub at: Point2<f64>,
    /// Where the gap starts, metres along the edge from its `from` node.
    pub from_m: f64,
    /// Where the gap ends, metres along the edge.
    pub to_m: f64,
    /// What is wrong.
    pub kind: GapKind,
    /// The cuboid tracked up to the gap, if any.
    pub before: Option<u32>,
    /// The cuboid that takes over after the gap, if any.
    pub after: Option<u32>,
    /// Where an added cuboid would close the gap, if the search found one.
    pub suggestion: Option<Point2<f64>>,
}

/// The result of the audit.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AuditReport {
    /// Every gap found, by edge, then along the edge.
    pub failures: Vec<HandoverGap>,
    /// Number of edges audited.
    pub checked_edges: usize,
    /// Number of samples audited over all edges.
    pub checked_points: usize,
    /// The hand-over margin used, metres.
    pub handover_margin_m: f64,
}

impl AuditReport {
    /// True when no gap was found.
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }

    /// Indices of the edges with at least one gap, ascending, each once.
    pub fn failed_edges(&self) -> Vec<usize> {
        let mut e: Vec<usize> = self.failures.iter().map(|g| g.edge).collect();
        e.dedup();
        e
    }
}

/// A stretch `a..=b` of samples one marker covers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Run {
    id: u32,
    a: usize,
    b: usize,
}

/// A break of the chain, in sample indices.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Break {
    lo: usize,
    hi: usize,
    overlap: Option<usize>,
    before: Option<u32>,
    after: Option<u32>,
}

/// The samples of one edge: positions and arc lengths.
struct Samples {
    points: Vec<Point2<f64>>,
    step_m: f64,
}

fn resample(polyline: &[Point2<f64>], spacing: f64) -> Samples {
    let total: f64 = polyline.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    let Some(&first) = polyline.first() else {
        return Samples {
            points: Vec::new(),
            step_m: spacing,
        };
    };
    if !(total.is_finite() && total > 0.0) {
        return Samples {
            points: vec![first],
            step_m: spacing,
        };
    }
    let n = (total / spacing).ceil().max(1.0) as usize;
    let step = total / n as f64;
    let mut points = Vec::with_capacity(n + 1);
    let mut seg = 0;
    let mut seg_start = 0.0;
    for i in 0..=n {
        let s = i as f64 * step;
        while seg + 2 < polyline.len() && seg_start + (polyline[seg + 1] - polyline[seg]).norm() < s
        {
            seg_start += (polyline[seg + 1] - polyline[seg]).norm();
            seg += 1;
        }
        let (p, q) = match (polyline.get(seg), polyline.get(seg + 1)) {
            (Some(&p), Some(&q)) => (p, q),
            (Some(&p), None) => (p, p),
            _ => (first, first),
        };
        let len = (q - p).norm();
        let t = if len > 0.0 {
            ((s - seg_start) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        points.push(p + (q - p) * t);
    }
    Samples {
        points,
        step_m: step,
    }
}

/// The runs of every marker over the samples, from per-sample covering ids.
fn runs_of(covering: &[Vec<u32>]) -> Vec<Run> {
    let mut open: BTreeMap<u32, usize> = BTreeMap::new();
    let mut runs = Vec::new();
    for (i, ids) in covering.iter().enumerate() {
        open.retain(|&id, &mut a| {
            let keep = ids.contains(&id);
            if !keep {
                runs.push(Run { id, a, b: i - 1 });
            }
            keep
        });
        for &id in ids {
            open.entry(id).or_insert(i);
        }
    }
    let end = covering.len().saturating_sub(1);
    runs.extend(open.into_iter().map(|(id, a)| Run { id, a, b: end }));
    runs.sort_by_key(|r| (r.a, r.b, r.id));
    runs
}

fn overlap(r: &Run, t: &Run) -> usize {
    let lo = r.a.max(t.a);
    let hi = r.b.min(t.b);
    if hi >= lo { hi - lo + 1 } else { 0 }
}

/// Where the chain of runs breaks over `n` samples when each hand-over needs `k`
/// overlapping samples.
fn breaks(n: usize, runs: &[Run], k: usize) -> Vec<Break> {
    let mut out = Vec::new();
    let mut pos = 0;
    while pos < n {
        let mut reached: Vec<usize> = (0..runs.len())
            .filter(|&i| runs[i].a <= pos && pos <= runs[i].b)
            .collect();
        if reached.is_empty() {
            let q = runs
                .iter()
                .filter(|r| r.a > pos)
                .map(|r| r.a)
                .min()
                .unwrap_or(n);
            let before = runs
                .iter()
                .filter(|r| pos > 0 && r.b == pos - 1)
                .max_by_key(|r| (r.b - r.a, std::cmp::Reverse(r.id)))
                .map(|r| r.id);
            let after = runs
                .iter()
                .filter(|r| r.a == q)
                .max_by_key(|r| (r.b, std::cmp::Reverse(r.id)))
                .map(|r| r.id);
            out.push(Break {
                lo: pos,
                hi: q - 1,
                overlap: None,
                before,
                after,
            });
            pos = q;
            continue;
        }
        // Close the set of runs reachable by hand-overs of at least k samples.
        let mut in_set = vec![false; runs.len()];
        for &i in &reached {
            in_set[i] = true;
        }
        let mut stack = reached.clone();
        while let Some(i) = stack.pop() {
            for (j, t) in runs.iter().enumerate() {
                if !in_set[j] && t.b > runs[i].b && overlap(&runs[i], t) >= k {
                    in_set[j] = true;
                    reached.push(j);
                    stack.push(j);
                }
            }
        }
        let Some(&best) = reached
            .iter()
            .max_by_key(|&&i| (runs[i].b, std::cmp::Reverse(runs[i].id)))
        else {
            break;
        };
        let reach = runs[best].b;
        if reach + 1 >= n {
            break;
        }
        let next = reach + 1;
        let takers: Vec<&Run> = runs.iter().filter(|r| r.a <= next && next <= r.b).collect();
        if let Some(taker) = takers
            .iter()
            .min_by_key(|r| (r.a, std::cmp::Reverse(r.b), r.id))
        {
            let ov = reached
                .iter()
                .map(|&i| overlap(&runs[i], taker))
                .max()
                .unwrap_or(0);
            out.push(Break {
                lo: taker.a.min(reach),
                hi: next,
                overlap: Some(ov),
                before: Some(runs[best].id),
                after: Some(taker.id),
            });
        }
        pos = next;
    }
    out
}

/// One edge, sampled, with its per-sample coverage.
struct EdgeAudit {
    samples: Samples,
    runs: Vec<Run>,
    k: usize,
}

impl EdgeAudit {
    fn breaks(&self) -> Vec<Break> {
        breaks(self.samples.points.len(), &self.runs, self.k)
    }

    /// The runs of a marker standing in `cell` over this edge's samples.
    fn runs_from(&self, grid: &OccupancyGrid, marker: &Suggested<'_>, id: u32) -> Vec<Run> {
        let covering: Vec<Vec<u32>> = self
            .samples
            .points
            .iter()
            .map(|&p| match grid.cell_at(p) {
                Some(t) if marker.covers(grid, t) => vec![id],
                _ => Vec::new(),
            })
            .collect();
        runs_of(&covering)
    }
}

/// A suggested marker: a cuboid in `cell` with the faces [`face_layout`] gives it there.
struct Suggested<'c> {
    cell: Cell,
    yaws: Vec<f64>,
    faces: FaceConfig,
    cfg: &'c AuditConfig,
}

impl<'c> Suggested<'c> {
    fn new(grid: &OccupancyGrid, cell: Cell, cfg: &'c AuditConfig, marker_length_m: f64) -> Self {
        let faces = FaceConfig::for_placement(cfg.range_m, marker_length_m);
        let yaws = if cfg.detection.enabled {
            face_layout(grid, grid.cell_center(cell), &faces).normal_yaws()
        } else {
            Vec::new()
        };
        Self {
            cell,
            yaws,
            faces,
            cfg,
        }
    }

    /// In range, in sight, and a face detectable from the centre of `target`.
    fn covers(&self, grid: &OccupancyGrid, target: Cell) -> bool {
        covers(grid, self.cell, target, self.cfg.range_m)
            && self.cfg.detection.sees_layout(
                grid.cell_center(target),
                grid.cell_center(self.cell),
                &self.yaws,
                self.faces.hanging_height_m,
                self.faces.half_depth_m,
                self.faces.marker_length_m,
            )
    }
}

/// Audits the hand-over along every edge of `graph` for the cuboids of `markers` (see
/// the module docs). `clearance` is the clearance map of `grid` (as returned with the
/// graph by [`crate::skeleton::path_graph`]); it ranks and filters the suggestions.
pub fn audit(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    graph: &PathGraph,
    markers: &MarkerDb,
    cfg: &AuditConfig,
) -> AuditReport {
    audit_threads(
        grid,
        clearance,
        graph,
        markers,
        cfg,
        super::coverage::build_threads(),
    )
}

/// [`audit`] on `threads` threads (at least one): the same report for any number.
fn audit_threads(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    graph: &PathGraph,
    markers: &MarkerDb,
    cfg: &AuditConfig,
    threads: usize,
) -> AuditReport {
    let sites = MarkerSites::new(grid, markers, cfg.range_m, &cfg.detection);
    let spacing = cfg
        .sample_spacing_m
        .filter(|s| s.is_finite() && *s > 0.0)
        .unwrap_or(grid.resolution)
        .max(1e-3);
    let margin = if cfg.handover_margin_m.is_finite() {
        cfg.handover_margin_m.max(0.0)
    } else {
        0.0
    };
    let unused_id = markers
        .cuboids
        .iter()
        .map(|c| c.id)
        .max()
        .map_or(0, |m| m.wrapping_add(1));
    // The edges are independent: each thread audits a stride of them, and the results
    // are joined in edge order.
    let threads = threads.min(graph.edges.len()).max(1);
    let audit_stride = |first: usize| -> Vec<(usize, usize, Vec<HandoverGap>)> {
        (first..graph.edges.len())
            .step_by(threads)
            .filter_map(|ei| {
                audit_edge(
                    grid,
                    clearance,
                    &sites,
                    ei,
                    &graph.edges[ei].polyline,
                    spacing,
                    margin,
                    cfg,
                    unused_id,
                    markers,
                )
            })
            .collect()
    };
    let mut per_edge: Vec<(usize, usize, Vec<HandoverGap>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (1..threads)
            .map(|first| scope.spawn(move || audit_stride(first)))
            .collect();
        let mut all = audit_stride(0);
        for h in handles {
            match h.join() {
                Ok(part) => all.extend(part),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
        all
    });
    per_edge.sort_by_key(|(ei, _, _)| *ei);
    let mut report = AuditReport {
        handover_margin_m: margin,
        ..AuditReport::default()
    };
    for (_, points, failures) in per_edge {
        report.checked_edges += 1;
        report.checked_points += points;
        report.failures.extend(failures);
    }
    report
}

/// The audit of one edge: `(edge index, points checked, its gaps)`, or `None` when the
/// edge has no sample point.
#[allow(clippy::too_many_arguments)]
fn audit_edge(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    sites: &MarkerSites,
    ei: usize,
    polyline: &[Point2<f64>],
    spacing: f64,
    margin: f64,
    cfg: &AuditConfig,
    unused_id: u32,
    markers: &MarkerDb,
) -> Option<(usize, usize, Vec<HandoverGap>)> {
    let samples = resample(polyline, spacing);
    if samples.points.is_empty() {
        return None;
    }
    let points = samples.points.len();
    let covering: Vec<Vec<u32>> = samples
        .points
        .iter()
        .map(|&p| {
            sites
                .covering(grid, p)
                .into_iter()
                .map(|(id, _)| id)
                .collect()
        })
        .collect();
    let k = ((margin / samples.step_m) - 1e-9).ceil().max(1.0) as usize;
    let ea = EdgeAudit {
        runs: runs_of(&covering),
        samples,
        k,
    };
    let mut failures = Vec::new();
    for br in ea.breaks() {
        let step = ea.samples.step_m;
        let mid = (br.lo + br.hi) / 2;
        let at = if (br.lo + br.hi) % 2 == 0 {
            ea.samples.points[mid]
        } else {
            nalgebra::center(&ea.samples.points[mid], &ea.samples.points[mid + 1])
        };
        let kind = match br.overlap {
            None => GapKind::Uncovered,
            Some(o) => GapKind::ShortOverlap {
                overlap_m: o as f64 * step,
            },
        };
        failures.push(HandoverGap {
            edge: ei,
            at,
            from_m: br.lo as f64 * step,
            to_m: br.hi as f64 * step,
            kind,
            before: br.before,
            after: br.after,
            suggestion: suggest(
                grid,
                clearance,
                &ea,
                &br,
                at,
                cfg,
                unused_id,
                markers.marker_length_m,
            ),
        });
    }
    Some((ei, points, failures))
}

/// A lattice point near `at` whose marker closes the break.
#[allow(clippy::too_many_arguments)]
fn suggest(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    ea: &EdgeAudit,
    br: &Break,
    at: Point2<f64>,
    cfg: &AuditConfig,
    id: u32,
    marker_length_m: f64,
) -> Option<Point2<f64>> {
    let target = grid.cell_at(at)?;
    let res = grid.resolution;
    let step = ((cfg.search_spacing_m / res).round() as i64).max(1);
    let radius = (cfg.search_radius_m.min(cfg.range_m) / res).ceil() as i64;
    let (tx, ty) = (target.0 as i64, target.1 as i64);
    let mut cands: Vec<(i64, f64, f64, Cell)> = Vec::new();
    let mut dy = -radius - (-radius).rem_euclid(step);
    while dy <= radius {
        let mut dx = -radius - (-radius).rem_euclid(step);
        while dx <= radius {
            let (x, y) = (tx + dx, ty + dy);
            if x >= 0 && y >= 0 {
                let cell = (x as usize, y as usize);
                let d = ((dx * dx + dy * dy) as f64).sqrt() * res;
                let c = clearance.at(cell);
                // Range and sight here (cheap); the faces (a layout per cell) only for
                // the candidates tried below.
                if d <= cfg.search_radius_m
                    && grid.is_free(cell)
                    && c >= cfg.candidate_clearance_m
                    && covers(grid, cell, target, cfg.range_m)
                {
                    cands.push(((d / 0.5).floor() as i64, c, d, cell));
                }
            }
            dx += step;
        }
        dy += step;
    }
    cands.sort_by(|a, b| {
        a.0.cmp(&b.0)
            .then(b.1.total_cmp(&a.1))
            .then(a.2.total_cmp(&b.2))
            .then(a.3.cmp(&b.3))
    });
    cands
        .into_iter()
        .take(cfg.max_tries)
        .find_map(|(_, _, _, cell)| {
            let marker = Suggested::new(grid, cell, cfg, marker_length_m);
            if !marker.covers(grid, target) {
                return None;
            }
            let mut runs = ea.runs.clone();
            runs.extend(ea.runs_from(grid, &marker, id));
            runs.sort_by_key(|r| (r.a, r.b, r.id));
            let still = breaks(ea.samples.points.len(), &runs, ea.k)
                .iter()
                .any(|nb| nb.lo <= br.hi && br.lo <= nb.hi);
            (!still).then(|| grid.cell_center(cell))
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edt::clearance_map;
    use crate::graph::{GraphEdge, GraphNode, NodeKind};
    use crate::grid::{FREE, OCCUPIED};
    use crate::markers::{Cuboid, Face};
    use nalgebra::Point3;

    /// A 14 m × 2 m corridor at 0.1 m with walls around, and its centre line as one edge.
    fn corridor() -> (OccupancyGrid, PathGraph) {
        let mut g = OccupancyGrid::new(140, 20, 0.1, [0.0, 0.0], FREE);
        for x in 0..140 {
            g.set((x, 0), OCCUPIED);
            g.set((x, 19), OCCUPIED);
        }
        for y in 0..20 {
            g.set((0, y), OCCUPIED);
            g.set((139, y), OCCUPIED);
        }
        let a = Point2::new(0.55, 1.05);
        let b = Point2::new(13.45, 1.05);
        let node = |p| GraphNode {
            position: p,
            clearance_m: 0.9,
            kind: NodeKind::End,
            component: 0,
        };
        let graph = PathGraph {
            nodes: vec![node(a), node(b)],
            edges: vec![GraphEdge {
                from: 0,
                to: 1,
                polyline: vec![a, Point2::new(7.0, 1.05), b],
                length_m: (b - a).norm(),
                min_clearance_m: 0.9,
            }],
            component_count: 1,
        };
        (g, graph)
    }

    fn db(xs: &[f64]) -> MarkerDb {
        MarkerDb {
            id_reuse_separation_m: None,
            dictionary: "DICT_4X4_50".into(),
            marker_length_m: 0.2,
            cuboids: xs
                .iter()
                .enumerate()
                .map(|(i, &x)| Cuboid {
                    id: i as u32,
                    position: Point3::new(x, 1.05, 2.5),
                    half_depth_m: 0.135,
                    faces: vec![Face {
                        aruco_id: i as u32,
                        normal_yaw_rad: 0.0,
                    }],
                })
                .collect(),
        }
    }

    /// The paper's model: these geometric cases are about range and sight.
    fn paper() -> AuditConfig {
        AuditConfig {
            detection: Detection::paper(),
            ..AuditConfig::default()
        }
    }

    #[test]
    fn the_camera_model_finds_the_blind_stretch_under_a_corridor_cuboid() {
        // Two-face cuboids looking along the corridor: range and sight say the 12 m are
        // covered with a long overlap; the camera sees neither face right under each.
        let (g, graph) = corridor();
        let cm = clearance_map(&g);
        let mut markers = db(&[2.55, 9.55]);
        for c in &mut markers.cuboids {
            c.faces = vec![
                Face {
                    aruco_id: 2 * c.id,
                    normal_yaw_rad: 0.0,
                },
                Face {
                    aruco_id: 2 * c.id + 1,
                    normal_yaw_rad: std::f64::consts::PI,
                },
            ];
        }
        assert!(audit(&g, &cm, &graph, &markers, &paper()).passed());
        let r = audit(&g, &cm, &graph, &markers, &AuditConfig::default());
        let under = |x: f64| {
            r.failures
                .iter()
                .any(|f| f.kind == GapKind::Uncovered && (f.at.x - x).abs() < 0.8)
        };
        assert!(under(2.55) && under(9.55), "{:?}", r.failures);
        // Each gap gets a suggestion, away from the blind cuboid.
        for f in &r.failures {
            let s = f.suggestion.expect("a suggestion");
            assert!((s - f.at).norm() > 0.3, "{f:?}");
        }
    }

    fn run_audit(xs: &[f64]) -> AuditReport {
        let (g, graph) = corridor();
        let cm = clearance_map(&g);
        audit(&g, &cm, &graph, &db(xs), &paper())
    }

    #[test]
    fn overlapping_markers_pass() {
        // 2.55 covers up to 6.8, 9.55 from 5.3 and to the end: 1.5 m of overlap; 0.55..
        let r = run_audit(&[2.55, 9.55]);
        assert!(r.passed(), "{:?}", r.failures);
        assert_eq!(r.checked_edges, 1);
        assert!(r.checked_points >= 129);
    }

    #[test]
    fn short_overlap_is_found_and_the_suggestion_closes_it() {
        // 1.95 covers up to 6.2, 10.35 from 6.1: 0.2 m of overlap < 0.5 m.
        let xs = [1.95, 10.35];
        let r = run_audit(&xs);
        assert_eq!(r.failures.len(), 1, "{:?}", r.failures);
        let gap = &r.failures[0];
        assert_eq!(gap.edge, 0);
        let GapKind::ShortOverlap { overlap_m } = gap.kind else {
            panic!("{:?}", gap.kind);
        };
        assert!(overlap_m < 0.5 && overlap_m > 0.0, "{overlap_m}");
        assert!((gap.at.x - 6.15).abs() < 0.3, "{:?}", gap.at);
        assert_eq!((gap.before, gap.after), (Some(0), Some(1)));
        let s = gap.suggestion.unwrap_or_else(|| panic!("no suggestion"));
        assert!(
            (s - gap.at).norm() < 0.75,
            "{s:?} for a gap at {:?}",
            gap.at
        );
        let fixed = run_audit(&[xs[0], xs[1], s.x]);
        assert!(fixed.passed(), "{:?}", fixed.failures);
        // A larger margin fails the good placement too.
        let (g, graph) = corridor();
        let cm = clearance_map(&g);
        let cfg = AuditConfig {
            handover_margin_m: 2.0,
            ..paper()
        };
        assert!(!audit(&g, &cm, &graph, &db(&[2.55, 9.55]), &cfg).passed());
    }

    #[test]
    fn uncovered_stretch_is_found_and_closed() {
        // 1.05 covers up to 5.3, 11.55 from 7.3: 2 m that no marker sees.
        let xs = [1.05, 11.55];
        let r = run_audit(&xs);
        assert_eq!(r.failures.len(), 1, "{:?}", r.failures);
        let gap = &r.failures[0];
        assert_eq!(gap.kind, GapKind::Uncovered);
        assert!(gap.from_m > 4.5 && gap.to_m < 7.0, "{gap:?}");
        assert!((gap.at.x - 6.3).abs() < 0.3, "{:?}", gap.at);
        let s = gap.suggestion.unwrap_or_else(|| panic!("no suggestion"));
        assert!(run_audit(&[xs[0], xs[1], s.x]).passed());
        // No markers at all: the whole edge is one uncovered gap; one marker mid-way
        // cannot close it, so no suggestion.
        let r = run_audit(&[]);
        assert_eq!(r.failures.len(), 1);
        assert_eq!(r.failures[0].suggestion, None);
        assert_eq!(r.failed_edges(), vec![0]);
    }

    #[test]
    fn pipeline_on_a_synthetic_office() {
        use crate::bundle::{MapBundle, PlacementRecord, Provenance};
        use crate::placement::association::associate;
        use crate::placement::faces::{FaceConfig, marker_db};
        use crate::placement::{Algorithm, Placement};
        use crate::skeleton::{SkeletonConfig, path_graph};
        let grid = crate::synth::office_grid(400, 300, 7);
        let (cm, graph) = path_graph(&grid, &SkeletonConfig::default());
        // A crude placement: free lattice points every 3 m with 0.3 m clearance.
        let mut pts = Vec::new();
        for y in (10..300).step_by(60) {
            for x in (10..400).step_by(60) {
                if grid.is_free((x, y)) && cm.at((x, y)) >= 0.3 {
                    pts.push(grid.cell_center((x, y)));
                }
            }
        }
        assert!(!graph.edges.is_empty() && pts.len() > 10, "{}", pts.len());
        let db = marker_db(&grid, &pts, &FaceConfig::default()).unwrap_or_default();
        assert_eq!(db.cuboids.len(), pts.len());
        let a = associate(&grid, &graph, &db, 4.25, &Detection::paper());
        let r = audit(&grid, &cm, &graph, &db, &paper());
        assert!(!r.failures.is_empty());
        // The same report on one thread and on more threads than cores.
        for threads in [1, 2, 3] {
            let again = audit_threads(&grid, &cm, &graph, &db, &paper(), threads);
            assert_eq!(again, r, "{threads} threads");
        }
        assert_eq!(r.checked_edges, graph.edges.len());
        assert!(
            r.checked_points > graph.edges.len() * 5,
            "{}",
            r.checked_points
        );
        assert!(a.covered_count() > 0);
        for gap in &r.failures {
            if let Some(s) = gap.suggestion {
                assert!(grid.cell_at(s).is_some_and(|c| grid.is_free(c)));
            }
        }
        let placement = Placement {
            algorithm: Algorithm::Better,
            range_m: 4.25,
            markers: Vec::new(),
            coverable_cells: 0,
            covered_cells: 0,
            uncoverable: Vec::new(),
            lower_bound: None,
        };
        let bundle = MapBundle::new(
            Provenance {
                created_at: "2025-01-31T12:00:00Z".into(),
                tool_version: "test".into(),
                source: "office".into(),
                notes: vec![],
            },
            grid,
            graph,
            vec![],
            db,
        )
        .with_placement(PlacementRecord::new(placement, a, r));
        let bytes = bundle.to_json_bytes();
        assert!(bytes.is_ok(), "{bytes:?}");
        let back = bytes.map(|b| MapBundle::from_json_bytes(&b).ok());
        assert_eq!(back.ok().flatten(), Some(bundle));
    }

    #[test]
    fn chain_logic() {
        let run = |id, a, b| Run { id, a, b };
        // Fully covered by one run.
        assert!(breaks(10, &[run(0, 0, 9)], 3).is_empty());
        // Hand-over with 3 samples of overlap: ok; with 2: a break.
        assert!(breaks(10, &[run(0, 0, 5), run(1, 3, 9)], 3).is_empty());
        let b = breaks(10, &[run(0, 0, 5), run(1, 4, 9)], 3);
        assert_eq!(b.len(), 1);
        assert_eq!(b[0].overlap, Some(2));
        // A chain through a middle run.
        assert!(breaks(12, &[run(0, 0, 4), run(1, 2, 8), run(2, 6, 11)], 3).is_empty());
        // A hole, then a short overlap.
        let b = breaks(20, &[run(0, 0, 4), run(1, 7, 12), run(2, 12, 19)], 3);
        assert_eq!(b.len(), 2, "{b:?}");
        assert_eq!((b[0].lo, b[0].hi, b[0].overlap), (5, 6, None));
        assert_eq!(b[1].overlap, Some(1));
        // runs_of splits interrupted coverage of one marker.
        let r = runs_of(&[vec![1], vec![1, 2], vec![2], vec![1]]);
        assert_eq!(r, vec![run(1, 0, 1), run(2, 1, 2), run(1, 3, 3)]);
    }

    #[test]
    fn resampling_keeps_the_ends_and_spacing() {
        let pl = [
            Point2::new(0.0, 0.0),
            Point2::new(1.0, 0.0),
            Point2::new(1.0, 1.0),
        ];
        let s = resample(&pl, 0.3);
        assert_eq!(s.points.len(), 8);
        assert!((s.step_m - 2.0 / 7.0).abs() < 1e-12);
        assert!((s.points[7] - pl[2]).norm() < 1e-12);
        for w in s.points.windows(2) {
            assert!((w[1] - w[0]).norm() <= s.step_m + 1e-12);
        }
        assert_eq!(resample(&pl[..1], 0.3).points.len(), 1);
        assert!(resample(&[], 0.3).points.is_empty());
    }
}
