//! Marker placement end to end on the demo building: `waymark plan --demo` writes every
//! output and a bundle that round-trips; the chosen markers cover every coverable cell
//! (checked by a brute-force line-of-sight walk written here, not the code under test);
//! `lower bound ≤ better ≤ paper`; bad input fails clearly and writes nothing; `waymark
//! sweep` writes its table and plot.

use std::path::Path;

use waymark::config::Config;
use waymark::plan::{self, MarkerArgs, PlanArgs};
use waymark::sweep::{self, SweepArgs};
use waymark_backends::sim::building::demo_building;
use waymark_maps::bundle::MapBundle;
use waymark_maps::edt;
use waymark_maps::grid::{OCCUPIED, OccupancyGrid, is_free_value};
use waymark_maps::placement::{Candidate, PlacementConfig};
use waymark_pipeline::prepare::{Quiet, Stage, Steps, place};

#[allow(clippy::unwrap_used)] // a test helper
fn place_markers(
    grid: &OccupancyGrid,
    clearance: &waymark_maps::edt::ClearanceMap,
    cfg: &PlacementConfig,
) -> place::PlacementRun {
    let mut quiet = Quiet;
    let mut steps = Steps::new(&mut quiet, &[Stage::Placement, Stage::LowerBound]);
    place::place_markers(grid, clearance, cfg, &mut steps).unwrap()
}

#[test]
fn plan_demo_writes_all_outputs_and_the_bundle_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let args = PlanArgs {
        demo: true,
        out: Some(out.clone()),
        quiet: true,
        ..PlanArgs::default()
    };
    plan::run(&Config::load(None).unwrap(), &args).unwrap();
    for f in [
        "graph.json",
        "plan.png",
        "coverage.png",
        "placement.csv",
        "placement.json",
        "markers-01.svg",
        "summary.txt",
        "demo.waymark.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let bytes = std::fs::read(out.join("demo.waymark.json")).unwrap();
    let bundle = MapBundle::from_json_bytes(&bytes).unwrap();
    let record = bundle
        .placement
        .as_ref()
        .expect("the bundle has its placement");
    assert_eq!(record.placement.markers.len(), bundle.markers.cuboids.len());
    assert!(!bundle.markers.cuboids.is_empty());
    assert_eq!(
        record.placement.covered_cells,
        record.placement.coverable_cells
    );
    assert!(record.placement.lower_bound.is_some());
    assert_eq!(bundle.destinations.len(), 15);
    assert!(
        bundle
            .destinations
            .iter()
            .all(|d| d.nearest_marker.is_some())
    );
    // Round trip: what was read writes back to the same bundle.
    let again = MapBundle::from_json_bytes(&bundle.to_json_bytes().unwrap()).unwrap();
    assert_eq!(again, bundle);

    // The sheet names destinations; one row per cuboid (plus the header).
    let csv = std::fs::read_to_string(out.join("placement.csv")).unwrap();
    assert_eq!(csv.lines().count(), bundle.markers.cuboids.len() + 1);
    assert!(csv.contains("Room 10"), "{csv}");
    let faces: usize = bundle.markers.cuboids.iter().map(|c| c.faces.len()).sum();
    let svgs = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name();
            let n = n.to_str().unwrap();
            n.starts_with("markers-") && n.ends_with(".svg")
        })
        .count();
    assert!(svgs >= 1 && svgs <= faces, "{svgs} pages for {faces} faces");
    let summary = std::fs::read_to_string(out.join("summary.txt")).unwrap();
    for word in ["paper", "better", "lower bound", "audit", "coverage"] {
        assert!(summary.contains(word), "summary lacks {word}:\n{summary}");
    }
}

/// Does the closed square of cell `(x, y)` meet the segment from `a` to `b`? All in
/// doubled coordinates (cell `(x, y)` is `[2x, 2x + 2] × [2y, 2y + 2]`), exactly: the
/// boxes overlap and the segment's line does not leave all four corners strictly on one
/// side (the separating-axis test).
fn segment_meets_cell(a: (i64, i64), b: (i64, i64), x: i64, y: i64) -> bool {
    let (x0, x1, y0, y1) = (2 * x, 2 * x + 2, 2 * y, 2 * y + 2);
    if a.0.max(b.0) < x0 || a.0.min(b.0) > x1 || a.1.max(b.1) < y0 || a.1.min(b.1) > y1 {
        return false;
    }
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let side = |px: i64, py: i64| (dx * (py - a.1) - dy * (px - a.0)).signum();
    let s = [side(x0, y0), side(x1, y0), side(x0, y1), side(x1, y1)];
    !(s.iter().all(|&v| v > 0) || s.iter().all(|&v| v < 0))
}

/// The coverage definition, by brute force: within range (cell centres, squared
/// distance in cells at most ⌊(range / resolution)²⌋) and every cell whose closed square
/// the centre-to-centre segment meets is free.
fn sees(grid: &OccupancyGrid, r2: i64, c: (usize, usize), t: (usize, usize)) -> bool {
    let (cx, cy, tx, ty) = (c.0 as i64, c.1 as i64, t.0 as i64, t.1 as i64);
    if (tx - cx).pow(2) + (ty - cy).pow(2) > r2 {
        return false;
    }
    let (a, b) = ((2 * cx + 1, 2 * cy + 1), (2 * tx + 1, 2 * ty + 1));
    for x in cx.min(tx)..=cx.max(tx) {
        for y in cy.min(ty)..=cy.max(ty) {
            if segment_meets_cell(a, b, x, y)
                && !is_free_value(grid.data[y as usize * grid.width + x as usize])
            {
                return false;
            }
        }
    }
    true
}

#[test]
fn brute_force_sees_agrees_with_simple_cases() {
    let mut g = OccupancyGrid::new(10, 10, 0.1, [0.0, 0.0], 0);
    assert!(sees(&g, 81, (0, 0), (9, 0)));
    assert!(!sees(&g, 80, (0, 0), (9, 0)), "out of range");
    g.set((5, 0), OCCUPIED);
    assert!(!sees(&g, 81, (0, 0), (9, 0)), "a wall on the way");
    // A diagonal through the corner shared by (1, 1) and (2, 2) also touches (1, 2) and
    // (2, 1): a wall there blocks.
    g.set((2, 1), OCCUPIED);
    assert!(!sees(&g, 100, (0, 0), (3, 3)));
    assert!(sees(&g, 100, (0, 1), (0, 5)));
}

#[test]
fn chosen_markers_cover_every_coverable_cell_of_the_demo_building() {
    let b = demo_building();
    let clearance = edt::clearance_map(&b.grid);
    let cfg = PlacementConfig::default();
    let run = place_markers(&b.grid, &clearance, &cfg);
    let r = cfg.range_m / b.grid.resolution;
    let r2 = (r * r + 1e-9).floor() as i64;
    for placement in [&run.better, &run.paper] {
        let markers: Vec<Candidate> = placement.markers.clone();
        let uncoverable: Vec<(usize, usize)> = placement
            .uncoverable
            .iter()
            .map(|p| b.grid.cell_at(*p).unwrap())
            .collect();
        let mut targets = 0;
        let mut missed = Vec::new();
        for y in 0..b.grid.height {
            for x in 0..b.grid.width {
                let i = y * b.grid.width + x;
                let is_target = is_free_value(b.grid.data[i])
                    && f64::from(clearance.dist_m[i]) >= cfg.target_clearance_m - 1e-6;
                if !is_target || uncoverable.contains(&(x, y)) {
                    continue;
                }
                targets += 1;
                let mut by_distance: Vec<&Candidate> = markers.iter().collect();
                let d2 = |c: &Candidate| {
                    (c.cell.0 as i64 - x as i64).pow(2) + (c.cell.1 as i64 - y as i64).pow(2)
                };
                by_distance.sort_by_key(|c| d2(c));
                if !by_distance
                    .iter()
                    .any(|c| sees(&b.grid, r2, c.cell, (x, y)))
                {
                    missed.push((x, y));
                }
            }
        }
        assert!(targets > 40_000, "{targets} targets");
        assert_eq!(
            targets, placement.coverable_cells,
            "{:?}: targets the test finds vs coverable cells reported",
            placement.algorithm
        );
        assert!(
            missed.is_empty(),
            "{:?}: {} cells not covered, first {:?}",
            placement.algorithm,
            missed.len(),
            &missed[..missed.len().min(5)]
        );
    }
}

#[test]
fn bound_at_most_better_at_most_paper_on_the_demo_building() {
    let b = demo_building();
    let clearance = edt::clearance_map(&b.grid);
    for range_m in [2.0, 4.25, 6.0] {
        let cfg = PlacementConfig {
            range_m,
            ..PlacementConfig::default()
        };
        let run = place_markers(&b.grid, &clearance, &cfg);
        let (paper, better, bound) = (
            run.paper.markers.len(),
            run.better.markers.len(),
            run.bound.markers,
        );
        assert!(
            better <= paper,
            "{range_m} m: better {better} > paper {paper}"
        );
        assert!(
            bound <= better,
            "{range_m} m: bound {bound} > better {better}"
        );
        assert!(bound >= 1);
    }
}

#[allow(clippy::unwrap_used)] // a test helper
fn assert_fails_cleanly(args: &PlanArgs, out: &Path, words: &[&str]) {
    let err = plan::run(&Config::load(None).unwrap(), args).unwrap_err();
    let msg = format!("{err:#}");
    for w in words {
        assert!(msg.contains(w), "`{w}` not in: {msg}");
    }
    assert!(!out.exists(), "nothing may be written on bad input: {msg}");
}

#[test]
fn a_map_without_free_cells_is_a_clear_error_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let grid = OccupancyGrid::new(60, 40, 0.05, [0.0, 0.0], OCCUPIED);
    let yaml = waymark_maps::ros::save_map(&grid, dir.path(), "walls").unwrap();
    let out = dir.path().join("out");
    let args = PlanArgs {
        map: Some(yaml.clone()),
        out: Some(out.clone()),
        quiet: true,
        ..PlanArgs::default()
    };
    assert_fails_cleanly(&args, &out, &["no free cells", "walls.yaml"]);
}

#[test]
fn a_range_below_one_cell_is_a_clear_error_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let args = PlanArgs {
        demo: true,
        out: Some(out.clone()),
        quiet: true,
        markers: MarkerArgs {
            range: Some(0.01),
            ..MarkerArgs::default()
        },
        ..PlanArgs::default()
    };
    assert_fails_cleanly(&args, &out, &["smaller than one cell", "demo building"]);
}

#[test]
fn sweep_writes_its_table_and_plot() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let args = SweepArgs {
        demo: true,
        ranges: vec![3.0, 6.0],
        out: Some(out.clone()),
        quiet: true,
        ..SweepArgs::default()
    };
    let cfg = Config::load(None).unwrap();
    if !sweep::font_available() {
        eprintln!(
            "skipping the plot: {} is absent (apt-get install fonts-dejavu-core)",
            sweep::DEJAVU_SANS
        );
        let (rows, _, title) = sweep::compute(&cfg, &args).unwrap();
        assert_eq!(rows.len(), 2);
        assert!(sweep::markdown(&title, &rows).contains("| 3 |"));
        return;
    }
    sweep::run(&cfg, &args).unwrap();
    let table = std::fs::read_to_string(out.join("sweep.md")).unwrap();
    assert!(
        table.contains("| 3 |") && table.contains("| 6 |"),
        "{table}"
    );
    let png = std::fs::read(out.join("sweep.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}
