//! `waymark plan MAP.yaml` (or `--demo`): a ROS map in; clearance, skeleton, path graph,
//! marker placement (the paper's algorithm, ours and the lower bound), faces,
//! association and hand-over audit out — the bundle, the installer's placement sheet,
//! printable faces and pictures — with a summary of what was found and how long each
//! stage took.
//!
//! Everything is computed before anything is written: on bad input (a map with no free
//! cells, a range shorter than one cell, a problem too large for memory) the command
//! fails naming the map and creates no output folder. Every file is written atomically.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;
use waymark_backends::sim::building::demo_building;
use waymark_backends::store::MapStore;
use waymark_backends::store::dir::DirStore;
use waymark_maps::bundle::{FORMAT_VERSION, MapBundle, PlacementRecord, Provenance};
use waymark_maps::destination::Destination;
use waymark_maps::edt::ClearanceMap;
use waymark_maps::graph::PathGraph;
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::markers::MarkerDb;
use waymark_maps::placement::{PlacementConfig, coverage};
use waymark_maps::{edt, ros, skeleton};

use crate::config::Config;
use crate::place::{self, MarkerArgs, MarkerPlan, PlacementRun};
use crate::render::Canvas;

/// Arguments of `waymark plan`.
#[derive(Args, Debug, Clone, Default)]
pub struct PlanArgs {
    /// The ROS map_server YAML file (its `image:` PGM is read from beside it).
    #[arg(required_unless_present = "demo", conflicts_with = "demo")]
    pub map: Option<PathBuf>,
    /// Plan the embedded demo building instead of a map file (its destinations get
    /// their nearest markers and name the places on the placement sheet).
    #[arg(long)]
    pub demo: bool,
    /// Where to write the outputs. Default: `./plan-NAME` after the map.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not show a progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Marker placement.
    #[command(flatten)]
    pub markers: MarkerArgs,
}

/// A map to work on: from a file or the demo building.
pub struct MapSource {
    /// The bundle name (`willow`, `demo`).
    pub name: String,
    /// How errors name it: `map /path/to/map.yaml` or `the demo building`.
    pub label: String,
    /// The provenance's source.
    pub source: String,
    /// The grid.
    pub grid: OccupancyGrid,
    /// Its destinations (only the demo building has some).
    pub destinations: Vec<Destination>,
}

/// Reads the map file, or builds the demo building when `map` is `None`.
pub fn load_source(map: Option<&Path>) -> anyhow::Result<MapSource> {
    let Some(map) = map else {
        let b = demo_building();
        return Ok(MapSource {
            name: "demo".to_string(),
            label: "the demo building".to_string(),
            source: "waymark demo building (embedded)".to_string(),
            grid: b.grid,
            destinations: b.destinations,
        });
    };
    let grid = ros::load_map(map).with_context(|| "cannot prepare the map".to_string())?;
    Ok(MapSource {
        name: map_name(map),
        label: format!("map {}", map.display()),
        source: map.display().to_string(),
        grid,
        destinations: Vec::new(),
    })
}

/// The name of a map file: its stem, or its folder's name for `map.yaml`.
pub fn map_name(map: &Path) -> String {
    let stem = map
        .file_stem()
        .and_then(|s| s.to_str())
        .map(|s| s.to_string())
        .unwrap_or_else(|| "map".to_string());
    // A map called map.yaml is named after its folder.
    let name = if stem == "map" {
        map.canonicalize()
            .ok()
            .and_then(|p| {
                p.parent()
                    .and_then(|d| d.file_name())
                    .and_then(|s| s.to_str())
                    .map(str::to_string)
            })
            .unwrap_or(stem)
    } else {
        stem
    };
    sanitize(&name)
}

/// A progress bar of `len` steps, or a hidden one.
pub fn progress_bar(len: u64, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(len);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{spinner} [{pos}/{len}] {msg} ({elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    pb.enable_steady_tick(Duration::from_millis(120));
    pb
}

/// What `plan` computed, for the summary and for tests.
pub struct PlanSummary {
    /// The map that was read.
    pub grid: OccupancyGrid,
    /// Its clearance map.
    pub clearance: ClearanceMap,
    /// The path graph.
    pub graph: PathGraph,
    /// The marker placement and what was made from it (absent with `--no-markers`).
    pub markers: Option<(PlacementRun, MarkerPlan)>,
    /// Wall time per stage.
    pub timings: Vec<(&'static str, Duration)>,
}

/// Computes clearance, skeleton and graph of a grid, timing each stage.
pub fn prepare(
    grid: OccupancyGrid,
    cfg: &Config,
    progress: &indicatif::ProgressBar,
) -> PlanSummary {
    let mut timings = Vec::new();
    progress.set_message("distance transform");
    let t = Instant::now();
    let clearance = edt::clearance_map(&grid);
    timings.push(("clearance (EDT)", t.elapsed()));
    progress.inc(1);

    progress.set_message("skeleton");
    let t = Instant::now();
    let mask = skeleton::skeletonize(&grid, &clearance, &cfg.skeleton);
    timings.push(("skeleton", t.elapsed()));
    progress.inc(1);

    progress.set_message("path graph");
    let t = Instant::now();
    let graph = skeleton::build_graph(&grid, &clearance, &mask, &cfg.skeleton);
    timings.push(("graph", t.elapsed()));
    progress.inc(1);
    PlanSummary {
        grid,
        clearance,
        graph,
        markers: None,
        timings,
    }
}

/// The placement settings of a run: the configured ones with the range of the
/// command line.
pub fn placement_config(cfg: &Config, args: &MarkerArgs) -> (PlacementConfig, f64) {
    let (range_m, marker_size_m) = args.range_and_size(cfg.placement.range_m);
    (
        PlacementConfig {
            range_m,
            ..cfg.placement
        },
        marker_size_m,
    )
}

/// Runs `waymark plan`.
pub fn run(cfg: &Config, args: &PlanArgs) -> anyhow::Result<()> {
    let (summary, out, name, source) = compute(cfg, args)?;
    let t = Instant::now();
    let mut summary = summary;
    write_outputs(&summary, &name, &source, &out)?;
    summary.timings.push(("write outputs", t.elapsed()));
    let text = summary_text(&summary, &out);
    print!("{text}");
    write_atomic(&out.join("summary.txt"), text.as_bytes())?;
    Ok(())
}

/// Everything `plan` computes, before anything is written: the summary, the output
/// folder, the bundle name and the map source.
pub fn compute(
    cfg: &Config,
    args: &PlanArgs,
) -> anyhow::Result<(PlanSummary, PathBuf, String, MapSource)> {
    let map = if args.demo { None } else { args.map.as_deref() };
    if !args.demo && map.is_none() {
        anyhow::bail!("give a map (MAP.yaml) or --demo");
    }
    let steps = if args.markers.markers { 12 } else { 5 };
    let progress = progress_bar(steps, args.quiet);

    progress.set_message("reading map");
    let t = Instant::now();
    let source = load_source(map)?;
    let load_time = t.elapsed();
    progress.inc(1);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("plan-{}", source.name)));

    let (pcfg, marker_size_m) = placement_config(cfg, &args.markers);
    if args.markers.markers {
        // Fail before the long stages on a range the grid cannot resolve.
        coverage::range_cells_sq(pcfg.range_m, source.grid.resolution)
            .with_context(|| format!("cannot place markers on {}", source.label))?;
    }

    let mut summary = prepare(source.grid.clone(), cfg, &progress);
    summary.timings.insert(0, ("read map", load_time));

    if args.markers.markers {
        let run = place::place_markers(&summary.grid, &summary.clearance, &pcfg, &progress)
            .with_context(|| format!("cannot place markers on {}", source.label))?;
        summary.timings.extend(run.timings.iter().copied());
        let chosen = run.placement(args.markers.algorithm.algorithm());
        let plan = place::marker_plan(
            &summary.grid,
            &summary.clearance,
            &summary.graph,
            &source.destinations,
            chosen,
            &pcfg,
            marker_size_m,
            &progress,
        )
        .with_context(|| format!("cannot prepare the markers of {}", source.label))?;
        summary.timings.extend(plan.timings.iter().copied());
        summary.markers = Some((run, plan));
    }
    progress.inc(1);
    progress.finish_and_clear();
    let name = source.name.clone();
    Ok((summary, out, name, source))
}

/// Writes every output of `plan` into `out` (created here, after the computation).
pub fn write_outputs(
    s: &PlanSummary,
    name: &str,
    source: &MapSource,
    out: &Path,
) -> anyhow::Result<()> {
    // Encode everything first, then create the folder and write.
    let graph_json =
        serde_json::to_vec_pretty(&s.graph).context("cannot serialise the path graph")?;
    let mut canvas = Canvas::of_grid(&s.grid, 1200);
    canvas.graph(&s.graph);
    if let Some((_, plan)) = &s.markers {
        place::draw_markers(&mut canvas, &plan.db);
    }
    let plan_png = canvas.encode_png()?;

    let mut files: Vec<(String, Vec<u8>)> = vec![
        ("graph.json".to_string(), graph_json),
        ("plan.png".to_string(), plan_png),
    ];
    let (markers, destinations, placement, note) = match &s.markers {
        Some((run, plan)) => {
            let chosen = run.placement(plan.algorithm).clone();
            files.push((
                "placement.csv".to_string(),
                plan.sheet.to_csv().into_bytes(),
            ));
            let json = plan
                .sheet
                .to_json()
                .context("cannot serialise the placement sheet")?;
            files.push(("placement.json".to_string(), json.into_bytes()));
            let coverage = place::coverage_picture(&s.grid, &run.problem, &plan.db);
            files.push(("coverage.png".to_string(), coverage.encode_png()?));
            for (i, page) in plan.pages.iter().enumerate() {
                files.push((
                    format!("markers-{:02}.svg", i + 1),
                    page.clone().into_bytes(),
                ));
            }
            let record = PlacementRecord::new(chosen, plan.association.clone(), plan.audit.clone());
            (
                plan.db.clone(),
                plan.destinations.clone(),
                Some(record),
                format!(
                    "prepared by `waymark plan`: {} cuboids placed by the {:?} algorithm for a \
                     {:.2} m range",
                    plan.db.cuboids.len(),
                    plan.algorithm,
                    plan.range_m
                ),
            )
        }
        None => {
            let mut d = source.destinations.clone();
            for x in &mut d {
                x.nearest_marker = None;
            }
            (
                MarkerDb::default(),
                d,
                None,
                "prepared by `waymark plan --no-markers`; no markers yet".to_string(),
            )
        }
    };
    let bundle = MapBundle {
        format_version: FORMAT_VERSION,
        provenance: Provenance {
            created_at: crate::config::now_rfc3339(),
            tool_version: format!("waymark {}", env!("CARGO_PKG_VERSION")),
            source: source.source.clone(),
            notes: vec![note],
        },
        grid: s.grid.clone(),
        graph: s.graph.clone(),
        destinations,
        markers,
        placement,
    };
    bundle
        .validate()
        .with_context(|| format!("the bundle of {} is not valid", source.label))?;

    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    for (file, bytes) in &files {
        write_atomic(&out.join(file), bytes)?;
    }
    remove_stale_pages(out, s.markers.as_ref().map_or(0, |(_, p)| p.pages.len()));
    DirStore::open(out)
        .and_then(|store| store.save(name, &bundle))
        .with_context(|| format!("cannot save the bundle in {}", out.display()))?;
    Ok(())
}

/// Removes `markers-NN.svg` pages left from an earlier run with more pages.
fn remove_stale_pages(out: &Path, pages: usize) {
    let Ok(entries) = std::fs::read_dir(out) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(f) = file.to_str() else { continue };
        let number = f
            .strip_prefix("markers-")
            .and_then(|r| r.strip_suffix(".svg"))
            .and_then(|n| n.parse::<usize>().ok());
        if number.is_some_and(|n| n > pages || n == 0) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// The summary `plan` prints (and writes as `summary.txt`).
pub fn summary_text(s: &PlanSummary, out: &Path) -> String {
    use std::fmt::Write as _;
    let mut t = String::new();
    let (free, occ, unknown) = s.grid.census();
    let g = &s.graph;
    let _ = writeln!(
        t,
        "map        {} × {} cells at {:.3} m ({:.1} m × {:.1} m)",
        s.grid.width,
        s.grid.height,
        s.grid.resolution,
        s.grid.width as f64 * s.grid.resolution,
        s.grid.height as f64 * s.grid.resolution
    );
    let _ = writeln!(
        t,
        "cells      {free} free ({:.0} m²), {occ} occupied, {unknown} unknown",
        free as f64 * s.grid.cell_area_m2()
    );
    let _ = writeln!(
        t,
        "graph      {} nodes, {} edges, {:.1} m of paths, {} component{}",
        g.nodes.len(),
        g.edges.len(),
        g.total_length_m(),
        g.component_count,
        if g.component_count == 1 { "" } else { "s" }
    );
    if g.component_count > 1 {
        let sizes = g.component_sizes();
        let _ = writeln!(
            t,
            "           component sizes (nodes): {}",
            sizes
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if let Some((run, plan)) = &s.markers {
        for line in place::summary_lines(run, plan) {
            let _ = writeln!(t, "{line}");
        }
    }
    for (stage, d) in &s.timings {
        let _ = writeln!(
            t,
            "time       {stage:<18} {:>9.1} ms",
            d.as_secs_f64() * 1e3
        );
    }
    let total: Duration = s.timings.iter().map(|(_, d)| *d).sum();
    let _ = writeln!(
        t,
        "time       {:<18} {:>9.1} ms",
        "total",
        total.as_secs_f64() * 1e3
    );
    let _ = writeln!(t, "written    {}", out.display());
    t
}

/// Writes bytes to a file atomically: temp file beside it, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let tmp = path.with_extension("tmp");
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.with_context(|| format!("cannot write {}", path.display()))
}

/// A bundle name from free text: letters, digits, `-` and `_` only.
fn sanitize(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect();
    if s.is_empty() { "map".to_string() } else { s }
}
