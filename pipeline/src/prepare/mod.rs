//! **Prepare a building**: an occupancy grid and its destinations in, the prepared
//! building out — the map bundle the wearable navigates on, the installer's placement
//! sheet, the printable marker faces and the pictures, all as data.
//!
//! ```text
//! grid ─► clearance (EDT) ─► skeleton ─► path graph ─┐
//! destinations ───────────────────────────────────────┼─► snapped, checked destinations
//!                 marker placement (paper, ours, bound) ─► faces ─► association ─► audit
//!                 ─► sheet, printable pages, pictures ─► MapBundle
//! ```
//!
//! [`prepare`] is the one entry point. It does no I/O: the caller reads the map and the
//! destinations file and writes what comes out (`waymark plan` writes files; the console
//! shows the pictures; the map server stores the bundle). Progress goes to a
//! [`Progress`] (stages and the fraction done), which may also cancel between stages.
//! Everything is computed before anything is returned, so a failure leaves nothing
//! half-made.

pub mod place;

use std::time::{Duration, Instant};

use waymark_maps::bundle::{BundleError, FORMAT_VERSION, MapBundle, PlacementRecord, Provenance};
use waymark_maps::destination::Destination;
use waymark_maps::destination::file::DestinationsError;
use waymark_maps::destination::snap::{self, Site, SnapConfig};
use waymark_maps::edt::{self, ClearanceMap};
use waymark_maps::graph::PathGraph;
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::markers::MarkerDb;
use waymark_maps::placement::faces::FacesError;
use waymark_maps::placement::print::PrintError;
use waymark_maps::placement::{Algorithm, PlacementConfig, PlacementError, coverage};
use waymark_maps::planner::{Planner, PlannerConfig};
use waymark_maps::skeleton::{self, SkeletonConfig};

use crate::render::{Canvas, Picture, PictureError};
use place::MarkerPlan;

/// The stages of a preparation, in the order they run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Stage {
    /// The clearance map (exact Euclidean distance transform).
    Clearance,
    /// The Voronoi skeleton of free space.
    Skeleton,
    /// The path graph from the skeleton.
    Graph,
    /// Checking and snapping the destinations.
    Destinations,
    /// The paper's placement, the coverage problem and ours.
    Placement,
    /// The lower bound on the number of markers.
    LowerBound,
    /// Faces and the marker database.
    Faces,
    /// Path points and destinations associated with markers.
    Association,
    /// The hand-over audit along the path graph.
    Audit,
    /// The placement sheet and the printable faces.
    Printables,
    /// The pictures.
    Pictures,
}

impl Stage {
    /// What the stage does, for a progress line.
    pub fn label(self) -> &'static str {
        match self {
            Stage::Clearance => "distance transform",
            Stage::Skeleton => "skeleton",
            Stage::Graph => "path graph",
            Stage::Destinations => "destinations",
            Stage::Placement => "placement: paper's algorithm, coverage, ours",
            Stage::LowerBound => "placement: lower bound",
            Stage::Faces => "faces and marker database",
            Stage::Association => "association",
            Stage::Audit => "hand-over audit",
            Stage::Printables => "placement sheet and printable faces",
            Stage::Pictures => "pictures",
        }
    }

    /// A rough share of the whole run's time, for the fraction done (measured on the
    /// public maps: placement and the bound dominate).
    fn weight(self) -> f64 {
        match self {
            Stage::Clearance => 2.0,
            Stage::Skeleton => 6.0,
            Stage::Graph => 2.0,
            Stage::Destinations => 1.0,
            Stage::Placement => 35.0,
            Stage::LowerBound => 40.0,
            Stage::Faces => 2.0,
            Stage::Association => 3.0,
            Stage::Audit => 5.0,
            Stage::Printables => 1.0,
            Stage::Pictures => 3.0,
        }
    }
}

/// Where a preparation reports how far it got, and how it is cancelled.
pub trait Progress {
    /// `stage` starts; `fraction` (0 to 1) of the whole work is done.
    fn stage(&mut self, stage: Stage, fraction: f64);

    /// Asked before every stage: `true` stops the preparation with
    /// [`PrepareError::Cancelled`]. A stage, once started, runs to its end (the longest,
    /// the lower bound, stops at its time limit).
    fn cancelled(&self) -> bool {
        false
    }
}

/// A [`Progress`] that shows nothing and never cancels.
#[derive(Clone, Copy, Debug, Default)]
pub struct Quiet;

impl Progress for Quiet {
    fn stage(&mut self, _: Stage, _: f64) {}
}

/// The stages of one run, reported to a [`Progress`] with the fraction done.
pub struct Steps<'p> {
    progress: &'p mut dyn Progress,
    planned: Vec<Stage>,
    current: Option<Stage>,
    done: f64,
}

impl<'p> Steps<'p> {
    /// The stages `planned`, in order, reported to `progress`.
    pub fn new(progress: &'p mut dyn Progress, planned: &[Stage]) -> Self {
        Self {
            progress,
            planned: planned.to_vec(),
            current: None,
            done: 0.0,
        }
    }

    /// Starts `stage` (ending the one before): checks for cancellation, then reports it.
    pub fn begin(&mut self, stage: Stage) -> Result<(), PrepareError> {
        if let Some(previous) = self.current.take() {
            self.done += previous.weight();
        }
        if self.progress.cancelled() {
            return Err(PrepareError::Cancelled { stage });
        }
        let total: f64 = self.planned.iter().map(|s| s.weight()).sum();
        let fraction = if total > 0.0 {
            (self.done / total).clamp(0.0, 1.0)
        } else {
            0.0
        };
        self.current = Some(stage);
        self.progress.stage(stage, fraction);
        Ok(())
    }
}

/// What to prepare: the grid, where it came from and its destinations.
#[derive(Clone, Debug)]
pub struct PrepareInput {
    /// The bundle's name (`willow`, `demo`): a valid map-store name.
    pub name: String,
    /// How errors name the input: `map /path/map.yaml`, `the demo building`.
    pub label: String,
    /// The provenance's source (a path, `waymark demo building (embedded)`).
    pub source: String,
    /// The occupancy grid (ROS conventions).
    pub grid: OccupancyGrid,
    /// The named places.
    pub destinations: DestinationsInput,
}

/// Where the destinations of a preparation come from.
#[derive(Clone, Debug, PartialEq)]
pub enum DestinationsInput {
    /// Destinations made in code, used as they are (the demo building's, each with its
    /// approach point).
    Ready(Vec<Destination>),
    /// The text of a destinations file (`waymark_maps::destination::file` documents the
    /// format), read by the front-end: checked, and each destination snapped to an
    /// approach point the planner reaches; every problem of the file is reported at once.
    File {
        /// The file's text.
        text: String,
        /// How messages name the file (its path).
        label: String,
    },
}

/// Marker placement settings of a preparation.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerSettings {
    /// Range, clearances, time limits.
    pub placement: PlacementConfig,
    /// Side of the printed markers, metres.
    pub marker_size_m: f64,
    /// Whose placement goes into the bundle.
    pub algorithm: Algorithm,
}

/// How to prepare.
#[derive(Clone, Debug)]
pub struct PrepareConfig {
    /// Skeleton and path graph.
    pub skeleton: SkeletonConfig,
    /// The planner the wearable will use: destinations are snapped to points it reaches.
    pub planner: PlannerConfig,
    /// How far and how destinations are snapped.
    pub snap: SnapConfig,
    /// Marker placement; `None` prepares the path graph only (no markers yet).
    pub markers: Option<MarkerSettings>,
    /// The provenance's time (RFC 3339 UTC): the library has no clock.
    pub created_at: String,
    /// The provenance's tool, e.g. `waymark 0.1.0`.
    pub tool_version: String,
}

/// Why a preparation failed. Nothing was produced.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PrepareError {
    /// The grid has no free cell (nothing to navigate). Fix or replace the map.
    #[error("{label} has no free cells")]
    NoFreeCells {
        /// The input's label.
        label: String,
    },
    /// The destinations file has problems (every one is listed: syntax, keys, names,
    /// places in walls or too far from anywhere the planner reaches). Fix the file.
    #[error("the destinations do not fit {label}")]
    Destinations {
        /// The input's label.
        label: String,
        /// Every problem of the file.
        #[source]
        source: DestinationsError,
    },
    /// Marker placement cannot run on this grid with these settings (range below one
    /// cell, no targets, a problem too large for memory …); the source says which. Change
    /// the settings or the map.
    #[error("cannot place markers on {label}")]
    Placement {
        /// The input's label.
        label: String,
        /// What placement said.
        #[source]
        source: PlacementError,
    },
    /// The cuboids could not be given faces (more faces than the dictionaries hold).
    #[error("cannot give the cuboids their faces")]
    Faces(#[source] FacesError),
    /// The printable faces could not be laid out.
    #[error("cannot lay out the printable faces")]
    Print(#[source] PrintError),
    /// A face could not be drawn (an id outside its dictionary: a bug).
    #[error("cannot draw face {aruco_id} of {dictionary}")]
    FaceDrawing {
        /// The face's id.
        aruco_id: u32,
        /// Its dictionary.
        dictionary: String,
    },
    /// A picture could not be encoded.
    #[error("cannot draw the pictures")]
    Picture(#[source] PictureError),
    /// The prepared bundle failed its own consistency check (a bug, or destinations
    /// that contradict each other).
    #[error("the bundle of {label} is not valid")]
    Bundle {
        /// The input's label.
        label: String,
        /// What the check said.
        #[source]
        source: BundleError,
    },
    /// [`Progress::cancelled`] said stop before `stage`.
    #[error("the preparation was cancelled before {}", stage.label())]
    Cancelled {
        /// The stage that did not start.
        stage: Stage,
    },
}

impl PrepareError {
    /// Placement failed on `label`.
    fn placement(label: &str) -> impl FnOnce(PlacementError) -> PrepareError + '_ {
        move |source| PrepareError::Placement {
            label: label.to_owned(),
            source,
        }
    }
}

/// The pictures of a preparation.
#[derive(Clone, Debug)]
pub struct Pictures {
    /// The map with its path graph and the markers, numbered.
    pub plan: Picture,
    /// Every target cell tinted by the marker that covers it; absent without markers.
    pub coverage: Option<Picture>,
}

/// What placement produced, kept for the summary (the coverage problem itself is
/// dropped once its picture is drawn: it is the largest structure of the run).
pub struct MarkerOutcome {
    /// Paper, ours and the bound, with counts and timings.
    pub run: place::PlacementSummary,
    /// The chosen placement's database, association, audit, sheet and pages.
    pub plan: MarkerPlan,
}

/// The prepared building, as data.
pub struct PreparedBuilding {
    /// The bundle's name.
    pub name: String,
    /// The bundle: grid, graph, destinations, markers, placement, provenance.
    pub bundle: MapBundle,
    /// The clearance map of the grid (for displays).
    pub clearance: ClearanceMap,
    /// The marker placement and what was made from it; `None` without markers.
    pub markers: Option<MarkerOutcome>,
    /// The pictures.
    pub pictures: Pictures,
    /// Things the operator should know that did not stop the preparation.
    pub warnings: Vec<String>,
    /// Wall time per stage.
    pub timings: Vec<(&'static str, Duration)>,
}

impl PreparedBuilding {
    /// The printable faces, one SVG document per page (none without markers).
    pub fn pages(&self) -> &[String] {
        self.markers.as_ref().map_or(&[], |m| &m.plan.pages)
    }
}

/// Clearance, skeleton and path graph of a grid (the first three stages).
pub fn path_graph(
    grid: &OccupancyGrid,
    cfg: &SkeletonConfig,
    steps: &mut Steps<'_>,
    timings: &mut Vec<(&'static str, Duration)>,
) -> Result<(ClearanceMap, PathGraph), PrepareError> {
    steps.begin(Stage::Clearance)?;
    let t = Instant::now();
    let clearance = edt::clearance_map(grid);
    timings.push(("clearance (EDT)", t.elapsed()));

    steps.begin(Stage::Skeleton)?;
    let t = Instant::now();
    let mask = skeleton::skeletonize(grid, &clearance, cfg);
    timings.push(("skeleton", t.elapsed()));

    steps.begin(Stage::Graph)?;
    let t = Instant::now();
    let graph = skeleton::build_graph(grid, &clearance, &mask, cfg);
    timings.push(("graph", t.elapsed()));
    Ok((clearance, graph))
}

/// The stages a preparation with these settings runs.
pub fn stages(cfg: &PrepareConfig) -> Vec<Stage> {
    let mut s = vec![
        Stage::Clearance,
        Stage::Skeleton,
        Stage::Graph,
        Stage::Destinations,
    ];
    if cfg.markers.is_some() {
        s.extend([
            Stage::Placement,
            Stage::LowerBound,
            Stage::Faces,
            Stage::Association,
            Stage::Audit,
            Stage::Printables,
        ]);
    }
    s.push(Stage::Pictures);
    s
}

/// Prepares a building (see the [module docs](self)).
pub fn prepare(
    input: PrepareInput,
    cfg: &PrepareConfig,
    progress: &mut dyn Progress,
) -> Result<PreparedBuilding, PrepareError> {
    let PrepareInput {
        name,
        label,
        source,
        grid,
        destinations,
    } = input;
    let planned = stages(cfg);
    let mut steps = Steps::new(progress, &planned);
    let mut timings = Vec::new();
    let mut warnings = Vec::new();

    let (free, _, _) = grid.census();
    if free == 0 {
        return Err(PrepareError::NoFreeCells { label });
    }
    if let Some(m) = &cfg.markers {
        // Fail before the long stages on a range the grid cannot resolve.
        coverage::range_cells_sq(m.placement.range_m, grid.resolution)
            .map_err(PrepareError::placement(&label))?;
    }

    let (clearance, graph) = path_graph(&grid, &cfg.skeleton, &mut steps, &mut timings)?;

    steps.begin(Stage::Destinations)?;
    let t = Instant::now();
    let destinations = match destinations {
        DestinationsInput::Ready(d) => d,
        DestinationsInput::File { text, label: file } => {
            let planner = Planner::with_config(&grid, &graph, Some(&clearance), cfg.planner);
            let site = Site::new(&grid, &clearance, &graph, &planner);
            let resolved =
                snap::resolve_text(&text, &file, &site, &cfg.snap).map_err(|source| {
                    PrepareError::Destinations {
                        label: label.clone(),
                        source,
                    }
                })?;
            warnings.extend(
                resolved
                    .warnings
                    .iter()
                    .map(|w| format!("destinations file {file}: {w}")),
            );
            resolved.destinations
        }
    };
    timings.push(("destinations", t.elapsed()));

    let (markers, destinations, placement, note, coverage_picture) = match &cfg.markers {
        Some(m) => {
            let run =
                place::place_markers(&grid, &clearance, &m.placement, &mut steps).map_err(|e| {
                    match e {
                        PrepareError::Placement { source, .. } => PrepareError::Placement {
                            label: label.clone(),
                            source,
                        },
                        other => other,
                    }
                })?;
            timings.extend(run.timings.iter().copied());
            let plan = place::marker_plan(
                &grid,
                &clearance,
                &graph,
                &destinations,
                run.placement(m.algorithm),
                &m.placement,
                m.marker_size_m,
                &mut steps,
            )?;
            timings.extend(plan.timings.iter().copied());
            steps.begin(Stage::Pictures)?;
            let t = Instant::now();
            let coverage = place::coverage_picture(&grid, &run.problem, &plan.db).into_picture();
            timings.push(("coverage picture", t.elapsed()));
            let chosen = run.placement(plan.algorithm).clone();
            let record = PlacementRecord::new(chosen, plan.association.clone(), plan.audit.clone());
            let note = format!(
                "prepared by `waymark plan`: {} cuboids placed by the {:?} algorithm for a \
                 {:.2} m range",
                plan.db.cuboids.len(),
                plan.algorithm,
                plan.range_m
            );
            let dests = plan.destinations.clone();
            let summary = run.into_summary();
            (
                Some(MarkerOutcome { run: summary, plan }),
                dests,
                Some(record),
                note,
                Some(coverage),
            )
        }
        None => {
            steps.begin(Stage::Pictures)?;
            let mut d = destinations;
            for x in &mut d {
                x.nearest_marker = None;
            }
            (
                None,
                d,
                None,
                "prepared by `waymark plan --no-markers`; no markers yet".to_string(),
                None,
            )
        }
    };
    let db = markers
        .as_ref()
        .map(|m| m.plan.db.clone())
        .unwrap_or_else(MarkerDb::default);

    let t = Instant::now();
    let mut canvas = Canvas::of_grid(&grid, 1200);
    canvas.graph(&graph);
    if markers.is_some() {
        place::draw_markers(&mut canvas, &db);
    }
    let plan_picture = canvas.into_picture();
    timings.push(("plan picture", t.elapsed()));

    let bundle = MapBundle {
        format_version: FORMAT_VERSION,
        provenance: Provenance {
            created_at: cfg.created_at.clone(),
            tool_version: cfg.tool_version.clone(),
            source,
            notes: vec![note],
        },
        grid,
        graph,
        destinations,
        markers: db,
        placement,
    };
    bundle.validate().map_err(|source| PrepareError::Bundle {
        label: label.clone(),
        source,
    })?;
    Ok(PreparedBuilding {
        name,
        bundle,
        clearance,
        markers,
        pictures: Pictures {
            plan: plan_picture,
            coverage: coverage_picture,
        },
        warnings,
        timings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use waymark_maps::grid::{FREE, OCCUPIED};

    /// Records every report; cancels before `cancel_at`.
    struct Recorder {
        seen: Vec<(Stage, f64)>,
        cancel_at: Option<Stage>,
    }

    impl Progress for Recorder {
        fn stage(&mut self, stage: Stage, fraction: f64) {
            self.seen.push((stage, fraction));
        }
        fn cancelled(&self) -> bool {
            self.cancel_at
                .is_some_and(|c| self.seen.last().is_some_and(|(s, _)| stages_before(*s, c)))
        }
    }

    /// True when `next` comes right after `s` would be `c` (cancel before `c`).
    fn stages_before(s: Stage, c: Stage) -> bool {
        let all = stages(&config(true));
        all.iter()
            .position(|x| *x == s)
            .and_then(|i| all.get(i + 1))
            .is_some_and(|n| *n == c)
    }

    fn room() -> OccupancyGrid {
        // A 6 × 4 m room with walls, 5 cm cells.
        let mut g = OccupancyGrid::new(120, 80, 0.05, [0.0, 0.0], FREE);
        for x in 0..120 {
            for y in [0, 1, 78, 79] {
                g.set((x, y), OCCUPIED);
            }
        }
        for y in 0..80 {
            for x in [0, 1, 118, 119] {
                g.set((x, y), OCCUPIED);
            }
        }
        g
    }

    fn config(markers: bool) -> PrepareConfig {
        PrepareConfig {
            skeleton: SkeletonConfig::default(),
            planner: PlannerConfig::default(),
            snap: SnapConfig::default(),
            markers: markers.then(|| MarkerSettings {
                placement: PlacementConfig::default(),
                marker_size_m: 0.2,
                algorithm: Algorithm::Better,
            }),
            created_at: "2026-12-18T00:00:00Z".to_owned(),
            tool_version: "test".to_owned(),
        }
    }

    fn input(grid: OccupancyGrid) -> PrepareInput {
        PrepareInput {
            name: "room".to_owned(),
            label: "the test room".to_owned(),
            source: "test".to_owned(),
            grid,
            destinations: DestinationsInput::Ready(Vec::new()),
        }
    }

    #[test]
    fn stages_are_reported_in_order_with_growing_fractions() {
        let mut rec = Recorder {
            seen: Vec::new(),
            cancel_at: None,
        };
        let cfg = config(true);
        let p = prepare(input(room()), &cfg, &mut rec).unwrap();
        let order: Vec<Stage> = rec.seen.iter().map(|(s, _)| *s).collect();
        assert_eq!(order, stages(&cfg));
        assert!(rec.seen.windows(2).all(|w| w[0].1 <= w[1].1));
        assert_eq!(rec.seen[0].1, 0.0);
        assert!(rec.seen.last().unwrap().1 < 1.0);
        assert!(!p.bundle.markers.cuboids.is_empty());
        assert!(p.pictures.coverage.is_some());
        assert!(!p.pages().is_empty());
        p.bundle.validate().unwrap();
    }

    #[test]
    fn cancelling_stops_before_the_next_stage() {
        let mut rec = Recorder {
            seen: Vec::new(),
            cancel_at: Some(Stage::LowerBound),
        };
        let err = prepare(input(room()), &config(true), &mut rec)
            .err()
            .expect("not cancelled");
        assert!(
            matches!(err, PrepareError::Cancelled { stage } if stage == Stage::LowerBound),
            "{err}"
        );
        assert_eq!(rec.seen.last().unwrap().0, Stage::Placement);
    }

    #[test]
    fn a_grid_without_free_cells_is_a_typed_error_naming_it() {
        let g = OccupancyGrid::new(10, 10, 0.05, [0.0, 0.0], OCCUPIED);
        let err = prepare(input(g), &config(true), &mut Quiet)
            .err()
            .expect("prepared");
        assert_eq!(err.to_string(), "the test room has no free cells");
    }

    #[test]
    fn a_range_below_one_cell_fails_before_the_long_stages() {
        let mut cfg = config(true);
        if let Some(m) = &mut cfg.markers {
            m.placement.range_m = 0.01;
        }
        let mut rec = Recorder {
            seen: Vec::new(),
            cancel_at: None,
        };
        let err = prepare(input(room()), &cfg, &mut rec)
            .err()
            .expect("prepared");
        assert!(matches!(err, PrepareError::Placement { .. }), "{err}");
        assert!(rec.seen.is_empty(), "{:?}", rec.seen);
        let source = std::error::Error::source(&err).map(|s| s.to_string());
        assert!(
            source.is_some_and(|s| s.contains("smaller than one cell")),
            "{err:?}"
        );
    }

    #[test]
    fn a_destinations_file_is_snapped_and_its_problems_all_reported() {
        let mut i = input(room());
        i.destinations = DestinationsInput::File {
            text:
                "destinations:\n  - name: Desk\n    category: office\n    position: [5.95, 2.0]\n"
                    .to_owned(),
            label: "desk.yaml".to_owned(),
        };
        let p = prepare(i, &config(true), &mut Quiet).unwrap();
        let d = &p.bundle.destinations[0];
        assert_eq!(d.id, "desk");
        // The desk is against the east wall: its approach point is in the room.
        let a = d.approach.expect("snapped");
        assert!(
            a.x < 5.9
                && p.bundle
                    .grid
                    .cell_at(a)
                    .is_some_and(|c| p.bundle.grid.is_free(c))
        );
        assert!(d.nearest_marker.is_some());

        let mut i = input(room());
        i.destinations = DestinationsInput::File {
            text: "destinations:\n  - name: Desk\n    category: desk\n    position: [5.0, 2.0]\n  - name: desk\n    category: office\n    position: [4.0, 2.0]\n  - name: Lab\n    category: room\n    position: [40.0, 2.0]\n"
                .to_owned(),
            label: "bad.yaml".to_owned(),
        };
        let err = prepare(i, &config(true), &mut Quiet)
            .err()
            .expect("accepted");
        let PrepareError::Destinations { source, .. } = &err else {
            panic!("{err}")
        };
        let msg = source.to_string();
        assert!(msg.contains("bad.yaml"), "{msg}");
        assert_eq!(source.issues.len(), 3, "every problem at once: {msg}");
        assert!(msg.contains("unknown category `desk`"), "{msg}");
        assert!(msg.contains("\"Lab\""), "{msg}");
    }

    #[test]
    fn without_markers_only_the_graph_is_made() {
        let p = prepare(input(room()), &config(false), &mut Quiet).unwrap();
        assert!(p.markers.is_none() && p.pictures.coverage.is_none());
        assert!(p.bundle.markers.cuboids.is_empty() && p.bundle.placement.is_none());
        assert!(!p.bundle.graph.nodes.is_empty());
    }
}
