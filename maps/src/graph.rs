//! The path graph: the Voronoi skeleton of free space as nodes and edges.
//!
//! Nodes sit at junctions (three or more skeleton branches) and ends; every edge carries
//! the polyline it follows in world coordinates, its length and the minimum clearance
//! (distance to the nearest obstacle) along it. The graph is built by
//! [`crate::skeleton`] from a clearance map; this module holds the types and queries.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

/// What a graph node is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeKind {
    /// Three or more branches meet here.
    Junction,
    /// A dead end of the skeleton.
    End,
    /// A node that closes an isolated loop (a skeleton cycle with no junction).
    Loop,
}

/// A node of the path graph.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraphNode {
    /// World position, metres.
    pub position: Point2<f64>,
    /// Distance to the nearest obstacle, metres.
    pub clearance_m: f64,
    /// Junction, end or loop.
    pub kind: NodeKind,
    /// Index of the connected component the node belongs to.
    pub component: usize,
}

/// An edge of the path graph, between nodes `from` and `to`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraphEdge {
    /// Index of the first node.
    pub from: usize,
    /// Index of the second node.
    pub to: usize,
    /// World points from `from` to `to`, both ends included.
    pub polyline: Vec<Point2<f64>>,
    /// Length of the polyline, metres.
    pub length_m: f64,
    /// Smallest clearance along the polyline, metres.
    pub min_clearance_m: f64,
}

/// The path graph of a map.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PathGraph {
    /// The nodes.
    pub nodes: Vec<GraphNode>,
    /// The edges (undirected).
    pub edges: Vec<GraphEdge>,
    /// Number of connected components.
    pub component_count: usize,
}

impl PathGraph {
    /// For every node, the list of `(edge index, other node)` pairs.
    pub fn adjacency(&self) -> Vec<Vec<(usize, usize)>> {
        let mut adj = vec![Vec::new(); self.nodes.len()];
        for (i, e) in self.edges.iter().enumerate() {
            adj[e.from].push((i, e.to));
            if e.to != e.from {
                adj[e.to].push((i, e.from));
            }
        }
        adj
    }

    /// Total length of all edges, metres.
    pub fn total_length_m(&self) -> f64 {
        self.edges.iter().map(|e| e.length_m).sum()
    }

    /// Sizes (node counts) of the connected components, largest first.
    pub fn component_sizes(&self) -> Vec<usize> {
        let mut sizes = vec![0usize; self.component_count];
        for n in &self.nodes {
            if let Some(s) = sizes.get_mut(n.component) {
                *s += 1;
            }
        }
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        sizes
    }
}

/// Length of a polyline, metres.
pub fn polyline_length(points: &[Point2<f64>]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}
