//! 2-D point-to-point ICP: a kd-tree of the target, closed-form rigid fits, a decreasing
//! correspondence distance, and a global search over initial rotations.

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Point2, Vector2};

use super::{EvalError, MapRole};
use crate::pose::{Pose2, heading, pose2};

/// ICP needs at least this many points in the source and the target.
pub const MIN_ICP_POINTS: usize = 3;

/// Nearest-neighbour queries on a fixed set of points (a kiddo kd-tree).
pub struct NearestNeighbours {
    points: Vec<Point2<f64>>,
    tree: ImmutableKdTree<f64, 2>,
    /// Median distance from a point to its nearest other point, metres.
    spacing_m: f64,
}

const TWO: NonZero<usize> = NonZero::<usize>::MIN.saturating_add(1);

impl std::fmt::Debug for NearestNeighbours {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NearestNeighbours")
            .field("points", &self.points.len())
            .finish_non_exhaustive()
    }
}

impl NearestNeighbours {
    /// Builds the index. Fails on an empty set.
    pub fn new(points: &[Point2<f64>]) -> Result<Self, EvalError> {
        if points.is_empty() {
            return Err(EvalError::Index("no points".into()));
        }
        let coords: Vec<[f64; 2]> = points.iter().map(|p| [p.x, p.y]).collect();
        let tree = ImmutableKdTree::new_from_slice(&coords)
            .map_err(|e| EvalError::Index(e.to_string()))?;
        let mut gaps: Vec<f64> = coords
            .iter()
            .filter_map(|c| {
                let r = tree
                    .query(c)
                    .nearest_n::<SquaredEuclidean<f64>>(TWO)
                    .execute();
                r.get(1).map(|n| n.distance.sqrt())
            })
            .collect();
        gaps.sort_by(f64::total_cmp);
        let spacing_m = gaps.get(gaps.len() / 2).copied().unwrap_or(0.0);
        Ok(Self {
            points: points.to_vec(),
            tree,
            spacing_m,
        })
    }

    /// The median distance between neighbouring indexed points (the lattice step for
    /// the cell centres of a thinned map), metres; 0 for a single point.
    pub fn spacing_m(&self) -> f64 {
        self.spacing_m
    }

    /// The nearest point to `p` on the outline through the indexed points, and its
    /// distance: `p` projected onto the segment from its nearest indexed point to the
    /// second nearest when those two are neighbours (at most twice
    /// [`Self::spacing_m`] apart), else the nearest indexed point itself.
    ///
    /// ICP pairs points with these interpolated targets: plain nearest points on two
    /// lattices lock ICP into a minimum up to a lattice step away from the truth.
    pub fn nearest_on_outline(&self, p: &Point2<f64>) -> (Point2<f64>, f64) {
        let r = self
            .tree
            .query(&[p.x, p.y])
            .nearest_n::<SquaredEuclidean<f64>>(TWO)
            .execute();
        let at = |k: usize| {
            r.get(k)
                .and_then(|n| self.points.get(n.item as usize))
                .copied()
        };
        let Some(q1) = at(0) else {
            return (Point2::new(f64::NAN, f64::NAN), f64::INFINITY);
        };
        let mut q = q1;
        if let Some(q2) = at(1) {
            let seg = q2 - q1;
            let len = seg.norm();
            if len > 0.0 && len <= 2.0 * self.spacing_m {
                let u = seg / len;
                q = q1 + u * (p - q1).dot(&u).clamp(0.0, len);
            }
        }
        (q, (p - q).norm())
    }

    /// The indexed points.
    pub fn points(&self) -> &[Point2<f64>] {
        &self.points
    }

    /// The nearest indexed point to `p` and its distance in metres.
    pub fn nearest(&self, p: &Point2<f64>) -> (Point2<f64>, f64) {
        let r = self
            .tree
            .query(&[p.x, p.y])
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        let q = self
            .points
            .get(r.item as usize)
            .copied()
            .unwrap_or(Point2::new(f64::NAN, f64::NAN));
        (q, r.distance.sqrt())
    }
}

/// Settings of ICP and of its global initialisation.
#[derive(Clone, Debug, PartialEq)]
pub struct IcpConfig {
    /// At most this many iterations of the fine alignment.
    pub max_iterations: usize,
    /// Correspondences farther apart than this are rejected in the first iteration,
    /// metres.
    pub start_correspondence_m: f64,
    /// The rejection distance shrinks by [`Self::schedule_decay`] per iteration down to
    /// this floor, metres. It also defines the inliers and the score.
    pub end_correspondence_m: f64,
    /// Factor applied to the rejection distance after each iteration (`0 < decay ≤ 1`).
    pub schedule_decay: f64,
    /// Converged when one iteration moves the estimate by less than this, metres…
    pub translation_tolerance_m: f64,
    /// …and turns it by less than this, radians (once the schedule is at its floor).
    pub rotation_tolerance_rad: f64,
    /// Below this final inlier fraction the result carries a warning.
    pub min_inlier_fraction: f64,
    /// Global initialisation: initial rotations every this many degrees.
    pub global_step_deg: f64,
    /// Global initialisation: the first rejection distance of each candidate, metres.
    pub global_start_correspondence_m: f64,
    /// Global initialisation: iterations per candidate.
    pub global_iterations: usize,
    /// Global initialisation: candidates are aligned on at most this many source points
    /// (evenly strided); the winner is then refined on all of them.
    pub global_max_points: usize,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            max_iterations: 80,
            start_correspondence_m: 1.0,
            end_correspondence_m: 0.25,
            schedule_decay: 0.8,
            translation_tolerance_m: 1e-5,
            rotation_tolerance_rad: 1e-6,
            min_inlier_fraction: 0.5,
            global_step_deg: 10.0,
            global_start_correspondence_m: 2.0,
            global_iterations: 30,
            global_max_points: 2000,
        }
    }
}

/// The outcome of ICP.
#[derive(Clone, Debug, PartialEq)]
pub struct IcpResult {
    /// The estimated transform: a source point `p` lies at `target_from_source * p`.
    pub target_from_source: Pose2,
    /// Iterations of the final (fine) alignment.
    pub iterations: usize,
    /// True when the last iteration moved the estimate by less than the tolerances.
    pub converged: bool,
    /// Fraction of source points with a target point within
    /// [`IcpConfig::end_correspondence_m`] after alignment.
    pub inlier_fraction: f64,
    /// Mean of `min(d, end_correspondence_m)²` over the source points, m² (a truncated
    /// least-squares residual: lower is better; candidates are ranked by it).
    pub score_m2: f64,
    /// Number of initial transforms tried (1 without the global search).
    pub candidates: usize,
}

/// The least-squares rigid transform `target_from_source` mapping each `source` point
/// onto its paired `target` point (closed form: centroids, then the rotation
/// `atan2(Σ s′×t′, Σ s′·t′)` of the centred pairs, the 2-D case of Umeyama's SVD without
/// scale). `None` for no pairs; one pair gives a pure translation.
pub fn rigid_fit(pairs: &[(Point2<f64>, Point2<f64>)]) -> Option<Pose2> {
    if pairs.is_empty() {
        return None;
    }
    let n = pairs.len() as f64;
    let (mut cs, mut ct) = (Vector2::zeros(), Vector2::zeros());
    for (s, t) in pairs {
        cs += s.coords;
        ct += t.coords;
    }
    cs /= n;
    ct /= n;
    let (mut dot, mut cross) = (0.0, 0.0);
    for (s, t) in pairs {
        let (a, b) = (s.coords - cs, t.coords - ct);
        dot += a.x * b.x + a.y * b.y;
        cross += a.x * b.y - a.y * b.x;
    }
    let theta = if dot == 0.0 && cross == 0.0 {
        0.0
    } else {
        cross.atan2(dot)
    };
    let r = nalgebra::Rotation2::new(theta);
    let t = ct - r * cs;
    Some(pose2(t.x, t.y, theta))
}

/// Point-to-point ICP of `source` onto the indexed `target`, from `initial`
/// (`target_from_source`). Errors name the source [`MapRole::Built`] and the target
/// [`MapRole::Truth`], as [`super::evaluate`] uses them.
///
/// Each iteration pairs every transformed source point with its nearest target point
/// (on the outline between the two nearest, [`NearestNeighbours::nearest_on_outline`]),
/// drops pairs farther apart than the current rejection distance (from
/// [`IcpConfig::start_correspondence_m`] shrinking geometrically to
/// [`IcpConfig::end_correspondence_m`]) and solves [`rigid_fit`] on the rest. It stops
/// when an iteration at the floor distance changes the estimate by less than the
/// tolerances, after [`IcpConfig::max_iterations`], or when fewer than
/// [`MIN_ICP_POINTS`] pairs remain (not converged).
pub fn icp(
    source: &[Point2<f64>],
    target: &NearestNeighbours,
    initial: &Pose2,
    cfg: &IcpConfig,
) -> Result<IcpResult, EvalError> {
    for (role, points) in [
        (MapRole::Built, source.len()),
        (MapRole::Truth, target.points().len()),
    ] {
        if points < MIN_ICP_POINTS {
            return Err(EvalError::TooFewPoints {
                role,
                points,
                min: MIN_ICP_POINTS,
            });
        }
    }
    let mut estimate = *initial;
    let mut max_d = cfg.start_correspondence_m.max(cfg.end_correspondence_m);
    let floor = cfg.end_correspondence_m;
    let decay = cfg.schedule_decay.clamp(1e-3, 1.0);
    let mut pairs = Vec::with_capacity(source.len());
    let (mut iterations, mut converged) = (0, false);
    while iterations < cfg.max_iterations {
        iterations += 1;
        pairs.clear();
        for s in source {
            let (q, d) = target.nearest_on_outline(&(estimate * s));
            if d <= max_d {
                pairs.push((*s, q));
            }
        }
        if pairs.len() < MIN_ICP_POINTS {
            break;
        }
        let Some(next) = rigid_fit(&pairs) else { break };
        let step = estimate.inverse() * next;
        estimate = next;
        let at_floor = max_d <= floor;
        if at_floor
            && step.translation.vector.norm() < cfg.translation_tolerance_m
            && heading(&step).abs() < cfg.rotation_tolerance_rad
        {
            converged = true;
            break;
        }
        max_d = (max_d * decay).max(floor);
    }
    let (inlier_fraction, score_m2) = residual(source, target, &estimate, floor);
    Ok(IcpResult {
        target_from_source: estimate,
        iterations,
        converged,
        inlier_fraction,
        score_m2,
        candidates: 1,
    })
}

/// Inlier fraction and truncated mean squared distance of the transformed source.
fn residual(
    source: &[Point2<f64>],
    target: &NearestNeighbours,
    target_from_source: &Pose2,
    max_d: f64,
) -> (f64, f64) {
    if source.is_empty() {
        return (0.0, f64::INFINITY);
    }
    let (mut inliers, mut sum) = (0usize, 0.0);
    for s in source {
        let (_, d) = target.nearest(&(target_from_source * s));
        if d <= max_d {
            inliers += 1;
        }
        sum += d.min(max_d).powi(2);
    }
    let n = source.len() as f64;
    (inliers as f64 / n, sum / n)
}

/// ICP with a global initialisation, for maps in unrelated frames (a map built from
/// markers has the first marker as its origin).
///
/// Candidates: `guess` (the identity without one), and every
/// [`IcpConfig::global_step_deg`] a rotation about the source centroid that also moves
/// it onto the target centroid. Each candidate is aligned coarsely on a strided subset
/// of the source (from [`IcpConfig::global_start_correspondence_m`], for
/// [`IcpConfig::global_iterations`]); the one with the lowest truncated residual
/// ([`IcpResult::score_m2`]) is then refined with [`icp`] on all points.
pub fn align_global(
    source: &[Point2<f64>],
    target: &NearestNeighbours,
    guess: Option<&Pose2>,
    cfg: &IcpConfig,
) -> Result<IcpResult, EvalError> {
    let stride = source.len().div_ceil(cfg.global_max_points.max(1)).max(1);
    let subset: Vec<Point2<f64>> = source.iter().step_by(stride).copied().collect();
    let coarse = IcpConfig {
        start_correspondence_m: cfg.global_start_correspondence_m,
        max_iterations: cfg.global_iterations.max(1),
        ..cfg.clone()
    };
    let centroid = |pts: &[Point2<f64>]| {
        pts.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / pts.len().max(1) as f64
    };
    let (cs, ct) = (centroid(source), centroid(target.points()));
    let mut starts = vec![guess.copied().unwrap_or_else(Pose2::identity)];
    let step = cfg.global_step_deg.abs().max(0.1);
    let count = (360.0 / step).round().max(1.0) as usize;
    for k in 0..count {
        let theta = (k as f64 * step).to_radians();
        let r = nalgebra::Rotation2::new(theta);
        let t = ct - r * cs;
        starts.push(pose2(t.x, t.y, theta));
    }
    let mut best: Option<IcpResult> = None;
    for start in &starts {
        let r = icp(&subset, target, start, &coarse)?;
        if best.as_ref().is_none_or(|b| r.score_m2 < b.score_m2) {
            best = Some(r);
        }
    }
    let from = best.map_or_else(Pose2::identity, |b| b.target_from_source);
    let mut fine = icp(source, target, &from, cfg)?;
    fine.candidates = starts.len();
    Ok(fine)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An L-shaped room (no rotational symmetry) with a pillar, sampled every 5 cm.
    pub(crate) fn room_outline() -> Vec<Point2<f64>> {
        let corners = [
            (0.0, 0.0),
            (8.0, 0.0),
            (8.0, 3.0),
            (4.0, 3.0),
            (4.0, 6.0),
            (0.0, 6.0),
            (0.0, 0.0),
        ];
        let mut pts = Vec::new();
        for w in corners.windows(2) {
            let a: Point2<f64> = Point2::new(w[0].0, w[0].1);
            let b: Point2<f64> = Point2::new(w[1].0, w[1].1);
            let n = ((b - a).norm() / 0.05).round() as usize;
            for k in 0..n {
                pts.push(a + (b - a) * (k as f64 / n as f64));
            }
        }
        for k in 0..12 {
            let a = k as f64 / 12.0 * std::f64::consts::TAU;
            pts.push(Point2::new(6.0 + 0.3 * a.cos(), 1.5 + 0.3 * a.sin()));
        }
        pts
    }

    fn assert_recovers(found: &Pose2, truth: &Pose2, tol_m: f64, tol_deg: f64) {
        let err = found.inverse() * truth;
        let (dt, dr) = (
            err.translation.vector.norm(),
            heading(&err).abs().to_degrees(),
        );
        assert!(
            dt < tol_m && dr < tol_deg,
            "off by {dt} m, {dr}°: {found} vs {truth}"
        );
    }

    #[test]
    fn rigid_fit_is_exact_on_exact_pairs() {
        let t = pose2(1.0, -2.0, 0.7);
        let pairs: Vec<_> = room_outline().into_iter().map(|p| (p, t * p)).collect();
        let found = rigid_fit(&pairs).unwrap();
        assert_recovers(&found, &t, 1e-9, 1e-9);
        assert!(rigid_fit(&[]).is_none());
    }

    #[test]
    fn icp_recovers_a_known_rigid_transform() {
        let target_pts = room_outline();
        let target_from_source = pose2(0.4, -0.3, 12f64.to_radians());
        let source: Vec<_> = target_pts
            .iter()
            .map(|p| target_from_source.inverse() * p)
            .collect();
        let target = NearestNeighbours::new(&target_pts).unwrap();
        let r = icp(&source, &target, &Pose2::identity(), &IcpConfig::default()).unwrap();
        assert_recovers(&r.target_from_source, &target_from_source, 0.01, 0.2);
        assert!(r.converged, "{r:?}");
        assert!(r.inlier_fraction > 0.99, "{r:?}");
    }

    #[test]
    fn global_initialisation_recovers_large_rotations() {
        let target_pts = room_outline();
        let target = NearestNeighbours::new(&target_pts).unwrap();
        for deg in [90.0, 170.0, -135.0] {
            let target_from_source = pose2(-3.0, 5.0, f64::to_radians(deg));
            let source: Vec<_> = target_pts
                .iter()
                .map(|p| target_from_source.inverse() * p)
                .collect();
            let cfg = IcpConfig::default();
            let plain = icp(&source, &target, &Pose2::identity(), &cfg).unwrap();
            assert!(plain.inlier_fraction < 0.9, "{deg}°: plain ICP {plain:?}");
            let r = align_global(&source, &target, None, &cfg).unwrap();
            assert_recovers(&r.target_from_source, &target_from_source, 0.01, 0.2);
            assert!(r.candidates > 30);
        }
    }

    #[test]
    fn too_few_points_is_an_error() {
        let target = NearestNeighbours::new(&room_outline()).unwrap();
        let src = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0)];
        let e = icp(&src, &target, &Pose2::identity(), &IcpConfig::default()).unwrap_err();
        assert!(
            matches!(e, EvalError::TooFewPoints { points: 2, .. }),
            "{e}"
        );
        assert!(NearestNeighbours::new(&[]).is_err());
    }
}
