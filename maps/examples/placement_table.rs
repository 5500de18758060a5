//! The placement table of the README: the paper's algorithm, ours and the proven lower
//! bound, with the time per stage, on a synthetic office and the public maps of
//! `../shared/data/maps` (skipped when absent); `WAYMARK_BIG=1` adds the 21 000 m²
//! synthetic building.
//!
//! `cargo run --release -p waymark-maps --example placement_table`

use std::time::Instant;

use waymark_maps::placement::PlacementConfig;
use waymark_maps::placement::bound::lower_bound_report;

fn main() {
    use waymark_maps::edt::clearance_map;
    use waymark_maps::placement::better::prepare;
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/maps");
    let mut grids = vec![(
        "office 600x300 (corridors)",
        waymark_maps::synth::office_grid(600, 300, 1),
    )];
    for name in ["tuw-warehouse008", "tuw-warehouse032", "willow"] {
        match waymark_maps::ros::load_map(&data.join(name).join("map.yaml")) {
            Ok(g) => grids.push((name, g)),
            Err(e) => println!("skip {name}: {e}"),
        }
    }
    if std::env::var_os("WAYMARK_BIG").is_some() {
        grids.push((
            "building 21000 m2",
            waymark_maps::synth::building_m2(21_000.0, 0.05, 1),
        ));
    }
    let cfg = PlacementConfig::default();
    println!(
        "| map | cells | paper | better (winner) | lower bound (optimal) | LP | candidates | EDT s | paper s | coverage s | search s | bound s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, grid) in grids {
        let t = Instant::now();
        let cm = clearance_map(&grid);
        let edt_s = t.elapsed().as_secs_f64();
        let prep = match prepare(&grid, &cm, &cfg) {
            Ok(p) => p,
            Err(e) => {
                println!("| {name} | error: {e} |");
                continue;
            }
        };
        assert!(
            prep.problem.is_covering(
                &prep
                    .better
                    .markers
                    .iter()
                    .filter_map(|m| prep
                        .problem
                        .candidates
                        .iter()
                        .position(|c| c.cell == m.cell))
                    .collect::<Vec<_>>()
            )
        );
        let (lb, st) = lower_bound_report(&prep.problem, &cfg);
        let r = &prep.report;
        println!(
            "| {name} | {} | {} | {} ({:?}) | {} ({}) | {:.2} | {} (+{} dense @ {:.2} m) | {:.3} | {:.2} | {:.2} | {:.2} | {:.2} |",
            grid.len(),
            prep.paper.markers.len(),
            prep.better.markers.len(),
            r.better.winner,
            lb.markers,
            lb.optimal,
            lb.lp_value,
            r.paper_candidates,
            r.dense_candidates,
            r.dense_spacing_m,
            edt_s,
            r.paper_s,
            r.coverage_s,
            r.search_s,
            st.total_s
        );
        println!("    {:?}", r.better);
        println!("    {st:?}");
    }
}
