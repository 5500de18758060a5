//! `waymark plan MAP.yaml`: a ROS map in; clearance, skeleton, path graph, picture and a
//! bundle out, with a summary of what was found and how long each stage took.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;
use waymark_backends::store::MapStore;
use waymark_backends::store::dir::DirStore;
use waymark_maps::bundle::{FORMAT_VERSION, MapBundle, Provenance};
use waymark_maps::graph::PathGraph;
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::markers::MarkerDb;
use waymark_maps::{edt, ros, skeleton};

use crate::config::Config;
use crate::render::Canvas;

/// Arguments of `waymark plan`.
#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The ROS map_server YAML file (its `image:` PGM is read from beside it).
    pub map: PathBuf,
    /// Where to write graph.json, plan.png and the bundle. Default: `./plan-NAME` after the map.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not show a progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// What `plan` computed, for the summary and for tests.
pub struct PlanSummary {
    /// The map that was read.
    pub grid: OccupancyGrid,
    /// The path graph.
    pub graph: PathGraph,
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
        graph,
        timings,
    }
}

/// Runs `waymark plan`.
pub fn run(cfg: &Config, args: &PlanArgs) -> anyhow::Result<()> {
    let stem = args
        .map
        .file_stem()
        .and_then(|s| s.to_str())
        .map(|s| s.to_string())
        .unwrap_or_else(|| "map".to_string());
    // A map called map.yaml is named after its folder.
    let name = if stem == "map" {
        args.map
            .canonicalize()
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
    let name = sanitize(&name);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("plan-{name}")));

    let progress = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let pb = indicatif::ProgressBar::new(5);
        pb.set_style(
            indicatif::ProgressStyle::with_template("{spinner} [{pos}/{len}] {msg} ({elapsed})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        pb.enable_steady_tick(Duration::from_millis(120));
        pb
    };

    progress.set_message("reading map");
    let t = Instant::now();
    let grid = ros::load_map(&args.map).with_context(|| "cannot prepare the map".to_string())?;
    let load_time = t.elapsed();
    progress.inc(1);

    let mut summary = prepare(grid, cfg, &progress);
    summary.timings.insert(0, ("read map", load_time));

    progress.set_message("writing outputs");
    let t = Instant::now();
    std::fs::create_dir_all(&out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    write_outputs(&summary, &name, &args.map, &out)?;
    summary.timings.push(("write outputs", t.elapsed()));
    progress.finish_and_clear();

    print_summary(&summary, &out);
    Ok(())
}

fn write_outputs(s: &PlanSummary, name: &str, source: &Path, out: &Path) -> anyhow::Result<()> {
    let graph_json =
        serde_json::to_vec_pretty(&s.graph).context("cannot serialise the path graph")?;
    write_atomic(&out.join("graph.json"), &graph_json)?;

    let mut canvas = Canvas::of_grid(&s.grid, 1200);
    canvas.graph(&s.graph);
    canvas.save_png(&out.join("plan.png"))?;

    let bundle = MapBundle {
        format_version: FORMAT_VERSION,
        provenance: Provenance {
            created_at: crate::config::now_rfc3339(),
            tool_version: format!("waymark {}", env!("CARGO_PKG_VERSION")),
            source: source.display().to_string(),
            notes: vec!["prepared by `waymark plan`; no markers or destinations yet".to_string()],
        },
        grid: s.grid.clone(),
        graph: s.graph.clone(),
        destinations: Vec::new(),
        markers: MarkerDb::default(),
    };
    DirStore::open(out)
        .and_then(|store| store.save(name, &bundle))
        .with_context(|| format!("cannot save the bundle in {}", out.display()))?;
    Ok(())
}

fn print_summary(s: &PlanSummary, out: &Path) {
    let (free, occ, unknown) = s.grid.census();
    let g = &s.graph;
    println!(
        "map        {} × {} cells at {:.3} m ({:.1} m × {:.1} m)",
        s.grid.width,
        s.grid.height,
        s.grid.resolution,
        s.grid.width as f64 * s.grid.resolution,
        s.grid.height as f64 * s.grid.resolution
    );
    println!(
        "cells      {free} free ({:.0} m²), {occ} occupied, {unknown} unknown",
        free as f64 * s.grid.cell_area_m2()
    );
    println!(
        "graph      {} nodes, {} edges, {:.1} m of paths, {} component{}",
        g.nodes.len(),
        g.edges.len(),
        g.total_length_m(),
        g.component_count,
        if g.component_count == 1 { "" } else { "s" }
    );
    if g.component_count > 1 {
        let sizes = g.component_sizes();
        println!(
            "           component sizes (nodes): {}",
            sizes
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    for (stage, d) in &s.timings {
        println!("time       {stage:<16} {:>9.1} ms", d.as_secs_f64() * 1e3);
    }
    println!("written    {}", out.display());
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
