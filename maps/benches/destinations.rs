//! Checking a destinations file against a map (`destination::resolve_text`): the Willow
//! Garage file of `tests/fixtures/sites/willow/` on its map (when `../shared/data` is
//! there), the same with one more entry in a sealed 3 m × 3 m room cut into the unmapped
//! courtyard (the worst case of an error: each of the ~900 free cells within 2 m is
//! planned to and refused), and 50 places on the 21 000 m² synthetic building (5 cm
//! cells).
//!
//! `cargo bench -p waymark-maps --bench destinations`

use std::fmt::Write;
use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use waymark_maps::destination::{Site, SnapConfig, resolve_text};
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::planner::{Planner, PlannerConfig};
use waymark_maps::{ros, skeleton, synth};

fn bench_on(c: &mut Criterion, name: &str, grid: &OccupancyGrid, texts: &[(&str, String)]) {
    let (clearance, graph) = skeleton::path_graph(grid, &skeleton::SkeletonConfig::default());
    let planner = Planner::with_config(grid, &graph, Some(&clearance), PlannerConfig::default());
    let site = Site::new(grid, &clearance, &graph, &planner);
    let cfg = SnapConfig::default();
    for (case, text) in texts {
        match resolve_text(text, case, &site, &cfg) {
            Ok(r) => eprintln!("{name}/{case}: {} destinations", r.destinations.len()),
            Err(e) => eprintln!("{name}/{case}: {} problems", e.issues.len()),
        }
        c.bench_function(&format!("resolve {name} {case}"), |b| {
            b.iter(|| black_box(resolve_text(black_box(text), case, &site, &cfg)))
        });
    }
}

fn bench_destinations(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let map = root.join("../../shared/data/maps/willow/map.yaml");
    let file = root.join("../tests/fixtures/sites/willow/destinations.yaml");
    match (ros::load_map(&map), std::fs::read_to_string(&file)) {
        (Ok(mut grid), Ok(text)) => {
            // A sealed room in the courtyard (unknown space), x 26–29 m, y 13–16 m.
            for y in 130..160 {
                for x in 260..290 {
                    grid.set((x, y), waymark_maps::grid::FREE);
                }
            }
            let unreachable =
                format!("{text}  - {{name: Cupboard, category: other, position: [27.5, 14.5]}}\n");
            bench_on(
                c,
                "willow",
                &grid,
                &[("13 places", text), ("+ 1 unreachable", unreachable)],
            );
        }
        _ => eprintln!("skipping willow: no map at {}", map.display()),
    }
    let grid = synth::building_m2(21000.0, 0.05, 1);
    let clearance = waymark_maps::edt::clearance_map(&grid);
    // 50 places spread over the building: the first free cell with 0.5 m clearance in
    // each of 50 strides through the cells.
    let mut text = String::from("destinations:\n");
    let stride = grid.len() / 50;
    let mut n = 0;
    for k in 0..50 {
        if let Some(i) = (k * stride..(k + 1) * stride)
            .find(|&i| grid.is_free(grid.cell_of_index(i)) && clearance.dist_m[i] >= 0.5)
        {
            let p = grid.cell_center(grid.cell_of_index(i));
            let _ = writeln!(
                text,
                "  - {{name: Place {k}, category: room, position: [{}, {}]}}",
                p.x, p.y
            );
            n += 1;
        }
    }
    bench_on(
        c,
        "building 21000 m2",
        &grid,
        &[(&format!("{n} places"), text)],
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_destinations
}
criterion_main!(benches);
