//! Writes the benchmark grids as ROS maps (`NAME.pgm` + `NAME.yaml`) so that other tools
//! (`scripts/bench_baseline.py`) load exactly the same data as `benches/maps.rs`:
//! the synthetic offices of 1000² and 4000² cells, the 21 000 m² building, and `willow`
//! as read by our ROS loader (when `../shared/data` is there).
//!
//! Usage: `cargo run --release -p waymark-maps --example dump_synth -- OUTDIR`

use std::path::Path;

use waymark_maps::grid::OccupancyGrid;
use waymark_maps::ros::{load_map, save_map};
use waymark_maps::synth::{building_m2, office_grid};

/// The grids of the benchmarks, by name (the same list as in `benches/maps.rs`).
fn grids() -> Vec<(&'static str, OccupancyGrid)> {
    let mut v = vec![
        ("office1000", office_grid(1000, 1000, 1)),
        ("office4000", office_grid(4000, 4000, 1)),
        ("building21000", building_m2(21_000.0, 0.05, 1)),
    ];
    let willow =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/maps/willow/map.yaml");
    match load_map(&willow) {
        Ok(g) => v.push(("willow", g)),
        Err(e) => eprintln!("skipping willow: {e}"),
    }
    v
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let Some(dir) = std::env::args().nth(1) else {
        eprintln!("usage: dump_synth OUTDIR");
        std::process::exit(2);
    };
    let dir = Path::new(&dir);
    std::fs::create_dir_all(dir)?;
    for (name, g) in grids() {
        let path = save_map(&g, dir, name)?;
        println!(
            "{name}: {}x{} at {} m -> {}",
            g.width,
            g.height,
            g.resolution,
            path.display()
        );
    }
    Ok(())
}
