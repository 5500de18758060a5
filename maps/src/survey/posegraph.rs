//! A small least-squares pose graph over SE(2) nodes (the cuboids), solved by
//! Levenberg–Marquardt on a dense normal matrix, with one node held fixed (the anchor).
//!
//! An edge measures `world_from_i⁻¹ · world_from_j` (the pose of node `j` in node `i`'s
//! frame). Its error is the standard SE(2) one, in the measurement's frame:
//!
//! `e_t = R_z⁻¹ (R_i⁻¹ (t_j − t_i) − t_z)`, `e_θ = normalize(θ_j − θ_i − θ_z)`.
//!
//! Dense is fine here: a building has at most a few hundred cuboids.

use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::angle;
use crate::pose::{Pose2, heading, pose2};

/// Where a pose-graph edge comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum EdgeKind {
    /// A "switch marker" transition: the robot's pose under the old cuboid composed with
    /// the new cuboid seen from the robot, averaged over the stop (includes loop closures).
    Transition,
    /// Two faces of different cuboids in the same camera frame: independent of the
    /// robot's pose and of the turret.
    CoObservation,
    /// A cuboid seen while the robot was localized from another one: through the robot's
    /// (interpolated) pose under the tracked cuboid.
    Sighting,
}

/// One relative measurement between two nodes.
#[derive(Clone, Debug, PartialEq)]
pub struct Edge {
    /// Index of node `i`.
    pub from: usize,
    /// Index of node `j`.
    pub to: usize,
    /// Measured `world_from_i⁻¹ · world_from_j`.
    pub from_to: Pose2,
    /// Information matrix (inverse covariance) of the error `(e_x, e_y, e_θ)`, in the
    /// measurement's frame.
    pub information: Matrix3<f64>,
    /// Where the edge comes from.
    pub kind: EdgeKind,
}

/// Options of [`optimize`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseGraphOptions {
    /// Most Levenberg–Marquardt iterations (accepted or rejected steps).
    pub max_iterations: usize,
    /// Huber threshold on the whitened residual norm `√(eᵀΩe)`; `None`: plain least
    /// squares.
    pub huber_k: Option<f64>,
}

impl Default for PoseGraphOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            huber_k: Some(3.0),
        }
    }
}

/// What the optimisation did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseGraphStats {
    /// Iterations run (accepted and rejected steps).
    pub iterations: usize,
    /// Whether the step became negligible before `max_iterations`.
    pub converged: bool,
    /// Robust cost `Σ ρ(eᵀΩe)` before.
    pub initial_cost: f64,
    /// Robust cost after.
    pub final_cost: f64,
    /// Root mean square of the translation residuals after, metres.
    pub rms_residual_m: f64,
    /// Largest translation residual after, metres.
    pub max_residual_m: f64,
    /// Root mean square of the heading residuals after, radians.
    pub rms_residual_rad: f64,
    /// Largest heading residual after, radians.
    pub max_residual_rad: f64,
}

/// Why the pose graph could not be solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PoseGraphError {
    /// The normal equations are singular: some node is not connected to the fixed one
    /// by edges with positive information. Retrying does not help; add edges.
    #[error("the pose graph is singular: a node is not connected to the anchor")]
    Singular,
    /// An edge names a node that does not exist.
    #[error("edge {edge} names node {node}, but the graph has {nodes} nodes")]
    BadNode {
        /// Index of the edge.
        edge: usize,
        /// The node it names.
        node: usize,
        /// Number of nodes.
        nodes: usize,
    },
}

/// The error of one edge at the current poses, with its Jacobians with respect to the
/// poses of `from` and `to` (parameters `(x, y, θ)`).
fn linearize(xi: &Pose2, xj: &Pose2, z: &Pose2) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let ti = xi.translation.vector;
    let tj = xj.translation.vector;
    let (si, ci) = heading(xi).sin_cos();
    let (sz, cz) = heading(z).sin_cos();
    let ri_t = Matrix2::new(ci, si, -si, ci);
    let rz_t = Matrix2::new(cz, sz, -sz, cz);
    let dri_t = Matrix2::new(-si, ci, -ci, -si);
    let d = tj - ti;
    let et: Vector2<f64> = rz_t * (ri_t * d - z.translation.vector);
    let eth = angle::normalize(heading(xj) - heading(xi) - heading(z));
    let e = Vector3::new(et.x, et.y, eth);
    let att = -rz_t * ri_t;
    let atth = rz_t * dri_t * d;
    let mut a = Matrix3::zeros();
    a.fixed_view_mut::<2, 2>(0, 0).copy_from(&att);
    a.fixed_view_mut::<2, 1>(0, 2).copy_from(&atth);
    a[(2, 2)] = -1.0;
    let mut b = Matrix3::zeros();
    b.fixed_view_mut::<2, 2>(0, 0).copy_from(&(rz_t * ri_t));
    b[(2, 2)] = 1.0;
    (e, a, b)
}

/// Huber weight and robust cost of a squared whitened residual `s = eᵀΩe`.
fn robust(s: f64, huber_k: Option<f64>) -> (f64, f64) {
    match huber_k {
        Some(k) if s > k * k => {
            let r = s.sqrt();
            (k / r, 2.0 * k * r - k * k)
        }
        _ => (1.0, s),
    }
}

fn cost(poses: &[Pose2], edges: &[Edge], huber_k: Option<f64>) -> f64 {
    edges
        .iter()
        .map(|e| {
            let (r, _, _) = linearize(&poses[e.from], &poses[e.to], &e.from_to);
            robust((r.transpose() * e.information * r)[(0, 0)], huber_k).1
        })
        .sum()
}

/// Refines `poses` in place so that they agree best with `edges`, holding
/// `poses[fixed]` where it is.
pub fn optimize(
    poses: &mut [Pose2],
    fixed: usize,
    edges: &[Edge],
    options: &PoseGraphOptions,
) -> Result<PoseGraphStats, PoseGraphError> {
    let n = poses.len();
    for (k, e) in edges.iter().enumerate() {
        for node in [e.from, e.to] {
            if node >= n {
                return Err(PoseGraphError::BadNode {
                    edge: k,
                    node,
                    nodes: n,
                });
            }
        }
    }
    // Every node must be reachable from the fixed one.
    let mut reached = vec![false; n];
    if let Some(r) = reached.get_mut(fixed) {
        *r = true;
    }
    let mut grew = true;
    while grew {
        grew = false;
        for e in edges {
            if reached[e.from] != reached[e.to] {
                reached[e.from] = true;
                reached[e.to] = true;
                grew = true;
            }
        }
    }
    if reached.iter().any(|r| !r) {
        return Err(PoseGraphError::Singular);
    }
    let var = |node: usize| -> Option<usize> {
        match node.cmp(&fixed) {
            std::cmp::Ordering::Less => Some(3 * node),
            std::cmp::Ordering::Equal => None,
            std::cmp::Ordering::Greater => Some(3 * (node - 1)),
        }
    };
    let dim = 3 * n.saturating_sub(1);
    let mut stats = PoseGraphStats {
        initial_cost: cost(poses, edges, options.huber_k),
        ..PoseGraphStats::default()
    };
    let mut current = stats.initial_cost;
    let mut lambda = 1e-4;
    if dim > 0 {
        while stats.iterations < options.max_iterations {
            stats.iterations += 1;
            let mut h = DMatrix::<f64>::zeros(dim, dim);
            let mut g = DVector::<f64>::zeros(dim);
            for e in edges {
                let (r, a, b) = linearize(&poses[e.from], &poses[e.to], &e.from_to);
                let (w, _) = robust((r.transpose() * e.information * r)[(0, 0)], options.huber_k);
                let omega = e.information * w;
                let blocks = [(var(e.from), a), (var(e.to), b)];
                for (vi, ji) in &blocks {
                    let Some(vi) = vi else { continue };
                    let gi = ji.transpose() * omega * r;
                    let mut gv = g.fixed_rows_mut::<3>(*vi);
                    gv += gi;
                    for (vj, jj) in &blocks {
                        let Some(vj) = vj else { continue };
                        let hij = ji.transpose() * omega * jj;
                        let mut hv = h.fixed_view_mut::<3, 3>(*vi, *vj);
                        hv += hij;
                    }
                }
            }
            let mut damped = h.clone();
            for k in 0..dim {
                damped[(k, k)] += lambda * h[(k, k)].max(1e-9);
            }
            let Some(chol) = damped.cholesky() else {
                return Err(PoseGraphError::Singular);
            };
            let dx = chol.solve(&(-&g));
            let mut candidate = poses.to_vec();
            for (node, p) in candidate.iter_mut().enumerate() {
                if let Some(v) = var(node) {
                    *p = pose2(
                        p.translation.x + dx[v],
                        p.translation.y + dx[v + 1],
                        heading(p) + dx[v + 2],
                    );
                }
            }
            let next = cost(&candidate, edges, options.huber_k);
            let step = dx.amax();
            if next <= current {
                poses.copy_from_slice(&candidate);
                let decrease = current - next;
                current = next;
                lambda = (lambda / 10.0).max(1e-12);
                if step < 1e-10 || decrease <= 1e-14 * current.max(1.0) {
                    stats.converged = true;
                    break;
                }
            } else {
                lambda *= 10.0;
                if step < 1e-12 || lambda > 1e12 {
                    stats.converged = true;
                    break;
                }
            }
        }
    } else {
        stats.converged = true;
    }
    stats.final_cost = current;
    let (mut sum_m, mut sum_rad) = (0.0, 0.0);
    for e in edges {
        let (r, _, _) = linearize(&poses[e.from], &poses[e.to], &e.from_to);
        let m = r.x.hypot(r.y);
        sum_m += m * m;
        sum_rad += r.z * r.z;
        stats.max_residual_m = stats.max_residual_m.max(m);
        stats.max_residual_rad = stats.max_residual_rad.max(r.z.abs());
    }
    if !edges.is_empty() {
        stats.rms_residual_m = (sum_m / edges.len() as f64).sqrt();
        stats.rms_residual_rad = (sum_rad / edges.len() as f64).sqrt();
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edge(poses: &[Pose2], i: usize, j: usize, info: f64) -> Edge {
        Edge {
            from: i,
            to: j,
            from_to: poses[i].inverse() * poses[j],
            information: Matrix3::identity() * info,
            kind: EdgeKind::Transition,
        }
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let xi = pose2(1.0, -2.0, 0.7);
        let xj = pose2(3.5, 0.5, -2.9);
        let z = pose2(0.3, 2.0, 2.8);
        let (_, a, b) = linearize(&xi, &xj, &z);
        let h = 1e-6;
        for k in 0..3 {
            let bump = |p: &Pose2, s: f64| {
                let mut v = [p.translation.x, p.translation.y, heading(p)];
                v[k] += s;
                pose2(v[0], v[1], v[2])
            };
            let (ep, _, _) = linearize(&bump(&xi, h), &xj, &z);
            let (em, _, _) = linearize(&bump(&xi, -h), &xj, &z);
            let col = (ep - em) / (2.0 * h);
            assert!((col - a.column(k)).norm() < 1e-6, "A column {k}");
            let (ep, _, _) = linearize(&xi, &bump(&xj, h), &z);
            let (em, _, _) = linearize(&xi, &bump(&xj, -h), &z);
            let col = (ep - em) / (2.0 * h);
            assert!((col - b.column(k)).norm() < 1e-6, "B column {k}");
        }
    }

    #[test]
    fn recovers_a_perturbed_square_and_keeps_the_anchor() {
        let truth = [
            pose2(0.0, 0.0, 0.0),
            pose2(4.0, 0.0, 1.5),
            pose2(4.0, 4.0, 3.1),
            pose2(0.0, 4.0, -1.6),
        ];
        let edges: Vec<Edge> = (0..4).map(|i| edge(&truth, i, (i + 1) % 4, 10.0)).collect();
        let mut poses = vec![
            truth[0],
            pose2(4.3, 0.2, 1.3),
            pose2(3.5, 4.6, 2.7),
            pose2(-0.4, 3.8, -1.2),
        ];
        let stats = optimize(&mut poses, 0, &edges, &PoseGraphOptions::default()).unwrap();
        assert!(stats.converged);
        assert!(stats.final_cost < 1e-12, "{stats:?}");
        for (p, t) in poses.iter().zip(&truth) {
            assert!((p.translation.vector - t.translation.vector).norm() < 1e-6);
            assert!(angle::difference(heading(p), heading(t)).abs() < 1e-6);
        }
        assert_eq!(poses[0], truth[0]);
    }

    #[test]
    fn a_disconnected_node_is_an_error() {
        let truth = [
            pose2(0.0, 0.0, 0.0),
            pose2(1.0, 0.0, 0.0),
            pose2(2.0, 0.0, 0.0),
        ];
        let edges = vec![edge(&truth, 0, 1, 1.0)];
        let mut poses = truth.to_vec();
        assert_eq!(
            optimize(&mut poses, 0, &edges, &PoseGraphOptions::default()),
            Err(PoseGraphError::Singular)
        );
    }
}
