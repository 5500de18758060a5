//! Checks a destinations file against a ROS map and prints what the navigation would get:
//! every destination's approach point, how far it moved from the position, its clearance
//! and the length of the planned route to it from the main part of the path graph; then
//! the warnings, or every problem of the file.
//!
//! `cargo run --release -p waymark-maps --example resolve_destinations -- MAP.yaml DESTINATIONS.yaml`
//!
//! (`waymark plan MAP.yaml --destinations FILE` does this as part of preparing a bundle.)

use std::path::PathBuf;
use std::process::ExitCode;

use waymark_maps::destination::{Site, SnapConfig, resolve_text};
use waymark_maps::planner::{Planner, PlannerConfig};
use waymark_maps::{ros, skeleton};

fn main() -> ExitCode {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [map, file] = args.as_slice() else {
        eprintln!("usage: resolve_destinations MAP.yaml DESTINATIONS.yaml");
        return ExitCode::from(2);
    };
    let grid = match ros::load_map(map) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let text = match std::fs::read_to_string(file) {
        Ok(t) => t,
        Err(e) => {
            eprintln!(
                "error: cannot read the destinations file: {e}: {}",
                file.display()
            );
            return ExitCode::FAILURE;
        }
    };
    let (clearance, graph) = skeleton::path_graph(&grid, &skeleton::SkeletonConfig::default());
    let planner = Planner::with_config(&grid, &graph, Some(&clearance), PlannerConfig::default());
    let site = Site::new(&grid, &clearance, &graph, &planner);
    let label = file.display().to_string();
    let resolved = match resolve_text(&text, &label, &site, &SnapConfig::default()) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    if let Some(r) = site.reference() {
        println!("routes planned from ({:.2}, {:.2})", r.x, r.y);
    }
    println!("| id | position | approach | moved m | clearance m | route m |");
    println!("|---|---|---|---|---|---|");
    for d in &resolved.destinations {
        let a = d.goal();
        let route = site
            .route_to(a)
            .map_or_else(|e| format!("error: {e}"), |r| format!("{:.1}", r.length_m));
        println!(
            "| {} | ({:.2}, {:.2}) | ({:.2}, {:.2}) | {:.2} | {:.2} | {route} |",
            d.id,
            d.position.x,
            d.position.y,
            a.x,
            a.y,
            (a - d.position).norm(),
            clearance.at_point(a),
        );
    }
    for w in &resolved.warnings {
        println!("warning: {w}");
    }
    ExitCode::SUCCESS
}
