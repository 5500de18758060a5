//! Benchmarks of the map preparation: exact EDT, clearance map, skeleton and path graph.
//!
//! Grids: the synthetic office at 1000² and 4000² cells, the 21 000 m² building (NavCog3's
//! site size, 3550 × 2366 cells at 5 cm) and `willow` (a real office, from
//! `../shared/data`, skipped when absent). `scripts/bench_baseline.py` times scipy and
//! scikit-image on the same grids (dumped by `examples/dump_synth.rs`).
//!
//! Run: `cargo bench -p waymark-maps --bench maps`

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use waymark_maps::edt::{clearance_map, squared_edt};
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::ros::load_map;
use waymark_maps::skeleton::{SkeletonConfig, build_graph, path_graph, skeletonize};
use waymark_maps::synth::{building_m2, office_grid};

/// The benchmark grids (the same list as `examples/dump_synth.rs`).
fn grids() -> Vec<(&'static str, OccupancyGrid)> {
    let mut v = Vec::new();
    let willow =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/maps/willow/map.yaml");
    match load_map(&willow) {
        Ok(g) => v.push(("willow", g)),
        Err(e) => eprintln!("skipping willow ({e})"),
    }
    v.push(("office1000", office_grid(1000, 1000, 1)));
    v.push(("building21000", building_m2(21_000.0, 0.05, 1)));
    v.push(("office4000", office_grid(4000, 4000, 1)));
    v
}

fn bench(c: &mut Criterion) {
    let cfg = SkeletonConfig::default();
    for (name, grid) in grids() {
        let big = grid.len() > 2_000_000;
        let mut group = c.benchmark_group(name);
        group.sample_size(10);
        group.warm_up_time(Duration::from_millis(if big { 500 } else { 300 }));
        group.measurement_time(Duration::from_secs(if big { 6 } else { 2 }));

        let obstacle: Vec<bool> = grid.free_mask().iter().map(|f| !f).collect();
        group.bench_function("squared_edt", |b| {
            b.iter(|| squared_edt(black_box(&obstacle), grid.width, grid.height))
        });
        group.bench_function("clearance_map", |b| {
            b.iter(|| clearance_map(black_box(&grid)))
        });
        let cm = clearance_map(&grid);
        group.bench_function("skeletonize", |b| {
            b.iter(|| skeletonize(black_box(&grid), &cm, &cfg))
        });
        let mask = skeletonize(&grid, &cm, &cfg);
        group.bench_function("build_graph", |b| {
            b.iter(|| build_graph(black_box(&grid), &cm, &mask, &cfg))
        });
        group.bench_function("path_graph", |b| {
            b.iter(|| path_graph(black_box(&grid), &cfg))
        });
        let (_, g) = path_graph(&grid, &cfg);
        eprintln!(
            "{name}: {}x{} cells, skeleton {} cells, graph {} nodes / {} edges / {} components, {:.0} m",
            grid.width,
            grid.height,
            mask.iter().filter(|&&m| m).count(),
            g.nodes.len(),
            g.edges.len(),
            g.component_count,
            g.total_length_m()
        );
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
