//! The plan's coverage, re-checked by the camera: along every edge of the path graph (the
//! routes are made of them), the wearer's camera is placed at the sample point, at the
//! helmet's height, looking at the face of the associated cuboid most turned towards it;
//! the frame is rendered and OpenCV's ArUco detector runs on it. Where the plan says a
//! point is covered, the detector must find that face.
//!
//! Two buildings: the demo building as the demo walks it (its hand-spaced cuboids,
//! associated by the detectability model), and a building `waymark plan` placed itself
//! (the Willow Garage office, when the shared maps are present).

use nalgebra::{Point2, Point3};
use waymark_backends::sim::camera::{RenderConfig, looking_at, render_frame};
use waymark_backends::vision::{Detector, DetectorConfig, Intrinsics};
use waymark_maps::bundle::MapBundle;
use waymark_maps::graph::PathGraph;
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::markers::{MarkerDb, world_from_face};
use waymark_maps::placement::association;
use waymark_maps::placement::detection::Detection;
use waymark_maps::placement::tracking_range_m;
use waymark_maps::pointing::best_face;

/// What the camera said about the points the plan covers.
#[derive(Debug, Default)]
struct Check {
    /// Sample points along the edges.
    points: usize,
    /// Of them, covered by the plan.
    covered: usize,
    /// Of the covered, the detector found the associated cuboid's face.
    detected: usize,
    /// The misses: point, cuboid, distance.
    misses: Vec<(Point2<f64>, u32, f64)>,
}

/// Points every `spacing_m` along a polyline, both ends included.
fn resample(line: &[Point2<f64>], spacing_m: f64) -> Vec<Point2<f64>> {
    let mut out: Vec<Point2<f64>> = line.first().copied().into_iter().collect();
    let mut carried = 0.0;
    for w in line.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b - a).norm();
        let mut t = spacing_m - carried;
        while t <= len {
            out.push(a + (b - a) * (t / len));
            t += spacing_m;
        }
        carried = len - (t - spacing_m);
    }
    if let (Some(&last), Some(&end)) = (out.last(), line.last())
        && (end - last).norm() > 1e-9
    {
        out.push(end);
    }
    out
}

#[allow(clippy::unwrap_used)] // a test helper: any failure is the test's
fn check(grid: &OccupancyGrid, graph: &PathGraph, db: &MarkerDb, spacing_m: f64) -> Check {
    let detection = Detection::default();
    let range_m = tracking_range_m(db.marker_length_m);
    let intrinsics = Intrinsics::pinhole(1400.0, 1400.0, 959.5, 539.5);
    let dictionary = db.dictionary.parse().unwrap();
    let mut detector = Detector::new(
        DetectorConfig::new(dictionary, db.marker_length_m),
        &intrinsics,
    )
    .unwrap();
    let render = RenderConfig::default();
    // One polyline per edge, resampled, as a route walks it.
    let lines: Vec<Vec<Point2<f64>>> = graph
        .edges
        .iter()
        .map(|e| resample(&e.polyline, spacing_m))
        .collect();
    let one_graph = PathGraph {
        nodes: Vec::new(),
        edges: graph
            .edges
            .iter()
            .zip(&lines)
            .map(|(e, l)| waymark_maps::graph::GraphEdge {
                polyline: l.clone(),
                ..e.clone()
            })
            .collect(),
        ..graph.clone()
    };
    let assoc = association::associate(grid, &one_graph, db, range_m, &detection);
    let mut out = Check::default();
    for (line, marks) in lines.iter().zip(&assoc.edge_points) {
        for (&p, m) in line.iter().zip(marks) {
            out.points += 1;
            let Some(id) = *m else { continue };
            out.covered += 1;
            let cuboid = db.cuboid(id).unwrap();
            let face = best_face(cuboid, p).unwrap();
            let centre = Point3::from(world_from_face(cuboid, face).translation.vector);
            let eye = Point3::new(p.x, p.y, detection.eye_height_m);
            let camera = looking_at(&eye, &centre);
            let image = render_frame(db, &camera, &intrinsics, &render).unwrap();
            detector.reset_roi();
            let found = detector.detect(&image).unwrap();
            if found
                .iter()
                .any(|d| cuboid.faces.iter().any(|f| f.aruco_id == d.aruco_id))
            {
                out.detected += 1;
            } else {
                out.misses
                    .push((p, id, (cuboid.floor_position() - p).norm()));
            }
        }
    }
    out
}

fn report(name: &str, c: &Check) -> f64 {
    let rate = c.detected as f64 / c.covered.max(1) as f64;
    println!(
        "{name}: {} points along the edges, {} covered by the plan ({:.1} %), the detector \
         found the associated face at {} of them ({:.1} %); misses {:?}",
        c.points,
        c.covered,
        100.0 * c.covered as f64 / c.points.max(1) as f64,
        c.detected,
        100.0 * rate,
        c.misses
    );
    rate
}

#[test]
fn the_demo_buildings_coverage_is_what_the_camera_sees() {
    let bundle = waymark_pipeline::site::demo_bundle(&Default::default());
    let c = check(&bundle.grid, &bundle.graph, &bundle.markers, 0.5);
    let rate = report("demo", &c);
    assert!(c.points > 100, "{c:?}");
    assert!(c.covered as f64 >= 0.99 * c.points as f64, "{c:?}");
    assert!(rate >= 0.97, "{c:?}");
}

#[test]
fn a_placed_buildings_coverage_is_what_the_camera_sees() {
    let Some(path) = crate::sites::willow_bundle() else {
        return;
    };
    let b = MapBundle::from_json_bytes(&std::fs::read(path).unwrap()).unwrap();
    let c = check(&b.grid, &b.graph, &b.markers, 2.0);
    let rate = report("willow", &c);
    assert!(c.points > 100, "{c:?}");
    assert!(c.covered as f64 >= 0.95 * c.points as f64, "{c:?}");
    assert!(rate >= 0.95, "{c:?}");
}
