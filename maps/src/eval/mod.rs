//! Map-quality evaluation as the paper (after Yagfarov et al. 2018): threshold, thin,
//! align with 2-D ICP, then ADNN and RMSE of the map, and the ATE of the trajectory.
//!
//! # The procedure
//! 1. **Threshold** ([`thin::threshold`]): a cell is an obstacle iff its value is at least
//!    [`EvalConfig::occupied_min`], by default [`OCCUPIED_MIN`] = 65 (ROS
//!    `occupied_thresh` 0.65). Unknown cells count as free, as in Yagfarov et al., and
//!    the mapper's 50-valued halo around walls is not an obstacle.
//! 2. **Thin** ([`thin::thin`], Guo–Hall) the obstacles to one cell wide, so that a wall
//!    mapped two cells thick is not counted twice.
//! 3. **Points** ([`thin::mask_points`]): the obstacle cell centres in world metres, from
//!    each grid's own origin and resolution (the maps may differ in size, origin and
//!    resolution).
//! 4. **Align** the built points to the truth points with point-to-point ICP
//!    ([`icp::icp`], [`icp::align_global`]), unless [`Alignment::Identity`].
//! 5. **Metrics**: for every aligned built point, the distance `d` to the nearest truth
//!    point. ADNN = mean `d`, RMSE = `sqrt(mean d²)`, in metres and in cells of the
//!    *truth* map (the paper's pixels of 5 cm). This built → truth direction is the
//!    paper's; it punishes spurious obstacles. The reverse direction (truth → built,
//!    [`MapEval::reverse`]) punishes missing walls and is reported beside it.
//!
//! The trajectory's ATE is in [`trajectory`]: [`trajectory::ate`] (own least-squares
//! alignment, Sturm et al. 2012, the headline number) and
//! [`trajectory::ate_with_alignment`] (a given alignment, e.g. the map's ICP transform).

pub mod icp;
pub mod thin;
pub mod trajectory;

use std::path::PathBuf;

use nalgebra::Point2;

pub use icp::{IcpConfig, IcpResult, NearestNeighbours, align_global, icp, rigid_fit};
pub use thin::{Mask, mask_points, thin, threshold};
pub use trajectory::{
    Ate, StampedPose, TRAJECTORY_CSV_HEADER, ate, ate_with_alignment, format_trajectory_csv,
    parse_trajectory_csv, read_trajectory_csv, write_trajectory_csv,
};

use crate::grid::{OCCUPIED_MIN, OccupancyGrid};
use crate::pose::Pose2;

/// Which of the two maps something is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapRole {
    /// The map under test (the ICP source).
    Built,
    /// The ground truth (the ICP target).
    Truth,
}

impl std::fmt::Display for MapRole {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Built => "built",
            Self::Truth => "ground-truth",
        })
    }
}

/// Why an evaluation failed. None of these goes away on retry: the inputs must change.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// A map has no cell at or above the occupancy threshold: nothing to compare.
    #[error(
        "the {role} map has no obstacle cells (no cell with a value of at least {occupied_min})"
    )]
    NoObstacles {
        /// Which map.
        role: MapRole,
        /// The threshold used.
        occupied_min: i8,
    },
    /// Too few obstacle points for ICP (a rigid fit needs a few).
    #[error("the {role} map has only {points} obstacle points; ICP needs at least {min}")]
    TooFewPoints {
        /// Which map.
        role: MapRole,
        /// Points it has.
        points: usize,
        /// Points needed ([`icp::MIN_ICP_POINTS`]).
        min: usize,
    },
    /// A trajectory CSV line is malformed (1-based line number).
    #[error("trajectory CSV line {line}: {problem}")]
    Csv {
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        problem: String,
    },
    /// No estimated pose lies within the true trajectory's time span (or one of the two
    /// trajectories is empty): the ATE is undefined.
    #[error(
        "no estimated pose lies within the true trajectory's time span: {estimate_poses} estimated poses over {estimate_span_s:?} s, {truth_poses} true poses over {truth_span_s:?} s"
    )]
    EmptyAssociation {
        /// Number of estimated poses.
        estimate_poses: usize,
        /// Number of true poses.
        truth_poses: usize,
        /// First and last estimated stamp, seconds.
        estimate_span_s: [f64; 2],
        /// First and last true stamp, seconds.
        truth_span_s: [f64; 2],
    },
    /// The nearest-neighbour index could not be built (no points, or too many).
    #[error("cannot build the nearest-neighbour index: {0}")]
    Index(String),
    /// Reading or writing a trajectory file failed.
    #[error("{action} {}", path.display())]
    Io {
        /// "cannot read" or "cannot write".
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// How the built map is brought into the truth's frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Alignment {
    /// No alignment: the maps share a frame (e.g. both built from the same poses).
    Identity,
    /// ICP from this initial `truth_from_built`, without the global search.
    FromGuess(Pose2),
    /// ICP with the global initialisation ([`icp::align_global`]): for maps in
    /// unrelated frames. The default.
    Global,
}

/// Settings of [`evaluate`].
#[derive(Clone, Debug, PartialEq)]
pub struct EvalConfig {
    /// A cell is an obstacle iff its value is at least this (default [`OCCUPIED_MIN`]).
    pub occupied_min: i8,
    /// Thin obstacles to one cell wide before comparing (default true, as the paper).
    pub thin: bool,
    /// How to align (default [`Alignment::Global`]).
    pub alignment: Alignment,
    /// ICP settings.
    pub icp: IcpConfig,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            occupied_min: OCCUPIED_MIN,
            thin: true,
            alignment: Alignment::Global,
            icp: IcpConfig::default(),
        }
    }
}

/// Nearest-neighbour distance statistics of one point set against another.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Distances {
    /// Points measured.
    pub points: usize,
    /// Mean nearest-neighbour distance (ADNN), metres.
    pub adnn_m: f64,
    /// Root mean square nearest-neighbour distance, metres.
    pub rmse_m: f64,
    /// Largest nearest-neighbour distance, metres.
    pub max_m: f64,
    /// The cell size the `*_cells` values are expressed in, metres.
    pub cell_m: f64,
}

impl Distances {
    /// ADNN in cells of [`Self::cell_m`].
    pub fn adnn_cells(&self) -> f64 {
        self.adnn_m / self.cell_m
    }

    /// RMSE in cells of [`Self::cell_m`].
    pub fn rmse_cells(&self) -> f64 {
        self.rmse_m / self.cell_m
    }
}

/// Distances from each of `points` to its nearest neighbour in `to`, summarised with
/// `cell_m` as the unit of the `*_cells` values. `None` for no points.
pub fn distances(points: &[Point2<f64>], to: &NearestNeighbours, cell_m: f64) -> Option<Distances> {
    if points.is_empty() {
        return None;
    }
    let (mut sum, mut sum2, mut max) = (0.0, 0.0, 0.0f64);
    for p in points {
        let (_, d) = to.nearest(p);
        sum += d;
        sum2 += d * d;
        max = max.max(d);
    }
    let n = points.len() as f64;
    Some(Distances {
        points: points.len(),
        adnn_m: sum / n,
        rmse_m: (sum2 / n).sqrt(),
        max_m: max,
        cell_m,
    })
}

/// Something worth knowing about an evaluation that still produced numbers.
#[derive(Clone, Debug, PartialEq)]
pub enum EvalWarning {
    /// ICP stopped at its iteration limit (or ran out of correspondences) before the
    /// estimate settled.
    IcpNotConverged {
        /// Iterations run.
        iterations: usize,
    },
    /// Few built points have a truth point near them after alignment: the alignment
    /// may be wrong, or the maps show different places.
    LowInlierFraction {
        /// The fraction reached.
        fraction: f64,
        /// [`IcpConfig::min_inlier_fraction`].
        min: f64,
    },
}

impl std::fmt::Display for EvalWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::IcpNotConverged { iterations } => {
                write!(f, "ICP did not converge in {iterations} iterations")
            }
            Self::LowInlierFraction { fraction, min } => write!(
                f,
                "only {:.0} % of the built obstacles are near a true one after alignment (expected at least {:.0} %)",
                fraction * 100.0,
                min * 100.0
            ),
        }
    }
}

/// The result of [`evaluate`].
#[derive(Clone, Debug)]
pub struct MapEval {
    /// The alignment: a built-map point `p` lies at `truth_from_built * p` in the truth.
    pub truth_from_built: Pose2,
    /// The ICP run (`None` with [`Alignment::Identity`]).
    pub icp: Option<IcpResult>,
    /// The paper's metrics: aligned built points against the truth (ADNN, RMSE), in
    /// cells of the truth map.
    pub forward: Distances,
    /// The reverse direction: truth points against the aligned built points (shows
    /// missing walls), in cells of the truth map.
    pub reverse: Distances,
    /// The built obstacle points after thresholding and thinning, aligned into the
    /// truth frame (world metres).
    pub built_points: Vec<Point2<f64>>,
    /// The truth obstacle points after thresholding and thinning (world metres).
    pub truth_points: Vec<Point2<f64>>,
    /// Warnings (ICP not converged, low inlier fraction).
    pub warnings: Vec<EvalWarning>,
}

/// The obstacle points of a grid: thresholded, thinned if `cfg.thin`, as cell centres in
/// world metres.
pub fn obstacle_points(
    grid: &OccupancyGrid,
    cfg: &EvalConfig,
    role: MapRole,
) -> Result<Vec<Point2<f64>>, EvalError> {
    let mut mask = threshold(grid, cfg.occupied_min);
    if cfg.thin {
        mask = thin(&mask);
    }
    let points = mask_points(grid, &mask);
    if points.is_empty() {
        return Err(EvalError::NoObstacles {
            role,
            occupied_min: cfg.occupied_min,
        });
    }
    Ok(points)
}

/// Evaluates a built map against the ground truth (see the module docs for the
/// procedure).
pub fn evaluate(
    built: &OccupancyGrid,
    truth: &OccupancyGrid,
    cfg: &EvalConfig,
) -> Result<MapEval, EvalError> {
    let built_raw = obstacle_points(built, cfg, MapRole::Built)?;
    let truth_points = obstacle_points(truth, cfg, MapRole::Truth)?;
    let truth_index = NearestNeighbours::new(&truth_points)?;
    let icp_result = match &cfg.alignment {
        Alignment::Identity => None,
        Alignment::FromGuess(guess) => Some(icp(&built_raw, &truth_index, guess, &cfg.icp)?),
        Alignment::Global => Some(align_global(&built_raw, &truth_index, None, &cfg.icp)?),
    };
    let truth_from_built = icp_result
        .as_ref()
        .map_or_else(Pose2::identity, |r| r.target_from_source);
    let mut warnings = Vec::new();
    if let Some(r) = &icp_result {
        if !r.converged {
            warnings.push(EvalWarning::IcpNotConverged {
                iterations: r.iterations,
            });
        }
        if r.inlier_fraction < cfg.icp.min_inlier_fraction {
            warnings.push(EvalWarning::LowInlierFraction {
                fraction: r.inlier_fraction,
                min: cfg.icp.min_inlier_fraction,
            });
        }
    }
    for w in &warnings {
        tracing::debug!("map evaluation: {w}");
    }
    let built_points: Vec<Point2<f64>> = built_raw.iter().map(|p| truth_from_built * p).collect();
    let built_index = NearestNeighbours::new(&built_points)?;
    let cell_m = truth.resolution;
    let none = || EvalError::NoObstacles {
        role: MapRole::Built,
        occupied_min: cfg.occupied_min,
    };
    let forward = distances(&built_points, &truth_index, cell_m).ok_or_else(none)?;
    let reverse = distances(&truth_points, &built_index, cell_m).ok_or_else(none)?;
    Ok(MapEval {
        truth_from_built,
        icp: icp_result,
        forward,
        reverse,
        built_points,
        truth_points,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::{heading, pose2};

    /// Vertical one-cell walls spanning the grid, 20 cells apart.
    fn vertical_walls() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(70, 40, 0.05, [0.0, 0.0], 0);
        for y in 0..40 {
            for x in [10, 30, 50] {
                g.set((x, y), 100);
            }
        }
        g
    }

    /// The obstacle cells of `src` moved by `moved_from_src`, rasterised into a new
    /// axis-aligned grid of the same resolution (values 100 and 0).
    fn rasterise_moved(src: &OccupancyGrid, moved_from_src: &Pose2) -> OccupancyGrid {
        let cfg = EvalConfig {
            thin: false,
            ..EvalConfig::default()
        };
        let pts: Vec<_> = obstacle_points(src, &cfg, MapRole::Truth)
            .unwrap()
            .iter()
            .map(|p| moved_from_src * p)
            .collect();
        let res = src.resolution;
        let (x0, y0) = pts
            .iter()
            .fold((f64::MAX, f64::MAX), |a, p| (a.0.min(p.x), a.1.min(p.y)));
        let (x1, y1) = pts
            .iter()
            .fold((f64::MIN, f64::MIN), |a, p| (a.0.max(p.x), a.1.max(p.y)));
        let (w, h) = (
            ((x1 - x0) / res) as usize + 3,
            ((y1 - y0) / res) as usize + 3,
        );
        let mut g = OccupancyGrid::new(w, h, res, [x0 - res, y0 - res], 0);
        for p in pts {
            let c = g.cell_at(p).unwrap();
            g.set(c, 100);
        }
        g
    }

    #[test]
    fn a_map_against_itself_is_perfect() {
        let g = crate::synth::office_grid(240, 160, 3);
        let e = evaluate(&g, &g, &EvalConfig::default()).unwrap();
        assert_eq!(e.forward.adnn_m, 0.0);
        assert_eq!(e.forward.rmse_m, 0.0);
        assert_eq!(e.reverse.adnn_m, 0.0);
        assert!(e.truth_from_built.translation.vector.norm() < 1e-9);
        assert!(e.warnings.is_empty(), "{:?}", e.warnings);
    }

    #[test]
    fn two_cells_shift_without_icp_is_two_cells() {
        let truth = vertical_walls();
        let mut built = truth.clone();
        built.origin[0] += 2.0 * built.resolution;
        let cfg = EvalConfig {
            alignment: Alignment::Identity,
            ..EvalConfig::default()
        };
        let e = evaluate(&built, &truth, &cfg).unwrap();
        assert!(
            (e.forward.adnn_cells() - 2.0).abs() < 1e-9,
            "{:?}",
            e.forward
        );
        assert!((e.forward.rmse_cells() - 2.0).abs() < 1e-9);
        assert!((e.forward.adnn_m - 0.1).abs() < 1e-9);
        assert!(e.icp.is_none());
        // With ICP (from the identity: parallel walls are symmetric under a half turn)
        // the shift is found and the error vanishes.
        let cfg = EvalConfig {
            alignment: Alignment::FromGuess(Pose2::identity()),
            ..EvalConfig::default()
        };
        let e = evaluate(&built, &truth, &cfg).unwrap();
        assert!(e.forward.adnn_cells() < 1e-6, "{:?}", e.forward);
        assert!((e.truth_from_built.translation.x + 0.1).abs() < 1e-6);
    }

    #[test]
    fn a_moved_and_resampled_office_is_found() {
        let truth = crate::synth::office_grid(300, 200, 11);
        let built_from_truth = pose2(-4.0, 7.5, 100f64.to_radians());
        let built = rasterise_moved(&truth, &built_from_truth);
        let e = evaluate(&built, &truth, &EvalConfig::default()).unwrap();
        let err = e.truth_from_built * built_from_truth;
        assert!(
            err.translation.vector.norm() < 0.05,
            "{}",
            e.truth_from_built
        );
        assert!(heading(&err).abs().to_degrees() < 0.5);
        // Rasterising the moved cell centres leaves holes in the 2–3 cell walls, which
        // thinning turns into small loops and spurs: measured 0.84 cells forward, 0.49
        // reverse, with the transform right to 1.6 cm and 0.03°.
        assert!(e.forward.adnn_cells() < 1.0, "{:?}", e.forward);
        assert!(e.reverse.adnn_cells() < 1.0, "{:?}", e.reverse);
        let r = e.icp.unwrap();
        assert!(r.inlier_fraction > 0.95, "{r:?}");
    }

    #[test]
    fn different_resolutions_are_compared_in_truth_cells() {
        let truth = vertical_walls();
        let mut built = OccupancyGrid::new(35, 20, 0.1, [0.0, 0.0], 0);
        for y in 0..20 {
            for x in [5, 15, 25] {
                built.set((x, y), 100); // centres at 0.55, 1.55, 2.55 m
            }
        }
        let cfg = EvalConfig {
            alignment: Alignment::Identity,
            ..EvalConfig::default()
        };
        let e = evaluate(&built, &truth, &cfg).unwrap();
        // Truth cell centres at 0.525, 1.525, 2.525 m and every 5 cm from 2.5 cm up;
        // built ones 2.5 cm off in x and y: half a diagonal of a 5 cm cell.
        let expected = 0.5f64.sqrt();
        assert!(
            (e.forward.adnn_cells() - expected).abs() < 1e-9,
            "{:?}",
            e.forward
        );
        assert_eq!(e.forward.cell_m, 0.05);
    }

    #[test]
    fn maps_without_obstacles_are_clear_errors() {
        let truth = vertical_walls();
        let mut empty = truth.clone();
        empty.data.iter_mut().for_each(|v| *v = 50);
        let e = evaluate(&empty, &truth, &EvalConfig::default()).unwrap_err();
        assert!(
            matches!(
                e,
                EvalError::NoObstacles {
                    role: MapRole::Built,
                    ..
                }
            ),
            "{e}"
        );
        assert!(
            e.to_string().contains("built map has no obstacle cells"),
            "{e}"
        );
        let e = evaluate(&truth, &empty, &EvalConfig::default()).unwrap_err();
        assert!(e.to_string().contains("ground-truth map"), "{e}");
        let mut two = empty.clone();
        two.set((1, 1), 100);
        two.set((5, 5), 100);
        let e = evaluate(&two, &truth, &EvalConfig::default()).unwrap_err();
        assert!(
            matches!(e, EvalError::TooFewPoints { points: 2, .. }),
            "{e}"
        );
    }

    #[test]
    fn disjoint_maps_warn_of_low_inlier_fraction() {
        let truth = vertical_walls();
        // A ring of 4 m radius: the 2 m tall walls cannot hold most of it.
        let mut built = OccupancyGrid::new(200, 200, 0.05, [-5.0, -5.0], 0);
        for k in 0..2000 {
            let a = k as f64 / 2000.0 * std::f64::consts::TAU;
            let c = built
                .cell_at(Point2::new(4.0 * a.cos(), 4.0 * a.sin()))
                .unwrap();
            built.set(c, 100);
        }
        let e = evaluate(&built, &truth, &EvalConfig::default()).unwrap();
        assert!(
            e.warnings
                .iter()
                .any(|w| matches!(w, EvalWarning::LowInlierFraction { .. })),
            "{:?} {:?}",
            e.warnings,
            e.icp
        );
    }
}
