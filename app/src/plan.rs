//! `waymark plan MAP.yaml [--destinations FILE]` (or `--demo`): the front-end of the
//! preparation pipeline ([`waymark_pipeline::prepare`]).
//!
//! It reads the map (and the destinations), runs the pipeline with a progress bar, then
//! writes what came out into `--out`: the bundle (`NAME.waymark.json`, written
//! atomically), `graph.json`, `plan.png`, `coverage.png`, the placement sheet
//! (`placement.csv`, `placement.json`), printable faces (`markers-NN.svg`) and
//! `summary.txt`; with `--store`, the bundle also goes into the configured map store.
//!
//! Everything is computed before anything is written: on bad input (a map with no free
//! cells, a range shorter than one cell, a problem too large for memory) the command
//! fails naming the map and creates no output folder. Every file is written atomically.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::{Args, ValueEnum};
use waymark_backends::sim::building::demo_building;
use waymark_backends::store::dir::SUFFIX;
use waymark_maps::destination::Destination;
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::placement::association::MarkerMatch;
use waymark_maps::placement::{Algorithm, PlacementConfig, tracking_range_m};
use waymark_maps::ros;
use waymark_pipeline::prepare::{
    self, DestinationsInput, MarkerSettings, PrepareConfig, PrepareInput, PreparedBuilding, place,
};

use crate::config::Config;
use crate::files::{Bar, write_atomic};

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
    /// The map's destinations: a YAML file (see `waymark_maps::destination::file`; an
    /// example is `tests/fixtures/sites/willow/destinations.yaml`). Each is snapped to a
    /// point the planner reaches and associated with its nearest marker; every problem
    /// of the file is reported at once, naming the entry.
    #[arg(long, value_name = "FILE", conflicts_with = "demo")]
    pub destinations: Option<PathBuf>,
    /// Where to write the outputs. Default: `./plan-NAME` after the map.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also save the bundle into the configured map store (`[map_store]`), under its
    /// name, so that `waymark demo --map NAME` and `waymark guide --map NAME` find it.
    #[arg(long)]
    pub store: bool,
    /// Do not show a progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Marker placement.
    #[command(flatten)]
    pub markers: MarkerArgs,
}

/// The marker options shared by `waymark plan` and `waymark sweep`.
#[derive(Args, Debug, Clone)]
pub struct MarkerArgs {
    /// Place markers (on by default; `--no-markers` computes the path graph only).
    #[arg(long = "no-markers", action = clap::ArgAction::SetFalse)]
    pub markers: bool,
    /// Side of the printed markers: `20cm`, `200mm`, `0.2m` or `0.2` (metres). The
    /// tracking range follows the paper's measurements, linear in size (10/20/30/40 cm
    /// → 2.1/4.25/6.3/8.5 m). Default: 20 cm.
    #[arg(long, value_parser = parse_marker_size_m, conflicts_with = "range")]
    pub marker_size: Option<f64>,
    /// The markers' tracking range in metres, instead of --marker-size.
    #[arg(long, value_parser = parse_range_m)]
    pub range: Option<f64>,
    /// Which placement goes into the bundle, the sheet and the pictures (the summary
    /// always shows both, and the lower bound).
    #[arg(long, value_enum, default_value_t = AlgorithmArg::Better)]
    pub algorithm: AlgorithmArg,
}

impl Default for MarkerArgs {
    fn default() -> Self {
        Self {
            markers: true,
            marker_size: None,
            range: None,
            algorithm: AlgorithmArg::Better,
        }
    }
}

impl MarkerArgs {
    /// `(range_m, marker_size_m)`: from --range, else --marker-size, else the
    /// configured range (default: a 20 cm marker's 4.25 m).
    pub fn range_and_size(&self, configured_range_m: f64) -> (f64, f64) {
        match (self.range, self.marker_size) {
            (Some(r), _) => (r, r / tracking_range_m(1.0)),
            (None, Some(s)) => (tracking_range_m(s), s),
            (None, None) => (
                configured_range_m,
                configured_range_m / tracking_range_m(1.0),
            ),
        }
    }
}

/// `--algorithm` on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum AlgorithmArg {
    /// Ours: greedy set cover on a denser candidate set, pruning and local search.
    Better,
    /// The paper's Algorithms 1–3.
    Paper,
}

impl AlgorithmArg {
    /// The library's name for it.
    pub fn algorithm(self) -> Algorithm {
        match self {
            AlgorithmArg::Better => Algorithm::Better,
            AlgorithmArg::Paper => Algorithm::Paper,
        }
    }
}

/// Parses a marker side: `20cm`, `200mm`, `0.2m` or a bare number of metres.
pub fn parse_marker_size_m(text: &str) -> Result<f64, String> {
    let t = text.trim().to_ascii_lowercase();
    let (number, scale) = if let Some(n) = t.strip_suffix("mm") {
        (n, 1e-3)
    } else if let Some(n) = t.strip_suffix("cm") {
        (n, 1e-2)
    } else if let Some(n) = t.strip_suffix('m') {
        (n, 1.0)
    } else {
        (t.as_str(), 1.0)
    };
    let v: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("`{text}` is not a length; write e.g. 20cm, 200mm or 0.2m"))?;
    let m = v * scale;
    if !(m.is_finite() && m > 0.0) {
        return Err(format!("marker size `{text}` must be a positive length"));
    }
    if m > 2.0 {
        return Err(format!(
            "a marker of {m} m is implausible; did you mean {v}cm? (a bare number is metres)"
        ));
    }
    Ok(m)
}

/// Parses a tracking range in metres (a positive number, `m` suffix allowed).
pub fn parse_range_m(text: &str) -> Result<f64, String> {
    let t = text.trim();
    let t = t.strip_suffix('m').unwrap_or(t).trim();
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!(
            "range `{text}` must be a positive number of metres"
        )),
    }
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
    /// Its destinations (the demo building's; a map file's come from --destinations).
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

/// The preparation settings of a run: the configuration with the command line's range,
/// marker size and algorithm.
pub fn prepare_config(cfg: &Config, args: &MarkerArgs) -> PrepareConfig {
    let (range_m, marker_size_m) = args.range_and_size(cfg.placement.range_m);
    PrepareConfig {
        skeleton: cfg.skeleton.clone(),
        planner: cfg.planner,
        snap: Default::default(),
        markers: args.markers.then(|| MarkerSettings {
            placement: PlacementConfig {
                range_m,
                ..cfg.placement
            },
            marker_size_m,
            algorithm: args.algorithm.algorithm(),
        }),
        created_at: crate::config::now_rfc3339(),
        tool_version: format!("waymark {}", env!("CARGO_PKG_VERSION")),
    }
}

/// Runs `waymark plan`.
pub fn run(cfg: &Config, args: &PlanArgs) -> anyhow::Result<()> {
    let (mut prepared, out) = compute(cfg, args)?;
    let t = Instant::now();
    write_outputs(&prepared, &out)?;
    if args.store {
        let store = cfg.map_store.open().context("cannot open the map store")?;
        store
            .save(&prepared.name, &prepared.bundle)
            .with_context(|| format!("cannot save {} in the map store", prepared.name))?;
    }
    prepared.timings.push(("write outputs", t.elapsed()));
    let text = summary_text(&prepared, &out);
    write!(std::io::stdout().lock(), "{text}")?;
    write_atomic(&out.join("summary.txt"), text.as_bytes())?;
    Ok(())
}

/// Everything `plan` computes, before anything is written: the prepared building and
/// the output folder.
pub fn compute(cfg: &Config, args: &PlanArgs) -> anyhow::Result<(PreparedBuilding, PathBuf)> {
    let map = if args.demo { None } else { args.map.as_deref() };
    if !args.demo && map.is_none() {
        anyhow::bail!("give a map (MAP.yaml) or --demo");
    }
    let mut bar = Bar::new(args.quiet);
    bar.message("reading map");
    let t = Instant::now();
    let source = load_source(map)?;
    let load_time = t.elapsed();
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("plan-{}", source.name)));
    let label = source.label.clone();
    let destinations = match &args.destinations {
        Some(path) => DestinationsInput::File {
            text: std::fs::read_to_string(path)
                .with_context(|| format!("cannot read the destinations file {}", path.display()))?,
            label: path.display().to_string(),
        },
        None => DestinationsInput::Ready(source.destinations),
    };
    let input = PrepareInput {
        name: source.name,
        label: source.label,
        source: source.source,
        grid: source.grid,
        destinations,
    };
    let mut prepared = prepare::prepare(input, &prepare_config(cfg, &args.markers), &mut bar)
        .with_context(|| format!("cannot prepare {label}"))?;
    bar.finish();
    prepared.timings.insert(0, ("read map", load_time));
    prepared
        .warnings
        .extend(pronunciation_warnings(cfg, &prepared.bundle.destinations));
    Ok((prepared, out))
}

/// The destinations' words the recognizer cannot say, as warnings with the fix; checked
/// against the configured recognizer's pronunciation dictionary when it is on this
/// machine (a note otherwise).
pub fn pronunciation_warnings(
    cfg: &Config,
    destinations: &[waymark_maps::destination::Destination],
) -> Vec<String> {
    if destinations.is_empty() {
        return Vec::new();
    }
    let Some(dict) = cfg.voice.recognizer.dictionary() else {
        return Vec::new(); // Vosk or text: no dictionary of ours to check against
    };
    match waymark_voice::asr::lexicon::Lexicon::load(dict) {
        Ok(lexicon) => lexicon
            .check(destinations)
            .into_iter()
            .map(|u| format!("pronunciation: {u}"))
            .collect(),
        Err(e) => vec![format!(
            "pronunciations not checked: {e} (install pocketsphinx-en-us, or set \
             [voice.recognizer] dict_path)"
        )],
    }
}

/// Writes every output of `plan` into `out` (created here, after the computation).
pub fn write_outputs(p: &PreparedBuilding, out: &Path) -> anyhow::Result<()> {
    // Encode everything first, then create the folder and write.
    let graph_json =
        serde_json::to_vec_pretty(&p.bundle.graph).context("cannot serialise the path graph")?;
    let mut files: Vec<(String, Vec<u8>)> = vec![
        ("graph.json".to_string(), graph_json),
        ("plan.png".to_string(), p.pictures.plan.encode_png()?),
    ];
    if let Some(picture) = &p.pictures.coverage {
        files.push(("coverage.png".to_string(), picture.encode_png()?));
    }
    if let Some(m) = &p.markers {
        files.push((
            "placement.csv".to_string(),
            m.plan.sheet.to_csv().into_bytes(),
        ));
        let json = m
            .plan
            .sheet
            .to_json()
            .context("cannot serialise the placement sheet")?;
        files.push(("placement.json".to_string(), json.into_bytes()));
    }
    for (i, page) in p.pages().iter().enumerate() {
        files.push((
            format!("markers-{:02}.svg", i + 1),
            page.clone().into_bytes(),
        ));
    }
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    for (file, bytes) in &files {
        write_atomic(&out.join(file), bytes)?;
    }
    remove_stale_pages(out, p.pages().len());
    // The output folder is not a map store: the bundle is a plain file there, written
    // atomically like the others (`--store` publishes it as a version).
    let bundle = p
        .bundle
        .to_json_bytes()
        .with_context(|| format!("cannot encode the bundle {}", p.name))?;
    write_atomic(&out.join(format!("{}{SUFFIX}", p.name)), &bundle)?;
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
pub fn summary_text(p: &PreparedBuilding, out: &Path) -> String {
    use std::fmt::Write as _;
    let mut t = String::new();
    let grid = &p.bundle.grid;
    let (free, occ, unknown) = grid.census();
    let g = &p.bundle.graph;
    let _ = writeln!(
        t,
        "map        {} × {} cells at {:.3} m ({:.1} m × {:.1} m)",
        grid.width,
        grid.height,
        grid.resolution,
        grid.width as f64 * grid.resolution,
        grid.height as f64 * grid.resolution
    );
    let _ = writeln!(
        t,
        "cells      {free} free ({:.0} m²), {occ} occupied, {unknown} unknown",
        free as f64 * grid.cell_area_m2()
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
    let _ = writeln!(
        t,
        "places     {} destination{}",
        p.bundle.destinations.len(),
        if p.bundle.destinations.len() == 1 {
            ""
        } else {
            "s"
        }
    );
    if let Some(m) = &p.markers {
        for line in place::summary_lines(&m.run, &m.plan) {
            let _ = writeln!(t, "{line}");
        }
        let far = m
            .plan
            .destination_markers
            .iter()
            .filter(|d| d.how != MarkerMatch::Covering)
            .count();
        if far > 0 {
            let _ = writeln!(
                t,
                "           ({far} destination{} without a covering marker)",
                if far == 1 { "" } else { "s" }
            );
        }
    }
    for w in &p.warnings {
        let _ = writeln!(t, "warning    {w}");
    }
    for (stage, d) in &p.timings {
        let _ = writeln!(
            t,
            "time       {stage:<18} {:>9.1} ms",
            d.as_secs_f64() * 1e3
        );
    }
    let total: Duration = p.timings.iter().map(|(_, d)| *d).sum();
    let _ = writeln!(
        t,
        "time       {:<18} {:>9.1} ms",
        "total",
        total.as_secs_f64() * 1e3
    );
    let _ = writeln!(t, "written    {}", out.display());
    t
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marker_sizes_in_every_unit() {
        for t in ["20cm", "200mm", "0.2m", "0.2", " 20 cm", "20CM"] {
            let m = parse_marker_size_m(t).unwrap();
            assert!((m - 0.2).abs() < 1e-12, "{t}: {m}");
        }
        assert!(parse_marker_size_m("20").unwrap_err().contains("20cm"));
        assert!(parse_marker_size_m("abc").is_err());
        assert!(parse_marker_size_m("-3cm").is_err());
        assert_eq!(parse_range_m("4.25").unwrap(), 4.25);
        assert_eq!(parse_range_m("4.25m").unwrap(), 4.25);
        assert!(parse_range_m("0").is_err());
    }

    #[test]
    fn range_from_size_or_range_or_default() {
        let mut a = MarkerArgs::default();
        assert!(a.markers);
        let (r, s) = a.range_and_size(4.25);
        assert!((r - 4.25).abs() < 1e-12 && (s - 0.2).abs() < 1e-12);
        a.marker_size = Some(0.1);
        assert!((a.range_and_size(4.25).0 - 2.125).abs() < 1e-12);
        a.range = Some(6.0);
        assert_eq!(a.range_and_size(4.25).0, 6.0);
    }
}
