//! Reduced marker placement: where to hang the marker cuboids so that every navigable
//! cell is covered, with as few cuboids as possible (the paper's "Map Preparation and
//! Marker Placement", Algorithms 1–3), a better algorithm, and a proven lower bound.
//!
//! A cell is **covered** by a marker when it lies within the marker's tracking range, has
//! a free line of sight to it through the grid ([`coverage`]), and the wearer's camera
//! there detects one of the cuboid's faces ([`detection`]: the face turned towards the
//! camera, large enough in the image). The **targets** are
//! the navigable cells: free cells with at least [`PlacementConfig::target_clearance_m`]
//! clearance (where a person can stand). **Candidates** are positions in free space
//! with at least [`PlacementConfig::candidate_clearance_m`] clearance.
//!
//! | module | what |
//! |---|---|
//! | [`coverage`] | the coverage model: line of sight, visible cells, the set-cover problem |
//! | [`detection`] | the detectability model: when the wearer's camera detects a face (incidence, size in pixels), calibrated against the detector |
//! | [`cover_sets`] | how the problem stores its cover sets: plain vectors, or runs (compact) |
//! | [`paper`] | the paper's algorithm, faithfully: rectangles, candidates, selective removal |
//! | [`better`] | our algorithm: greedy set cover on a denser candidate set + local search |
//! | [`bound`] | the floor: ILP / LP relaxation lower bound on the number of markers |
//! | [`association`] | path points and destinations → their marker |
//! | [`audit`] | hand-over audit along the graph edges |
//! | [`faces`] | ArUco faces of each cuboid and the marker database |
//! | [`print`](mod@print) | printable faces (true-size SVG) and the installer's placement sheet |

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::grid::Cell;

pub mod association;
pub mod audit;
pub mod better;
pub mod bound;
pub mod cover_sets;
pub mod coverage;
pub mod detection;
pub mod faces;
pub mod paper;
pub mod print;

pub use coverage::{CoverageProblem, PlacementError};

/// The paper's tracking range per metre of marker side: 20 cm → 4.25 m, linear in size
/// (10/20/30/40 cm → 2.1/4.25/6.3/8.5 m).
pub const TRACKING_RANGE_PER_MARKER_M: f64 = 21.25;

/// Tracking range of a marker of side `marker_size_m`, metres.
pub fn tracking_range_m(marker_size_m: f64) -> f64 {
    TRACKING_RANGE_PER_MARKER_M * marker_size_m
}

/// Settings of a placement run. Distances in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlacementConfig {
    /// Tracking range of a marker (4.25 m for 20 cm markers).
    pub range_m: f64,
    /// Candidates stand in free space with at least this clearance.
    pub candidate_clearance_m: f64,
    /// Targets (cells that must be covered) are free cells with at least this clearance.
    pub target_clearance_m: f64,
    /// Spacing of the dense candidate lattice of the better algorithm.
    pub dense_spacing_m: f64,
    /// Time budget of the lower bound, seconds: its LP relaxations (half of each
    /// region's share) and its ILPs on the regions whose gap they can close, shared by
    /// the regions smallest first. Past it only the LP (or packing) bound is reported.
    /// The search's own ILPs have [`better::REGION_ILP_TIME_S`] (at most this).
    pub ilp_time_limit_s: f64,
    /// When the wearer's camera detects a face ([`detection`]); a cell is covered only
    /// where the cuboid's faces (their layout from [`faces::face_layout`]) are detectable.
    pub detection: detection::Detection,
}

impl PlacementConfig {
    /// The side of the markers this range stands for, metres: the paper's tracking
    /// range is linear in the marker's side ([`TRACKING_RANGE_PER_MARKER_M`]).
    pub fn marker_length_m(&self) -> f64 {
        self.range_m / TRACKING_RANGE_PER_MARKER_M
    }
}

impl Default for PlacementConfig {
    fn default() -> Self {
        Self {
            range_m: tracking_range_m(0.20),
            candidate_clearance_m: 0.3,
            target_clearance_m: 0.25,
            dense_spacing_m: 0.5,
            ilp_time_limit_s: 10.0,
            detection: detection::Detection::default(),
        }
    }
}

/// A candidate position for a cuboid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// The grid cell it stands in.
    pub cell: Cell,
    /// World position (the cell centre).
    pub position: Point2<f64>,
    /// Clearance there, metres.
    pub clearance_m: f64,
}

/// Which algorithm produced a placement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// The paper's Algorithms 1–3.
    Paper,
    /// Greedy set cover on a denser candidate set with redundancy elimination and local
    /// search; never worse than `Paper`.
    Better,
}

/// A proven lower bound on the number of markers any placement needs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LowerBound {
    /// No placement (over the candidate set used) covers all coverable targets with
    /// fewer markers.
    pub markers: usize,
    /// True when the ILP was solved to optimality: `markers` is then the optimum over
    /// the candidate set.
    pub optimal: bool,
    /// The LP relaxation's value (its ceiling is a bound too).
    pub lp_value: f64,
}

/// The result of a placement run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// The tracking range used, metres.
    pub range_m: f64,
    /// The chosen cuboid positions.
    pub markers: Vec<Candidate>,
    /// Number of target cells that some candidate covers (the ones that must be covered).
    pub coverable_cells: usize,
    /// Number of target cells the chosen markers cover (equals `coverable_cells`).
    pub covered_cells: usize,
    /// World positions of target cells no candidate sees, excluded explicitly.
    pub uncoverable: Vec<Point2<f64>>,
    /// The lower bound, when it was computed.
    pub lower_bound: Option<LowerBound>,
}
