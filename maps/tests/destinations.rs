//! The destinations file written for a real map: `tests/fixtures/sites/willow/`
//! `destinations.yaml`, for the Willow Garage office floor of `../shared/data/maps/willow/`.
//!
//! The file is read and checked on its own always; with the map (skipped with a message
//! when `../shared/data` is absent) every destination is snapped, and the planner must
//! route to each of them from the main part of the path graph and from every other
//! destination, ending exactly at its approach point.

use std::path::{Path, PathBuf};

use nalgebra::Point2;
use waymark_maps::destination::{Category, DestinationsFile, Site, SnapConfig, resolve_text};
use waymark_maps::planner::{Planner, PlannerConfig};
use waymark_maps::route::Route;
use waymark_maps::{ros, skeleton};

fn fixture() -> (PathBuf, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/sites/willow/destinations.yaml");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    (path, text)
}

/// True when the route ends at `p` (to rounding: the planner's last leg may be rebuilt).
fn ends_at(r: &Route, p: Point2<f64>) -> bool {
    r.goal().is_some_and(|g| (g - p).norm() < 1e-9)
}

#[test]
fn the_willow_file_reads_checks_and_round_trips() {
    let (path, text) = fixture();
    let file = DestinationsFile::parse(&text, &path.display().to_string()).unwrap();
    assert_eq!(file.validate().unwrap(), vec![]);
    let n = file.entries.len();
    assert!((8..=14).contains(&n), "{n} destinations");
    // What the task asks of it: aliases, a pronunciation, a description, both restrooms
    // for "the nearest restroom", numbered rooms, an exit.
    assert!(
        file.entries
            .iter()
            .all(|e| !e.aliases.is_empty() || e.name.starts_with("Room"))
    );
    assert!(file.entries.iter().any(|e| e.pronunciation.is_some()));
    assert!(file.entries.iter().any(|e| e.description.is_some()));
    let restrooms = file
        .entries
        .iter()
        .filter(|e| e.category == Category::Restroom)
        .count();
    assert_eq!(restrooms, 2);
    assert!(file.entries.iter().any(|e| e.category == Category::Exit));
    let back = DestinationsFile::parse(&file.to_yaml(), &file.label).unwrap();
    assert_eq!(back, file);
}

#[test]
fn every_willow_destination_snaps_and_the_planner_routes_to_it() {
    let map = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/maps/willow/map.yaml");
    if !map.is_file() {
        println!("skipping: no map at {}", map.display());
        return;
    }
    let grid = ros::load_map(&map).unwrap();
    let (clearance, graph) = skeleton::path_graph(&grid, &skeleton::SkeletonConfig::default());
    let planner = Planner::with_config(&grid, &graph, Some(&clearance), PlannerConfig::default());
    let site = Site::new(&grid, &clearance, &graph, &planner);
    let cfg = SnapConfig::default();
    let (path, text) = fixture();
    let resolved = resolve_text(&text, &path.display().to_string(), &site, &cfg)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        resolved.warnings,
        vec![],
        "the file snaps without a warning"
    );
    let file = DestinationsFile::parse(&text, "willow").unwrap();
    assert_eq!(resolved.destinations.len(), file.entries.len());
    let from = site.reference().unwrap();
    for d in &resolved.destinations {
        let a = d.approach.unwrap();
        let cell = grid.cell_at(a).unwrap();
        assert!(grid.is_free(cell), "{}: approach {a:?} not free", d.id);
        assert!(
            clearance.at(cell) >= cfg.min_clearance_m - 1e-6,
            "{}: approach {a:?} has {} m clearance",
            d.id,
            clearance.at(cell)
        );
        assert!(
            (a - d.position).norm() <= cfg.max_snap_m,
            "{}: approach {a:?} is {} m from {:?}",
            d.id,
            (a - d.position).norm(),
            d.position
        );
        let r = planner
            .plan(from, d.goal())
            .unwrap_or_else(|e| panic!("{}: {e}", d.id));
        assert!(ends_at(&r, a), "{}: {:?}", d.id, r.goal());
    }
    // From every destination to every other one, as the wearer will walk.
    let mut routes = 0;
    for s in &resolved.destinations {
        for t in &resolved.destinations {
            if s.id == t.id {
                continue;
            }
            let r = planner
                .plan(s.goal(), t.goal())
                .unwrap_or_else(|e| panic!("{} → {}: {e}", s.id, t.id));
            assert!(ends_at(&r, t.goal()), "{} → {}: {:?}", s.id, t.id, r.goal());
            for w in r.waypoints.windows(2) {
                assert!(grid.line_is_free(w[0], w[1]), "{} → {}", s.id, t.id);
            }
            routes += 1;
        }
    }
    let n = resolved.destinations.len();
    assert_eq!(routes, n * (n - 1));
}
