//! `waymark map --sim [demo|lab|both] --out DIR`: the paper's mapping run, simulated end
//! to end, and its evaluation (the paper's Table 4).
//!
//! For each site (the demo corridor and the lab with cubicles, `waymark_backends::sim`):
//!
//! 1. a scripted teleop route is driven by the simulated robot; the simulated turret
//!    tracks the operator's marker and the simulated URG-04LX scans
//!    (`waymark_backends::sim::survey::record`: face observations with the paper's
//!    ±15 cm raw noise, "switch marker" stops, laser scans at 10 Hz);
//! 2. the survey solver (`waymark_maps::survey::solve`) turns the observations into the
//!    robot's trajectory and the marker database: the paper's chain of transitions, and
//!    our pose-graph refinement;
//! 3. the scans are integrated into an occupancy grid with those poses, three times:
//!    **raw** (chain markers, the per-frame pose), **smoothed** (chain markers, the
//!    paper's moving average) and **pose graph** (refined markers, smoothed). A scan
//!    whose time has no fresh pose (no marker seen within `max_gap_s`) is skipped, never
//!    mapped with a stale pose;
//! 4. each map is evaluated against the ground-truth grid as the paper does
//!    (`waymark_maps::eval`: threshold, thin, ICP, ADNN, RMSE) and each trajectory
//!    against the true one (ATE). The ground truth is the building's walls as a laser
//!    sees them ([`laser_visible`]: their faces on the floor), and a fourth map built
//!    from the **true poses** is the reference of what the procedure itself costs.
//!
//! The built maps live in the survey's frame (the first marker at the origin, its
//! normal along −y), the truth in the building's. ICP starts from the anchor's known
//! place in the building (`truth_anchor · built_anchor⁻¹`, what an operator would
//! measure once by hand) and refines from there.
//!
//! Written into `--out/SITE/`: `map.yaml` + `map.pgm` + `map.png` (pose-graph variant:
//! the product), `map-raw.*`, `map-smoothed.*`, `map-truth-poses.*`, `markers.json` (the refined marker
//! database), `markers-chain.json`, `truth.yaml` + `truth.pgm` (the laser-visible ground truth, so
//! `waymark eval` can be rerun on the files), `trajectory.csv` (refined),
//! `trajectory-raw.csv`, `trajectory-smoothed.csv`, `truth-trajectory.csv`,
//! `overlay.png`; and `--out/summary.md` with the table. Everything is computed before
//! the first file is written.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use waymark_backends::laser::LaserScan;
use waymark_backends::sim::SimBuilding;
use waymark_backends::sim::survey::{self as sim_survey, SurveyConfig as RecordConfig};
use waymark_maps::angle;
use waymark_maps::eval::icp::rigid_fit;
use waymark_maps::eval::trajectory::{Ate, StampedPose, ate, format_trajectory_csv};
use waymark_maps::eval::{self, Alignment, EvalConfig, MapEval};
use waymark_maps::grid::{FREE_MAX, OCCUPIED_MIN, OccupancyGrid, UNKNOWN};
use waymark_maps::mapping::{Mapper, MappingConfig, MappingStats};
use waymark_maps::markers::MarkerDb;
use waymark_maps::pose::{Pose2, heading, position};
use waymark_maps::ros;
use waymark_maps::scan::Scan2;
use waymark_maps::survey::synthetic::{DriftStats, marker_errors};
use waymark_maps::survey::{self, SurveyConfig, SurveyResult, cuboid_floor_pose, pose_at};

use crate::eval_cmd::{TrajectoryEval, overlay_png};
use crate::files::write_atomic;
use waymark_pipeline::render::Canvas;

/// The simulated sites.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SimSite {
    /// The demo corridor building (158 m², the paper's first site).
    Demo,
    /// The lab with cubicles (167 m², the paper's second site).
    Lab,
    /// Both, one after the other.
    Both,
}

/// One way of turning the survey into poses for the map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// The true poses and markers: the reference, what the evaluation procedure itself
    /// costs (the truth's walls are thinned to their centre lines, the laser sees their
    /// faces).
    Truth,
    /// Chain markers, the per-frame pose (the paper before smoothing).
    Raw,
    /// Chain markers, the paper's moving average.
    Smoothed,
    /// Pose-graph-refined markers, smoothed (ours).
    PoseGraph,
}

impl Variant {
    /// All three, in table order.
    pub const ALL: [Self; 4] = [Self::Truth, Self::Raw, Self::Smoothed, Self::PoseGraph];

    /// The name in tables.
    pub fn label(self) -> &'static str {
        match self {
            Self::Truth => "true poses (reference)",
            Self::Raw => "raw marker poses",
            Self::Smoothed => "smoothed poses",
            Self::PoseGraph => "pose-graph markers",
        }
    }

    /// The file stem suffix (`map{suffix}.yaml`, `trajectory{suffix}.csv`).
    fn suffix(self) -> &'static str {
        match self {
            Self::Truth => "-truth-poses",
            Self::Raw => "-raw",
            Self::Smoothed => "-smoothed",
            Self::PoseGraph => "",
        }
    }

    fn trajectory<'a>(self, r: &'a SurveyResult, truth: &'a [(f64, Pose2)]) -> &'a [(f64, Pose2)] {
        match self {
            Self::Truth => truth,
            Self::Raw => &r.trajectory_raw,
            Self::Smoothed => &r.trajectory_smoothed,
            Self::PoseGraph => &r.trajectory_refined,
        }
    }

    fn markers<'a>(self, r: &'a SurveyResult, truth: &'a MarkerDb) -> &'a MarkerDb {
        match self {
            Self::Truth => truth,
            Self::Raw | Self::Smoothed => &r.markers_chain,
            Self::PoseGraph => &r.markers_refined,
        }
    }
}

/// The result of one variant on one site.
#[derive(Clone, Debug)]
pub struct VariantReport {
    /// Which variant.
    pub variant: Variant,
    /// The map built.
    pub grid: OccupancyGrid,
    /// The mapper's counters.
    pub stats: MappingStats,
    /// Scans skipped for want of a fresh pose.
    pub scans_without_pose: usize,
    /// The map against the ground truth.
    pub map_eval: MapEval,
    /// The trajectory against the truth.
    pub ate: Ate,
    /// The markers against the truth, after the least-squares rigid alignment of the
    /// cuboid centres (as the map's ICP and the trajectory's ATE are aligned).
    pub markers: DriftStats,
    /// The markers against the truth aligned by the anchor alone: the drift accumulated
    /// from the first marker.
    pub markers_from_anchor: DriftStats,
    /// The trajectory, for files.
    pub trajectory: Vec<StampedPose>,
}

/// The result of one site.
#[derive(Clone, Debug)]
pub struct SiteReport {
    /// Site name (`demo`, `lab`).
    pub site: String,
    /// The survey.
    pub survey: SurveyResult,
    /// One per [`Variant::ALL`].
    pub variants: Vec<VariantReport>,
    /// The ground-truth grid.
    pub truth: OccupancyGrid,
    /// The true trajectory.
    pub truth_trajectory: Vec<StampedPose>,
    /// Simulated duration of the run, seconds.
    pub duration_s: f64,
    /// Laser scans recorded.
    pub scans: usize,
    /// Camera frames with at least one marker observation, fraction.
    pub observed_frames: f64,
    /// Wall time of the whole site, seconds.
    pub wall_s: f64,
}

/// The ground truth as a laser can see it: walls reduced to their faces on the free
/// floor (occupied cells with a free 4-neighbour); the inside of a wall, and its far
/// side behind which nothing is walkable, become unknown.
///
/// Thinning the full 15 cm (3-cell) walls, as the procedure would otherwise do, puts
/// the truth on the walls' centre lines while every scan ends on their faces: a perfect
/// map would score about 1.5 cells. On the faces it scores near 0, so the numbers
/// measure the mapping, not the wall thickness.
pub fn laser_visible(grid: &OccupancyGrid) -> OccupancyGrid {
    let (w, h) = (grid.width, grid.height);
    let free = |x: usize, y: usize| (0..=FREE_MAX).contains(&grid.data[y * w + x]);
    let mut out = grid.clone();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if grid.data[i] < OCCUPIED_MIN {
                continue;
            }
            let face = (x > 0 && free(x - 1, y))
                || (x + 1 < w && free(x + 1, y))
                || (y > 0 && free(x, y - 1))
                || (y + 1 < h && free(x, y + 1));
            if !face {
                out.data[i] = UNKNOWN;
            }
        }
    }
    out
}

/// Cuboid errors after the least-squares rigid alignment of the estimated centres to
/// the true ones (cuboids missing from either database are skipped).
pub fn marker_errors_aligned(truth: &MarkerDb, estimate: &MarkerDb) -> DriftStats {
    let pairs: Vec<_> = estimate
        .cuboids
        .iter()
        .filter_map(|e| {
            let t = truth.cuboid(e.id)?;
            Some((cuboid_floor_pose(e), cuboid_floor_pose(t)))
        })
        .collect();
    let points: Vec<_> = pairs
        .iter()
        .map(|(e, t)| (position(e), position(t)))
        .collect();
    let Some(align) = rigid_fit(&points) else {
        return DriftStats::default();
    };
    let mut stats = DriftStats::default();
    for (e, t) in &pairs {
        let e = align * e;
        let dp = (e.translation.vector - t.translation.vector).norm();
        let dh = angle::difference(heading(&e), heading(t)).abs();
        stats.mean_position_m += dp / pairs.len() as f64;
        stats.mean_heading_rad += dh / pairs.len() as f64;
        stats.max_position_m = stats.max_position_m.max(dp);
        stats.max_heading_rad = stats.max_heading_rad.max(dh);
    }
    stats
}

fn stamped(t: &[(f64, Pose2)]) -> Vec<StampedPose> {
    t.iter()
        .map(|&(t_s, pose)| StampedPose { t_s, pose })
        .collect()
}

fn scan2(s: &LaserScan) -> Scan2 {
    Scan2 {
        angle_min_rad: s.angle_min_rad,
        angle_increment_rad: s.angle_increment_rad,
        ranges_m: s.ranges_m.clone(),
    }
}

/// Records, solves, maps and evaluates one site.
pub fn map_site(
    building: &SimBuilding,
    route: &sim_survey::SurveyRoute,
    record_cfg: &RecordConfig,
    mapping: &MappingConfig,
) -> anyhow::Result<SiteReport> {
    let t0 = Instant::now();
    let rec = sim_survey::record(building, route, record_cfg)
        .with_context(|| format!("cannot record the {} survey", route.site))?;
    let survey_cfg = SurveyConfig::default();
    let result = survey::solve(
        &rec.templates,
        &rec.observations,
        &rec.transitions,
        &rec.rig,
        &rec.true_markers.dictionary,
        rec.true_markers.marker_length_m,
        &survey_cfg,
    )
    .with_context(|| format!("cannot solve the {} survey", route.site))?;
    let truth = laser_visible(&building.grid);
    let truth_trajectory = stamped(&rec.truth_trajectory);
    let mut variants = Vec::new();
    for variant in Variant::ALL {
        let trajectory = variant.trajectory(&result, &rec.truth_trajectory);
        let markers = variant.markers(&result, &rec.true_markers);
        let mut mapper = Mapper::new(MappingConfig {
            base_from_laser: rec.base_from_laser,
            ..*mapping
        })?;
        let mut scans_without_pose = 0;
        for s in &rec.scans {
            let Some(pose) = pose_at(trajectory, s.stamp_s, survey_cfg.max_gap_s) else {
                scans_without_pose += 1;
                continue;
            };
            if let Err(e) = mapper.integrate(&scan2(s), &pose, s.stamp_s) {
                tracing::warn!(stamp_s = s.stamp_s, "scan not integrated: {e}");
            }
        }
        let grid = mapper.to_occupancy_grid();
        // Where the anchor really is: the survey frame in the building's.
        let anchor = result.anchor_cuboid;
        let guess = match (rec.true_markers.cuboid(anchor), markers.cuboid(anchor)) {
            (Some(t), Some(e)) => cuboid_floor_pose(t) * cuboid_floor_pose(e).inverse(),
            _ => anyhow::bail!("the anchor cuboid {anchor} is missing from a database"),
        };
        let map_eval = eval::evaluate(
            &grid,
            &truth,
            &EvalConfig {
                alignment: Alignment::FromGuess(guess),
                ..EvalConfig::default()
            },
        )
        .with_context(|| format!("cannot evaluate the {} map ({})", rec.site, variant.label()))?;
        let trajectory = stamped(trajectory);
        let ate = ate(&trajectory, &truth_trajectory)
            .with_context(|| format!("cannot compute the ATE ({})", variant.label()))?;
        let markers_from_anchor = marker_errors(&rec.true_markers, markers, anchor);
        let markers = marker_errors_aligned(&rec.true_markers, markers);
        variants.push(VariantReport {
            variant,
            grid,
            stats: mapper.stats(),
            scans_without_pose,
            map_eval,
            ate,
            markers,
            markers_from_anchor,
            trajectory,
        });
    }
    Ok(SiteReport {
        site: rec.site.clone(),
        observed_frames: rec.observed_frame_fraction(),
        duration_s: rec.duration_s,
        scans: rec.scans.len(),
        survey: result,
        variants,
        truth,
        truth_trajectory,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// The Markdown table of the reports (the paper's Table 4 layout, plus marker errors).
pub fn table(reports: &[SiteReport]) -> String {
    let mut s = String::from(
        "| site | poses | ADNN (cells) | ADNN (m) | RMSE (cells) | ATE (m) | marker error mean / max (m) | drift from the anchor, max (m) | scans mapped / without pose |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for r in reports {
        for v in &r.variants {
            let f = &v.map_eval.forward;
            let cells = |m: f64| m / f.cell_m;
            let _ = writeln!(
                s,
                "| {} | {} | {:.2} | {:.3} | {:.2} | {:.3} | {:.3} / {:.3} | {:.3} | {} / {} |",
                r.site,
                v.variant.label(),
                cells(f.adnn_m),
                f.adnn_m,
                cells(f.rmse_m),
                v.ate.rmse_m,
                v.markers.mean_position_m,
                v.markers.max_position_m,
                v.markers_from_anchor.max_position_m,
                v.stats.scans_integrated,
                v.scans_without_pose,
            );
        }
    }
    s
}

fn site_summary(r: &SiteReport) -> String {
    let c = &r.survey.counts;
    format!(
        "{}: {:.0} s driven, {} scans, {:.0}% of camera frames saw a marker, {} observations \
         ({} used), {} transitions ({} loop closures), {} cuboids, pose graph {} edges \
         ({} transition, {} co-observation, {} sighting); {:.1} s wall",
        r.site,
        r.duration_s,
        r.scans,
        100.0 * r.observed_frames,
        c.observations,
        c.used,
        c.transitions,
        c.loop_closures,
        c.cuboids,
        c.transition_edges + c.co_observation_edges + c.sighting_edges,
        c.transition_edges,
        c.co_observation_edges,
        c.sighting_edges,
        r.wall_s
    )
}

/// Writes one site's files into `dir` (created).
fn write_site(r: &SiteReport, dir: &Path) -> anyhow::Result<()> {
    // Encode everything first.
    let mut pngs = Vec::new();
    for v in &r.variants {
        pngs.push(Canvas::of_grid(&v.grid, 800).encode_png()?);
    }
    let Some(best) = r.variants.iter().find(|v| v.variant == Variant::PoseGraph) else {
        anyhow::bail!("no pose-graph variant");
    };
    let trajectory_eval = TrajectoryEval {
        ate: best.ate.clone(),
        ate_map_aligned: best.ate.clone(),
        estimate: best.trajectory.clone(),
        truth: r.truth_trajectory.clone(),
    };
    let overlay = overlay_png(&best.map_eval, r.truth.resolution, Some(&trajectory_eval))?;
    let markers = serde_json::to_vec_pretty(&r.survey.markers_refined)?;
    let chain = serde_json::to_vec_pretty(&r.survey.markers_chain)?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for (v, png) in r.variants.iter().zip(&pngs) {
        let stem = format!("map{}", v.variant.suffix());
        ros::save_map(&v.grid, dir, &stem)
            .with_context(|| format!("cannot write {stem} into {}", dir.display()))?;
        write_atomic(&dir.join(format!("{stem}.png")), png)?;
        write_atomic(
            &dir.join(format!("trajectory{}.csv", v.variant.suffix())),
            format_trajectory_csv(&v.trajectory).as_bytes(),
        )?;
    }
    ros::save_map(&r.truth, dir, "truth")
        .with_context(|| format!("cannot write truth into {}", dir.display()))?;
    write_atomic(
        &dir.join("truth-trajectory.csv"),
        format_trajectory_csv(&r.truth_trajectory).as_bytes(),
    )?;
    write_atomic(&dir.join("markers.json"), &markers)?;
    write_atomic(&dir.join("markers-chain.json"), &chain)?;
    write_atomic(&dir.join("overlay.png"), &overlay)?;
    Ok(())
}

/// Runs `waymark map --sim`: maps the sites, writes the files and `summary.md`, and
/// returns the reports.
pub fn run(
    site: SimSite,
    out: &Path,
    seed: u64,
    mapping: &MappingConfig,
) -> anyhow::Result<Vec<SiteReport>> {
    let cfg = RecordConfig {
        seed,
        ..RecordConfig::default()
    };
    let mut sites: Vec<(SimBuilding, sim_survey::SurveyRoute)> = Vec::new();
    if matches!(site, SimSite::Demo | SimSite::Both) {
        sites.push((
            waymark_backends::sim::demo_building(),
            sim_survey::demo_route(),
        ));
    }
    if matches!(site, SimSite::Lab | SimSite::Both) {
        sites.push((
            waymark_backends::sim::lab::lab_building(),
            sim_survey::lab_route(),
        ));
    }
    let mut reports = Vec::new();
    for (building, route) in &sites {
        reports.push(map_site(building, route, &cfg, mapping)?);
    }
    let mut summary = String::from("# Simulated mapping runs\n\n");
    for r in &reports {
        let _ = writeln!(summary, "- {}", site_summary(r));
    }
    summary.push('\n');
    summary.push_str(&table(&reports));
    let _ = writeln!(
        summary,
        "\nThe paper's Table 4 (corridor, its method): ADNN 46.37, RMSE 49.18 (pixels of 5 cm), ATE 0.51 m."
    );
    for r in &reports {
        write_site(r, &site_dir(out, &r.site))?;
    }
    write_atomic(&out.join("summary.md"), summary.as_bytes())?;
    crate::outln!("{summary}")?;
    crate::outln!("wrote {}", out.display())?;
    Ok(reports)
}

/// Where `run` writes one site.
pub fn site_dir(out: &Path, site: &str) -> PathBuf {
    out.join(site)
}
