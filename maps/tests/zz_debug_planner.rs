use nalgebra::Point2;
use std::path::Path;
use waymark_maps::planner::Planner;
use waymark_maps::{ros, skeleton};
#[test]
fn dump() {
    let grid = ros::load_map(Path::new("/work/shared/data/maps/tuw-cave/map.yaml")).unwrap();
    let (c, g) = skeleton::path_graph(&grid, &skeleton::SkeletonConfig::default());
    let p = Planner::with_config(&grid, &g, Some(&c), Default::default());
    let r = p.plan(Point2::new(1.7759999999999998, 2.896000000000001), Point2::new(-0.6879999999999997, -0.6559999999999997)).unwrap();
    let edges: Vec<Vec<[f64; 2]>> = g.edges.iter().map(|e| e.polyline.iter().map(|q| [q.x, q.y]).collect()).collect();
    let route: Vec<[f64; 2]> = r.waypoints.iter().map(|q| [q.x, q.y]).collect();
    let cl: Vec<f64> = g.edges.iter().map(|e| e.min_clearance_m).collect();
    std::fs::write("/tmp/dbg.json", serde_json::to_string(&(edges, route, cl)).unwrap()).unwrap();
}
