//! `waymark sweep`: the paper's experiment — markers against tracking range, for the
//! paper's algorithm, ours and the lower bound — as a Markdown table (`sweep.md`) and a
//! line plot (`sweep.png`, drawn with plotters).
//!
//! Decision: the sweep reproduces the paper's experiment, so it counts coverage with the
//! paper's model (range and line of sight) unless `--camera-model` asks for the
//! detectability model (`[placement.detection]`) that `waymark plan` places with. The
//! paper's figures over-claim under corridor cuboids; the comparison with the paper
//! needs its own model.
//!
//! The plot's text is drawn by plotters' pure-Rust `ab_glyph` backend with DejaVu Sans,
//! read at run time from [`DEJAVU_SANS`]; without it the plot fails with an error that
//! says which package to install.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use clap::Args;
use waymark_maps::edt::{self, ClearanceMap};
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::placement::detection::Detection;
use waymark_maps::placement::{LowerBound, PlacementConfig};
use waymark_pipeline::prepare::{PrepareError, Progress, Stage, Steps, place};

use crate::config::Config;
use crate::files::{Bar, write_atomic};
use crate::plan::{self as plan_cmd, load_source};

/// Where the plot's font is read from.
pub const DEJAVU_SANS: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Arguments of `waymark sweep`.
#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    /// The ROS map_server YAML file.
    #[arg(required_unless_present = "demo", conflicts_with = "demo")]
    pub map: Option<PathBuf>,
    /// Sweep the embedded demo building (the paper's 2.16 m corridor).
    #[arg(long)]
    pub demo: bool,
    /// Tracking ranges, metres, comma-separated.
    #[arg(long, value_delimiter = ',', value_parser = plan_cmd::parse_range_m,
          default_value = "1,2,3,4.25,5,6,7")]
    pub ranges: Vec<f64>,
    /// Where to write sweep.md and sweep.png. Default: `./sweep-NAME`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not show a progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Count coverage with the detectability model `waymark plan` uses (faces turned
    /// towards the camera), not the paper's range and line of sight.
    #[arg(long)]
    pub camera_model: bool,
}

impl Default for SweepArgs {
    fn default() -> Self {
        Self {
            map: None,
            demo: true,
            ranges: vec![1.0, 2.0, 3.0, 4.25, 5.0, 6.0, 7.0],
            out: None,
            quiet: true,
            camera_model: false,
        }
    }
}

/// One range of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRow {
    /// Tracking range, metres.
    pub range_m: f64,
    /// Markers of the paper's algorithm.
    pub paper: usize,
    /// Markers of ours.
    pub better: usize,
    /// The lower bound.
    pub bound: LowerBound,
    /// Target cells some candidate sees.
    pub coverable: usize,
    /// Target cells no candidate sees.
    pub uncoverable: usize,
    /// Wall time of the paper's algorithm.
    pub paper_time: Duration,
    /// Wall time of ours (dense candidates, coverage, search).
    pub better_time: Duration,
    /// Wall time of the bound.
    pub bound_time: Duration,
}

/// Places markers at every range.
pub fn sweep(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cfg: &PlacementConfig,
    ranges: &[f64],
    progress: &mut dyn Progress,
) -> Result<Vec<SweepRow>, PrepareError> {
    let planned: Vec<Stage> = ranges
        .iter()
        .flat_map(|_| [Stage::Placement, Stage::LowerBound])
        .collect();
    let mut steps = Steps::new(progress, &planned);
    ranges
        .iter()
        .map(|&range_m| {
            let c = PlacementConfig { range_m, ..*cfg };
            let run = place::place_markers(grid, clearance, &c, &mut steps)?;
            Ok(SweepRow {
                range_m,
                paper: run.paper.markers.len(),
                better: run.better.markers.len(),
                bound: run.bound,
                coverable: run.better.coverable_cells,
                uncoverable: run.better.uncoverable.len(),
                paper_time: run.paper_time,
                better_time: run.better_time,
                bound_time: run.bound_time,
            })
        })
        .collect()
}

/// The sweep as a Markdown table.
pub fn markdown(title: &str, rows: &[SweepRow]) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "### {title}\n");
    let _ = writeln!(
        t,
        "| range m | paper | better | lower bound | better/bound | uncoverable cells | times paper / better / bound |"
    );
    let _ = writeln!(t, "|---:|---:|---:|---:|---:|---:|---|");
    for r in rows {
        let bound = if r.bound.optimal {
            format!("{} (opt.)", r.bound.markers)
        } else {
            format!("{} (LP {:.1})", r.bound.markers, r.bound.lp_value)
        };
        let ratio = if r.bound.markers == 0 {
            "—".to_string()
        } else {
            format!("{:.2}", r.better as f64 / r.bound.markers as f64)
        };
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} / {} / {} |",
            trim_number(r.range_m),
            r.paper,
            r.better,
            bound,
            ratio,
            r.uncoverable,
            secs(r.paper_time),
            secs(r.better_time),
            secs(r.bound_time)
        );
    }
    t
}

fn trim_number(v: f64) -> String {
    let s = format!("{v:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn secs(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s < 10.0 {
        format!("{s:.2} s")
    } else {
        format!("{s:.0} s")
    }
}

/// Registers DejaVu Sans with plotters once (the bytes are leaked: they live as long as
/// the program).
fn register_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let bytes = std::fs::read(DEJAVU_SANS).map_err(|e| {
                format!(
                    "the plot needs the DejaVu Sans font ({e}); install it with \
                     `apt-get install fonts-dejavu-core`: {DEJAVU_SANS}"
                )
            })?;
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, bytes)
                .map_err(|_| format!("{DEJAVU_SANS} is not a font plotters can read"))
        })
        .clone()
        .map_err(|e| anyhow!(e))
}

/// True when the plot's font is installed.
pub fn font_available() -> bool {
    Path::new(DEJAVU_SANS).is_file()
}

/// A plotted line: label, colour, points.
type Series = (&'static str, plotters::style::RGBColor, Vec<(f64, f64)>);

/// The sweep as a line plot: markers against range, one line per algorithm and one for
/// the bound. PNG bytes, `width × height` pixels.
pub fn plot_png(
    title: &str,
    rows: &[SweepRow],
    width: u32,
    height: u32,
) -> anyhow::Result<Vec<u8>> {
    use plotters::prelude::*;
    register_font()?;
    let mut buf = vec![255u8; width as usize * height as usize * 3];
    let err = |e: &dyn std::fmt::Display| anyhow!("cannot draw the sweep plot: {e}");
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let x_max = rows.iter().map(|r| r.range_m).fold(1.0, f64::max) * 1.05 + 0.2;
        let y_max = rows
            .iter()
            .map(|r| r.paper.max(r.better).max(r.bound.markers))
            .max()
            .unwrap_or(1) as f64
            * 1.1
            + 1.0;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 26))
            .margin(18)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(0f64..x_max, 0f64..y_max)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("tracking range (m)")
            .y_desc("markers (cuboids)")
            .label_style(("sans-serif", 17))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .axis_desc_style(("sans-serif", 19))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| err(&e))?;
        let series: [Series; 3] = [
            (
                "paper (Algorithms 1–3)",
                RGBColor(214, 39, 40),
                rows.iter().map(|r| (r.range_m, r.paper as f64)).collect(),
            ),
            (
                "better (ours)",
                RGBColor(31, 119, 180),
                rows.iter().map(|r| (r.range_m, r.better as f64)).collect(),
            ),
            (
                "lower bound",
                RGBColor(60, 60, 60),
                rows.iter()
                    .map(|r| (r.range_m, r.bound.markers as f64))
                    .collect(),
            ),
        ];
        for (label, colour, points) in series {
            chart
                .draw_series(LineSeries::new(points.clone(), colour.stroke_width(3)))
                .map_err(|e| err(&e))?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
                });
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 5, colour.filled())))
                .map_err(|e| err(&e))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(("sans-serif", 18))
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    Ok(waymark_pipeline::render::encode_rgb_png(
        &buf,
        width as usize,
        height as usize,
    )?)
}

/// Runs `waymark sweep`.
pub fn run(cfg: &Config, args: &SweepArgs) -> anyhow::Result<()> {
    let (rows, out, title) = compute(cfg, args)?;
    let table = markdown(&title, &rows);
    let png = plot_png(&title, &rows, 1000, 640)?;
    write_sweep(&out, &table, &png)?;
    write!(std::io::stdout().lock(), "{table}")?;
    crate::outln!("\nwritten    {}", out.display())?;
    Ok(())
}

/// The sweep's rows, the output folder and the title, before anything is written.
pub fn compute(cfg: &Config, args: &SweepArgs) -> anyhow::Result<(Vec<SweepRow>, PathBuf, String)> {
    let map = if args.demo { None } else { args.map.as_deref() };
    if !args.demo && map.is_none() {
        anyhow::bail!("give a map (MAP.yaml) or --demo");
    }
    anyhow::ensure!(
        !args.ranges.is_empty(),
        "give at least one range (--ranges 1,2,4.25)"
    );
    let mut progress = Bar::new(args.quiet);
    progress.message("reading map");
    let source = load_source(map)?;
    progress.message("distance transform");
    let t = Instant::now();
    let clearance = edt::clearance_map(&source.grid);
    tracing::info!("clearance in {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    let placement = PlacementConfig {
        detection: if args.camera_model {
            cfg.placement.detection
        } else {
            Detection::paper()
        },
        ..cfg.placement
    };
    let rows = sweep(
        &source.grid,
        &clearance,
        &placement,
        &args.ranges,
        &mut progress,
    )
    .with_context(|| format!("cannot place markers on {}", source.label))?;
    progress.finish();
    let (free, _, _) = source.grid.census();
    let title = format!(
        "{}: markers vs range ({:.0} m² free, {} m cells)",
        source.name,
        free as f64 * source.grid.cell_area_m2(),
        format!("{:.3}", source.grid.resolution).trim_end_matches('0')
    );
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("sweep-{}", source.name)));
    Ok((rows, out, title))
}

/// Writes sweep.md and sweep.png into `out` (created here).
pub fn write_sweep(out: &Path, table: &str, png: &[u8]) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create output folder {}", out.display()))?;
    write_atomic(&out.join("sweep.md"), table.as_bytes())?;
    write_atomic(&out.join("sweep.png"), png)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(range_m: f64, paper: usize, better: usize, bound: usize) -> SweepRow {
        SweepRow {
            range_m,
            paper,
            better,
            bound: LowerBound {
                markers: bound,
                optimal: bound == better,
                lp_value: bound as f64,
            },
            coverable: 100,
            uncoverable: 0,
            paper_time: Duration::from_millis(12),
            better_time: Duration::from_millis(340),
            bound_time: Duration::from_millis(5),
        }
    }

    #[test]
    fn table_has_a_row_per_range() {
        let t = markdown("demo", &[row(1.0, 40, 30, 30), row(4.25, 12, 9, 8)]);
        assert!(t.contains("| 1 | 40 | 30 | 30 (opt.) | 1.00 |"), "{t}");
        assert!(t.contains("| 4.25 | 12 | 9 | 8 (LP 8.0) | 1.12 |"), "{t}");
        assert_eq!(t.lines().filter(|l| l.starts_with("| ")).count(), 3);
    }

    #[test]
    fn plot_is_a_png() {
        if !font_available() {
            eprintln!("skipping: {DEJAVU_SANS} is absent (apt-get install fonts-dejavu-core)");
            return;
        }
        let png = plot_png("t", &[row(1.0, 40, 30, 30), row(4.25, 12, 9, 8)], 400, 300).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
