//! Path queries on the 21 000 m² synthetic building (`synth::building_m2`, 5 cm cells),
//! and one far-apart query on each of the other benchmark grids (synthetic offices of
//! 1000² and 4000² cells, `willow` when `../shared/data` is there).
//!
//! `cargo bench -p waymark-maps --bench planner`. Goal: a query between far-apart points
//! in ≤ 5 ms on the building. Building the planner (once per map) is measured too.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Point2;
use waymark_maps::edt::ClearanceMap;
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::planner::{Planner, PlannerConfig};
use waymark_maps::{skeleton, synth};

/// The free cell centre with at least `min_clear_m` clearance nearest to a corner of the
/// grid (`fx`, `fy` ∈ {0, 1}: which corner).
fn near_corner(
    grid: &OccupancyGrid,
    clear: &ClearanceMap,
    min_clear_m: f64,
    fx: f64,
    fy: f64,
) -> Option<Point2<f64>> {
    let target = (
        (grid.width as f64 - 1.0) * fx,
        (grid.height as f64 - 1.0) * fy,
    );
    (0..grid.len())
        .filter(|&i| {
            grid.is_free(grid.cell_of_index(i)) && f64::from(clear.dist_m[i]) >= min_clear_m
        })
        .map(|i| grid.cell_of_index(i))
        .min_by(|a, b| {
            let da = (a.0 as f64 - target.0).hypot(a.1 as f64 - target.1);
            let db = (b.0 as f64 - target.0).hypot(b.1 as f64 - target.1);
            da.total_cmp(&db)
        })
        .map(|c| grid.cell_center(c))
}

fn bench_planner(c: &mut Criterion) {
    let grid = synth::building_m2(21000.0, 0.05, 1);
    let (clear, graph) = skeleton::path_graph(&grid, &skeleton::SkeletonConfig::default());
    let planner = Planner::with_config(&grid, &graph, Some(&clear), PlannerConfig::default());
    let corners = [(0.0, 0.0), (1.0, 1.0), (0.0, 1.0), (1.0, 0.0)];
    let pts: Vec<Point2<f64>> = corners
        .iter()
        .filter_map(|&(fx, fy)| near_corner(&grid, &clear, 0.5, fx, fy))
        .collect();
    let pairs: Vec<(Point2<f64>, Point2<f64>)> = pts
        .chunks_exact(2)
        .map(|w| (w[0], w[1]))
        .filter(|&(a, b)| match planner.plan(a, b) {
            Ok(r) => {
                eprintln!(
                    "query {a:.1?} → {b:.1?}: {:.1} m route, {} waypoints (straight line {:.1} m)",
                    r.length_m,
                    r.waypoints.len(),
                    (b - a).norm()
                );
                true
            }
            Err(e) => {
                eprintln!("query {a:.1?} → {b:.1?} skipped: {e}");
                false
            }
        })
        .collect();
    eprintln!(
        "building {}×{} cells, graph {} nodes / {} edges / {:.0} m",
        grid.width,
        grid.height,
        graph.nodes.len(),
        graph.edges.len(),
        graph.total_length_m()
    );
    let mut group = c.benchmark_group("planner");
    for (k, &(a, b)) in pairs.iter().enumerate() {
        group.bench_function(format!("plan_21000m2_diagonal_{k}"), |bench| {
            bench.iter(|| planner.plan(black_box(a), black_box(b)))
        });
    }
    // The cost of the parts: without alternative graph paths, and with one round of
    // simplification only.
    let variants = [
        (
            "no_alternatives",
            PlannerConfig {
                alternatives: 0,
                ..PlannerConfig::default()
            },
        ),
        (
            "one_round",
            PlannerConfig {
                simplify_rounds: 1,
                ..PlannerConfig::default()
            },
        ),
    ];
    for (name, config) in variants {
        let p = Planner::with_config(&grid, &graph, Some(&clear), config);
        if let Some(&(a, b)) = pairs.first() {
            if let Ok(r) = p.plan(a, b) {
                eprintln!("{name}: {:.1} m route", r.length_m);
            }
            group.bench_function(format!("plan_21000m2_diagonal_0_{name}"), |bench| {
                bench.iter(|| p.plan(black_box(a), black_box(b)))
            });
        }
    }
    group.sample_size(10);
    group.bench_function("new_21000m2", |bench| {
        bench.iter(|| {
            Planner::with_config(
                black_box(&grid),
                &graph,
                Some(&clear),
                PlannerConfig::default(),
            )
        })
    });
    group.finish();
}

/// One query between the free points nearest two opposite corners of each grid.
fn bench_other_grids(c: &mut Criterion) {
    let mut grids = vec![
        ("office1000", synth::office_grid(1000, 1000, 1)),
        ("office4000", synth::office_grid(4000, 4000, 1)),
    ];
    let willow = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/maps/willow/map.yaml");
    match waymark_maps::ros::load_map(&willow) {
        Ok(g) => grids.push(("willow", g)),
        Err(e) => eprintln!("skipping willow: {e}"),
    }
    let mut group = c.benchmark_group("planner");
    for (name, grid) in &grids {
        let (clear, graph) = skeleton::path_graph(grid, &skeleton::SkeletonConfig::default());
        let planner = Planner::with_config(grid, &graph, Some(&clear), PlannerConfig::default());
        let (Some(a), Some(b)) = (
            near_corner(grid, &clear, 0.5, 0.0, 0.0),
            near_corner(grid, &clear, 0.5, 1.0, 1.0),
        ) else {
            continue;
        };
        match planner.plan(a, b) {
            Ok(r) => eprintln!(
                "{name}: {:.1} m route, {} waypoints",
                r.length_m,
                r.waypoints.len()
            ),
            Err(e) => {
                eprintln!("{name}: query skipped: {e}");
                continue;
            }
        }
        group.bench_function(format!("plan_{name}_diagonal"), |bench| {
            bench.iter(|| planner.plan(black_box(a), black_box(b)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_planner, bench_other_grids);
criterion_main!(benches);
