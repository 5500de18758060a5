//! The marker stages of the preparation (and of `waymark sweep`): the paper's algorithm,
//! ours and the lower bound on one shared coverage problem, then faces, association, the
//! hand-over audit, the placement sheet, the printable faces and the coverage picture.
//!
//! Every algorithm lives in `waymark_maps::placement`; this module runs its stages in
//! order, times them, reports them to [`Steps`] and turns the results into data for
//! people (sheets, SVG pages, pictures).

use std::collections::HashMap;
use std::time::{Duration, Instant};

use nalgebra::Point2;
use waymark_maps::destination::Destination;
use waymark_maps::edt::ClearanceMap;
use waymark_maps::graph::PathGraph;
use waymark_maps::grid::OccupancyGrid;
use waymark_maps::markers::MarkerDb;
use waymark_maps::placement::association::{self, Association, DestinationMarker, MarkerMatch};
use waymark_maps::placement::audit::{self, AuditConfig, AuditReport, GapKind};
use waymark_maps::placement::better::{self, BetterReport};
use waymark_maps::placement::bound::BoundStats;
use waymark_maps::placement::faces::{self, FaceConfig};
use waymark_maps::placement::print::{self, Page, PlacementSheet};
use waymark_maps::placement::{Algorithm, CoverageProblem, LowerBound, Placement, PlacementConfig};

use super::{PrepareError, Stage, Steps};
use crate::render::{Canvas, colour, lighten, palette};

/// Paper, better and the bound on one coverage problem, with what each stage took.
pub struct PlacementRun {
    /// The coverage problem over the union of the paper's candidates and the dense
    /// lattice (the one `better` and the bound work on).
    pub problem: CoverageProblem,
    /// The paper's placement (on its own candidates), with the lower bound.
    pub paper: Placement,
    /// Our placement, with the lower bound.
    pub better: Placement,
    /// The lower bound over the union of candidates (so for both algorithms).
    pub bound: LowerBound,
    /// What the bound computation did.
    pub bound_stats: BoundStats,
    /// What our search did.
    pub better_report: BetterReport,
    /// Candidates the paper's algorithm generated.
    pub paper_candidates: usize,
    /// Dense lattice candidates added to them.
    pub dense_candidates: usize,
    /// Wall time of the paper's algorithm.
    pub paper_time: Duration,
    /// Wall time of ours: dense candidates, coverage of the union, search.
    pub better_time: Duration,
    /// Wall time of the bound.
    pub bound_time: Duration,
    /// Wall time per stage, for the summary.
    pub timings: Vec<(&'static str, Duration)>,
}

impl PlacementRun {
    /// The placement of an algorithm.
    pub fn placement(&self, algorithm: Algorithm) -> &Placement {
        match algorithm {
            Algorithm::Paper => &self.paper,
            Algorithm::Better => &self.better,
        }
    }

    /// Everything but the coverage problem (the largest structure of a run), for the
    /// summary.
    pub fn into_summary(self) -> PlacementSummary {
        PlacementSummary {
            candidates: self.problem.candidates.len(),
            paper: self.paper,
            better: self.better,
            bound: self.bound,
            bound_stats: self.bound_stats,
            better_report: self.better_report,
            paper_candidates: self.paper_candidates,
            dense_candidates: self.dense_candidates,
            paper_time: self.paper_time,
            better_time: self.better_time,
            bound_time: self.bound_time,
            timings: self.timings,
        }
    }
}

/// A [`PlacementRun`] without its coverage problem.
pub struct PlacementSummary {
    /// Candidates of the coverage problem (the paper's and the dense lattice).
    pub candidates: usize,
    /// The paper's placement, with the lower bound.
    pub paper: Placement,
    /// Our placement, with the lower bound.
    pub better: Placement,
    /// The lower bound.
    pub bound: LowerBound,
    /// What the bound computation did.
    pub bound_stats: BoundStats,
    /// What our search did.
    pub better_report: BetterReport,
    /// Candidates the paper's algorithm generated.
    pub paper_candidates: usize,
    /// Dense lattice candidates added to them.
    pub dense_candidates: usize,
    /// Wall time of the paper's algorithm.
    pub paper_time: Duration,
    /// Wall time of ours.
    pub better_time: Duration,
    /// Wall time of the bound.
    pub bound_time: Duration,
    /// Wall time per stage.
    pub timings: Vec<(&'static str, Duration)>,
}

impl PlacementSummary {
    /// The placement of an algorithm.
    pub fn placement(&self, algorithm: Algorithm) -> &Placement {
        match algorithm {
            Algorithm::Paper => &self.paper,
            Algorithm::Better => &self.better,
        }
    }
}

/// Runs the paper's algorithm, ours and the lower bound (see [`PlacementRun`]), as the
/// stages [`Stage::Placement`] and [`Stage::LowerBound`].
pub fn place_markers(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    cfg: &PlacementConfig,
    steps: &mut Steps<'_>,
) -> Result<PlacementRun, PrepareError> {
    let mut timings = Vec::new();

    // One implementation of the union of candidates (the paper's, its markers and the
    // dense lattice) and of our search: `better::prepare`.
    steps.begin(Stage::Placement)?;
    let prep = better::prepare(grid, clearance, cfg).map_err(|source| PrepareError::Placement {
        label: "the map".to_owned(),
        source,
    })?;
    let r = &prep.report;
    let paper_time = Duration::from_secs_f64(r.paper_s);
    let coverage_time = Duration::from_secs_f64(r.coverage_s);
    let search_time = Duration::from_secs_f64(r.search_s);
    timings.push(("paper (Alg. 1–3)", paper_time));
    timings.push(("coverage", coverage_time));
    // The lower bound comes from the search's own per-region solve
    // (`better::place_with_bound`): its cost, the regions' LP relaxations and the bound's
    // own ILPs, is inside the search's time and shown as its own row (the reduction is
    // shared and counted in the search).
    let bound_time = Duration::from_secs_f64(prep.bound_stats.solve_s.min(r.search_s));
    let search_time = search_time.saturating_sub(bound_time);
    timings.push(("better (search)", search_time));
    timings.push(("lower bound", bound_time));
    let (paper_candidates, dense_candidates) = (r.paper_candidates, r.dense_candidates);
    let better_report = r.better.clone();
    let better::Preparation {
        paper: paper_placement,
        better: better_placement,
        problem,
        bound,
        bound_stats,
        ..
    } = prep;

    // Announced so that a caller sees every stage; the work was done in the search.
    steps.begin(Stage::LowerBound)?;

    Ok(PlacementRun {
        problem,
        paper: paper_placement,
        better: better_placement,
        bound,
        bound_stats,
        better_report,
        paper_candidates,
        dense_candidates,
        paper_time,
        better_time: coverage_time + search_time,
        bound_time,
        timings,
    })
}

/// Everything made from the chosen placement: the marker database and what depends on
/// it, ready to be written.
pub struct MarkerPlan {
    /// The algorithm whose placement this is.
    pub algorithm: Algorithm,
    /// Tracking range, metres.
    pub range_m: f64,
    /// Side of the printed markers, metres.
    pub marker_size_m: f64,
    /// Cuboids, faces and poses for the localizer.
    pub db: MarkerDb,
    /// Path points → markers.
    pub association: Association,
    /// The hand-over audit.
    pub audit: AuditReport,
    /// The destinations with their nearest marker filled.
    pub destinations: Vec<Destination>,
    /// How each destination's marker was chosen.
    pub destination_markers: Vec<DestinationMarker>,
    /// The installer's sheet.
    pub sheet: PlacementSheet,
    /// Printable pages of the faces (SVG documents).
    pub pages: Vec<String>,
    /// Said about the pages when they are not A4 (the face does not fit).
    pub pages_note: Option<String>,
    /// Wall time per stage.
    pub timings: Vec<(&'static str, Duration)>,
}

/// Faces, association, audit, sheet and printable pages of the chosen placement, as the
/// stages [`Stage::Faces`], [`Stage::Association`], [`Stage::Audit`] and
/// [`Stage::Printables`].
#[allow(clippy::too_many_arguments)]
pub fn marker_plan(
    grid: &OccupancyGrid,
    clearance: &ClearanceMap,
    graph: &PathGraph,
    destinations: &[Destination],
    placement: &Placement,
    cfg: &PlacementConfig,
    marker_size_m: f64,
    steps: &mut Steps<'_>,
) -> Result<MarkerPlan, PrepareError> {
    let mut timings = Vec::new();
    steps.begin(Stage::Faces)?;
    let t = Instant::now();
    let face_cfg = FaceConfig::for_placement(cfg.range_m, marker_size_m);
    let db =
        faces::marker_db_for(grid, &placement.markers, &face_cfg).map_err(PrepareError::Faces)?;
    timings.push(("faces", t.elapsed()));

    steps.begin(Stage::Association)?;
    let t = Instant::now();
    let association = association::associate(grid, graph, &db, cfg.range_m, &cfg.detection);
    let mut destinations = destinations.to_vec();
    let destination_markers = association::associate_destinations(
        grid,
        &db,
        cfg.range_m,
        &cfg.detection,
        &mut destinations,
    );
    timings.push(("association", t.elapsed()));

    steps.begin(Stage::Audit)?;
    let t = Instant::now();
    let audit_cfg = AuditConfig {
        range_m: cfg.range_m,
        candidate_clearance_m: cfg.candidate_clearance_m,
        detection: cfg.detection,
        ..AuditConfig::default()
    };
    let audit = audit::audit(grid, clearance, graph, &db, &audit_cfg);
    timings.push(("hand-over audit", t.elapsed()));

    steps.begin(Stage::Printables)?;
    let t = Instant::now();
    let sheet = PlacementSheet::new(&db, &destinations);
    let labels = print::face_labels(&db);
    let side_mm = marker_size_m * 1000.0;
    // True size on the smallest ISO page that holds a face (A4 for 10 cm faces, A3 for
    // 20 cm ones); larger faces get one SVG each, the size of the face.
    let (pages, pages_note) = match Page::smallest_iso_for(side_mm) {
        Some(page) => {
            let pages = print::sheet_svg(&db.dictionary, &labels, side_mm, page)
                .map_err(PrepareError::Print)?;
            (
                pages,
                (page == Page::A3).then(|| "print the marker pages on A3 at 100 %".to_string()),
            )
        }
        None => {
            let pages = labels
                .iter()
                .map(|(id, label)| {
                    print::face_svg(&db.dictionary, *id, side_mm, label).ok_or_else(|| {
                        PrepareError::FaceDrawing {
                            aruco_id: *id,
                            dictionary: db.dictionary.clone(),
                        }
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            (
                pages,
                Some(format!(
                    "a {side_mm:.0} mm face does not fit on A3 with its quiet zone: one \
                     true-size face per SVG (print at 100 %)"
                )),
            )
        }
    };
    timings.push(("sheet and faces", t.elapsed()));
    Ok(MarkerPlan {
        algorithm: placement.algorithm,
        range_m: cfg.range_m,
        marker_size_m,
        db,
        association,
        audit,
        destinations,
        destination_markers,
        sheet,
        pages,
        pages_note,
        timings,
    })
}

/// The coverage picture: every target cell tinted in the colour of the nearest marker
/// that covers it (darker where several do), uncoverable cells red, and every cuboid
/// drawn and numbered with its id.
pub fn coverage_picture<'g>(
    grid: &'g OccupancyGrid,
    problem: &CoverageProblem,
    db: &MarkerDb,
) -> Canvas<'g> {
    let mut canvas = Canvas::of_grid(grid, 1200);
    // Each cuboid's candidate in the problem (same floor position).
    let index_of: HashMap<(u64, u64), usize> = problem
        .candidates
        .iter()
        .enumerate()
        .map(|(i, c)| ((c.position.x.to_bits(), c.position.y.to_bits()), i))
        .collect();
    // Distances in cells from the candidate's cell (the cuboid stands at its centre):
    // no pose transform per target and cuboid.
    let mut best: Vec<Option<(i64, u32)>> = vec![None; problem.targets.len()];
    let mut count = vec![0u16; problem.targets.len()];
    for cub in &db.cuboids {
        let at = cub.floor_position();
        let candidate = index_of
            .get(&(at.x.to_bits(), at.y.to_bits()))
            .copied()
            .or_else(|| nearest_candidate(problem, at));
        let Some(ci) = candidate else { continue };
        let (cx, cy) = problem.candidates[ci].cell;
        for &t in &problem.covers[ci] {
            let t = t as usize;
            let (x, y) = problem.target_cell(t);
            let (dx, dy) = (x as i64 - cx as i64, y as i64 - cy as i64);
            let d = dx * dx + dy * dy;
            count[t] = count[t].saturating_add(1);
            if best[t].is_none_or(|(bd, _)| d < bd) {
                best[t] = Some((d, cub.id));
            }
        }
    }
    for (t, b) in best.iter().enumerate() {
        let cell = problem.target_cell(t);
        match b {
            Some((_, id)) => {
                let amount = if count[t] > 1 { 0.35 } else { 0.6 };
                canvas.fill_cell(cell, lighten(palette(*id as usize), amount));
            }
            None => canvas.fill_cell(cell, [235, 60, 60]),
        }
    }
    let r = (canvas.scale() as f64 * 2.5).max(3.0);
    let font_px = (canvas.scale() + 1).clamp(2, 4);
    for cub in &db.cuboids {
        let at = cub.floor_position();
        canvas.disc(at, r + 1.0, [0, 0, 0]);
        canvas.disc(at, r, palette(cub.id as usize));
        let above = Point2::new(
            at.x,
            at.y + (r * 2.2 + 4.0 * font_px as f64) * px_m(grid, &canvas),
        );
        canvas.label(
            above,
            &cub.id.to_string(),
            font_px,
            [0, 0, 0],
            lighten(palette(cub.id as usize), 0.7),
        );
    }
    canvas
}

/// Metres per picture pixel.
fn px_m(grid: &OccupancyGrid, canvas: &Canvas<'_>) -> f64 {
    grid.resolution / canvas.scale() as f64
}

fn nearest_candidate(problem: &CoverageProblem, at: Point2<f64>) -> Option<usize> {
    problem
        .candidates
        .iter()
        .enumerate()
        .map(|(i, c)| (i, (c.position - at).norm()))
        .filter(|&(_, d)| d < problem.resolution)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// The plan picture's extras: markers drawn and numbered on the path graph.
pub fn draw_markers(canvas: &mut Canvas<'_>, db: &MarkerDb) {
    canvas.markers(db);
    let font_px = canvas.scale().clamp(1, 3);
    for cub in &db.cuboids {
        canvas.label(
            cub.floor_position(),
            &cub.id.to_string(),
            font_px,
            colour::MARKER,
            [255, 255, 255],
        );
    }
}

/// `markers / bound`, e.g. `1.00 (optimal)` or `1.08`.
pub fn ratio_text(markers: usize, bound: &LowerBound) -> String {
    if bound.markers == 0 {
        return "—".to_string();
    }
    let r = markers as f64 / bound.markers as f64;
    if markers == bound.markers && bound.optimal {
        format!("{r:.2} (optimal)")
    } else if markers == bound.markers {
        format!("{r:.2} (meets the bound)")
    } else {
        format!("{r:.2}")
    }
}

/// The lower bound as text: `12 (proven optimum)` or `11 (LP 10.4)`.
pub fn bound_text(bound: &LowerBound) -> String {
    if bound.optimal {
        format!("{} (proven optimum)", bound.markers)
    } else {
        format!(
            "{} (LP {:.1}; the optimum is not proven)",
            bound.markers, bound.lp_value
        )
    }
}

/// The placement part of the summary, line by line.
pub fn summary_lines(run: &PlacementSummary, plan: &MarkerPlan) -> Vec<String> {
    let mut out = Vec::new();
    let chosen = run.placement(plan.algorithm);
    let name = |a: Algorithm| match a {
        Algorithm::Paper => "paper",
        Algorithm::Better => "better",
    };
    out.push(format!(
        "range      {:.2} m (marker side {:.0} mm), {} candidates ({} paper + {} lattice)",
        plan.range_m,
        plan.marker_size_m * 1000.0,
        run.candidates,
        run.paper_candidates,
        run.dense_candidates
    ));
    out.push(format!(
        "markers    paper {}, better {}, lower bound {}",
        run.paper.markers.len(),
        run.better.markers.len(),
        bound_text(&run.bound)
    ));
    out.push(format!(
        "ratio      paper/bound {}, better/bound {}",
        ratio_text(run.paper.markers.len(), &run.bound),
        ratio_text(run.better.markers.len(), &run.bound)
    ));
    out.push(format!(
        "chosen     {} ({} cuboids, {} faces, {})",
        name(plan.algorithm),
        plan.db.cuboids.len(),
        plan.db.cuboids.iter().map(|c| c.faces.len()).sum::<usize>(),
        plan.db.dictionary
    ));
    out.push(format!(
        "coverage   {} of {} coverable cells covered ({:.1} %)",
        chosen.covered_cells,
        chosen.coverable_cells,
        100.0 * chosen.covered_cells as f64 / chosen.coverable_cells.max(1) as f64
    ));
    if run.paper.coverable_cells < run.better.coverable_cells {
        out.push(format!(
            "           the paper's candidates see {} cells fewer than the union of candidates",
            run.better.coverable_cells - run.paper.coverable_cells
        ));
    }
    let unc = &chosen.uncoverable;
    if unc.is_empty() {
        out.push("uncover.   none: every target cell is seen by some candidate".to_string());
    } else {
        out.push(format!(
            "uncover.   {} cells no candidate sees (excluded): {}{}",
            unc.len(),
            unc.iter()
                .take(5)
                .map(|p| format!("({:.2}, {:.2})", p.x, p.y))
                .collect::<Vec<_>>()
                .join(", "),
            if unc.len() > 5 { ", …" } else { "" }
        ));
    }
    let a = &plan.association;
    let points = a.nodes.len() + a.edge_points.iter().map(Vec::len).sum::<usize>();
    out.push(format!(
        "assoc.     {} of {} path points have a covering marker",
        a.covered_count(),
        points
    ));
    if !plan.destination_markers.is_empty() {
        let covering = plan
            .destination_markers
            .iter()
            .filter(|d| d.how == MarkerMatch::Covering)
            .count();
        out.push(format!(
            "dest.      {} of {} destinations covered by their nearest marker",
            covering,
            plan.destination_markers.len()
        ));
        for d in plan
            .destination_markers
            .iter()
            .filter(|d| d.how != MarkerMatch::Covering)
        {
            out.push(format!(
                "           {}: {:?} marker {}",
                d.destination,
                d.how,
                d.marker.map_or("none".to_string(), |m| m.to_string())
            ));
        }
    }
    let au = &plan.audit;
    if au.passed() {
        out.push(format!(
            "audit      hand-over passes on all {} edges ({} samples, {:.1} m margin)",
            au.checked_edges, au.checked_points, au.handover_margin_m
        ));
    } else {
        out.push(format!(
            "audit      {} hand-over gaps on {} of {} edges ({:.1} m margin):",
            au.failures.len(),
            au.failed_edges().len(),
            au.checked_edges,
            au.handover_margin_m
        ));
        for g in au.failures.iter().take(8) {
            let what = match g.kind {
                GapKind::Uncovered => "uncovered".to_string(),
                GapKind::ShortOverlap { overlap_m } => format!("overlap {overlap_m:.2} m"),
            };
            let fix = g
                .suggestion
                .map_or("no single marker fixes it".to_string(), |s| {
                    format!("add a marker at ({:.2}, {:.2})", s.x, s.y)
                });
            out.push(format!(
                "           edge {} at ({:.2}, {:.2}), {:.1}–{:.1} m: {what}; {fix}",
                g.edge, g.at.x, g.at.y, g.from_m, g.to_m
            ));
        }
        if au.failures.len() > 8 {
            out.push(format!("           … and {} more", au.failures.len() - 8));
        }
    }
    if let Some(note) = &plan.pages_note {
        out.push(format!("print      {note}"));
    }
    out
}
