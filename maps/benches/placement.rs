//! Benchmarks of the whole marker-placement preparation: EDT (clearance map), skeleton
//! and path graph, the paper's placement plus ours and the lower bound
//! ([`better::prepare`]; the bound alone: [`bound::lower_bound`]), faces, association and
//! the hand-over audit. The cover sets and the audit use every core
//! (`WAYMARK_THREADS=1` for one).
//!
//! Grids: `tuw-warehouse032` and `willow` from `../shared/data` (skipped when absent)
//! and the 21 000 m² synthetic building. Small sample sizes: one iteration takes
//! seconds.
//!
//! Run: `cargo bench -p waymark-maps --bench placement`

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use waymark_maps::edt::clearance_map;
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::placement::PlacementConfig;
use waymark_maps::placement::audit::{self, AuditConfig};
use waymark_maps::placement::faces::{self, FaceConfig};
use waymark_maps::placement::{association, better, bound};
use waymark_maps::ros::load_map;
use waymark_maps::skeleton::{SkeletonConfig, path_graph};
use waymark_maps::synth::building_m2;

fn grids() -> Vec<(&'static str, OccupancyGrid)> {
    let mut v = Vec::new();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/maps");
    for name in ["tuw-warehouse032", "willow"] {
        match load_map(&data.join(name).join("map.yaml")) {
            Ok(g) => v.push((name, g)),
            Err(e) => eprintln!("skipping {name} ({e})"),
        }
    }
    v.push(("building21000", building_m2(21_000.0, 0.05, 1)));
    v
}

fn bench(c: &mut Criterion) {
    let skel = SkeletonConfig::default();
    let cfg = PlacementConfig::default();
    for (name, grid) in grids() {
        let mut group = c.benchmark_group(format!("placement/{name}"));
        group.sample_size(10);
        group.warm_up_time(Duration::from_millis(100));
        group.measurement_time(Duration::from_secs(5));
        let cm = clearance_map(&grid);
        group.bench_function("prepare (paper + better)", |b| {
            b.iter(|| better::prepare(black_box(&grid), &cm, &cfg).map(|p| p.better.markers.len()))
        });
        let prep = match better::prepare(&grid, &cm, &cfg) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("{name}: {e}");
                continue;
            }
        };
        group.bench_function("lower_bound", |b| {
            b.iter(|| bound::lower_bound(black_box(&prep.problem), &cfg))
        });
        group.bench_function(
            "whole (EDT + skeleton + placement + bound + faces + association + audit)",
            |b| {
                b.iter(|| {
                    let (cm, graph) = path_graph(black_box(&grid), &skel);
                    // The bound comes with the preparation (the search's own pass).
                    let prep = better::prepare(&grid, &cm, &cfg).ok()?;
                    let lb = prep.bound;
                    let db =
                        faces::marker_db_for(&grid, &prep.better.markers, &FaceConfig::default())
                            .ok()?;
                    let assoc =
                        association::associate(&grid, &graph, &db, cfg.range_m, &cfg.detection);
                    let report = audit::audit(&grid, &cm, &graph, &db, &AuditConfig::default());
                    Some((lb, assoc.covered_count(), report.failures.len()))
                })
            },
        );
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
