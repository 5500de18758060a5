//! Path quality of the planner on the real maps under `shared/data/maps/`.
//!
//! For every map: load it (`ros::load_map`), build the path graph
//! (`skeleton::path_graph`), and plan between random pairs of cells where a person can
//! stand (clearance of at least [`MIN_CLEARANCE_M`]) that are connected through *walkable*
//! space. Walkable means what the skeleton means by it: free cells with a clearance of at
//! least `SkeletonConfig::min_clearance_m` (half a person's width). Every route must
//! - exist (the cells are connected, so the planner must find a way),
//! - cross only free cells (clearance > 0) on every segment,
//! - be at most [`RATIO_BOUND`] × the 8-connected grid A* length over walkable cells plus
//!   [`SLACK_M`].
//!
//! Why walkable and not merely free: the free space of a real map has gaps a few
//! centimetres wide (between chair legs, under doors that are ajar) that an 8-connected
//! A* over free cells squeezes through and a person cannot; the skeleton has no graph
//! there by design. Grid A* over free cells is printed too, for information.
//!
//! The 8-connected grid path overestimates the Euclidean shortest path by up to 8 %, while
//! the planner keeps `PlannerConfig::shortcut_clearance_m` (0.6 m: a blind wearer is
//! guided well clear of wall corners) wherever the space allows, where walkable A* keeps
//! only 0.25 m, and it snaps to a graph in the corridor centre. In a tight spot it may
//! therefore prefer a wider channel over a gap of 0.3–0.4 m beside a wall (seen once on
//! lse-arena: 4.27 m against 3.19 m of A*); the bound leaves room for that with one metre
//! of absolute slack, which matters only for short routes. The distribution of ratios is printed
//! (`cargo test -p waymark-maps --test planning -- --nocapture`).
//!
//! Maps are processed by two named worker threads.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use waymark_maps::grid::{OCCUPIED, OccupancyGrid};
use waymark_maps::planner::{Planner, PlannerConfig, grid_shortest_path_length};
use waymark_maps::{ros, skeleton};

/// Pairs planned per map.
const PAIRS: usize = 50;
/// Start and goal cells keep at least this clearance: a person can stand there.
const MIN_CLEARANCE_M: f64 = 0.3;
/// Start and goal are at least this far apart (straight line).
const MIN_SEPARATION_M: f64 = 1.0;
/// Route length ≤ `RATIO_BOUND` × grid A* + `SLACK_M`.
const RATIO_BOUND: f64 = 1.10;
/// Absolute slack for the snapping legs and for detours around tight gaps, metres.
const SLACK_M: f64 = 1.0;

/// What one map gave.
struct MapReport {
    name: String,
    lines: Vec<String>,
    failures: Vec<String>,
    ratios: Vec<f64>,
    /// Route length over free-space grid A* (for information).
    free_ratios: Vec<f64>,
}

#[test]
fn routes_are_free_and_close_to_the_shortest_on_every_map() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/maps");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        println!("skipping: no map directory at {}", dir.display());
        return;
    };
    let mut maps: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path().join("map.yaml"))
        .filter(|p| p.is_file())
        .collect();
    maps.sort();
    if maps.is_empty() {
        println!("skipping: no map.yaml under {}", dir.display());
        return;
    }
    let queue = Mutex::new(maps);
    let reports = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for w in 0..2 {
            let (queue, reports) = (&queue, &reports);
            std::thread::Builder::new()
                .name(format!("planning-{w}"))
                .spawn_scoped(scope, move || {
                    loop {
                        let next = queue.lock().unwrap().pop();
                        let Some(yaml) = next else { break };
                        let report = check_map(&yaml);
                        reports.lock().unwrap().push(report);
                    }
                })
                .unwrap();
        }
    });
    let mut reports = reports.into_inner().unwrap();
    reports.sort_by(|a, b| a.name.cmp(&b.name));
    let mut all = Vec::new();
    let mut failures = Vec::new();
    for r in &reports {
        println!("== {}", r.name);
        for l in &r.lines {
            println!("   {l}");
        }
        all.extend_from_slice(&r.ratios);
        failures.extend(r.failures.iter().map(|f| format!("{}: {f}", r.name)));
    }
    if !all.is_empty() {
        println!(
            "== all maps, route / walkable grid A*: {}",
            summary(&mut all)
        );
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Plans `PAIRS` random routes on one map and checks them.
fn check_map(yaml: &Path) -> MapReport {
    let name = yaml.parent().and_then(|p| p.file_name()).map_or_else(
        || yaml.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let mut report = MapReport {
        name,
        lines: Vec::new(),
        failures: Vec::new(),
        ratios: Vec::new(),
        free_ratios: Vec::new(),
    };
    let grid = match ros::load_map(yaml) {
        Ok(g) => g,
        Err(e) => {
            report.failures.push(format!("cannot load the map: {e}"));
            return report;
        }
    };
    let t0 = Instant::now();
    let skeleton_config = skeleton::SkeletonConfig::default();
    let (clearance, graph) = skeleton::path_graph(&grid, &skeleton_config);
    let t_graph = t0.elapsed();
    let t0 = Instant::now();
    let planner = Planner::with_config(&grid, &graph, Some(&clearance), PlannerConfig::default());
    let t_planner = t0.elapsed();
    report.lines.push(format!(
        "{}×{} cells at {} m; graph {} nodes, {} edges, {} components, {:.0} m; \
         graph {:.2} s, planner {:.2} s; {} rejected edges",
        grid.width,
        grid.height,
        grid.resolution,
        graph.nodes.len(),
        graph.edges.len(),
        graph.component_count,
        graph.total_length_m(),
        t_graph.as_secs_f64(),
        t_planner.as_secs_f64(),
        planner.rejected_edges()
    ));
    if planner.rejected_edges() > 0 {
        report.failures.push(format!(
            "{} path graph edges cross cells that are not free",
            planner.rejected_edges()
        ));
    }

    // The walkable grid: free cells with less clearance become obstacles.
    let mut walkable_grid = grid.clone();
    for (v, &d) in walkable_grid.data.iter_mut().zip(&clearance.dist_m) {
        if f64::from(d) < skeleton_config.min_clearance_m {
            *v = OCCUPIED;
        }
    }
    let component = components(&walkable_grid);
    // Walkable cells, grouped by component.
    let mut by_component: Vec<Vec<usize>> = Vec::new();
    for (i, &c) in component.iter().enumerate() {
        if c != u32::MAX && f64::from(clearance.dist_m[i]) >= MIN_CLEARANCE_M {
            let c = c as usize;
            if by_component.len() <= c {
                by_component.resize(c + 1, Vec::new());
            }
            by_component[c].push(i);
        }
    }
    let walkable: Vec<usize> = by_component
        .iter()
        .filter(|v| v.len() >= 2)
        .flatten()
        .copied()
        .collect();
    if walkable.is_empty() {
        report.lines.push("no walkable cells".into());
        return report;
    }
    let mut rng = StdRng::seed_from_u64(0x5eed_0001);
    let mut plan_s = 0.0;
    let mut astar_s = 0.0;
    let mut worst_clear = f64::INFINITY;
    let mut pairs = 0;
    let mut attempts = 0;
    while pairs < PAIRS && attempts < PAIRS * 100 {
        attempts += 1;
        let a = walkable[rng.random_range(0..walkable.len())];
        let group = &by_component[component[a] as usize];
        let b = group[rng.random_range(0..group.len())];
        let (ca, cb) = (grid.cell_of_index(a), grid.cell_of_index(b));
        let (pa, pb) = (grid.cell_center(ca), grid.cell_center(cb));
        if (pb - pa).norm() < MIN_SEPARATION_M {
            continue;
        }
        pairs += 1;
        let t0 = Instant::now();
        let Some(reference) = grid_shortest_path_length(&walkable_grid, ca, cb) else {
            report.failures.push(format!(
                "grid A* found no path {ca:?} → {cb:?} in one component"
            ));
            continue;
        };
        astar_s += t0.elapsed().as_secs_f64();
        let free_reference = grid_shortest_path_length(&grid, ca, cb).unwrap_or(f64::NAN);
        let t0 = Instant::now();
        let route = planner.plan(pa, pb);
        plan_s += t0.elapsed().as_secs_f64();
        let route = match route {
            Ok(r) => r,
            Err(e) => {
                report.failures.push(format!(
                    "{pa:.2?} → {pb:.2?} (cells {ca:?} → {cb:?}, grid A* {reference:.2} m): {e}"
                ));
                continue;
            }
        };
        let mut route_clear = f64::INFINITY;
        for w in route.waypoints.windows(2) {
            let walked = grid.cells_on_segment(w[0], w[1], |c| {
                let d = clearance.at(c);
                route_clear = route_clear.min(d);
                grid.is_free(c) && d > 0.0
            });
            if !walked {
                report.failures.push(format!(
                    "{pa:.2?} → {pb:.2?}: segment {:.2?} → {:.2?} leaves free space",
                    w[0], w[1]
                ));
            }
        }
        worst_clear = worst_clear.min(route_clear);
        let ratio = route.length_m / reference;
        report.ratios.push(ratio);
        report.free_ratios.push(route.length_m / free_reference);
        if route.length_m > RATIO_BOUND * reference + SLACK_M {
            report.failures.push(format!(
                "{pa:?} → {pb:?}: route {:.2} m vs walkable grid A* {reference:.2} m \
                 (×{ratio:.3}; free grid A* {free_reference:.2} m), waypoints {:.2?}",
                route.length_m, route.waypoints
            ));
        }
    }
    let mut ratios = report.ratios.clone();
    let mut free_ratios = report.free_ratios.clone();
    report.lines.push(format!(
        "{pairs} pairs: route / walkable grid A*: {}",
        summary(&mut ratios)
    ));
    report.lines.push(format!(
        "route / free grid A*: {}",
        summary(&mut free_ratios)
    ));
    report.lines.push(format!(
        "min route clearance {worst_clear:.3} m; plan {:.2} ms/query, \
         walkable grid A* {:.1} ms/query",
        1e3 * plan_s / pairs.max(1) as f64,
        1e3 * astar_s / pairs.max(1) as f64,
    ));
    report
}

/// "min p10 p50 mean p90 max" of a list of ratios (sorts it).
fn summary(v: &mut [f64]) -> String {
    if v.is_empty() {
        return "no data".into();
    }
    v.sort_by(f64::total_cmp);
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    format!(
        "min {:.3} p10 {:.3} p50 {:.3} mean {mean:.3} p90 {:.3} max {:.3} (n = {})",
        v[0],
        q(0.1),
        q(0.5),
        q(0.9),
        v[v.len() - 1],
        v.len()
    )
}

/// Component label of every free cell (`u32::MAX` for cells that are not free), with the
/// connectivity of `grid_shortest_path_length`: 8 neighbours, a diagonal step only when
/// both cells beside it are free.
fn components(grid: &OccupancyGrid) -> Vec<u32> {
    let (w, h) = (grid.width, grid.height);
    let free = grid.free_mask();
    let mut label = vec![u32::MAX; w * h];
    let mut next = 0u32;
    let mut stack = Vec::new();
    for seed in 0..w * h {
        if !free[seed] || label[seed] != u32::MAX {
            continue;
        }
        label[seed] = next;
        stack.push(seed);
        while let Some(u) = stack.pop() {
            let (x, y) = ((u % w) as i64, (u / w) as i64);
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    let (nx, ny) = (x + dx, y + dy);
                    if (dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64
                    {
                        continue;
                    }
                    let v = ny as usize * w + nx as usize;
                    if !free[v] || label[v] != u32::MAX {
                        continue;
                    }
                    if dx != 0
                        && dy != 0
                        && (!free[y as usize * w + nx as usize]
                            || !free[ny as usize * w + x as usize])
                    {
                        continue;
                    }
                    label[v] = next;
                    stack.push(v);
                }
            }
        }
        next += 1;
    }
    label
}
